//! Thermal protection: a bound on every coil's wire temperature and on the temperature of the
//! mesh node under the coil, computed from the hardware the board is provisioned for
//! ([`Provisioning`]), with its limits in °C.
//!
//! The firmware never measures a temperature. It keeps, per channel, two numbers `W` and `M`
//! (kelvin above the rated ambient) that provably stay above what the wire and the mesh can
//! reach, and it admits, cuts or clips every pulse so that they stay below the provisioned
//! limits. Nothing a host sends can raise the limits: they are constants of the board build.
//!
//! # The model, and why it is a bound
//!
//! The coil is a lumped NiTi wire (Biot ≈ 2e-4 for a 100 µm wire, so one temperature per wire)
//! of heat capacity `C = m·c`, conductance straight to the air `G_a`, latent heat `m·L` of a
//! full martensite → austenite transformation, carrying a regulated current `I` through a
//! resistance `R(ξ)` between its two phases' values (ξ = martensite fraction, 1 = cold). It
//! lies on the mesh: a node of heat capacity `Cₘ` it conducts into through `G_c`, which loses
//! `G_m` to the air — and warms the wire back once the wire is the colder of the two:
//!
//! ```text
//! C·dT/dt   = d·I²·R(ξ) − G_a·(T − Tₐ) − G_c·(T − Tₘ) + m·L·dξ/dt          (1)
//! Cₘ·dTₘ/dt = G_c·(T − Tₘ) − G_m·(Tₘ − Tₐ)
//! ```
//!
//! with `d` the drive level the gate applies (heat ∝ `d` for PWM of a current-regulated
//! supply, see [`HeatLaw`](crate::heat::HeatLaw)). Work relative to the rated ambient
//! `T_r ≥ Tₐ`: `X = T − T_r`, `Y = Tₘ − T_r`, and the wire's enthalpy above the cold,
//! martensitic state, `E = C·X + m·L·(1 − ξ)`. From (1), since `T − Tₐ ≥ X` and
//! `Tₘ − Tₐ ≥ Y`,
//!
//! ```text
//! dE/dt ≤ d·I²·R_max − (G_a + G_c)·X + G_c·Y,     Cₘ·dY/dt ≤ G_c·X − (G_c + G_m)·Y,
//! ```
//!
//! and `X ≥ w := (E − m·L)/C` (because `1 − ξ ≤ 1`), while `X ≤ D(w)` with
//! `D(w) = min(w + Λ, max(A_f − T_r, w))`, `Λ = L/c`: `X = w + Λ·ξ ≤ w + Λ`; above `A_f` the
//! wire holds no martensite, so `X = w`, and below it `X < A_f − T_r`. So
//!
//! ```text
//! dw/dt ≤ (r·P − (G_a + G_c)·w + G_c·Y)/C,     dY/dt ≤ (G_c·D(w) − (G_c + G_m)·Y)/Cₘ
//! ```
//!
//! with `P = I²·R_max`, `r` the heating rate ∈ [0, 1]. Let `(W, M)` solve these with equality
//! from `W(0) ≥ w(0)`, `M(0) ≥ Y(0)`:
//!
//! ```text
//! dW/dt = (r·P − (G_a + G_c)·W + G_c·M)/C
//! dM/dt = (k·D(W) − M)/τₘ,    k = G_c/(G_c + G_m),  τₘ = Cₘ/(G_c + G_m)                (2)
//! ```
//!
//! The right-hand side is continuous and **cooperative** — `∂Ẇ/∂M = G_c/C ≥ 0`,
//! `∂Ṁ/∂W = k·D′/τₘ ≥ 0` (`D` is non-decreasing) — so by the comparison principle for
//! cooperative systems (Kamke–Müller) `w ≤ W` and `Y ≤ M` for all time, whatever the drive,
//! the kinetics of ξ or the hysteresis branch. Hence **`T ≤ T_r + D(W)`** (the wire) and
//! **`Tₘ ≤ T_r + M`** (the mesh), for every ambient up to the rated one. A cold power-on starts
//! at `E ≤ 0`, i.e. `W = −Λ`, `M = 0`: the transformation's latent heat is credited once, then
//! lost by the bound as it relaxes (the bound never assumes the wire gave its latent heat
//! back). Without a node (`G_c = 0`) the wire's equation is the plain first-order bound and `M`
//! a lag of it; without a transformation `Λ = 0` and `D(W) = W`. `A_f` is the highest
//! temperature at which the wire can still hold martensite, stress shift included (a loaded
//! wire transforms at higher temperatures: the board is provisioned with the loaded `A_f`).
//!
//! Between two switching edges the drive is constant and `D` is affine on each of its three
//! pieces (`W + Λ`, the constant `A_f − T_r`, `W`), so (2) is a linear 2×2 system on each
//! piece, solved in closed form (the private `linear` module): each component a sum of two exponentials with at
//! most one interior extremum. The run is split where `W` crosses a piece's end (`W` is not
//! monotone any more: the node can warm it back); the firmware evaluates it from the last
//! edge, so the bound is exact in its model however rarely [`poll`](crate::Firmware::poll)
//! runs. Should a run cross more piece ends than a guard allows, the rest is run with the
//! larger `D(W) = W + Λ`, which, by the same comparison, only raises the bound.
//!
//! # What the firmware enforces
//!
//! A channel may stay on for `k` ms from its state now only if, with `T_r` the rated ambient,
//! the highest values the bound reaches — while on and for all time after the switch-off —
//! stay inside the limits:
//!
//! * `T_r + max_t W(t) + ripple ≤ wire limit − margin` (`ripple` =
//!   `I²R_max·d·(1 − d)/(C·f_pwm)` covers the temperature swing inside one PWM period above the
//!   averaged model), and
//! * `T_r + max_t M(t) ≤ mesh limit − margin` (the node keeps warming after the switch-off
//!   while the wire is hotter than it).
//!
//! Both peaks are monotone in `k` (a cooperative system under more drive stays above at every
//! later time), so the longest admissible on-time is found by bisection
//! ([`ThermalModel::allowed_on_ms`]). A `Pulse` that does not fit is refused
//! (`Refused{Overheat}` naming the limit and the on-time that would fit), a closed loop is cut
//! at the last admissible tick, a gait pulse is clipped there (or skipped): each cut or skip is
//! a `SafetyTrip{WireTemperature | MeshTemperature}`.
//!
//! **Any request sequence.** Every switch-on is admitted this way, and the off state's peaks
//! were checked when it switched off, so the bound stays below the limits between edges;
//! requests only choose when edges happen. Gaits and closed loops go through the same
//! admission. **Resets.** After a power-on the coils are cold (the board was unpowered):
//! `W = −Λ`, `M = 0`. After any other reset (brown-out, the MCU's watchdog, the reset pin) the
//! firmware has lost its state while the coils may be hot: it starts every channel *at* its
//! limits, `W = W_max`, `M = M_max`, which bounds the real state because the bound's values
//! never exceeded them before the reset; nothing is admitted until the bound has relaxed far
//! enough for the pulse asked for.
//!
//! **Assumptions, stated.** The lumped wire and node (1); the lowest conductance to the air,
//! highest resistance and rated current are what the hardware can really have, and the node's
//! figures (`G_c`, `k`, `τₘ`) are the hardware's own (the emulator provisions them from its
//! scene); a wire whose phase lags far behind its temperature (rate-based kinetics with a slow
//! rate) could hold martensite above `A_f`: then `T` may exceed `T_r + W` by at most `Λ·ξ`; the
//! emulator's property tests exercise rate kinetics down to 10³ s⁻¹. Arithmetic is `f64`
//! (state stored as `f32`, rounded up); [`MARGIN_K`] covers its rounding, the rounding of the
//! provisioned figures and the emulator's integration error.

