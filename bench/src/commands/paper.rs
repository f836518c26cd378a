//! `paper`: every experiment on the paper scene, printed as one side-by-side table — the
//! quantity, the paper's value, this run's value and the difference.
//!
//! The paper's numbers live here only as the reference column ([`mod@reference`]); every figure
//! in the "this run" column comes out of the run. On the emulator δ and the speeds are
//! measured from the ground truth (segment lengths and body position), as the paper measured
//! them with a camera; on a board they would need external tracking and show "n/a".

use std::time::Instant;

use anyhow::{Context as _, Result};
use meshworm_protocol::{Direction, Duty, Gait};
use serde_json::json;

use super::Context;
use super::calibrate::{CalibrationOutcome, CalibrationPlan, run_calibration};
use super::gait::{GaitRun, GaitSpec, finite, run_gait};
use super::sweep::{SweepResult, run_sweep};
use crate::cli::{GlobalArgs, PaperArgs, SweepArgs};
use crate::output::report::Report;
use crate::output::table::{num, rel_diff};
use crate::output::{Output, Table};
use crate::target::{Target, load_scene};

/// The paper's reported values (Seok et al., §IV–V, Figs. 12, 14–19): the reference column.
pub mod reference {
    /// Mean segment length change δ (mm), §V from Fig. 14.
    pub const DELTA_MM: f64 = 9.98;
    /// Eq. 6's speed for the short wave (mm/s), §V.
    pub const SPEED_THEORY_MM_S: f64 = 3.99;
    /// Measured short-wave speed (mm/s), Fig. 15.
    pub const SPEED_MEASURED_MM_S: f64 = 3.47;
    /// Energy of one 400 mA, 200 ms pulse (J), §IV-A.
    pub const ENERGY_PER_PULSE_J: f64 = 3.2;
    /// Closed-loop optimum pulse interval τ (ms), Fig. 19.
    pub const TAU_OPT_MS: f64 = 680.0;
    /// The gait of §IV-A: f = 1/2.5 Hz, 400 mA pulses of 200 ms.
    pub const PERIOD_MS: u16 = 2500;
    /// Pulse width of the gait (ms).
    pub const PULSE_MS: u16 = 200;
    /// Fig. 12's drive levels (mA).
    pub const FIG12_CURRENTS_MA: [f64; 2] = [200.0, 400.0];
    /// Recovery of a segment after one pulse (s), §IV-A: "about 2 s".
    pub const RECOVERY_S: f64 = 2.0;
}

/// What each figure of `paper --json` is: `input` (a scene value or arithmetic on inputs),
/// `fitted` (restates a fit to a paper figure: see `meshworm_sim::fitting::FITTED`) or
/// `predicted` (comes out of the model).
pub fn provenance_of(key: &str) -> &'static str {
    if meshworm_sim::fitting::FITTED_FIGURES.contains(&key) || key == "delta_per_segment_mm" {
        return "fitted";
    }
    match key {
        "coil_resistance_martensite_ohm"
        | "coil_resistance_austenite_ohm"
        | "coil_resistance_geometry_ohm"
        | "calibration_duty"
        | "calibration_current_equivalent_ma" => "input",
        _ => "predicted",
    }
}

/// The figures of the JSON that get a provenance entry.
const FIGURE_KEYS: &[&str] = &[
    "delta_mm",
    "delta_per_segment_mm",
    "speed_theory_mm_s",
    "speed_measured_mm_s",
    "speed_below_eq6",
    "speed_long_wave_mm_s",
    "speed_long_wave_theory_mm_s",
    "delta_long_wave_mm",
    "long_wave_back_slip_per_cycle_mm",
    "long_wave_mean_anchors",
    "short_wave_back_slip_per_cycle_mm",
    "short_wave_mean_anchors",
    "energy_per_pulse_j",
    "energy_per_pulse_coil_geometry_j",
    "coil_resistance_martensite_ohm",
    "coil_resistance_austenite_ohm",
    "coil_resistance_geometry_ohm",
    "tau_opt_ms",
    "calibration_duty",
    "calibration_current_equivalent_ma",
    "recovery_s",
    "fig12_400ma_faster",
    "fig12_400ma_less_energy",
    "fig12_levels",
    "fig12_points",
    "peak_coil_short_wave_c",
    "peak_coil_long_wave_c",
    "interlock_trips_short_wave",
    "interlock_trips_long_wave",
];

