//! Integrators and the error-against-run-time machinery.
//!
//! # The default method: exponential Rosenbrock–Euler
//!
//! Per segment the state is the wire temperature `T` (and, with rate-based kinetics, the
//! martensite fraction `ξ`); the segments are thermally independent, so every step solves a
//! 1×1 (or 2×2) problem. The default step is the exponential Rosenbrock–Euler method
//!
//! ```text
//! y₁ = y₀ + h·φ₁(h·J)·f(y₀),   J = ∂f/∂y(y₀),   φ₁(z) = (eᶻ − 1)/z
//! ```
//!
//! Why this one:
//! * **exact on the linear thermal part**: between two switches, with no transformation, the
//!   wire obeys `m·c·T' = P − h·A·(T − T_amb)` with constant coefficients; the method reproduces
//!   its exponential solution to rounding, for any step (the thermal-only oracle test);
//! * **stable for any step, stiffly accurate**: for `h·J → −∞`, `φ₁(hJ)·h·f → −J⁻¹f`, the
//!   linearised equilibrium — rate-based kinetics with k = 1e5 s⁻¹ at h = 100 ms lands on the
//!   quasi-static branch instead of oscillating (explicit RK4 needs `h·k ≲ 2.8`);
//! * **cheap**: one analytic Jacobian per step, closed-form φ functions of a scalar or a 2×2
//!   matrix ([`phi12_2x2`]), no Newton iteration, no allocation;
//! * second order on the nonlinear (phase-band) part; accuracy inside the band is kept by
//!   limiting the temperature change per thermal sub-step (`numerics.max_temperature_step_k`).
//!
//! Energies are integrated along the same linearised trajectory
//! (`∫₀ʰ (y(s) − y₀) ds = h²·φ₂(hJ)·f₀`), so the thermal-only energy bookkeeping is exact too.
//!
//! The comparison method is classical fixed-step RK4 ([`Method::Rk4`]), on the same
//! derivative function.
//!
//! The hysteresis branch (heating/cooling, reversal point) is discrete state: it changes only
//! at step boundaries — at the interval start (switching instants, where the board calls
//! `advance`) and after a step whose temperature moved more than the dead band against the
//! branch — never inside the derivative function.

pub mod accuracy;

use serde::Serialize;

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Method {
    /// Exponential Rosenbrock–Euler (the default).
    Exponential,
    /// Classical fixed-step RK4 (the comparison method).
    Rk4,
}

impl Method {
    /// Short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Method::Exponential => "exp-rosenbrock-euler",
            Method::Rk4 => "rk4",
        }
    }
}

impl From<crate::scene::MethodSpec> for Method {
    fn from(m: crate::scene::MethodSpec) -> Self {
        match m {
            crate::scene::MethodSpec::Exponential => Method::Exponential,
            crate::scene::MethodSpec::Rk4 => Method::Rk4,
        }
    }
}

/// Work counters of an integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counters {
    /// Thermal sub-steps taken (summed over segments).
    pub steps: u64,
    /// Derivative evaluations.
    pub derivative_evaluations: u64,
    /// Jacobian evaluations.
    pub jacobian_evaluations: u64,
    /// Linear solves of the mechanics Newton (factorisations of the bordered system).
    pub factorisations: u64,
    /// Mechanics solves.
    pub mechanics_solves: u64,
}

/// `φ₁(z) = (eᶻ − 1)/z` and `φ₂(z) = (eᶻ − 1 − z)/z²`, accurate for every real `z`.
///
/// ```
/// let (p1, p2) = meshworm_sim::numerics::phi12(0.0);
/// assert_eq!((p1, p2), (1.0, 0.5));
/// let (p1, _) = meshworm_sim::numerics::phi12(-1e6);
/// assert!((p1 - 1e-6).abs() < 1e-15);
/// ```
pub fn phi12(z: f64) -> (f64, f64) {
    if z.abs() < 0.1 {
        // Series: φ₁ = Σ zᵏ/(k+1)!, φ₂ = Σ zᵏ/(k+2)!
        let mut p1 = 0.0;
        let mut p2 = 0.0;
        let mut term1 = 1.0; // z^k/(k+1)!
        let mut term2 = 0.5; // z^k/(k+2)!
        for k in 0..10 {
            p1 += term1;
            p2 += term2;
            let kf = k as f64;
            term1 *= z / (kf + 2.0);
            term2 *= z / (kf + 3.0);
        }
        (p1, p2)
    } else {
        let em1 = z.exp_m1();
        let p1 = em1 / z;
        let p2 = (p1 - 1.0) / z;
        (p1, p2)
    }
}

#[derive(Debug, Clone, Copy)]
struct C {
    re: f64,
    im: f64,
}

