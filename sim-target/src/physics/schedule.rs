//! A **test-only** gait schedule applied to a [`World`] directly, without the firmware.
//!
//! It follows the gait semantics of `docs/architecture.md` ("Gait"): a cycle of `period_s` has
//! `segments` slots; in slot `k` wave `w` contracts the `wave_length` segments starting at
//! `k + w·segments/waves` (mod segments); each segment of a contracted set is pulsed for
//! `pulse_s` at `duty` at the slot start. The paper-reproduction tests that go through the real
//! firmware live in the board engineer's `tests/paper_*.rs`; this schedule exists so the
//! physics can be fitted and checked on its own.

use super::{PhysicsError, World};

/// A gait drive schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitSchedule {
    /// Segments in the wave (= channels).
    pub segments: usize,
    /// Gait period (s).
    pub period_s: f64,
    /// Pulse length (s).
    pub pulse_s: f64,
    /// Number of waves N_w.
    pub waves: usize,
    /// Contracted segments per wave l_w.
    pub wave_length: usize,
    /// Gate duty of a pulse.
    pub duty: f64,
}

impl GaitSchedule {
    /// Short wave (N_w = 1, l_w = 1).
    pub fn short_wave(segments: usize, period_s: f64, pulse_s: f64) -> GaitSchedule {
        GaitSchedule {
            segments,
            period_s,
            pulse_s,
            waves: 1,
            wave_length: 1,
            duty: 1.0,
        }
    }

    /// Long wave (N_w = 1, l_w = 2), the contraction's `pulse_s` split over its two slots as
    /// the firmware does (`meshworm_firmware::gait::slot_pulse_ms`).
    pub fn long_wave(segments: usize, period_s: f64, pulse_s: f64) -> GaitSchedule {
        GaitSchedule {
            segments,
            period_s,
            pulse_s: pulse_s / 2.0,
            waves: 1,
            wave_length: 2,
            duty: 1.0,
        }
    }

    /// Slot length (ns): the schedule's clock counts whole nanoseconds, so a time built by
    /// repeated addition (which drifts by picoseconds) still finds the slot it is in.
    fn slot_ns(&self) -> u64 {
        (to_ns(self.period_s) / self.segments.max(1) as u64).max(1)
    }

    fn pulse_ns(&self) -> u64 {
        to_ns(self.pulse_s)
    }

    /// True if segment `seg` is contracted in slot `k`.
    pub fn contracted(&self, slot: usize, seg: usize) -> bool {
        let n = self.segments.max(1);
        let waves = self.waves.max(1);
        (0..waves).any(|w| {
            let start = slot + w * n / waves;
            (0..self.wave_length).any(|j| (start + j) % n == seg % n)
        })
    }

    /// Fills `gates` with the duties at time `t` (right-continuous; `t` is read to the
    /// nearest nanosecond). A pulse longer than a slot overlaps the following slots, as in the
    /// firmware.
    pub fn gates_at(&self, t: f64, gates: &mut [f64]) {
        let slot = self.slot_ns();
        let n = self.segments.max(1) as u64;
        let now = to_ns(t);
        let k_abs = now / slot;
        let back = self.pulse_ns().div_ceil(slot) + 1;
        for g in gates.iter_mut() {
            *g = 0.0;
        }
        for k in k_abs.saturating_sub(back)..=k_abs {
            let start = k * slot;
            if now >= start && now < start + self.pulse_ns() {
                let slot_index = (k % n) as usize;
                for (seg, g) in gates.iter_mut().enumerate() {
                    if self.contracted(slot_index, seg) {
                        *g = self.duty;
                    }
                }
            }
        }
    }

    /// The first switching instant strictly after `t` (a slot start or a pulse end), on the
    /// nanosecond grid.
    pub fn next_switch(&self, t: f64) -> f64 {
        let slot = self.slot_ns();
        let now = to_ns(t);
        let k_abs = now / slot;
        let back = self.pulse_ns().div_ceil(slot) + 1;
        let mut next = (k_abs + 1) * slot;
        for k in k_abs.saturating_sub(back)..=k_abs {
            let end = k * slot + self.pulse_ns();
            if end > now && end < next {
                next = end;
            }
        }
        next as f64 / 1e9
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
