//! Error against run time (work-precision) of the coil integrators, and the reference it is
//! measured against.
//!
//! # What is measured
//!
//! * **Drive**: the short-wave gait's switching instants ([`Drive::gait`]: 200 ms full-duty
//!   pulses, one slot per segment, 2.5 s period), on the nanosecond grid of
//!   [`GaitSchedule`] (exact instants, no clock built by addition).
//! * **Coil runs** ([`run_coils`]): every coil's ODE (wire temperature, with rate kinetics its
//!   martensite fraction; the mesh lag and the energy along) integrated on its own, from
//!   switch to switch, by one method at one setting — the error-controlled default at a
//!   tolerance, a fixed-step method at a step. Every committed step end is an **output
//!   point** of the run, and the final state is landed exactly on the end of the drive.
//! * **Reference** ([`Reference`]): a far tighter run of the default (`rtol` 1e-13, step cap
//!   [`REFERENCE_CAP_S`], a value no tested fixed step uses, so no tested run shares its step
//!   grid), read at any instant by the cubic Hermite interpolant of its own step ends (value
//!   and derivative), whose own error at that step cap is below 1e-12 of the scales. It is
//!   cross-checked by a second, independent method (the bench runs diffsol's ESDIRK34 at a
//!   tight tolerance; [`compare`] gives their disagreement).
//! * **Error norm** ([`compare`]): per variable kind — wire temperature, martensite fraction,
//!   mesh temperature, electrical energy (final state only) — the largest absolute
//!   difference over the run's output points and coils, divided by **the variable's own
//!   scale**: the largest excursion of the reference from its initial value over the drive
//!   (≈ 125 K for the paper wire, 1 for ξ, …; floors 1 mK, 1e-9, 1 mK, 1 µJ). The headline
//!   error is the largest over kinds; the RMS over output points and the final-state error
//!   are reported too. The runs are compared where they computed something, never between
//!   their points, so no interpolation of the tested run enters.
//! * **Work**: wall time of the integration alone (world set-up excluded, one thread, minimum
//!   over repeats), accepted steps, rejected steps, derivative and Jacobian evaluations.
//!
//! A run that fails (non-finite state, failed step control) is a row with its error message,
//! not an omission.
//!
//! ```
//! use meshworm_sim::numerics::accuracy::{Drive, Reference, compare, run_coils};
//! use meshworm_sim::scene::Scene;
//! let scene = Scene::builtin("thermal-only").unwrap();
//! let drive = Drive::gait(&scene, 1.0);
//! let reference = Reference::build(&scene, &drive).unwrap();
//! let run = run_coils(&scene, &drive, &reference.settings_at(&scene, 1e-6), &|| false).unwrap();
//! let e = compare(&run.trajectory, &reference);
//! assert!(e.worst() < 1e-9); // the linear thermal part is exact
//! ```

mod coil_runs;
mod world_runs;

pub use coil_runs::{CoilRun, Trajectory, run_coils};
pub use world_runs::{WorldRun, WorldSample, compare_worlds, run_world};

use serde::Serialize;

use crate::physics::coil::{CoilSettings, Knot};
use crate::physics::schedule::GaitSchedule;
use crate::physics::{PhysicsError, World};
use crate::scene::Scene;

/// The reference run's step cap (s): below every tested step's accuracy need, and a value
/// no step sweep uses.
pub const REFERENCE_CAP_S: f64 = 7.3e-5;

/// The reference run's relative tolerance.
pub const REFERENCE_RTOL: f64 = 1e-13;

/// One switching instant of the drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Switch {
    /// When (s).
    pub t: f64,
    /// Which coil.
    pub coil: usize,
    /// Its duty from then on.
    pub duty: f64,
}

/// A deterministic drive: the duties of every coil, switched at exact instants.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Drive {
    /// Coils.
    pub coils: usize,
    /// Length (s).
    pub duration_s: f64,
    /// The duties at t = 0.
    pub initial: Vec<f64>,
    /// Every switch, sorted by time.
    pub switches: Vec<Switch>,
}

impl Drive {
    /// The short-wave gait (2.5 s period, 200 ms full-duty pulses) on `scene`'s segments for
    /// `duration_s`.
    pub fn gait(scene: &Scene, duration_s: f64) -> Drive {
        Drive::from_schedule(
            &GaitSchedule::short_wave(scene.segments(), 2.5, 0.2),
            duration_s,
        )
    }

