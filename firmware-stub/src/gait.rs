//! The gait planner: the schedule of the paper's Fig. 9 as pure functions — which segment is
//! contracted in which slot ([`contracts`]), when each slot starts ([`slot_offset_ms`]), and
//! over time which channel is on when ([`GaitPlan`], in any tick unit). The firmware runs its
//! gaits with these; the emulator's physics tests and fits drive the plant with the same
//! [`GaitPlan`]. The presets (the paper's short and long wave, Fig. 13) are the protocol's
//! [`meshworm_protocol::gait`], re-exported here.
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

use meshworm_protocol::{Direction, Gait};

/// A gait pulse clipped by a thermal limit to less than this (milliseconds) is skipped
/// instead: a pulse that short barely heats the wire and would only add switching edges.
pub const MIN_CLIPPED_PULSE_MS: u32 = 5;

pub use meshworm_protocol::gait::{
    PAPER_LONG_WAVE, PAPER_PERIOD_MS, PAPER_PULSE_MS, PAPER_SHORT_WAVE, long_wave, reversed,
    short_wave, wave,
};

/// Why a gait's shape is invalid (see [`check_shape`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum GaitShapeError {
    /// `waves`, `wave_length`, `segments` or `pulse_ms` is zero, or `cycles` is `Some(0)`.
    #[error("a gait parameter is zero")]
    Zero,
    /// `period_ms` is shorter than `segments` (a slot would be shorter than 1 ms).
    #[error(
        "a gait period of {period_ms} ms is shorter than one ms for each of its {segments} slots"
    )]
    PeriodTooShort {
        /// The gait's period (ms).
        period_ms: u16,
        /// Its segments (= slots per cycle).
        segments: u8,
    },
    /// More waves than segments, or a wave longer than the body.
    #[error(
        "{contracted} contracted segments per slot (waves × wave length) exceed the body's {segments}"
    )]
    TooManyContracted {
        /// `waves · wave_length`.
        contracted: u16,
        /// The body's segments.
        segments: u8,
    },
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
        return Err(GaitShapeError::PeriodTooShort {
            period_ms: gait.period_ms,
            segments: gait.segments,
        });
    }
    if gait.waves as u32 * gait.wave_length as u32 > gait.segments as u32 {
        return Err(GaitShapeError::TooManyContracted {
            contracted: gait.waves as u16 * gait.wave_length as u16,
            segments: gait.segments,
        });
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
    slot_pulse(gait, gait.pulse_ms as u64) as u32
}

/// A contraction's drive of `pulse` ticks split over the `wave_length` slots it lasts:
/// `⌈pulse / wave_length⌉` ticks per slot.
const fn slot_pulse(gait: &Gait, pulse: u64) -> u64 {
    let parts = if gait.wave_length == 0 {
        1
    } else {
        gait.wave_length as u64
    };
    pulse.div_ceil(parts)
}

/// Offset of slot `slot` from the start of its cycle, milliseconds: `⌊slot · period / segments⌋`.
#[must_use]
pub const fn slot_offset_ms(gait: &Gait, slot: u8) -> u32 {
    slot_offset(gait.segments, gait.period_ms as u64, slot as u64) as u32
}

/// `⌊slot · period / segments⌋` in the unit of `period` (0 for no segments).
const fn slot_offset(segments: u8, period: u64, slot: u64) -> u64 {
    if segments == 0 {
        return 0;
    }
    slot * period / segments as u64
}

