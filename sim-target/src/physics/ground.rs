//! Ground contact: normal load shared by the expanded segments, Coulomb friction and slip.
//!
//! **Normal load.** The body rests on its widest segments: segment `i` presses on the ground
//! with `Nᵢ = k_c·max(0, rᵢ − h)`, where the common axis height `h` is set by
//! `Σ Nᵢ = W` (the robot's weight). A contracted segment lifts off; segments of nearly equal
//! radius share the load.
//!
//! **Quasi-static friction.** At mm/s, inertia is negligible, so the friction forces on the
//! segments balance at every instant: `Σ fᵢ = 0` with `fᵢ ∈ −μ·Nᵢ·Sign(vᵢ)`. That is the
//! stationarity condition of the frictional dissipation `Σ μ·Nᵢ·|vᵢ|`, and with
//! `vᵢ = v + ċᵢ` (`ċᵢ`: segment centre velocity relative to the head from the length changes)
//! the body velocity `v` is a weighted median of `−ċᵢ` with weights `Nᵢ`. Per step the same is
//! done with displacements. Anchors that do not sit at the median slip. μ cancels out of the
//! translation (it scales all weights); it is kept for the friction-force truth.
//! Ties (the cumulative weight hitting exactly half) take the midpoint of the tied interval.

/// Ground contact state.
#[derive(Debug, Clone)]
pub struct Ground {
    weight_n: f64,
    contact_k: f64,
    /// Friction coefficient.
    pub friction_coefficient: f64,
    /// Head position (m).
    pub head_position_m: f64,
    /// Normal loads (N).
    pub loads: Vec<f64>,
    /// Cumulative slip distance of every segment (m): |vᵢ| integrated.
    pub slip_m: Vec<f64>,
    centres: Vec<f64>,
    order: Vec<usize>,
    pairs: Vec<(f64, f64)>,
    mid_radii: Vec<f64>,
    deltas: Vec<f64>,
}

impl Ground {
    /// New contact state for `n` segments with the given lengths.
    pub fn new(n: usize, weight_n: f64, contact_k: f64, mu: f64, lengths: &[f64]) -> Ground {
        let mut g = Ground {
            weight_n,
            contact_k,
            friction_coefficient: mu,
            head_position_m: 0.0,
            loads: vec![0.0; n],
            slip_m: vec![0.0; n],
            centres: vec![0.0; n],
            order: (0..n).collect(),
            pairs: Vec::with_capacity(n),
            mid_radii: vec![0.0; n],
            deltas: vec![0.0; n],
        };
        relative_centres(lengths, &mut g.centres);
        g
    }

    /// Shares the weight among the segments of radii `radii` (fills `loads`).
    pub fn share_load(&mut self, radii: &[f64]) {
        let n = radii.len().min(self.loads.len());
        self.order.clear();
        self.order.extend(0..n);
        self.order
            .sort_unstable_by(|&a, &b| radii[b].total_cmp(&radii[a]));
        let w_over_k = self.weight_n / self.contact_k;
        let mut sum = 0.0;
        let mut h = radii
            .get(self.order.first().copied().unwrap_or(0))
            .copied()
            .unwrap_or(0.0);
        for m in 0..n {
            sum += radii[self.order[m]];
            let cand = (sum - w_over_k) / (m + 1) as f64;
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
            *load = self.contact_k * (radii[i] - h).max(0.0);
        }
    }

    /// Moves the body for the change from the previous lengths to `lengths` (radii before and
    /// after for the load share at mid-step). Returns the head displacement (m).
    #[allow(clippy::needless_range_loop)]
    pub fn update(&mut self, lengths: &[f64], radii_before: &[f64], radii_after: &[f64]) -> f64 {
        let n = lengths.len().min(self.centres.len());
        for i in 0..n {
            self.mid_radii[i] = 0.5 * (radii_before[i] + radii_after[i]);
        }
        let mid = std::mem::take(&mut self.mid_radii);
        self.share_load(&mid);
        self.mid_radii = mid;
        // Δcᵢ and the weighted median of −Δcᵢ.
        self.pairs.clear();
        let mut acc = 0.0;
        let mut total_w = 0.0;
        for i in 0..n {
            let new_c = -(acc + 0.5 * lengths[i]);
            acc += lengths[i];
            let dc = new_c - self.centres[i];
            self.centres[i] = new_c;
            self.deltas[i] = -dc;
            self.pairs.push((-dc, self.loads[i]));
            total_w += self.loads[i];
        }
        let dx = weighted_median(&mut self.pairs, total_w);
        for i in 0..n {
            if self.loads[i] > 0.0 {
                self.slip_m[i] += (dx - self.deltas[i]).abs();
            }
        }
        self.head_position_m += dx;
        dx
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
