//! How much the predicted figures depend on the parameters nobody measured: each uncertain
//! parameter of the paper scene moved ±20 % on its own, the figures measured again through the
//! firmware (as [`crate::fitting`] measures them), and the elasticities
//! `d ln figure / d ln parameter` from the two ends.
//!
//! The **uncertain** parameters are the scene's estimates and calculations (`est` and `calc`
//! beside their keys in `scenes/paper.toml`): heat transfer, the mesh node, the ground, the
//! body, the supply's compliance, the stress shift. Parameters the paper or a datasheet gives
//! (wire diameter, resistivities, transformation temperatures, drive) are inputs and are not
//! moved; the one fitted parameter (`mesh.braid_turns`) is not either.
//!
//! The **no-knife-edge** condition (issue 12): at the paper's nominal no uncertain parameter
//! moved ±20 % on its own stops the worm or changes the short-wave speed by more than a factor
//! of 2 — [`Sensitivity::knife_edges`] lists every violation.
//!
//! ```no_run
//! use meshworm_sim::scene::Scene;
//! use meshworm_sim::sensitivity::{Options, UNCERTAIN, sensitivity};
//!
//! let paper = Scene::builtin("paper")?;
//! let bench = Scene::builtin("segment-bench")?;
//! # struct Driver;
//! # impl meshworm_sim::fitting::Connect for Driver {
//! #     fn connect(&self, _: meshworm_sim::SharedSim)
//! #         -> Result<Box<dyn meshworm_sim::fitting::BoardSession>, meshworm_sim::fitting::SessionError>
//! #     { unimplemented!() }
//! # }
//! # let driver = Driver; // a real caller passes `meshworm_driver::sim::SimSessions`
//! let s = sensitivity(&driver, &paper, &bench, &UNCERTAIN[..2], &Options::default())?;
//! assert!(s.knife_edges().is_empty());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::BTreeMap;
use std::time::Duration;

use meshworm_protocol::Duty;

use crate::fitting::{
    Connect, GaitMeasurement, MeasureError, measure_gait, measure_pulse, paper_gait,
};
use crate::scene::Scene;

/// The relative move of each parameter (±20 %).
pub const STEP: f64 = 0.2;

/// An uncertain parameter: its scene key, where its value comes from, and how to scale it.
#[derive(Debug, Clone, Copy)]
pub struct Uncertain {
    /// Dotted scene key.
    pub key: &'static str,
    /// Why it is uncertain (the kind of source beside its key).
    pub source: &'static str,
    /// Multiplies the parameter by the factor (on the scene that has it; no-op otherwise).
    pub scale: fn(&mut Scene, f64),
}

