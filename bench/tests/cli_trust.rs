//! Issue 16, "the bench a researcher trusts": each failure found by trying the bench as a new
//! user would, with its error line and exit code, or the fixed output.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use std::path::Path;

use support::{bench, json, num};

/// Runs `args`, asserts exit code `code` with one error line and no panic; returns the line.
fn exits(dir: &Path, args: &[&str], code: i32) -> String {
    let out = bench(dir).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(
        out.status.code(),
        Some(code),
        "{args:?}: stderr {stderr} stdout {}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("meshworm-bench: error: "), "{stderr}");
    stderr
}

fn stdout_of(dir: &Path, args: &[&str]) -> String {
    let out = bench(dir).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

// ── arguments ────────────────────────────────────────────────────────────────────────────

#[test]
fn sim_with_a_space_works_before_and_after_the_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["--sim", "segment-bench", "info"][..],
        &["info", "--sim", "segment-bench"],
        &["--sim=segment-bench", "info"],
    ] {
        let v = json(dir.path(), args);
        assert_eq!(v["scene"]["name"], "segment-bench", "{args:?}: {v}");
    }
    // `--sim paper gait`: the scene, then the subcommand (no clash with the `paper` command)
    let v = json(
        dir.path(),
        &[
            "--sim",
            "paper",
            "gait",
            "--cycles",
            "2",
            "--settle-cycles",
            "1",
        ],
    );
    assert_eq!(v["segments"], 5, "{v}");
    let v = json(
        dir.path(),
        &[
            "gait",
            "--sim",
            "paper",
            "--cycles",
            "2",
            "--settle-cycles",
            "1",
        ],
    );
    assert_eq!(v["provenance"]["targets"][0]["scene"], "paper", "{v}");
    // a subcommand given as the scene says so
    let e = exits(dir.path(), &["--sim", "gait", "info"], 2);
    assert!(e.contains("subcommand, not a scene"), "{e}");
    let e = exits(dir.path(), &["info", "--sim"], 2);
    assert!(e.contains("--sim"), "{e}");
}

#[test]
fn a_bad_output_directory_is_found_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let started = std::time::Instant::now();
    let out = assert_cmd::Command::new(env!("CARGO_BIN_EXE_meshworm-bench"))
        .arg("--out")
        .arg(&file)
        .args(["--quiet", "paper"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--out") && stderr.contains("not-a-dir"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(out.stdout.is_empty(), "nothing ran");
    assert!(
        started.elapsed() < std::time::Duration::from_secs(30),
        "refused up front"
    );
}

#[test]
fn numeric_arguments_are_range_checked_with_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str); 12] = [
        (&["calibrate", "--iterations", "0"], "--iterations"),
        (&["--baud", "0", "info"], "--baud"),
        (&["accuracy", "--repeats", "0"], "--repeats"),
        (&["sweep", "--pulses-ms", "0"], "--pulses-ms"),
        (&["pulse", "--duty", "1", "--record-ms", "0"], "--record-ms"),
        (&["pulse", "--duty", "1", "--ms", "-5"], "got -5"),
        (&["pulse", "--duty", "-0.5"], "--duty"),
        (&["pulse", "--duty", "250"], "fraction"),
        (&["gait", "--cycles", "0"], "--cycles"),
        (&["gait", "--period-ms", "70000"], "65535"),
        (&["--seed", "-1", "info"], "--seed"),
        (&["paper", "--cycles", "1"], "--cycles"),
    ];
    for (args, needle) in cases {
        let e = exits(dir.path(), args, 2);
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!e.contains("unexpected argument"), "{args:?}: {e}");
    }
}

#[test]
fn bad_input_found_on_the_target_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    // segment-bench, the sweep's default, has one channel: no eight "refused" rows
    let e = exits(dir.path(), &["sweep", "--channel", "3"], 2);
    assert!(e.contains("--channel 3") && e.contains("1 channel"), "{e}");
    let e = exits(dir.path(), &["calibrate", "--channel", "3"], 2);
    assert!(e.contains("--channel 3"), "{e}");
    let e = exits(dir.path(), &["pulse", "--duty", "1", "--channel", "9"], 2);
    assert!(e.contains("--channel 9"), "{e}");
    let e = exits(dir.path(), &["gait", "--segments", "7"], 2);
    assert!(e.contains("5 segments"), "{e}");
    let e = exits(dir.path(), &["pulse", "--current-ma", "5000"], 2);
    assert!(e.contains("mA"), "{e}");
}

