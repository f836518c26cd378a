//! Book-keeping after a coil's step: the peaks of the wire and the mesh node inside the step
//! and the first passage of each limit (the wire's damage temperature, the mesh's glass
//! transition), recorded as [`Exceedance`]s.

use super::{CoilState, Direction, Exceedance, WireModel};

/// How one coordinate (wire or mesh node) moved over a step: its values and rates at both
/// ends and its continuous extension.
pub(crate) struct Track1<'a> {
    /// Value at the start and its rate.
    pub start: (f64, f64),
    /// Value at the end and its rate.
    pub end: (f64, f64),
    /// The value at a time into the step (the method's own dense output).
    pub along: &'a dyn Fn(f64) -> f64,
}

impl Track1<'_> {
    /// Highest value in `[0, h]` and when: at an end unless the rate turns from rising to
    /// falling inside (golden section on the dense output).
    fn peak(&self, h: f64) -> (f64, f64) {
        let (v0, r0) = self.start;
        let (v1, r1) = self.end;
        let ends = if v1 >= v0 { (v1, h) } else { (v0, 0.0) };
        if r0 > 0.0 && r1 < 0.0 {
            let inner = golden_max(self.along, h);
            if inner.0 > ends.0 { inner } else { ends }
        } else {
            ends
        }
    }

    /// Records a passage of `limit` in a step from `start` whose peak is `(peak, at)`: the
    /// first passage (bisection on the dense output) and the peak.
    fn check(&self, slot: &mut Option<Exceedance>, limit: f64, start: f64, (peak, at): (f64, f64)) {
        if peak > limit || slot.is_some_and(|d| peak > d.peak_c) {
            let first = if self.start.0 >= limit {
                0.0
            } else {
                passage(self.along, limit, at)
            };
            record(slot, limit, start + first, peak, start + at);
        }
    }
}

impl WireModel {
    /// Book-keeping after an error-controlled step from `start` of length `h`: the peaks of
    /// the wire and the node inside the step, the first passage of each limit (bisection on
    /// the dense output), the branch's extreme.
    pub(crate) fn finish_dense(
        &self,
        s: &mut CoilState,
        start: f64,
        h: f64,
        wire: &Track1<'_>,
        mesh: &Track1<'_>,
    ) {
        let (peak, peak_at) = wire.peak(h);
        s.peak_temperature_c = s.peak_temperature_c.max(peak);
        wire.check(
            &mut s.wire_damage,
            self.max_temperature_c,
            start,
            (peak, peak_at),
        );
        if self.mesh.is_some() {
            let (mpeak, mpeak_at) = mesh.peak(h);
            s.peak_mesh_temperature_c = s.peak_mesh_temperature_c.max(mpeak);
            if let Some(tg) = self.glass_transition_c {
                mesh.check(&mut s.mesh_damage, tg, start, (mpeak, mpeak_at));
            }
        }
        self.extend_branch(s);
    }

    /// Book-keeping after a fixed step from `start` of length `h` from wire `before`, node
    /// `mesh_before`: both taken as straight between their ends (the fixed-step methods have no
    /// continuous extension).
    pub(crate) fn finish_step(
        &self,
        s: &mut CoilState,
        start: f64,
        h: f64,
        before: f64,
        mesh_before: f64,
    ) {
        let after = s.temperature_c;
        s.peak_temperature_c = s.peak_temperature_c.max(after);
        let limit = self.max_temperature_c;
        if after > limit || s.wire_damage.is_some_and(|d| after > d.peak_c) {
            let first = crossing_time(before, after, limit, h);
            record(&mut s.wire_damage, limit, start + first, after, start + h);
        }
        if self.mesh.is_some() {
            let m1 = s.mesh_temperature_c;
            let (peak, at) = if m1 >= mesh_before {
                (m1, h)
            } else {
                (mesh_before, 0.0)
            };
            s.peak_mesh_temperature_c = s.peak_mesh_temperature_c.max(peak);
            if let Some(tg) = self.glass_transition_c
                && (peak > tg || s.mesh_damage.is_some_and(|d| peak > d.peak_c))
            {
                let first = crossing_time(mesh_before, m1, tg, h);
                record(&mut s.mesh_damage, tg, start + first, peak, start + at);
            }
        }
        self.extend_branch(s);
    }

    /// The branch's most extreme temperature so far (max heating, min cooling).
    fn extend_branch(&self, s: &mut CoilState) {
        if self.kinetics.is_some() {
            let t = s.temperature_c;
            match s.branch.direction {
                Direction::Heating => s.branch.extreme_c = s.branch.extreme_c.max(t),
                Direction::Cooling => s.branch.extreme_c = s.branch.extreme_c.min(t),
            }
        }
    }
}

/// Records a passed limit: the first passage is kept, the peak raised.
fn record(slot: &mut Option<Exceedance>, limit_c: f64, first: f64, value: f64, at: f64) {
    match slot {
        Some(d) => {
            if value > d.peak_c {
                d.peak_c = value;
                d.peak_time_s = at;
            }
        }
        None => {
            *slot = Some(Exceedance {
                limit_c,
                first_time_s: first,
                peak_c: value,
                peak_time_s: at,
            });
        }
    }
}

/// When (from the step start) a value moving straight from `v0` to `v1` over `h` first
/// reaches `limit` (0 if it starts above).
fn crossing_time(v0: f64, v1: f64, limit: f64, h: f64) -> f64 {
    if v0 >= limit {
        return 0.0;
    }
    if v1 <= v0 {
        return h;
    }
    let t = h * (limit - v0) / (v1 - v0);
    if t.is_finite() { t.clamp(0.0, h) } else { h }
}

/// Maximum of a function that rises then falls on `[0, h]` (golden section) and where: the
/// place to 1e-7 of the step, so the value to ≈ 1e-14 of its curvature scale (the value is
/// flat at the maximum).
fn golden_max(f: &dyn Fn(f64) -> f64, h: f64) -> (f64, f64) {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (0.0, h);
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..50 {
        if f1 > f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2);
        }
        if b - a <= 1e-7 * h.max(1e-300) {
            break;
        }
    }
    let t = 0.5 * (a + b);
    (f(t), t)
}

/// First time in `[0, until]` at which a function starting below `limit` reaches it
/// (bisection; `until` if it does not).
fn passage(f: &dyn Fn(f64) -> f64, limit: f64, until: f64) -> f64 {
    if f(until) < limit {
        return until;
    }
    let (mut a, mut b) = (0.0, until);
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if f(m) >= limit {
            b = m;
        } else {
            a = m;
        }
    }
    b
}
