//! Ground contact: normal loads from the body's weight and shape, Coulomb friction with a
//! finite μ, the drag of the trailing leads, and slip.
//!
//! **Normal load.** The tube lies on the ground as a floppy beam ([`beam`]): an
//! Euler–Bernoulli beam of bending stiffness `EI` (`ground.bending_stiffness_n_m2`, from the
//! braid's strands) carrying each segment's weight `W/n` over its length, on a tensionless
//! foundation whose stiffness is the mesh's own radial stiffness
//! (`ground.contact_stiffness_n_m` per segment). The underside follows each segment's radius
//! (the rhombus chain's one-row transition centred on the borders). A segment's normal load is
//! what the ground pushes over its length. No radius threshold or load share is imposed: a
//! narrow segment between two wide ones lifts off when the tube cannot sag that far over its
//! span, a narrow end droops onto the ground (a 40 mm end of the paper's tube sags ≈ 3 mm
//! under its own weight), and segments of nearly equal radius carry about their own weight.
//!
//! **Quasi-static friction.** At mm/s, inertia is negligible, so the horizontal forces on the
//! body balance at every instant: `Σ fᵢ + f_t = 0` with Coulomb friction
//! `fᵢ ∈ −μ·Nᵢ·Sign(vᵢ)` at every segment and the leads' drag `f_t ∈ −F_t·H(v_t)` at the tail
//! (`H` the one-sided sign: the leads resist being dragged forward and go slack when pushed
//! back). That is the stationarity condition of the dissipation
//! `Σ μ·Nᵢ·|vᵢ| + F_t·max(0, v_t)`; with `vᵢ = v + ċᵢ` (`ċᵢ` the segment centre's velocity
//! relative to the head from the length changes) and `v_t = v` (the tendons keep the tail a
//! fixed length behind the head), the body velocity `v` minimises a convex piecewise-linear
//! function: a weighted median of `−ċᵢ` with weights `μ·Nᵢ`, shifted by the drag. Per step the
//! same is done with displacements. Anchors that do not sit at the minimiser slip.
//!
//! **Friction can run out**: the anchors hold the body against the leads only while the load
//! they carry, times μ, exceeds the drag. With μ·W ≤ F_t nothing moves forward (the leads
//! win), and segments that carry too little load slip back whenever the wave pushes them. Without
//! leads (`F_t = 0`) μ scales every weight and cancels out of the translation, as for any
//! quasi-static Coulomb contact. Ties (the slope of the dissipation exactly 0 over an
//! interval) take the interval's midpoint.

/// Bisection depth of an anchor change inside one step (2⁻¹² of the step).
const MAX_EVENT_DEPTH: u32 = 12;

pub mod beam;

use crate::scene::{GroundSpec, LoadModel};

/// Ground contact state.
#[derive(Debug, Clone)]
pub struct Ground {
    weight_n: f64,
    contact_k: f64,
    load_model: LoadModel,
    bending_ei: f64,
    foundation_k: f64,
    beam: beam::Beam,
    order: Vec<usize>,
    /// Rest length of a segment (the contact length `k_c` is given per).
    rest_length_m: f64,
    /// Friction coefficient.
    pub friction_coefficient: f64,
    /// Drag of the trailing leads (N).
    pub tether_drag_n: f64,
    /// Head position (m).
    pub head_position_m: f64,
    /// Normal loads (N).
    pub loads: Vec<f64>,
    /// Cumulative slip distance of every segment (m): |vᵢ| integrated.
    pub slip_m: Vec<f64>,
    centres: Vec<f64>,
    mid_radii: Vec<f64>,
    mid_lengths: Vec<f64>,
    /// Lengths at the end of the last step (the next step's start).
    lengths_now: Vec<f64>,
    /// Lengths at the end of the step being taken.
    lengths_end: Vec<f64>,
    deltas: Vec<f64>,
    /// Radii the current `loads` were shared for (reused as the next step's start).
    load_radii: Vec<f64>,
    end_loads: Vec<f64>,
    by_delta: Vec<usize>,
}