mod linear;

use linear::Piece;
use meshworm_protocol::Provisioning;

/// Kelvin kept below each provisioned limit for arithmetic rounding and integration error.
pub const MARGIN_K: f64 = 0.5;

/// Most pieces of `D` a run follows before it falls back to the larger `D(W) = W + Λ`.
const MAX_PIECES: usize = 12;

/// The two bounds of one coil, kelvin above the ambient: wire `W` and mesh `M`.
///
/// ```
/// use meshworm_firmware::thermal::ThermalState;
/// let s = ThermalState { wire_k: 10.0, mesh_k: 2.0 };
/// assert!(s.wire_k > s.mesh_k);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThermalState {
    /// Bound `W` on the wire's excess temperature (K; negative right after a cold start:
    /// the latent heat credit).
    pub wire_k: f32,
    /// Bound `M` on the mesh's excess temperature at the coil (K).
    pub mesh_k: f32,
}

/// Why a [`Provisioning`] cannot protect its hardware.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ProvisioningError {
    /// Heat capacity or conductance is zero.
    #[error("heat capacity and conductance must be positive")]
    NoThermalMass,
    /// The wire's time constant `C/(G_a + G_c)` is below one millisecond tick.
    #[error(
        "the wire's thermal time constant is below 1 ms: the board's 1 ms tick cannot bound it"
    )]
    TooFast,
    /// The wire limit is not above the rated ambient.
    #[error("the wire limit is not above the rated ambient")]
    WireLimitBelowAmbient,
    /// The mesh limit is not above the rated ambient.
    #[error("the mesh limit is not above the rated ambient")]
    MeshLimitBelowAmbient,
    /// The austenite finish temperature is above the wire limit: a partly martensitic wire
    /// could pass the limit.
    #[error("the austenite finish temperature is above the wire limit")]
    FinishAboveLimit,
    /// A mesh coupling above 1000 ‰, a zero mesh time constant with a coupling, or a contact
    /// conductance without a coupling.
    #[error(
        "mesh coupling above 1000 permille, zero mesh time constant, or contact without coupling"
    )]
    BadMesh,
}

