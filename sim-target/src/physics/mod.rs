//! Physics of the Meshworm: supply → coil current → NiTi heating and phase → coil force →
//! segment radius and length → tendons → ground → body motion; hall sensors.
//!
//! [`World`] builds only the models its [`Scene`] asks for ([`Scene::active_models`]) and
//! advances them in virtual time; the board calls [`World::advance`] at every switching
//! instant with the gate duties held over the interval.
//!
//! # What is dynamic and what is quasi-static
//!
//! * **Dynamic (ODE)**: the wire temperature of every coil, and with rate-based kinetics its
//!   martensite fraction ([`thermal`]). These carry the time scales that matter: ≈ 0.2 s to heat
//!   at 400 mA, ≈ 2 s to cool back to martensite.
//! * **Discrete state**: the hysteresis branch (heating/cooling and the reversal point),
//!   changed only at step boundaries with a dead band.
//! * **Quasi-static (algebraic, solved each step)**: coil force, mesh elasticity, the tendon
//!   constraint Σ lᵢ = L_total with its Lagrange multiplier, ground contact and friction
//!   ([`mechanics`], [`ground`]). Inertia of coil and segment (7–17 ms) and the mm/s speeds
//!   make the force balance hold at every instant to a very good approximation; solving it
//!   removes that stiffness instead of integrating it.
//! * **Diagnostic**: the mesh temperature at the coil contact (first-order lag of the wire's
//!   excess temperature), used for the glass-transition check; it does not feed back.
//!   Its two parameters (`mesh_thermal.coupling_fraction = 0.5`, `time_constant_s = 3`) are
//!   estimates with no source, and **not conservative** for the contact line itself: for
//!   bodies in contact the surface temperature is the effusivity-weighted mean
//!   (e = √(kρc): NiTi ≈ 9.9e3, polyester ≈ 5.8e2 W·s½/(m²·K)), so the polyester surface
//!   touching the wire sits at ≈ 0.94 of the wire's excess temperature (the wire is
//!   isothermal after ≈ 2 ms: r²/α). The heated layer is thin — √(α·t) ≈ 0.15 mm of
//!   polyester over a 200 ms pulse, about a fibre radius — so the 0.5 lag describes the
//!   fibre's bulk, not its skin: a skin at the contact line reaches the wire's peak
//!   (≈ 130 °C in the paper's short wave, above polyester's ≈ 70–80 °C glass transition) for
//!   tens of milliseconds per pulse. `mesh_temperature_max_c` is therefore a bulk figure;
//!   read the wire's peak temperature as the contact-line bound.
//!
//! Not modelled (documented simplifications): the stress dependence of the transformation
//! temperatures (Clausius–Clapeyron), the temperature coefficient of resistance within a phase,
//! heat conduction along the wire to the leads, axial bending of the mesh between segments
//! (the rhombus profile is output only).
//!
//! # Coordinates
//!
//! Segment 0 is the head segment; segment indices grow towards the tail. The x axis points
//! forward; `Truth::body_position_m` is the position of the head end of segment 0, and
//! `SegmentTruth::position_m` is the centre of the segment. A gait whose contraction wave runs
//! from segment 0 to the tail (the firmware's slot order) moves the body towards the head —
//! retrograde peristalsis as in earthworms: this comes out of the friction model, it is not
//! imposed.
//!
//! # FITTING
//!
//! One parameter is fitted, `mesh.braid_turns` to the paper's δ, in [`crate::fitting`]
//! (`FITTED` lists it with the figure and the method; `tests/physics_fitting.rs` reruns the fit
//! through the firmware and lands on the scene's value). The coil's geometry and mechanics
//! (`coil.wraps`, `coil.austenite_free_fraction`, `coil.transformation_shear_strain`,
//! `mesh.radial_stiffness_n_m`, `mesh.jam_scale_m`) are set from a single-segment bench
//! (segment-bench: Δr ≈ 2 mm), each with its reason beside its key in `scenes/paper.toml`.
//! Everything else — heat transfer, the supply, the mesh node, the ground — is an input with
//! its source beside its key, and every locomotion figure (speed, its gap to eq. 6, the long
//! wave, τ_opt, recovery, energy) is a prediction: `paper` marks each row `input`, `fitted`
//! or `predicted`, and [`crate::sensitivity`] moves each uncertain input ±20 %.
//!
//! # Long bodies and eq. 6
//!
//! Eq. 6 (v = δ·N_w·l_w·f) counts the segments that are off the ground while a wave passes. A
//! coil takes ≈ 2 s to cool back, so a segment stays elongated for ≈ 2 s after its pulse: with
//! the paper's 0.5 s slot that is the l_w segments of the wave plus little, but a one-wave gait
//! squeezed into 2.5 s on worm-100 has 25 ms slots, and some 70 of the 100 segments are still
//! elongated at any instant. The wave that actually runs along the body is then ≈ 70 segments
//! long: every slot the freshly heated segment elongates by ≈ δ in front of the wide (anchored)
//! segments and pushes the narrow head part forward, and the body moves at ≈ 145 mm/s — half
//! of eq. 6 read with that length (≈ 290 mm/s), not 37 × "eq. 6 with l_w = 1". This is the
//! gait, not the friction or tendon model: the same per-segment model with the paper's slot
//! on worm-100 (20 waves, 50 s cycle, every segment pulsed once per 2.5 s) moves at 3.7 mm/s,
//! 7 % below eq. 6 (`tests/physics_worm.rs`); fixed 1 ms steps give the same 145 mm/s.
//!
//! # Step control
//!
//! `advance` takes outer (mechanics + ground) steps of at most `numerics.max_step_s`, ending
//! exactly on `until`. Where no coil can transform before `until` (thermal-only, or every
//! coil outside its active band along the exact linear trajectory), one exact step covers the
//! whole interval. Inside a coil, the piece up to its band edge is one exact linear step;
//! inside the band the thermal sub-steps change T by at most `max_temperature_step_k`.
//! Optionally (`max_fraction_step`, used by worm-100) the outer step adapts to the fastest
//! transformation, stopping where a coil enters its band.

