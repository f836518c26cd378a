//! The experiments of `paper`: the two gaits, the Fig. 12 sweep, the Fig. 19 calibration, the
//! coil-geometry energy and the emulator-only model figures (recovery, slip, anchors, the
//! sensitivity study). The command (`super`) renders what they measured.

use anyhow::{Context as _, Result};
use meshworm_protocol::{Direction, Duty};

use super::super::Context;
use super::super::calibrate::{CalibrationOutcome, CalibrationPlan, run_calibration};
use super::super::gait::{GaitRun, GaitSpec, run_gait};
use super::super::sweep::{SweepResult, run_sweep};
use super::reference;
use crate::cli::{GlobalArgs, PaperArgs, SweepArgs};
use crate::output::Output;
use crate::target::{Target, load_scene};

/// Everything the paper command measured.
#[derive(Debug)]
pub(super) struct PaperRun {
    pub(super) short: GaitRun,
    pub(super) long: GaitRun,
    pub(super) sweep: SweepResult,
    pub(super) calibration: CalibrationOutcome,
    pub(super) coil_geometry: Option<CoilGeometryEnergy>,
    pub(super) scene_resistance_ohm: Option<(f64, f64)>,
    pub(super) model: Option<ModelFigures>,
}

/// Figures measured on the emulator only, through the firmware, from the ground truth.
#[derive(Debug)]
pub(super) struct ModelFigures {
    /// One 400 mA × 200 ms pulse on the segment bench.
    pub(super) pulse: meshworm_sim::fitting::PulseResponse,
    /// Short and long wave, as `meshworm_sim::fitting` measures them (slip, anchors).
    pub(super) short: meshworm_sim::fitting::GaitMeasurement,
    pub(super) long: meshworm_sim::fitting::GaitMeasurement,
    /// ±20 % on each uncertain parameter, unless `--no-sensitivity`.
    pub(super) sensitivity: Option<meshworm_sim::sensitivity::Sensitivity>,
}

/// The emulator-only figures: recovery after one pulse, slip and anchors of both waves, and
/// the sensitivity study.
fn model_figures(
    global: &GlobalArgs,
    cycles: u16,
    with_sensitivity: bool,
) -> Result<Option<ModelFigures>> {
    use meshworm_driver::SimSessions;
    use meshworm_sim::fitting::{RECOVERY_PULSE_MS, measure_gait, measure_pulse, paper_gait};
    if global.port.is_some() {
        return Ok(None);
    }
    let paper = load_scene(global.sim.as_deref(), "paper")?.scene;
    let bench = load_scene(
        Some(global.sim.as_deref().unwrap_or("segment-bench")),
        "segment-bench",
    )?
    .scene;
    let settle = (cycles / 4).clamp(1, 2);
    let seed = global.seed;
    let short = measure_gait(&SimSessions, &paper, paper_gait(1, cycles), settle, seed)
        .context("short wave (model figures)")?;
    let long = measure_gait(&SimSessions, &paper, paper_gait(2, cycles), settle, seed)
        .context("long wave (model figures)")?;
    let pulse = measure_pulse(
        &SimSessions,
        &bench,
        RECOVERY_PULSE_MS,
        Duty::FULL,
        std::time::Duration::from_secs(8),
        seed,
    )
    .context("recovery pulse")?;
    let sensitivity = if with_sensitivity {
        let options = meshworm_sim::sensitivity::Options {
            seed,
            ..Default::default()
        };
        Some(
            meshworm_sim::sensitivity::sensitivity(
                &SimSessions,
                &paper,
                &bench,
                meshworm_sim::sensitivity::UNCERTAIN,
                &options,
            )
            .context("sensitivity study")?,
        )
    } else {
        None
    };
    Ok(Some(ModelFigures {
        pulse,
        short,
        long,
        sensitivity,
    }))
}

/// The energy of one gait pulse on a copy of the scene whose coil resistance is the one of the
/// coil geometry (wire length × resistance per metre).
#[derive(Debug, Clone, Copy)]
pub(super) struct CoilGeometryEnergy {
    pub(super) resistance_ohm: f64,
    pub(super) energy_per_pulse_j: f64,
}

fn gait_spec(segments: u8, wave_length: u8, cycles: u16, label: &str) -> GaitSpec {
    GaitSpec {
        gait: meshworm_protocol::gait::wave(
            1,
            wave_length,
            segments,
            reference::PERIOD_MS,
            reference::PULSE_MS,
            Duty::FULL,
            Direction::Forward,
            Some(cycles),
        ),
        settle_cycles: (cycles / 4).clamp(1, 2),
        telemetry_ms: 20,
        label: label.to_string(),
    }
}

/// Interlock trips (heat budget, max on-time …) during a gait.
pub(super) fn trips(run: &GaitRun) -> usize {
    run.events
        .iter()
        .filter(|e| matches!(e, meshworm_driver::Event::SafetyTrip(_)))
        .count()
}

fn segments_of(target: &Target) -> Result<u8> {
    let n = target
        .scene()
        .map(|s| s.segments())
        .unwrap_or(5)
        .min(usize::from(target.info().channels));
    u8::try_from(n).context("more than 255 segments")
}

