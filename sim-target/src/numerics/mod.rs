//! Integrators and the error-against-run-time machinery.
//!
//! # The default method: exprb43, error-controlled, per coil
//!
//! Per segment the state is the wire temperature `T` (and, with rate-based kinetics, the
//! martensite fraction `ξ`); the coils are thermally independent, so every coil is integrated
//! on its own step sequence ([`crate::physics::coil`]). The default method is the exponential
//! Rosenbrock pair exprb43 ([`exprb`]: order 4, embedded order 3, one Jacobian and two extra
//! derivative evaluations per step), with a step-size controller on the embedded estimate in
//! the weighted max norm, per-unit absolute tolerances (`numerics.rtol`,
//! `numerics.atol.temperature_k`, `numerics.atol.fraction`; [`stepper`]).
//!
//! Why this one:
//! * **exact on the linear thermal part**: between two switches, outside the transformation
//!   band, the wire obeys `m·c·T' = P − h·A·(T − T_amb)`; the method reproduces its exponential
//!   solution, and its energy integrals, to rounding for any step — the thermal-only oracle
//!   test, and the firmware's closed-form bound, see the same trajectory;
//! * **stable for any step, stiffly accurate**: stiff modes (rate kinetics up to 10⁷ s⁻¹) enter
//!   only through `φ_k(h·J)`, bounded for any `h`; the step lands on the slow manifold;
//! * **cheap**: closed-form φ-functions of a 1×1 or 2×2 matrix ([`phi`]), no Newton iteration,
//!   no allocation.
//!
//! Steps end exactly on switching instants (gate changes, PWM edges) and on events located
//! inside a step (hysteresis reversals, band edges of the cosine hysteron): the hysteresis
//! branch is discrete state, changed only there, never inside the derivative function.
//!
//! The comparison methods are fixed-step: exponential Rosenbrock–Euler ([`Method::ExpEuler`],
//! the former default, with optional temperature-limited sub-steps) and classical RK4
//! ([`Method::Rk4`]), on the same derivative function.

pub mod accuracy;
pub mod exprb;
pub mod ode;
pub mod phi;
pub mod stepper;

use serde::Serialize;

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Method {
    /// Error-controlled exponential Rosenbrock pair exprb43 (the default).
    Exprb43,
    /// Fixed-step exponential Rosenbrock–Euler (comparison; the former default).
    ExpEuler,
    /// Classical fixed-step RK4 (comparison).
    Rk4,
}

impl Method {
    /// Short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Method::Exprb43 => "exprb43",
            Method::ExpEuler => "exp-euler",
            Method::Rk4 => "rk4",
        }
    }

    /// Whether the method controls its error (tolerance sweeps) or steps at a fixed size
    /// (step sweeps).
    pub fn is_adaptive(self) -> bool {
        self == Method::Exprb43
    }
}

impl From<crate::scene::MethodSpec> for Method {
    fn from(m: crate::scene::MethodSpec) -> Self {
        match m {
            crate::scene::MethodSpec::Exprb43 => Method::Exprb43,
            crate::scene::MethodSpec::ExpEuler => Method::ExpEuler,
            crate::scene::MethodSpec::Rk4 => Method::Rk4,
        }
    }
}

/// Work counters of an integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counters {
    /// Accepted thermal steps (summed over segments).
    pub steps: u64,
    /// Rejected step attempts of the error-controlled method.
    pub rejected_steps: u64,
    /// Events landed on (hysteresis reversals, band edges).
    pub events: u64,
    /// Derivative evaluations.
    pub derivative_evaluations: u64,
    /// Jacobian evaluations.
    pub jacobian_evaluations: u64,
    /// Linear solves of the mechanics Newton (factorisations of the bordered system).
    pub factorisations: u64,
    /// Mechanics solves.
    pub mechanics_solves: u64,
}

