//! The serde structs of a scene's sections (`[board]`, `[wire]`, `[numerics]`, …).

use serde::{Deserialize, Serialize};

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
