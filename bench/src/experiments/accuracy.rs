//! The work-precision experiment: every scene's coil ODEs solved by the default (tolerance
//! sweep), the fixed-step methods (step sweeps) and diffsol's stiff solvers (tolerance sweeps),
//! each against one reference, plus the scene's production configuration (the whole robot
//! through `World`, driven as the board drives it).
//!
//! The reference, the error norm and the output points are the sim's
//! ([`meshworm_sim::numerics::accuracy`]): a tight run of the default with its own step grid,
//! read at every tested run's own output points through the step's continuous extension;
//! errors per variable divided by that variable's own scale. Here the reference is
//! cross-checked by a second, independent method: diffsol's ESDIRK34 at a tight tolerance.

use anyhow::{Context as _, Result};
use meshworm_sim::numerics::Method;
use meshworm_sim::numerics::accuracy::{
    CoilRun, Drive, Errors, Reference, compare, compare_worlds, run_coils, run_world,
};
use meshworm_sim::physics::World;
use meshworm_sim::scene::Scene;
use serde::Serialize;

use super::peer::{PeerMethod, run_peer};

/// What to run.
#[derive(Debug, Clone)]
pub struct AccuracySpec {
    /// Scenes (already loaded and named).
    pub scenes: Vec<Scene>,
    /// Simulated span (s) of the gait drive.
    pub duration_s: f64,
    /// Timing repeats (minimum taken).
    pub repeats: u32,
    /// Relative tolerances of the default.
    pub tolerances: Vec<f64>,
    /// Steps of the fixed-step methods (s).
    pub steps_s: Vec<f64>,
    /// Fixed-step methods.
    pub fixed: Vec<Method>,
    /// Peer methods and their tolerances.
    pub peers: Vec<PeerMethod>,
    /// Peer tolerances.
    pub peer_tolerances: Vec<f64>,
    /// Largest number of fixed steps a run may take (more: the row says it was not run).
    pub max_fixed_steps: f64,
    /// Whether to run each scene's production configuration through `World`.
    pub production: bool,
}

impl AccuracySpec {
    /// The report's sweeps on `scenes`.
    pub fn full(scenes: Vec<Scene>, duration_s: f64, repeats: u32) -> AccuracySpec {
        AccuracySpec {
            scenes,
            duration_s,
            repeats,
            tolerances: vec![1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10],
            steps_s: vec![1e-2, 1e-3, 1e-4, 3e-5, 1e-5, 3e-6],
            fixed: vec![Method::ExpEuler, Method::Rk4],
            peers: PeerMethod::ALL.to_vec(),
            peer_tolerances: vec![1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8],
            max_fixed_steps: 3e7,
            production: true,
        }
    }
}

/// How a row was configured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Setting {
    /// An error-controlled run at this relative tolerance.
    Tolerance(f64),
    /// A fixed step (s).
    Step(f64),
    /// The scene's own configuration, through `World`.
    Production,
}

/// One run of the report.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Scene.
    pub scene: String,
    /// Method.
    pub method: String,
    /// Its setting.
    pub setting: Setting,
    /// The point's label in tables and plots ("rtol 1e-6", "h 10 µs", "production").
    pub label: String,
    /// Why the run failed or was not run (its errors are then infinite).
    pub failure: Option<String>,
    /// Headline error: the largest over kinds, output points and the final state.
    pub error: f64,
    /// Largest error per kind over the output points (`temperature`, `fraction`,
    /// `mesh_temperature`, `energy`; production rows: temperature, fraction, length, position).
    pub max_by_kind: [f64; 4],
    /// Final-state error per kind.
    pub final_by_kind: [f64; 4],
    /// Output points compared.
    pub points: usize,
    /// Wall time (s, minimum over repeats).
    pub wall_s: f64,
    /// Accepted steps (summed over coils).
    pub steps: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Derivative evaluations.
    pub evaluations: u64,
    /// Jacobian evaluations (diffsol: Jacobian-vector products).
    pub jacobians: u64,
    /// Mechanics solves (production rows).
    pub mechanics_solves: u64,
}

impl Row {
    fn failed(scene: &Scene, method: &str, setting: Setting, label: String, why: String) -> Row {
        Row {
            scene: scene.name.clone(),
            method: method.into(),
            setting,
            label,
            failure: Some(why),
            error: f64::INFINITY,
            max_by_kind: [f64::INFINITY; 4],
            final_by_kind: [f64::INFINITY; 4],
            points: 0,
            wall_s: f64::NAN,
            steps: 0,
            rejected: 0,
            evaluations: 0,
            jacobians: 0,
            mechanics_solves: 0,
        }
    }

