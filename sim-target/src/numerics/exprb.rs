//! One step of each integrator on a [`SmallOde`]: the default exponential Rosenbrock pair
//! `exprb43` (order 4 with an embedded order-3 solution), and the fixed-step comparison methods
//! exponential Rosenbrock–Euler and classical RK4.
//!
//! # exprb43 (Hochbruck, Ostermann & Schweitzer, SIAM J. Numer. Anal. 47, 2009)
//!
//! With `J = ∂f/∂y(y₀)`, `Z = h·J` and the nonlinear remainders
//! `Dᵢ = f(Uᵢ) − f(y₀) − J·(Uᵢ − y₀)`:
//!
//! ```text
//! U₂ = y₀ + (h/2)·φ₁(Z/2)·f(y₀)
//! U₃ = y₀ + h·φ₁(Z)·(f(y₀) + D₂)
//! y₁ = y₀ + h·[φ₁(Z)·f(y₀) + φ₃(Z)·(16·D₂ − 2·D₃) + φ₄(Z)·(−48·D₂ + 12·D₃)]      order 4
//! ŷ₁ = y₀ + h·[φ₁(Z)·f(y₀) + φ₃(Z)·(16·D₂ − 2·D₃)]                               order 3
//! ```
//!
//! The error estimate is `y₁ − ŷ₁ = h·φ₄(Z)·(−48·D₂ + 12·D₃)`. On a linear problem every
//! `Dᵢ` vanishes: the step is exact for any `h` (the wire's thermal part between two switches)
//! and the estimate is zero. Stiff modes (rate kinetics, `h·k` up to 10⁹) enter only through
//! `φ_k(Z)`, which stay bounded: the method is stable for every step and lands on the slow
//! manifold.
//!
//! **Quadratures** `∫ q(y) dt` (the energies) are integrated as extra states of the same step:
//! for the augmented system `(y, q)` with Jacobian `[[J, 0], [G, 0]]`, `G = ∂q/∂y`, the
//! φ-functions are block triangular, `φ_k` of it maps `(a, b)` to
//! `(φ_k(Z)·a, h·G·φ_{k+1}(Z)·a + b/k!)`; so the quadratures are exact on linear problems too
//! (the thermal-only energy balance closes to rounding) and of order 4 otherwise.
//!
//! Each step costs one `f` + `J` at `y₀` (shared with the previous step's end), one combined
//! `f` + `q` evaluation at each of the two stages ([`SmallOde::rhs_quadrature`]), `q` at `y₀`
//! and the φ-functions of one small matrix.

use super::ode::{Lag, SmallOde};
use super::phi::{PhiTable, apply, phi_table, shifted_table};

/// The result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<const N: usize, const Q: usize> {
    /// The new state.
    pub y: [f64; N],
    /// Estimated local error (zero for the fixed-step methods, which have none).
    pub error: [f64; N],
    /// Quadrature increments `∫ q dt` over the step.
    pub dq: [f64; Q],
    /// Derivative evaluations this step took (the one at `y₀` excluded when it was given).
    pub evaluations: u32,
    /// The nonlinear remainders `D₂`, `D₃` of exprb43 (zero for the other methods): with
    /// `y₀`, `f₀` and `J` they give the step's continuous extension ([`dense`]).
    pub remainders: [[f64; N]; 2],
    /// The model's lag at the step's end and its error estimate (exprb43), if it has one.
    pub lag: Option<(f64, f64)>,
}

fn axpy<const N: usize>(a: f64, x: &[f64; N], y: &[f64; N]) -> [f64; N] {
    let mut out = *y;
    for (o, xi) in out.iter_mut().zip(x) {
        *o += a * xi;
    }
    out
}

fn sub<const N: usize>(a: &[f64; N], b: &[f64; N]) -> [f64; N] {
    let mut out = *a;
    for (o, bi) in out.iter_mut().zip(b) {
        *o -= bi;
    }
    out
}

