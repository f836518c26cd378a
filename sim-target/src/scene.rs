//! Scenes: what a simulation run contains, read from TOML.
//!
//! A scene is a TOML file. The built-in scenes (`scenes/*.toml`) are compiled into the crate with
//! `include_str!`, so the default (`paper`) needs no file on disk. Every table uses
//! `deny_unknown_fields`: a misspelt key is an error that names the file, the line and the field.
//!
//! **Only the models a scene needs are built.** A physics section that is absent is not built
//! and not stepped: `pins-only` has a `[board]` and a constant `[hall]` only; `segment-bench`
//! has no `[tendons]` and no `[ground]`; `thermal-only` has no `[phase]` (no transformation), no
//! mechanics. [`Scene::active_models`] lists what is active.
//!
//! A scene may start from another built-in scene with `base = "paper"` and override single
//! keys; `without = ["ground", "tendons"]` removes whole sections of the base.
//!
//! ```
//! use meshworm_sim::scene::Scene;
//! let paper = Scene::builtin("paper").unwrap();
//! assert_eq!(paper.segments(), 5);
//! assert!(paper.active_models().contains(&"tendons"));
//! let bench = Scene::builtin("segment-bench").unwrap();
//! assert!(!bench.active_models().contains(&"ground"));
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

/// Built-in scene files, by name.
const BUILTIN: &[(&str, &str)] = &[
    ("paper", include_str!("../scenes/paper.toml")),
    (
        "segment-bench",
        include_str!("../scenes/segment-bench.toml"),
    ),
    ("worm-100", include_str!("../scenes/worm-100.toml")),
    ("stiff", include_str!("../scenes/stiff.toml")),
    ("pins-only", include_str!("../scenes/pins-only.toml")),
    ("thermal-only", include_str!("../scenes/thermal-only.toml")),
    ("zero-drive", include_str!("../scenes/zero-drive.toml")),
    ("drive-2a", include_str!("../scenes/drive-2a.toml")),
    ("ambient-cold", include_str!("../scenes/ambient-cold.toml")),
    ("ambient-hot", include_str!("../scenes/ambient-hot.toml")),
    ("pulse-1ms", include_str!("../scenes/pulse-1ms.toml")),
    (
        "max-contraction",
        include_str!("../scenes/max-contraction.toml"),
    ),
    ("pwm-switched", include_str!("../scenes/pwm-switched.toml")),
    ("thin-wire", include_str!("../scenes/thin-wire.toml")),
];

/// Names of the built-in scenes (the first, `paper`, is the default).
const BUILTIN_NAMES: &[&str] = &[
    "paper",
    "segment-bench",
    "worm-100",
    "stiff",
    "pins-only",
    "thermal-only",
    "zero-drive",
    "drive-2a",
    "ambient-cold",
    "ambient-hot",
    "pulse-1ms",
    "max-contraction",
    "pwm-switched",
    "thin-wire",
];

/// Why a scene could not be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The file is not valid TOML, has an unknown or missing field, a wrong type, or a value
    /// outside its physical range.
    #[error("{file}:{line}: field `{field}`: {message}")]
    Invalid {
        /// File name (or origin label) of the scene.
        file: String,
        /// 1-based line of the offending key (0 if it could not be located).
        line: usize,
        /// Dotted path of the field (`wire.diameter_m`), or the best name known.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// No built-in scene has this name.
    #[error("unknown built-in scene `{name}` (built-in: {known})")]
    UnknownBuiltin {
        /// The name asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// The scene file could not be read.
    #[error("cannot read scene file {file}: {message}")]
    Io {
        /// Path of the file.
        file: String,
        /// The operating system's message.
        message: String,
    },
}

/// The emulated board: channel counts, UART pacing, PWM frequency, optional firmware overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardSpec {
    /// MOSFET channels (= segments for a worm; 1 for segment-bench); ≤ 255 (channel 255 is
    /// reserved for "all").
    pub channels: usize,
    /// Hall-sensor ADC channels (hall channel `k` watches segment `k`).
    pub adc_channels: usize,
    /// UART pacing in baud (`None` = unpaced: bytes arrive instantly).
    #[serde(default)]
    pub baud: Option<u32>,
    /// Firmware supply-budget cap override for big worms (else the firmware default).
    #[serde(default)]
    pub max_channels_on: Option<u8>,
    /// Optional firmware heat-budget override (full-duty-equivalent ms).
    #[serde(default)]
    pub heat_budget_ms: Option<u16>,
    /// Optional firmware heat-account leak time constant override (ms).
    #[serde(default)]
    pub heat_tau_ms: Option<u16>,
    /// Emulated PWM frequency of the gates (Hz).
    #[serde(default = "default_pwm_hz")]
    pub pwm_hz: f64,
    /// What the firmware's thermal protection is built for (`[board.provisioning]`); every
    /// figure defaults to the scene's own hardware.
    #[serde(default)]
    pub provisioning: ProvisioningSpec,
}

/// The hardware the emulated board's thermal protection is provisioned for, as a real board
/// is built for its coils (see `meshworm_firmware::thermal`). Every field defaults to the
/// scene's own hardware; set one to provision for worse hardware than the scene has (a
/// margin), never for better: a scene whose provisioning would let its hardware overheat is
/// refused at load.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProvisioningSpec {
    /// Highest ambient the board is rated for (°C); default `environment.ambient_c`.
    pub rated_ambient_c: Option<f64>,
    /// Drive current the board is built for (A); default `supply.current_a`.
    pub current_a: Option<f64>,
    /// Lowest heat-transfer coefficient the board counts on (W/(m²·K)); default
    /// `wire.convection_w_m2k`.
    pub convection_w_m2k: Option<f64>,
    /// Wire temperature limit (°C); default `wire.max_temperature_c`.
    pub wire_limit_c: Option<f64>,
    /// Mesh temperature limit (°C); default `mesh_thermal.glass_transition_c`.
    pub mesh_limit_c: Option<f64>,
}

