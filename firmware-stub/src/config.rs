//! Board configuration: hard caps, boot-time limits, the heat model's time constant and what
//! the board reports about itself.
//!
//! On the real board a [`Config`] is a compile-time constant ([`Config::ATMEGA88PA`]): its caps
//! are what no host request can raise a limit past. The emulator builds other configs — for a
//! worm with more segments, more channels may be on at once — with the `const fn` builders
//! below. The channel count itself is the const generic `N` of
//! [`Firmware`](crate::Firmware), not a field.
//!
//! ```
//! use meshworm_firmware::Config;
//! // a 24-segment emulated worm: 24 hall sensors, up to 6 channels on at once.
//! let config = Config::ATMEGA88PA.with_adc_channels(24).with_max_channels_on(6);
//! assert_eq!(config.caps.max_channels_on, 6);
//! assert_eq!(config.limits.max_channels_on, 6);
//! assert!(config.validate().is_ok());
//! assert_eq!(Config::default(), Config::ATMEGA88PA);
//! ```

use meshworm_protocol::{Duty, FirmwareVersion, Limits};

use crate::heat::HeatLaw;

/// Board configuration (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    /// Hard caps: [`Request::SetLimits`](meshworm_protocol::Request::SetLimits) may set any
    /// limit up to its cap, never past it. Compile-time constants on a real board.
    pub caps: Limits,
    /// Limits in force after boot and after every `Hello` (each clamped to its cap).
    pub limits: Limits,
    /// Time constant of the I²t heat account's exponential leak, milliseconds (≈ the NiTi
    /// wire's cooling time constant; 1000 ms for the 100 µm wire).
    pub heat_time_constant_ms: u16,
    /// How the drive level turns into heat ([`HeatLaw::Linear`] for PWM gates on a
    /// current-regulated supply, the Meshworm board; see [`heat`](crate::heat)).
    pub heat_law: HeatLaw,
    /// Number of hall-sensor ADC inputs (8 on the ATmega88PA).
    pub adc_channels: u8,
    /// ADC resolution in bits (10 on the ATmega88PA), reported in `HelloReply`.
    pub adc_bits: u8,
    /// Firmware version reported in `HelloReply`.
    pub firmware_version: FirmwareVersion,
    /// MOSFET channels in use, if fewer than the firmware's `N` (e.g. an emulator running a
    /// 10-segment worm on `N = 32`); `None` = all `N`. Channels at or above it answer
    /// `UnknownChannel` and are never switched on; `HelloReply` reports this count.
    pub channels: Option<u16>,
}

/// Why a [`Config`] is unusable (see [`Config::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// A boot-time limit is above its cap (the firmware would clamp it).
    #[error("a boot-time limit is above its cap")]
    LimitAboveCap,
    /// The heat time constant is zero.
    #[error("the heat time constant is zero")]
    ZeroHeatTimeConstant,
    /// The watchdog limit or cap is zero.
    #[error("the watchdog limit or cap is zero")]
    ZeroWatchdog,
    /// A duty limit or cap is above 1000 ‰.
    #[error("a duty limit is above 1000 permille")]
    InvalidDuty,
}

const fn parse_u8(s: &str) -> u8 {
    let bytes = s.as_bytes();
    let mut value: u8 = 0;
    let mut i = 0;
    while i < bytes.len() {
        let digit = bytes[i].wrapping_sub(b'0');
        if digit > 9 {
            return 0;
        }
        value = value.wrapping_mul(10).wrapping_add(digit);
        i += 1;
    }
    value
}

/// This crate's version, as reported in `HelloReply`.
pub const FIRMWARE_VERSION: FirmwareVersion = FirmwareVersion {
    major: parse_u8(env!("CARGO_PKG_VERSION_MAJOR")),
    minor: parse_u8(env!("CARGO_PKG_VERSION_MINOR")),
    patch: parse_u8(env!("CARGO_PKG_VERSION_PATCH")),
};

impl Config {
    /// Hard caps of the ATmega88PA board: max_on 2000 ms, heat budget 200 ms, cool-down
    /// 65535 ms (a host may lengthen it freely), 3 channels, watchdog 5000 ms, duty 1000 ‰.
    ///
    /// The heat-budget cap must itself be safe, because a host may raise the budget to it.
    /// From the lumped wire model (see [`heat`](crate::heat)): a budget `B` with the wire's
    /// cooling time constant `τ_w` ≈ 1000 ms bounds the rise to `(B/τ_w) · I²R/(hA)` for any
    /// request sequence. With the emulator's paper parameters (400 mA, full-drive steady rise
    /// `I²R/(hA)` ≈ 555 K) 200 ms gives ≈ 0.2 · 555 K ≈ 111 K, ≈ 136 °C at 25 °C ambient —
    /// under the 150 °C wire limit (the rise is over the wire's surroundings: a mesh warmed by
    /// neighbouring segments takes part of the remaining margin), and the paper's 200 ms pulses
    /// every 2.5 s still run. A single full-drive pulse from cold is cut at
    /// `τ(1 − e^(−t/τ)) = B`, after ≈ 223 ms.
    /// A different wire, current or supply needs its own figure.
    ///
    /// `max_on_ms` 2000 ms is not a heat limit (the account is): it lets a low-duty closed
    /// loop run for seconds — a 200 ‰ drive's account never passes 200 ms.
    pub const ATMEGA88PA_CAPS: Limits = Limits {
        max_on_ms: 2000,
        heat_budget_ms: 200,
        min_cooldown_ms: u16::MAX,
        max_channels_on: 3,
        watchdog_ms: 5000,
        max_duty: Duty::FULL,
    };

