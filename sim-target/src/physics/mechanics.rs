//! Quasi-static segment mechanics: coil spring, mesh, tendons (paper eqs. 2–5, Fig. 8).
//!
//! Each segment is one mechanical degree of freedom, its radius `r`; its length follows from
//! the mesh relation `A·r² + l² = b²` (eq. 2). The coil (wrapped `w` times around the
//! circumference, length `x = 2π·w·r`) is a tension-only spring whose free length and stiffness
//! depend on the martensite fraction ξ (spring formulas of physics.md):
//!
//! ```text
//! k(ξ) = G(ξ)·d⁴/(8·D³·n),  1/G = ξ/G_M + (1 − ξ)/G_A      (Reuss mix)
//! x_free(ξ) = x_A + ξ·s_L,  s_L = π·n·D²·γ_L/d               (transformation stroke)
//! F = k(ξ)·max(0, x − x_free(ξ))                              (C¹-smoothed at slack)
//! ```
//!
//! The mesh resists radial deformation about its annealed radius with stiffness `k_m`,
//! hardening cubically towards braid jamming when it expands (scale `Δ_j`): with `u = r − r₀`,
//! the segment's generalised force is `Uᵢ′(r) = k_m·u·(1 + (max(u, 0)/Δ_j)²) + 2π·w·F`.
//!
//! **Tendons** make `Σ lᵢ = L_total` an equality constraint with a Lagrange multiplier, the
//! tendon tension `T`: stationarity of `Σ Uᵢ + T·(Σ lᵢ − L)` gives
//! `Uᵢ′(rᵢ) − T·A·rᵢ/lᵢ = 0` and `Σ lᵢ = L`. This bordered (arrow-shaped) system is solved by
//! Newton's method each step, with the Schur complement on the border (O(n), no allocation);
//! a test cross-checks one Newton step against a dense nalgebra LU of the full KKT matrix.
//! Non-convergence and loss of axial stiffness (snap-through) are reported as errors.
//!
//! **Why quasi-static:** the mechanics' own time scales (coil + segment inertia 7–17 ms,
//! physics.md) are far below the thermal ones (0.2 s heating, ≈ 2 s cooling) and the robot
//! moves at mm/s, so inertia carries a negligible share of the force balance; solving the
//! equilibrium each step removes that stiffness instead of integrating it.

use crate::scene::{CoilSpec, MeshSpec, WireSpec};

/// Why the mechanics could not be solved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MechanicsFailure {
    /// Newton did not converge within the cap.
    NoConvergence {
        /// Iterations used.
        iterations: u32,
        /// Last constraint residual (m).
        residual_m: f64,
    },
    /// A segment lost its axial stiffness under the tendon load (snap-through).
    SnapThrough {
        /// Segment index.
        segment: usize,
    },
    /// A kinematic argument left its domain (length² < 0 or beyond fibre length).
    Domain {
        /// Segment index.
        segment: usize,
        /// What left its domain.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
}

/// Constants of one segment (all segments of a scene share them).
#[derive(Debug, Clone)]
pub struct SegmentModel {
    /// Rest radius r₀ (m).
    pub rest_radius_m: f64,
    /// Rest length l₀ (m).
    pub rest_length_m: f64,
    /// Mesh coefficient A of eq. 2.
    pub a_coef: f64,
    /// Fibre length² b² of eq. 2 (m²).
    pub b2: f64,
    mesh_k: f64,
    jam_m: f64,
    lever: f64,
    x_a: f64,
    stroke: f64,
    stiffness_base: f64,
    g_a: f64,
    g_m: f64,
    eps: f64,
    solid_length_m: f64,
    /// Rhombus rows per segment (eqs. 3–5).
    pub rows: f64,
    /// Angle between crossings θ (rad).
    pub theta: f64,
    /// Rhombus side e (m).
    pub side_m: f64,
}