impl Ground {
    /// New contact state for `n` segments with the given lengths.
    pub fn new(n: usize, spec: &GroundSpec, lengths: &[f64]) -> Ground {
        let mut g = Ground {
            weight_n: spec.body_weight_n,
            contact_k: spec.contact_stiffness_n_m,
            load_model: spec.load_model,
            bending_ei: spec.bending_stiffness_n_m2,
            foundation_k: spec.foundation_stiffness_n_m,
            beam: beam::Beam::default(),
            order: (0..n).collect(),
            rest_length_m: if lengths.is_empty() {
                1.0
            } else {
                lengths.iter().sum::<f64>() / lengths.len() as f64
            },
            friction_coefficient: spec.friction_coefficient,
            tether_drag_n: spec.tether_drag_n,
            head_position_m: 0.0,
            loads: vec![0.0; n],
            slip_m: vec![0.0; n],
            centres: vec![0.0; n],
            mid_radii: vec![0.0; n],
            mid_lengths: vec![0.0; n],
            lengths_now: lengths.to_vec(),
            lengths_end: lengths.to_vec(),
            deltas: vec![0.0; n],
            load_radii: vec![f64::NAN; n],
            end_loads: vec![0.0; n],
            by_delta: Vec::with_capacity(n),
        };
        relative_centres(lengths, &mut g.centres);
        g
    }

    /// Makes `self` a copy of `source`, reusing its buffers (no allocation once the sizes
    /// match): a scratch ground to move along a reading's radii.
    pub fn copy_from(&mut self, source: &Ground) {
        let Ground {
            weight_n,
            contact_k,
            load_model,
            bending_ei,
            foundation_k,
            beam,
            order,
            rest_length_m,
            friction_coefficient,
            tether_drag_n,
            head_position_m,
            loads,
            slip_m,
            centres,
            mid_radii,
            mid_lengths,
            lengths_now,
            lengths_end,
            deltas,
            load_radii,
            end_loads,
            by_delta,
        } = source;
        self.weight_n = *weight_n;
        self.contact_k = *contact_k;
        self.load_model = *load_model;
        self.bending_ei = *bending_ei;
        self.foundation_k = *foundation_k;
        self.beam.copy_from(beam);
        self.order.clone_from(order);
        self.rest_length_m = *rest_length_m;
        self.friction_coefficient = *friction_coefficient;
        self.tether_drag_n = *tether_drag_n;
        self.head_position_m = *head_position_m;
        self.loads.clone_from(loads);
        self.slip_m.clone_from(slip_m);
        self.centres.clone_from(centres);
        self.mid_radii.clone_from(mid_radii);
        self.mid_lengths.clone_from(mid_lengths);
        self.lengths_now.clone_from(lengths_now);
        self.lengths_end.clone_from(lengths_end);
        self.deltas.clone_from(deltas);
        self.load_radii.clone_from(load_radii);
        self.end_loads.clone_from(end_loads);
        self.by_delta.clone_from(by_delta);
    }

    /// Shares the weight among the segments of radii `radii` and lengths `lengths` (fills
    /// `loads`) by the scene's load model.
    pub fn share_load(&mut self, radii: &[f64], lengths: &[f64]) {
        match self.load_model {
            LoadModel::Rigid => self.share_rigid(radii, lengths),
            LoadModel::Beam => self.beam.loads(
                (radii, lengths),
                (self.weight_n, self.bending_ei, self.foundation_k),
                &mut self.loads,
            ),
        }
        for (lr, &r) in self.load_radii.iter_mut().zip(radii) {
            *lr = r;
        }
    }

    /// The rigid-axis load model: `Nᵢ = k_c·(lᵢ/l₀)·max(0, rᵢ − h)`, `Σ Nᵢ = W`.
    fn share_rigid(&mut self, radii: &[f64], lengths: &[f64]) {
        let n = radii.len().min(self.loads.len()).min(lengths.len());
        if self.order.len() != n {
            self.order.clear();
            self.order.extend(0..n);
        }
        // widest first; the radii move little between two calls, so the previous order is
        // nearly sorted and an insertion sort is linear
        insertion_sort_by(&mut self.order, |a, b| radii[b].total_cmp(&radii[a]));
        let w_over_k = self.weight_n / self.contact_k;
        let weight = |i: usize| lengths[i] / self.rest_length_m;
        let (mut sum, mut sum_w) = (0.0, 0.0);
        let mut h = radii
            .get(self.order.first().copied().unwrap_or(0))
            .copied()
            .unwrap_or(0.0);
        for m in 0..n {
            let i = self.order[m];
            sum += weight(i) * radii[i];
            sum_w += weight(i);
            let cand = (sum - w_over_k) / sum_w;
            let next = if m + 1 < n {
                radii[self.order[m + 1]]
            } else {
                f64::NEG_INFINITY
            };
            h = cand;
            if cand >= next {
                break;
            }
        }
        for (i, load) in self.loads.iter_mut().enumerate().take(n) {
            *load = self.contact_k * (lengths[i] / self.rest_length_m) * (radii[i] - h).max(0.0);
        }
    }

