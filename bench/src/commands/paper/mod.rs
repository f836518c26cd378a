//! `paper`: every experiment on the paper scene, printed as one side-by-side table — the
//! quantity, the paper's value, this run's value and the difference.
//!
//! The paper's numbers live here only as the reference column ([`mod@reference`]); every figure
//! in the "this run" column comes out of the run. On the emulator δ and the speeds are
//! measured from the ground truth (segment lengths and body position), as the paper measured
//! them with a camera; on a board they would need external tracking and show "n/a".

use std::time::Instant;

use anyhow::Result;
use serde_json::json;

mod measure;
mod sensitivity;

use super::Context;
use super::gait::finite;
use crate::cli::PaperArgs;
use crate::output::Table;
use crate::output::report::Report;
use crate::output::table::{num, rel_diff};
use measure::{measure, trips};
use sensitivity::{sensitivity_json, sensitivity_note, write_sensitivity};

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
                // The paper's robot walked forward in this mode: a speed ≤ 0 is a miss, not
                // "below the short wave".
                if long.speed_measured_mm_s <= 0.0 {
                    "does NOT walk forward"
                } else if long_slower {
                    "below"
                } else {
                    "NOT below"
                }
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