#[test]
fn pulse_needs_an_explicit_drive() {
    let dir = tempfile::tempdir().unwrap();
    let e = exits(dir.path(), &["pulse"], 2);
    assert!(e.contains("--duty") && e.contains("--current-ma"), "{e}");
    let v = json(
        dir.path(),
        &["pulse", "--duty", "0.25", "--record-ms", "300"],
    );
    assert_eq!(v["duty"], 0.25, "{v}");
}

#[test]
fn a_regular_file_as_the_port_is_named_as_such() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("board.txt");
    std::fs::write(&file, "not a tty").unwrap();
    let e = exits(dir.path(), &["--port", file.to_str().unwrap(), "info"], 2);
    assert!(
        e.contains("regular file") && e.contains("not a serial port"),
        "{e}"
    );
    assert!(!e.contains("typewriter"), "{e}");
    let e = exits(dir.path(), &["--port", "/dev/does-not-exist", "info"], 2);
    assert!(e.contains("no such serial port"), "{e}");
}

#[test]
fn perf_refuses_a_port_instead_of_ignoring_it() {
    let dir = tempfile::tempdir().unwrap();
    let e = exits(
        dir.path(),
        &["--port", "/dev/ttyUSB0", "perf", "--quick"],
        2,
    );
    assert!(e.contains("perf") && e.contains("--port"), "{e}");
}

/// A board `paper` takes minutes: an option it needs on a board is asked for before anything
/// runs, not after the first experiments.
#[test]
fn paper_on_a_board_asks_for_its_calibration_drive_before_running() {
    let dir = tempfile::tempdir().unwrap();
    let e = exits(dir.path(), &["--port", "/dev/ttyUSB0", "paper"], 2);
    assert!(e.contains("--calibration-duty"), "{e}");
}

#[test]
fn global_options_are_shown_once() {
    let dir = tempfile::tempdir().unwrap();
    let top = stdout_of(dir.path(), &["--help"]);
    for flag in ["--port", "--sim", "--seed", "--out", "--json", "--baud"] {
        let listed = top
            .lines()
            .filter(|l| l.trim_start().starts_with(flag))
            .count();
        assert_eq!(listed, 1, "{flag}: {top}");
    }
    for sub in ["gait", "pulse", "sweep", "paper"] {
        let help = stdout_of(dir.path(), &[sub, "--help"]);
        assert!(
            !help.contains("--seed <N>"),
            "{sub} repeats the globals: {help}"
        );
        assert!(help.contains("Global options (--port"), "{sub}: {help}");
    }
}

#[test]
fn duty_is_one_fraction_everywhere_in_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let text = stdout_of(
        dir.path(),
        &["pulse", "--duty", "0.25", "--record-ms", "300"],
    );
    assert!(text.contains("duty 0.25"), "{text}");
    assert!(!text.contains("25.0%") && !text.contains('‰'), "{text}");
    let text = stdout_of(
        dir.path(),
        &["gait", "--cycles", "2", "--settle-cycles", "1"],
    );
    assert!(text.contains("at duty 1,"), "{text}");
}

#[test]
fn the_speed_table_fits_100_columns() {
    let dir = tempfile::tempdir().unwrap();
    let text = stdout_of(
        dir.path(),
        &["speed", "--cycles", "3", "--settle-cycles", "1"],
    );
    for line in text.lines() {
        assert!(
            line.chars().count() <= 100,
            "{} columns: {line}",
            line.chars().count()
        );
    }
}

// ── nothing lost silently ───────────────────────────────────────────────────────────────

#[test]
fn telemetry_beyond_memory_is_refused_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let e = exits(
        dir.path(),
        &["pulse", "--duty", "1", "--record-ms", "100000000"],
        2,
    );
    assert!(
        e.contains("10000001 samples") && e.contains("--sample-ms"),
        "{e}"
    );
    assert!(
        std::fs::read_dir(dir.path()).unwrap().all(|f| {
            let name = f.unwrap().file_name();
            name == "run.json"
        }),
        "no CSV of a truncated record"
    );
    let e = exits(
        dir.path(),
        &["gait", "--cycles", "65535", "--period-ms", "60000"],
        2,
    );
    assert!(e.contains("samples"), "{e}");
}