fn default_pwm_hz() -> f64 {
    1000.0
}

/// Surroundings of the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentSpec {
    /// Ambient air temperature (°C).
    pub ambient_c: f64,
    /// Initial wire temperature (°C); `None` = ambient.
    pub initial_temperature_c: Option<f64>,
}

impl Default for EnvironmentSpec {
    fn default() -> Self {
        Self {
            ambient_c: 25.0,
            initial_temperature_c: None,
        }
    }
}

/// How a gate duty below 1 is applied to the coil.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PwmMode {
    /// Power averaged over the PWM period: P = duty·I²R (exact in the limit of fast PWM).
    #[default]
    Averaged,
    /// Switched: the coil is on for `duty/pwm_hz` at the start of every PWM period, with the
    /// edges integrated exactly.
    Switched,
}

/// Current-regulated coil supply (the paper's "400 mA current setting") behind each MOSFET.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupplySpec {
    /// Regulated current with the gate fully on (A).
    pub current_a: f64,
    /// Compliance voltage of the step-up regulator (V); `None` = ideal current source.
    pub compliance_v: Option<f64>,
    /// PWM treatment.
    pub pwm: PwmMode,
}

impl Default for SupplySpec {
    fn default() -> Self {
        Self {
            current_a: 0.4,
            compliance_v: None,
            pwm: PwmMode::Averaged,
        }
    }
}

/// The NiTi wire of one coil (physics.md "NiTi wire").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WireSpec {
    /// Wire diameter d (m).
    pub diameter_m: f64,
    /// Mean coil diameter D (m).
    pub coil_mean_diameter_m: f64,
    /// Length of wire in one coil (m).
    pub length_m: f64,
    /// Resistance per length in austenite (Ω/m): the datasheet table value (Dynalloy's
    /// 126 Ω/m for 100 µm wire is `ρ·4/(πd²)` with ρ ≈ 99 µΩ·cm, the austenite resistivity);
    /// the martensite resistance follows from the resistivity ratio.
    pub resistance_per_m: f64,
    /// Electrical resistivity of martensite (µΩ·cm); only the ratio to austenite is used.
    pub resistivity_martensite_uohm_cm: f64,
    /// Electrical resistivity of austenite (µΩ·cm).
    pub resistivity_austenite_uohm_cm: f64,
    /// Density (kg/m³).
    pub density_kg_m3: f64,
    /// Specific heat (J/(kg·K)).
    pub specific_heat_j_kgk: f64,
    /// Latent heat of transformation (J/kg).
    pub latent_heat_j_kg: f64,
    /// Heat-transfer coefficient of a straight wire of this diameter to the air
    /// (W/(m²·K)).
    pub convection_w_m2k: f64,
    /// Fraction of the wire's surface a coil leaves exposed to the air (turn shielding): the
    /// coil's loss to the air over a straight wire's, 1 for a straight wire.
    pub exposed_fraction: f64,
    /// Clausius–Clapeyron slope of the transformation temperatures against stress (MPa/K);
    /// `None` = no stress shift. With mechanics, the shift at full austenite is the free
    /// segment's coil stress over this slope.
    pub clausius_clapeyron_mpa_k: Option<f64>,
    /// Austenite start (°C).
    pub as_c: f64,
    /// Austenite finish (°C).
    pub af_c: f64,
    /// Martensite start (°C).
    pub ms_c: f64,
    /// Martensite finish (°C).
    pub mf_c: f64,
    /// Temperature above which the wire is damaged (°C): the emulator reports any excursion
    /// past it, and the board's thermal protection is provisioned for it.
    pub max_temperature_c: f64,
}

impl Default for WireSpec {
    fn default() -> Self {
        Self {
            diameter_m: 100e-6,
            coil_mean_diameter_m: 300e-6,
            length_m: 0.65,
            resistance_per_m: 126.0,
            resistivity_martensite_uohm_cm: 80.0,
            resistivity_austenite_uohm_cm: 100.0,
            density_kg_m3: 6450.0,
            specific_heat_j_kgk: 837.0,
            latent_heat_j_kg: 24_200.0,
            convection_w_m2k: 135.0,
            exposed_fraction: 1.0,
            clausius_clapeyron_mpa_k: None,
            as_c: 68.0,
            af_c: 78.0,
            ms_c: 52.0,
            mf_c: 42.0,
            max_temperature_c: 150.0,
        }
    }
}

/// Major-loop shape of the hysteretic phase fraction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum HysteronShape {
    /// Liang–Rogers cosine branches between the transformation temperatures.
    #[default]
    Cosine,
    /// Smooth logistic (Ikuta-type) branches, 1 %/99 % at the transformation temperatures.
    Sigmoid,
}

/// How the martensite fraction follows temperature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PhaseKinetics {
    /// ξ is an algebraic function of T on the current branch (latent heat as extra capacity).
    #[default]
    Algebraic,
    /// ξ is a state with dξ/dt = −k·(ξ − ξ_eq(T)) (stiff for k ≈ 1e4–1e5 s⁻¹).
    Rate,
}

