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

    /// Long wave (N_w = 1, l_w = 2).
    pub fn long_wave(segments: usize, period_s: f64, pulse_s: f64) -> GaitSchedule {
        GaitSchedule {
            segments,
            period_s,
            pulse_s,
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

    /// Fills `gates` with the duties at time `t` (right-continuous).
    pub fn gates_at(&self, t: f64, gates: &mut [f64]) {
        let slot_s = self.slot_s();
        let k_abs = (t / slot_s + 1e-9).floor();
        let slot = (k_abs as usize) % self.segments.max(1);
        let in_slot = t - k_abs * slot_s;
        for (seg, g) in gates.iter_mut().enumerate() {
            *g = if in_slot < self.pulse_s - 1e-12 && self.contracted(slot, seg) {
                self.duty
            } else {
                0.0
            };
        }
    }

    /// The first switching instant strictly after `t`.
    pub fn next_switch(&self, t: f64) -> f64 {
        let slot_s = self.slot_s();
        let k = (t / slot_s + 1e-9).floor();
        let start = k * slot_s;
        let off = start + self.pulse_s;
        if t < off - 1e-12 && self.pulse_s < slot_s {
            off
        } else {
            start + slot_s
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
