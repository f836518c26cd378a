//! `accuracy`: the work-precision report of the emulator's integrators
//! ([`crate::experiments::accuracy`]): each scene's coil ODEs by the default (a tolerance
//! sweep), the fixed-step methods (step sweeps) and diffsol's stiff solvers (tolerance
//! sweeps), each point labelled, against one reference cross-checked by a second method; and
//! each scene's production configuration through the world. Failed runs are rows with their
//! reason. The CPU and the machine's load (start and end) head the output.

use anyhow::{Result, bail};
use meshworm_sim::numerics::Method;
use serde_json::json;

use super::Context;
use crate::cli::AccuracyArgs;
use crate::experiments::accuracy::{AccuracySpec, SceneReport, report_scenes, run as run_report};
use crate::experiments::peer::PeerMethod;
use crate::output::table::Align;
use crate::output::{Csv, Table};
use crate::perf::machine;
use crate::target::load_scene;

fn sci(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2e}")
    } else {
        "—".to_string()
    }
}

/// Runs `accuracy`.
pub fn run(ctx: &Context, args: &AccuracyArgs) -> Result<()> {
    if ctx.global.port.is_some() {
        bail!("`accuracy` measures the emulator's integrators; it takes no --port");
    }
    let names: Vec<String> = match ctx.global.sim.as_deref() {
        Some(s) if !s.is_empty() => vec![s.to_string()],
        _ => args.scenes.clone(),
    };
    if names.is_empty() {
        bail!("--scenes needs at least one scene");
    }
    let known = report_scenes()?;
    let mut scenes = Vec::new();
    for name in &names {
        let (scene, origin, overrides) = match known.iter().find(|s| &s.name == name) {
            Some(s) if s.name.starts_with("stiff-k") => (
                s.clone(),
                crate::output::provenance::SceneOrigin::Builtin("stiff".into()),
                vec![format!(
                    "phase.rate_per_s = {:e}",
                    s.phase.as_ref().map_or(0.0, |p| p.rate_per_s)
                )],
            ),
            _ => {
                let loaded = load_scene(Some(name), "paper")?;
                (loaded.scene, loaded.origin, loaded.overrides)
            }
        };
        crate::output::provenance::record_target(crate::output::provenance::scene_record(
            &scene,
            &origin,
            &overrides,
            ctx.global.seed,
        ));
        scenes.push(scene);
    }
    let mut spec = AccuracySpec::full(scenes, args.duration_s, args.repeats);
    spec.tolerances = args.tolerances.clone();
    spec.peer_tolerances = args
        .tolerances
        .iter()
        .copied()
        .filter(|&t| (1e-9..=1e-3).contains(&t))
        .collect();
    spec.steps_s = args.steps_ms.iter().map(|ms| ms / 1000.0).collect();
    spec.production = !args.no_production;
    spec.fixed.clear();
    spec.peers.clear();
    let mut adaptive = false;
    for m in &args.methods {
        match m.as_str() {
            "exprb43" => adaptive = true,
            "exp-euler" => spec.fixed.push(Method::ExpEuler),
            "rk4" => spec.fixed.push(Method::Rk4),
            other => match PeerMethod::ALL.iter().find(|p| p.name() == other) {
                Some(p) => spec.peers.push(*p),
                None => bail!(
                    "unknown method `{other}` (known: exprb43, exp-euler, rk4, diffsol-bdf, diffsol-esdirk34, diffsol-tr-bdf2)"
                ),
            },
        }
    }
    if !adaptive {
        spec.tolerances.clear();
    }
    let start = machine::Machine::now();
    let total = (spec.scenes.len()
        * (spec.tolerances.len()
            + 1
            + spec.fixed.len() * spec.steps_s.len()
            + spec.peers.len() * spec.peer_tolerances.len()
            + 1)) as u64;
    let bar = ctx.out.progress(total, "accuracy");
    let cancel = || crate::interrupt::requested();
    let reports = run_report(&spec, &cancel, &mut |what| {
        bar.set_message(what.to_string());
        bar.inc(1);
    });
    bar.finish_and_clear();
    crate::interrupt::check()?;
    let reports = reports?;
    let load_end = machine::load();
    write_outputs(ctx, &reports, &start, load_end, args)
}

