//! Supply, Joule heating, the lumped NiTi thermal ODE and the hysteretic phase fraction.
//!
//! Per segment (one coil):
//!
//! ```text
//! m·c·dT/dt = P − h·A·(T − T_amb) + m·L·dξ/dt,     P = duty·I²·R(ξ)
//! ```
//!
//! * `I` is the regulated supply current, limited by the compliance voltage (`I ≤ V/R`).
//! * `R(ξ) = ξ·R_M + (1 − ξ)·R_A`: `R_M = R′·length` (R′ is the room-temperature table value,
//!   i.e. martensite), `R_A = R_M·ρ_A/ρ_M` (the scene's resistivities, either order).
//! * Heating (ξ falling) absorbs the latent heat `m·L` per unit of ξ, cooling releases it.
//! * One lumped temperature per wire: Biot ≈ 2e-4.
//!
//! The martensite fraction ξ follows a hysteron with **branch memory** ([`Branch`]): on the
//! heating branch `ξ = ξᵣ·g_A(T)/g_A(Tᵣ)`, on the cooling branch
//! `1 − ξ = (1 − ξᵣ)·h_M(T)/h_M(Tᵣ)`, where `(Tᵣ, ξᵣ)` is the reversal point and `g_A`, `h_M`
//! the major-loop shapes (Liang–Rogers cosine or logistic). Scaling through the reversal point
//! keeps ξ continuous at every reversal (minor loops included). The branch is discrete state,
//! changed only at step boundaries with a dead band (see [`crate::numerics`]).
//!
//! With `algebraic` kinetics ξ is a function of T on the branch, and the latent heat acts as an
//! extra heat capacity `−m·L·∂ξ/∂T`; with `rate` kinetics ξ is a state relaxing to the branch
//! value with rate k (stiff).

use super::coil::Track;
use crate::numerics::ode::{EventValues, Lag, SmallOde, flush};
use crate::scene::{
    HysteronShape, MeshThermalSpec, PhaseKinetics, PhaseSpec, SupplySpec, WireSpec,
};

/// Direction of the hysteresis branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Direction {
    /// Temperature rising: martensite → austenite.
    Heating,
    /// Temperature falling: austenite → martensite.
    Cooling,
}

/// Transformation temperatures and branch shape.
#[derive(Debug, Clone, Copy)]
pub struct Hysteron {
    shape: HysteronShape,
    a_s: f64,
    a_f: f64,
    m_s: f64,
    m_f: f64,
}

/// Value and first two temperature derivatives.
#[derive(Debug, Clone, Copy)]
struct D2 {
    v: f64,
    d1: f64,
    d2: f64,
}

impl Hysteron {
    /// `g_A`: 1 below As, 0 above Af (heating major loop).
    fn g_a(&self, t: f64) -> D2 {
        match self.shape {
            HysteronShape::Cosine => {
                if t <= self.a_s {
                    D2 {
                        v: 1.0,
                        d1: 0.0,
                        d2: 0.0,
                    }
                } else if t >= self.a_f {
                    D2 {
                        v: 0.0,
                        d1: 0.0,
                        d2: 0.0,
                    }
                } else {
                    let a = std::f64::consts::PI / (self.a_f - self.a_s);
                    let x = a * (t - self.a_s);
                    D2 {
                        v: 0.5 * (1.0 + x.cos()),
                        d1: -0.5 * a * x.sin(),
                        d2: -0.5 * a * a * x.cos(),
                    }
                }
            }
            HysteronShape::Sigmoid => {
                let w = (self.a_f - self.a_s) / (2.0 * 99f64.ln());
                let c = 0.5 * (self.a_s + self.a_f);
                let g = 1.0 / (1.0 + ((t - c) / w).exp());
                let d1 = -g * (1.0 - g) / w;
                D2 {
                    v: g,
                    d1,
                    d2: -d1 * (1.0 - 2.0 * g) / w,
                }
            }
        }
    }

    /// `h_M`: 1 above Ms, 0 below Mf (cooling major loop is `1 − ξ = h_M`).
    fn h_m(&self, t: f64) -> D2 {
        match self.shape {
            HysteronShape::Cosine => {
                if t >= self.m_s {
                    D2 {
                        v: 1.0,
                        d1: 0.0,
                        d2: 0.0,
                    }
                } else if t <= self.m_f {
                    D2 {
                        v: 0.0,
                        d1: 0.0,
                        d2: 0.0,
                    }
                } else {
                    let b = std::f64::consts::PI / (self.m_s - self.m_f);
                    let x = b * (t - self.m_f);
                    D2 {
                        v: 0.5 * (1.0 - x.cos()),
                        d1: 0.5 * b * x.sin(),
                        d2: 0.5 * b * b * x.cos(),
                    }
                }
            }
            HysteronShape::Sigmoid => {
                let w = (self.m_s - self.m_f) / (2.0 * 99f64.ln());
                let c = 0.5 * (self.m_s + self.m_f);
                let h = 1.0 / (1.0 + (-(t - c) / w).exp());
                let d1 = h * (1.0 - h) / w;
                D2 {
                    v: h,
                    d1,
                    d2: d1 * (1.0 - 2.0 * h) / w,
                }
            }
        }
    }
}

