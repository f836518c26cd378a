//! `fit FILE… --sim SCENE --params KEY,KEY,…`: fit scene parameters to recordings
//! ([`crate::experiments::fit`]), write the fitted scene with each value's provenance, and
//! report; `--validate FILE…` replays held-out recordings with the start and the fitted scene.
//! `--shard i/n` runs one shard of the starting points and writes its result file for `merge`.

use std::path::PathBuf;

use anyhow::{Context as _, Result};
use clap::Args;
use meshworm_sim::scene::Scene;
use serde_json::{Value, json};

use super::Context;
use crate::experiments::fit::{FitError, FitSpec, StartResult, best, fit_start, start_values};
use crate::experiments::replay::ReplayOptions;
use crate::experiments::residuals::{Against, HallToRadius, hall_residuals};
use crate::experiments::shard::{
    self, InfrastructureFailed, ModelRunFailed, SHARD_FORMAT, ShardFile,
};
use crate::experiments::{replay_after, scene_keys};
use crate::output::fit as render;
use crate::record::reader::{self, Recording, Session};
use crate::target::load_scene;

/// `fit` options.
#[derive(Debug, Args, Clone)]
pub struct FitArgs {
    /// Recordings to fit to (MCAP, from `--record`).
    #[arg(value_name = "FILE", required = true)]
    pub files: Vec<PathBuf>,
    /// Scene parameters to fit, as dotted keys (e.g. wire.convection_w_m2k,mesh.braid_turns).
    #[arg(long, value_name = "KEY,..", value_delimiter = ',', required = true)]
    pub params: Vec<String>,
    /// Held-out recordings: replayed with the start and the fitted scene, residuals reported.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub validate: Vec<PathBuf>,
    /// Starting points (the first is the start scene; more guard against local minima).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub starts: usize,
    /// Run shard i of n of the starting points and write its result file (then `merge`).
    #[arg(long, value_name = "i/n")]
    pub shard: Option<String>,
    /// Number of shards, the index taken from SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX or
    /// PARALLEL_SEQ.
    #[arg(long, value_name = "N")]
    pub shards: Option<usize>,
    /// σ of one hall reading in counts (default: the start scene's noise and the ADC rounding).
    #[arg(long, value_name = "COUNTS")]
    pub hall_sigma: Option<f64>,
    /// σ of one camera marker coordinate in mm where the track does not state it.
    #[arg(long, value_name = "MM", default_value_t = 0.1)]
    pub camera_sigma_mm: f64,
    /// Fit the hall readings only, leaving the camera track out.
    #[arg(long)]
    pub no_camera: bool,
    /// Relative central-difference step of the Jacobian (of ln p).
    #[arg(long, value_name = "H", default_value_t = 2e-3)]
    pub rel_step: f64,
    /// Levenberg–Marquardt patience (evaluations per parameter).
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub patience: usize,
    /// Also stop each model run every this many ms of board time (as a served emulator is).
    #[arg(long, value_name = "MS")]
    pub stop_every_ms: Option<f64>,
}

/// `merge` options.
#[derive(Debug, Args, Clone)]
pub struct MergeArgs {
    /// Shard result files, or directories holding `fit-shard-*.json`.
    #[arg(value_name = "FILE|DIR", required = true)]
    pub files: Vec<PathBuf>,
    /// Held-out recordings to validate the merged fit on.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub validate: Vec<PathBuf>,
}

fn infra(e: impl std::fmt::Display) -> anyhow::Error {
    InfrastructureFailed(e.to_string()).into()
}

fn model(e: FitError) -> anyhow::Error {
    match e {
        FitError::Key(_) | FitError::NotPositive { .. } | FitError::NoData => e.into(),
        other => ModelRunFailed(other.to_string()).into(),
    }
}

fn read_all(files: &[PathBuf]) -> Result<Vec<Recording>> {
    files
        .iter()
        .map(|f| reader::read(f).map_err(infra))
        .collect()
}