/// Every uncertain parameter of the paper scene.
pub const UNCERTAIN: &[Uncertain] = &[
    Uncertain {
        key: "wire.convection_w_m2k",
        source: "calc (air speed est)",
        scale: |s, f| {
            if let Some(w) = s.wire.as_mut() {
                w.convection_w_m2k *= f;
            }
        },
    },
    Uncertain {
        key: "wire.exposed_fraction",
        source: "calc (turn shielding)",
        scale: |s, f| {
            if let Some(w) = s.wire.as_mut() {
                w.exposed_fraction = (w.exposed_fraction * f).min(1.0);
            }
        },
    },
    Uncertain {
        key: "wire.clausius_clapeyron_mpa_k",
        source: "ref range 6.5–10.3",
        scale: |s, f| {
            if let Some(v) = s
                .wire
                .as_mut()
                .and_then(|w| w.clausius_clapeyron_mpa_k.as_mut())
            {
                *v *= f;
            }
        },
    },
    Uncertain {
        key: "wire.latent_heat_j_kg",
        source: "ref (other models 12 kJ/kg)",
        scale: |s, f| {
            if let Some(w) = s.wire.as_mut() {
                w.latent_heat_j_kg *= f;
            }
        },
    },
    Uncertain {
        key: "mesh_thermal.contact_conductance_w_k",
        source: "calc",
        scale: |s, f| {
            if let Some(m) = s.mesh_thermal.as_mut() {
                m.contact_conductance_w_k *= f;
            }
        },
    },
    Uncertain {
        key: "mesh_thermal.heat_capacity_j_k",
        source: "calc",
        scale: |s, f| {
            if let Some(m) = s.mesh_thermal.as_mut() {
                m.heat_capacity_j_k *= f;
            }
        },
    },
    Uncertain {
        key: "mesh_thermal.conductance_to_air_w_k",
        source: "calc",
        scale: |s, f| {
            if let Some(m) = s.mesh_thermal.as_mut() {
                m.conductance_to_air_w_k *= f;
            }
        },
    },
    Uncertain {
        key: "mesh.radial_stiffness_n_m",
        source: "fit to the segment's Δr (bench)",
        scale: |s, f| {
            if let Some(m) = s.mesh.as_mut() {
                m.radial_stiffness_n_m *= f;
            }
        },
    },
    Uncertain {
        key: "ground.body_weight_n",
        source: "est",
        scale: |s, f| {
            if let Some(g) = s.ground.as_mut() {
                g.body_weight_n *= f;
            }
        },
    },
    Uncertain {
        key: "ground.contact_stiffness_n_m",
        source: "calc (EI est)",
        scale: |s, f| {
            if let Some(g) = s.ground.as_mut() {
                g.contact_stiffness_n_m *= f;
            }
        },
    },
    Uncertain {
        key: "ground.friction_coefficient",
        source: "est",
        scale: |s, f| {
            if let Some(g) = s.ground.as_mut() {
                g.friction_coefficient *= f;
            }
        },
    },
    Uncertain {
        key: "ground.tether_drag_n",
        source: "est",
        scale: |s, f| {
            if let Some(g) = s.ground.as_mut() {
                g.tether_drag_n *= f;
            }
        },
    },
    Uncertain {
        key: "supply.compliance_v",
        source: "est",
        scale: |s, f| {
            if let Some(v) = s.supply.as_mut().and_then(|p| p.compliance_v.as_mut()) {
                *v *= f;
            }
        },
    },
    Uncertain {
        key: "environment.ambient_c",
        source: "est (room, °C)",
        scale: |s, f| s.environment.ambient_c *= f,
    },
];

/// The predicted figures the sensitivity is measured on (keys as in `paper --json`).
pub const FIGURES: &[&str] = &[
    "speed_measured_mm_s",
    "speed_below_eq6",
    "speed_long_wave_mm_s",
    "energy_per_pulse_j",
    "recovery_s",
];

/// How the figures are measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// Cycles of each gait and the settling cycles left out.
    pub cycles: (u16, u16),
    /// The noise seed.
    pub seed: u64,
    /// Whether to run the long wave (twice the cost).
    pub long_wave: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            cycles: (8, 2),
            seed: 1,
            long_wave: true,
        }
    }
}

/// The figures of one scene variant, keyed like [`FIGURES`] (a figure that could not be
/// measured, e.g. no recovery within the record, is absent).
pub type Figures = BTreeMap<&'static str, f64>;

/// One figure's spread over one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// The figure with the parameter at −20 %.
    pub low: Option<f64>,
    /// At +20 %.
    pub high: Option<f64>,
    /// `d ln figure / d ln parameter` from the two ends (central difference in logs), when
    /// both ends and the figure are positive.
    pub elasticity: Option<f64>,
}

/// The result: the nominal figures and, per figure and parameter, the band.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensitivity {
    /// The figures at the nominal scene.
    pub nominal: Figures,
    /// figure → parameter key → band.
    pub bands: BTreeMap<&'static str, BTreeMap<&'static str, Band>>,
    /// Interlock trips of the gaits, per parameter end (`key`, `-20%`/`+20%`), where any.
    pub trips: Vec<(&'static str, &'static str, usize)>,
}

/// A violation of the no-knife-edge condition.
#[derive(Debug, Clone, PartialEq)]
pub struct KnifeEdge {
    /// The parameter.
    pub key: &'static str,
    /// The short-wave speed at −20 % and +20 % (mm/s).
    pub speeds: (Option<f64>, Option<f64>),
    /// The nominal short-wave speed (mm/s).
    pub nominal: f64,
}