fn lin<const N: usize>(a: f64, x: &[f64; N], b: f64, y: &[f64; N]) -> [f64; N] {
    let mut out = [0.0; N];
    for i in 0..N {
        out[i] = a * x[i] + b * y[i];
    }
    out
}

fn jac_apply<const N: usize>(j: &[[f64; N]; N], v: &[f64; N]) -> [f64; N] {
    apply(j, v)
}

/// `D = f(U) − f₀ − J·(U − y₀)`.
fn remainder<const N: usize>(
    fu: &[f64; N],
    f0: &[f64; N],
    j: &[[f64; N]; N],
    u: &[f64; N],
    y0: &[f64; N],
) -> [f64; N] {
    let du = sub(u, y0);
    let jd = jac_apply(j, &du);
    let mut out = [0.0; N];
    for i in 0..N {
        out[i] = fu[i] - f0[i] - jd[i];
    }
    out
}

/// `h·G·v` for a quadrature gradient `G` (Q × N).
fn grad_apply<const N: usize, const Q: usize>(g: &[[f64; N]; Q], v: &[f64; N]) -> [f64; Q] {
    let mut out = [0.0; Q];
    for (o, row) in out.iter_mut().zip(g) {
        *o = row.iter().zip(v).map(|(a, b)| a * b).sum();
    }
    out
}

/// The quadrature part of a remainder: `q(U) − q₀ − G·(U − y₀)`.
fn q_remainder<const N: usize, const Q: usize>(
    qu: &[f64; Q],
    q0: &[f64; Q],
    g: &[[f64; N]; Q],
    u: &[f64; N],
    y0: &[f64; N],
) -> [f64; Q] {
    let gd = grad_apply(g, &sub(u, y0));
    let mut out = [0.0; Q];
    for i in 0..Q {
        out[i] = qu[i] - q0[i] - gd[i];
    }
    out
}

/// One exprb43 step of length `h` from `y₀` with `f₀ = f(y₀)` and `J` given (see the module
/// docs).
pub fn exprb43_with<O, const N: usize, const Q: usize>(
    ode: &O,
    y0: &[f64; N],
    f0: &[f64; N],
    jac: &[[f64; N]; N],
    h: f64,
    lag0: Option<f64>,
) -> Step<N, Q>
where
    O: SmallOde<N, Q> + ?Sized,
{
    let mut z = *jac;
    for row in z.iter_mut() {
        for v in row.iter_mut() {
            *v *= h;
        }
    }
    let t: PhiTable<N> = phi_table(&z);
    let (q0, g) = ode.quadrature(y0);
    // stage 2
    let u2 = axpy(0.5 * h, &apply(&t.phi1_half, f0), y0);
    let (f2, q2) = ode.rhs_quadrature(&u2);
    let d2 = remainder(&f2, f0, jac, &u2, y0);
    // stage 3
    let p1f = apply(&t.phi[1], f0);
    let f0d2 = axpy(1.0, &d2, f0);
    let u3 = axpy(h, &apply(&t.phi[1], &f0d2), y0);
    let (f3, q3) = ode.rhs_quadrature(&u3);
    let d3 = remainder(&f3, f0, jac, &u3, y0);
    let c3 = lin(16.0, &d2, -2.0, &d3);
    let c4 = lin(-48.0, &d2, 12.0, &d3);
    let p3 = apply(&t.phi[3], &c3);
    let p4 = apply(&t.phi[4], &c4);
    let mut y = *y0;
    let mut error = [0.0; N];
    for i in 0..N {
        y[i] += h * (p1f[i] + p3[i] + p4[i]);
        error[i] = h * p4[i];
    }
    // quadratures (block-triangular augmented φ-functions)
    let dq2 = q_remainder(&q2, &q0, &g, &u2, y0);
    let dq3 = q_remainder(&q3, &q0, &g, &u3, y0);
    let a1 = grad_apply(&g, &apply(&t.phi[2], f0));
    let a3 = grad_apply(&g, &apply(&t.phi[4], &c3));
    let a4 = grad_apply(&g, &apply(&t.phi[5], &c4));
    let mut dq = [0.0; Q];
    for i in 0..Q {
        let c3q = 16.0 * dq2[i] - 2.0 * dq3[i];
        let c4q = -48.0 * dq2[i] + 12.0 * dq3[i];
        dq[i] = h * (q0[i] + h * a1[i] + h * a3[i] + c3q / 6.0 + h * a4[i] + c4q / 24.0);
    }
    let lag = match (ode.lag(), lag0) {
        (Some(l), Some(v)) => Some(lag_step(&l, v, y0, f0, &z, &t, h, 1.0, &c3, &c4)),
        _ => None,
    };
    ode.project(&mut y);
    Step {
        y,
        error,
        dq,
        evaluations: 2,
        remainders: [d2, d3],
        lag,
    }
}

