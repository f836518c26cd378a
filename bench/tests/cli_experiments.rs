//! Every experiment subcommand against the emulator, with short runs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use support::{fails, files_with, json, num};

#[test]
fn pulse_records_a_contraction_and_writes_csv_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(
        dir.path(),
        &[
            "pulse",
            "--channel",
            "0",
            "--ms",
            "200",
            "--duty",
            "1",
            "--record-ms",
            "1500",
        ],
    );
    assert!(v["samples"].as_u64().unwrap() > 50, "{v}");
    assert!(
        num(&v, "contraction_peak_mm") > 0.1,
        "the segment contracts: {v}"
    );
    assert!(
        num(&v, "hall_delta_peak") > 0.0,
        "the hall sensor sees it: {v}"
    );
    assert!(num(&v, "energy_j") > 0.0, "{v}");
    assert!(
        files_with(dir.path(), ".csv")
            .iter()
            .any(|f| f.starts_with("pulse"))
    );
    assert_eq!(files_with(dir.path(), ".png"), ["pulse_response.png"]);
    assert_eq!(files_with(dir.path(), ".svg"), ["pulse_response.svg"]);
}

#[test]
fn pulse_by_current_converts_to_duty() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(
        dir.path(),
        &[
            "pulse",
            "--ms",
            "100",
            "--current-ma",
            "200",
            "--record-ms",
            "300",
        ],
    );
    // 200 mA of Joule heating from the scene's full-duty supply: duty (I/I_full)².
    let duty = num(&v, "duty");
    assert!(duty > 0.0 && duty < 1.0, "{v}");
}

#[test]
fn pulse_bad_inputs_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let e = fails(dir.path(), &["pulse", "--duty", "1", "--channel", "200"]);
    assert!(e.contains("channel"), "{e}");
    let e = fails(dir.path(), &["pulse", "--duty", "1.5"]);
    assert!(e.contains("duty"), "{e}");
    let e = fails(dir.path(), &["pulse", "--current-ma", "5000"]);
    assert!(e.contains("mA"), "{e}");
    // longer than the board's max on-time: the firmware refuses, the bench says so
    let e = fails(
        dir.path(),
        &["pulse", "--duty", "1", "--ms", "5000", "--record-ms", "100"],
    );
    assert!(e.contains("refused"), "{e}");
    fails(
        dir.path(),
        &["pulse", "--duty", "0.5", "--current-ma", "100"],
    );
}

#[test]
fn gait_short_wave_moves_forward_with_truth_beside_sensors() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(
        dir.path(),
        &[
            "gait",
            "--mode",
            "short",
            "--cycles",
            "3",
            "--settle-cycles",
            "1",
        ],
    );
    assert_eq!(v["segments"], 5);
    assert!(num(&v, "delta_mm") > 0.5, "{v}");
    assert!(num(&v, "distance_mm") > 0.0, "forward: {v}");
    assert!(num(&v, "energy_per_pulse_j") > 0.0, "{v}");
    assert_eq!(v["pulses"], 15, "{v}");
    assert_eq!(v["hall_delta_per_segment"].as_array().unwrap().len(), 5);
    assert!(v["radius_swing_hall_mm"][0].as_f64().unwrap() > 0.0, "{v}");
    let csv = files_with(dir.path(), ".csv");
    assert!(csv.contains(&"short-wave_truth.csv".to_string()), "{csv:?}");
    assert!(
        csv.contains(&"short-wave_sensors.csv".to_string()),
        "{csv:?}"
    );
    let png = files_with(dir.path(), ".png");
    assert!(png.iter().any(|f| f.starts_with("fig14")), "{png:?}");
    assert!(png.iter().any(|f| f.starts_with("fig15")), "{png:?}");
}