pub mod ground;
pub mod hall;
pub mod mechanics;
pub mod schedule;
pub mod thermal;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::numerics::{Counters, Method};
use crate::scene::{PwmMode, Scene};
use ground::Ground;
use hall::Hall;
use mechanics::{Mechanics, MechanicsFailure, SegmentModel};
use thermal::{CoilState, WireModel};

/// Smallest outer step the fraction limit may take (s).
const MIN_OUTER_STEP_S: f64 = 1e-5;

/// A physics failure; every caller must treat the channels as off.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhysicsError {
    /// The gate slice does not match the channel count.
    #[error("expected {expected} gate duties, got {got}")]
    GateCount {
        /// Channels of the world.
        expected: usize,
        /// Duties given.
        got: usize,
    },
    /// A gate duty outside [0, 1] or not finite.
    #[error("gate duty of channel {channel} is {duty}, outside [0, 1]")]
    GateDuty {
        /// Channel.
        channel: usize,
        /// Offending duty.
        duty: f64,
    },
    /// `advance` was asked to go back in time.
    #[error("cannot advance from t = {now_s} s back to {until_s} s")]
    TimeReversed {
        /// Current time.
        now_s: f64,
        /// Requested time.
        until_s: f64,
    },
    /// The state became NaN or infinite.
    #[error("non-finite state in segment {segment} at t = {time_s} s")]
    NonFinite {
        /// Time.
        time_s: f64,
        /// Segment.
        segment: usize,
    },
    /// A kinematic argument left its domain (a model error, not rounding).
    #[error("kinematic domain violated at t = {time_s} s in segment {segment}: {what} = {value}")]
    Domain {
        /// Time.
        time_s: f64,
        /// Segment.
        segment: usize,
        /// Which argument.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// The tendon/force-balance Newton did not converge.
    #[error(
        "mechanics did not converge at t = {time_s} s after {iterations} iterations (constraint residual {residual_m} m)"
    )]
    NoConvergence {
        /// Time.
        time_s: f64,
        /// Iterations.
        iterations: u32,
        /// Residual of Σ lᵢ − L.
        residual_m: f64,
    },
    /// A segment lost its axial stiffness under the tendon load.
    #[error("segment {segment} snapped through under the tendon load at t = {time_s} s")]
    SnapThrough {
        /// Time.
        time_s: f64,
        /// Segment.
        segment: usize,
    },
    /// The scene cannot be built into a world.
    #[error("scene `{scene}` cannot be simulated: {message}")]
    Scene {
        /// Scene name.
        scene: String,
        /// Why.
        message: String,
    },
}