impl SegmentModel {
    /// Builds the segment constants.
    pub fn new(mesh: &MeshSpec, coil: &CoilSpec, wire: &WireSpec) -> SegmentModel {
        let theta = 2.0 * std::f64::consts::PI / mesh.crossings;
        let rows = mesh.braid_turns * mesh.crossings;
        // Exact uniform-radius limit of eqs. 3–5: l² = (m·e)² − (2m·sin(θ/2))²·r².
        let a_coef = (2.0 * rows * (theta / 2.0).sin()).powi(2);
        let r0 = mesh.rest_radius_m;
        let l0 = mesh.rest_length_m;
        let b2 = a_coef * r0 * r0 + l0 * l0;
        let d = wire.diameter_m;
        let dm = wire.coil_mean_diameter_m;
        let turns = wire.length_m / (std::f64::consts::PI * dm);
        let x_rest = coil.wraps * 2.0 * std::f64::consts::PI * r0;
        SegmentModel {
            rest_radius_m: r0,
            rest_length_m: l0,
            a_coef,
            b2,
            mesh_k: mesh.radial_stiffness_n_m,
            jam_m: mesh.jam_scale_m,
            lever: 2.0 * std::f64::consts::PI * coil.wraps,
            x_a: coil.austenite_free_fraction * x_rest,
            stroke: std::f64::consts::PI * turns * dm * dm * coil.transformation_shear_strain / d,
            stiffness_base: d.powi(4) / (8.0 * dm.powi(3) * turns),
            g_a: coil.shear_modulus_austenite_pa,
            g_m: coil.shear_modulus_martensite_pa,
            eps: coil.slack_smoothing_m,
            solid_length_m: turns * d,
            rows,
            theta,
            side_m: b2.sqrt() / rows,
        }
    }

    /// Largest radius the fibre allows (l → 0).
    pub fn max_radius(&self) -> f64 {
        (self.b2 / self.a_coef).sqrt()
    }

    /// Fibre length b (m).
    pub fn fibre_length(&self) -> f64 {
        self.b2.sqrt()
    }

    /// Coil free length at fraction ξ (m).
    pub fn free_length(&self, xi: f64) -> f64 {
        self.x_a + xi * self.stroke
    }

    /// Coil solid length n·d (m).
    pub fn solid_length(&self) -> f64 {
        self.solid_length_m
    }

    /// Coil spring rate at fraction ξ (N/m).
    pub fn coil_stiffness(&self, xi: f64) -> f64 {
        let g = 1.0 / (xi / self.g_m + (1.0 - xi) / self.g_a);
        g * self.stiffness_base
    }

    /// Coil tension and its derivative with respect to r.
    pub fn coil_tension(&self, r: f64, xi: f64) -> (f64, f64) {
        let k = self.coil_stiffness(xi);
        let u = self.lever * r - self.free_length(xi);
        let e = self.eps;
        let (s, ds) = if u <= 0.0 {
            (0.0, 0.0)
        } else if u < e {
            (u * u / (2.0 * e), u / e)
        } else {
            (u - 0.5 * e, 1.0)
        };
        (k * s, k * ds * self.lever)
    }

    /// `U′(r)` and `U″(r)`: mesh with cubic hardening towards braid jamming, plus the coil.
    pub fn radial(&self, r: f64, xi: f64) -> (f64, f64) {
        let (f, df) = self.coil_tension(r, xi);
        let u = r - self.rest_radius_m;
        // Jamming hardens expansion only (fibres locking at a large braid angle).
        let q = u.max(0.0) / self.jam_m;
        (
            self.mesh_k * u * (1.0 + q * q) + self.lever * f,
            self.mesh_k * (1.0 + 3.0 * q * q) + self.lever * df,
        )
    }

    /// Length from radius (eq. 2), with tiny rounding overshoots clamped.
    pub fn length(&self, r: f64) -> Result<f64, (&'static str, f64)> {
        let l2 = self.b2 - self.a_coef * r * r;
        if l2 >= 0.0 {
            Ok(l2.sqrt())
        } else if l2 > -1e-12 * self.b2 {
            Ok(0.0)
        } else {
            Err(("mesh length² (b² − A·r²)", l2))
        }
    }

    /// Radius from length (eq. 2 inverted).
    pub fn radius(&self, l: f64) -> Result<f64, (&'static str, f64)> {
        let r2 = (self.b2 - l * l) / self.a_coef;
        if r2 >= 0.0 {
            Ok(r2.sqrt())
        } else if r2 > -1e-12 * self.b2 {
            Ok(0.0)
        } else {
            Err(("mesh radius² ((b² − l²)/A)", r2))
        }
    }