/// A gait's planned drive over time, in any tick unit (milliseconds on the board; the
/// emulator's physics tests use nanoseconds): slot `k` of the run (counting on across cycles)
/// starts at `⌊k / segments⌋ · period + ⌊(k mod segments) · period / segments⌋` and pulses the
/// segments [`contracts`] names for the slot's share of the contraction's `pulse` ticks
/// ([`slot_pulse_ms`]: `⌈pulse / wave_length⌉`; a pulse longer than a slot overlaps the next
/// slots). This is the plan the firmware's gait follows; the board's interlocks may still clip
/// or skip a pulse of it (see the [module docs](self)).
///
/// ```
/// use meshworm_firmware::gait::{GaitPlan, PAPER_SHORT_WAVE, PAPER_LONG_WAVE};
/// let plan = GaitPlan::of(&PAPER_SHORT_WAVE); // 500 ms slots, 200 ms pulses
/// assert!(plan.is_on(0, 0) && !plan.is_on(0, 1));
/// assert!(!plan.is_on(200, 0) && plan.is_on(500, 1) && plan.is_on(2699, 0));
/// assert_eq!(plan.next_switch(0), 200);
/// assert_eq!(plan.next_switch(200), 500);
/// // the same plan in nanoseconds
/// let ns = GaitPlan::with_ticks(&PAPER_LONG_WAVE, 2_500_000_000, 200_000_000);
/// assert!(ns.is_on(2_000_000_000, 4) && ns.is_on(2_000_000_000, 0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GaitPlan {
    gait: Gait,
    period: u64,
    pulse: u64,
}

impl GaitPlan {
    /// The plan of `gait` in milliseconds (its `period_ms` and `pulse_ms`).
    #[must_use]
    pub const fn of(gait: &Gait) -> GaitPlan {
        GaitPlan::with_ticks(gait, gait.period_ms as u64, gait.pulse_ms as u64)
    }

    /// The plan of `gait`'s shape (waves, wave length, segments, direction) with its period
    /// and the drive of one contraction (`pulse`, split over the contraction's slots like
    /// [`slot_pulse_ms`]) given in another tick unit.
    #[must_use]
    pub const fn with_ticks(gait: &Gait, period: u64, pulse: u64) -> GaitPlan {
        GaitPlan {
            gait: *gait,
            period,
            pulse: slot_pulse(gait, pulse),
        }
    }

    /// The gait planned.
    #[must_use]
    pub const fn gait(&self) -> &Gait {
        &self.gait
    }

    /// Whether the plan drives anything (segments, waves, a period of at least one tick per
    /// slot, and a pulse).
    const fn drives(&self) -> bool {
        self.gait.segments > 0
            && self.gait.waves > 0
            && self.period >= self.gait.segments as u64
            && self.pulse > 0
    }

    /// Start of slot `k` of the run (`k` counts on across cycles), in ticks from its start.
    #[must_use]
    pub const fn slot_start(&self, k: u64) -> u64 {
        let n = if self.gait.segments == 0 {
            1
        } else {
            self.gait.segments as u64
        };
        (k / n)
            .saturating_mul(self.period)
            .saturating_add(slot_offset(self.gait.segments, self.period, k % n))
    }

    /// The slot of the run in force at `t`: the last one started at or before `t`.
    #[must_use]
    pub const fn slot_at(&self, t: u64) -> u64 {
        if !self.drives() {
            return 0;
        }
        let n = self.gait.segments as u64;
        let within = t % self.period;
        let slot = ((within + 1) * n - 1) / self.period;
        let slot = if slot >= n { n - 1 } else { slot };
        (t / self.period) * n + slot
    }

    /// Whether the plan has `segment` on at `t` (right-continuous: on at a pulse's start, off
    /// at its end).
    #[must_use]
    pub const fn is_on(&self, t: u64, segment: u8) -> bool {
        if !self.drives() {
            return false;
        }
        let n = self.gait.segments as u64;
        let mut k = self.slot_at(t);
        loop {
            let start = self.slot_start(k);
            if t >= start.saturating_add(self.pulse) {
                return false;
            }
            if contracts(&self.gait, (k % n) as u8, segment) {
                return true;
            }
            if k == 0 {
                return false;
            }
            k -= 1;
        }
    }

    /// The first switching instant strictly after `t`: a slot start or a pulse end.
    /// `u64::MAX` for a plan that drives nothing.
    #[must_use]
    pub const fn next_switch(&self, t: u64) -> u64 {
        if !self.drives() {
            return u64::MAX;
        }
        let mut k = self.slot_at(t);
        let mut next = self.slot_start(k + 1);
        loop {
            let end = self.slot_start(k).saturating_add(self.pulse);
            if end <= t {
                return next;
            }
            if end < next {
                next = end;
            }
            if k == 0 {
                return next;
            }
            k -= 1;
        }
    }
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