    /// Moves the body for the change from the previous lengths to `lengths` (radii before and
    /// after the step). Returns the head displacement (m).
    ///
    /// Within the step the radii and the segment centres are taken as linear in time. The body
    /// then moves with the anchor the weighted median picks, a piecewise-constant choice: where
    /// the pick at the two ends of a sub-interval agrees, that sub-interval is exact; where it
    /// differs, the sub-interval is bisected (to 2⁻¹² of the step) so a change of anchor — a
    /// friction event — is landed on rather than smeared over the whole step. This keeps the
    /// translation independent of the outer step size, which only needs to resolve the
    /// mechanics.
    #[allow(clippy::needless_range_loop)]
    pub fn update(&mut self, lengths: &[f64], radii_before: &[f64], radii_after: &[f64]) -> f64 {
        let n = lengths
            .len()
            .min(self.centres.len())
            .min(radii_before.len())
            .min(radii_after.len())
            .min(self.lengths_end.len());
        self.lengths_end[..n].copy_from_slice(&lengths[..n]);
        // −Δcᵢ: each segment's displacement relative to the head over the step.
        let mut acc = 0.0;
        for i in 0..n {
            let new_c = -(acc + 0.5 * lengths[i]);
            acc += lengths[i];
            self.deltas[i] = -(new_c - self.centres[i]);
            self.centres[i] = new_c;
        }
        // The values (−Δcᵢ) are fixed over the step, only the weights change: sort them once.
        self.by_delta.clear();
        self.by_delta.extend(0..n);
        let deltas = &self.deltas;
        self.by_delta
            .sort_unstable_by(|&a, &b| deltas[a].total_cmp(&deltas[b]));
        let mut dx = 0.0;
        // The loads of the previous step's end are this step's start (no re-share).
        let va = if self.load_radii.get(..n) == radii_before.get(..n) {
            self.median_of_loads(n)
        } else {
            self.median_at(0.0, radii_before, radii_after, n)
        };
        let vb = self.median_at(1.0, radii_before, radii_after, n);
        self.end_loads.copy_from_slice(&self.loads);
        let mut stack = [(0.0_f64, 1.0_f64, va, vb, 0u32); 32];
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let (a, b, va, vb, depth) = stack[top];
            if va == vb {
                dx += (b - a) * va;
                continue;
            }
            let mid = 0.5 * (a + b);
            let vm = self.median_at(mid, radii_before, radii_after, n);
            if depth >= MAX_EVENT_DEPTH || top + 2 > stack.len() {
                // Switch located to within (b − a): take the midpoint's anchor there.
                dx += (b - a) * vm;
                continue;
            }
            stack[top] = (a, mid, va, vm, depth + 1);
            stack[top + 1] = (mid, b, vm, vb, depth + 1);
            top += 2;
        }
        // Loads at the end of the step (truth), slip with the step's anchor displacement.
        std::mem::swap(&mut self.loads, &mut self.end_loads);
        for (lr, &r) in self.load_radii.iter_mut().zip(radii_after) {
            *lr = r;
        }
        for i in 0..n {
            if self.loads[i] > 0.0 {
                self.slip_m[i] += (dx - self.deltas[i]).abs();
            }
        }
        self.head_position_m += dx;
        let m = n.min(self.lengths_now.len());
        self.lengths_now[..m].copy_from_slice(&lengths[..m]);
        dx
    }

    /// Weighted median of −Δcᵢ with the loads at fraction `s` of the step (radii linear).
    fn median_at(&mut self, s: f64, before: &[f64], after: &[f64], n: usize) -> f64 {
        for i in 0..n {
            let l_end = self.lengths_end[i];
            let l0 = self.lengths_now[i];
            (self.mid_radii[i], self.mid_lengths[i]) = if s >= 1.0 {
                (after[i], l_end)
            } else {
                (
                    before[i] + s * (after[i] - before[i]),
                    l0 + s * (l_end - l0),
                )
            };
        }
        let (radii, lengths) = (
            std::mem::take(&mut self.mid_radii),
            std::mem::take(&mut self.mid_lengths),
        );
        self.share_load(&radii[..n], &lengths[..n]);
        (self.mid_radii, self.mid_lengths) = (radii, lengths);
        self.median_of_loads(n)
    }

    /// The displacement that balances the friction of the current `loads` and the leads' drag
    /// (the minimiser of `Σ μ·Nᵢ·|v − dᵢ| + F_t·max(0, v)` with `dᵢ = −Δcᵢ`, values pre-sorted
    /// in `by_delta`; the same rule as [`weighted_median`] without leads).
    fn median_of_loads(&mut self, n: usize) -> f64 {
        let mu = self.friction_coefficient;
        let drag = self.tether_drag_n;
        let total_w: f64 = mu * self.loads.iter().take(n).sum::<f64>();
        if n == 0 || total_w + drag <= 0.0 {
            return 0.0;
        }
        let tol = 1e-12 * (total_w + drag);
        let order = &self.by_delta;
        let (loads, deltas) = (&self.loads, &self.deltas);
        // Walk the breakpoints (the dᵢ and the leads' 0) in order; the slope right of a point
        // p is Σ_{dᵢ ≤ p} wᵢ − Σ_{dᵢ > p} wᵢ + F_t·[p ≥ 0].
        let mut slope = -total_w;
        let mut drag_pending = drag > 0.0;
        let mut k = 0usize;
        loop {
            let p = match (order.get(k).map(|&i| deltas[i]), drag_pending) {
                (Some(d), true) => d.min(0.0),
                (Some(d), false) => d,
                (None, true) => 0.0,
                (None, false) => break,
            };
            while let Some(&i) = order.get(k) {
                if deltas[i] != p {
                    break;
                }
                slope += 2.0 * mu * loads[i];
                k += 1;
            }
            if drag_pending && p == 0.0 {
                slope += drag;
                drag_pending = false;
            }
            if slope > tol {
                return p;
            }
            if slope >= -tol {
                // flat up to the next breakpoint with weight: take the midpoint
                let mut next = order[k..]
                    .iter()
                    .find(|&&j| loads[j] > 0.0)
                    .map(|&j| deltas[j]);
                if drag_pending {
                    next = Some(next.map_or(0.0, |d| d.min(0.0)));
                }
                return 0.5 * (p + next.unwrap_or(p));
            }
        }
        order.last().map(|&i| deltas[i]).unwrap_or(0.0)
    }

    /// Segment centre positions (absolute, m).
    pub fn centre_position(&self, i: usize) -> f64 {
        self.head_position_m + self.centres.get(i).copied().unwrap_or(0.0)
    }
}