impl PhysicsError {
    fn from_mechanics(f: MechanicsFailure, time_s: f64) -> PhysicsError {
        match f {
            MechanicsFailure::NoConvergence {
                iterations,
                residual_m,
            } => PhysicsError::NoConvergence {
                time_s,
                iterations,
                residual_m,
            },
            MechanicsFailure::SnapThrough { segment } => {
                PhysicsError::SnapThrough { time_s, segment }
            }
            MechanicsFailure::Domain {
                segment,
                what,
                value,
            } => PhysicsError::Domain {
                time_s,
                segment,
                what,
                value,
            },
        }
    }
}

/// Ground truth of one segment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentTruth {
    /// Wire temperature (°C).
    pub temperature_c: f64,
    /// Martensite fraction ξ.
    pub martensite_fraction: f64,
    /// Radius (m).
    pub radius_m: f64,
    /// Length (m).
    pub length_m: f64,
    /// Position of the segment centre (m, x forward).
    pub position_m: f64,
    /// Coil current (A, RMS over PWM).
    pub current_a: f64,
    /// Joule power (W, averaged over PWM).
    pub power_w: f64,
    /// Electrical energy drawn by this coil (J).
    pub energy_j: f64,
    /// Coil tension (N).
    pub coil_tension_n: f64,
    /// Normal load on the ground (N).
    pub normal_load_n: f64,
    /// Mesh temperature at the coil contact (°C; ambient if not modelled).
    pub mesh_temperature_c: f64,
    /// Highest wire temperature so far (°C).
    pub peak_temperature_c: f64,
}

/// Ground-truth snapshot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Truth {
    /// Simulated time (s).
    pub time_s: f64,
    /// Per segment (segment 0 = head).
    pub segments: Vec<SegmentTruth>,
    /// Position of the head end of the body (m, x forward).
    pub body_position_m: f64,
    /// Electrical energy drawn so far (∫ I²R dt over all coils, J).
    pub energy_j: f64,
    /// Σ lᵢ (m).
    pub tendon_length_m: f64,
    /// Tendon tension (N).
    pub tendon_tension_n: f64,
    /// Hottest mesh contact so far (°C; ambient if not modelled).
    pub mesh_temperature_max_c: f64,
    /// Hottest wire so far, over all coils (°C; ambient without a thermal model).
    pub wire_temperature_max_c: f64,
    /// Every wire that passed its damage limit and every mesh that passed its glass
    /// transition so far (empty when nothing was damaged).
    pub damage: Vec<Damage>,
}

/// What was damaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DamagedPart {
    /// The NiTi wire passed [`thermal::WireModel::max_temperature_c`].
    Wire,
    /// The mesh at the coil passed its glass transition.
    Mesh,
}

/// A coil or its mesh driven past its limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Damage {
    /// The segment (= coil = MOSFET channel).
    pub segment: usize,
    /// Wire or mesh.
    pub part: DamagedPart,
    /// The limit passed and when, with the peak so far.
    #[serde(flatten)]
    pub exceedance: thermal::Exceedance,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let e = &self.exceedance;
        let (what, limit) = match self.part {
            DamagedPart::Wire => ("wire", "damage limit"),
            DamagedPart::Mesh => ("mesh", "glass transition"),
        };
        write!(
            f,
            "coil {} {what} reached {:.1} °C at t = {:.3} s (its {limit} {:.1} °C, first passed at t = {:.3} s)",
            self.segment, e.peak_c, e.peak_time_s, e.limit_c, e.first_time_s
        )
    }
}