#[test]
fn gait_custom_and_bad_gaits() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(
        dir.path(),
        &[
            "gait",
            "--mode",
            "custom",
            "--waves",
            "1",
            "--wave-length",
            "2",
            "--cycles",
            "2",
            "--settle-cycles",
            "1",
        ],
    );
    assert_eq!(v["wave_length"], 2);
    let e = fails(
        dir.path(),
        &[
            "gait",
            "--mode",
            "custom",
            "--waves",
            "3",
            "--wave-length",
            "2",
        ],
    );
    assert!(e.contains("does not fit"), "{e}");
    let e = fails(dir.path(), &["gait", "--mode", "custom"]);
    assert!(e.contains("--waves"), "{e}");
    let e = fails(
        dir.path(),
        &["gait", "--cycles", "2", "--settle-cycles", "2"],
    );
    assert!(e.contains("settle"), "{e}");
    let e = fails(dir.path(), &["gait", "--segments", "7"]);
    assert!(e.contains("5 segments"), "{e}");
    let e = fails(dir.path(), &["gait", "--mode", "sideways"]);
    assert!(e.contains("sideways"), "{e}");
}

#[test]
fn speed_compares_eq6_with_the_measurement() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(
        dir.path(),
        &["speed", "--cycles", "3", "--settle-cycles", "1"],
    );
    let theory = num(&v, "speed_theory_mm_s");
    let measured = num(&v, "speed_measured_mm_s");
    let delta = num(&v, "delta_mm");
    assert!(
        (theory - delta * 0.4).abs() < 1e-9,
        "eq. 6 with N_w = l_w = 1, f = 0.4 Hz: {v}"
    );
    assert!(measured > 0.0 && measured.is_finite(), "{v}");
}

#[test]
fn sweep_compares_drive_levels() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(
        dir.path(),
        &[
            "sweep",
            "--currents-ma",
            "200,400",
            "--pulses-ms",
            "200,400",
            "--record-ms",
            "1500",
        ],
    );
    assert_eq!(v["points"].as_array().unwrap().len(), 4, "{v}");
    assert_eq!(v["levels"].as_array().unwrap().len(), 2, "{v}");
    for p in v["points"].as_array().unwrap() {
        // 400 mA for 400 ms would take the wire past its limit (the board allows ≈ 350 ms
        // from cold): refused, nothing done
        if p["current_ma"] == 400.0 && p["pulse_ms"] == 400 {
            assert!(p["refused"].as_str().unwrap().contains("refused"), "{p}");
        } else {
            assert!(p["refused"].is_null(), "{p}");
            assert!(p["energy_total_j"].as_f64().unwrap() > 0.0, "{p}");
        }
    }
    assert_eq!(v["high_current_faster"], true, "{v}");
    assert!(files_with(dir.path(), ".png").contains(&"fig12_radius_vs_time.png".to_string()));
    assert!(files_with(dir.path(), ".csv").contains(&"sweep_summary.csv".to_string()));
}

#[test]
fn sweep_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let e = fails(dir.path(), &["sweep", "--currents-ma", "900"]);
    assert!(e.contains("mA"), "{e}");
    fails(dir.path(), &["sweep", "--target-fraction", "0"]);
}

#[test]
fn calibrate_descends_on_f_obj() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(dir.path(), &["calibrate", "--iterations", "4"]);
    let iterations = v["iterations"].as_array().unwrap();
    assert!(!iterations.is_empty() && iterations.len() <= 4 + 1, "{v}");
    assert!(num(&v, "tau_opt_ms") > 0.0, "{v}");
    assert!(num(&v, "duty") > 0.0 && num(&v, "duty") <= 1.0, "{v}");
    assert!(files_with(dir.path(), ".png").contains(&"fig19_f_obj.png".to_string()));
    assert!(files_with(dir.path(), ".csv").contains(&"fig19_calibration.csv".to_string()));
}