fn write_outputs(
    ctx: &Context,
    reports: &[SceneReport],
    start: &machine::Machine,
    load_end: [f64; 3],
    args: &AccuracyArgs,
) -> Result<()> {
    let mut csv = Csv::new(&[
        "scene",
        "method",
        "setting",
        "label",
        "error",
        "temperature",
        "fraction",
        "mesh_or_length",
        "energy_or_position",
        "final_error",
        "points",
        "wall_s",
        "steps",
        "rejected",
        "evaluations",
        "jacobians",
        "mechanics_solves",
        "failure",
    ]);
    for r in reports {
        for row in &r.rows {
            let fin = row.final_by_kind.iter().fold(0.0_f64, |a, &b| a.max(b));
            csv.push_text(&[
                row.scene.clone(),
                row.method.clone(),
                serde_json::to_string(&row.setting).unwrap_or_default(),
                row.label.clone(),
                row.error.to_string(),
                row.max_by_kind[0].to_string(),
                row.max_by_kind[1].to_string(),
                row.max_by_kind[2].to_string(),
                row.max_by_kind[3].to_string(),
                fin.to_string(),
                row.points.to_string(),
                row.wall_s.to_string(),
                row.steps.to_string(),
                row.rejected.to_string(),
                row.evaluations.to_string(),
                row.jacobians.to_string(),
                row.mechanics_solves.to_string(),
                row.failure.clone().unwrap_or_default(),
            ]);
        }
    }
    ctx.out.csv("accuracy", &csv)?;
    let diagram: Vec<_> = reports
        .iter()
        .map(|r| {
            // the production row is its own series: it is not a point of the default's sweep
            let series = |row: &crate::experiments::accuracy::Row| {
                if matches!(
                    row.setting,
                    crate::experiments::accuracy::Setting::Production
                ) {
                    format!("{} production", row.method)
                } else {
                    row.method.clone()
                }
            };
            let mut methods: Vec<String> = Vec::new();
            for row in &r.rows {
                if !methods.contains(&series(row)) {
                    methods.push(series(row));
                }
            }
            let per = methods
                .iter()
                .map(|m| {
                    let pts = r
                        .rows
                        .iter()
                        .filter(|row| {
                            &series(row) == m && row.failure.is_none() && row.error.is_finite()
                        })
                        .map(|row| {
                            (
                                row.error.max(1e-16),
                                row.wall_s.max(1e-7),
                                row.label.clone(),
                            )
                        })
                        .collect();
                    (m.clone(), pts)
                })
                .collect();
            (r.scene.clone(), per)
        })
        .collect();
    ctx.out.figure(
        "work_precision",
        &crate::output::figures::work_precision(&diagram, &start.cpu),
    )?;
    if ctx.out.is_json() {
        return ctx.out.json(&json!({
            "cpu": start.cpu,
            "cores": start.cores,
            "load_start": start.load,
            "load_end": load_end,
            "duration_s": args.duration_s,
            "repeats": args.repeats,
            "error_norm": "max over each run's own output points (and its final state) of |x − x_ref| / scale(x), per variable; scale(x) = the reference's largest excursion from its initial value",
            "scenes": serde_json::to_value(reports)?,
        }));
    }
    ctx.out.say(format!(
        "Work-precision — CPU: {} ({} cores), load {:.2}/{:.2}/{:.2} at the start, {:.2}/{:.2}/{:.2} at the end; {} s of the short-wave gait per run, wall time = min of {} repeats, one thread",
        start.cpu, start.cores, start.load[0], start.load[1], start.load[2], load_end[0], load_end[1], load_end[2], args.duration_s, args.repeats
    ));
    ctx.out.say("error = max over the run's own output points (and its final state) of |x − x_ref| divided by x's own scale (the reference's largest excursion), the largest over T, ξ, mesh T, energy (production rows: T, ξ, length, position)");
    for r in reports {
        ctx.out.say(format!(
            "\nscene `{}` ({} segments{}): reference {} steps ({:.2} s); scales T {:.1} K, ξ {:.2}, mesh {:.2} K, energy {:.3} J; cross-check {}; default at its rtol {:.0e}: error {} ({})",
            r.scene,
            r.segments,
            r.rate_per_s.map_or(String::new(), |k| format!(", rate kinetics k = {k:.0e} 1/s")),
            r.reference_steps,
            r.reference_wall_s,
            r.scales[0], r.scales[1], r.scales[2], r.scales[3],
            r.cross_check.as_ref().map_or("none".to_string(), |(m, e)| format!("{m}: {}", sci(*e))),
            r.default_rtol,
            sci(r.default_error),
            if r.default_within_10x { "within 10× the tolerance" } else { "NOT within 10× the tolerance" }
        ));
        let mut t = Table::new(&[
            "method",
            "setting",
            "error",
            "T",
            "ξ",
            "mesh/length",
            "energy/position",
            "wall (ms)",
            "steps",
            "rejected",
            "f evals",
            "J evals",
            "mech. solves",
            "status",
        ])
        .aligned(&[Align::Left, Align::Left]);
        for row in &r.rows {
            t.row(&[
                row.method.clone(),
                row.label.clone(),
                sci(row.error),
                sci(row.max_by_kind[0]),
                sci(row.max_by_kind[1]),
                sci(row.max_by_kind[2]),
                sci(row.max_by_kind[3]),
                if row.wall_s.is_finite() {
                    format!("{:.3}", row.wall_s * 1e3)
                } else {
                    "—".into()
                },
                row.steps.to_string(),
                row.rejected.to_string(),
                row.evaluations.to_string(),
                row.jacobians.to_string(),
                row.mechanics_solves.to_string(),
                row.failure
                    .clone()
                    .map_or("ok".into(), |f| format!("FAILED: {f}")),
            ]);
        }
        ctx.out.say(t);
    }
    ctx.out.say_written();
    Ok(())
}
