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

use meshworm_protocol::{Duty, FirmwareVersion, LimitKind, Limits, Provisioning};

use crate::heat::HeatLaw;
use crate::thermal::{ProvisioningError, ThermalModel};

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
    /// The hardware the thermal protection is built for (drive current, coil, thermal
    /// constants, limits, rated ambient): see [`thermal`](crate::thermal). Reported by
    /// `GetProvisioning`; no request changes it.
    pub provisioning: Provisioning,
}

/// Why a [`Config`] is unusable (see [`Config::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A boot-time limit is above its cap (the firmware would clamp it).
    #[error("the boot-time limit {limit} is above its cap")]
    LimitAboveCap {
        /// The first limit found above its cap.
        limit: LimitKind,
    },
    /// The heat time constant is zero.
    #[error("the heat time constant is zero")]
    ZeroHeatTimeConstant,
    /// The watchdog limit or cap is zero.
    #[error("the watchdog limit or cap is zero")]
    ZeroWatchdog,
    /// A duty limit or cap is above 1000 ‰.
    #[error("a duty limit of {permille} permille is above 1000 permille")]
    InvalidDuty {
        /// The duty limit or cap found invalid (‰).
        permille: u16,
    },
    /// The provisioning cannot bound its hardware.
    #[error("the provisioning cannot protect its hardware")]
    Provisioning(#[source] ProvisioningError),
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
    /// Hard caps of the ATmega88PA board: max_on 2000 ms, heat budget 65535 ms (no host
    /// budget), cool-down 65535 ms (a host may lengthen it freely), 3 channels, watchdog
    /// 5000 ms, duty 1000 ‰.
    ///
    /// The coils are protected by the provisioned thermal model ([`thermal`](crate::thermal),
    /// [`Config::provisioning`]), which no request can raise. The heat budget is an extra,
    /// optional I²t account a host may *lower* to drive more gently; at its cap of 65535 ms it
    /// never binds (a channel's account never exceeds its time constant).
    ///
    /// `max_on_ms` 2000 ms is not a heat limit either: it lets a low-duty closed loop run for
    /// seconds while the thermal model decides how long any drive may really last.
    pub const ATMEGA88PA_CAPS: Limits = Limits {
        max_on_ms: 2000,
        heat_budget_ms: u16::MAX,
        min_cooldown_ms: u16::MAX,
        max_channels_on: 3,
        watchdog_ms: 5000,
        max_duty: Duty::FULL,
    };

    /// Boot-time limits of the ATmega88PA board: max_on 2000 ms, heat budget 65535 ms (its
    /// cap: no host budget), cool-down 100 ms, 3 channels, watchdog 1000 ms, duty 1000 ‰.
    pub const ATMEGA88PA_LIMITS: Limits = Limits {
        max_on_ms: 2000,
        heat_budget_ms: u16::MAX,
        min_cooldown_ms: 100,
        max_channels_on: 3,
        watchdog_ms: 1000,
        max_duty: Duty::FULL,
    };

    /// The hardware of the paper's robot, as the ATmega88PA board is provisioned for it (the
    /// emulator's `paper` scene, `sim-target/scenes/paper.toml`, gives every figure's source): a
    /// 400 mA current-regulated drive into 0.65 m of 100 µm NiTi wire (Flexinol LT: 126 Ω/m in
    /// austenite, ×0.8 in martensite; 6450 kg/m³, 837 J/(kg·K), 24.2 kJ/kg latent; A_f 78 °C
    /// raised 12.5 K by the coil's load; `shared/reference/physics.md`), its turns shielding
    /// each other in room air (16.3 mW/K to the air), on a polyester mesh node (6.6 mW/K
    /// contact, 10 mJ/K, 5.8 mW/K to the air: coupling 0.533, 806 ms), rated for 25 °C; wire
    /// limit 150 °C ("Nitinol actuators are very easily damaged if … the temperature exceeds
    /// 150 °C", nitinolactuators.com), mesh limit 70 °C (its glass transition); 1 kHz PWM.
    pub const PAPER_COIL: Provisioning = Provisioning {
        drive_current_ma: 400,
        resistance_martensite_mohm: 65_520,
        resistance_austenite_mohm: 81_900,
        heat_capacity_uj_per_k: 27_560,
        conductance_uw_per_k: 16_319,
        latent_heat_uj: 796_853,
        austenite_finish_dc: 905,
        wire_limit_dc: 1500,
        rated_ambient_dc: 250,
        mesh_coupling_permille: 533,
        mesh_time_constant_ms: 806,
        mesh_limit_dc: 700,
        pwm_hz: 1000,
        mesh_contact_uw_per_k: 6_600,
    };

    /// The 8-channel ATmega88PA board (8 MOSFET channels, 8 10-bit hall inputs, PWM gates on
    /// a current-regulated 400 mA supply: [`HeatLaw::Linear`], τ = 1000 ms), provisioned for
    /// the paper's coils ([`Config::PAPER_COIL`]).
    pub const ATMEGA88PA: Config = Config {
        caps: Config::ATMEGA88PA_CAPS,
        limits: Config::ATMEGA88PA_LIMITS,
        heat_time_constant_ms: 1000,
        heat_law: HeatLaw::Linear,
        adc_channels: 8,
        adc_bits: 10,
        firmware_version: FIRMWARE_VERSION,
        channels: None,
        provisioning: Config::PAPER_COIL,
    };

    /// This config provisioned for other hardware (see [`thermal`](crate::thermal)).
    ///
    /// ```
    /// use meshworm_firmware::Config;
    /// let mut coil = Config::PAPER_COIL;
    /// coil.drive_current_ma = 1500;
    /// let board = Config::ATMEGA88PA.with_provisioning(coil);
    /// assert!(board.validate().is_ok());
    /// ```
    #[must_use]
    pub const fn with_provisioning(mut self, provisioning: Provisioning) -> Config {
        self.provisioning = provisioning;
        self
    }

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
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Err(e) = ThermalModel::new(&self.provisioning) {
            return Err(ConfigError::Provisioning(e));
        }
        if self.heat_time_constant_ms == 0 {
            return Err(ConfigError::ZeroHeatTimeConstant);
        }
        if self.caps.watchdog_ms == 0 || self.limits.watchdog_ms == 0 {
            return Err(ConfigError::ZeroWatchdog);
        }
        for duty in [self.caps.max_duty, self.limits.max_duty] {
            if !duty.is_valid() {
                return Err(ConfigError::InvalidDuty {
                    permille: duty.permille(),
                });
            }
        }
        if let Some((limit, _cap)) = crate::firmware::above_cap(&self.limits, &self.caps) {
            return Err(ConfigError::LimitAboveCap { limit });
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