/// Runs `fit`.
pub fn run(ctx: &Context, args: &FitArgs) -> Result<()> {
    let shard = shard::resolve(args.shard.as_deref(), args.shards, |k| {
        std::env::var(k).ok()
    })
    .map_err(|e| crate::usage::usage(e.to_string()))?;
    if args.starts == 0 {
        crate::bail_usage!("--starts must be ≥ 1");
    }
    if !(args.rel_step.is_finite() && args.rel_step > 0.0 && args.rel_step < 0.5) {
        crate::bail_usage!("--rel-step must be in (0, 0.5), got {}", args.rel_step);
    }
    if let Some(s) = args.hall_sigma
        && !(s.is_finite() && s > 0.0)
    {
        crate::bail_usage!("--hall-sigma must be > 0 counts, got {s}");
    }
    if !(args.camera_sigma_mm.is_finite() && args.camera_sigma_mm > 0.0) {
        crate::bail_usage!(
            "--camera-sigma-mm must be > 0, got {}",
            args.camera_sigma_mm
        );
    }
    if let Some(m) = args.stop_every_ms
        && !(m.is_finite() && m > 0.0)
    {
        crate::bail_usage!("--stop-every-ms must be > 0, got {m}");
    }
    let start = load_scene(ctx.global.sim.as_deref(), "paper")?.scene;
    let spec = FitSpec {
        start: start.clone(),
        params: args.params.clone(),
        seed: None,
        hall_sigma: args.hall_sigma,
        use_camera: !args.no_camera,
        camera_sigma_m: args.camera_sigma_mm / 1000.0,
        rel_step: args.rel_step,
        patience: args.patience,
        starts_seed: ctx.global.seed,
        stop_every: args
            .stop_every_ms
            .filter(|m| m.is_finite() && *m > 0.0)
            .map(|m| std::time::Duration::from_secs_f64(m / 1000.0)),
    };
    start_values(&spec)?;
    let recordings = read_all(&args.files)?;
    let (start_toml, start_hash) = crate::record::scene_toml(&start)?;
    let spec_json = json!({
        "recordings": recordings.iter().zip(&args.files).map(|(r, f)| json!({
            "file": f.display().to_string(), "hash": r.hash, "sessions": r.sessions.len(),
            "recorded_unix_s": r.metadata.get("started_unix_s"),
        })).collect::<Vec<_>>(),
        "params": args.params,
        "start_scene": {"name": start.name, "hash": start_hash, "toml": start_toml},
        "options": {
            "hall_sigma": args.hall_sigma, "camera": !args.no_camera,
            "camera_sigma_mm": args.camera_sigma_mm, "rel_step": args.rel_step,
            "patience": args.patience, "starts": args.starts, "starts_seed": ctx.global.seed,
            "stop_every_ms": args.stop_every_ms,
        },
    });
    let fit_id = crate::record::fnv1a_hex(&serde_json::to_vec(&spec_json)?);
    let items = shard::items(args.starts, shard);
    ctx.out.note(format!(
        "fitting {} to {} recording(s) from scene `{}`: start(s) {:?} of {}",
        args.params.join(", "),
        recordings.len(),
        start.name,
        items,
        args.starts
    ));
    let results: Vec<StartResult> = items
        .iter()
        .map(|&i| fit_start(&spec, &recordings, i).map_err(model))
        .collect::<Result<_>>()?;
    if let Some(s) = shard {
        let file = ShardFile {
            format: SHARD_FORMAT.into(),
            fit_id,
            spec: spec_json,
            shard: s,
            total: args.starts,
            results,
        };
        let path = ctx
            .out
            .dir()
            .join(format!("fit-shard-{}-of-{}.json", s.index, s.count));
        let text = serde_json::to_string_pretty(&file)?;
        shard::write_atomic(&path, text.as_bytes())?;
        ctx.out.say(format!(
            "shard {}/{}: {} start(s) → {}",
            s.index,
            s.count,
            file.results.len(),
            path.display()
        ));
        return ctx.out.json(&json!({"shard": path}));
    }
    conclude(ctx, &fit_id, &spec_json, &results, &args.validate)
}

/// Runs `merge`.
pub fn merge(ctx: &Context, args: &MergeArgs) -> Result<()> {
    let mut paths = Vec::new();
    for p in &args.files {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| infra(format!("cannot list {}: {e}", p.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("fit-shard-") && n.ends_with(".json"))
                })
                .collect();
            found.sort();
            paths.extend(found);
        } else {
            paths.push(p.clone());
        }
    }
    let files: Vec<ShardFile> = paths
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p)
                .map_err(|e| infra(format!("cannot read {}: {e}", p.display())))?;
            serde_json::from_str(&text)
                .map_err(|e| infra(format!("{} is not a fit shard file: {e}", p.display())))
        })
        .collect::<Result<_>>()?;
    let (fit_id, spec, results) = shard::merge(&files)?;
    ctx.out.note(format!(
        "merged {} shard file(s): {} start(s)",
        files.len(),
        results.len()
    ));
    conclude(ctx, &fit_id, &spec, &results, &args.validate)
}

