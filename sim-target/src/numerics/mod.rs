//! Integrators and the error-against-run-time machinery.
//!
//! # The default method: exprb43, error-controlled, per coil
//!
//! Per segment the state is the wire temperature `T` and the temperature `Tₘ` of the mesh node
//! under the coil (and, with rate-based kinetics, the martensite fraction `ξ`); the coils are
//! thermally independent, so every coil is integrated
//! on its own step sequence ([`crate::physics::coil`]). The default method is the exponential
//! Rosenbrock pair exprb43 ([`exprb`]: order 4, embedded order 3, one Jacobian and two extra
//! derivative evaluations per step), with a step-size controller on the embedded estimate in
//! the weighted max norm, per-unit absolute tolerances (`numerics.rtol`,
//! `numerics.atol.temperature_k`, `numerics.atol.fraction`; [`stepper`]).
//!
//! Why this one:
//! * **exact on the linear thermal part**: between two switches, outside the transformation
//!   band, the wire and the mesh node obey a linear 2×2 system
//!   (`C·T′ = P − G_a·(T − Tₐ) − G_c·(T − Tₘ)`, `Cₘ·Tₘ′ = G_c·(T − Tₘ) − G_m·(Tₘ − Tₐ)`); the
//!   method reproduces its exponential solution, and its energy integrals, to rounding for any
//!   step — the thermal-only oracle test, and the firmware's closed-form bound, see the same
//!   trajectory;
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
//!
//! # The interface to the thermal model (what a new wire model supplies)
//!
//! The integrators see a coil only through [`ode::SmallOde<N, Q>`], implemented today by
//! [`crate::physics::thermal::AlgebraicOde`] (`N = 2`, state `[T, Tₘ]`) and
//! [`crate::physics::thermal::RateOde`] (`N = 3`, state `[T, Tₘ, ξ]`), built per step by
//! `WireModel::algebraic_ode` / `WireModel::rate_ode` from the coil's discrete state (the
//! hysteresis branch and its reversal point) and the instantaneous gate duty, both **held
//! constant over a step**. A replacement model (a different hysteron, heat-flow terms,
//! more states up to the `[f64; 3]` the coil stores) plugs in by implementing the same trait:
//!
//! * `rhs(y)` — the right-hand side `f(y)` in SI units (K/s, 1/s), smooth between events; no
//!   branch decisions, no clamping of a genuine model violation (return a non-finite value
//!   and the step is rejected, then reported).
//! * `rhs_jacobian(y)` — `f(y)` and the exact `J = ∂f/∂y`. **`J` is the linear part the
//!   method integrates exactly**: exprb43 splits `f(y) = f(y₀) + J·(y − y₀) + r(y)` at each step
//!   start and integrates the linear part with `φ_k(h·J)` (closed form for 1×1 and 2×2, the
//!   matrix exponential of the augmented matrix for 3×3, [`phi`]). If `f` is linear with this
//!   `J` (the wire and its mesh node outside the transformation band at a constant drive), the
//!   step is exact for any `h`; stiff
//!   modes (rate kinetics, `−k`) must appear in `J`, or the method loses its stability for them.
//!   A wrong `J` is not a crash: it only costs steps (the embedded estimate sees it).
//! * `quadrature(y)` — integrands `[P, G_a·(T − Tₐ) + G_m·(Tₘ − Tₐ)]` (W: the power and the
//!   heat given to the air) and their gradients; the step integrates them along its own
//!   solution, which is how the energy balance `∫P dt = C·ΔT + Cₘ·ΔTₘ + ∫(to air) dt + latent`
//!   is kept to the tolerance.
//! * `lag()` — an optional passive linear lag driven by the state, advanced exactly along the
//!   step; it does not feed back (the coil model has none: its mesh node is a state).
//! * `events(y)` — event functions whose sign changes the stepper locates inside a step
//!   ([`stepper`]); by convention index 0 is the hysteresis **reversal** (the model's discrete
//!   branch is changed there, in `physics::coil`, never inside `rhs`), further ones are kinks
//!   of `f` (band edges) where the step merely restarts.
//! * `project(y)` — puts an accepted state back into the model's domain (ξ into `[0, 1]`,
//!   subnormals flushed); not a place to hide a model error.
//!
//! Tolerances are per unit (`numerics.atol.temperature_k`, `numerics.atol.fraction`) and
//! relative (`numerics.rtol`), in the weighted max norm of [`ode::Tolerance`].

pub mod accuracy;
pub mod exprb;
pub mod ode;
pub mod phi;
pub mod stepper;
pub mod trig;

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
