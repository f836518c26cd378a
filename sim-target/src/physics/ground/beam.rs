//! The tube lying on the ground: an Euler–Bernoulli beam on a tensionless elastic foundation.
//!
//! The braided tube is a floppy beam (bending stiffness `EI`) carrying its own weight. Its
//! axis height `y(z)` and the mesh's radius profile `r(z)` put the tube's underside at
//! `y − r`; where that would go below the ground the mesh is squeezed against it with the
//! contact stiffness `k_f` per unit length (the mesh's radial stiffness), and nowhere does the
//! ground pull. The equilibrium minimises the convex energy
//!
//! ```text
//! E(q) = ½·qᵀ·K·q + Σⱼ Wⱼ·yⱼ + ½·Σⱼ kⱼ·max(0, rⱼ − yⱼ)²
//! ```
//!
//! over the nodal heights and slopes `q = (yⱼ, θⱼ)`: `K` the Hermite-cubic beam stiffness
//! ([`ELEMENTS_PER_SEGMENT`] elements per segment), `Wⱼ` the lumped weight (each segment
//! carries `W/n` spread over its length: mesh, coil and magnet alike), `kⱼ` the foundation's
//! share of the node. Newton's method with the contact set of the last iterate (a
//! semi-smooth Newton step, exact where the set does not change) and a backtracking line
//! search on `E` converges in a few iterations, warm-started from the last solution. A
//! segment's normal load is the ground's push over its elements.
//!
//! What comes out: a narrow segment between two wide ones lifts off when the tube cannot sag
//! that far over its span; a narrow end segment droops onto the ground (a 40 mm cantilever of
//! the paper's tube sags ≈ 3 mm under its own weight); segments of nearly equal radius share
//! the weight by their own weight, not by their radius.

/// Beam elements per segment (Hermite cubics: exact for nodal loads, the weight lumped). The
/// contact edge moves along a segment, so the locomotion converges slowly with it: paper short
/// wave 0.56 / 0.96 / 1.12 / 1.18 mm/s at 4 / 8 / 16 / 32 (≈ 1.24 extrapolated); 16 is within
/// ≈ 10 % at a quarter of 32's cost.
pub const ELEMENTS_PER_SEGMENT: usize = 16;

/// Newton iterations before the solve gives up (keeps the last iterate).
const MAX_ITERATIONS: usize = 60;

/// Scratch and warm start of the beam solve.
#[derive(Debug, Clone, Default)]
pub struct Beam {
    /// Nodal unknowns (y, θ) interleaved, warm start.
    q: Vec<f64>,
    /// Banded matrix, upper band rows `band[i][k] = H[i][i + k]`, k = 0..=3.
    band: Vec<[f64; 4]>,
    grad: Vec<f64>,
    step: Vec<f64>,
    trial: Vec<f64>,
    node_r: Vec<f64>,
    node_k: Vec<f64>,
    node_w: Vec<f64>,
    elem_h: Vec<f64>,
    /// Newton iterations of the last solve.
    pub iterations: usize,
}

impl Beam {
    /// Makes `self` a copy of `source`, reusing its buffers (no allocation once the sizes
    /// match).
    pub fn copy_from(&mut self, source: &Beam) {
        let Beam {
            q,
            band,
            grad,
            step,
            trial,
            node_r,
            node_k,
            node_w,
            elem_h,
            iterations,
        } = source;
        self.q.clone_from(q);
        self.band.clone_from(band);
        self.grad.clone_from(grad);
        self.step.clone_from(step);
        self.trial.clone_from(trial);
        self.node_r.clone_from(node_r);
        self.node_k.clone_from(node_k);
        self.node_w.clone_from(node_w);
        self.elem_h.clone_from(elem_h);
        self.iterations = *iterations;
    }

