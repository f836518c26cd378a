//! What the world reports: its errors ([`PhysicsError`]), the ground-truth snapshot
//! ([`Truth`]), the damage record ([`Damage`]) and the energy books ([`EnergyBalance`]).

use serde::Serialize;

use super::coil::CoilError;
use super::mechanics::MechanicsFailure;
use super::thermal::{CoilState, Exceedance};
use super::{Need, World};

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
    /// The coil integrator could not advance (its step control failed or a fixed step is
    /// below the clock's resolution): an error, never a silent stop.
    #[error("coil integration failed in segment {segment} at t = {time_s} s: {message}")]
    StepControl {
        /// Time.
        time_s: f64,
        /// Segment.
        segment: usize,
        /// What failed.
        message: String,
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
    pub(crate) fn from_coil_error(e: CoilError, segment: usize) -> PhysicsError {
        match e {
            CoilError::NonFinite { time_s } => PhysicsError::NonFinite { time_s, segment },
            CoilError::StepControl { time_s, failure } => PhysicsError::StepControl {
                time_s,
                segment,
                message: failure.to_string(),
            },
            CoilError::StepTooSmall { time_s, step_s } => PhysicsError::StepControl {
                time_s,
                segment,
                message: format!("step {step_s:e} s does not advance the clock"),
            },
        }
    }

    pub(super) fn from_mechanics(f: MechanicsFailure, time_s: f64) -> PhysicsError {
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
    /// The NiTi wire passed [`super::thermal::WireModel::max_temperature_c`].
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
    pub exceedance: Exceedance,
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

impl World {
    /// Ground-truth snapshot.
    pub fn truth(&self) -> Truth {
        let view = self.view(Need::ALL);
        let mech = view.mechanics(self.mechanics.as_ref());
        let ground = view.ground(self.ground.as_ref());
        // the fractions the mechanics was solved at (a coil's own is its pending step
        // shortened to now, which may differ from them by the interpolation error)
        let mech_xis = if view.fresh {
            &view.xis
        } else {
            &self.solved_xis
        };
        let n = self.channels;
        let mut segments = Vec::with_capacity(n);
        let mut energy = 0.0;
        let mut mesh_max = self.ambient_c;
        let mut wire_max = self.ambient_c;
        for i in 0..n {
            let coil = view.coils.get(i);
            let (current, power) = match (self.wire.as_ref(), coil) {
                (Some(w), Some(c)) => w.current_and_power(c),
                _ => (0.0, 0.0),
            };
            let (radius, length, tension) = match mech {
                Some(m) => {
                    let r = m.radii[i];
                    let xi = mech_xis
                        .get(i)
                        .copied()
                        .or(coil.map(|c| c.xi))
                        .unwrap_or(1.0);
                    (r, m.lengths[i], m.model.coil_tension(r, xi).0)
                }
                None => (0.0, 0.0, 0.0),
            };
            let (position, load) = match (ground, mech) {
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
            body_position_m: ground.map(|g| g.head_position_m).unwrap_or(0.0),
            energy_j: energy,
            tendon_length_m: mech.map(|m| m.total_length()).unwrap_or(0.0),
            tendon_tension_n: mech.map(|m| m.tension_n).unwrap_or(0.0),
            mesh_temperature_max_c: mesh_max,
            wire_temperature_max_c: wire_max,
            damage: damage_of(&view.coils),
        }
    }

    /// Every wire past its damage limit and every mesh past its glass transition so far, in
    /// segment order (wire before mesh).
    pub fn damage(&self) -> Vec<Damage> {
        damage_of(&self.view(Need::COILS).coils)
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
            for c in &self.view(Need::COILS).coils {
                b.input_j += c.energy_in_j;
                b.stored_j += w.heat_capacity_j_k * (c.temperature_c - c.initial_temperature_c)
                    + node * (c.mesh_temperature_c - c.initial_mesh_temperature_c);
                b.convected_j += c.energy_convected_j;
                b.latent_j += w.latent_j * (c.initial_xi - c.xi);
            }
        }
        b
    }
}

fn damage_of(coils: &[CoilState]) -> Vec<Damage> {
    let mut out = Vec::new();
    for (segment, c) in coils.iter().enumerate() {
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