    /// Any test schedule's switches over `duration_s`.
    pub fn from_schedule(schedule: &GaitSchedule, duration_s: f64) -> Drive {
        let n = schedule.segments;
        let mut before = vec![0.0; n];
        schedule.gates_at(0.0, &mut before);
        let initial = before.clone();
        let mut now = vec![0.0; n];
        let mut switches = Vec::new();
        for t in schedule.switches(duration_s) {
            schedule.gates_at(t, &mut now);
            for (coil, (&a, &b)) in before.iter().zip(&now).enumerate() {
                if a != b {
                    switches.push(Switch { t, coil, duty: b });
                }
            }
            before.copy_from_slice(&now);
        }
        Drive {
            coils: n,
            duration_s,
            initial,
            switches,
        }
    }

    /// The duties of every coil just after `t` (or at 0).
    pub fn duties_at(&self, t: f64) -> Vec<f64> {
        let mut d = self.initial.clone();
        for s in self.switches.iter().take_while(|s| s.t <= t) {
            if let Some(slot) = d.get_mut(s.coil) {
                *slot = s.duty;
            }
        }
        d
    }

    /// The distinct switching instants, sorted.
    pub fn instants(&self) -> Vec<f64> {
        let mut t: Vec<f64> = self.switches.iter().map(|s| s.t).collect();
        t.dedup();
        t
    }
}

/// The variable kinds of the error norm.
pub const KINDS: [&str; 4] = ["temperature", "fraction", "mesh_temperature", "energy"];

/// Floors of the scales (K, fraction, K, J).
const SCALE_FLOORS: [f64; 4] = [1e-3, 1e-9, 1e-3, 1e-6];

/// The reference: a tight run of the default method, read anywhere by Hermite interpolation.
#[derive(Debug, Clone)]
pub struct Reference {
    /// The run.
    pub run: CoilRun,
    /// The scales of the variable kinds ([`KINDS`]).
    pub scales: [f64; 4],
}

impl Reference {
    /// Runs the reference on `scene` under `drive`.
    ///
    /// # Errors
    /// The reference run failed (an error of the model, reported with its time and coil).
    pub fn build(scene: &Scene, drive: &Drive) -> Result<Reference, PhysicsError> {
        Self::build_with(scene, drive, REFERENCE_CAP_S, REFERENCE_RTOL)
    }

    /// [`Reference::build`] with another step cap and relative tolerance (to check the
    /// reference against itself).
    ///
    /// # Errors
    /// As [`Reference::build`].
    pub fn build_with(
        scene: &Scene,
        drive: &Drive,
        cap_s: f64,
        rtol: f64,
    ) -> Result<Reference, PhysicsError> {
        let mut settings = Self::default_settings(scene)?;
        settings.method = crate::numerics::Method::Exprb43;
        settings.rtol = rtol;
        settings.atol_k = 1e-10;
        settings.atol_fraction = 1e-14;
        settings.max_step_s = cap_s;
        let run = run_coils(scene, drive, &settings, &|| false)?;
        let scales = scales_of(&run.trajectory);
        Ok(Reference { run, scales })
    }

    /// The integration settings `scene` configures.
    ///
    /// # Errors
    /// The scene has no thermal model.
    pub fn default_settings(scene: &Scene) -> Result<CoilSettings, PhysicsError> {
        Ok(World::new(scene, 0)?.settings())
    }

    /// `scene`'s settings with the default method at relative tolerance `rtol` (the absolute
    /// tolerances scaled with it from the scene's).
    pub fn settings_at(&self, scene: &Scene, rtol: f64) -> CoilSettings {
        let mut s = self.run.settings;
        let base = scene.numerics.rtol;
        s.method = crate::numerics::Method::Exprb43;
        s.rtol = rtol;
        s.atol_k = scene.numerics.atol.temperature_k * rtol / base;
        s.atol_fraction = scene.numerics.atol.fraction * rtol / base;
        s.max_step_s = scene.numerics.max_step_s;
        s
    }

    /// The reference's sample of coil `coil` at `t` (Hermite between its step ends).
    pub fn at(&self, coil: usize, t: f64) -> Option<Knot> {
        let k = self.run.trajectory.coils.get(coil)?;
        let i = k.partition_point(|s| s.t < t);
        let b = k.get(i)?;
        if b.t == t || i == 0 {
            return Some(*b);
        }
        let a = k.get(i - 1)?;
        let mut out = interpolate(a, b, t);
        if let Some(d) = b.dense
            && d.t0 <= t
            && d.h > 0.0
        {
            // the step's own continuous extension (follows stiff transients)
            let y = d.at(t);
            out.temperature_c = y[0];
            out.mesh_c = y[1];
            if d.n == 3 {
                out.xi = y[2];
            }
        }
        Some(out)
    }
}