    fn of(
        scene: &Scene,
        method: &str,
        setting: Setting,
        label: String,
        e: &Errors,
        wall_s: f64,
    ) -> Row {
        Row {
            scene: scene.name.clone(),
            method: method.into(),
            setting,
            label,
            failure: None,
            error: e.worst(),
            max_by_kind: e.max,
            final_by_kind: e.final_state,
            points: e.points,
            wall_s,
            steps: 0,
            rejected: 0,
            evaluations: 0,
            jacobians: 0,
            mechanics_solves: 0,
        }
    }
}

/// The report of one scene.
#[derive(Debug, Clone, Serialize)]
pub struct SceneReport {
    /// Scene.
    pub scene: String,
    /// Segments (coils).
    pub segments: usize,
    /// Rate constant of the phase kinetics (1/s), if rate-based.
    pub rate_per_s: Option<f64>,
    /// The scene's own relative tolerance.
    pub default_rtol: f64,
    /// The default's error at that tolerance (coil runs).
    pub default_error: f64,
    /// Whether it is within 10× its tolerance.
    pub default_within_10x: bool,
    /// Reference: steps, wall time, step cap, tolerance.
    pub reference_steps: u64,
    /// Reference wall time (s).
    pub reference_wall_s: f64,
    /// The variables' scales (K, 1, K, J).
    pub scales: [f64; 4],
    /// The cross-check: the second method and its error against the reference.
    pub cross_check: Option<(String, f64)>,
    /// Every run.
    pub rows: Vec<Row>,
}

fn sci(v: f64) -> String {
    format!("{v:.0e}").replace("e-", "e-")
}

fn step_label(h: f64) -> String {
    if h >= 1e-3 {
        format!("h {} ms", h * 1e3)
    } else {
        format!("h {} µs", (h * 1e6 * 1e3).round() / 1e3)
    }
}

/// Runs the coil-level default at `settings`, `repeats` times (minimum wall time).
fn timed(
    scene: &Scene,
    drive: &Drive,
    settings: &meshworm_sim::physics::coil::CoilSettings,
    repeats: u32,
    cancel: &dyn Fn() -> bool,
) -> Result<CoilRun> {
    let mut best: Option<CoilRun> = None;
    for _ in 0..repeats.max(1) {
        let run = run_coils(scene, drive, settings, cancel)?;
        if best.as_ref().is_none_or(|b| run.wall_s < b.wall_s) {
            best = Some(run);
        }
    }
    best.context("no run")
}

