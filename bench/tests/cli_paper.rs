//! `paper --json`: the keys and the ranges of issue 6's Done-when 2.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use support::{files_with, json, num};

fn within(value: f64, reference: f64, fraction: f64) -> bool {
    (value - reference).abs() <= fraction * reference
}

#[test]
fn paper_json_has_the_keys_and_the_paper_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(dir.path(), &["paper"]);
    for key in [
        "delta_mm",
        "speed_theory_mm_s",
        "speed_measured_mm_s",
        "speed_long_wave_mm_s",
        "energy_per_pulse_j",
        "tau_opt_ms",
        "fig12_400ma_faster",
        "fig12_400ma_less_energy",
    ] {
        assert!(v.get(key).is_some(), "missing `{key}` in {v}");
    }
    let delta = num(&v, "delta_mm");
    let theory = num(&v, "speed_theory_mm_s");
    let measured = num(&v, "speed_measured_mm_s");
    let long = num(&v, "speed_long_wave_mm_s");
    let energy = num(&v, "energy_per_pulse_j");
    let recovery = num(&v, "recovery_s");
    // eq. 6 is computed from the run's own δ at f = 0.4 Hz
    assert!((theory - delta * 0.4).abs() < 1e-9, "{v}");
    // δ is the one fitted figure (mesh.braid_turns, sim-target/src/fitting.rs)
    assert!(within(delta, 9.98, 0.01), "δ = {delta} mm: {v}");

    // issue 12: every figure's kind, at most two fitted, the locomotion figures predicted
    let prov = &v["provenance"];
    let mut fitted = Vec::new();
    for key in v.as_object().unwrap().keys() {
        if let Some(kind) = prov.get(key).and_then(|k| k.as_str()) {
            assert!(
                ["input", "fitted", "predicted"].contains(&kind),
                "{key}: {kind}"
            );
            if kind == "fitted" && key != "delta_per_segment_mm" {
                fitted.push(key.clone());
            }
        }
    }
    fitted.sort();
    assert_eq!(fitted, ["delta_mm", "speed_theory_mm_s"], "{prov}");
    for key in [
        "speed_measured_mm_s",
        "speed_below_eq6",
        "speed_long_wave_mm_s",
        "tau_opt_ms",
        "recovery_s",
        "energy_per_pulse_j",
    ] {
        assert_eq!(prov[key], "predicted", "{key}: {prov}");
    }
    // sensitivity: figure → parameter → [low, high] for every uncertain parameter
    let sens = &v["sensitivity"];
    let speed = sens["speed_measured_mm_s"].as_object().unwrap();
    assert!(speed.len() >= 10, "{sens}");
    for (key, band) in speed {
        let band = band.as_array().unwrap();
        assert_eq!(band.len(), 2, "{key}: {band:?}");
        assert!(
            sens["elasticities"]["speed_measured_mm_s"]
                .get(key)
                .is_some()
        );
    }
    assert!(sens["knife_edges"].is_array(), "{sens}");

    // predictions that agree with the paper (the misses are in docs/issue-12-status.md: the
    // short wave runs above eq. 6, τ_opt is long, the knife edge at the mesh interlock)
    assert!(measured > 0.0 && long > 0.0, "{v}");
    assert!(
        long < measured,
        "long wave {long} must be below short wave {measured}: {v}"
    );
    assert_eq!(v["interlock_trips_long_wave"], 0, "{v}");
    assert_eq!(v["interlock_trips_short_wave"], 0, "{v}");
    assert!(
        within(energy, 3.2, 0.25),
        "energy per pulse = {energy} J: {v}"
    );
    assert!(within(recovery, 2.0, 0.3), "recovery = {recovery} s: {v}");
    assert_eq!(v["fig12_400ma_faster"], true, "{v}");
    assert_eq!(v["fig12_400ma_less_energy"], true, "{v}");
    // a sigmoid at the calibration drive (200 mA-equivalent): at least 3 pulse widths end
    // between 10 % and 90 % of the full contraction
    let points: Vec<(f64, f64)> = v["fig12_points"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| (p["current_ma"].as_f64().unwrap_or(0.0) - 200.0).abs() < 1e-6)
        .filter_map(|p| Some((p["pulse_ms"].as_f64()?, p["peak"].as_f64()?)))
        .collect();
    let full = points.iter().map(|p| p.1).fold(0.0, f64::max);
    let partial = points
        .iter()
        .filter(|p| p.1 >= 0.1 * full && p.1 <= 0.9 * full)
        .count();
    assert!(full > 0.0 && partial >= 3, "{points:?}");

    // plots and CSVs of every figure
    let png = files_with(dir.path(), ".png");
    for fig in ["fig12", "fig14", "fig15", "fig16", "fig17", "fig19"] {
        assert!(
            png.iter().any(|f| f.starts_with(fig)),
            "no {fig} plot in {png:?}"
        );
    }
    assert!(files_with(dir.path(), ".csv").contains(&"paper_table.csv".to_string()));
}

#[test]
fn paper_is_deterministic_for_a_seed() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let args = ["--seed", "7", "paper", "--cycles", "4", "--iterations", "3"];
    let first = json(a.path(), &args);
    let second = json(b.path(), &args);
    for key in [
        "delta_mm",
        "speed_measured_mm_s",
        "speed_long_wave_mm_s",
        "energy_per_pulse_j",
        "tau_opt_ms",
    ] {
        assert_eq!(
            first[key], second[key],
            "`{key}` differs between two runs with one seed"
        );
    }
    assert_eq!(first["cycles"], 4);
}

/// The long-wave row never calls a worm that does not move forward "below the short wave":
/// the text agrees with the sign of the JSON's `speed_long_wave_mm_s` (same seed, same run).
#[test]
fn the_long_wave_row_says_when_the_worm_does_not_walk_forward() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["paper", "--cycles", "4", "--iterations", "3"];
    let v = json(dir.path(), &args);
    let speed = num(&v, "speed_long_wave_mm_s");
    let out = support::bench(dir.path()).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let row = text
        .lines()
        .find(|l| l.starts_with("measured speed, long wave"))
        .unwrap_or_else(|| panic!("no long-wave row in\n{text}"));
    assert_eq!(
        row.contains("does NOT walk forward"),
        speed <= 0.0,
        "long wave {speed} mm/s: {row}"
    );
}