    /// Boot-time limits of the ATmega88PA board: max_on 2000 ms, heat budget 200 ms (its cap,
    /// see [`Config::ATMEGA88PA_CAPS`]), cool-down 100 ms, 3 channels, watchdog 1000 ms,
    /// duty 1000 ‰.
    pub const ATMEGA88PA_LIMITS: Limits = Limits {
        max_on_ms: 2000,
        heat_budget_ms: 200,
        min_cooldown_ms: 100,
        max_channels_on: 3,
        watchdog_ms: 1000,
        max_duty: Duty::FULL,
    };

    /// The 8-channel ATmega88PA board (8 MOSFET channels, 8 10-bit hall inputs, PWM gates on
    /// a current-regulated 400 mA supply: [`HeatLaw::Linear`], τ = 1000 ms).
    pub const ATMEGA88PA: Config = Config {
        caps: Config::ATMEGA88PA_CAPS,
        limits: Config::ATMEGA88PA_LIMITS,
        heat_time_constant_ms: 1000,
        heat_law: HeatLaw::Linear,
        adc_channels: 8,
        adc_bits: 10,
        firmware_version: FIRMWARE_VERSION,
        channels: None,
    };

    /// This config with another number of hall inputs (e.g. one per segment of a longer
    /// emulated worm).
    #[must_use]
    pub const fn with_adc_channels(mut self, adc_channels: u8) -> Config {
        self.adc_channels = adc_channels;
        self
    }

    /// This config using only the first `channels` MOSFET channels (see [`Config::channels`]).
    ///
    /// ```
    /// use meshworm_firmware::Config;
    /// assert_eq!(Config::ATMEGA88PA.with_channels(5).channels, Some(5));
    /// ```
    #[must_use]
    pub const fn with_channels(mut self, channels: u16) -> Config {
        self.channels = Some(channels);
        self
    }

    /// This config with `max_channels_on` as both the cap and the boot-time limit (a larger
    /// supply for a longer worm).
    #[must_use]
    pub const fn with_max_channels_on(mut self, max_channels_on: u8) -> Config {
        self.caps.max_channels_on = max_channels_on;
        self.limits.max_channels_on = max_channels_on;
        self
    }

    /// This config with other hard caps.
    #[must_use]
    pub const fn with_caps(mut self, caps: Limits) -> Config {
        self.caps = caps;
        self
    }

    /// This config with other boot-time limits.
    #[must_use]
    pub const fn with_limits(mut self, limits: Limits) -> Config {
        self.limits = limits;
        self
    }

    /// This config with another heat time constant.
    #[must_use]
    pub const fn with_heat_time_constant_ms(mut self, ms: u16) -> Config {
        self.heat_time_constant_ms = ms;
        self
    }

    /// This config with another heat law (e.g. [`HeatLaw::Square`] for a board whose drive
    /// sets a current proportional to the level instead of switching a regulated one).
    ///
    /// ```
    /// use meshworm_firmware::{heat::HeatLaw, Config};
    /// let dac_board = Config::ATMEGA88PA.with_heat_law(HeatLaw::Square);
    /// assert_eq!(dac_board.heat_law, HeatLaw::Square);
    /// assert_eq!(Config::ATMEGA88PA.heat_law, HeatLaw::Linear);
    /// ```
    #[must_use]
    pub const fn with_heat_law(mut self, heat_law: HeatLaw) -> Config {
        self.heat_law = heat_law;
        self
    }

    /// Checks the config is consistent. The firmware accepts any config (it clamps limits to
    /// caps and treats a zero time constant as 1 ms), but an integrator should check theirs.
    ///
    /// # Errors
    /// The first inconsistency found.
    pub const fn validate(&self) -> Result<(), ConfigError> {
        if self.heat_time_constant_ms == 0 {
            return Err(ConfigError::ZeroHeatTimeConstant);
        }
        if self.caps.watchdog_ms == 0 || self.limits.watchdog_ms == 0 {
            return Err(ConfigError::ZeroWatchdog);
        }
        if !self.caps.max_duty.is_valid() || !self.limits.max_duty.is_valid() {
            return Err(ConfigError::InvalidDuty);
        }
        if !within(&self.limits, &self.caps) {
            return Err(ConfigError::LimitAboveCap);
        }
        Ok(())
    }
}

impl Default for Config {
    /// [`Config::ATMEGA88PA`].
    fn default() -> Self {
        Config::ATMEGA88PA
    }
}

/// Whether every field of `limits` is at most the same field of `caps`.
pub(crate) const fn within(limits: &Limits, caps: &Limits) -> bool {
    limits.max_on_ms <= caps.max_on_ms
        && limits.heat_budget_ms <= caps.heat_budget_ms
        && limits.min_cooldown_ms <= caps.min_cooldown_ms
        && limits.max_channels_on <= caps.max_channels_on
        && limits.watchdog_ms <= caps.watchdog_ms
        && limits.max_duty.permille() <= caps.max_duty.permille()
}

/// `limits` with every field clamped to its cap.
pub(crate) fn clamp(limits: &Limits, caps: &Limits) -> Limits {
    Limits {
        max_on_ms: limits.max_on_ms.min(caps.max_on_ms),
        heat_budget_ms: limits.heat_budget_ms.min(caps.heat_budget_ms),
        min_cooldown_ms: limits.min_cooldown_ms.min(caps.min_cooldown_ms),
        max_channels_on: limits.max_channels_on.min(caps.max_channels_on),
        watchdog_ms: limits.watchdog_ms.min(caps.watchdog_ms).max(1),
        max_duty: Duty::from_permille(
            limits
                .max_duty
                .permille()
                .min(caps.max_duty.permille())
                .min(1000),
        )
        .unwrap_or(Duty::OFF),
    }
}