/// Branch memory of the hysteron: discrete state.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Branch {
    /// Heating or cooling.
    pub direction: Direction,
    /// Temperature at the reversal (°C).
    pub reversal_temperature_c: f64,
    /// Martensite fraction at the reversal.
    pub reversal_fraction: f64,
    /// `g_A(Tᵣ)` (heating) or `h_M(Tᵣ)` (cooling).
    norm: f64,
    /// Most extreme temperature reached on this branch (max heating, min cooling).
    pub extreme_c: f64,
}

const NORM_FLOOR: f64 = 1e-12;

impl Branch {
    fn new(h: &Hysteron, direction: Direction, t_r: f64, xi_r: f64) -> Branch {
        let norm = match direction {
            Direction::Heating => h.g_a(t_r).v,
            Direction::Cooling => h.h_m(t_r).v,
        };
        Branch {
            direction,
            reversal_temperature_c: t_r,
            reversal_fraction: xi_r.clamp(0.0, 1.0),
            norm,
            extreme_c: t_r,
        }
    }

    /// ξ and its first two temperature derivatives on this branch (unclamped derivatives).
    fn xi(&self, h: &Hysteron, t: f64) -> D2 {
        let xr = self.reversal_fraction;
        if self.norm < NORM_FLOOR {
            // Reversal beyond the end of the band: follow the major loop, never moving ξ
            // against the branch (only reachable with rate kinetics, where ξ lags).
            return match self.direction {
                Direction::Heating => {
                    let g = h.g_a(t);
                    if g.v < xr {
                        g
                    } else {
                        D2 {
                            v: xr,
                            d1: 0.0,
                            d2: 0.0,
                        }
                    }
                }
                Direction::Cooling => {
                    let m = h.h_m(t);
                    let v = 1.0 - m.v;
                    if v > xr {
                        D2 {
                            v,
                            d1: -m.d1,
                            d2: -m.d2,
                        }
                    } else {
                        D2 {
                            v: xr,
                            d1: 0.0,
                            d2: 0.0,
                        }
                    }
                }
            };
        }
        match self.direction {
            Direction::Heating => {
                let g = h.g_a(t);
                let s = xr / self.norm;
                D2 {
                    v: (s * g.v).clamp(0.0, 1.0),
                    d1: s * g.d1,
                    d2: s * g.d2,
                }
            }
            Direction::Cooling => {
                let m = h.h_m(t);
                let s = (1.0 - xr) / self.norm;
                D2 {
                    v: (1.0 - s * m.v).clamp(0.0, 1.0),
                    d1: -s * m.d1,
                    d2: -s * m.d2,
                }
            }
        }
    }
}

/// Derived constants of one coil's wire and supply.
#[derive(Debug, Clone)]
pub struct WireModel {
    /// m·c (J/K).
    pub heat_capacity_j_k: f64,
    /// m·L: latent heat of a full transformation (J).
    pub latent_j: f64,
    /// h·A (W/K).
    pub conductance_w_k: f64,
    /// Resistance in martensite (Ω).
    pub resistance_martensite_ohm: f64,
    /// Resistance in austenite (Ω).
    pub resistance_austenite_ohm: f64,
    /// Regulated current (A).
    pub current_a: f64,
    /// Compliance voltage (V), if limited.
    pub compliance_v: Option<f64>,
    /// Ambient (°C).
    pub ambient_c: f64,
    /// Wire temperature above which the wire is damaged (°C).
    pub max_temperature_c: f64,
    /// Glass transition of the mesh at the coil (°C), if the mesh temperature is modelled.
    pub glass_transition_c: Option<f64>,
    hysteron: Hysteron,
    kinetics: Option<PhaseKinetics>,
    rate_per_s: f64,
    dead_band_k: f64,
    mesh: Option<(f64, f64)>,
}