/// Energy bookkeeping over all coils since the start (J).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnergyBalance {
    /// ∫ I²R dt.
    pub input_j: f64,
    /// m·c·(T − T₀) of the wires plus Cₘ·(Tₘ − Tₘ₀) of the mesh nodes.
    pub stored_j: f64,
    /// Heat given to the air: ∫ G_a·(T − Tₐ) + G_m·(Tₘ − Tₐ) dt.
    pub convected_j: f64,
    /// m·L·(ξ₀ − ξ): heat absorbed by the transformation.
    pub latent_j: f64,
}

impl EnergyBalance {
    /// input − stored − convected − latent.
    pub fn residual_j(&self) -> f64 {
        self.input_j - self.stored_j - self.convected_j - self.latent_j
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
pub fn stress_shift_k(scene: &Scene) -> f64 {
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

/// The simulated robot.
#[derive(Debug, Clone)]
pub struct World {
    time: f64,
    channels: usize,
    adc_channels: usize,
    wire: Option<WireModel>,
    coils: Vec<CoilState>,
    mechanics: Option<Mechanics>,
    ground: Option<Ground>,
    hall: Option<Hall>,
    constant_counts: Option<u16>,
    method: Method,
    max_step: f64,
    max_dt_k: Option<f64>,
    max_dxi: Option<f64>,
    pwm_switched: Option<f64>,
    xis: Vec<f64>,
    solved_xis: Vec<f64>,
    radii_before: Vec<f64>,
    counters: Counters,
    ambient_c: f64,
}

impl World {
    /// Builds the models the scene needs; `seed` drives all noise.
    ///
    /// # Errors
    /// [`PhysicsError::Scene`] if the initial equilibrium cannot be found.
    pub fn new(scene: &Scene, seed: u64) -> Result<World, PhysicsError> {
        let n = scene.segments();
        let ambient = scene.environment.ambient_c;
        let t0 = scene.environment.initial_temperature_c.unwrap_or(ambient);
        let wire = match (&scene.wire, &scene.supply) {
            (Some(w), Some(s)) => Some(WireModel::new(
                w,
                s,
                scene.phase.as_ref(),
                scene.mesh_thermal.as_ref(),
                ambient,
                stress_shift_k(scene),
            )),
            _ => None,
        };
        let coils = match &wire {
            Some(w) => vec![w.initial_state(t0); n],
            None => Vec::new(),
        };
        let xis: Vec<f64> = coils.iter().map(|c| c.xi).collect();
        let mut mechanics = match (&scene.mesh, &scene.coil, &scene.wire, scene.has_mechanics()) {
            (Some(m), Some(c), Some(w), true) => {
                let model = SegmentModel::new(m, c, w);
                let tendon = scene
                    .tendons
                    .as_ref()
                    .map(|t| t.total_length_m.unwrap_or(m.rest_length_m * n as f64));
                Some(Mechanics::new(
                    model,
                    n,
                    tendon,
                    scene.numerics.newton_tolerance,
                    scene.numerics.newton_max_iterations,
                ))
            }
            _ => None,
        };
        if let Some(m) = mechanics.as_mut() {
            m.solve(&xis).map_err(|f| PhysicsError::Scene {
                scene: scene.name.clone(),
                message: PhysicsError::from_mechanics(f, 0.0).to_string(),
            })?;
        }
        let ground = match (&scene.ground, &mechanics) {
            (Some(g), Some(m)) => {
                let mut ground = Ground::new(n, g, &m.lengths);
                ground.share_load(&m.radii, &m.lengths);
                Some(ground)
            }
            _ => None,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (hall, constant_counts) = match &scene.hall {
            Some(h) => match h.constant_counts {
                Some(c) => (None, Some(c)),
                None => {
                    let r0 = scene
                        .mesh
                        .as_ref()
                        .map(|m| m.rest_radius_m)
                        .unwrap_or(0.011);
                    let stream =
                        ChaCha8Rng::from_rng(&mut rng).map_err(|e| PhysicsError::Scene {
                            scene: scene.name.clone(),
                            message: e.to_string(),
                        })?;
                    (Some(Hall::new(h, r0, stream)), None)
                }
            },
            None => (None, None),
        };
        let radii_before = mechanics
            .as_ref()
            .map(|m| m.radii.clone())
            .unwrap_or_default();
        Ok(World {
            time: 0.0,
            channels: n,
            adc_channels: scene.board.adc_channels,
            wire,
            coils,
            mechanics,
            ground,
            hall,
            constant_counts,
            method: scene.numerics.method.into(),
            max_step: scene.numerics.max_step_s,
            max_dt_k: scene.numerics.max_temperature_step_k,
            max_dxi: scene.numerics.max_fraction_step,
            pwm_switched: match scene.supply.as_ref().map(|s| s.pwm) {
                Some(PwmMode::Switched) => Some(scene.board.pwm_hz),
                _ => None,
            },
            solved_xis: xis.clone(),
            xis,
            radii_before,
            counters: Counters::default(),
            ambient_c: ambient,
        })
    }

    /// Overrides the integrator (the comparison method, or sweeps).
    pub fn set_method(&mut self, method: Method) {
        self.method = method;
    }

    /// Overrides the largest step and the temperature-increment sub-stepping.
    pub fn set_step(&mut self, max_step_s: f64, max_temperature_step_k: Option<f64>) {
        self.max_step = max_step_s;
        self.max_dt_k = max_temperature_step_k;
    }

    /// Overrides the fraction limit of the outer step (`None`: fixed outer steps of
    /// `max_step_s`, as the accuracy sweeps use).
    pub fn set_fraction_step(&mut self, max_fraction_step: Option<f64>) {
        self.max_dxi = max_fraction_step;
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// MOSFET channels.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Work counters so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Integrates from `time()` to `until` (s) with gate duty `gates[ch]` ∈ [0, 1] held over the
    /// interval; steps land on `until` exactly. PWM below full duty is averaged or switched at
    /// `pwm_hz` with exact edges, as the scene says.
    ///
    /// # Errors
    /// Bad gates or time (checked before anything moves: the world is unchanged), non-finite
    /// state, kinematic domain violation, or mechanics failure (the world stops mid-step and
    /// must not be advanced further; the board turns every channel off).
    pub fn advance(&mut self, until: f64, gates: &[f64]) -> Result<(), PhysicsError> {
        if gates.len() != self.channels {
            return Err(PhysicsError::GateCount {
                expected: self.channels,
                got: gates.len(),
            });
        }
        if let Some((channel, &duty)) = gates
            .iter()
            .enumerate()
            .find(|(_, d)| !(d.is_finite() && (0.0..=1.0).contains(*d)))
        {
            return Err(PhysicsError::GateDuty { channel, duty });
        }
        if !until.is_finite() || until < self.time {
            return Err(PhysicsError::TimeReversed {
                now_s: self.time,
                until_s: until,
            });
        }
        let Some(wire) = self.wire.as_ref() else {
            self.time = until;
            return Ok(());
        };
        while self.time < until {
            let t0 = self.time;
            let mut t1 = t0 + self.max_step;
            if t1 >= until || until - t1 < 1e-12 * until.max(1.0) {
                t1 = until;
            }
            if self.method == Method::Exponential
                && self
                    .coils
                    .iter()
                    .enumerate()
                    .all(|(i, c)| wire.is_quiet(c, until - t0, gates[i]))
            {
                // Nothing can transform before `until`: the exact linear step covers it all.
                t1 = until;
            } else if let Some(dxi) = self.max_dxi.filter(|&d| d < 1.0) {
                // (A limit of 1 cannot bind: no fraction moves by more than 1, so it means
                // fixed outer steps.) Limit the outer (mechanics/ground) step by the fastest transformation, also
                // inside a short call, so the radii stay near-linear over every step (the
                // ground lands its anchor changes on that linear path).
                let rate = self
                    .coils
                    .iter()
                    .enumerate()
                    .map(|(i, c)| wire.fraction_rate(c, gates[i]))
                    .fold(0.0, f64::max);
                let mut h = if rate > 0.0 {
                    (dxi / rate).clamp(MIN_OUTER_STEP_S.min(self.max_step), self.max_step)
                } else {
                    self.max_step
                };
                // Stop where a coil enters its transformation band, so the fraction limit
                // takes over from there.
                for (i, c) in self.coils.iter().enumerate() {
                    if let Some(te) = wire.time_to_band(c, h, gates[i]) {
                        h = h.min(te.max(MIN_OUTER_STEP_S));
                    }
                }
                let limited = t0 + h;
                if limited < t1 && until - limited >= 1e-12 * until.max(1.0) {
                    t1 = limited;
                }
            }
            for (i, coil) in self.coils.iter_mut().enumerate() {
                let duty = gates[i];
                wire.advance(
                    coil,
                    t0,
                    t1,
                    duty,
                    self.pwm_switched,
                    self.method,
                    self.max_dt_k,
                    &mut self.counters,
                )
                .map_err(|e| PhysicsError::NonFinite {
                    time_s: e.time_s,
                    segment: i,
                })?;
                self.xis[i] = coil.xi;
                if coil.temperature_c < self.ambient_c - 1e3 {
                    return Err(PhysicsError::NonFinite {
                        time_s: t1,
                        segment: i,
                    });
                }
            }
            if let Some(m) = self.mechanics.as_mut() {
                let changed = self.xis.iter().zip(&self.solved_xis).any(|(a, b)| a != b);
                if changed {
                    self.radii_before.copy_from_slice(&m.radii);
                    let iters = m
                        .solve(&self.xis)
                        .map_err(|f| PhysicsError::from_mechanics(f, t1))?;
                    self.counters.mechanics_solves += 1;
                    self.counters.factorisations += u64::from(iters);
                    self.solved_xis.copy_from_slice(&self.xis);
                    if let Some(g) = self.ground.as_mut() {
                        g.update(&m.lengths, &self.radii_before, &m.radii);
                    }
                }
            }
            self.time = t1;
        }
        Ok(())
    }

    /// One 10-bit ADC sample (0..=1023) of hall channel `ch` now, with the scene's seeded noise.
    /// A channel the scene does not have reads 0.
    pub fn hall_counts(&mut self, ch: usize) -> u16 {
        if let Some(c) = self.constant_counts {
            return if ch < self.adc_channels { c } else { 0 };
        }
        if ch >= self.adc_channels {
            return 0;
        }
        match (self.hall.as_mut(), self.mechanics.as_ref()) {
            (Some(h), Some(m)) => m.radii.get(ch).map(|&r| h.sample(r)).unwrap_or(0),
            _ => 0,
        }
    }

    /// Noise-free field part of the hall output of channel `ch` (V), if simulated.
    pub fn hall_field_voltage(&self, ch: usize) -> Option<f64> {
        let (h, m) = (self.hall.as_ref()?, self.mechanics.as_ref()?);
        m.radii.get(ch).map(|&r| h.field_voltage(r))
    }

    /// Ground-truth snapshot.
    pub fn truth(&self) -> Truth {
        let n = self.channels;
        let mut segments = Vec::with_capacity(n);
        let mut energy = 0.0;
        let mut mesh_max = self.ambient_c;
        let mut wire_max = self.ambient_c;
        for i in 0..n {
            let coil = self.coils.get(i);
            let (current, power) = match (self.wire.as_ref(), coil) {
                (Some(w), Some(c)) => w.current_and_power(c),
                _ => (0.0, 0.0),
            };
            let (radius, length, tension) = match self.mechanics.as_ref() {
                Some(m) => {
                    let r = m.radii[i];
                    let xi = coil.map(|c| c.xi).unwrap_or(1.0);
                    (r, m.lengths[i], m.model.coil_tension(r, xi).0)
                }
                None => (0.0, 0.0, 0.0),
            };
            let (position, load) = match (self.ground.as_ref(), self.mechanics.as_ref()) {
                (Some(g), _) => (g.centre_position(i), g.loads[i]),
                (None, Some(m)) => (
                    -(m.lengths[..i].iter().sum::<f64>() + 0.5 * m.lengths[i]),
                    0.0,
                ),
                _ => (0.0, 0.0),
            };
            if let Some(c) = coil {
                energy += c.energy_in_j;
                mesh_max = mesh_max.max(c.peak_mesh_temperature_c);
                wire_max = wire_max.max(c.peak_temperature_c);
            }
            segments.push(SegmentTruth {
                temperature_c: coil.map(|c| c.temperature_c).unwrap_or(self.ambient_c),
                martensite_fraction: coil.map(|c| c.xi).unwrap_or(1.0),
                radius_m: radius,
                length_m: length,
                position_m: position,
                current_a: current,
                power_w: power,
                energy_j: coil.map(|c| c.energy_in_j).unwrap_or(0.0),
                coil_tension_n: tension,
                normal_load_n: load,
                mesh_temperature_c: coil.map(|c| c.mesh_temperature_c).unwrap_or(self.ambient_c),
                peak_temperature_c: coil.map(|c| c.peak_temperature_c).unwrap_or(self.ambient_c),
            });
        }
        Truth {
            time_s: self.time,
            segments,
            body_position_m: self
                .ground
                .as_ref()
                .map(|g| g.head_position_m)
                .unwrap_or(0.0),
            energy_j: energy,
            tendon_length_m: self
                .mechanics
                .as_ref()
                .map(|m| m.total_length())
                .unwrap_or(0.0),
            tendon_tension_n: self.mechanics.as_ref().map(|m| m.tension_n).unwrap_or(0.0),
            mesh_temperature_max_c: mesh_max,
            wire_temperature_max_c: wire_max,
            damage: self.damage(),
        }
    }

    /// Every wire past its damage limit and every mesh past its glass transition so far, in
    /// segment order (wire before mesh).
    pub fn damage(&self) -> Vec<Damage> {
        let mut out = Vec::new();
        for (segment, c) in self.coils.iter().enumerate() {
            if let Some(exceedance) = c.wire_damage {
                out.push(Damage {
                    segment,
                    part: DamagedPart::Wire,
                    exceedance,
                });
            }
            if let Some(exceedance) = c.mesh_damage {
                out.push(Damage {
                    segment,
                    part: DamagedPart::Mesh,
                    exceedance,
                });
            }
        }
        out
    }

    /// Energy bookkeeping over all coils.
    pub fn energy_balance(&self) -> EnergyBalance {
        let mut b = EnergyBalance {
            input_j: 0.0,
            stored_j: 0.0,
            convected_j: 0.0,
            latent_j: 0.0,
        };
        if let Some(w) = self.wire.as_ref() {
            let node = w.mesh.map_or(0.0, |m| m.heat_capacity_j_k);
            for c in &self.coils {
                b.input_j += c.energy_in_j;
                b.stored_j += w.heat_capacity_j_k * (c.temperature_c - c.initial_temperature_c)
                    + node * (c.mesh_temperature_c - c.initial_mesh_temperature_c);
                b.convected_j += c.energy_convected_j;
                b.latent_j += w.latent_j * (c.initial_xi - c.xi);
            }
        }
        b
    }

    /// The wire model, if the thermal model is active.
    pub fn wire(&self) -> Option<&WireModel> {
        self.wire.as_ref()
    }

    /// Thermal/phase state of coil `i`.
    pub fn coil(&self, i: usize) -> Option<&CoilState> {
        self.coils.get(i)
    }

    /// The mechanics, if active.
    pub fn mechanics(&self) -> Option<&Mechanics> {
        self.mechanics.as_ref()
    }

    /// The ground model, if active.
    pub fn ground(&self) -> Option<&Ground> {
        self.ground.as_ref()
    }

    /// Rhombus-chain body profile (eqs. 3–5): `(z, r)` rings from the head backwards.
    ///
    /// # Errors
    /// [`PhysicsError::Domain`] if eq. 4's argument leaves its domain.
    pub fn body_profile(&self) -> Result<Vec<(f64, f64)>, PhysicsError> {
        match self.mechanics.as_ref() {
            Some(m) => m
                .profile()
                .map_err(|f| PhysicsError::from_mechanics(f, self.time)),
            None => Ok(Vec::new()),
        }
    }
}