/// Runs the experiment; `progress` is told each finished run.
///
/// # Errors
/// A scene has no thermal model or its reference failed, or `cancel` returned true.
pub fn run(
    spec: &AccuracySpec,
    cancel: &dyn Fn() -> bool,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<SceneReport>> {
    let mut out = Vec::new();
    for scene in &spec.scenes {
        let drive = Drive::gait(scene, spec.duration_s);
        let reference = Reference::build(scene, &drive)
            .with_context(|| format!("the reference run on `{}` failed", scene.name))?;
        let mut rows = Vec::new();
        // default: tolerance sweep
        let mut default_error = f64::INFINITY;
        let scene_rtol = scene.numerics.rtol;
        let mut tolerances = spec.tolerances.clone();
        if !tolerances
            .iter()
            .any(|t| (t / scene_rtol - 1.0).abs() < 1e-9)
        {
            tolerances.push(scene_rtol);
            tolerances.sort_by(|a, b| b.total_cmp(a));
        }
        for &tol in &tolerances {
            if cancel() {
                anyhow::bail!("interrupted");
            }
            let label = format!("rtol {}", sci(tol));
            let settings = reference.settings_at(scene, tol);
            let row = match timed(scene, &drive, &settings, spec.repeats, cancel) {
                Ok(r) => {
                    let e = compare(&r.trajectory, &reference);
                    let mut row = Row::of(
                        scene,
                        Method::Exprb43.name(),
                        Setting::Tolerance(tol),
                        label,
                        &e,
                        r.wall_s,
                    );
                    row.steps = r.counters.steps;
                    row.rejected = r.counters.rejected_steps;
                    row.evaluations = r.counters.derivative_evaluations;
                    row.jacobians = r.counters.jacobian_evaluations;
                    if (tol / scene_rtol - 1.0).abs() < 1e-9 {
                        default_error = row.error;
                    }
                    row
                }
                Err(e) if cancel() => return Err(e),
                Err(e) => Row::failed(
                    scene,
                    Method::Exprb43.name(),
                    Setting::Tolerance(tol),
                    label,
                    format!("{e:#}"),
                ),
            };
            progress(&format!("{} {} {}", scene.name, row.method, row.label));
            rows.push(row);
        }
        // fixed-step methods: step sweeps
        for &m in &spec.fixed {
            for &h in &spec.steps_s {
                if cancel() {
                    anyhow::bail!("interrupted");
                }
                let label = step_label(h);
                let count = spec.duration_s / h * drive.coils as f64;
                if count > spec.max_fixed_steps {
                    rows.push(Row::failed(
                        scene,
                        m.name(),
                        Setting::Step(h),
                        label,
                        format!(
                            "not run: {count:.1e} steps exceed the budget of {:.0e}",
                            spec.max_fixed_steps
                        ),
                    ));
                    continue;
                }
                let mut settings = reference.settings_at(scene, scene_rtol);
                settings.method = m;
                settings.max_step_s = h;
                settings.max_temperature_step_k = None;
                let row = match timed(scene, &drive, &settings, spec.repeats, cancel) {
                    Ok(r) => {
                        let e = compare(&r.trajectory, &reference);
                        let mut row =
                            Row::of(scene, m.name(), Setting::Step(h), label, &e, r.wall_s);
                        row.steps = r.counters.steps;
                        row.evaluations = r.counters.derivative_evaluations;
                        row.jacobians = r.counters.jacobian_evaluations;
                        if !row.error.is_finite() || row.error > 1e3 {
                            row.failure = Some("unstable: the state left every bound".into());
                        }
                        row
                    }
                    Err(e) if cancel() => return Err(e),
                    Err(e) => {
                        Row::failed(scene, m.name(), Setting::Step(h), label, format!("{e:#}"))
                    }
                };
                progress(&format!("{} {} {}", scene.name, row.method, row.label));
                rows.push(row);
            }
        }
        // the peer
        let mut cross_check = None;
        for &pm in &spec.peers {
            for &tol in &spec.peer_tolerances {
                if cancel() {
                    anyhow::bail!("interrupted");
                }
                let label = format!("rtol {}", sci(tol));
                let mut best: Option<super::peer::PeerRun> = None;
                let mut failure = None;
                for _ in 0..spec.repeats.max(1) {
                    match run_peer(scene, &drive, pm, tol, cancel) {
                        Ok(r) => {
                            if best.as_ref().is_none_or(|b| r.wall_s < b.wall_s) {
                                best = Some(r);
                            }
                        }
                        Err(e) => {
                            if cancel() {
                                return Err(e);
                            }
                            failure = Some(format!("{e:#}"));
                            break;
                        }
                    }
                }
                let row = match (best, failure) {
                    (Some(r), None) => {
                        let e = compare(&r.trajectory, &reference);
                        let mut row = Row::of(
                            scene,
                            pm.name(),
                            Setting::Tolerance(tol),
                            label,
                            &e,
                            r.wall_s,
                        );
                        row.steps = r.steps;
                        row.evaluations = r.evaluations;
                        row.jacobians = r.jacobian_products;
                        row
                    }
                    (_, why) => Row::failed(
                        scene,
                        pm.name(),
                        Setting::Tolerance(tol),
                        label,
                        why.unwrap_or_else(|| "no run".into()),
                    ),
                };
                progress(&format!("{} {} {}", scene.name, row.method, row.label));
                rows.push(row);
            }
        }
        // the cross-check of the reference: ESDIRK34 at a tight tolerance
        if !spec.peers.is_empty() {
            match run_peer(scene, &drive, PeerMethod::Esdirk34, 1e-10, cancel) {
                Ok(r) => {
                    let e = compare(&r.trajectory, &reference);
                    cross_check = Some((
                        format!("{} at rtol 1e-10", PeerMethod::Esdirk34.name()),
                        e.worst(),
                    ));
                }
                Err(e) if cancel() => return Err(e),
                Err(e) => {
                    cross_check = Some((
                        format!("{} failed: {e:#}", PeerMethod::Esdirk34.name()),
                        f64::INFINITY,
                    ))
                }
            }
        }
        // production: the whole robot through World, as the board calls it (switches and
        // every 10 ms), against the same configuration at a tight tolerance
        if spec.production && !cancel() {
            rows.push(production_row(scene, &drive, spec.repeats, cancel)?);
            progress(&format!("{} production", scene.name));
        }
        out.push(SceneReport {
            scene: scene.name.clone(),
            segments: scene.segments(),
            rate_per_s: scene
                .phase
                .as_ref()
                .filter(|p| p.kinetics == meshworm_sim::scene::PhaseKinetics::Rate)
                .map(|p| p.rate_per_s),
            default_rtol: scene_rtol,
            default_error,
            default_within_10x: default_error <= 10.0 * scene_rtol,
            reference_steps: reference.run.counters.steps,
            reference_wall_s: reference.run.wall_s,
            scales: reference.scales,
            cross_check,
            rows,
        });
    }
    Ok(out)
}

/// The scene's production configuration against a tight run of the same model (rtol 1e-10,
/// mechanics tolerance 100× finer), both driven at the switches and every 10 ms.
fn production_row(
    scene: &Scene,
    drive: &Drive,
    repeats: u32,
    cancel: &dyn Fn() -> bool,
) -> Result<Row> {
    let label = format!(
        "production (rtol {}, cap {} s, fraction tolerance {})",
        sci(scene.numerics.rtol),
        scene.numerics.max_step_s,
        scene.numerics.fraction_tolerance
    );
    let mut tight = World::new(scene, 0)?;
    tight.set_tolerance(1e-10, 1e-8, 1e-11);
    tight.set_fraction_tolerance(scene.numerics.fraction_tolerance / 100.0);
    let reference = match run_world(tight, drive, Some(0.01), cancel) {
        Ok(r) => r,
        Err(e) => {
            return Ok(Row::failed(
                scene,
                "exprb43",
                Setting::Production,
                label,
                format!("reference: {e}"),
            ));
        }
    };
    let mut best = None;
    for _ in 0..repeats.max(1) {
        let w = World::new(scene, 0)?;
        match run_world(w, drive, Some(0.01), cancel) {
            Ok(r) => {
                if best
                    .as_ref()
                    .is_none_or(|b: &meshworm_sim::numerics::accuracy::WorldRun| {
                        r.wall_s < b.wall_s
                    })
                {
                    best = Some(r);
                }
            }
            Err(e) => {
                return Ok(Row::failed(
                    scene,
                    "exprb43",
                    Setting::Production,
                    label,
                    e.to_string(),
                ));
            }
        }
    }
    let Some(run) = best else {
        return Ok(Row::failed(
            scene,
            "exprb43",
            Setting::Production,
            label,
            "no run".into(),
        ));
    };
    let (max, fin) = compare_worlds(&run, &reference);
    let worst = max.iter().chain(&fin).fold(0.0_f64, |a, &b| a.max(b));
    Ok(Row {
        scene: scene.name.clone(),
        method: "exprb43".into(),
        setting: Setting::Production,
        label,
        failure: None,
        error: worst,
        max_by_kind: max,
        final_by_kind: fin,
        points: run.samples.len(),
        wall_s: run.wall_s,
        steps: run.counters.steps,
        rejected: run.counters.rejected_steps,
        evaluations: run.counters.derivative_evaluations,
        jacobians: run.counters.jacobian_evaluations,
        mechanics_solves: run.counters.mechanics_solves,
    })
}

/// The scenes of the report: paper, stiff, rate kinetics at 1e6 and 1e7 (stiff with its rate
/// constant raised), worm-100, the thin wire.
///
/// # Errors
/// A built-in scene is missing.
pub fn report_scenes() -> Result<Vec<Scene>> {
    let mut scenes = vec![Scene::builtin("paper")?, Scene::builtin("stiff")?];
    for k in [1e6, 1e7] {
        let mut s = Scene::builtin("stiff")?;
        if let Some(p) = s.phase.as_mut() {
            p.rate_per_s = k;
        }
        s.name = format!("stiff-k{k:.0e}");
        scenes.push(s);
    }
    scenes.push(Scene::builtin("worm-100")?);
    scenes.push(Scene::builtin("thin-wire")?);
    Ok(scenes)
}

/// Run time at `target` error on the log-log curve of `(error, time)` points (interpolated
/// between the two that bracket it); `None` if no two points bracket it.
pub fn time_at(points: &[(f64, f64)], target: f64) -> Option<f64> {
    let mut pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(e, t)| e.is_finite() && *e > 0.0 && t.is_finite() && *t > 0.0)
        .map(|(e, t)| (e.ln(), t.ln()))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let x = target.ln();
    // the cheapest run that reaches the target bounds the answer from above
    let mut best: Option<f64> = None;
    for w in pts.windows(2) {
        if let [a, b] = w
            && a.0 <= x
            && x <= b.0
        {
            let y = if (b.0 - a.0).abs() < 1e-12 {
                a.1.min(b.1)
            } else {
                a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
            };
            best = Some(best.map_or(y, |v: f64| v.min(y)));
        }
    }
    best.map(f64::exp)
}