/// Which thermal limit binds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThermalLimit {
    /// The wire limit.
    Wire,
    /// The mesh limit.
    Mesh,
}

/// The bound model of one coil, derived from a [`Provisioning`] (time in milliseconds).
///
/// ```
/// use meshworm_firmware::thermal::ThermalModel;
/// use meshworm_firmware::Config;
/// let model = ThermalModel::new(&Config::ATMEGA88PA.provisioning).unwrap();
/// // the paper's 400 mA on 0.65 m of 100 µm wire: the wire alone sheds its heat in ≈ 1.2 s,
/// // and at full drive it would settle ≈ 680 K above the room
/// assert!((model.time_constant_ms() - 1210.0).abs() < 20.0, "{}", model.time_constant_ms());
/// assert!((model.steady_rise_k() - 680.0).abs() < 20.0, "{}", model.steady_rise_k());
/// // from cold, a full-drive pulse may last ≈ 350 ms before the wire bound reaches 150 °C
/// let (ms, limit) = model.allowed_on_ms(model.cold(), 1.0, 1.0, 2000);
/// assert!((330..380).contains(&ms), "{ms}");
/// assert_eq!(limit, Some(meshworm_firmware::thermal::ThermalLimit::Wire));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThermalModel {
    /// (G_a + G_c)/C (1/ms).
    loss: f64,
    /// G_c/C (1/ms): the node warming the wire back; 0 without a node.
    feedback: f64,
    /// 1/τₘ (1/ms); 0 without a mesh model.
    beta: f64,
    /// I²·R_max/C (K/ms): the heating rate at full drive.
    heating: f64,
    /// Λ = L/c (K).
    latent_k: f64,
    /// k (0 without a mesh model).
    coupling: f64,
    /// Highest admissible W (K).
    wire_max: f64,
    /// Highest admissible M (K); +∞ without a mesh model.
    mesh_max: f64,
    /// PWM ripple per d·(1 − d) (K); 0 for on/off gates.
    ripple: f64,
    /// Rated ambient (°C).
    rated_ambient_c: f64,
    /// `A_f − T_r` (K): above it the wire is austenitic (−∞ without a transformation).
    finish_k: f64,
}

/// `f32` at or above `v` (state is stored rounded up, so storing never lowers a bound).
fn round_up(v: f64) -> f32 {
    let f = v as f32;
    if f64::from(f) < v { f.next_up() } else { f }
}

/// What a run of the bound reached.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Run {
    /// The state at its end.
    w: f64,
    m: f64,
    /// The largest values over it (start included).
    max_w: f64,
    max_m: f64,
}