/// Thermal and phase state of one coil.
#[derive(Debug, Clone)]
pub struct CoilState {
    /// Wire temperature (°C).
    pub temperature_c: f64,
    /// Martensite fraction ξ ∈ [0, 1].
    pub xi: f64,
    /// Branch memory.
    pub branch: Branch,
    /// ∫ I²R dt (J).
    pub energy_in_j: f64,
    /// ∫ h·A·(T − T_amb) dt (J).
    pub energy_convected_j: f64,
    /// Mesh contact temperature (°C), if modelled.
    pub mesh_temperature_c: f64,
    /// Peak wire temperature seen (°C).
    pub peak_temperature_c: f64,
    /// Peak mesh temperature seen (°C).
    pub peak_mesh_temperature_c: f64,
    /// Initial temperature (for the energy balance).
    pub initial_temperature_c: f64,
    /// Initial fraction (for the energy balance).
    pub initial_xi: f64,
    /// Effective duty of the last interval (for the current/power truth).
    pub duty: f64,
    /// When and how far the wire passed [`WireModel::max_temperature_c`], if it did.
    pub wire_damage: Option<Exceedance>,
    /// When and how far the mesh passed [`WireModel::glass_transition_c`], if it did.
    pub mesh_damage: Option<Exceedance>,
    /// The integrator's memory (committed time, step proposal, the step running ahead).
    pub track: Track,
}

/// A temperature that passed its limit: when it first did, and its highest value so far.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Exceedance {
    /// The limit (°C).
    pub limit_c: f64,
    /// Simulated time the limit was first passed (s).
    pub first_time_s: f64,
    /// Highest temperature so far (°C).
    pub peak_c: f64,
    /// When it was reached (s).
    pub peak_time_s: f64,
}

/// How the wire temperature moved over one step (for the mesh lag and the peaks inside it).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Path {
    /// `T(t) = T∞ + (T₀ − T∞)·e^{−λt}` (exact steps outside the transformation band).
    Exponential { t_inf: f64, lambda: f64 },
    /// Straight from the start to the end value (fixed-step methods).
    Linear,
}

impl WireModel {
    /// Builds the model; `phase = None` means no transformation (constant martensite).
    pub fn new(
        wire: &WireSpec,
        supply: &SupplySpec,
        phase: Option<&PhaseSpec>,
        mesh: Option<&MeshThermalSpec>,
        ambient_c: f64,
    ) -> WireModel {
        let area = std::f64::consts::PI * wire.diameter_m * wire.diameter_m / 4.0;
        let mass = wire.density_kg_m3 * area * wire.length_m;
        let surface = std::f64::consts::PI * wire.diameter_m * wire.length_m;
        let r_m = wire.resistance_per_m * wire.length_m;
        let r_a = r_m * wire.resistivity_austenite_uohm_cm / wire.resistivity_martensite_uohm_cm;
        WireModel {
            heat_capacity_j_k: mass * wire.specific_heat_j_kgk,
            latent_j: if phase.is_some() {
                mass * wire.latent_heat_j_kg
            } else {
                0.0
            },
            conductance_w_k: wire.convection_w_m2k * surface,
            resistance_martensite_ohm: r_m,
            resistance_austenite_ohm: r_a,
            current_a: supply.current_a,
            compliance_v: supply.compliance_v,
            ambient_c,
            max_temperature_c: wire.max_temperature_c,
            glass_transition_c: mesh.map(|m| m.glass_transition_c),
            hysteron: Hysteron {
                shape: phase.map(|p| p.shape).unwrap_or_default(),
                a_s: wire.as_c,
                a_f: wire.af_c,
                m_s: wire.ms_c,
                m_f: wire.mf_c,
            },
            kinetics: phase.map(|p| p.kinetics),
            rate_per_s: phase.map(|p| p.rate_per_s).unwrap_or(0.0),
            dead_band_k: phase.map(|p| p.dead_band_k).unwrap_or(0.0),
            mesh: mesh.map(|m| (m.coupling_fraction, m.time_constant_s)),
        }
    }

    /// Wire mass-specific thermal time constant m·c/(h·A) (s).
    pub fn time_constant_s(&self) -> f64 {
        self.heat_capacity_j_k / self.conductance_w_k
    }

    /// Resistance at martensite fraction ξ (Ω).
    pub fn resistance(&self, xi: f64) -> f64 {
        xi * self.resistance_martensite_ohm + (1.0 - xi) * self.resistance_austenite_ohm
    }

    /// Coil current with the gate fully on at resistance `r` (A).
    pub fn on_current(&self, r: f64) -> f64 {
        match self.compliance_v {
            Some(v) => self.current_a.min(v / r),
            None => self.current_a,
        }
    }

    /// Power and dP/dR at duty `duty`, resistance `r`.
    fn power(&self, duty: f64, r: f64) -> (f64, f64) {
        let i = self.on_current(r);
        let p = duty * i * i * r;
        let limited = self.compliance_v.is_some_and(|v| self.current_a > v / r);
        let dp_dr = if limited { -p / r } else { duty * i * i };
        (p, dp_dr)
    }