/// Hysteretic martensite fraction model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhaseSpec {
    /// Branch shape.
    pub shape: HysteronShape,
    /// Algebraic or rate-based kinetics.
    pub kinetics: PhaseKinetics,
    /// Rate constant k for rate-based kinetics (1/s).
    pub rate_per_s: f64,
    /// Dead band of the branch switch (K): the branch reverses only after the temperature has
    /// moved this far against it.
    pub dead_band_k: f64,
}

impl Default for PhaseSpec {
    fn default() -> Self {
        Self {
            shape: HysteronShape::Cosine,
            kinetics: PhaseKinetics::Algebraic,
            rate_per_s: 3.0e4,
            dead_band_k: 0.01,
        }
    }
}

/// The NiTi coil spring wrapped around the segment (spring formulas of physics.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoilSpec {
    /// How many times the coil wraps the circumference (coil length = wraps·2πr).
    pub wraps: f64,
    /// Shear modulus of austenite (Pa).
    pub shear_modulus_austenite_pa: f64,
    /// Shear modulus of martensite (Pa).
    pub shear_modulus_martensite_pa: f64,
    /// Austenite (memory) free length as a fraction of the coil length at the rest radius.
    pub austenite_free_fraction: f64,
    /// Recoverable transformation shear strain γ_L of the wire surface.
    pub transformation_shear_strain: f64,
    /// Width of the C¹ smoothing of the slack/taut transition (m of coil length).
    pub slack_smoothing_m: f64,
}

impl Default for CoilSpec {
    fn default() -> Self {
        Self {
            wraps: 2.0,
            shear_modulus_austenite_pa: 28.2e9,
            shear_modulus_martensite_pa: 10.5e9,
            austenite_free_fraction: 0.8,
            transformation_shear_strain: 0.05,
            slack_smoothing_m: 20e-6,
        }
    }
}

/// Braided mesh segment (paper eqs. 2–5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeshSpec {
    /// Unloaded (annealed) radius (m).
    pub rest_radius_m: f64,
    /// Unloaded length of one segment (m).
    pub rest_length_m: f64,
    /// Fibre turns N per segment (A = (2πN)² in the small-angle limit).
    pub braid_turns: f64,
    /// Mesh crossing points around the perimeter (θ = 2π/crossings, eqs. 3–5).
    pub crossings: f64,
    /// Radial stiffness of the mesh about its rest radius (N/m of radius).
    pub radial_stiffness_n_m: f64,
    /// Radius deviation at which the braid's cubic hardening doubles its stiffness (m):
    /// `U′ = k_m·u·(1 + (u/jam_scale)²)` (braid jamming).
    pub jam_scale_m: f64,
}

impl Default for MeshSpec {
    fn default() -> Self {
        Self {
            rest_radius_m: 0.011,
            rest_length_m: 0.040,
            braid_turns: 0.75,
            crossings: 24.0,
            radial_stiffness_n_m: 300.0,
            jam_scale_m: 0.5e-3,
        }
    }
}

/// Inextensible longitudinal tendons: Σ lᵢ = L_total.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TendonSpec {
    /// Tendon length (m); `None` = the sum of the segments' rest lengths.
    pub total_length_m: Option<f64>,
}

/// Ground contact: normal load shared by the segments in contact, Coulomb friction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundSpec {
    /// Weight of the robot resting on the ground (N).
    pub body_weight_n: f64,
    /// Rigid-axis model: the body's compliance against standing on segments of unequal
    /// radius, per segment (N/m of radial overlap).
    pub contact_stiffness_n_m: f64,
    /// How the weight is shared among the segments.
    pub load_model: LoadModel,
    /// Beam model: bending stiffness EI of the tube lying on the ground (N·m²).
    pub bending_stiffness_n_m2: f64,
    /// Beam model: stiffness of one segment's mesh squeezed against the ground (N/m of
    /// squeeze per segment, spread over its length).
    pub foundation_stiffness_n_m: f64,
    /// Coulomb friction coefficient (isotropic).
    pub friction_coefficient: f64,
    /// Drag of the leads trailing behind the tail (N): resists the tail moving forward, goes
    /// slack when it moves back. 0 = an untethered robot.
    pub tether_drag_n: f64,
}

impl Default for GroundSpec {
    fn default() -> Self {
        Self {
            body_weight_n: 0.05,
            contact_stiffness_n_m: 200.0,
            load_model: LoadModel::Rigid,
            bending_stiffness_n_m2: 4.7e-5,
            foundation_stiffness_n_m: 300.0,
            friction_coefficient: 0.3,
            tether_drag_n: 0.0,
        }
    }
}

/// How the ground shares the body's weight among the segments
/// ([`crate::physics::ground`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LoadModel {
    /// A straight, rigid axis: each segment presses with `k_c·max(0, rᵢ − h)`.
    #[default]
    Rigid,
    /// The tube as an Euler–Bernoulli beam on a tensionless foundation (its weight, its
    /// bending stiffness, the mesh's radial stiffness).
    Beam,
}

/// Hall sensor (A1302-like, ratiometric) facing a magnet across the segment, and the ADC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HallSpec {
    /// If set, every channel reads this constant (no physics; protocol tests).
    pub constant_counts: Option<u16>,
    /// Sensor supply (V).
    pub supply_v: f64,
    /// ADC reference (V).
    pub adc_reference_v: f64,
    /// Sensitivity (V/T) at this supply (A1302: 1.3 mV/G = 13 V/T).
    pub sensitivity_v_per_t: f64,
    /// Field at the sensor when the segment is at rest radius (T).
    pub field_at_rest_t: f64,
    /// Sensor + magnet thickness taken off the diameter (m): separation = 2r − offset.
    pub mount_offset_m: f64,
    /// RMS noise before quantisation (counts).
    pub noise_counts_rms: f64,
}