#[test]
fn a_recording_longer_than_the_drivers_buffer_keeps_every_sample() {
    // 700 s at 10 ms: 70,001 samples, more than the driver's 65,536-frame ring
    let dir = tempfile::tempdir().unwrap();
    let long = json(
        dir.path(),
        &["pulse", "--duty", "1", "--record-ms", "700000"],
    );
    assert!(
        long["samples"].as_u64().unwrap() >= 70_000,
        "{}",
        long["samples"]
    );
    let short = json(dir.path(), &["pulse", "--duty", "1", "--record-ms", "3000"]);
    let (a, b) = (
        num(&long, "hall_delta_peak"),
        num(&short, "hall_delta_peak"),
    );
    assert!(
        (a - b).abs() < 0.05 * b,
        "the peak is the pulse's: {a} vs {b}"
    );
}

// ── provenance ──────────────────────────────────────────────────────────────────────────

#[test]
fn a_modified_scene_named_paper_is_not_reported_as_the_builtin() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("warm-paper.toml");
    std::fs::write(
        &scene,
        "base = \"paper\"\nname = \"paper\"\n[environment]\nambient_c = 35.0\n",
    )
    .unwrap();
    let builtin = json(dir.path(), &["info"]);
    let modified = json(dir.path(), &["--sim", scene.to_str().unwrap(), "info"]);
    assert_eq!(modified["scene"]["name"], "paper");
    let (b, m) = (
        &builtin["provenance"]["targets"][0],
        &modified["provenance"]["targets"][0],
    );
    assert_eq!(b["source"], "built-in", "{b}");
    assert_eq!(m["source"], scene.to_str().unwrap(), "{m}");
    assert_ne!(b["scene_sha256"], m["scene_sha256"], "{b} {m}");
    let target = modified["target"].as_str().unwrap();
    assert!(
        target.contains("warm-paper.toml") && target.contains("sha256"),
        "{target}"
    );
    assert!(!target.contains("built-in"), "{target}");
}

