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

    fn slot_s(&self) -> f64 {
        self.period_s / self.segments.max(1) as f64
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

    /// Fills `gates` with the duties at time `t` (right-continuous). A pulse longer than a
    /// slot overlaps the following slots, as in the firmware.
    pub fn gates_at(&self, t: f64, gates: &mut [f64]) {
        let slot_s = self.slot_s();
        let n = self.segments.max(1);
        let k_abs = (t / slot_s + 1e-9).floor().max(0.0) as u64;
        let back = (self.pulse_s / slot_s).ceil() as u64 + 1;
        for g in gates.iter_mut() {
            *g = 0.0;
        }
        for k in k_abs.saturating_sub(back)..=k_abs {
            let start = k as f64 * slot_s;
            if t >= start - 1e-12 && t < start + self.pulse_s - 1e-12 {
                let slot = (k % n as u64) as usize;
                for (seg, g) in gates.iter_mut().enumerate() {
                    if self.contracted(slot, seg) {
                        *g = self.duty;
                    }
                }
            }
        }
    }

    /// The first switching instant strictly after `t` (a slot start or a pulse end).
    pub fn next_switch(&self, t: f64) -> f64 {
        let slot_s = self.slot_s();
        let k_abs = (t / slot_s + 1e-9).floor().max(0.0) as u64;
        let back = (self.pulse_s / slot_s).ceil() as u64 + 1;
        let mut next = (k_abs + 1) as f64 * slot_s;
        for k in k_abs.saturating_sub(back)..=k_abs {
            let end = k as f64 * slot_s + self.pulse_s;
            if end > t + 1e-12 && end < next {
                next = end;
            }
        }
        next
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