impl C {
    fn add(self, o: C) -> C {
        C {
            re: self.re + o.re,
            im: self.im + o.im,
        }
    }
    fn sub(self, o: C) -> C {
        C {
            re: self.re - o.re,
            im: self.im - o.im,
        }
    }
    fn mul(self, o: C) -> C {
        C {
            re: self.re * o.re - self.im * o.im,
            im: self.re * o.im + self.im * o.re,
        }
    }
    fn div(self, o: C) -> C {
        let d = o.re * o.re + o.im * o.im;
        C {
            re: (self.re * o.re + self.im * o.im) / d,
            im: (self.im * o.re - self.re * o.im) / d,
        }
    }
    fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
    fn exp(self) -> C {
        let m = self.re.exp();
        C {
            re: m * self.im.cos(),
            im: m * self.im.sin(),
        }
    }
    fn real(x: f64) -> C {
        C { re: x, im: 0.0 }
    }
}

/// φ₁, φ₂ and their derivatives at a complex point.
fn phis_c(z: C) -> [C; 4] {
    if z.abs() < 0.1 {
        // Series with derivatives.
        let mut p1 = C::real(0.0);
        let mut p2 = C::real(0.0);
        let mut d1 = C::real(0.0);
        let mut d2 = C::real(0.0);
        let mut zk = C::real(1.0); // z^k
        let mut zkm1 = C::real(0.0); // z^(k-1)
        let mut f1 = 1.0; // (k+1)!
        let mut f2 = 2.0; // (k+2)!
        for k in 0..12 {
            let kf = k as f64;
            p1 = p1.add(C {
                re: zk.re / f1,
                im: zk.im / f1,
            });
            p2 = p2.add(C {
                re: zk.re / f2,
                im: zk.im / f2,
            });
            if k > 0 {
                d1 = d1.add(C {
                    re: kf * zkm1.re / f1,
                    im: kf * zkm1.im / f1,
                });
                d2 = d2.add(C {
                    re: kf * zkm1.re / f2,
                    im: kf * zkm1.im / f2,
                });
            }
            zkm1 = zk;
            zk = zk.mul(z);
            f1 *= kf + 2.0;
            f2 *= kf + 3.0;
        }
        [p1, p2, d1, d2]
    } else {
        let ez = z.exp();
        let one = C::real(1.0);
        let p1 = ez.sub(one).div(z);
        let p2 = p1.sub(one).div(z);
        let d1 = ez.sub(p1).div(z);
        let d2 = p1
            .sub(C {
                re: 2.0 * p2.re,
                im: 2.0 * p2.im,
            })
            .div(z);
        [p1, p2, d1, d2]
    }
}

/// For a 2×2 matrix `m` (= h·J, row-major) and a vector `v`, returns `(φ₁(m)·v, φ₂(m)·v)`.
///
/// Closed form: with the eigenvalues λ₁, λ₂ of `m`, `f(m) = f(λ₂)·I + f[λ₁,λ₂]·(m − λ₂·I)`
/// (Newton interpolation, exact for 2×2; the divided difference becomes `f′` for a double
/// eigenvalue and stays real for a complex pair).
///
/// ```
/// use meshworm_sim::numerics::{phi12, phi12_2x2};
/// // A diagonal matrix acts componentwise.
/// let (a, b) = phi12_2x2([[-2.0, 0.0], [0.0, -1e4]], [1.0, 1.0]);
/// assert!((a[0] - phi12(-2.0).0).abs() < 1e-14 && (a[1] - phi12(-1e4).0).abs() < 1e-16);
/// assert!((b[1] - phi12(-1e4).1).abs() < 1e-16);
/// ```
pub fn phi12_2x2(m: [[f64; 2]; 2], v: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let [[a, b], [c, d]] = m;
    let half_tr = 0.5 * (a + d);
    let disc = 0.25 * (a - d) * (a - d) + b * c;
    let (l1, l2) = if disc >= 0.0 {
        let s = disc.sqrt();
        (C::real(half_tr + s), C::real(half_tr - s))
    } else {
        let s = (-disc).sqrt();
        (
            C { re: half_tr, im: s },
            C {
                re: half_tr,
                im: -s,
            },
        )
    };
    let f1 = phis_c(l1);
    let f2 = phis_c(l2);
    let scale = 1.0_f64.max(l1.abs()).max(l2.abs());
    let diff = l1.sub(l2);
    let (dd1, dd2) = if diff.abs() < 1e-7 * scale {
        // Double eigenvalue: derivative at the mean.
        let mean = C {
            re: half_tr,
            im: 0.0,
        };
        let fm = phis_c(mean);
        (fm[2], fm[3])
    } else {
        (f1[0].sub(f2[0]).div(diff), f1[1].sub(f2[1]).div(diff))
    };
    // (m − λ₂ I) v, real part of the combination.
    let apply = |f_l2: C, dd: C| -> [f64; 2] {
        let mv0 = C::real(a * v[0] + b * v[1]).sub(l2.mul(C::real(v[0])));
        let mv1 = C::real(c * v[0] + d * v[1]).sub(l2.mul(C::real(v[1])));
        let r0 = f_l2.mul(C::real(v[0])).add(dd.mul(mv0));
        let r1 = f_l2.mul(C::real(v[1])).add(dd.mul(mv1));
        [r0.re, r1.re]
    };
    (apply(f2[0], dd1), apply(f2[1], dd2))
}