fn interpolate(a: &Knot, b: &Knot, t: f64) -> Knot {
    let h = b.t - a.t;
    if h <= 0.0 {
        return *b;
    }
    let s = (t - a.t) / h;
    let s2 = s * s;
    let s3 = s2 * s;
    let (h00, h10, h01, h11) = (
        2.0 * s3 - 3.0 * s2 + 1.0,
        s3 - 2.0 * s2 + s,
        -2.0 * s3 + 3.0 * s2,
        s3 - s2,
    );
    let herm =
        |y0: f64, d0: f64, y1: f64, d1: f64| h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1;
    Knot {
        t,
        xi: herm(a.xi, a.rate, b.xi, b.rate),
        rate: a.rate + s * (b.rate - a.rate),
        temperature_c: herm(
            a.temperature_c,
            a.temperature_rate,
            b.temperature_c,
            b.temperature_rate,
        ),
        temperature_rate: a.temperature_rate + s * (b.temperature_rate - a.temperature_rate),
        // the mesh node (τ of seconds) is smooth: Hermite; the energy: linear
        mesh_c: herm(a.mesh_c, a.mesh_rate, b.mesh_c, b.mesh_rate),
        mesh_rate: a.mesh_rate + s * (b.mesh_rate - a.mesh_rate),
        energy_j: a.energy_j + s * (b.energy_j - a.energy_j),
        dense: None,
    }
}

fn scales_of(t: &Trajectory) -> [f64; 4] {
    let mut out = SCALE_FLOORS;
    for coil in &t.coils {
        let Some(first) = coil.first() else {
            continue;
        };
        for k in coil {
            let d = [
                (k.temperature_c - first.temperature_c).abs(),
                (k.xi - first.xi).abs(),
                (k.mesh_c - first.mesh_c).abs(),
                (k.energy_j - first.energy_j).abs(),
            ];
            for (o, v) in out.iter_mut().zip(d) {
                *o = o.max(v);
            }
        }
    }
    out
}

/// The errors of one run against the reference (each divided by its kind's scale).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Errors {
    /// Largest error over the run's output points, per kind ([`KINDS`]; energy: final only).
    pub max: [f64; 4],
    /// RMS over the output points, per kind.
    pub rms: [f64; 4],
    /// At the final state, per kind.
    pub final_state: [f64; 4],
    /// Output points compared.
    pub points: usize,
}

impl Errors {
    /// The headline error: the largest over kinds and points.
    pub fn worst(&self) -> f64 {
        self.max.iter().chain(&self.final_state).fold(0.0, |a, &b| {
            if b.is_nan() { f64::INFINITY } else { a.max(b) }
        })
    }

    /// All errors infinite (a failed run).
    pub const FAILED: Errors = Errors {
        max: [f64::INFINITY; 4],
        rms: [f64::INFINITY; 4],
        final_state: [f64::INFINITY; 4],
        points: 0,
    };
}

/// Compares a run with the reference at the run's own output points (see the module docs).
pub fn compare(run: &Trajectory, reference: &Reference) -> Errors {
    let sc = reference.scales;
    let mut max = [0.0_f64; 4];
    let mut sum = [0.0_f64; 4];
    let mut points = 0usize;
    let mut fin = [0.0_f64; 4];
    for (c, samples) in run.coils.iter().enumerate() {
        for (idx, k) in samples.iter().enumerate() {
            let Some(r) = reference.at(c, k.t) else {
                continue;
            };
            let e = [
                (k.temperature_c - r.temperature_c).abs() / sc[0],
                (k.xi - r.xi).abs() / sc[1],
                (k.mesh_c - r.mesh_c).abs() / sc[2],
                (k.energy_j - r.energy_j).abs() / sc[3],
            ];
            points += 1;
            for i in 0..3 {
                let v = if e[i].is_nan() { f64::INFINITY } else { e[i] };
                max[i] = max[i].max(v);
                sum[i] += v * v;
            }
            if idx + 1 == samples.len() {
                for i in 0..4 {
                    let v = if e[i].is_nan() { f64::INFINITY } else { e[i] };
                    fin[i] = fin[i].max(v);
                }
            }
        }
    }
    max[3] = fin[3];
    let n = points.max(1) as f64;
    let mut rms = [0.0; 4];
    for i in 0..3 {
        rms[i] = (sum[i] / n).sqrt();
    }
    rms[3] = fin[3];
    Errors {
        max,
        rms,
        final_state: fin,
        points,
    }
}
