//! Gait helpers: the paper's short and long wave (Fig. 9) as [`Gait`] requests.
//!
//! ```
//! use meshworm_driver::gait;
//! use meshworm_driver::protocol::Duty;
//! // the paper's short wave: 5 segments, f = 0.4 Hz, 200 ms pulses
//! let g = gait::short_wave(5, 2500, 200, Duty::FULL, Some(4));
//! assert_eq!((g.waves, g.wave_length), (1, 1));
//! assert_eq!(gait::long_wave(5, 2500, 200, Duty::FULL, None).wave_length, 2);
//! ```

use meshworm_protocol::{Direction, Duty, Gait};

/// The short wave (N_w = 1, l_w = 1), forward, over `segments` channels.
pub fn short_wave(
    segments: u8,
    period_ms: u16,
    pulse_ms: u16,
    duty: Duty,
    cycles: Option<u16>,
) -> Gait {
    wave(1, 1, segments, period_ms, pulse_ms, duty, cycles)
}

/// The long wave (N_w = 1, l_w = 2), forward, over `segments` channels.
pub fn long_wave(
    segments: u8,
    period_ms: u16,
    pulse_ms: u16,
    duty: Duty,
    cycles: Option<u16>,
) -> Gait {
    wave(1, 2, segments, period_ms, pulse_ms, duty, cycles)
}

/// Any forward gait of the Fig. 9 family.
pub fn wave(
    waves: u8,
    wave_length: u8,
    segments: u8,
    period_ms: u16,
    pulse_ms: u16,
    duty: Duty,
    cycles: Option<u16>,
) -> Gait {
    Gait {
        waves,
        wave_length,
        segments,
        period_ms,
        pulse_ms,
        duty,
        direction: Direction::Forward,
        cycles,
    }
}

/// The same gait travelling the other way.
pub fn reversed(gait: Gait) -> Gait {
    let direction = match gait.direction {
        Direction::Forward => Direction::Backward,
        Direction::Backward => Direction::Forward,
    };
    Gait { direction, ..gait }
}