impl ThermalModel {
    /// Builds the model.
    ///
    /// # Errors
    /// A [`ProvisioningError`] if the figures cannot bound their hardware.
    pub fn new(p: &Provisioning) -> Result<ThermalModel, ProvisioningError> {
        let c = f64::from(p.heat_capacity_uj_per_k) * 1e-6; // J/K
        let g = f64::from(p.conductance_uw_per_k) * 1e-6; // W/K
        let contact = f64::from(p.mesh_contact_uw_per_k) * 1e-6; // W/K
        if c <= 0.0 || g <= 0.0 {
            return Err(ProvisioningError::NoThermalMass);
        }
        let tau_ms = c / (g + contact) * 1000.0;
        if tau_ms < 1.0 {
            return Err(ProvisioningError::TooFast);
        }
        let r_max = f64::from(
            p.resistance_martensite_mohm
                .max(p.resistance_austenite_mohm),
        ) * 1e-3;
        let i = f64::from(p.drive_current_ma) * 1e-3;
        let p_full = i * i * r_max;
        let rated = f64::from(p.rated_ambient_dc) / 10.0;
        let wire_limit = f64::from(p.wire_limit_dc) / 10.0;
        if wire_limit <= rated {
            return Err(ProvisioningError::WireLimitBelowAmbient);
        }
        if f64::from(p.austenite_finish_dc) > f64::from(p.wire_limit_dc) {
            return Err(ProvisioningError::FinishAboveLimit);
        }
        let mesh = p.mesh_coupling_permille > 0;
        if p.mesh_coupling_permille > 1000
            || (mesh && p.mesh_time_constant_ms == 0)
            || (!mesh && p.mesh_contact_uw_per_k > 0)
        {
            return Err(ProvisioningError::BadMesh);
        }
        let mesh_limit = f64::from(p.mesh_limit_dc) / 10.0;
        if mesh && mesh_limit <= rated {
            return Err(ProvisioningError::MeshLimitBelowAmbient);
        }
        // latent heat as kelvin of the wire: m·L / (m·c)
        let latent_k = f64::from(p.latent_heat_uj) * 1e-6 / c;
        Ok(ThermalModel {
            loss: 1.0 / tau_ms,
            feedback: contact / c / 1000.0,
            beta: if mesh {
                1.0 / f64::from(p.mesh_time_constant_ms)
            } else {
                0.0
            },
            heating: p_full / c / 1000.0,
            latent_k,
            coupling: if mesh {
                f64::from(p.mesh_coupling_permille) / 1000.0
            } else {
                0.0
            },
            wire_max: wire_limit - rated - MARGIN_K,
            mesh_max: if mesh {
                mesh_limit - rated - MARGIN_K
            } else {
                f64::INFINITY
            },
            ripple: if p.pwm_hz > 0 {
                p_full / (c * f64::from(p.pwm_hz))
            } else {
                0.0
            },
            rated_ambient_c: rated,
            finish_k: if p.latent_heat_uj == 0 {
                f64::NEG_INFINITY
            } else {
                f64::from(p.austenite_finish_dc) / 10.0 - rated
            },
        })
    }

    /// The wire's own time constant `C/(G_a + G_c)` (ms): how fast it sheds heat before the
    /// node warms up.
    #[must_use]
    pub fn time_constant_ms(&self) -> f64 {
        1.0 / self.loss
    }

    /// The wire's steady excess temperature at full drive, heat through both paths (K):
    /// `I²·R_max/(G_a + G_c·(1 − k))`.
    #[must_use]
    pub fn steady_rise_k(&self) -> f64 {
        self.heating / (self.loss - self.feedback * self.coupling)
    }

    /// The state of a cold coil at power-on: `W = −Λ` (the latent heat credit), `M = 0`.
    #[must_use]
    pub fn cold(&self) -> ThermalState {
        ThermalState {
            wire_k: round_up(-self.latent_k),
            mesh_k: 0.0,
        }
    }

    /// The state after any reset but a power-on: both bounds at their limits.
    #[must_use]
    pub fn at_limits(&self) -> ThermalState {
        ThermalState {
            wire_k: round_up(self.wire_max),
            mesh_k: if self.mesh_max.is_finite() {
                round_up(self.mesh_max)
            } else {
                0.0
            },
        }
    }

    /// The state a coil off for a very long time relaxes to (the bound keeps the latent heat
    /// it could still release, so it settles a little above 0 with a mesh model).
    #[must_use]
    pub fn settled(&self) -> ThermalState {
        let r = self.run(0.0, 0.0, 0.0, f64::INFINITY);
        ThermalState {
            wire_k: round_up(r.w.max(0.0)),
            mesh_k: round_up(r.m.max(0.0)),
        }
    }

    /// The bound on the wire's temperature for state `s`, °C at the rated ambient:
    /// `T_r + D(W)` (see the module docs).
    #[must_use]
    pub fn wire_bound_c(&self, s: ThermalState) -> f64 {
        self.rated_ambient_c + self.mesh_drive(f64::from(s.wire_k))
    }