impl Default for HallSpec {
    fn default() -> Self {
        Self {
            constant_counts: None,
            supply_v: 5.0,
            adc_reference_v: 5.0,
            sensitivity_v_per_t: 13.0,
            field_at_rest_t: 0.03,
            mount_offset_m: 0.002,
            noise_counts_rms: 0.5,
        }
    }
}

/// The mesh node under a coil: the polyester strands the wire conducts into, a thermal
/// state of its own that warms the wire back once the wire is the colder of the two, and whose
/// temperature is checked against the glass transition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeshThermalSpec {
    /// Wire → node conductance `G_c` (W/K).
    pub contact_conductance_w_k: f64,
    /// Heat capacity of the node `Cₘ` (J/K).
    pub heat_capacity_j_k: f64,
    /// Node → air conductance `G_m` (W/K).
    pub conductance_to_air_w_k: f64,
    /// Glass-transition temperature of the mesh (°C).
    pub glass_transition_c: f64,
}

impl MeshThermalSpec {
    /// Steady fraction of the wire's excess temperature the node reaches, `G_c/(G_c + G_m)`.
    pub fn coupling_fraction(&self) -> f64 {
        self.contact_conductance_w_k / (self.contact_conductance_w_k + self.conductance_to_air_w_k)
    }

    /// The node's own time constant `Cₘ/(G_c + G_m)` (s).
    pub fn time_constant_s(&self) -> f64 {
        self.heat_capacity_j_k / (self.contact_conductance_w_k + self.conductance_to_air_w_k)
    }
}

impl Default for MeshThermalSpec {
    fn default() -> Self {
        Self {
            contact_conductance_w_k: 6.6e-3,
            heat_capacity_j_k: 10e-3,
            conductance_to_air_w_k: 5.8e-3,
            glass_transition_c: 70.0,
        }
    }
}

/// Integrator choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MethodSpec {
    /// Error-controlled exponential Rosenbrock pair exprb43 (default; exact on the linear
    /// thermal part, stable for any step).
    #[default]
    Exprb43,
    /// Fixed-step exponential Rosenbrock–Euler (comparison; the former default), with
    /// `max_temperature_step_k` sub-steps.
    ExpEuler,
    /// Classical fixed-step RK4 (comparison).
    Rk4,
}

/// Absolute tolerances of the error-controlled method, per unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AtolSpec {
    /// Wire temperature (K).
    pub temperature_k: f64,
    /// Martensite fraction.
    pub fraction: f64,
}

impl Default for AtolSpec {
    fn default() -> Self {
        Self {
            temperature_k: 1e-3,
            fraction: 1e-6,
        }
    }
}

/// Numerical settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NumericsSpec {
    /// Integrator.
    pub method: MethodSpec,
    /// Relative tolerance of the error-controlled method (weighted max norm of its embedded
    /// estimate, per step).
    pub rtol: f64,
    /// Absolute tolerances, per unit.
    pub atol: AtolSpec,
    /// Step cap (s): no coil step is longer (the error-controlled method needs none: the
    /// default only bounds how far a step may run ahead). The fixed-step methods' step.
    pub max_step_s: f64,
    /// Largest temperature change of one exp-Euler sub-step (K); `None` = no sub-stepping.
    pub max_temperature_step_k: Option<f64>,
    /// The mechanics (coil force, tendons, ground) is re-solved when some martensite
    /// fraction has moved by this much since the last solve, at the instant it does (located
    /// inside the coil's step). Readings in between (ground truth, hall sensors) solve it
    /// afresh at the current fractions without moving the ground's history.
    pub fraction_tolerance: f64,
    /// Newton tolerance of the mechanics (relative to the tendon length).
    pub newton_tolerance: f64,
    /// Newton iteration cap.
    pub newton_max_iterations: u32,
}

impl Default for NumericsSpec {
    fn default() -> Self {
        Self {
            method: MethodSpec::Exprb43,
            rtol: 1e-5,
            atol: AtolSpec::default(),
            max_step_s: 1.0,
            max_temperature_step_k: Some(0.5),
            fraction_tolerance: 0.02,
            newton_tolerance: 1e-13,
            newton_max_iterations: 40,
        }
    }
}

/// Drive used by the closed-loop calibration (the driver's steepest descent on f_obj).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSpec {
    /// Gate duty (0..1] of the calibration pulse.
    pub duty: f64,
    /// Normalising time t_max of f_obj = (1 − t/t_max)·δ(t) (s).
    pub t_max_s: f64,
}

impl Default for CalibrationSpec {
    fn default() -> Self {
        Self {
            duty: 0.25,
            t_max_s: 2.0,
        }
    }
}