    /// Normal loads (`loads[i]`, N) of `n` segments of radii `radii` and lengths `lengths`
    /// carrying `weight_n` in all, with bending stiffness `ei` (N·m²) and contact stiffness
    /// `k_segment` (N/m of squeeze per segment).
    pub fn loads(
        &mut self,
        (radii, lengths): (&[f64], &[f64]),
        (weight_n, ei, k_segment): (f64, f64, f64),
        loads: &mut [f64],
    ) {
        let n = radii.len().min(lengths.len()).min(loads.len());
        if n == 0 {
            return;
        }
        let e = ELEMENTS_PER_SEGMENT;
        let elems = n * e;
        let nodes = elems + 1;
        let dofs = 2 * nodes;
        self.elem_h.clear();
        self.node_r.clear();
        self.node_k.clear();
        self.node_w.clear();
        self.node_r.resize(nodes, 0.0);
        self.node_k.resize(nodes, 0.0);
        self.node_w.resize(nodes, 0.0);
        let per_elem_w = weight_n / elems as f64;
        let per_end_k = 0.5 * k_segment / e as f64;
        for i in 0..n {
            let h = (lengths[i] / e as f64).max(1e-9);
            for m in 0..e {
                let j = i * e + m;
                self.elem_h.push(h);
                self.node_w[j] += 0.5 * per_elem_w;
                self.node_w[j + 1] += 0.5 * per_elem_w;
                self.node_k[j] += per_end_k;
                self.node_k[j + 1] += per_end_k;
                self.node_r[j] = if m == 0 && i > 0 {
                    // the one-row transition of the rhombus chain, centred on the border
                    0.5 * (radii[i - 1] + radii[i])
                } else {
                    radii[i]
                };
            }
        }
        self.node_r[elems] = radii[n - 1];
        if self.q.len() != dofs {
            self.q.clear();
            self.q.resize(dofs, 0.0);
            for j in 0..nodes {
                // start with every node pressed by its own weight
                self.q[2 * j] = self.node_r[j] - self.node_w[j] / self.node_k[j].max(1e-12);
            }
        }
        self.grad.resize(dofs, 0.0);
        self.step.resize(dofs, 0.0);
        self.trial.resize(dofs, 0.0);
        self.band.resize(dofs, [0.0; 4]);
        let scale = weight_n.abs().max(1e-12);
        self.iterations = 0;
        for it in 0..MAX_ITERATIONS {
            self.iterations = it + 1;
            let e0 = self.gradient(ei);
            let gmax = self.grad.iter().fold(0.0_f64, |a, g| a.max(g.abs()));
            if gmax <= 1e-9 * scale {
                break;
            }
            self.assemble(ei);
            if !self.factor_and_solve() {
                break;
            }
            let slope: f64 = self.grad.iter().zip(&self.step).map(|(g, s)| g * s).sum();
            if slope >= 0.0 {
                break;
            }
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..40 {
                for k in 0..dofs {
                    self.trial[k] = self.q[k] + alpha * self.step[k];
                }
                if self.energy(ei, &self.trial) <= e0 + 1e-4 * alpha * slope {
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                break;
            }
            std::mem::swap(&mut self.q, &mut self.trial);
            let moved = alpha * self.step.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
            if moved < 1e-15 {
                // the energy no longer resolves the step: converged to rounding
                break;
            }
        }
        for (i, load) in loads.iter_mut().enumerate().take(n) {
            let mut sum = 0.0;
            for m in 0..e {
                let j = i * e + m;
                for node in [j, j + 1] {
                    sum += per_end_k * (self.node_r[node] - self.q[2 * node]).max(0.0);
                }
            }
            *load = sum;
        }
    }

    /// Energy at `q`.
    fn energy(&self, ei: f64, q: &[f64]) -> f64 {
        let mut e = 0.0;
        for (el, &h) in self.elem_h.iter().enumerate() {
            let u = [q[2 * el], q[2 * el + 1], q[2 * el + 2], q[2 * el + 3]];
            let k = element(ei, h);
            for a in 0..4 {
                for b in 0..4 {
                    e += 0.5 * u[a] * k[a][b] * u[b];
                }
            }
        }
        for j in 0..self.node_r.len() {
            let y = q[2 * j];
            let pen = (self.node_r[j] - y).max(0.0);
            e += self.node_w[j] * y + 0.5 * self.node_k[j] * pen * pen;
        }
        e
    }

    /// Fills `grad` at the current `q`; returns the energy.
    #[allow(clippy::needless_range_loop)]
    fn gradient(&mut self, ei: f64) -> f64 {
        self.grad.iter_mut().for_each(|g| *g = 0.0);
        for (el, &h) in self.elem_h.iter().enumerate() {
            let k = element(ei, h);
            for a in 0..4 {
                let mut s = 0.0;
                for (b, kab) in k[a].iter().enumerate() {
                    s += kab * self.q[2 * el + b];
                }
                self.grad[2 * el + a] += s;
            }
        }
        for j in 0..self.node_r.len() {
            let pen = (self.node_r[j] - self.q[2 * j]).max(0.0);
            self.grad[2 * j] += self.node_w[j] - self.node_k[j] * pen;
        }
        self.energy(ei, &self.q)
    }

    /// Hessian on the current contact set (inactive nodes get a vanishing spring so the
    /// rigid modes stay invertible; the line search keeps the step a descent).
    #[allow(clippy::needless_range_loop)]
    fn assemble(&mut self, ei: f64) {
        self.band.iter_mut().for_each(|r| *r = [0.0; 4]);
        for (el, &h) in self.elem_h.iter().enumerate() {
            let k = element(ei, h);
            for a in 0..4 {
                for b in a..4 {
                    self.band[2 * el + a][b - a] += k[a][b];
                }
            }
        }
        for j in 0..self.node_r.len() {
            let active = self.node_r[j] - self.q[2 * j] > 0.0;
            self.band[2 * j][0] += self.node_k[j] * if active { 1.0 } else { 1e-6 };
        }
    }

    /// Banded Cholesky of `band` and `step = −H⁻¹·grad`; false if not positive definite.
    fn factor_and_solve(&mut self) -> bool {
        let n = self.band.len();
        const B: usize = 3;
        for i in 0..n {
            // L stored in band transposed: band[i][k] = L[i + k][i] after factoring
            let mut d = self.band[i][0];
            for k in 1..=B.min(i) {
                let l = self.band[i - k][k];
                d -= l * l;
            }
            if !(d.is_finite() && d > 0.0) {
                return false;
            }
            let d = d.sqrt();
            self.band[i][0] = d;
            for k in 1..=B {
                if i + k >= n {
                    break;
                }
                let mut s = self.band[i][k];
                for m in 1..=B {
                    if m > i || k + m > B {
                        break;
                    }
                    s -= self.band[i - m][m] * self.band[i - m][k + m];
                }
                self.band[i][k] = s / d;
            }
        }
        // forward: L·z = −g
        for i in 0..n {
            let mut s = -self.grad[i];
            for k in 1..=B.min(i) {
                s -= self.band[i - k][k] * self.step[i - k];
            }
            self.step[i] = s / self.band[i][0];
        }
        // backward: Lᵀ·x = z
        for i in (0..n).rev() {
            let mut s = self.step[i];
            for k in 1..=B {
                if i + k >= n {
                    break;
                }
                s -= self.band[i][k] * self.step[i + k];
            }
            self.step[i] = s / self.band[i][0];
        }
        self.step.iter().all(|s| s.is_finite())
    }
}

/// Hermite-cubic beam element stiffness for (y₁, θ₁, y₂, θ₂).
fn element(ei: f64, h: f64) -> [[f64; 4]; 4] {
    let c = ei / (h * h * h);
    let (h1, h2) = (6.0 * h * c, h * h * c);
    [
        [12.0 * c, h1, -12.0 * c, h1],
        [h1, 4.0 * h2, -h1, 2.0 * h2],
        [-12.0 * c, -h1, 12.0 * c, -h1],
        [h1, 2.0 * h2, -h1, 4.0 * h2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_segments_carry_their_own_weight() {
        let mut b = Beam::default();
        let mut loads = [0.0; 5];
        b.loads((&[0.011; 5], &[0.04; 5]), (0.05, 2.5e-5, 300.0), &mut loads);
        let total: f64 = loads.iter().sum();
        assert!((total - 0.05).abs() < 1e-8, "{loads:?}");
        for l in loads {
            assert!((l - 0.01).abs() < 1e-6, "{loads:?}");
        }
    }

    #[test]
    fn a_narrow_middle_segment_lifts_off_and_a_narrow_end_droops() {
        let mut b = Beam::default();
        let mut loads = [0.0; 5];
        let r = [0.011, 0.011, 0.009, 0.011, 0.011];
        b.loads((&r, &[0.04; 5]), (0.05, 2.5e-5, 300.0), &mut loads);
        assert!((loads.iter().sum::<f64>() - 0.05).abs() < 1e-8, "{loads:?}");
        assert!(b.iterations < 20, "{}", b.iterations);
        assert!(loads[2] < 1e-4, "{loads:?}");
        let r = [0.009, 0.011, 0.011, 0.011, 0.011];
        b.loads((&r, &[0.04; 5]), (0.05, 2.5e-5, 300.0), &mut loads);
        assert!(loads[0] > 1e-3, "{loads:?}");
        // a stiff tube stands on its wide segments only
        b.loads((&r, &[0.04; 5]), (0.05, 2.5e-1, 300.0), &mut loads);
        assert!(loads[0] < 1e-6, "{loads:?}");
    }
}
