//! The embedded-hal facade: remote MOSFET channels as [`OutputPin`]s and the remote hall
//! sensors as the firmware's [`HallAdc`], so code written against those traits drives the
//! board from a host (as `linux-embedded-hal` does for local pins).
//!
//! The facade objects hold a clone of the [`Meshworm`] handle (cheap: an `Arc` inside), so any
//! number of them share one session with the application.
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use meshworm_driver::embedded_hal::digital::OutputPin;
//! use meshworm_driver::{Meshworm, SimTransport};
//! use meshworm_driver::HallAdc;
//!
//! let (transport, sim) = SimTransport::builtin("pins-only", 1)?;
//! let board = Meshworm::builder().transport(transport).open()?;
//! let mut coil = board.remote_channel(0);
//! // as long as the board admits at its highest duty: its max on-time, or (refused by its
//! // thermal protection) the on-time the board says fits now
//! let requests = board.stats().requests;
//! coil.set_high()?;
//! assert_eq!(board.stats().requests - requests, 2, "max on-time refused, then what fits");
//! board.sleep(std::time::Duration::from_millis(5))?;
//! assert!(meshworm_driver::emulator::link::lock_sim(&sim).gate_duties()[0] > 0.0);
//! coil.set_low()?;
//! assert_eq!(meshworm_driver::emulator::link::lock_sim(&sim).gate_duties()[0], 0.0);
//!
//! let mut hall = board.remote_hall();
//! let counts = hall.read(0)?;
//! assert!(counts <= 1023);
//! # }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::time::Duration;

use embedded_hal::digital::{ErrorKind, ErrorType, OutputPin};
use meshworm_firmware::HallAdc;

use crate::client::Meshworm;
use crate::error::Error;
use crate::transport::Transport;

/// The error of the facade objects: the driver's [`Error`], with an embedded-hal kind.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct RemoteError(#[from] pub Error);

impl embedded_hal::digital::Error for RemoteError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

/// One remote MOSFET channel as an [`OutputPin`].
///
/// `set_high` asks for the longest pulse the board allows at its `max_duty`: its `max_on_ms`,
/// or, when the board's thermal protection refuses that (it never shortens a `Pulse`), the
/// on-time the board's `Refused` reply says would fit now — the board's own figure, so no copy
/// of its thermal model lives here. The board's interlocks — max on-time, thermal limits,
/// cool-down, channel budget — still apply (a channel with no headroom left is refused), and
/// the channel goes off by itself at the end of the pulse. `set_low` switches it off now.
#[derive(Debug, Clone)]
pub struct RemoteChannel<T: Transport> {
    board: Meshworm<T>,
    channel: u8,
}

impl<T: Transport> RemoteChannel<T> {
    /// The channel number.
    pub fn channel(&self) -> u8 {
        self.channel
    }
}

impl<T: Transport> ErrorType for RemoteChannel<T> {
    type Error = RemoteError;
}

impl<T: Transport> OutputPin for RemoteChannel<T> {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        Ok(self.board.channel_off(self.channel)?)
    }

    fn set_high(&mut self) -> Result<(), Self::Error> {
        // as long as the board takes at its highest duty: ask for the max on-time, and if the
        // board's thermal protection (or heat budget) refuses, for what it says would fit now
        let limits = self.board.limits();
        let on = Duration::from_millis(u64::from(limits.max_on_ms.max(1)));
        match self.board.pulse(self.channel, on, limits.max_duty) {
            // only an on-time limit's `allowed` is an on-time
            Err(crate::Error::Limit(refusal))
                if refusal.allowed > 0
                    && matches!(
                        refusal.limit,
                        meshworm_protocol::LimitKind::MaxOnTime
                            | meshworm_protocol::LimitKind::HeatBudget
                            | meshworm_protocol::LimitKind::WireTemperature
                            | meshworm_protocol::LimitKind::MeshTemperature
                    ) =>
            {
                let fits = Duration::from_millis(
                    u64::from(refusal.allowed).min(u64::from(limits.max_on_ms)),
                );
                Ok(self.board.pulse(self.channel, fits, limits.max_duty)?)
            }
            other => Ok(other?),
        }
    }
}

/// The board's hall-sensor ADC as the firmware's [`HallAdc`] trait (one `ReadSensors` per read).
#[derive(Debug, Clone)]
pub struct RemoteHall<T: Transport> {
    board: Meshworm<T>,
}

impl<T: Transport> HallAdc for RemoteHall<T> {
    type Error = RemoteError;

    fn read(&mut self, channel: u8) -> Result<u16, Self::Error> {
        Ok(self.board.read_sensor(channel)?)
    }
}

impl<T: Transport> Meshworm<T> {
    /// MOSFET channel `channel` as an embedded-hal [`OutputPin`].
    pub fn remote_channel(&self, channel: u8) -> RemoteChannel<T> {
        RemoteChannel {
            board: self.clone(),
            channel,
        }
    }

    /// The hall sensors as a [`HallAdc`].
    pub fn remote_hall(&self) -> RemoteHall<T> {
        RemoteHall {
            board: self.clone(),
        }
    }
}