/// The lag `L′ = β(c·y + e − L)` over `θ·h` of an exprb43 step, exact as the augmented
/// state of the step (block-triangular φ-functions, [`shifted_table`]); `(L, error)`. `c3`,
/// `c4` are the step's remainder combinations at θ (already θ-weighted for dense output).
#[allow(clippy::too_many_arguments)]
fn lag_step<const N: usize>(
    lag: &Lag<N>,
    l0: f64,
    y0: &[f64; N],
    f0: &[f64; N],
    z: &[[f64; N]; N],
    t: &PhiTable<N>,
    h: f64,
    theta: f64,
    c3: &[f64; N],
    c4: &[f64; N],
) -> (f64, f64) {
    let th = theta * h;
    let d = -lag.beta * th;
    let g = shifted_table(t, z, d);
    let fl0 = lag.rate(y0, l0);
    let row = |k: usize, v: &[f64; N]| -> f64 {
        let gv = apply(&g[k], v);
        lag.c.iter().zip(&gv).map(|(a, b)| a * b).sum::<f64>() * lag.beta * th
    };
    let p1d = crate::numerics::phi::phis(d)[1];
    let e4 = row(4, c4);
    let l1 = l0 + th * (row(1, f0) + p1d * fl0 + row(3, c3) + e4);
    (l1, th * e4)
}

/// The continuous extension of an exprb43 step at `θ ∈ [0, 1]` (from its start `y₀`, `f₀`,
/// `J`, its length `h` and its remainders): with `Z = θ·h·J`,
///
/// ```text
/// y(θh) = y₀ + θh·[φ₁(Z)·f₀ + (16θ²·φ₃(Z) − 48θ³·φ₄(Z))·D₂ + (−2θ²·φ₃(Z) + 12θ³·φ₄(Z))·D₃]
/// ```
///
/// — the order conditions `Σ bᵢ(θ)·cᵢ² = 2θ²φ₃`, `Σ bᵢ(θ)·cᵢ³ = 6θ³φ₄` of the shortened step
/// with the same stages, so it is of the step's order and, like the step, exact on the
/// linear part (stiff transients included, which no polynomial interpolant follows).
pub fn dense<const N: usize>(
    y0: &[f64; N],
    f0: &[f64; N],
    jac: &[[f64; N]; N],
    h: f64,
    remainders: &[[f64; N]; 2],
    theta: f64,
) -> [f64; N] {
    let DensePoint { th, t, c3, c4, .. } = dense_point(jac, h, remainders, theta);
    let p1 = apply(&t.phi[1], f0);
    let p3 = apply(&t.phi[3], &c3);
    let p4 = apply(&t.phi[4], &c4);
    let mut y = *y0;
    for i in 0..N {
        y[i] += th * h * (p1[i] + p3[i] + p4[i]);
    }
    y
}

