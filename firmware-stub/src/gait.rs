//! Gait schedule of the paper's Fig. 9, as pure functions, plus the two presets the paper
//! tested (Fig. 13).
//!
//! One cycle of `period_ms` is divided into `segments` slots; slot `k` of a cycle starting at
//! `t0` starts at `t0 + ⌊k · period_ms / segments⌋` (integer arithmetic, so the schedule never
//! drifts). In slot `k`, wave `w` (`0 ≤ w < waves`) contracts the `wave_length` consecutive
//! segments starting at `k + ⌊w · segments / waves⌋` (mod `segments`); with
//! [`Direction::Backward`] segment `s` is mirrored to `segments − 1 − s`. Every contracted
//! segment is pulsed at `duty` at the start of its slot, for [`slot_pulse_ms`]: `pulse_ms` is
//! the drive of one **contraction**, and a contraction of a wave `wave_length` slots long is
//! driven in `wave_length` equal parts, one per slot.
//!
//! Why split the pulse: the paper drives its gaits with 400 mA × 200 ms pulses (§IV-A) and
//! contracts two adjacent segments at a time in the long wave. Read literally — a full pulse
//! in each of a segment's two slots — each coil would take 2 × 2.5 J per 2.5 s cycle; the
//! emulated paper coil then never cools below ≈ 79 °C, never returns to martensite and peaks
//! at ≈ 207 °C, past its 150 °C damage limit (with the protection switched off; with it on,
//! the thermal bound clips every second pulse). One full pulse at the first slot only would
//! make the long wave the short wave shifted by one slot. Splitting the contraction's 200 ms
//! over its two slots keeps the heat per segment and cycle of the short wave while holding two
//! segments contracted at a time, the most plausible reading of the paper's long wave.
//!
//! The interlocks still hold for gait pulses: a pulse that would take its segment's thermal
//! bounds ([`crate::thermal`]) or its heat account past a limit is **clipped** so it ends at
//! the last admissible millisecond, or skipped if less than [`MIN_CLIPPED_PULSE_MS`] of
//! headroom is left; either is reported as `SafetyTrip{WireTemperature | MeshTemperature |
//! HeatBudget}` and the gait goes on.
//!
//! ```
//! use meshworm_firmware::gait::{contracts, short_wave, long_wave};
//! use meshworm_protocol::{Direction, Duty};
//!
//! // Fig. 13, short wave on 5 segments: one segment contracted per slot, travelling forward.
//! let short = short_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None);
//! assert!(contracts(&short, 0, 0) && !contracts(&short, 0, 1));
//! assert!(contracts(&short, 3, 3));
//! // long wave: two adjacent segments per slot, wrapping round at the end.
//! let long = long_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None);
//! assert!(contracts(&long, 4, 4) && contracts(&long, 4, 0));
//! ```

use meshworm_protocol::{Direction, Duty, Gait};

/// A gait pulse clipped by a thermal limit to less than this (milliseconds) is skipped
/// instead: a pulse that short barely heats the wire and would only add switching edges.
pub const MIN_CLIPPED_PULSE_MS: u32 = 5;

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
    Gait {
        waves: 1,
        wave_length: 1,
        segments,
        period_ms,
        pulse_ms,
        duty,
        direction,
        cycles,
    }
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
    Gait {
        waves: 1,
        wave_length: 2,
        segments,
        period_ms,
        pulse_ms,
        duty,
        direction,
        cycles,
    }
}

/// The paper's experiment (§IV-A, §V): short wave on 5 segments at f = 0.4 Hz
/// (2500 ms period), 200 ms full-drive pulses, running until stopped.
pub const PAPER_SHORT_WAVE: Gait = short_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None);

/// The paper's long-wave experiment: as [`PAPER_SHORT_WAVE`] with l_w = 2.
pub const PAPER_LONG_WAVE: Gait = long_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None);

/// Why a gait's shape is invalid (see [`check_shape`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum GaitShapeError {
    /// `waves`, `wave_length`, `segments` or `pulse_ms` is zero, or `cycles` is `Some(0)`.
    #[error("a gait parameter is zero")]
    Zero,
    /// `period_ms` is shorter than `segments` (a slot would be shorter than 1 ms).
    #[error("gait period shorter than one ms per slot")]
    PeriodTooShort,
    /// More waves than segments, or a wave longer than the body.
    #[error("waves overlap or exceed the body")]
    TooManyContracted,
}

