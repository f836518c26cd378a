//! The hardware the firmware drives, as traits: MOSFET gates and hall-sensor ADC channels.
//!
//! # MOSFET gates
//!
//! Each channel's gate is an [`embedded_hal::pwm::SetDutyCycle`]. A board whose gates are
//! PWM outputs passes its PWM channels directly; a board with plain digital gates (the
//! ATmega88PA board drives its MOSFETs from digital outputs) wraps each
//! [`embedded_hal::digital::OutputPin`] in [`OnOff`], a `SetDutyCycle` with maximum duty 1.
//!
//! The firmware maps a drive level in permille to a gate duty by **rounding up**:
//! `ceil(permille · max_duty_cycle / 1000)`, so any non-zero drive level switches an
//! [`OnOff`] gate fully on and `0` always switches every kind of gate fully off.
//!
//! # Hall-sensor ADC
//!
//! embedded-hal 1.0 removed the `adc::OneShot` trait of embedded-hal 0.2 (its replacement is
//! still being discussed upstream, see rust-embedded/embedded-hal issue #377), so the
//! firmware defines its own minimal [`HallAdc`] trait: one blocking read of one input.
//! Implement it over your HAL's ADC driver (or, in an emulator, over the simulated sensors).

use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::{ErrorKind, ErrorType, SetDutyCycle};

/// Hall-sensor ADC: one blocking conversion of one input (embedded-hal 1.0 has no ADC trait).
///
/// `channel` counts from 0; the firmware only asks for channels below
/// [`Config::adc_channels`](crate::Config::adc_channels). The reading is the raw conversion
/// result (`0..2^adc_bits`, 0‥1023 on the 10-bit ATmega88PA ADC).
///
/// ```
/// use meshworm_firmware::HallAdc;
/// /// Every input reads mid-scale.
/// struct MidScale;
/// impl HallAdc for MidScale {
///     type Error = core::convert::Infallible;
///     fn read(&mut self, _channel: u8) -> Result<u16, Self::Error> {
///         Ok(512)
///     }
/// }
/// assert_eq!(MidScale.read(3), Ok(512));
/// ```
pub trait HallAdc {
    /// Conversion error. Any error switches every channel off
    /// (`SafetyTrip { reason: HardwareFault }`).
    type Error: core::fmt::Debug;
    /// Converts one input and returns the raw reading.
    ///
    /// # Errors
    /// Whatever the ADC driver reports.
    fn read(&mut self, channel: u8) -> Result<u16, Self::Error>;
}

impl<T: HallAdc + ?Sized> HallAdc for &mut T {
    type Error = T::Error;
    fn read(&mut self, channel: u8) -> Result<u16, Self::Error> {
        T::read(self, channel)
    }
}

/// Adapter: a plain [`OutputPin`] gate as a [`SetDutyCycle`] with max duty 1 (any non-zero
/// duty = on, pin high).
///
/// ```
/// use embedded_hal::pwm::SetDutyCycle;
/// use meshworm_firmware::OnOff;
///
/// /// A pin that remembers its level.
/// struct Pin(bool);
/// impl embedded_hal::digital::ErrorType for Pin { type Error = core::convert::Infallible; }
/// impl embedded_hal::digital::OutputPin for Pin {
///     fn set_low(&mut self) -> Result<(), Self::Error> { self.0 = false; Ok(()) }
///     fn set_high(&mut self) -> Result<(), Self::Error> { self.0 = true; Ok(()) }
/// }
///
/// let mut gate = OnOff(Pin(false));
/// assert_eq!(gate.max_duty_cycle(), 1);
/// gate.set_duty_cycle(1).unwrap();
/// assert!(gate.0 .0);
/// gate.set_duty_cycle(0).unwrap();
/// assert!(!gate.0 .0);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OnOff<P: OutputPin>(pub P);

/// The error of an [`OnOff`] gate: its pin's error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OnOffError<E>(pub E);

impl<E> core::fmt::Display for OnOffError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        // the pin's own error is the cause (`source`), not repeated here
        f.write_str("the gate's output pin failed")
    }
}

impl<E: core::error::Error + 'static> core::error::Error for OnOffError<E> {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        Some(&self.0)
    }
}

impl<E: core::fmt::Debug> embedded_hal::pwm::Error for OnOffError<E> {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

impl<P: OutputPin> ErrorType for OnOff<P> {
    type Error = OnOffError<P::Error>;
}

impl<P: OutputPin> SetDutyCycle for OnOff<P> {
    fn max_duty_cycle(&self) -> u16 {
        1
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Self::Error> {
        if duty == 0 {
            self.0.set_low()
        } else {
            self.0.set_high()
        }
        .map_err(OnOffError)
    }
}

/// Gate duty for a drive level in permille: rounded up, clamped to `max`.
pub(crate) fn gate_duty(permille: u16, max: u16) -> u16 {
    let permille = u32::from(permille.min(1000));
    let duty = (permille * u32::from(max)).div_ceil(1000);
    u16::try_from(duty).unwrap_or(max).min(max)
}

/// An ADC for a board without hall sensors: every read fails, so use it with
/// [`Config::adc_channels`](crate::Config::adc_channels) = 0 (no read is then ever made).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoAdc;

/// The error of [`NoAdc`]: there is no ADC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NoAdcError;

impl core::fmt::Display for NoAdcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("this board has no ADC")
    }
}

impl core::error::Error for NoAdcError {}

impl HallAdc for NoAdc {
    type Error = NoAdcError;
    fn read(&mut self, _channel: u8) -> Result<u16, Self::Error> {
        Err(NoAdcError)
    }
}