    /// Initial state at temperature `t0`: fully martensitic far below, then heated to `t0`.
    pub fn initial_state(&self, t0: f64) -> CoilState {
        let mut branch = Branch::new(
            &self.hysteron,
            Direction::Heating,
            t0.min(self.hysteron.a_s) - 200.0,
            1.0,
        );
        let xi = if self.kinetics.is_some() {
            branch.xi(&self.hysteron, t0).v
        } else {
            1.0
        };
        branch.extreme_c = t0;
        CoilState {
            temperature_c: t0,
            xi,
            branch,
            energy_in_j: 0.0,
            energy_convected_j: 0.0,
            mesh_temperature_c: self.ambient_c
                + self.mesh.map(|(k, _)| k).unwrap_or(0.0) * (t0 - self.ambient_c),
            peak_temperature_c: t0,
            peak_mesh_temperature_c: self.ambient_c,
            initial_temperature_c: t0,
            initial_xi: xi,
            duty: 0.0,
            wire_damage: None,
            mesh_damage: None,
            track: Track::default(),
        }
    }

    /// The external heat balance `P − h·A·(T − T_amb)` at temperature `t`, fraction `xi` and
    /// instantaneous duty `duty` (the sign of dT/dt without latent heat).
    fn heat_balance(&self, t: f64, xi: f64, duty: f64) -> f64 {
        let (p, _) = self.power(duty, self.resistance(xi.clamp(0.0, 1.0)));
        p - self.conductance_w_k * (t - self.ambient_c)
    }

    /// The ODE of one coil with algebraic (or no) kinetics, state `[T]`, between two events
    /// at instantaneous duty `duty` on `branch`.
    pub fn algebraic_ode<'a>(&'a self, branch: &'a Branch, duty: f64) -> AlgebraicOde<'a> {
        AlgebraicOde {
            wire: self,
            branch,
            duty,
        }
    }

    /// The ODE of one coil with rate kinetics, state `[T, ξ]`.
    pub fn rate_ode<'a>(&'a self, branch: &'a Branch, duty: f64) -> RateOde<'a> {
        RateOde {
            wire: self,
            branch,
            duty,
        }
    }

    /// Dimension of the ODE (1: T; 2: T and ξ).
    pub fn dimension(&self) -> usize {
        if self.kinetics == Some(PhaseKinetics::Rate) {
            2
        } else {
            1
        }
    }

    /// Writes an ODE state back into the coil (ξ from the branch for algebraic kinetics).
    pub fn set_state(&self, s: &mut CoilState, y: &[f64; 2]) {
        s.temperature_c = y[0];
        match self.kinetics {
            Some(PhaseKinetics::Rate) => s.xi = y[1].clamp(0.0, 1.0),
            Some(PhaseKinetics::Algebraic) => s.xi = s.branch.xi(&self.hysteron, y[0]).v,
            None => {}
        }
    }

    /// ξ and dξ/dt of a state with derivative `f` (for interpolating the fraction).
    pub fn fraction_and_rate(&self, branch: &Branch, y: &[f64; 2], f: &[f64; 2]) -> (f64, f64) {
        match self.kinetics {
            Some(PhaseKinetics::Rate) => (y[1].clamp(0.0, 1.0), f[1]),
            Some(PhaseKinetics::Algebraic) => {
                let x = branch.xi(&self.hysteron, y[0]);
                (x.v, x.d1 * f[0])
            }
            None => (1.0, 0.0),
        }
    }

    /// Branch decision (an event, never inside the derivative): the branch follows the sign of
    /// the external heat balance `N = P − h·A·(T − T_amb)` (the sign of dT/dt in the algebraic
    /// model), reversing at the current state only when `N` opposes the branch by more than
    /// the dead band `h·A·dead_band_k` (a temperature dead band about the equilibrium
    /// temperature). Returns whether it reversed.
    pub fn update_branch(&self, s: &mut CoilState, duty: f64) -> bool {
        if self.kinetics.is_none() {
            return false;
        }
        let t = s.temperature_c;
        let n = self.heat_balance(t, s.xi, duty);
        let band = self.conductance_w_k * self.dead_band_k;
        let dir = s.branch.direction;
        let reverse = match dir {
            Direction::Heating => n < -band,
            Direction::Cooling => n > band,
        };
        if reverse {
            let new_dir = match dir {
                Direction::Heating => Direction::Cooling,
                Direction::Cooling => Direction::Heating,
            };
            self.rebranch(s, new_dir);
        } else {
            match dir {
                Direction::Heating => s.branch.extreme_c = s.branch.extreme_c.max(t),
                Direction::Cooling => s.branch.extreme_c = s.branch.extreme_c.min(t),
            }
        }
        reverse
    }

