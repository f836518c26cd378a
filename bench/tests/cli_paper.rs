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
    let tau = num(&v, "tau_opt_ms");
    // eq. 6 is computed from the run's own δ at f = 0.4 Hz
    assert!((theory - delta * 0.4).abs() < 1e-9, "{v}");
    assert!(within(delta, 9.98, 0.15), "δ = {delta} mm: {v}");
    assert!(
        within(measured, 3.47, 0.15),
        "measured speed = {measured} mm/s: {v}"
    );
    assert!(
        measured < theory,
        "measured {measured} must be below eq. 6's {theory}: {v}"
    );
    assert!(
        long < measured,
        "long wave {long} must be below short wave {measured}: {v}"
    );
    assert!(
        within(energy, 3.2, 0.25),
        "energy per pulse = {energy} J: {v}"
    );
    assert!(within(tau, 680.0, 0.25), "τ = {tau} ms: {v}");
    assert_eq!(v["fig12_400ma_faster"], true, "{v}");
    assert_eq!(v["fig12_400ma_less_energy"], true, "{v}");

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