impl Sensitivity {
    /// Every parameter whose ±20 % stops the worm (speed ≤ 2 % of nominal) or moves its
    /// short-wave speed by more than a factor of 2 either way.
    pub fn knife_edges(&self) -> Vec<KnifeEdge> {
        let Some(&nominal) = self.nominal.get("speed_measured_mm_s") else {
            return Vec::new();
        };
        let Some(bands) = self.bands.get("speed_measured_mm_s") else {
            return Vec::new();
        };
        let bad = |v: Option<f64>| match v {
            Some(v) => !(v > 0.02 * nominal && v >= 0.5 * nominal && v <= 2.0 * nominal),
            None => true,
        };
        bands
            .iter()
            .filter(|(_, b)| bad(b.low) || bad(b.high))
            .map(|(&key, b)| KnifeEdge {
                key,
                speeds: (b.low, b.high),
                nominal,
            })
            .collect()
    }
}

fn gait_figures(m: &GaitMeasurement, into: &mut Figures) {
    into.insert("speed_measured_mm_s", m.speed_m_s * 1e3);
    if m.eq6_m_s > 0.0 {
        into.insert("speed_below_eq6", 1.0 - m.speed_m_s / m.eq6_m_s);
    }
    into.insert("energy_per_pulse_j", m.energy_per_pulse_j);
}

/// The predicted figures of a (paper, segment-bench) scene pair, and the interlock trips of
/// its gaits.
///
/// # Errors
/// A scene that cannot be built into a board; a failed or refused run.
pub fn figures(
    connect: &dyn Connect,
    paper: &Scene,
    bench: &Scene,
    options: &Options,
) -> Result<(Figures, usize), MeasureError> {
    let (cycles, settle) = options.cycles;
    let mut out = Figures::new();
    let short = measure_gait(connect, paper, paper_gait(1, cycles), settle, options.seed)?;
    gait_figures(&short, &mut out);
    let mut trips = short.trips.len();
    if options.long_wave {
        let long = measure_gait(connect, paper, paper_gait(2, cycles), settle, options.seed)?;
        out.insert("speed_long_wave_mm_s", long.speed_m_s * 1e3);
        trips += long.trips.len();
    }
    let pulse = measure_pulse(
        connect,
        bench,
        crate::fitting::RECOVERY_PULSE_MS,
        Duty::FULL,
        Duration::from_secs(8),
        options.seed,
    )?;
    if let Some(r) = pulse.recovery_s {
        out.insert("recovery_s", r);
    }
    Ok((out, trips))
}

/// Moves each of `params` ±[`STEP`] on its own (on both scenes) and measures the figures.
///
/// # Errors
/// As [`figures`]; a variant that cannot be built is an error naming the parameter.
pub fn sensitivity(
    connect: &dyn Connect,
    paper: &Scene,
    bench: &Scene,
    params: &[Uncertain],
    options: &Options,
) -> Result<Sensitivity, MeasureError> {
    let (nominal, _) = figures(connect, paper, bench, options)?;
    let mut bands: BTreeMap<&'static str, BTreeMap<&'static str, Band>> = BTreeMap::new();
    let mut trips = Vec::new();
    for p in params {
        let mut ends = [Figures::new(), Figures::new()];
        for (end, (factor, label)) in ends
            .iter_mut()
            .zip([(1.0 - STEP, "-20%"), (1.0 + STEP, "+20%")])
        {
            let (mut a, mut b) = (paper.clone(), bench.clone());
            (p.scale)(&mut a, factor);
            (p.scale)(&mut b, factor);
            let (f, t) = figures(connect, &a, &b, options)?;
            if t > 0 {
                trips.push((p.key, label, t));
            }
            *end = f;
        }
        for &fig in FIGURES {
            let (low, high) = (ends[0].get(fig).copied(), ends[1].get(fig).copied());
            let elasticity = match (low, high, nominal.get(fig)) {
                (Some(l), Some(h), Some(&n)) if l > 0.0 && h > 0.0 && n > 0.0 => {
                    Some((h.ln() - l.ln()) / ((1.0 + STEP).ln() - (1.0 - STEP).ln()))
                }
                _ => None,
            };
            bands.entry(fig).or_default().insert(
                p.key,
                Band {
                    low,
                    high,
                    elasticity,
                },
            );
        }
    }
    Ok(Sensitivity {
        nominal,
        bands,
        trips,
    })
}