/// A scene: the board plus the physics sections that are simulated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene name.
    pub name: String,
    /// One-paragraph description.
    pub description: String,
    /// Board description.
    pub board: BoardSpec,
    /// Surroundings.
    #[serde(default)]
    pub environment: EnvironmentSpec,
    /// Coil supply (absent: no drive model, no thermal model).
    #[serde(default)]
    pub supply: Option<SupplySpec>,
    /// NiTi wire (needed by the thermal model).
    #[serde(default)]
    pub wire: Option<WireSpec>,
    /// Phase model (absent: no transformation, constant martensite: thermal only).
    #[serde(default)]
    pub phase: Option<PhaseSpec>,
    /// Coil spring (mechanics).
    #[serde(default)]
    pub coil: Option<CoilSpec>,
    /// Mesh segments (mechanics).
    #[serde(default)]
    pub mesh: Option<MeshSpec>,
    /// Tendons (absent: each segment's length is free).
    #[serde(default)]
    pub tendons: Option<TendonSpec>,
    /// Ground contact (absent: no locomotion).
    #[serde(default)]
    pub ground: Option<GroundSpec>,
    /// Hall sensors.
    #[serde(default)]
    pub hall: Option<HallSpec>,
    /// Mesh temperature near the coil.
    #[serde(default)]
    pub mesh_thermal: Option<MeshThermalSpec>,
    /// Numerical settings.
    #[serde(default)]
    pub numerics: NumericsSpec,
    /// Closed-loop calibration drive.
    #[serde(default)]
    pub calibration: Option<CalibrationSpec>,
}