    /// Starts a new branch in direction `dir` at the coil's current state (ξ kept exactly
    /// continuous).
    pub(crate) fn rebranch(&self, s: &mut CoilState, dir: Direction) {
        let t = s.temperature_c;
        s.branch = Branch::new(&self.hysteron, dir, t, s.xi);
        if self.kinetics == Some(PhaseKinetics::Algebraic) {
            s.xi = s.branch.xi(&self.hysteron, t).v;
        }
    }

    /// The exact path of the wire over a step in which ξ did not move: `(T∞, λ)` at `duty`.
    pub(crate) fn linear_path(&self, xi: f64, duty: f64) -> Path {
        let (p, _) = self.power(duty, self.resistance(xi));
        Path::Exponential {
            t_inf: self.ambient_c + p / self.conductance_w_k,
            lambda: self.conductance_w_k / self.heat_capacity_j_k,
        }
    }

    /// Book-keeping after a step from `start` (s) of length `h` from wire temperature `before`:
    /// the mesh lag along the wire's path, the peaks and any passed limit.
    pub(crate) fn finish_step(
        &self,
        s: &mut CoilState,
        start: f64,
        h: f64,
        before: f64,
        path: Path,
    ) {
        // the wire is monotone along either path: its extremes are at the ends
        let after = s.temperature_c;
        s.peak_temperature_c = s.peak_temperature_c.max(after);
        if after > self.max_temperature_c || s.wire_damage.is_some_and(|d| after > d.peak_c) {
            let first = crossing_time(before, after, self.max_temperature_c, h, path);
            record(
                &mut s.wire_damage,
                self.max_temperature_c,
                start + first,
                after,
                start + h,
            );
        }
        self.step_mesh(s, start, h, before, path);
        if self.kinetics.is_some() {
            let t = s.temperature_c;
            match s.branch.direction {
                Direction::Heating => s.branch.extreme_c = s.branch.extreme_c.max(t),
                Direction::Cooling => s.branch.extreme_c = s.branch.extreme_c.min(t),
            }
        }
    }

    /// The mesh lag `dTₘ/dt = (Tₐ + k·(T − Tₐ) − Tₘ)/τₘ` over the step, exact along the
    /// wire's path, with the highest value inside the step (the mesh keeps warming after the
    /// wire has started to cool).
    fn step_mesh(&self, s: &mut CoilState, start: f64, h: f64, before: f64, path: Path) {
        let Some((k, tau)) = self.mesh else {
            return;
        };
        let beta = 1.0 / tau;
        let ta = self.ambient_c;
        let m0 = s.mesh_temperature_c;
        // target u(t) = ta + k·(T(t) − ta)
        let (value, peak, peak_at) = match path {
            Path::Exponential { t_inf, lambda } => {
                let a = ta + k * (t_inf - ta);
                let b = k * (before - t_inf);
                mesh_exponential(m0, a, b, lambda, beta, h)
            }
            Path::Linear => {
                let u0 = ta + k * (before - ta);
                let u1 = ta + k * (s.temperature_c - ta);
                mesh_linear(m0, u0, (u1 - u0) / h, beta, h)
            }
        };
        s.mesh_temperature_c = value;
        s.peak_mesh_temperature_c = s.peak_mesh_temperature_c.max(peak);
        if let Some(tg) = self.glass_transition_c
            && (peak > tg || s.mesh_damage.is_some_and(|d| peak > d.peak_c))
        {
            // first passage: the mesh rises monotonically to its peak inside a step
            let first = if m0 > tg {
                0.0
            } else {
                crossing_time(m0, peak, tg, peak_at, Path::Linear)
            };
            record(&mut s.mesh_damage, tg, start + first, peak, start + peak_at);
        }
    }

    /// Current (RMS over PWM) and power now, for the truth snapshot.
    pub fn current_and_power(&self, s: &CoilState) -> (f64, f64) {
        let r = self.resistance(s.xi);
        let i = self.on_current(r);
        (i * s.duty.sqrt(), s.duty * i * i * r)
    }

    /// Exact temperature of the thermal-only model (no transformation) after `dt` at constant
    /// duty, from `t0` (the oracle for tests).
    pub fn exact_thermal_only(&self, t0: f64, duty: f64, dt: f64) -> f64 {
        let r = self.resistance_martensite_ohm;
        let (p, _) = self.power(duty, r);
        let t_eq = self.ambient_c + p / self.conductance_w_k;
        let lambda = self.conductance_w_k / self.heat_capacity_j_k;
        t_eq + (t0 - t_eq) * (-lambda * dt).exp()
    }

