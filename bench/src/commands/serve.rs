//! `serve`: the emulator on a pseudo-terminal (meshworm_sim::serve), so a board-side program or
//! another bench can open it with `--port`.

use std::io::Write;
use std::time::Duration;

use anyhow::{Context as _, Result, bail};
use meshworm_sim::serve::{PtyServer, ServeOptions};
use serde_json::json;

use super::Context;
use crate::cli::ServeArgs;
use crate::{interrupt, target};

/// Runs `serve`.
pub fn run(ctx: &Context, args: &ServeArgs) -> Result<()> {
    if ctx.global.port.is_some() {
        bail!("`serve` serves the emulator; it takes --sim [SCENE|FILE], not --port");
    }
    let loaded = target::load_scene(ctx.global.sim.as_deref(), "paper")?;
    crate::output::provenance::record_target(crate::output::provenance::scene_record(
        &loaded.scene,
        &loaded.origin,
        &[],
        ctx.global.seed,
    ));
    let scene = loaded.scene;
    let duration = match args.for_s {
        // --for-s is wall time; the server counts virtual time, `speed` × faster.
        Some(s) if s.is_finite() && s > 0.0 => {
            Some(Duration::try_from_secs_f64(s * args.speed).map_err(|_| {
                crate::usage::usage(format!("--for-s {s} × --speed {} is too long", args.speed))
            })?)
        }
        Some(s) => bail!("--for-s must be a number of seconds > 0, got {s}"),
        None => None,
    };
    let options = ServeOptions {
        seed: ctx.global.seed,
        speed: args.speed,
        baud: ctx.global.baud,
        duration,
    };
    let mut server = PtyServer::open(&scene, &options).context("cannot start the PTY server")?;
    if let Some(path) = &args.camera {
        let spec = meshworm_sim::camera::CameraSpec::default();
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let source = format!(
            "meshworm-bench serve emulated camera, scene {}, seed {}",
            scene.name, ctx.global.seed
        );
        server
            .attach_camera_track(spec, std::io::BufWriter::new(file), source)
            .context("cannot attach the camera")?;
    }
    if ctx.out.is_json() {
        ctx.out
            .json(&json!({ "pty": server.path(), "scene": scene.name }))?;
    } else {
        crate::output::print_line(&format!("pty: {}", server.path()));
    }
    // The path must reach a parent process reading our stdout before we block.
    let _ = std::io::stdout().flush();
    ctx.out.note(format!(
        "serving scene `{}` at speed ×{}; Ctrl-C stops",
        scene.name, args.speed
    ));
    let summary = server
        .run(interrupt::flag())
        .context("the PTY server failed")?;
    ctx.out.note(format!(
        "served {:.1} s of virtual time: {} bytes in, {} out, {} dropped",
        summary.virtual_time.as_secs_f64(),
        summary.bytes_in,
        summary.bytes_out,
        summary.bytes_dropped
    ));
    // damage is never silent: `main` prints it and exits non-zero
    target::record_damage(&format!("served scene `{}`", scene.name), &summary.damage);
    // The emulated board is dropped with the server: nothing stays on.
    interrupt::check()?;
    Ok(())
}