/// What the continuous extension of an exprb43 step needs at `θ`: θ clamped to [0, 1],
/// `Z = θ·h·J`, its φ-table and the stage combinations `c₃`, `c₄` of the remainders.
struct DensePoint<const N: usize> {
    th: f64,
    z: [[f64; N]; N],
    t: PhiTable<N>,
    c3: [f64; N],
    c4: [f64; N],
}

fn dense_point<const N: usize>(
    jac: &[[f64; N]; N],
    h: f64,
    remainders: &[[f64; N]; 2],
    theta: f64,
) -> DensePoint<N> {
    let th = theta.clamp(0.0, 1.0);
    let mut z = *jac;
    for row in z.iter_mut() {
        for v in row.iter_mut() {
            *v *= th * h;
        }
    }
    let t: PhiTable<N> = phi_table(&z);
    let [d2, d3] = remainders;
    let c3 = lin(16.0 * th * th, d2, -2.0 * th * th, d3);
    let c4 = lin(-48.0 * th * th * th, d2, 12.0 * th * th * th, d3);
    DensePoint { th, z, t, c3, c4 }
}

/// The lag along the continuous extension of an exprb43 step at `θ` (see [`dense`]).
#[allow(clippy::too_many_arguments)]
pub fn dense_lag<const N: usize>(
    lag: &Lag<N>,
    l0: f64,
    y0: &[f64; N],
    f0: &[f64; N],
    jac: &[[f64; N]; N],
    h: f64,
    remainders: &[[f64; N]; 2],
    theta: f64,
) -> f64 {
    let DensePoint { th, z, t, c3, c4 } = dense_point(jac, h, remainders, theta);
    lag_step(lag, l0, y0, f0, &z, &t, h, th, &c3, &c4).0
}

/// One exprb43 step of length `h` from `y₀` (evaluates `f` and `J` at `y₀` itself).
pub fn exprb43<O, const N: usize, const Q: usize>(ode: &O, y0: &[f64; N], h: f64) -> Step<N, Q>
where
    O: SmallOde<N, Q> + ?Sized,
{
    let (f0, j) = ode.rhs_jacobian(y0);
    let mut s = exprb43_with(ode, y0, &f0, &j, h, None);
    s.evaluations += 1;
    s
}

/// One exponential Rosenbrock–Euler step `y₁ = y₀ + h·φ₁(hJ)·f(y₀)` (order 2; exact on
/// linear problems; no error estimate). The growth part of the Jacobian is not capped: a
/// fixed-step method shows its raw behaviour.
pub fn exp_euler<O, const N: usize, const Q: usize>(ode: &O, y0: &[f64; N], h: f64) -> Step<N, Q>
where
    O: SmallOde<N, Q> + ?Sized,
{
    let (f0, jac) = ode.rhs_jacobian(y0);
    let mut z = jac;
    for row in z.iter_mut() {
        for v in row.iter_mut() {
            *v *= h;
        }
    }
    let t: PhiTable<N> = phi_table(&z);
    let (q0, g) = ode.quadrature(y0);
    let mut y = axpy(h, &apply(&t.phi[1], &f0), y0);
    let a1 = grad_apply(&g, &apply(&t.phi[2], &f0));
    let mut dq = [0.0; Q];
    for i in 0..Q {
        dq[i] = h * (q0[i] + h * a1[i]);
    }
    ode.project(&mut y);
    Step {
        y,
        error: [0.0; N],
        dq,
        evaluations: 1,
        remainders: [[0.0; N]; 2],
        lag: None,
    }
}