    /// True if the model transforms (has a phase model).
    pub fn has_phase(&self) -> bool {
        self.kinetics.is_some()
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

/// When (from the step start) a value moving from `v0` to `v1` over `h` along `path` first
/// reaches `limit` (0 if it starts above).
fn crossing_time(v0: f64, v1: f64, limit: f64, h: f64, path: Path) -> f64 {
    if v0 >= limit {
        return 0.0;
    }
    if v1 <= v0 {
        return h;
    }
    let t = match path {
        Path::Exponential { t_inf, lambda } if lambda > 0.0 && t_inf > limit => {
            -((limit - t_inf) / (v0 - t_inf)).ln() / lambda
        }
        _ => h * (limit - v0) / (v1 - v0),
    };
    if t.is_finite() { t.clamp(0.0, h) } else { h }
}

/// `M' = β(u − M)` with `u(t) = a + b·e^{−λt}` from `m0` over `h`: `(M(h), max M, when)`.
fn mesh_exponential(m0: f64, a: f64, b: f64, lambda: f64, beta: f64, h: f64) -> (f64, f64, f64) {
    let d = beta - lambda;
    let eval = |t: f64| {
        let el = (-lambda * t).exp();
        let eb = (-beta * t).exp();
        let phi = if d == 0.0 {
            t * el
        } else if (d * t).abs() < 1.0 {
            -el * (-d * t).exp_m1() / d
        } else {
            (el - eb) / d
        };
        a + (m0 - a) * eb + beta * b * phi
    };
    let end = eval(h);
    let (mut peak, mut at) = if end > m0 { (end, h) } else { (m0, 0.0) };
    // M = a + c_l·e^{−λt} + c_b·e^{−βt}: one interior extremum at most
    let t_star = if d.abs() <= 1e-12 * lambda.max(beta) {
        (b != 0.0).then(|| 1.0 / beta - (m0 - a) / (beta * b))
    } else {
        let c_l = beta * b / d;
        let c_b = (m0 - a) - c_l;
        let ratio = -beta * c_b / (lambda * c_l);
        (c_l != 0.0 && lambda > 0.0 && ratio > 0.0).then(|| ratio.ln() / d)
    };
    if let Some(t) = t_star.filter(|t| t.is_finite() && *t > 0.0 && *t < h) {
        let v = eval(t);
        if v > peak {
            peak = v;
            at = t;
        }
    }
    (end, peak, at)
}

/// `M' = β(u − M)` with `u(t) = u0 + g·t` from `m0` over `h`: `(M(h), max M, when)`.
fn mesh_linear(m0: f64, u0: f64, g: f64, beta: f64, h: f64) -> (f64, f64, f64) {
    // M(t) = u(t) − g/β + (m0 − u0 + g/β)·e^{−βt}
    let c = m0 - u0 + g / beta;
    let eval = |t: f64| u0 + g * t - g / beta + c * (-beta * t).exp();
    let end = eval(h);
    let (mut peak, mut at) = if end > m0 { (end, h) } else { (m0, 0.0) };
    // M'(t) = g − β·c·e^{−βt} = 0
    if g != 0.0 && c != 0.0 {
        let ratio = g / (beta * c);
        if ratio > 0.0 && ratio < 1.0 {
            let t = -ratio.ln() / beta;
            if t > 0.0 && t < h {
                let v = eval(t);
                if v > peak {
                    peak = v;
                    at = t;
                }
            }
        }
    }
    (end, peak, at)
}

/// The ODE of a coil with algebraic kinetics (ξ a function of T on the branch): state `[T]`,
/// quadratures `[P, h·A·(T − T_amb)]`.
///
/// `dT/dt = (P(ξ(T)) − h·A·(T − T_amb)) / (m·c − m·L·∂ξ/∂T)`: the latent heat acts as an
/// extra heat capacity inside the band.
#[derive(Debug, Clone, Copy)]
pub struct AlgebraicOde<'a> {
    wire: &'a WireModel,
    branch: &'a Branch,
    duty: f64,
}

impl AlgebraicOde<'_> {
    /// (f, J, P, dP/dT).
    fn eval(&self, t: f64) -> (f64, f64, f64, f64) {
        let w = self.wire;
        let (xi, xi_t, xi_tt) = if w.kinetics.is_some() {
            let x = self.branch.xi(&w.hysteron, t);
            (x.v, x.d1, x.d2)
        } else {
            (1.0, 0.0, 0.0)
        };
        let r = w.resistance(xi);
        let (p, dp_dr) = w.power(self.duty, r);
        let r_xi = w.resistance_martensite_ohm - w.resistance_austenite_ohm;
        let n = p - w.conductance_w_k * (t - w.ambient_c);
        let cap = w.heat_capacity_j_k - w.latent_j * xi_t;
        let p_t = dp_dr * r_xi * xi_t;
        let n_t = p_t - w.conductance_w_k;
        let cap_t = -w.latent_j * xi_tt;
        (n / cap, (n_t * cap - n * cap_t) / (cap * cap), p, p_t)
    }
}

