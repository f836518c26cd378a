//! `accuracy`: the emulator's integrators' numerical error against their run time
//! (work-precision), with the sim's numerics machinery (`meshworm_sim::numerics::accuracy`).
//!
//! For every scene and method the step size is swept; each row gives the final-time and the
//! time-series L2 / L∞ errors against the sim's reference (exact where the scene is
//! thermal-only, an independent 10 µs run otherwise), the wall time (minimum of repeats, one
//! thread), steps and evaluations. The plot is log-log: error (x) against run time (y), one
//! line per method, one panel per scene. The CPU is named in the header.

use anyhow::{Context as _, Result, bail};
use meshworm_sim::numerics::Method;
use meshworm_sim::numerics::accuracy::{AccuracyRow, SweepSpec, run_sweep_spec};
use serde_json::json;

use super::Context;
use crate::cli::AccuracyArgs;
use crate::output::table::{Align, num};
use crate::output::{Csv, Table};
use crate::target::load_scene;

/// The CPU's model name (Linux /proc/cpuinfo), or "unknown CPU".
pub fn cpu_name() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| {
                    l.starts_with("model name")
                        || l.starts_with("Model")
                        || l.starts_with("Hardware")
                })
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown CPU".to_string())
}

/// A method by name.
fn method(name: &str) -> Result<Method> {
    match name {
        "exponential" | "exp" | "exp-rosenbrock-euler" => Ok(Method::Exponential),
        "rk4" => Ok(Method::Rk4),
        other => bail!("unknown method `{other}` (known: exponential, rk4)"),
    }
}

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
    let scenes: Vec<String> = match ctx.global.sim.as_deref() {
        Some(s) if !s.is_empty() => vec![s.to_string()],
        _ => args.scenes.clone(),
    };
    if scenes.is_empty() {
        bail!("--scenes needs at least one scene");
    }
    let methods: Vec<Method> = args
        .methods
        .iter()
        .map(|m| method(m))
        .collect::<Result<_>>()?;
    if methods.is_empty() || args.steps_ms.len() < 2 {
        bail!("give at least one method and two step sizes");
    }
    if let Some(bad) = args.steps_ms.iter().find(|h| !(h.is_finite() && **h > 0.0)) {
        bail!("--steps-ms must be positive, got {bad}");
    }
    if !(args.duration_s.is_finite() && args.duration_s > 0.0) {
        bail!("--duration-s must be positive, got {}", args.duration_s);
    }
    let steps_s: Vec<f64> = args.steps_ms.iter().map(|ms| ms / 1000.0).collect();
    let cpu = cpu_name();
    let bar = ctx
        .out
        .progress((scenes.len() * methods.len()) as u64, "accuracy");
    let mut rows: Vec<AccuracyRow> = Vec::new();
    for name in &scenes {
        let loaded = load_scene(Some(name), "paper")?;
        crate::output::provenance::record_target(crate::output::provenance::scene_record(
            &loaded.scene,
            &loaded.origin,
            &[],
            ctx.global.seed,
        ));
        let scene = loaded.scene;
        for &m in &methods {
            crate::interrupt::check()?;
            bar.set_message(format!("{} / {}", scene.name, m.name()));
            let mut spec = SweepSpec::new(&scene, m, &steps_s, args.duration_s);
            spec.repeats = usize::try_from(args.repeats.max(1)).unwrap_or(1);
            let got = run_sweep_spec(&scene, &spec).with_context(|| {
                format!("accuracy sweep of scene `{}` with {}", scene.name, m.name())
            })?;
            rows.extend(got);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();

    let mut csv = Csv::new(&[
        "scene",
        "method",
        "step_s",
        "duration_s",
        "segments",
        "stable",
        "final_error",
        "l2_error",
        "linf_error",
        "wall_time_s",
        "steps",
        "derivative_evaluations",
        "jacobian_evaluations",
        "factorisations",
        "reference",
        "reference_disagreement",
        "failure",
    ]);
    for r in &rows {
        csv.push_text(&[
            r.scene.clone(),
            r.method.to_string(),
            r.step_s.to_string(),
            r.duration_s.to_string(),
            r.segments.to_string(),
            r.stable.to_string(),
            r.final_error.to_string(),
            r.l2_error.to_string(),
            r.linf_error.to_string(),
            r.wall_time_s.to_string(),
            r.steps.to_string(),
            r.derivative_evaluations.to_string(),
            r.jacobian_evaluations.to_string(),
            r.factorisations.to_string(),
            r.reference.to_string(),
            r.reference_disagreement.to_string(),
            r.failure.clone().unwrap_or_default(),
        ]);
    }
    ctx.out.csv("accuracy", &csv)?;
    let mut variables = Csv::new(&[
        "scene",
        "method",
        "step_s",
        "variable",
        "scale",
        "final_error",
        "l2_error",
        "linf_error",
    ]);
    for r in &rows {
        for v in &r.variables {
            variables.push_text(&[
                r.scene.clone(),
                r.method.to_string(),
                r.step_s.to_string(),
                v.variable.to_string(),
                v.scale.to_string(),
                v.final_error.to_string(),
                v.l2_error.to_string(),
                v.linf_error.to_string(),
            ]);
        }
    }
    ctx.out.csv("accuracy_variables", &variables)?;

    let mut scene_names: Vec<String> = Vec::new();
    for r in &rows {
        if !scene_names.contains(&r.scene) {
            scene_names.push(r.scene.clone());
        }
    }
    let diagram: Vec<_> = scene_names
        .iter()
        .map(|scene| {
            let per_method = methods
                .iter()
                .map(|m| {
                    let pts = rows
                        .iter()
                        .filter(|r| &r.scene == scene && r.method == m.name() && r.stable)
                        .map(|r| (r.linf_error.max(1e-17), r.wall_time_s.max(1e-9), r.step_s))
                        .collect();
                    (m.name().to_string(), pts)
                })
                .collect();
            (scene.clone(), per_method)
        })
        .collect();
    ctx.out.figure(
        "work_precision",
        &crate::output::figures::work_precision(&diagram, &cpu),
    )?;

    if ctx.out.is_json() {
        return ctx.out.json(&json!({
            "cpu": cpu,
            "duration_s": args.duration_s,
            "rows": serde_json::to_value(&rows).context("cannot encode the rows")?,
        }));
    }
    ctx.out.say(format!(
        "Error against run time — CPU: {cpu}; {} s simulated per run, wall time = min of {} repeats, one thread",
        args.duration_s, args.repeats
    ));
    let mut t = Table::new(&[
        "scene",
        "method",
        "step (ms)",
        "final err",
        "L2 err",
        "L∞ err",
        "wall (ms)",
        "steps",
        "f evals",
        "J evals",
        "factorisations",
        "stable",
    ])
    .aligned(&[Align::Left, Align::Left]);
    for r in &rows {
        t.row(&[
            r.scene.clone(),
            r.method.to_string(),
            num(r.step_s * 1000.0, 3),
            sci(r.final_error),
            sci(r.l2_error),
            sci(r.linf_error),
            num(r.wall_time_s * 1000.0, 2),
            r.steps.to_string(),
            r.derivative_evaluations.to_string(),
            r.jacobian_evaluations.to_string(),
            r.factorisations.to_string(),
            if r.stable { "yes" } else { "no" }.to_string(),
        ]);
    }
    ctx.out.say(t);
    for r in rows.iter().filter(|r| !r.stable) {
        ctx.out.say(format!(
            "unstable: {} / {} at {} ms: {}",
            r.scene,
            r.method,
            num(r.step_s * 1000.0, 3),
            r.failure.as_deref().unwrap_or("no finite result")
        ));
    }
    let mut refs = Table::new(&[
        "scene",
        "reference",
        "disagreement of the two references (L∞)",
    ]);
    for scene in &scene_names {
        if let Some(r) = rows.iter().find(|r| &r.scene == scene) {
            refs.row(&[
                scene.clone(),
                r.reference.to_string(),
                sci(r.reference_disagreement),
            ]);
        }
    }
    ctx.out.say(refs);
    ctx.out.say_written();
    Ok(())
}
