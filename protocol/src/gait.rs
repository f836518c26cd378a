//! Gait presets: the [`Gait`] requests of the paper's Fig. 9 family, defined once for both ends
//! (the firmware's tests, the driver, the emulator's physics and the bench all build gaits
//! here). What a gait *does* — which channel is on when — is the firmware's gait planner
//! (`meshworm_firmware::gait`).
//!
//! ```
//! use meshworm_protocol::gait::{self, PAPER_LONG_WAVE, PAPER_SHORT_WAVE};
//! use meshworm_protocol::{Direction, Duty};
//!
//! // the paper's short wave: 5 segments, f = 0.4 Hz, 200 ms full-drive pulses
//! let g = gait::short_wave(5, 2500, 200, Duty::FULL, Direction::Forward, Some(4));
//! assert_eq!((g.waves, g.wave_length, g.cycles), (1, 1, Some(4)));
//! assert_eq!(PAPER_SHORT_WAVE, gait::short_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None));
//! assert_eq!(PAPER_LONG_WAVE.wave_length, 2);
//! assert_eq!(gait::reversed(g).direction, Direction::Backward);
//! ```

use crate::message::{Direction, Duty, Gait};

/// Any gait of the Fig. 9 family: `waves` waves (N_w) of `wave_length` contracted segments
/// (l_w) travelling over `segments` segments.
#[must_use]
#[allow(clippy::too_many_arguments)]
pub const fn wave(
    waves: u8,
    wave_length: u8,
    segments: u8,
    period_ms: u16,
    pulse_ms: u16,
    duty: Duty,
    direction: Direction,
    cycles: Option<u16>,
) -> Gait {
    Gait {
        waves,
        wave_length,
        segments,
        period_ms,
        pulse_ms,
        duty,
        direction,
        cycles,
    }
}

/// The short-wave gait of the paper (N_w = 1, l_w = 1): one segment contracted at a time.
#[must_use]
pub const fn short_wave(
    segments: u8,
    period_ms: u16,
    pulse_ms: u16,
    duty: Duty,
    direction: Direction,
    cycles: Option<u16>,
) -> Gait {
    wave(1, 1, segments, period_ms, pulse_ms, duty, direction, cycles)
}

/// The long-wave gait of the paper (N_w = 1, l_w = 2): two adjacent segments at a time.
#[must_use]
pub const fn long_wave(
    segments: u8,
    period_ms: u16,
    pulse_ms: u16,
    duty: Duty,
    direction: Direction,
    cycles: Option<u16>,
) -> Gait {
    wave(1, 2, segments, period_ms, pulse_ms, duty, direction, cycles)
}

/// The same gait travelling the other way.
#[must_use]
pub const fn reversed(gait: Gait) -> Gait {
    let direction = match gait.direction {
        Direction::Forward => Direction::Backward,
        Direction::Backward => Direction::Forward,
    };
    Gait { direction, ..gait }
}

/// The paper's gait period (§IV-A, §V): f = 0.4 Hz.
pub const PAPER_PERIOD_MS: u16 = 2500;

/// The paper's drive pulse (§IV-A): 200 ms at full drive (400 mA).
pub const PAPER_PULSE_MS: u16 = 200;

/// The paper's experiment (§IV-A, §V): short wave on 5 segments at f = 0.4 Hz
/// (2500 ms period), 200 ms full-drive pulses, running until stopped.
pub const PAPER_SHORT_WAVE: Gait = short_wave(
    5,
    PAPER_PERIOD_MS,
    PAPER_PULSE_MS,
    Duty::FULL,
    Direction::Forward,
    None,
);

/// The paper's long-wave experiment: as [`PAPER_SHORT_WAVE`] with l_w = 2.
pub const PAPER_LONG_WAVE: Gait = long_wave(
    5,
    PAPER_PERIOD_MS,
    PAPER_PULSE_MS,
    Duty::FULL,
    Direction::Forward,
    None,
);
