//! `accuracy`: the work-precision report of the emulator's integrators
//! ([`crate::experiments::accuracy`]): each scene's coil ODEs by the default (a tolerance
//! sweep), the fixed-step methods (step sweeps) and diffsol's stiff solvers (tolerance
//! sweeps), each point labelled, against one reference cross-checked by a second method; and
//! each scene's production configuration through the world. Failed runs are rows with their
//! reason. The CPU and the machine's load (start and end) head the output.

use anyhow::{Result, bail};
use meshworm_sim::numerics::Method;

use super::Context;
use crate::cli::AccuracyArgs;
use crate::experiments::accuracy::{AccuracySpec, report_scenes, run as run_report};
use crate::experiments::peer::PeerMethod;
use crate::perf::machine;
use crate::target::load_scene;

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
    crate::output::accuracy::write(ctx, &reports, &start, load_end, args)
}