    /// Radius of a free segment (no tendon load) at fraction ξ: `U′(r) = 0`, by safeguarded
    /// Newton (U′ is strictly increasing).
    pub fn free_radius(&self, xi: f64) -> f64 {
        let r0 = self.rest_radius_m;
        if self.lever * r0 <= self.free_length(xi) {
            return r0;
        }
        // U′(r0) > 0 (coil taut); U′(r) < 0 once the coil is slack below r0.
        let mut hi = r0;
        let mut lo = (self.free_length(xi) / self.lever).min(r0);
        let mut r = self.free_length(xi) / self.lever + self.eps / self.lever;
        r = r.clamp(lo, hi);
        for _ in 0..100 {
            let (f, df) = self.radial(r, xi);
            if f > 0.0 {
                hi = r;
            } else {
                lo = r;
            }
            if f.abs() <= 1e-13 * self.mesh_k * r0 {
                return r;
            }
            let mut next = r - f / df;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - r).abs() <= 1e-16 * r0 {
                return next;
            }
            r = next;
        }
        r
    }
}

/// The mechanics of all segments.
#[derive(Debug, Clone)]
pub struct Mechanics {
    /// Segment constants.
    pub model: SegmentModel,
    /// Tendon length if the tendons are simulated.
    pub tendon_length_m: Option<f64>,
    /// Radii (m).
    pub radii: Vec<f64>,
    /// Lengths (m).
    pub lengths: Vec<f64>,
    /// Tendon tension (N); 0 without tendons.
    pub tension_n: f64,
    tol: f64,
    max_iter: u32,
    diag: Vec<f64>,
    border: Vec<f64>,
    resid: Vec<f64>,
}

impl Mechanics {
    /// Builds the mechanics of `n` segments at rest.
    pub fn new(
        model: SegmentModel,
        n: usize,
        tendon_length_m: Option<f64>,
        tol: f64,
        max_iter: u32,
    ) -> Mechanics {
        let r0 = model.rest_radius_m;
        let l0 = model.rest_length_m;
        let tendon_length_m = tendon_length_m.map(|l| l.max(0.0));
        Mechanics {
            model,
            tendon_length_m,
            radii: vec![r0; n],
            lengths: vec![l0; n],
            tension_n: 0.0,
            tol,
            max_iter,
            diag: vec![0.0; n],
            border: vec![0.0; n],
            resid: vec![0.0; n],
        }
    }

    /// Makes `self` a copy of `source`, reusing its buffers (no allocation once the sizes
    /// match): a scratch solve then starts from `source`'s solution.
    pub fn copy_from(&mut self, source: &Mechanics) {
        let Mechanics {
            model,
            tendon_length_m,
            radii,
            lengths,
            tension_n,
            tol,
            max_iter,
            diag,
            border,
            resid,
        } = source;
        self.model.clone_from(model);
        self.tendon_length_m = *tendon_length_m;
        self.radii.clone_from(radii);
        self.lengths.clone_from(lengths);
        self.tension_n = *tension_n;
        self.tol = *tol;
        self.max_iter = *max_iter;
        self.diag.clone_from(diag);
        self.border.clone_from(border);
        self.resid.clone_from(resid);
    }

    /// Σ lᵢ (m).
    pub fn total_length(&self) -> f64 {
        self.lengths.iter().sum()
    }

    /// Solves the equilibrium for the fractions `xis`; returns the Newton iterations used
    /// (each one a factorisation of the bordered system).
    pub fn solve(&mut self, xis: &[f64]) -> Result<u32, MechanicsFailure> {
        match self.tendon_length_m {
            None => {
                for (i, &xi) in xis.iter().enumerate().take(self.radii.len()) {
                    let r = self.model.free_radius(xi);
                    let l =
                        self.model
                            .length(r)
                            .map_err(|(what, value)| MechanicsFailure::Domain {
                                segment: i,
                                what,
                                value,
                            })?;
                    self.radii[i] = r;
                    self.lengths[i] = l;
                }
                self.tension_n = 0.0;
                Ok(1)
            }
            Some(total) => self.solve_tendons(xis, total),
        }
    }