/// Centres relative to the head: cᵢ = −(Σ_{j<i} lⱼ + lᵢ/2).
fn relative_centres(lengths: &[f64], out: &mut [f64]) {
    let mut acc = 0.0;
    for (c, &l) in out.iter_mut().zip(lengths) {
        *c = -(acc + 0.5 * l);
        acc += l;
    }
}

/// Sorts `v` by `cmp` in place, stably: linear on input that is sorted already or nearly so.
fn insertion_sort_by<T: Copy>(v: &mut [T], mut cmp: impl FnMut(T, T) -> std::cmp::Ordering) {
    for i in 1..v.len() {
        let x = v[i];
        let mut j = i;
        while j > 0 && cmp(v[j - 1], x) == std::cmp::Ordering::Greater {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = x;
    }
}

/// Weighted median of `(value, weight)` pairs (sorts in place); midpoint on exact ties;
/// 0 if the total weight is zero.
pub fn weighted_median(pairs: &mut [(f64, f64)], total_w: f64) -> f64 {
    if pairs.is_empty() || total_w <= 0.0 {
        return 0.0;
    }
    pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let half = 0.5 * total_w;
    let mut cum = 0.0;
    for k in 0..pairs.len() {
        cum += pairs[k].1;
        if cum > half * (1.0 + 1e-12) {
            return pairs[k].0;
        }
        if cum >= half * (1.0 - 1e-12) {
            // Tie: any value in [v_k, v_next] balances; take the midpoint to the next weighted.
            let next = pairs[k + 1..]
                .iter()
                .find(|p| p.1 > 0.0)
                .map(|p| p.0)
                .unwrap_or(pairs[k].0);
            return 0.5 * (pairs[k].0 + next);
        }
    }
    pairs.last().map(|p| p.0).unwrap_or(0.0)
}