impl SmallOde<1, 2> for AlgebraicOde<'_> {
    fn rhs(&self, y: &[f64; 1]) -> [f64; 1] {
        [self.eval(y[0]).0]
    }
    fn rhs_jacobian(&self, y: &[f64; 1]) -> ([f64; 1], [[f64; 1]; 1]) {
        let (f, j, _, _) = self.eval(y[0]);
        ([f], [[j]])
    }
    fn quadrature(&self, y: &[f64; 1]) -> ([f64; 2], [[f64; 1]; 2]) {
        let (_, _, p, p_t) = self.eval(y[0]);
        let g = self.wire.conductance_w_k;
        ([p, g * (y[0] - self.wire.ambient_c)], [[p_t], [g]])
    }
    fn lag(&self) -> Option<Lag<1>> {
        self.wire.mesh_lag()
    }
    fn events(&self, y: &[f64; 1]) -> EventValues {
        let xi = if self.wire.kinetics.is_some() {
            self.branch.xi(&self.wire.hysteron, y[0]).v
        } else {
            1.0
        };
        self.wire.event_values(self.branch, y[0], xi, self.duty)
    }
}

/// The ODE of a coil with rate kinetics `dξ/dt = −k·(ξ − ξ_eq(T))`: state `[T, ξ]`,
/// quadratures `[P, h·A·(T − T_amb)]`.
#[derive(Debug, Clone, Copy)]
pub struct RateOde<'a> {
    wire: &'a WireModel,
    branch: &'a Branch,
    duty: f64,
}

impl RateOde<'_> {
    fn eval(&self, t: f64, xi: f64) -> ([f64; 2], [[f64; 2]; 2], f64, f64) {
        let w = self.wire;
        let eq = self.branch.xi(&w.hysteron, t);
        let k = w.rate_per_s;
        let dxi = -k * (xi - eq.v);
        let r = w.resistance(xi.clamp(0.0, 1.0));
        let (p, dp_dr) = w.power(self.duty, r);
        let r_xi = w.resistance_martensite_ohm - w.resistance_austenite_ohm;
        let p_xi = dp_dr * r_xi;
        let c = w.heat_capacity_j_k;
        let dt = (p - w.conductance_w_k * (t - w.ambient_c) + w.latent_j * dxi) / c;
        let j = [
            [
                (-w.conductance_w_k + w.latent_j * k * eq.d1) / c,
                (p_xi - w.latent_j * k) / c,
            ],
            [k * eq.d1, -k],
        ];
        ([dt, dxi], j, p, p_xi)
    }
}