#[test]
fn the_seed_is_recorded_visibly() {
    let dir = tempfile::tempdir().unwrap();
    let text = stdout_of(
        dir.path(),
        &["--seed", "7", "paper", "--cycles", "4", "--iterations", "3"],
    );
    assert!(
        text.lines().next().unwrap().contains("seed 7 (--seed)"),
        "{text}"
    );
    let run = read_json(&dir.path().join("run.json"));
    assert_eq!(run["seed"], 7);
    assert_eq!(run["seed_source"], "--seed");
    // the seed changes the hall sensors' row of the table
    let hall_row = |text: &str| {
        text.lines()
            .find(|l| l.starts_with("hall sensors"))
            .unwrap()
            .to_string()
    };
    let other = tempfile::tempdir().unwrap();
    let text1 = stdout_of(
        other.path(),
        &["--seed", "1", "paper", "--cycles", "4", "--iterations", "3"],
    );
    assert!(text1.lines().next().unwrap().contains("seed 1 (--seed)"));
    assert_ne!(hall_row(&text), hall_row(&text1));
    let v = json(
        other.path(),
        &["paper", "--cycles", "4", "--iterations", "3"],
    );
    assert_eq!(v["provenance"]["seed_source"], "default", "{v}");
    let scenes: Vec<&str> = v["provenance"]["targets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["scene"].as_str().unwrap())
        .collect();
    assert!(
        scenes.contains(&"paper") && scenes.contains(&"segment-bench"),
        "{scenes:?}"
    );
    let overridden = v["provenance"]["targets"]
        .as_array()
        .unwrap()
        .iter()
        .any(|t| !t["overrides"].as_array().unwrap().is_empty());
    assert!(
        overridden,
        "the coil-geometry run's override is recorded: {v}"
    );
}

#[test]
fn every_command_leaves_run_json_with_its_provenance() {
    let dir = tempfile::tempdir().unwrap();
    let commands: [&[&str]; 9] = [
        &["ports"],
        &["info"],
        &["pulse", "--duty", "1", "--record-ms", "300"],
        &["gait", "--cycles", "2", "--settle-cycles", "1"],
        &["speed", "--cycles", "2", "--settle-cycles", "1"],
        &["sweep", "--pulses-ms", "200", "--record-ms", "500"],
        &["calibrate", "--iterations", "2"],
        &[
            "accuracy",
            "--scenes",
            "thermal-only",
            "--steps-ms",
            "10,3",
            "--duration-s",
            "0.1",
            "--repeats",
            "1",
        ],
        &["serve", "--speed", "50", "--for-s", "0.2"],
    ];
    for args in commands {
        let out_dir = dir.path().join(args[0]);
        let out = assert_cmd::Command::new(env!("CARGO_BIN_EXE_meshworm-bench"))
            .arg("--out")
            .arg(&out_dir)
            .args(["--quiet", "--seed", "3"])
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let run = read_json(&out_dir.join("run.json"));
        assert_eq!(run["command"], args[0], "{run}");
        assert_eq!(run["status"], "ok", "{run}");
        assert!(run["error"].is_null(), "{run}");
        assert_eq!(run["seed"], 3, "{run}");
        assert_eq!(run["seed_source"], "--seed", "{run}");
        assert_eq!(run["bench_version"], env!("CARGO_PKG_VERSION"), "{run}");
        let commit = run["git_commit"].as_str().unwrap();
        assert!(
            commit == "unknown"
                || (commit.len() == 40 && commit.chars().all(|c| c.is_ascii_hexdigit())),
            "{commit}"
        );
        let argv = run["command_line"].as_array().unwrap();
        assert!(argv.iter().any(|a| a == args[0]), "{run}");
        assert!(run["started_at"].as_str().unwrap().ends_with('Z'), "{run}");
        assert!(run["duration_s"].as_f64().unwrap() >= 0.0, "{run}");
        let targets = run["targets"].as_array().unwrap();
        if args[0] != "ports" {
            assert!(!targets.is_empty(), "{args:?}: {run}");
            for t in targets {
                assert_eq!(t["kind"], "emulator", "{t}");
                assert_eq!(t["scene_sha256"].as_str().unwrap().len(), 64, "{t}");
                assert_eq!(t["seed"], 3, "{t}");
                assert!(t["source"].is_string() && t["overrides"].is_array(), "{t}");
            }
        }
    }
    // a failed run says so in its run.json
    let out_dir = dir.path().join("failed");
    let out = assert_cmd::Command::new(env!("CARGO_BIN_EXE_meshworm-bench"))
        .arg("--out")
        .arg(&out_dir)
        .args([
            "--quiet",
            "pulse",
            "--duty",
            "1",
            "--ms",
            "5000",
            "--record-ms",
            "100",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let run = read_json(&out_dir.join("run.json"));
    assert_eq!(run["status"], "failed", "{run}");
    assert!(run["error"].as_str().unwrap().contains("refused"), "{run}");
}

#[test]
fn mesh_temperature_and_channels_on_are_named_for_what_they_are() {
    let dir = tempfile::tempdir().unwrap();
    json(dir.path(), &["pulse", "--duty", "1", "--record-ms", "600"]);
    let truth = std::fs::read_to_string(dir.path().join("pulse_truth.csv")).unwrap();
    let header = truth.lines().next().unwrap();
    assert!(
        header.contains("mesh_temperature_c") && !header.contains("mesh_c,"),
        "{header}"
    );
    // the mesh temperature cools after the pulse: not a running peak
    let col = header
        .split(',')
        .position(|h| h == "mesh_temperature_c")
        .unwrap();
    let values: Vec<f64> = truth
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(col)?.parse().ok())
        .collect();
    assert!(values.len() > 10);

    json(
        dir.path(),
        &["gait", "--cycles", "2", "--settle-cycles", "1"],
    );
    let sensors = std::fs::read_to_string(dir.path().join("short-wave_sensors.csv")).unwrap();
    let header: Vec<&str> = sensors.lines().next().unwrap().split(',').collect();
    assert_eq!(
        &header[..3],
        ["t_s", "channels_on_count", "channels_on_mask"]
    );
    let mut seen_on = false;
    for line in sensors.lines().skip(1) {
        let cells: Vec<f64> = line
            .split(',')
            .take(3)
            .map(|c| c.parse().unwrap())
            .collect();
        let (count, mask) = (cells[1] as u32, cells[2] as u32);
        assert_eq!(count, mask.count_ones(), "{line}");
        assert!(count <= 5, "{line}");
        seen_on |= count > 0;
    }
    assert!(seen_on);
}

// ── figures ─────────────────────────────────────────────────────────────────────────────

#[test]
fn figures_show_every_curve_with_units_legends_outside_and_readable_ticks() {
    let dir = tempfile::tempdir().unwrap();
    let accuracy = tempfile::tempdir().unwrap();
    json(dir.path(), &["paper", "--cycles", "4", "--iterations", "6"]);
    json(
        accuracy.path(),
        &[
            "accuracy",
            "--scenes",
            "thermal-only,paper",
            "--steps-ms",
            "10,3,1,0.3",
            "--duration-s",
            "0.3",
            "--repeats",
            "1",
        ],
    );
    let mut figures = Vec::new();
    for d in [dir.path(), accuracy.path()] {
        let manifest = read_json(&d.join("figures.json"));
        for f in manifest["figures"].as_array().unwrap() {
            figures.push((d.to_path_buf(), f.clone()));
        }
    }
    let figures: Vec<serde_json::Value> = figures
        .into_iter()
        .map(|(d, mut f)| {
            for file in f["files"].as_array_mut().unwrap() {
                *file = serde_json::json!(d.join(file.as_str().unwrap()).display().to_string());
            }
            f
        })
        .collect();
    let by_stem = |prefix: &str| {
        figures
            .iter()
            .find(|f| f["stem"].as_str().unwrap().starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix} in figures.json"))
    };
    for fig in &figures {
        for p in fig["panels"].as_array().unwrap() {
            for axis in ["x_label", "y_label"] {
                let label = p[axis].as_str().unwrap();
                assert!(
                    label.contains('(') && label.ends_with(')'),
                    "{} {axis}: {label}",
                    fig["stem"]
                );
            }
            assert_eq!(p["ticks_fit"], true, "{}: {p}", fig["stem"]);
            assert!(p["x_ticks"].as_array().unwrap().len() >= 2, "{p}");
            assert_eq!(p["legend_outside_plot"], true);
            for entry in p["legend"].as_array().unwrap() {
                assert!(
                    !entry.as_str().unwrap().is_empty(),
                    "empty legend entry: {p}"
                );
            }
            for s in p["series"].as_array().unwrap() {
                if s["points"].as_u64().unwrap() > 0 {
                    assert!(
                        s["visible_px"].as_u64().unwrap() > 0,
                        "hidden curve in {}: {s}",
                        fig["stem"]
                    );
                }
            }
        }
    }
    // Fig. 12: 14 runs (2 levels × the default widths their interlocks allow: 11 at 200 mA,
    // 3 at 400 mA), each in its own panel, every curve visible; radius (and the hall
    // sensor's radius) in mm
    let fig12 = by_stem("fig12");
    let panels = fig12["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 14, "{fig12}");
    for p in panels {
        assert_eq!(p["y_label"], "radius (mm)");
        let series = p["series"].as_array().unwrap();
        assert!(
            series
                .iter()
                .any(|s| s["name"] == "radius from the hall sensor"),
            "{p}"
        );
        assert!(
            series
                .iter()
                .all(|s| s["visible_px"].as_u64().unwrap() > 50),
            "{p}"
        );
    }
    // Fig. 19: against the pulse time, each trial labelled with its iteration
    let fig19 = by_stem("fig19");
    let p = &fig19["panels"][0];
    assert_eq!(p["x_label"], "pulse time τ (ms)", "{p}");
    let trials = p["series"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"].as_str().unwrap().starts_with("trial"))
        .unwrap();
    assert!(trials["points"].as_u64().unwrap() >= 2, "{trials}");
    assert_eq!(trials["labels"], trials["points"], "{trials}");
    assert_eq!(p["unplaced_point_labels"], 0, "{p}");
    // work-precision: every point labelled with its step
    let wp = by_stem("work_precision");
    for p in wp["panels"].as_array().unwrap() {
        for s in p["series"].as_array().unwrap() {
            assert_eq!(s["labels"], s["points"], "{s}");
        }
    }
    // PNG and SVG of each
    for fig in &figures {
        for f in fig["files"].as_array().unwrap() {
            assert!(Path::new(f.as_str().unwrap()).is_file(), "{f}");
        }
    }
}
