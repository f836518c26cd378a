//! A **test-only** gait schedule applied to a [`World`] directly, without the rest of the
//! firmware: the firmware's own gait planner ([`GaitPlan`], which the board's gait runs)
//! on a nanosecond grid, in seconds. The paper-reproduction tests that go through the real
//! firmware live in the board engineer's `tests/paper_*.rs`; this schedule exists so the
//! physics can be fitted and checked on its own, with the board's gait rule (the board's
//! interlocks, which may clip a planned pulse, are not applied here).

use meshworm_firmware::gait::{self, GaitPlan};
use meshworm_protocol::{Direction, Duty};

use super::{PhysicsError, World};

/// A gait drive schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitSchedule {
    /// Segments in the wave (= channels).
    pub segments: usize,
    /// Gait period (s).
    pub period_s: f64,
    /// Drive of one contraction (s): each of its `wave_length` slots pulses `pulse_s / wave_length`
    /// (rounded up to the nanosecond), as the firmware does.
    pub pulse_s: f64,
    /// Number of waves N_w.
    pub waves: usize,
    /// Contracted segments per wave l_w.
    pub wave_length: usize,
    /// Gate duty of a pulse.
    pub duty: f64,
}

impl GaitSchedule {
    /// Short wave (N_w = 1, l_w = 1: the preset [`gait::short_wave`]).
    pub fn short_wave(segments: usize, period_s: f64, pulse_s: f64) -> GaitSchedule {
        GaitSchedule::of_shape(
            &gait::short_wave(0, 0, 0, Duty::FULL, Direction::Forward, None),
            segments,
            period_s,
            pulse_s,
        )
    }

    /// Long wave (N_w = 1, l_w = 2: the preset [`gait::long_wave`]), the contraction's
    /// `pulse_s` split over its two slots as the firmware does ([`gait::slot_pulse_ms`]).
    pub fn long_wave(segments: usize, period_s: f64, pulse_s: f64) -> GaitSchedule {
        GaitSchedule::of_shape(
            &gait::long_wave(0, 0, 0, Duty::FULL, Direction::Forward, None),
            segments,
            period_s,
            pulse_s,
        )
    }

    /// The waves and wave length of `preset` on `segments` segments, at full duty.
    fn of_shape(
        preset: &meshworm_protocol::Gait,
        segments: usize,
        period_s: f64,
        pulse_s: f64,
    ) -> GaitSchedule {
        GaitSchedule {
            segments,
            period_s,
            pulse_s,
            waves: usize::from(preset.waves),
            wave_length: usize::from(preset.wave_length),
            duty: 1.0,
        }
    }

    /// The firmware's plan of this schedule, in nanoseconds: the schedule's clock counts whole
    /// nanoseconds, so a time built by repeated addition (which drifts by picoseconds) still
    /// finds the slot it is in. Counts above 255 saturate (channels are `u8` on the board).
    fn plan(&self) -> GaitPlan {
        let byte = |n: usize| u8::try_from(n).unwrap_or(u8::MAX);
        let shape = gait::wave(
            byte(self.waves),
            byte(self.wave_length),
            byte(self.segments),
            0,
            0,
            Duty::FULL,
            Direction::Forward,
            None,
        );
        GaitPlan::with_ticks(&shape, to_ns(self.period_s), to_ns(self.pulse_s))
    }

    /// True if segment `seg` is contracted in slot `k` (the firmware's [`gait::contracts`]).
    pub fn contracted(&self, slot: usize, seg: usize) -> bool {
        let byte = |n: usize| u8::try_from(n).unwrap_or(u8::MAX);
        gait::contracts(self.plan().gait(), byte(slot), byte(seg))
    }

    /// Fills `gates` with the duties at time `t` (right-continuous; `t` is read to the
    /// nearest nanosecond). A pulse longer than a slot overlaps the following slots, as in the
    /// firmware.
    pub fn gates_at(&self, t: f64, gates: &mut [f64]) {
        let plan = self.plan();
        let now = to_ns(t);
        for (seg, g) in gates.iter_mut().enumerate() {
            let on = u8::try_from(seg).is_ok_and(|s| plan.is_on(now, s));
            *g = if on { self.duty } else { 0.0 };
        }
    }

    /// The first switching instant strictly after `t` (a slot start or a pulse end), on the
    /// nanosecond grid.
    pub fn next_switch(&self, t: f64) -> f64 {
        self.plan().next_switch(to_ns(t)) as f64 / 1e9
    }

    /// Every switching instant in `(0, duration_s)` (the slot starts and pulse ends).
    pub fn switches(&self, duration_s: f64) -> Vec<f64> {
        let mut out = Vec::new();
        let mut t = 0.0;
        loop {
            t = self.next_switch(t);
            if t >= duration_s - 1e-12 {
                return out;
            }
            out.push(t);
        }
    }

    /// Runs the schedule on `world` from its current time for `duration_s`, calling
    /// `observe` after every switching instant and at least every `sample_s`.
    ///
    /// # Errors
    /// Any [`PhysicsError`] of the world.
    pub fn run(
        &self,
        world: &mut World,
        duration_s: f64,
        sample_s: f64,
        mut observe: impl FnMut(&World),
    ) -> Result<(), PhysicsError> {
        let end = world.time() + duration_s;
        let mut gates = vec![0.0; world.channels()];
        while world.time() < end - 1e-12 {
            let t = world.time();
            self.gates_at(t, &mut gates);
            let next = self.next_switch(t).min(end);
            let mut s = t;
            while s < next - 1e-12 {
                let stop = (s + sample_s).min(next);
                world.advance(stop, &gates)?;
                observe(world);
                s = stop;
            }
        }
        Ok(())
    }
}

/// Seconds to whole nanoseconds (negative and non-finite times read as 0).
fn to_ns(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round() as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clock_built_by_repeated_addition_finds_the_pulse_on_time() {
        let s = GaitSchedule::short_wave(5, 2.5, 0.2);
        let mut gates = [0.0; 5];
        // 1e-5 added 50 000 times drifts below 0.5 s by picoseconds
        let mut t = 0.0;
        for _ in 0..50_000 {
            t += 1e-5;
        }
        assert!(t != 0.5);
        s.gates_at(t, &mut gates);
        assert_eq!(gates, [0.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(s.next_switch(t), 0.7);
        assert_eq!(s.switches(1.0), vec![0.2, 0.5, 0.7]);
    }
}
