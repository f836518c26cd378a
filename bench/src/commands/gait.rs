//! `gait`: run a gait of the paper's Fig. 9 family and summarise it (the experiment is
//! [`crate::experiments::gait`], its rendering [`crate::output::gait`]).

use anyhow::{Context as _, Result, bail};
use meshworm_driver::gait::{self, PAPER_LONG_WAVE, PAPER_SHORT_WAVE};
use meshworm_protocol::{Direction, Duty};

use super::Context;
use crate::cli::{GaitArgs, GaitMode, GaitParams};

pub use crate::experiments::gait::{GaitRun, GaitSpec, GaitSummary, duty_text, run_gait};
pub use crate::output::gait::{finite, gait_table, segment_table, summary_json};
use crate::target::{Target, check_samples, summarize_events};
use crate::{bail_usage, usage::usage};

impl GaitSpec {
    /// The spec from the command-line parameters, for `target`.
    pub fn from_params(params: &GaitParams, target: &Target) -> Result<GaitSpec> {
        let (waves, wave_length, label) = match params.mode {
            // the presets' shapes (N_w, l_w); the rest comes from the command line
            GaitMode::Short => (
                PAPER_SHORT_WAVE.waves,
                PAPER_SHORT_WAVE.wave_length,
                "short-wave",
            ),
            GaitMode::Long => (
                PAPER_LONG_WAVE.waves,
                PAPER_LONG_WAVE.wave_length,
                "long-wave",
            ),
            GaitMode::Custom => (
                params
                    .waves
                    .ok_or_else(|| usage("--mode custom needs --waves N"))?,
                params
                    .wave_length
                    .ok_or_else(|| usage("--mode custom needs --wave-length L"))?,
                "custom",
            ),
        };
        if params.mode != GaitMode::Custom
            && (params.waves.is_some() || params.wave_length.is_some())
        {
            bail_usage!("--waves and --wave-length need --mode custom");
        }
        let channels = usize::from(target.info().channels);
        let segments = match params.segments {
            Some(n) => usize::from(n),
            None => target
                .scene()
                .map(|s| s.segments())
                .unwrap_or(5)
                .min(channels),
        };
        if segments == 0 || segments > channels {
            bail_usage!("--segments {segments}: the board has {channels} channels");
        }
        if let Some(scene) = target.scene()
            && segments > scene.segments()
        {
            bail_usage!(
                "--segments {segments}: scene `{}` has {} segments",
                scene.name,
                scene.segments()
            );
        }
        let segments = u8::try_from(segments).context("more than 255 segments")?;
        if waves == 0
            || wave_length == 0
            || usize::from(waves) * usize::from(wave_length) > usize::from(segments)
        {
            bail_usage!(
                "a gait of {waves} wave(s) × {wave_length} segment(s) does not fit on {segments} segments"
            );
        }
        if params.period_ms == 0
            || params.pulse_ms == 0
            || params.cycles == 0
            || params.telemetry_ms == 0
        {
            bail_usage!("--period-ms, --pulse-ms, --cycles and --telemetry-ms must be > 0");
        }
        if params.settle_cycles >= params.cycles {
            bail_usage!(
                "--settle-cycles {} leaves nothing of --cycles {} to measure",
                params.settle_cycles,
                params.cycles
            );
        }
        let duty = duty_from_fraction(params.duty).map_err(|e| usage(e.to_string()))?;
        let record_ms = u32::from(params.period_ms).saturating_mul(u32::from(params.cycles));
        check_samples(
            record_ms,
            params.telemetry_ms,
            "--period-ms × --cycles",
            "--telemetry-ms",
        )?;
        let direction = if params.backward {
            Direction::Backward
        } else {
            Direction::Forward
        };
        Ok(GaitSpec {
            gait: gait::wave(
                waves,
                wave_length,
                segments,
                params.period_ms,
                params.pulse_ms,
                duty,
                direction,
                Some(params.cycles),
            ),
            settle_cycles: params.settle_cycles,
            telemetry_ms: params.telemetry_ms,
            label: label.to_string(),
        })
    }
}

/// A duty from a fraction, with a clear message.
pub fn duty_from_fraction(fraction: f64) -> Result<Duty> {
    if !(0.0..=1.0).contains(&fraction) {
        bail!("duty must be a fraction in [0, 1], got {fraction}");
    }
    Duty::from_fraction(fraction as f32).context("duty must be a fraction in [0, 1]")
}

/// Runs `gait`.
pub fn run(ctx: &Context, args: &GaitArgs) -> Result<()> {
    let target = Target::open(&ctx.global, "paper")?;
    let spec = GaitSpec::from_params(&args.gait, &target)?;
    ctx.out
        .note(format!("{}: {}", target.description, spec.describe()));
    let run = run_gait(&target, &spec, &ctx.out, &spec.label)?;
    target.safe_off();
    let s = run.summary();
    let figs = if spec.gait.wave_length >= 2 {
        ("fig16", "fig17")
    } else {
        ("fig14", "fig15")
    };
    run.write(&ctx.out, &spec.label, figs)?;
    if ctx.out.is_json() {
        return ctx.out.json(&summary_json(&run, &s));
    }
    ctx.out
        .say(format!("gait {} on {}", spec.describe(), run.target));
    ctx.out.say(segment_table(&run, &s));
    ctx.out.say(gait_table(&run, &s));
    for e in summarize_events(&run.events) {
        ctx.out.say(format!("event: {e}"));
    }
    ctx.out.say_written();
    Ok(())
}