    fn solve_tendons(&mut self, xis: &[f64], total: f64) -> Result<u32, MechanicsFailure> {
        let m = &self.model;
        let n = self.radii.len();
        let force_scale = m.mesh_k * m.rest_radius_m;
        let r_max = m.max_radius();
        let mut residual_g = f64::INFINITY;
        for iter in 0..self.max_iter {
            let mut g = -total;
            let mut worst = 0.0_f64;
            let t = self.tension_n;
            for i in 0..n {
                let r = self.radii[i];
                let l = m
                    .length(r)
                    .map_err(|(what, value)| MechanicsFailure::Domain {
                        segment: i,
                        what,
                        value,
                    })?;
                if l <= 0.0 {
                    return Err(MechanicsFailure::Domain {
                        segment: i,
                        what: "segment length (collapsed)",
                        value: l,
                    });
                }
                self.lengths[i] = l;
                g += l;
                let xi = xis.get(i).copied().unwrap_or(1.0);
                let (u1, u2) = m.radial(r, xi);
                let lever = m.a_coef * r / l;
                let res = u1 - t * lever;
                self.resid[i] = res;
                self.border[i] = -lever;
                self.diag[i] = u2 - t * m.a_coef * m.b2 / (l * l * l);
                worst = worst.max(res.abs());
            }
            residual_g = g;
            // Schur complement on the border.
            let mut s_cr = 0.0;
            let mut s_cc = 0.0;
            let mut negative = 0usize;
            let mut soft_segment = 0usize;
            for i in 0..n {
                let d = self.diag[i];
                if !d.is_finite() || d.abs() <= 1e-9 * m.mesh_k {
                    return Err(MechanicsFailure::SnapThrough { segment: i });
                }
                if d < 0.0 {
                    negative += 1;
                    soft_segment = i;
                }
                s_cr += self.border[i] * self.resid[i] / d;
                s_cc += self.border[i] * self.border[i] / d;
            }
            if worst <= 1e-10 * force_scale && g.abs() <= self.tol * total {
                // Stability of the constrained equilibrium: the KKT matrix must have inertia
                // (n, 1, 0), i.e. no segment with negative axial stiffness, or exactly one
                // whose softening the others over-compensate (Σ cᵢ²/Dᵢ < 0).
                if negative > 1 || (negative == 1 && s_cc >= 0.0) {
                    return Err(MechanicsFailure::SnapThrough {
                        segment: soft_segment,
                    });
                }
                return Ok(iter);
            }
            if s_cc == 0.0 || !s_cc.is_finite() {
                return Err(MechanicsFailure::NoConvergence {
                    iterations: iter,
                    residual_m: g,
                });
            }
            let dt = (g - s_cr) / s_cc;
            // Step, damped to stay inside the kinematic domain.
            let mut alpha = 1.0;
            for _ in 0..60 {
                let ok = (0..n).all(|i| {
                    let dr = -(self.resid[i] + self.border[i] * dt) / self.diag[i];
                    let r = self.radii[i] + alpha * dr;
                    r > 0.0 && r < r_max * (1.0 - 1e-12)
                });
                if ok {
                    break;
                }
                alpha *= 0.5;
            }
            for i in 0..n {
                let dr = -(self.resid[i] + self.border[i] * dt) / self.diag[i];
                self.radii[i] += alpha * dr;
            }
            self.tension_n += alpha * dt;
        }
        Err(MechanicsFailure::NoConvergence {
            iterations: self.max_iter,
            residual_m: residual_g,
        })
    }

    /// One Newton step's increments `(Δr, ΔT)` from the current state (for the nalgebra
    /// cross-check); call after [`Mechanics::kkt`].
    pub fn kkt(&self, xis: &[f64]) -> Option<(nalgebra::DMatrix<f64>, nalgebra::DVector<f64>)> {
        let total = self.tendon_length_m?;
        let m = &self.model;
        let n = self.radii.len();
        let mut k = nalgebra::DMatrix::<f64>::zeros(n + 1, n + 1);
        let mut rhs = nalgebra::DVector::<f64>::zeros(n + 1);
        let mut g = -total;
        for i in 0..n {
            let r = self.radii[i];
            let l = m.length(r).ok()?;
            g += l;
            let (u1, u2) = m.radial(r, xis.get(i).copied().unwrap_or(1.0));
            let lever = m.a_coef * r / l;
            k[(i, i)] = u2 - self.tension_n * m.a_coef * m.b2 / (l * l * l);
            k[(i, n)] = -lever;
            k[(n, i)] = -lever;
            rhs[i] = -(u1 - self.tension_n * lever);
        }
        rhs[n] = -g;
        Some((k, rhs))
    }