/// A gait on a fresh emulator (or on the board).
fn gait_on(
    global: &GlobalArgs,
    board: Option<&Target>,
    wave_length: u8,
    cycles: u16,
    label: &str,
    out: &Output,
) -> Result<GaitRun> {
    match board {
        Some(target) => {
            let spec = gait_spec(segments_of(target)?, wave_length, cycles, label);
            let run = run_gait(target, &spec, out, label);
            target.safe_off();
            run
        }
        None => {
            let target = Target::open(global, "paper")?;
            let spec = gait_spec(segments_of(&target)?, wave_length, cycles, label);
            run_gait(&target, &spec, out, label)
        }
    }
}

/// Energy per pulse with the coil-geometry resistance (emulator, when the scene has a wire):
/// the scene's coil is R_A = R′·L in austenite (the table value is the austenite figure) and
/// R_M = R_A·ρ_M/ρ_A in martensite; the coil-geometry case holds R = R′·L whatever the phase
/// (ρ_M = ρ_A).
fn coil_geometry_energy(global: &GlobalArgs, out: &Output) -> Result<Option<CoilGeometryEnergy>> {
    if global.port.is_some() {
        return Ok(None);
    }
    let loaded = load_scene(global.sim.as_deref(), "paper")?;
    let Some(wire) = loaded.scene.wire.as_ref() else {
        return Ok(None);
    };
    let geometry_ohm = wire.resistance_per_m * wire.length_m;
    let loaded = loaded.overridden(
        "wire.resistivity_martensite_uohm_cm = wire.resistivity_austenite_uohm_cm",
        |scene| {
            if let Some(wire) = scene.wire.as_mut() {
                wire.resistivity_martensite_uohm_cm = wire.resistivity_austenite_uohm_cm;
            }
        },
    );
    let target = Target::emulator(loaded, global.seed)?;
    let spec = gait_spec(segments_of(&target)?, 1, 1, "coil-geometry");
    let spec = GaitSpec {
        settle_cycles: 0,
        ..spec
    };
    let run = run_gait(&target, &spec, out, "coil-geometry R")?;
    Ok(Some(CoilGeometryEnergy {
        resistance_ohm: geometry_ohm,
        energy_per_pulse_j: run.summary().energy_per_pulse_j,
    }))
}

/// The scene's coil resistance in martensite and in austenite (Ω).
fn scene_resistance(global: &GlobalArgs) -> Option<(f64, f64)> {
    if global.port.is_some() {
        return None;
    }
    let scene = load_scene(global.sim.as_deref(), "paper").ok()?.scene;
    // R_A = R′·L (the table value is the austenite figure), R_M = R_A·ρ_M/ρ_A: as the physics
    Some(meshworm_sim::physics::thermal::coil_resistances(
        scene.wire.as_ref()?,
    ))
}

/// Runs every experiment of `paper` (on the board in turn; on the emulator on fresh boards,
/// two at a time).
pub(super) fn measure(ctx: &Context, args: &PaperArgs) -> Result<PaperRun> {
    let global = &ctx.global;
    let out = &ctx.out;
    let sweep_args = SweepArgs {
        currents_ma: reference::FIG12_CURRENTS_MA.to_vec(),
        pulses_ms: Vec::new(),
        channel: 0,
        target_fraction: 0.9,
        record_ms: 4000,
        full_scale_ma: args.full_scale_ma,
    };
    // Fig. 12 and Fig. 19 run on a single segment: the segment-bench scene, unless --sim chose
    // a scene (then everything runs on it).
    let bench_global = GlobalArgs {
        sim: global
            .sim
            .clone()
            .or_else(|| Some("segment-bench".to_string())),
        ..global.clone()
    };
    let plan = CalibrationPlan {
        channel: 0,
        start_ms: None,
        iterations: args.iterations,
        duty: args.calibration_duty,
        t_max_ms: None,
    };
    if global.port.is_some() {
        // One board: everything in turn.
        let board = Target::open(global, "paper")?;
        let short = gait_on(global, Some(&board), 1, args.cycles, "short-wave", out)?;
        let long = gait_on(global, Some(&board), 2, args.cycles, "long-wave", out)?;
        drop(board);
        let sweep = run_sweep(global, &sweep_args, out)?;
        let target = Target::open(global, "paper")?;
        let calibration = run_calibration(&target, &plan, out)?;
        return Ok(PaperRun {
            short,
            long,
            sweep,
            calibration,
            coil_geometry: None,
            scene_resistance_ohm: None,
            model: None,
        });
    }
    // The emulator: independent experiments on fresh boards, two at a time.
    std::thread::scope(|scope| {
        let long = scope.spawn(|| -> Result<(GaitRun, CalibrationOutcome)> {
            let long = gait_on(global, None, 2, args.cycles, "long-wave", out)?;
            let target = Target::open(&bench_global, "segment-bench")?;
            let calibration = run_calibration(&target, &plan, out)?;
            Ok((long, calibration))
        });
        let short = gait_on(global, None, 1, args.cycles, "short-wave", out)?;
        let sweep = run_sweep(&bench_global, &sweep_args, out)?;
        let coil_geometry = coil_geometry_energy(global, out)?;
        let model = model_figures(global, args.cycles, !args.no_sensitivity)?;
        let (long, calibration) = long
            .join()
            .map_err(|_| anyhow::anyhow!("the long-wave experiment failed"))??;
        Ok(PaperRun {
            short,
            long,
            sweep,
            calibration,
            coil_geometry,
            scene_resistance_ohm: scene_resistance(global),
            model,
        })
    })
}