/// Checks the shape of a gait (independent of the board's limits and channel count).
///
/// ```
/// use meshworm_firmware::gait::{check_shape, GaitShapeError, PAPER_SHORT_WAVE};
/// assert_eq!(check_shape(&PAPER_SHORT_WAVE), Ok(()));
/// let mut bad = PAPER_SHORT_WAVE;
/// bad.waves = 0;
/// assert_eq!(check_shape(&bad), Err(GaitShapeError::Zero));
/// ```
///
/// # Errors
/// The first problem found.
pub const fn check_shape(gait: &Gait) -> Result<(), GaitShapeError> {
    if gait.waves == 0 || gait.wave_length == 0 || gait.segments == 0 || gait.pulse_ms == 0 {
        return Err(GaitShapeError::Zero);
    }
    if let Some(0) = gait.cycles {
        return Err(GaitShapeError::Zero);
    }
    if (gait.period_ms as u32) < gait.segments as u32 {
        return Err(GaitShapeError::PeriodTooShort);
    }
    if gait.waves as u32 * gait.wave_length as u32 > gait.segments as u32 {
        return Err(GaitShapeError::TooManyContracted);
    }
    Ok(())
}

/// Whether `segment` is contracted (pulsed) in `slot` of `gait` (see the [module docs](self)).
/// `false` for a slot or segment outside `0..segments`.
#[must_use]
pub const fn contracts(gait: &Gait, slot: u8, segment: u8) -> bool {
    let segments = gait.segments as u32;
    if segments == 0 || slot as u32 >= segments || segment as u32 >= segments || gait.waves == 0 {
        return false;
    }
    // position along the wave's travel direction
    let position = match gait.direction {
        Direction::Forward => segment as u32,
        Direction::Backward => segments - 1 - segment as u32,
    };
    let mut wave = 0u32;
    while wave < gait.waves as u32 {
        let start = (slot as u32 + wave * segments / gait.waves as u32) % segments;
        // distance from the wave's first segment, forward, mod segments
        let distance = (position + segments - start) % segments;
        if distance < gait.wave_length as u32 {
            return true;
        }
        wave += 1;
    }
    false
}

/// Number of segments contracted in `slot` (the union over all waves).
#[must_use]
pub const fn contracted_count(gait: &Gait, slot: u8) -> u16 {
    let mut count = 0u16;
    let mut segment = 0u16;
    while segment < gait.segments as u16 {
        if contracts(gait, slot, segment as u8) {
            count += 1;
        }
        segment += 1;
    }
    count
}

/// The pulse of one slot, milliseconds: `⌈pulse_ms / wave_length⌉` (the contraction's drive
/// split over the slots it lasts; see the [module docs](self)).
///
/// ```
/// use meshworm_firmware::gait::{slot_pulse_ms, PAPER_LONG_WAVE, PAPER_SHORT_WAVE};
/// assert_eq!(slot_pulse_ms(&PAPER_SHORT_WAVE), 200);
/// assert_eq!(slot_pulse_ms(&PAPER_LONG_WAVE), 100);
/// ```
#[must_use]
pub const fn slot_pulse_ms(gait: &Gait) -> u32 {
    let parts = if gait.wave_length == 0 {
        1
    } else {
        gait.wave_length as u32
    };
    (gait.pulse_ms as u32).div_ceil(parts)
}

/// Offset of slot `slot` from the start of its cycle, milliseconds: `⌊slot · period / segments⌋`.
#[must_use]
pub const fn slot_offset_ms(gait: &Gait, slot: u8) -> u32 {
    if gait.segments == 0 {
        return 0;
    }
    slot as u32 * gait.period_ms as u32 / gait.segments as u32
}

/// Theoretical speed of the paper's eq. 6, `δ · N_w · l_w · f`, in the unit of `delta`
/// per second, with `f = 1000 / period_ms`.
///
/// ```
/// use meshworm_firmware::gait::{theoretical_speed, PAPER_SHORT_WAVE};
/// let v = theoretical_speed(&PAPER_SHORT_WAVE, 10.0);
/// assert!((v - 4.0).abs() < 1e-6);
/// ```
#[must_use]
pub fn theoretical_speed(gait: &Gait, delta: f32) -> f32 {
    if gait.period_ms == 0 {
        return 0.0;
    }
    delta * f32::from(gait.waves) * f32::from(gait.wave_length) * 1000.0 / f32::from(gait.period_ms)
}
