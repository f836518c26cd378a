//! Gait helpers: the paper's short and long wave (Fig. 9) as [`Gait`](crate::protocol::Gait)
//! requests — the protocol's presets ([`meshworm_protocol::gait`]), the one definition the
//! firmware's tests, the emulator and the bench use too.
//!
//! ```
//! use meshworm_driver::gait;
//! use meshworm_driver::protocol::{Direction, Duty};
//! // the paper's short wave: 5 segments, f = 0.4 Hz, 200 ms pulses
//! let g = gait::short_wave(5, 2500, 200, Duty::FULL, Direction::Forward, Some(4));
//! assert_eq!((g.waves, g.wave_length), (1, 1));
//! assert_eq!(gait::long_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None).wave_length, 2);
//! assert_eq!(gait::reversed(g).direction, Direction::Backward);
//! ```

pub use meshworm_protocol::gait::{
    PAPER_LONG_WAVE, PAPER_PERIOD_MS, PAPER_PULSE_MS, PAPER_SHORT_WAVE, long_wave, reversed,
    short_wave, wave,
};