impl Scene {
    /// A built-in scene by name (see [`Scene::builtin_names`]).
    ///
    /// # Errors
    /// [`SceneError::UnknownBuiltin`] for an unknown name; [`SceneError::Invalid`] if the
    /// built-in file is broken (a test guards against that).
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        let text = builtin_text(name).ok_or_else(|| SceneError::UnknownBuiltin {
            name: name.to_string(),
            known: BUILTIN_NAMES.join(", "),
        })?;
        Scene::from_toml(text, &format!("{name}.toml"))
    }

    /// Names of the built-in scenes; the first (`paper`) is the default.
    pub fn builtin_names() -> &'static [&'static str] {
        BUILTIN_NAMES
    }

    /// Reads a scene from a file.
    ///
    /// # Errors
    /// [`SceneError::Io`] if the file cannot be read, [`SceneError::Invalid`] naming the file,
    /// line and field otherwise.
    pub fn from_path(path: &Path) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            file: file.clone(),
            message: e.to_string(),
        })?;
        Scene::from_toml(&text, &file)
    }

    /// Parses a scene from TOML text; `origin` names it in errors.
    ///
    /// # Errors
    /// [`SceneError::Invalid`] naming `origin`, the line and the field.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scene, SceneError> {
        let invalid = |line: usize, field: &str, message: String| SceneError::Invalid {
            file: origin.to_string(),
            line,
            field: field.to_string(),
            message,
        };
        // 1. Syntax, with spans.
        let mut table: toml::Table = toml::from_str(text).map_err(|e| {
            let (line, field) = match e.span() {
                Some(span) => locate_span(text, span.start),
                None => (0, String::from("?")),
            };
            invalid(line, &field, e.message().to_string())
        })?;
        // 2. Inheritance.
        let inherited = table.contains_key("base") || table.contains_key("without");
        if let Some(base) = table.remove("base") {
            let Some(base_name) = base.as_str() else {
                return Err(invalid(
                    find_key_line(text, None, "base"),
                    "base",
                    "must be a string naming a built-in scene".into(),
                ));
            };
            if builtin_text(base_name).is_none() {
                return Err(invalid(
                    find_key_line(text, None, "base"),
                    "base",
                    format!("unknown built-in scene `{base_name}`"),
                ));
            }
            let mut merged = resolved_builtin_table(base_name, 0)
                .map_err(|message| invalid(find_key_line(text, None, "base"), "base", message))?;
            merge_tables(&mut merged, table);
            table = merged;
        }
        if let Some(without) = table.remove("without") {
            let line = find_key_line(text, None, "without");
            let Some(list) = without.as_array() else {
                return Err(invalid(
                    line,
                    "without",
                    "must be an array of section names".into(),
                ));
            };
            for item in list {
                let Some(section) = item.as_str() else {
                    return Err(invalid(line, "without", "must contain strings".into()));
                };
                if table.remove(section).is_none() {
                    return Err(invalid(
                        line,
                        "without",
                        format!("no section `{section}` to remove"),
                    ));
                }
            }
        }
        // 3. Types, unknown and missing fields: straight from the text (with spans) when the
        //    scene stands alone, from the merged table otherwise.
        let scene: Scene = if inherited {
            Scene::deserialize(toml::Value::Table(table)).map_err(|e| {
                let message = e.message().to_string();
                let (line, field) = match field_from_message(&message) {
                    Some(f) => {
                        let line = find_field_line(text, &f);
                        (line, qualify(text, line, &f))
                    }
                    None => (0, String::from("?")),
                };
                invalid(line, &field, message)
            })?
        } else {
            toml::from_str::<Scene>(text).map_err(|e| {
                let message = e.message().to_string();
                let (line, mut field) = match e.span() {
                    Some(span) => locate_span(text, span.start),
                    None => (0, String::from("?")),
                };
                if let Some(f) = field_from_message(&message)
                    && !field.ends_with(&f)
                {
                    let l = find_field_line(text, &f);
                    if l != 0 {
                        return invalid(l, &qualify(text, l, &f), message);
                    }
                    field = f;
                }
                invalid(line, &field, message)
            })?
        };
        // 4. Physical ranges.
        scene.validate().map_err(|(field, message)| {
            let line = find_field_line(text, &field);
            invalid(line, &field, message)
        })?;
        Ok(scene)
    }

    /// Names of the models this scene builds and steps, e.g.
    /// `["supply", "thermal", "phase", "mechanics", "tendons", "ground", "hall"]`.
    pub fn active_models(&self) -> Vec<&'static str> {
        let mut models = Vec::new();
        let thermal = self.supply.is_some() && self.wire.is_some();
        if self.supply.is_some() {
            models.push("supply");
        }
        if thermal {
            models.push("thermal");
            if self.phase.is_some() {
                models.push("phase");
            }
            if self.mesh_thermal.is_some() {
                models.push("mesh-thermal");
            }
        }
        let mechanics = self.has_mechanics();
        if mechanics {
            models.push("mechanics");
            if self.tendons.is_some() {
                models.push("tendons");
            }
            if self.ground.is_some() {
                models.push("ground");
            }
        }
        if let Some(hall) = &self.hall {
            if hall.constant_counts.is_some() {
                models.push("hall-constant");
            } else {
                models.push("hall");
            }
        }
        models
    }

    /// True if the segment mechanics (coil, mesh) are simulated.
    pub fn has_mechanics(&self) -> bool {
        self.supply.is_some()
            && self.wire.is_some()
            && self.phase.is_some()
            && self.coil.is_some()
            && self.mesh.is_some()
    }

    /// Number of simulated segments (= MOSFET channels).
    pub fn segments(&self) -> usize {
        self.board.channels
    }

    fn validate(&self) -> Result<(), (String, String)> {
        let err = |f: &str, m: &str| Err((f.to_string(), m.to_string()));
        let b = &self.board;
        if b.channels == 0 || b.channels > crate::board::MAX_CHANNELS {
            return err(
                "board.channels",
                "must be 1..=255 (channel 255 is reserved for \"all channels\")",
            );
        }
        if b.adc_channels > b.channels {
            return err("board.adc_channels", "must not exceed board.channels");
        }
        if !(b.pwm_hz.is_finite() && b.pwm_hz > 0.0) {
            return err("board.pwm_hz", "must be a positive frequency");
        }
        let env = &self.environment;
        if !(env.ambient_c.is_finite() && env.ambient_c > -100.0 && env.ambient_c < 200.0) {
            return err("environment.ambient_c", "must be within -100..200 °C");
        }
        if let Some(t) = env.initial_temperature_c
            && !(t.is_finite() && t > -100.0 && t < 300.0)
        {
            return err(
                "environment.initial_temperature_c",
                "must be within -100..300 °C",
            );
        }
        if let Some(s) = &self.supply {
            if !(s.current_a.is_finite() && (0.0..=10.0).contains(&s.current_a)) {
                return err("supply.current_a", "must be within 0..=10 A");
            }
            if let Some(v) = s.compliance_v
                && !(v.is_finite() && v > 0.0)
            {
                return err("supply.compliance_v", "must be positive");
            }
        }
        if let Some(w) = &self.wire {
            let positive = [
                ("wire.diameter_m", w.diameter_m),
                ("wire.coil_mean_diameter_m", w.coil_mean_diameter_m),
                ("wire.length_m", w.length_m),
                ("wire.resistance_per_m", w.resistance_per_m),
                (
                    "wire.resistivity_martensite_uohm_cm",
                    w.resistivity_martensite_uohm_cm,
                ),
                (
                    "wire.resistivity_austenite_uohm_cm",
                    w.resistivity_austenite_uohm_cm,
                ),
                ("wire.density_kg_m3", w.density_kg_m3),
                ("wire.specific_heat_j_kgk", w.specific_heat_j_kgk),
                ("wire.convection_w_m2k", w.convection_w_m2k),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(w.exposed_fraction.is_finite()
                && w.exposed_fraction > 0.0
                && w.exposed_fraction <= 1.0)
            {
                return err("wire.exposed_fraction", "must be within (0, 1]");
            }
            if let Some(c) = w.clausius_clapeyron_mpa_k
                && !(c.is_finite() && c > 0.0)
            {
                return err("wire.clausius_clapeyron_mpa_k", "must be positive");
            }
            if !(w.latent_heat_j_kg.is_finite() && w.latent_heat_j_kg >= 0.0) {
                return err("wire.latent_heat_j_kg", "must be ≥ 0");
            }
            if w.coil_mean_diameter_m <= w.diameter_m {
                return err("wire.coil_mean_diameter_m", "must exceed the wire diameter");
            }
            let temps = [w.as_c, w.af_c, w.ms_c, w.mf_c];
            if temps.iter().any(|t| !t.is_finite()) {
                return err("wire.as_c", "transformation temperatures must be finite");
            }
            if w.af_c <= w.as_c {
                return err("wire.af_c", "must exceed wire.as_c");
            }
            if w.ms_c <= w.mf_c {
                return err("wire.ms_c", "must exceed wire.mf_c");
            }
        }
        if let Some(p) = &self.phase {
            if !(p.rate_per_s.is_finite() && p.rate_per_s > 0.0) {
                return err("phase.rate_per_s", "must be positive");
            }
            if !(p.dead_band_k.is_finite() && p.dead_band_k >= 0.0) {
                return err("phase.dead_band_k", "must be ≥ 0");
            }
        }
        if let Some(c) = &self.coil {
            let positive = [
                ("coil.wraps", c.wraps),
                (
                    "coil.shear_modulus_austenite_pa",
                    c.shear_modulus_austenite_pa,
                ),
                (
                    "coil.shear_modulus_martensite_pa",
                    c.shear_modulus_martensite_pa,
                ),
                ("coil.austenite_free_fraction", c.austenite_free_fraction),
                ("coil.slack_smoothing_m", c.slack_smoothing_m),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(c.transformation_shear_strain.is_finite()
                && (0.0..0.2).contains(&c.transformation_shear_strain))
            {
                return err("coil.transformation_shear_strain", "must be within 0..0.2");
            }
        }
        if let Some(m) = &self.mesh {
            let positive = [
                ("mesh.rest_radius_m", m.rest_radius_m),
                ("mesh.rest_length_m", m.rest_length_m),
                ("mesh.braid_turns", m.braid_turns),
                ("mesh.radial_stiffness_n_m", m.radial_stiffness_n_m),
                ("mesh.jam_scale_m", m.jam_scale_m),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(m.crossings.is_finite() && m.crossings >= 3.0) {
                return err("mesh.crossings", "must be ≥ 3");
            }
        }
        if let Some(t) = &self.tendons
            && let Some(l) = t.total_length_m
            && !(l.is_finite() && l > 0.0)
        {
            {
                return err("tendons.total_length_m", "must be positive");
            }
        }
        if let Some(g) = &self.ground {
            let positive = [
                ("ground.body_weight_n", g.body_weight_n),
                ("ground.contact_stiffness_n_m", g.contact_stiffness_n_m),
                ("ground.bending_stiffness_n_m2", g.bending_stiffness_n_m2),
                (
                    "ground.foundation_stiffness_n_m",
                    g.foundation_stiffness_n_m,
                ),
                ("ground.friction_coefficient", g.friction_coefficient),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(g.tether_drag_n.is_finite() && g.tether_drag_n >= 0.0) {
                return err("ground.tether_drag_n", "must be ≥ 0");
            }
        }
        if let Some(h) = &self.hall {
            if let Some(c) = h.constant_counts
                && c > 1023
            {
                return err("hall.constant_counts", "must be a 10-bit value (0..=1023)");
            }
            let positive = [
                ("hall.supply_v", h.supply_v),
                ("hall.adc_reference_v", h.adc_reference_v),
                ("hall.sensitivity_v_per_t", h.sensitivity_v_per_t),
                ("hall.field_at_rest_t", h.field_at_rest_t),
            ];
            for (f, v) in positive {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
            if !(h.mount_offset_m.is_finite() && h.mount_offset_m >= 0.0) {
                return err("hall.mount_offset_m", "must be ≥ 0");
            }
            if !(h.noise_counts_rms.is_finite() && h.noise_counts_rms >= 0.0) {
                return err("hall.noise_counts_rms", "must be ≥ 0");
            }
            if h.constant_counts.is_none() && !self.has_mechanics() {
                return err(
                    "hall",
                    "a physical hall sensor needs the mechanics (or set constant_counts)",
                );
            }
        }
        if let Some(mt) = &self.mesh_thermal {
            if !(mt.contact_conductance_w_k.is_finite() && mt.contact_conductance_w_k >= 0.0) {
                return err("mesh_thermal.contact_conductance_w_k", "must be ≥ 0");
            }
            for (f, v) in [
                ("mesh_thermal.heat_capacity_j_k", mt.heat_capacity_j_k),
                (
                    "mesh_thermal.conductance_to_air_w_k",
                    mt.conductance_to_air_w_k,
                ),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return err(f, "must be positive");
                }
            }
        }
        let n = &self.numerics;
        if !(n.max_step_s.is_finite() && n.max_step_s > 0.0 && n.max_step_s <= 1.0) {
            return err("numerics.max_step_s", "must be within (0, 1] s");
        }
        if let Some(k) = n.max_temperature_step_k
            && !(k.is_finite() && k > 0.0)
        {
            return err("numerics.max_temperature_step_k", "must be positive");
        }
        if !(n.rtol.is_finite() && n.rtol > 0.0 && n.rtol < 1.0) {
            return err("numerics.rtol", "must be within (0, 1)");
        }
        if !(n.atol.temperature_k.is_finite() && n.atol.temperature_k > 0.0) {
            return err("numerics.atol.temperature_k", "must be positive");
        }
        if !(n.atol.fraction.is_finite() && n.atol.fraction > 0.0) {
            return err("numerics.atol.fraction", "must be positive");
        }
        if !(n.fraction_tolerance.is_finite()
            && n.fraction_tolerance > 0.0
            && n.fraction_tolerance <= 1.0)
        {
            return err("numerics.fraction_tolerance", "must be within (0, 1]");
        }
        if !(n.newton_tolerance.is_finite() && n.newton_tolerance > 0.0) {
            return err("numerics.newton_tolerance", "must be positive");
        }
        if n.newton_max_iterations == 0 {
            return err("numerics.newton_max_iterations", "must be ≥ 1");
        }
        if let Some(c) = &self.calibration {
            if !(c.duty.is_finite() && c.duty > 0.0 && c.duty <= 1.0) {
                return err("calibration.duty", "must be within (0, 1]");
            }
            if !(c.t_max_s.is_finite() && c.t_max_s > 0.0) {
                return err("calibration.t_max_s", "must be positive");
            }
        }
        if (self.coil.is_some() || self.mesh.is_some()) && !self.has_mechanics() {
            return err(
                if self.coil.is_some() { "coil" } else { "mesh" },
                "mechanics need [supply], [wire], [phase], [coil] and [mesh]",
            );
        }
        if (self.tendons.is_some() || self.ground.is_some()) && !self.has_mechanics() {
            return err(
                if self.tendons.is_some() {
                    "tendons"
                } else {
                    "ground"
                },
                "needs the segment mechanics ([coil] and [mesh])",
            );
        }
        if self.supply.is_some() != self.wire.is_some() {
            return err(
                if self.supply.is_some() {
                    "supply"
                } else {
                    "wire"
                },
                "[supply] and [wire] go together (the thermal model needs both)",
            );
        }
        if let Some(w) = &self.wire
            && !(w.max_temperature_c.is_finite() && w.max_temperature_c > -100.0)
        {
            return err(
                "wire.max_temperature_c",
                "must be a temperature above -100 °C",
            );
        }
        if let Some(mt) = &self.mesh_thermal
            && !mt.glass_transition_c.is_finite()
        {
            return err("mesh_thermal.glass_transition_c", "must be finite");
        }
        let prov = &self.board.provisioning;
        for (f, v) in [
            ("board.provisioning.rated_ambient_c", prov.rated_ambient_c),
            ("board.provisioning.current_a", prov.current_a),
            ("board.provisioning.convection_w_m2k", prov.convection_w_m2k),
            ("board.provisioning.wire_limit_c", prov.wire_limit_c),
            ("board.provisioning.mesh_limit_c", prov.mesh_limit_c),
        ] {
            if let Some(v) = v
                && !v.is_finite()
            {
                return err(f, "must be finite");
            }
        }
        if prov.convection_w_m2k.is_some_and(|h| h <= 0.0) {
            return err("board.provisioning.convection_w_m2k", "must be positive");
        }
        // 5. Safety: hardware that no provisioning can protect is refused here.
        crate::provision::check(self)?;
        Ok(())
    }
}

/// The fully resolved table of a built-in scene (its own `base` and `without` applied).
fn resolved_builtin_table(name: &str, depth: usize) -> Result<toml::Table, String> {
    if depth > 8 {
        return Err(format!(
            "`base` chain through `{name}` is too deep (a cycle?)"
        ));
    }
    let text = builtin_text(name).ok_or_else(|| format!("unknown built-in scene `{name}`"))?;
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| format!("built-in `{name}` is broken: {e}"))?;
    let base = table.remove("base");
    let without = table.remove("without");
    if let Some(b) = base {
        let b = b
            .as_str()
            .ok_or_else(|| format!("`base` of `{name}` is not a string"))?;
        let mut merged = resolved_builtin_table(b, depth + 1)?;
        merge_tables(&mut merged, table);
        table = merged;
    }
    if let Some(list) = without.as_ref().and_then(|w| w.as_array()) {
        for section in list.iter().filter_map(|v| v.as_str()) {
            table.remove(section);
        }
    }
    Ok(table)
}

fn builtin_text(name: &str) -> Option<&'static str> {
    BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Recursively overlays `over` onto `base`.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

/// Line (1-based) of byte offset `pos`, and the key written on that line (or its section).
fn locate_span(text: &str, pos: usize) -> (usize, String) {
    let pos = pos.min(text.len());
    let before = text.get(..pos).unwrap_or("");
    let line_no = before.matches('\n').count() + 1;
    let line = text.lines().nth(line_no - 1).unwrap_or("").trim();
    let field = if let Some((key, _)) = line.split_once('=') {
        let section = current_section(text, line_no);
        let key = key.trim().to_string();
        match section {
            Some(s) => format!("{s}.{key}"),
            None => key,
        }
    } else if line.starts_with('[') {
        line.trim_matches(|c| c == '[' || c == ']')
            .trim()
            .to_string()
    } else {
        String::from("?")
    };
    (line_no, field)
}

/// The `[section]` in force at 1-based line `line_no`.
fn current_section(text: &str, line_no: usize) -> Option<String> {
    text.lines()
        .take(line_no)
        .filter_map(|l| {
            let l = l.trim();
            (l.starts_with('[') && l.ends_with(']'))
                .then(|| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
        })
        .last()
}

/// 1-based line of `key` in `section` (None = top level), 0 if absent.
fn find_key_line(text: &str, section: Option<&str>, key: &str) -> usize {
    let mut current: Option<String> = None;
    for (i, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if l.starts_with('[') && l.ends_with(']') {
            let name = l.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if section == Some(name.as_str()) && key.is_empty() {
                return i + 1;
            }
            current = Some(name);
            continue;
        }
        if let Some((k, _)) = l.split_once('=')
            && k.trim() == key
            && current.as_deref() == section
        {
            return i + 1;
        }
    }
    0
}

/// Line of a dotted field path (`wire.diameter_m`, or a section `wire`), falling back to the
/// section header, then to any line with the key.
fn find_field_line(text: &str, field: &str) -> usize {
    let (section, key) = match field.rsplit_once('.') {
        Some((s, k)) => (Some(s), k),
        None => (None, field),
    };
    let line = find_key_line(text, section, key);
    if line != 0 {
        return line;
    }
    if let Some(s) = section {
        let header = find_key_line(text, Some(s), "");
        if header != 0 {
            return header;
        }
    }
    // A section name alone.
    let header = find_key_line(text, Some(field), "");
    if header != 0 {
        return header;
    }
    // Any occurrence of the key (e.g. unknown field whose table serde did not name).
    for (i, raw) in text.lines().enumerate() {
        if let Some((k, _)) = raw.trim().split_once('=')
            && k.trim() == key
        {
            return i + 1;
        }
    }
    0
}

/// `key` qualified with the section in force at `line` (if any and not already dotted).
fn qualify(text: &str, line: usize, key: &str) -> String {
    if key.contains('.') || line == 0 {
        return key.to_string();
    }
    match current_section(text, line) {
        Some(s) if s != key => format!("{s}.{key}"),
        _ => key.to_string(),
    }
}

/// Pulls a field name out of a serde message (`unknown field `x``, `missing field `y``).
fn field_from_message(message: &str) -> Option<String> {
    let start = message.find('`')?;
    let rest = message.get(start + 1..)?;
    let end = rest.find('`')?;
    let name = rest.get(..end)?.to_string();
    // For unknown fields, try to name the section in the text later; a bare key is fine.
    Some(name)
}