impl SmallOde<2, 2> for RateOde<'_> {
    fn rhs(&self, y: &[f64; 2]) -> [f64; 2] {
        self.eval(y[0], y[1]).0
    }
    fn rhs_jacobian(&self, y: &[f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
        let (f, j, _, _) = self.eval(y[0], y[1]);
        (f, j)
    }
    fn quadrature(&self, y: &[f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
        let (_, _, p, p_xi) = self.eval(y[0], y[1]);
        let g = self.wire.conductance_w_k;
        (
            [p, g * (y[0] - self.wire.ambient_c)],
            [[0.0, p_xi], [g, 0.0]],
        )
    }
    fn lag(&self) -> Option<Lag<2>> {
        self.wire.mesh_lag()
    }
    fn events(&self, y: &[f64; 2]) -> EventValues {
        self.wire.event_values(self.branch, y[0], y[1], self.duty)
    }
    fn project(&self, y: &mut [f64; 2]) {
        y[0] = flush(y[0]);
        // ξ stays a fraction; a value that decays towards 0 or 1 is flushed before it turns
        // subnormal (slow arithmetic, no information)
        let xi = y[1].clamp(0.0, 1.0);
        y[1] = if xi < 1e-300 {
            0.0
        } else if 1.0 - xi < 1e-300 {
            1.0
        } else {
            xi
        };
    }
}

impl WireModel {
    /// Event functions of a coil on `branch`: [0] the branch reversal (the heat balance
    /// crossing the dead band against the branch), then the band edges of the branch (kinks
    /// of the cosine hysteron, where the step restarts).
    fn event_values(&self, branch: &Branch, t: f64, xi: f64, duty: f64) -> EventValues {
        let mut e = EventValues::NONE;
        if self.kinetics.is_none() {
            return e;
        }
        let n = self.heat_balance(t, xi, duty);
        let band = self.conductance_w_k * self.dead_band_k;
        e.push(match branch.direction {
            Direction::Heating => n + band,
            Direction::Cooling => n - band,
        });
        if self.hysteron.shape == HysteronShape::Cosine {
            let (lo, hi) = match branch.direction {
                Direction::Heating => (self.hysteron.a_s, self.hysteron.a_f),
                Direction::Cooling => (self.hysteron.m_f, self.hysteron.m_s),
            };
            e.push(t - lo);
            e.push(t - hi);
        }
        e
    }

    /// The mesh lag as a passive lag of the ODE's state: `Tₘ′ = (Tₐ + k·(T − Tₐ) − Tₘ)/τₘ`.
    pub fn mesh_lag<const N: usize>(&self) -> Option<Lag<N>> {
        let (k, tau) = self.mesh?;
        let mut c = [0.0; N];
        if let Some(first) = c.first_mut() {
            *first = k;
        }
        Some(Lag {
            beta: 1.0 / tau,
            c,
            e: (1.0 - k) * self.ambient_c,
        })
    }

    /// Book-keeping after an error-controlled step from `start` whose continuous extension is
    /// `along` (the wire temperature at a time in the step) and `mesh_along` (the mesh lag,
    /// integrated with the step): the peaks inside the step (where the rate turns from
    /// rising to falling, by golden section on the method's own dense output), the first
    /// passage of each limit (bisection on it).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn finish_dense(
        &self,
        s: &mut CoilState,
        start: f64,
        h: f64,
        (before, rate0, rate1): (f64, f64, f64),
        (mesh0, mesh1): (f64, f64),
        along: &dyn Fn(f64) -> f64,
        mesh_along: &dyn Fn(f64) -> f64,
    ) {
        let after = s.temperature_c;
        let (peak, peak_at) = if rate0 > 0.0 && rate1 < 0.0 {
            golden_max(along, h).max_with((after, h))
        } else {
            (after, h)
        };
        s.peak_temperature_c = s.peak_temperature_c.max(peak);
        let limit = self.max_temperature_c;
        if peak > limit || s.wire_damage.is_some_and(|d| peak > d.peak_c) {
            let first = if before >= limit {
                0.0
            } else {
                passage(along, limit, peak_at)
            };
            record(
                &mut s.wire_damage,
                limit,
                start + first,
                peak,
                start + peak_at,
            );
        }
        if let Some((k, tau)) = self.mesh {
            s.mesh_temperature_c = mesh1;
            let target = |t: f64| self.ambient_c + k * (t - self.ambient_c);
            let m_rate0 = (target(before) - mesh0) / tau;
            let m_rate1 = (target(after) - mesh1) / tau;
            let (mpeak, mpeak_at) = if m_rate0 > 0.0 && m_rate1 < 0.0 {
                golden_max(mesh_along, h).max_with((mesh1, h))
            } else if mesh1 >= mesh0 {
                (mesh1, h)
            } else {
                (mesh0, 0.0)
            };
            s.peak_mesh_temperature_c = s.peak_mesh_temperature_c.max(mpeak);
            if let Some(tg) = self.glass_transition_c
                && (mpeak > tg || s.mesh_damage.is_some_and(|d| mpeak > d.peak_c))
            {
                let first = if mesh0 >= tg {
                    0.0
                } else {
                    passage(mesh_along, tg, mpeak_at)
                };
                record(
                    &mut s.mesh_damage,
                    tg,
                    start + first,
                    mpeak,
                    start + mpeak_at,
                );
            }
        }
        if self.kinetics.is_some() {
            let t = s.temperature_c;
            match s.branch.direction {
                Direction::Heating => s.branch.extreme_c = s.branch.extreme_c.max(t),
                Direction::Cooling => s.branch.extreme_c = s.branch.extreme_c.min(t),
            }
        }
    }

    /// Index of the branch-reversal event in [`SmallOde::events`].
    pub const REVERSAL_EVENT: usize = 0;
}

trait MaxWith {
    fn max_with(self, other: (f64, f64)) -> (f64, f64);
}

impl MaxWith for (f64, f64) {
    fn max_with(self, other: (f64, f64)) -> (f64, f64) {
        if other.0 > self.0 { other } else { self }
    }
}

/// Maximum of a function that rises then falls on `[0, h]` (golden section) and where.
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
        if b - a <= 1e-12 * h.max(1e-300) {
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
