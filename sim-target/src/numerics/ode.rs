//! The interface between a model and the integrators: a small autonomous ODE `y′ = f(y)` per
//! coil (inputs such as the gate duty and the hysteresis branch held constant by the model over
//! a step), its Jacobian, quadratures integrated along the trajectory, and event functions
//! whose sign changes the integrator locates inside its steps.
//!
//! The integrators ([`super::exprb`], [`super::stepper`]) know nothing about NiTi: the model
//! equations live in the physics module, which implements [`SmallOde`].

/// Most event functions a model may report at once.
pub const MAX_EVENTS: usize = 4;

/// Values of a model's event functions at one state (`len` of them are in use).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EventValues {
    /// The values; an event happens where one changes sign.
    pub values: [f64; MAX_EVENTS],
    /// How many are in use.
    pub len: usize,
}

impl EventValues {
    /// No events.
    pub const NONE: EventValues = EventValues {
        values: [0.0; MAX_EVENTS],
        len: 0,
    };

    /// Appends a value (ignored beyond [`MAX_EVENTS`]).
    pub fn push(&mut self, v: f64) {
        if let Some(slot) = self.values.get_mut(self.len) {
            *slot = v;
            self.len += 1;
        }
    }

    /// The values in use.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len.min(MAX_EVENTS)]
    }
}

/// A passive linear lag driven by the state: `L′ = β·(c·y + e − L)` (it does not feed back).
/// The integrators advance it exactly along their own step ([`super::exprb`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Lag<const N: usize> {
    /// Rate β (1/s).
    pub beta: f64,
    /// Coupling row `c`.
    #[serde(skip)]
    pub c: [f64; N],
    /// Offset `e`.
    pub e: f64,
}

impl<const N: usize> Lag<N> {
    /// `L′` at state `y` and lag value `l`.
    pub fn rate(&self, y: &[f64; N], l: f64) -> f64 {
        let cy: f64 = self.c.iter().zip(y).map(|(a, b)| a * b).sum();
        self.beta * (cy + self.e - l)
    }
}

/// A small autonomous ODE with `N` states and `Q` quadratures.
///
/// ```
/// use meshworm_sim::numerics::ode::SmallOde;
/// /// y′ = −y, with ∫ y dt alongside.
/// struct Decay;
/// impl SmallOde<1, 1> for Decay {
///     fn rhs(&self, y: &[f64; 1]) -> [f64; 1] { [-y[0]] }
///     fn rhs_jacobian(&self, y: &[f64; 1]) -> ([f64; 1], [[f64; 1]; 1]) { ([-y[0]], [[-1.0]]) }
///     fn quadrature(&self, y: &[f64; 1]) -> ([f64; 1], [[f64; 1]; 1]) { ([y[0]], [[1.0]]) }
/// }
/// let s = meshworm_sim::numerics::exprb::exprb43(&Decay, &[1.0], 1.0);
/// assert!((s.y[0] - (-1.0f64).exp()).abs() < 1e-15); // exact on linear problems
/// assert!((s.dq[0] - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
/// ```
pub trait SmallOde<const N: usize, const Q: usize> {
    /// `f(y)`.
    fn rhs(&self, y: &[f64; N]) -> [f64; N];
    /// `f(y)` and `J = ∂f/∂y`.
    fn rhs_jacobian(&self, y: &[f64; N]) -> ([f64; N], [[f64; N]; N]);
    /// Quadrature integrands `q(y)` and their gradients `∂q/∂y`.
    fn quadrature(&self, y: &[f64; N]) -> ([f64; Q], [[f64; N]; Q]);
    /// `f(y)` and the quadrature integrands `q(y)` at one state: what a step needs at each of
    /// its stage points. The default calls [`SmallOde::rhs`] and [`SmallOde::quadrature`]; a
    /// model whose two share their work (the coil's hysteron) evaluates it once.
    fn rhs_quadrature(&self, y: &[f64; N]) -> ([f64; N], [f64; Q]) {
        (self.rhs(y), self.quadrature(y).0)
    }
    /// A passive lag driven by the state, if the model has one (default: none).
    fn lag(&self) -> Option<Lag<N>> {
        None
    }
    /// Event functions at `y` (default: none).
    fn events(&self, _y: &[f64; N]) -> EventValues {
        EventValues::NONE
    }
    /// Puts a state back into the model's domain after a step (e.g. a fraction into [0, 1]);
    /// the default flushes subnormals to zero.
    fn project(&self, y: &mut [f64; N]) {
        for v in y.iter_mut() {
            *v = flush(*v);
        }
    }
}

/// `x`, or 0 if it is subnormal (below `f64::MIN_POSITIVE` in magnitude): subnormal arithmetic
/// is slow on common CPUs and carries no information here.
///
/// ```
/// assert_eq!(meshworm_sim::numerics::ode::flush(4.9e-324), 0.0);
/// assert_eq!(meshworm_sim::numerics::ode::flush(-1e-300), -1e-300);
/// ```
pub fn flush(x: f64) -> f64 {
    if x.abs() < f64::MIN_POSITIVE { 0.0 } else { x }
}

/// Absolute and relative tolerances of one ODE (per state: per-unit absolute tolerances).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance<const N: usize> {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance per state, in its unit.
    pub atol: [f64; N],
    /// Absolute tolerance of the model's lag (its unit), if it has one.
    pub lag_atol: f64,
}

impl<const N: usize> Tolerance<N> {
    /// Weighted max norm `maxᵢ |eᵢ| / (atolᵢ + rtol·max(|aᵢ|, |bᵢ|))` of an error `e` between
    /// states `a` and `b`; infinite if anything is not finite.
    pub fn norm(&self, e: &[f64; N], a: &[f64; N], b: &[f64; N]) -> f64 {
        let mut worst = 0.0_f64;
        for i in 0..N {
            let w = self.atol[i] + self.rtol * a[i].abs().max(b[i].abs());
            let r = (e[i] / w).abs();
            if !r.is_finite() {
                return f64::INFINITY;
            }
            worst = worst.max(r);
        }
        worst
    }

    /// The lag's share of the norm: `|e| / (lag_atol + rtol·max(|a|, |b|))`.
    pub fn lag_norm(&self, e: f64, a: f64, b: f64) -> f64 {
        let r = (e / (self.lag_atol + self.rtol * a.abs().max(b.abs()))).abs();
        if r.is_finite() { r } else { f64::INFINITY }
    }
}