/// `SOURCE_DATE_EPOCH` if set (reproducible outputs), else now, as UTC ISO 8601.
fn fitted_at() -> String {
    let secs = std::env::var("SOURCE_DATE_EPOCH")
        .ok()
        .and_then(|s| s.trim().parse::<i64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs() as i64)
                .unwrap_or(0)
        });
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // civil from days (H. Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The fitted scene's TOML with the provenance of each value in comments.
fn fitted_scene(spec: &Value, best: &StartResult, when: &str) -> Result<(Scene, String)> {
    let start_toml = spec["start_scene"]["toml"]
        .as_str()
        .context("the fit's spec has no start scene")?;
    let start = Scene::from_toml(start_toml, "the fit's start scene").map_err(infra)?;
    let values: Vec<(String, f64)> = best
        .params
        .iter()
        .filter_map(|p| p.value.map(|v| (p.key.clone(), v)))
        .collect();
    let mut scene = scene_keys::with_values(&start, &values).map_err(infra)?;
    scene.name = format!("{}-fit", start.name);
    scene.description = format!("{} Fitted: see the comments.", start.description);
    let body = toml::to_string(&scene)?;
    let recordings: Vec<String> = spec["recordings"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|r| {
                    format!(
                        "{} (hash {})",
                        r["file"].as_str().unwrap_or("?"),
                        r["hash"].as_str().unwrap_or("?")
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let mut out = String::new();
    out.push_str(&format!(
        "# Fitted by meshworm-bench fit at {when} from scene `{}` (hash {}).\n",
        start.name,
        spec["start_scene"]["hash"].as_str().unwrap_or("?")
    ));
    out.push_str(&format!("# Recordings: {}.\n", recordings.join(", ")));
    out.push_str(&format!(
        "# Start {} of {} won (cost {:.6e}, from {:.6e} at the start scene).\n",
        best.index, spec["options"]["starts"], best.cost, best.cost_start
    ));
    out.push_str("# Every value not listed below is an input, as in the start scene.\n");
    for p in &best.params {
        match (p.value, p.standard_error, &p.not_identified) {
            (Some(v), Some(se), _) => out.push_str(&format!(
                "# {} = {v:.6e} ± {se:.2e} (1 standard error; fitted; start {:.6e})\n",
                p.key, p.start
            )),
            (_, _, Some(why)) => out.push_str(&format!(
                "# {}: NOT IDENTIFIED ({why}); kept at the start value {:.6e} (input)\n",
                p.key, p.start
            )),
            _ => {}
        }
    }
    let mut section = String::new();
    for line in body.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            section = t.trim_matches(|c| c == '[' || c == ']').to_string();
        }
        out.push_str(line);
        if let Some((key, _)) = t.split_once('=') {
            let dotted = if section.is_empty() {
                key.trim().to_string()
            } else {
                format!("{section}.{}", key.trim())
            };
            if let Some(p) = best.params.iter().find(|p| p.key == dotted)
                && let (Some(_), Some(se)) = (p.value, p.standard_error)
            {
                out.push_str(&format!("  # fitted ± {se:.2e} ({when})"));
            }
        }
        out.push('\n');
    }
    // the file must load as a scene
    Scene::from_toml(&out, "the fitted scene").map_err(infra)?;
    Ok((scene, out))
}

/// The result of a finished fit (`fit.json`): the same bytes from one run or merged shards.
fn conclude(
    ctx: &Context,
    fit_id: &str,
    spec: &Value,
    results: &[StartResult],
    validate: &[PathBuf],
) -> Result<()> {
    let best = best(results).context("no fit result")?;
    let when = fitted_at();
    let (scene, toml_text) = fitted_scene(spec, best, &when)?;
    let result = json!({
        "format": "meshworm fit v1",
        "fit_id": fit_id,
        "fitted_at": when,
        "spec": spec,
        "best": best,
        "starts": results.iter().map(|r| json!({
            "index": r.index, "multipliers": r.multipliers, "cost": r.cost,
            "termination": r.termination, "evaluations": r.evaluations,
        })).collect::<Vec<_>>(),
        "fitted_scene": {"name": scene.name, "file": format!("{}.toml", scene.name)},
    });
    let dir = ctx.out.dir();
    let json_path = dir.join("fit.json");
    shard::write_atomic(
        &json_path,
        serde_json::to_string_pretty(&result)?.as_bytes(),
    )?;
    let scene_path = dir.join(format!("{}.toml", scene.name));
    shard::write_atomic(&scene_path, toml_text.as_bytes())?;
    let validation = validate_on(ctx, spec, &scene, validate)?;
    render::report(ctx, best, &result, &validation, &[json_path, scene_path])
}

fn start_scene(spec: &Value) -> Result<Scene> {
    let text = spec["start_scene"]["toml"]
        .as_str()
        .context("the fit's spec has no start scene")?;
    Scene::from_toml(text, "the fit's start scene").map_err(infra)
}

/// The fit's own recordings, read again from the paths its spec names, if they are still there
/// and unchanged (their hashes): the history a held-out session ran after. `None`, with a
/// note, if any is missing or changed (a merge on another machine).
fn fit_history(ctx: &Context, spec: &Value) -> Option<Vec<Recording>> {
    let listed = spec["recordings"].as_array()?;
    let mut out = Vec::with_capacity(listed.len());
    for r in listed {
        let file = r["file"].as_str()?;
        match reader::read(std::path::Path::new(file)) {
            Ok(rec) if r["hash"].as_str() == Some(rec.hash.as_str()) => out.push(rec),
            _ => {
                ctx.out.note(format!(
                    "validation: the fit's recording {file} is missing or changed; held-out \
                     sessions replay from a fresh board, without the history before them"
                ));
                return None;
            }
        }
    }
    Some(out)
}

/// Held-out residuals: each file replayed with the start and the fitted scene, each of its
/// sessions after the fit's sessions that ran before it on the same board (a board's thermal
/// state carries over: a gait after a pulse sweep starts on a warm mesh), with the fit's model
/// runs' stops.
fn validate_on(ctx: &Context, spec: &Value, fitted: &Scene, files: &[PathBuf]) -> Result<Value> {
    if files.is_empty() {
        return Ok(Value::Null);
    }
    let start = start_scene(spec)?;
    let history_files = fit_history(ctx, spec).unwrap_or_default();
    let history: Vec<&Session> = history_files
        .iter()
        .flat_map(|r| r.sessions.iter())
        .collect();
    let options = ReplayOptions {
        stop_every: spec["options"]["stop_every_ms"]
            .as_f64()
            .filter(|m| m.is_finite() && *m > 0.0)
            .map(|m| std::time::Duration::from_secs_f64(m / 1000.0)),
        ..ReplayOptions::default()
    };
    let mut out = Vec::new();
    for f in files {
        let recording = reader::read(f).map_err(infra)?;
        let one = |scene: &Scene| -> Result<Value> {
            let replays = replay_after(&history, &recording, scene, &options)
                .map_err(|e| ModelRunFailed(e.to_string()))?;
            let law = HallToRadius::of(scene);
            let hall: Vec<_> = replays.iter().flat_map(|r| r.hall.iter()).collect();
            let all = |a| hall_residuals(&hall, a, law.as_ref()).pop();
            Ok(json!({
                "vs_replayed": all(Against::Replayed),
                "vs_expected": all(Against::Expected),
            }))
        };
        let before = one(&start)?;
        let after = one(fitted)?;
        let ratio = |k: &str| {
            after[k]["rms"].as_f64().unwrap_or(f64::NAN)
                / before[k]["rms"].as_f64().unwrap_or(f64::NAN)
        };
        out.push(json!({
            "file": f.display().to_string(),
            "after_history_sessions": history.len(),
            "start_scene": before,
            "fitted_scene": after,
            "rms_ratio_vs_replayed": ratio("vs_replayed"),
            "rms_ratio_vs_expected": ratio("vs_expected"),
        }));
        ctx.out.note(format!("validated on {}", f.display()));
    }
    Ok(Value::Array(out))
}