    /// Schur-complement solution of the same Newton step as [`Mechanics::kkt`].
    #[allow(clippy::needless_range_loop)]
    pub fn newton_increment(&mut self, xis: &[f64]) -> Option<Vec<f64>> {
        let total = self.tendon_length_m?;
        let m = &self.model;
        let n = self.radii.len();
        let mut g = -total;
        let mut out = vec![0.0; n + 1];
        let mut s_cr = 0.0;
        let mut s_cc = 0.0;
        for i in 0..n {
            let r = self.radii[i];
            let l = m.length(r).ok()?;
            g += l;
            let (u1, u2) = m.radial(r, xis.get(i).copied().unwrap_or(1.0));
            let lever = m.a_coef * r / l;
            self.resid[i] = u1 - self.tension_n * lever;
            self.border[i] = -lever;
            self.diag[i] = u2 - self.tension_n * m.a_coef * m.b2 / (l * l * l);
            s_cr += self.border[i] * self.resid[i] / self.diag[i];
            s_cc += self.border[i] * self.border[i] / self.diag[i];
        }
        let dt = (g - s_cr) / s_cc;
        for i in 0..n {
            out[i] = -(self.resid[i] + self.border[i] * dt) / self.diag[i];
        }
        out[n] = dt;
        Some(out)
    }

    /// Rhombus-chain body profile (eqs. 3–5): `(z, r)` of every ring of mesh crossings from the
    /// head (z = 0) backwards. Uniform rows inside a segment; the first row of a segment joins
    /// the previous segment's radius.
    pub fn profile(&self) -> Result<Vec<(f64, f64)>, MechanicsFailure> {
        let m = &self.model;
        let e = m.side_m;
        let cos_t = m.theta.cos();
        let rows = m.rows.round().max(1.0) as usize;
        let mut out = Vec::with_capacity(self.radii.len() * rows + 1);
        let mut z = 0.0;
        let mut r_prev = self.radii.first().copied().unwrap_or(m.rest_radius_m);
        out.push((z, r_prev));
        for (i, &r) in self.radii.iter().enumerate() {
            for _ in 0..rows {
                let chord = (r * r + r_prev * r_prev - 2.0 * r * r_prev * cos_t)
                    .max(0.0)
                    .sqrt();
                let mut arg = chord / e;
                if arg > 1.0 {
                    if arg > 1.0 + 1e-12 {
                        return Err(MechanicsFailure::Domain {
                            segment: i,
                            what: "acos argument of eq. 4",
                            value: arg,
                        });
                    }
                    arg = 1.0;
                }
                let beta = arg.acos();
                z += e * beta.sin();
                r_prev = r;
                out.push((z, r));
            }
        }
        Ok(out)
    }
}

/// The stress shift `S` (K) of the transformation temperatures at full austenite: the shear
/// stress `τ = 8·F·D·K_w/(π·d³)` of the coil when it holds a free segment fully austenitic
/// (`F` from the segment's equilibrium, `K_w` the Wahl factor), as an equivalent normal stress
/// `√3·τ`, over the Clausius–Clapeyron slope `wire.clausius_clapeyron_mpa_k`. 0 without a
/// slope, a phase model or the mechanics that give the load.
///
/// ```
/// use meshworm_sim::{physics::stress_shift_k, scene::Scene};
/// let s = stress_shift_k(&Scene::builtin("paper")?);
/// assert!(s > 5.0 && s < 25.0, "{s}");
/// # Ok::<(), meshworm_sim::scene::SceneError>(())
/// ```
pub fn stress_shift_k(scene: &crate::scene::Scene) -> f64 {
    let (Some(w), Some(c), Some(m), Some(_)) =
        (&scene.wire, &scene.coil, &scene.mesh, &scene.phase)
    else {
        return 0.0;
    };
    let Some(slope_mpa_k) = w.clausius_clapeyron_mpa_k else {
        return 0.0;
    };
    let model = SegmentModel::new(m, c, w);
    let r = model.free_radius(0.0);
    let (tension, _) = model.coil_tension(r, 0.0);
    let (d, dm) = (w.diameter_m, w.coil_mean_diameter_m);
    let index = dm / d;
    let wahl = (4.0 * index - 1.0) / (4.0 * index - 4.0) + 0.615 / index;
    let tau = 8.0 * tension * dm * wahl / (std::f64::consts::PI * d * d * d);
    let shift = 3f64.sqrt() * tau / (slope_mpa_k * 1e6);
    if shift.is_finite() {
        shift.max(0.0)
    } else {
        0.0
    }
}