/// Everything the paper command measured.
#[derive(Debug)]
struct PaperRun {
    short: GaitRun,
    long: GaitRun,
    sweep: SweepResult,
    calibration: CalibrationOutcome,
    coil_geometry: Option<CoilGeometryEnergy>,
    scene_resistance_ohm: Option<(f64, f64)>,
    model: Option<ModelFigures>,
}

/// Figures measured on the emulator only, through the firmware, from the ground truth.
#[derive(Debug)]
struct ModelFigures {
    /// One 400 mA × 200 ms pulse on the segment bench.
    pulse: meshworm_sim::fitting::PulseResponse,
    /// Short and long wave, as `meshworm_sim::fitting` measures them (slip, anchors).
    short: meshworm_sim::fitting::GaitMeasurement,
    long: meshworm_sim::fitting::GaitMeasurement,
    /// ±20 % on each uncertain parameter, unless `--no-sensitivity`.
    sensitivity: Option<meshworm_sim::sensitivity::Sensitivity>,
}

/// The emulator-only figures: recovery after one pulse, slip and anchors of both waves, and
/// the sensitivity study.
fn model_figures(
    global: &GlobalArgs,
    cycles: u16,
    with_sensitivity: bool,
) -> Result<Option<ModelFigures>> {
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
    let short = measure_gait(&paper, paper_gait(1, cycles), settle, seed)
        .context("short wave (model figures)")?;
    let long = measure_gait(&paper, paper_gait(2, cycles), settle, seed)
        .context("long wave (model figures)")?;
    let pulse = measure_pulse(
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
struct CoilGeometryEnergy {
    resistance_ohm: f64,
    energy_per_pulse_j: f64,
}

fn gait_spec(segments: u8, wave_length: u8, cycles: u16, label: &str) -> GaitSpec {
    GaitSpec {
        gait: Gait {
            waves: 1,
            wave_length,
            segments,
            period_ms: reference::PERIOD_MS,
            pulse_ms: reference::PULSE_MS,
            duty: Duty::FULL,
            direction: Direction::Forward,
            cycles: Some(cycles),
        },
        settle_cycles: (cycles / 4).clamp(1, 2),
        telemetry_ms: 20,
        label: label.to_string(),
    }
}

/// Interlock trips (heat budget, max on-time …) during a gait.
fn trips(run: &GaitRun) -> usize {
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

fn measure(ctx: &Context, args: &PaperArgs) -> Result<PaperRun> {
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

/// Runs `paper`.
pub fn run(ctx: &Context, args: &PaperArgs) -> Result<()> {
    // Checked before anything runs (a board `paper` takes minutes).
    if ctx.global.port.is_some() && args.calibration_duty.is_none() {
        crate::bail_usage!(
            "paper on a board needs --calibration-duty D (the drive level of the Fig. 19 trial \
             pulses; the emulator takes its scene's)"
        );
    }
    let started = Instant::now();
    let run = measure(ctx, args)?;
    let short = run.short.summary();
    let long = run.long.summary();
    run.short
        .write(&ctx.out, "short-wave", ("fig14", "fig15"))?;
    run.long.write(&ctx.out, "long-wave", ("fig16", "fig17"))?;
    super::sweep::write(&run.sweep, &ctx.out)?;
    super::calibrate::write(&run.calibration, &ctx.out)?;
    let faster = run.sweep.high_faster();
    let less_energy = run.sweep.high_less_energy();
    let elapsed = started.elapsed().as_secs_f64();
    let source = if run.short.truth.is_some() {
        "measured from the ground truth: segment lengths and body position (the paper: a camera)"
    } else {
        "n/a on a board: they need external tracking (the paper used a camera)"
    };
    let table_csv = {
        let mut csv = crate::output::Csv::new(&["quantity", "paper", "this_run", "difference"]);
        csv.push_text(&[
            "delta_mm",
            &reference::DELTA_MM.to_string(),
            &short.delta_truth_mean_mm.to_string(),
            &rel_diff(short.delta_truth_mean_mm, reference::DELTA_MM),
        ]);
        csv.push_text(&[
            "speed_theory_mm_s",
            &reference::SPEED_THEORY_MM_S.to_string(),
            &short.speed_theory_mm_s.to_string(),
            &rel_diff(short.speed_theory_mm_s, reference::SPEED_THEORY_MM_S),
        ]);
        csv.push_text(&[
            "speed_measured_mm_s",
            &reference::SPEED_MEASURED_MM_S.to_string(),
            &short.speed_measured_mm_s.to_string(),
            &rel_diff(short.speed_measured_mm_s, reference::SPEED_MEASURED_MM_S),
        ]);
        csv.push_text(&[
            "speed_long_wave_mm_s",
            "slower than short-wave",
            &long.speed_measured_mm_s.to_string(),
            "",
        ]);
        csv.push_text(&[
            "energy_per_pulse_j",
            &reference::ENERGY_PER_PULSE_J.to_string(),
            &short.energy_per_pulse_j.to_string(),
            &rel_diff(short.energy_per_pulse_j, reference::ENERGY_PER_PULSE_J),
        ]);
        csv.push_text(&[
            "tau_opt_ms",
            &reference::TAU_OPT_MS.to_string(),
            &run.calibration.tau_opt_ms.to_string(),
            &rel_diff(run.calibration.tau_opt_ms, reference::TAU_OPT_MS),
        ]);
        csv.push_text(&[
            "fig12_400ma_faster",
            "true",
            &faster.map_or("n/a".to_string(), |b| b.to_string()),
            "",
        ]);
        csv.push_text(&[
            "fig12_400ma_less_energy",
            "true",
            &less_energy.map_or("n/a".to_string(), |b| b.to_string()),
            "",
        ]);
        csv
    };
    ctx.out.csv("paper_table", &table_csv)?;
    // On a board the figures that need the ground truth (a camera in the paper) say why they
    // are missing; the hall sensors' figures stand beside them.
    let on_board = run.short.truth.is_none();
    let tracked = |v: f64, digits: usize| {
        if on_board {
            "n/a: needs tracking".to_string()
        } else {
            num(v, digits)
        }
    };
    let metered = |v: f64, digits: usize| {
        if on_board {
            "n/a: needs current sensing".to_string()
        } else {
            num(v, digits)
        }
    };
    let hall_mean = |s: &super::gait::GaitSummary| crate::stats::mean(&s.delta_hall);
    let mut t = Table::new(&["quantity", "paper", "this run", "difference", "kind"]);
    t.row(&[
        "δ, mean segment length change (mm)".to_string(),
        num(reference::DELTA_MM, 2),
        tracked(short.delta_truth_mean_mm, 2),
        rel_diff(short.delta_truth_mean_mm, reference::DELTA_MM),
        "fitted".to_string(),
    ]);
    t.row(&[
        "hall sensors: swing per cycle, short / long wave (V^-1/3)".to_string(),
        "(Fig. 18 law)".to_string(),
        format!(
            "{} / {}",
            num(hall_mean(&short), 4),
            num(hall_mean(&long), 4)
        ),
        String::new(),
        "predicted".to_string(),
    ]);
    t.row(&[
        "eq. 6 speed δ·N_w·l_w·f, short wave (mm/s)".to_string(),
        num(reference::SPEED_THEORY_MM_S, 2),
        tracked(short.speed_theory_mm_s, 2),
        rel_diff(short.speed_theory_mm_s, reference::SPEED_THEORY_MM_S),
        "fitted".to_string(),
    ]);
    t.row(&[
        "measured speed, short wave (mm/s)".to_string(),
        num(reference::SPEED_MEASURED_MM_S, 2),
        tracked(short.speed_measured_mm_s, 2),
        rel_diff(short.speed_measured_mm_s, reference::SPEED_MEASURED_MM_S),
        "predicted".to_string(),
    ]);
    t.row(&[
        "measured below eq. 6 by".to_string(),
        rel_diff(reference::SPEED_MEASURED_MM_S, reference::SPEED_THEORY_MM_S),
        rel_diff(short.speed_measured_mm_s, short.speed_theory_mm_s),
        String::new(),
        "predicted".to_string(),
    ]);
    let long_slower = long.speed_measured_mm_s < short.speed_measured_mm_s;
    t.row(&[
        "measured speed, long wave (mm/s)".to_string(),
        "below short wave".to_string(),
        if long.speed_measured_mm_s.is_finite() {
            format!(
                "{} ({})",
                num(long.speed_measured_mm_s, 2),
                if long_slower { "below" } else { "NOT below" }
            )
        } else {
            tracked(f64::NAN, 2)
        },
        String::new(),
        "predicted".to_string(),
    ]);
    let r_scene = run
        .scene_resistance_ohm
        .map(|(m, a)| format!(", R = {m:.0}–{a:.0} Ω"))
        .unwrap_or_default();
    t.row(&[
        format!("energy per 400 mA, 200 ms pulse (J{r_scene})"),
        format!("≈ {}", num(reference::ENERGY_PER_PULSE_J, 1)),
        metered(short.energy_per_pulse_j, 2),
        rel_diff(short.energy_per_pulse_j, reference::ENERGY_PER_PULSE_J),
        "predicted".to_string(),
    ]);
    if let Some(c) = run.coil_geometry {
        t.row(&[
            format!(
                "  … with the coil-geometry R = {:.0} Ω in both phases (J)",
                c.resistance_ohm
            ),
            "(≈ 100 Ω implied)".to_string(),
            num(c.energy_per_pulse_j, 2),
            rel_diff(c.energy_per_pulse_j, reference::ENERGY_PER_PULSE_J),
            "predicted".to_string(),
        ]);
    }
    let yes = |b: Option<bool>| match b {
        Some(true) => "yes",
        Some(false) => "no",
        None => "n/a",
    };
    let lv = |ma: f64| {
        run.sweep
            .levels
            .iter()
            .find(|l| (l.current_ma - ma).abs() < 1e-6)
            .copied()
    };
    let (l200, l400) = (lv(200.0), lv(400.0));
    t.row(&[
        "Fig. 12: 400 mA reaches the contraction sooner".to_string(),
        "yes".to_string(),
        format!(
            "{} ({} s vs {} s)",
            yes(faster),
            num(l400.map(|l| l.time_to_target_s).unwrap_or(f64::NAN), 2),
            num(l200.map(|l| l.time_to_target_s).unwrap_or(f64::NAN), 2)
        ),
        String::new(),
        "predicted".to_string(),
    ]);
    t.row(&[
        "Fig. 12: 400 mA spends less energy to get there".to_string(),
        "yes".to_string(),
        if on_board {
            metered(f64::NAN, 2)
        } else {
            format!(
                "{} ({} J vs {} J)",
                yes(less_energy),
                num(l400.map(|l| l.energy_to_target_j).unwrap_or(f64::NAN), 2),
                num(l200.map(|l| l.energy_to_target_j).unwrap_or(f64::NAN), 2)
            )
        },
        String::new(),
        "predicted".to_string(),
    ]);
    t.row(&[
        format!(
            "calibrated optimum τ (ms), {}",
            run.calibration.drive_text()
        ),
        format!("≈ {}", num(reference::TAU_OPT_MS, 0)),
        num(run.calibration.tau_opt_ms, 0),
        rel_diff(run.calibration.tau_opt_ms, reference::TAU_OPT_MS),
        "predicted".to_string(),
    ]);
    if let Some(m) = &run.model {
        let recovery = m.pulse.recovery_s.unwrap_or(f64::NAN);
        t.row(&[
            "recovery after one 400 mA × 200 ms pulse, segment bench (s)".to_string(),
            format!("≈ {}", num(reference::RECOVERY_S, 1)),
            if recovery.is_finite() {
                num(recovery, 2)
            } else {
                "not within 8 s".to_string()
            },
            rel_diff(recovery, reference::RECOVERY_S),
            "predicted".to_string(),
        ]);
        t.row(&[
            "back-slip per cycle, short / long wave (mm)".to_string(),
            "(long: poor anchoring)".to_string(),
            format!(
                "{} / {}",
                num(m.short.back_slip_per_cycle_m * 1e3, 2),
                num(m.long.back_slip_per_cycle_m * 1e3, 2)
            ),
            String::new(),
            "predicted".to_string(),
        ]);
        t.row(&[
            "segments anchoring (≥ 10 % of the weight), short / long wave".to_string(),
            "3 (short wave)".to_string(),
            format!(
                "{} / {}",
                num(m.short.mean_anchors, 2),
                num(m.long.mean_anchors, 2)
            ),
            String::new(),
            "predicted".to_string(),
        ]);
    }
    let subtitle = format!(
        "meshworm-bench paper — {} cycles per gait, {} (the hall sensors' noise), on {}",
        args.cycles,
        ctx.out.run().seed_text(),
        run.short.target
    );
    let mut notes = vec![format!("δ and speeds: {source}.")];
    if run.short.truth.is_some() {
        notes.push(format!(
            "Long wave: each coil is pulsed twice per cycle; δ {} mm, hottest coil {} °C (short wave {} °C), \
             {} interlock trip(s) (short wave {}).",
            num(long.delta_truth_mean_mm, 2),
            num(long.peak_coil_c, 0),
            num(short.peak_coil_c, 0),
            trips(&run.long),
            trips(&run.short)
        ));
    }
    notes.push(format!(
        "Fig. 12 on {}: drive levels as duty (I/{:.0} mA)² (equal Joule power); target contraction {} {}.",
        run.sweep.target_description,
        run.sweep.full_scale_a * 1000.0,
        num(run.sweep.target, 2),
        run.sweep.unit
    ));
    notes.push(format!(
        "Fig. 19 on {}: {}",
        run.calibration.target,
        run.calibration.drive_note()
    ));
    notes.push(format!(
        "Kind: `fitted` rows restate a fit to the paper ({}: see meshworm_sim::fitting::FITTED); \
         `input` rows are scene values; every `predicted` row comes out of the model.",
        meshworm_sim::fitting::FITTED
            .iter()
            .map(|f| format!("{} fitted to {}", f.key, f.figure))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    if let Some(sens) = run.model.as_ref().and_then(|m| m.sensitivity.as_ref()) {
        notes.push(sensitivity_note(sens));
    }
    // before the report, which embeds every figure written so far
    if let Some(sens) = run.model.as_ref().and_then(|m| m.sensitivity.as_ref()) {
        write_sensitivity(sens, &ctx.out)?;
    }
    let report = Report {
        title: "Meshworm: the paper's results on this run".to_string(),
        subtitle: subtitle.clone(),
        table: &t,
        notes: notes.clone(),
    }
    .write(&ctx.out)?;
    if ctx.out.is_json() {
        let m = run.model.as_ref();
        let mut v = json!({
            "speed_below_eq6": finite(1.0 - short.speed_measured_mm_s / short.speed_theory_mm_s),
            "recovery_s": m.and_then(|m| m.pulse.recovery_s).map(finite),
            "recovery_pulse_ms": meshworm_sim::fitting::RECOVERY_PULSE_MS,
            "short_wave_back_slip_per_cycle_mm": m.map(|m| finite(m.short.back_slip_per_cycle_m * 1e3)),
            "short_wave_mean_anchors": m.map(|m| finite(m.short.mean_anchors)),
            "long_wave_back_slip_per_cycle_mm": m.map(|m| finite(m.long.back_slip_per_cycle_m * 1e3)),
            "long_wave_mean_anchors": m.map(|m| finite(m.long.mean_anchors)),
            "fitted_parameters": meshworm_sim::fitting::FITTED.iter().map(|f| json!({
                "key": f.key, "figure": f.figure, "how": f.how,
            })).collect::<Vec<_>>(),
            "sensitivity": m.and_then(|m| m.sensitivity.as_ref()).map(sensitivity_json),
        });
        let provenance: serde_json::Map<String, serde_json::Value> = FIGURE_KEYS
            .iter()
            .map(|&k| (k.to_string(), json!(provenance_of(k))))
            .collect();
        v["provenance"] = serde_json::Value::Object(provenance);
        let rest = json!({
            "delta_mm": finite(short.delta_truth_mean_mm),
            "speed_theory_mm_s": finite(short.speed_theory_mm_s),
            "speed_measured_mm_s": finite(short.speed_measured_mm_s),
            "speed_long_wave_mm_s": finite(long.speed_measured_mm_s),
            "speed_long_wave_theory_mm_s": finite(long.speed_theory_mm_s),
            "energy_per_pulse_j": finite(short.energy_per_pulse_j),
            "energy_per_pulse_coil_geometry_j": run.coil_geometry.map(|c| finite(c.energy_per_pulse_j)),
            "coil_resistance_martensite_ohm": run.scene_resistance_ohm.map(|r| finite(r.0)),
            "coil_resistance_austenite_ohm": run.scene_resistance_ohm.map(|r| finite(r.1)),
            "coil_resistance_geometry_ohm": run.coil_geometry.map(|c| finite(c.resistance_ohm)),
            "tau_opt_ms": finite(run.calibration.tau_opt_ms),
            "calibration_duty": run.calibration.duty,
            "calibration_current_equivalent_ma": run.calibration.current_equivalent_ma.map(finite),
            "calibration_iterations": run.calibration.iterations.len(),
            "fig12_400ma_faster": faster,
            "fig12_400ma_less_energy": less_energy,
            "fig12_levels": super::sweep::sweep_json(&run.sweep)["levels"].clone(),
            "fig12_points": super::sweep::sweep_json(&run.sweep)["points"].clone(),
            "delta_per_segment_mm": short.delta_truth_mm.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
            "peak_coil_short_wave_c": finite(short.peak_coil_c),
            "peak_coil_long_wave_c": finite(long.peak_coil_c),
            "delta_long_wave_mm": finite(long.delta_truth_mean_mm),
            "interlock_trips_short_wave": trips(&run.short),
            "interlock_trips_long_wave": trips(&run.long),
            "cycles": args.cycles,
            "seed": ctx.global.seed,
            "measured_from": source,
            "run_time_s": elapsed,
            "output_dir": ctx.out.dir().display().to_string(),
            "report": report.display().to_string(),
        });
        if let (Some(a), Some(b)) = (v.as_object_mut(), rest.as_object()) {
            for (k, x) in b {
                a.insert(k.clone(), x.clone());
            }
        }
        return ctx.out.json(&v);
    }
    ctx.out.say(subtitle);
    ctx.out.say(t);
    for note in &notes {
        ctx.out.say(note);
    }
    ctx.out.say_written();
    ctx.out
        .say(format!("run time {:.1} s", started.elapsed().as_secs_f64()));
    Ok(())
}

/// `sensitivity` of `paper --json`: figure → parameter → `[low, high]` (the figure with the
/// parameter at −20 % and +20 %), with the nominal, the elasticities and the no-knife-edge
/// verdict.
fn sensitivity_json(s: &meshworm_sim::sensitivity::Sensitivity) -> serde_json::Value {
    let mut bands = serde_json::Map::new();
    let mut elasticities = serde_json::Map::new();
    for (fig, by_param) in &s.bands {
        let mut b = serde_json::Map::new();
        let mut e = serde_json::Map::new();
        for (key, band) in by_param {
            b.insert(
                (*key).to_string(),
                json!([band.low.map(finite), band.high.map(finite)]),
            );
            e.insert((*key).to_string(), json!(band.elasticity.map(finite)));
        }
        bands.insert((*fig).to_string(), serde_json::Value::Object(b));
        elasticities.insert((*fig).to_string(), serde_json::Value::Object(e));
    }
    let mut out = serde_json::Value::Object(bands);
    out["nominal"] = json!(
        s.nominal
            .iter()
            .map(|(k, v)| ((*k).to_string(), json!(finite(*v))))
            .collect::<serde_json::Map<_, _>>()
    );
    out["elasticities"] = serde_json::Value::Object(elasticities);
    out["step"] = json!(meshworm_sim::sensitivity::STEP);
    out["parameters"] = json!(
        meshworm_sim::sensitivity::UNCERTAIN
            .iter()
            .map(|p| json!({"key": p.key, "source": p.source}))
            .collect::<Vec<_>>()
    );
    out["knife_edges"] = json!(
        s.knife_edges()
            .iter()
            .map(|k| json!({"key": k.key, "speeds_mm_s": [k.speeds.0, k.speeds.1], "nominal_mm_s": k.nominal}))
            .collect::<Vec<_>>()
    );
    out["interlock_trips"] = json!(
        s.trips
            .iter()
            .map(|(k, end, n)| json!({"key": k, "end": end, "trips": n}))
            .collect::<Vec<_>>()
    );
    out
}

/// One line on the sensitivity study: the widest band of the short-wave speed and the knife
/// edges, if any.
fn sensitivity_note(s: &meshworm_sim::sensitivity::Sensitivity) -> String {
    let nominal = s
        .nominal
        .get("speed_measured_mm_s")
        .copied()
        .unwrap_or(f64::NAN);
    let (mut lo, mut hi) = (nominal, nominal);
    let mut widest = ("", 0.0_f64);
    if let Some(bands) = s.bands.get("speed_measured_mm_s") {
        for (key, b) in bands {
            for v in [b.low, b.high].into_iter().flatten() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
            if let Some(e) = b.elasticity
                && e.abs() > widest.1.abs()
            {
                widest = (key, e);
            }
        }
    }
    let edges = s.knife_edges();
    let bands: Vec<String> = meshworm_sim::sensitivity::FIGURES
        .iter()
        .filter_map(|fig| {
            let n = *s.nominal.get(fig)?;
            let (mut lo, mut hi) = (n, n);
            for b in s.bands.get(fig)?.values() {
                for v in [b.low, b.high].into_iter().flatten() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            Some(format!("{fig} {lo:.3}–{hi:.3} (nominal {n:.3})"))
        })
        .collect();
    format!(
        "Sensitivity (each of {} uncertain parameters ±{:.0} % on its own): short-wave speed \
         {:.2}–{:.2} mm/s around {:.2}; largest elasticity {} = {:.2}; {}. Bands: {}.",
        meshworm_sim::sensitivity::UNCERTAIN.len(),
        meshworm_sim::sensitivity::STEP * 100.0,
        lo,
        hi,
        nominal,
        widest.0,
        widest.1,
        if edges.is_empty() {
            "no knife edge (none stops the worm or moves its speed by more than 2×)".to_string()
        } else {
            format!(
                "KNIFE EDGE: {}",
                edges.iter().map(|k| k.key).collect::<Vec<_>>().join(", ")
            )
        },
        bands.join("; ")
    )
}

/// The sensitivity as a CSV (figure, parameter, low, nominal, high, elasticity) and a plot of
/// the short-wave speed's elasticities.
fn write_sensitivity(s: &meshworm_sim::sensitivity::Sensitivity, out: &Output) -> Result<()> {
    let mut csv = crate::output::Csv::new(&[
        "figure",
        "parameter",
        "low_minus_20pct",
        "nominal",
        "high_plus_20pct",
        "elasticity",
    ]);
    let text = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for (fig, bands) in &s.bands {
        for (key, b) in bands {
            csv.push_text(&[
                (*fig).to_string(),
                (*key).to_string(),
                text(b.low),
                text(s.nominal.get(fig).copied()),
                text(b.high),
                text(b.elasticity),
            ]);
        }
    }
    out.csv("sensitivity", &csv)?;
    let keys: Vec<&str> = meshworm_sim::sensitivity::UNCERTAIN
        .iter()
        .map(|p| p.key)
        .collect();
    let mut chart = crate::output::plot::Chart::new(
        "Sensitivity: elasticity d ln(figure) / d ln(parameter), each parameter ±20 % alone",
        "uncertain parameter (index in the labels)",
        "elasticity (1)",
    );
    for fig in ["speed_measured_mm_s", "speed_long_wave_mm_s", "recovery_s"] {
        let Some(bands) = s.bands.get(fig) else {
            continue;
        };
        let (points, labels): (Vec<(f64, f64)>, Vec<String>) = keys
            .iter()
            .enumerate()
            .filter_map(|(i, k)| {
                let e = bands.get(k)?.elasticity?;
                Some((((i + 1) as f64, e), format!("{}", i + 1)))
            })
            .unzip();
        chart = chart.with(crate::output::plot::Series::marked(fig, points).labelled(labels));
    }
    out.plot("sensitivity", &[chart])?;
    Ok(())
}