#[test]
fn accuracy_reports_rows_and_writes_the_work_precision_plot() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(
        dir.path(),
        &[
            "accuracy",
            "--scenes",
            "thermal-only,paper",
            "--methods",
            "exprb43,rk4,diffsol-bdf",
            "--tolerances",
            "1e-3,1e-6",
            "--steps-ms",
            "1,0.3",
            "--duration-s",
            "0.3",
            "--repeats",
            "1",
            "--no-production",
        ],
    );
    assert!(!v["cpu"].as_str().unwrap().is_empty(), "{v}");
    assert!(v["load_start"].as_array().unwrap().len() == 3, "{v}");
    let scenes = v["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 2, "{v}");
    for s in scenes {
        let rows = s["rows"].as_array().unwrap();
        // exprb43 at 1e-3, 1e-6 and the scene's own rtol; RK4 at two steps; BDF at two rtols
        assert_eq!(rows.len(), 3 + 2 + 2, "{s}");
        for r in rows {
            for key in [
                "method",
                "label",
                "error",
                "max_by_kind",
                "final_by_kind",
                "wall_s",
                "steps",
                "evaluations",
            ] {
                assert!(r.get(key).is_some(), "row lacks {key}: {r}");
            }
        }
        assert!(s["default_within_10x"].as_bool().unwrap(), "{s}");
        assert!(s["cross_check"][1].as_f64().unwrap() < 1e-6, "{s}");
    }
    // the linear thermal part is exact for the default at any tolerance
    let thermal = &scenes[0];
    assert_eq!(thermal["scene"], "thermal-only");
    for r in thermal["rows"].as_array().unwrap() {
        if r["method"] == "exprb43" {
            assert!(r["error"].as_f64().unwrap() < 1e-9, "{r}");
        }
    }
    assert!(files_with(dir.path(), ".png").contains(&"work_precision.png".to_string()));
    assert!(files_with(dir.path(), ".svg").contains(&"work_precision.svg".to_string()));
    assert!(files_with(dir.path(), ".csv").contains(&"accuracy.csv".to_string()));
}

#[test]
fn accuracy_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let e = fails(dir.path(), &["accuracy", "--methods", "euler"]);
    assert!(e.contains("euler"), "{e}");
    let e = fails(dir.path(), &["accuracy", "--steps-ms", "1,-1"]);
    assert!(e.contains("steps"), "{e}");
    let e = fails(dir.path(), &["--port", "/dev/null", "accuracy"]);
    assert!(e.contains("--port"), "{e}");
}

#[test]
fn a_scene_file_overriding_the_paper_scene_runs() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("warm.toml");
    std::fs::write(
        &scene,
        "base = \"paper\"\nname = \"warm\"\n[environment]\nambient_c = 35.0\n",
    )
    .unwrap();
    let v = json(
        dir.path(),
        &[
            "--sim",
            scene.to_str().unwrap(),
            "pulse",
            "--duty",
            "1",
            "--ms",
            "200",
            "--record-ms",
            "800",
        ],
    );
    assert!(num(&v, "contraction_peak_mm") > 0.0, "{v}");
}

/// The paper's short wave through the bench with step caps from 0.1 ms to the gait's control
/// period (its 500 ms slot) and the scene's own 1 s: speed, δ and the peak temperatures agree
/// within 1 % — the coils' steps are error-controlled, the cap only bounds them.
#[test]
fn gait_figures_do_not_depend_on_the_step_cap() {
    let dir = tempfile::tempdir().unwrap();
    let run = |cap: &str| {
        let scene = dir.path().join(format!("cap-{cap}.toml"));
        std::fs::write(
            &scene,
            format!("base = \"paper\"\nname = \"cap-{cap}\"\n[numerics]\nmax_step_s = {cap}\n"),
        )
        .unwrap();
        json(
            dir.path(),
            &[
                "--sim",
                scene.to_str().unwrap(),
                "gait",
                "--mode",
                "short",
                "--cycles",
                "4",
                "--settle-cycles",
                "1",
            ],
        )
    };
    let reference = run("1.0");
    for cap in ["0.0001", "0.01", "0.5"] {
        let v = run(cap);
        for key in [
            "speed_measured_mm_s",
            "delta_mm",
            "peak_coil_c",
            "peak_mesh_c",
        ] {
            let (a, b) = (num(&v, key), num(&reference, key));
            println!("cap {cap} s: {key} {a} (cap 1 s: {b})");
            assert!(
                (a / b - 1.0).abs() < 0.01,
                "cap {cap} s: {key} {a} against {b} at the scene's 1 s cap"
            );
        }
    }
}