    /// The bound on the mesh's temperature for state `s`, °C at the rated ambient.
    #[must_use]
    pub fn mesh_bound_c(&self, s: ThermalState) -> f64 {
        self.rated_ambient_c + f64::from(s.mesh_k)
    }

    /// The state `ms` milliseconds after `s` at heating rate `rate` ∈ [0, 1] (closed form,
    /// stored rounded up).
    ///
    /// ```
    /// use meshworm_firmware::thermal::ThermalModel;
    /// use meshworm_firmware::Config;
    /// let m = ThermalModel::new(&Config::ATMEGA88PA.provisioning).unwrap();
    /// let hot = m.evolve(m.cold(), 1.0, 200);
    /// assert!(hot.wire_k > 60.0);
    /// // off for a long time it relaxes to the settled state
    /// let later = m.evolve(hot, 0.0, 1_000_000);
    /// assert!((later.wire_k - m.settled().wire_k).abs() < 1e-3);
    /// ```
    #[must_use]
    pub fn evolve(&self, s: ThermalState, rate: f64, ms: u32) -> ThermalState {
        let r = self.run(
            f64::from(s.wire_k),
            f64::from(s.mesh_k),
            rate,
            f64::from(ms),
        );
        ThermalState {
            wire_k: round_up(r.w),
            mesh_k: round_up(r.m),
        }
    }

    /// The bound on the wire's excess temperature the mesh sees for a wire bound `w`:
    /// `min(W + Λ, max(A_f − T_r, W))`. Continuous and non-decreasing in `w`.
    fn mesh_drive(&self, w: f64) -> f64 {
        (w + self.latent_k).min(self.finish_k.max(w))
    }

    /// The linear piece of (2) where `D(W) = slope·W + offset`, at heating rate `rate`.
    fn piece(&self, rate: f64, slope: f64, offset: f64) -> Piece {
        let bk = self.beta * self.coupling;
        Piece {
            a: [
                [-self.loss, self.feedback],
                [bk * slope, -if self.beta > 0.0 { self.beta } else { 1.0 }],
            ],
            b: [rate * self.heating, bk * offset],
        }
    }

    /// Runs the model for `t` ms (`f64::INFINITY` allowed) at heating rate `rate` from
    /// `(w0, m0)`: the end state and the largest values on the way.
    ///
    /// `D` is affine on `(−∞, A_f − T_r − Λ)`, `[…, A_f − T_r)` and `[A_f − T_r, ∞)`: each
    /// stretch of the run inside one of them is solved in closed form, and the run moves to the
    /// next where `W` crosses its end.
    fn run(&self, w0: f64, m0: f64, rate: f64, t: f64) -> Run {
        let rate = rate.clamp(0.0, 1.0);
        let lo = self.finish_k - self.latent_k; // where W + Λ meets A_f − T_r
        let hi = self.finish_k; // where the constant meets W
        let no_mesh = self.beta == 0.0;
        let (mut w, mut m) = (w0, m0);
        let mut run = Run {
            w,
            m,
            max_w: w,
            max_m: m,
        };
        let mut elapsed = 0.0;
        for pieces in 0..=MAX_PIECES {
            let left = t - elapsed;
            if left <= 0.0 {
                break;
            }
            // the piece W is in; on a boundary, the one W moves into (Ẇ does not depend on D)
            let rising = rate * self.heating - self.loss * w + self.feedback * m > 0.0;
            let (slope, offset, bounds) = if pieces == MAX_PIECES || !lo.is_finite() || no_mesh {
                // the guard, no transformation (D(W) = W) or no node (D does not act): one
                // piece to the end
                (1.0, self.latent_k, (f64::NEG_INFINITY, f64::INFINITY))
            } else if w < lo || (w == lo && !rising) {
                (1.0, self.latent_k, (f64::NEG_INFINITY, lo))
            } else if w < hi || (w == hi && !rising) {
                (0.0, hi, (lo, hi))
            } else {
                (1.0, 0.0, (hi, f64::INFINITY))
            };
            let piece = self.piece(rate, slope, offset);
            let sol = piece.from([w, if no_mesh { 0.0 } else { m }]);
            // where W leaves the piece, if it does within the run
            let exit_lo = (bounds.0 > f64::NEG_INFINITY && w > bounds.0)
                .then(|| sol.first_crossing(0, bounds.0, left))
                .flatten();
            let exit_hi = (bounds.1 < f64::INFINITY && w < bounds.1)
                .then(|| sol.first_crossing(0, bounds.1, left))
                .flatten();
            let (dt, at_bound) = match (exit_lo, exit_hi) {
                (Some(a), Some(b)) if a <= b => (a, Some(bounds.0)),
                (Some(_), Some(b)) => (b, Some(bounds.1)),
                (Some(a), None) => (a, Some(bounds.0)),
                (None, Some(b)) => (b, Some(bounds.1)),
                (None, None) => (left, None),
            };
            run.max_w = run.max_w.max(sol.max_on(0, dt));
            let z = sol.at(dt);
            if !no_mesh {
                run.max_m = run.max_m.max(sol.max_on(1, dt));
                m = z[1];
            }
            w = at_bound.unwrap_or(z[0]);
            elapsed += dt;
            if !dt.is_finite() {
                break;
            }
        }
        run.w = w;
        run.m = m;
        run
    }