/// One classical RK4 step (explicit: stable only for `h·|λ| ≲ 2.8`).
pub fn rk4<O, const N: usize, const Q: usize>(ode: &O, y0: &[f64; N], h: f64) -> Step<N, Q>
where
    O: SmallOde<N, Q> + ?Sized,
{
    let (k1, q1) = ode.rhs_quadrature(y0);
    let y2 = axpy(0.5 * h, &k1, y0);
    let (k2, q2) = ode.rhs_quadrature(&y2);
    let y3 = axpy(0.5 * h, &k2, y0);
    let (k3, q3) = ode.rhs_quadrature(&y3);
    let y4 = axpy(h, &k3, y0);
    let (k4, q4) = ode.rhs_quadrature(&y4);
    let mut y = *y0;
    for i in 0..N {
        y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    let mut dq = [0.0; Q];
    for i in 0..Q {
        dq[i] = h / 6.0 * (q1[i] + 2.0 * q2[i] + 2.0 * q3[i] + q4[i]);
    }
    if y.iter().all(|v| v.is_finite()) {
        ode.project(&mut y);
    }
    Step {
        y,
        error: [0.0; N],
        dq,
        evaluations: 4,
        remainders: [[0.0; N]; 2],
        lag: None,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// y′ = −y² + sin-free nonlinear test with a fast linear mode: y₀′ = −y₀² , y₁′ = −1e4·(y₁ − y₀)
    struct Test;
    impl SmallOde<2, 1> for Test {
        fn rhs(&self, y: &[f64; 2]) -> [f64; 2] {
            [-y[0] * y[0], -1e4 * (y[1] - y[0])]
        }
        fn rhs_jacobian(&self, y: &[f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
            (self.rhs(y), [[-2.0 * y[0], 0.0], [1e4, -1e4]])
        }
        fn quadrature(&self, y: &[f64; 2]) -> ([f64; 1], [[f64; 2]; 1]) {
            ([y[0] * y[0]], [[2.0 * y[0], 0.0]])
        }
    }

    fn run(h: f64) -> ([f64; 2], f64) {
        let mut y = [1.0, 1.0];
        let mut q = 0.0;
        let n = (1.0 / h).round() as usize;
        for _ in 0..n {
            let s: Step<2, 1> = exprb43(&Test, &y, h);
            y = s.y;
            q += s.dq[0];
        }
        (y, q)
    }

    #[test]
    fn exprb43_is_fourth_order_and_its_quadrature_too() {
        // exact: y₀ = 1/(1 + t); ∫ y₀² dt = 1 − 1/(1 + t)
        let exact = 0.5;
        let e = |h: f64| {
            let (y, q) = run(h);
            ((y[0] - exact).abs(), (q - 0.5).abs())
        };
        let (a, qa) = e(0.1);
        let (b, qb) = e(0.05);
        let order = (a / b).log2();
        let qorder = (qa / qb).log2();
        assert!(order > 3.7 && order < 4.5, "order {order} ({a:e} {b:e})");
        assert!(qorder > 3.5, "quadrature order {qorder} ({qa:e} {qb:e})");
    }

    #[test]
    fn the_continuous_extension_is_the_step_at_theta_one_and_accurate_inside() {
        let y = [1.0, 1.0];
        let (f0, j) = Test.rhs_jacobian(&y);
        let s: Step<2, 1> = exprb43(&Test, &y, 0.1);
        let end = dense(&y, &f0, &j, 0.1, &s.remainders, 1.0);
        assert!((end[0] - s.y[0]).abs() < 1e-15 && (end[1] - s.y[1]).abs() < 1e-13);
        let mid = dense(&y, &f0, &j, 0.1, &s.remainders, 0.5);
        let exact = 1.0 / 1.05;
        assert!((mid[0] - exact).abs() < 1e-6, "{}", mid[0] - exact);
    }

    #[test]
    fn the_embedded_estimate_is_third_order() {
        let y = [1.0, 1.0];
        let e1: Step<2, 1> = exprb43(&Test, &y, 0.1);
        let e2: Step<2, 1> = exprb43(&Test, &y, 0.05);
        let r = (e1.error[0] / e2.error[0]).abs().log2();
        assert!(r > 3.5 && r < 4.5, "{r}");
    }
}