    /// The highest values `W` and `M` reach from state `s` with the channel off from now on
    /// (the node keeps warming while the wire is hotter than it, and warms the wire back).
    ///
    /// ```
    /// use meshworm_firmware::thermal::ThermalModel;
    /// use meshworm_firmware::Config;
    /// let model = ThermalModel::new(&Config::ATMEGA88PA.provisioning).unwrap();
    /// let hot = model.evolve(model.cold(), 1.0, 200);
    /// let (wire, mesh) = model.peak_after_off(hot);
    /// assert!(wire >= f64::from(hot.wire_k));
    /// assert!(mesh > f64::from(hot.mesh_k)); // the mesh peaks after the pulse
    /// ```
    #[must_use]
    pub fn peak_after_off(&self, s: ThermalState) -> (f64, f64) {
        let r = self.run(f64::from(s.wire_k), f64::from(s.mesh_k), 0.0, f64::INFINITY);
        (r.max_w.max(0.0), r.max_m)
    }

    /// Whether a channel may stay on for `ms` from `(w0, m0)` at heating rate `rate` with PWM
    /// duty `duty` (for the ripple): `None` if so, else the limit it would pass.
    fn violation(&self, w0: f64, m0: f64, rate: f64, duty: f64, ms: u32) -> Option<ThermalLimit> {
        let on = self.run(w0, m0, rate, f64::from(ms));
        let d = duty.clamp(0.0, 1.0);
        let ripple = self.ripple * d * (1.0 - d);
        // the ripple rides on the wire's bound while on and after (the node sees its share)
        let off = self.run(on.w, on.m + self.coupling * ripple, 0.0, f64::INFINITY);
        let wire = on.max_w.max(off.max_w) + ripple;
        if wire > self.wire_max || !wire.is_finite() {
            return Some(ThermalLimit::Wire);
        }
        let mesh = (on.max_m + self.coupling * ripple).max(off.max_m);
        if mesh > self.mesh_max || !mesh.is_finite() {
            return Some(ThermalLimit::Mesh);
        }
        None
    }

    /// The longest on-time `k ≤ k_max` (ms) from `s` at heating rate `rate` ∈ [0, 1] (and PWM
    /// duty `duty`, for the ripple) that keeps both bounds below their limits, and the limit
    /// that stops it (`None` if `k_max` fits). `0` when even a 1 ms pulse does not fit.
    #[must_use]
    pub fn allowed_on_ms(
        &self,
        s: ThermalState,
        rate: f64,
        duty: f64,
        k_max: u32,
    ) -> (u32, Option<ThermalLimit>) {
        let (w0, m0) = (f64::from(s.wire_k), f64::from(s.mesh_k));
        let Some(limit) = self.violation(w0, m0, rate, duty, k_max) else {
            return (k_max, None);
        };
        if let Some(first) = self.violation(w0, m0, rate, duty, 1) {
            return (0, Some(first));
        }
        // invariant: lo fits, hi does not
        let (mut lo, mut hi) = (1u32, k_max);
        let mut binding = limit;
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            match self.violation(w0, m0, rate, duty, mid) {
                None => lo = mid,
                Some(l) => {
                    hi = mid;
                    binding = l;
                }
            }
        }
        (lo, Some(binding))
    }
}

#[cfg(test)]
mod tests;
