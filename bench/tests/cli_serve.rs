//! `serve`: the emulator on a PTY for a bounded time.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use support::{bench, fails};

#[test]
fn serve_prints_the_pty_path_and_stops_after_its_duration() {
    let dir = tempfile::tempdir().unwrap();
    let out = bench(dir.path())
        .args(["serve", "--speed", "20", "--for-s", "1"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout
            .lines()
            .next()
            .unwrap_or("")
            .starts_with("pty: /dev/"),
        "{stdout}"
    );
}

#[test]
fn serve_rejects_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let e = fails(dir.path(), &["serve", "--speed", "0", "--for-s", "1"]);
    assert!(e.contains("speed"), "{e}");
    let e = fails(dir.path(), &["--port", "/dev/null", "serve"]);
    assert!(e.contains("--port"), "{e}");
}

/// The same `info` and `pulse` commands run unchanged against a "board" on a serial port: the
/// emulator served on a PTY by another bench process.
#[test]
fn commands_run_unchanged_over_a_serial_port() {
    let dir = tempfile::tempdir().unwrap();
    let (mut server, path) = support::serve(
        dir.path(),
        &["--out", "server", "serve", "--speed", "1", "--for-s", "60"],
    );

    let out = bench(dir.path())
        .args(["--json", "--port", &path, "info"])
        .output()
        .unwrap();
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    let pulse = bench(dir.path())
        .args([
            "--json",
            "--port",
            &path,
            "pulse",
            "--ms",
            "100",
            "--duty",
            "0.5",
            "--record-ms",
            "400",
            "--sample-ms",
            "20",
        ])
        .output()
        .unwrap();
    let _ = server.kill();
    let _ = server.wait();

    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(info["target"].as_str().unwrap().contains(&path), "{info}");
    assert!(
        info["scene"].is_null(),
        "a serial board has no scene: {info}"
    );
    assert!(
        pulse.status.success(),
        "{}",
        String::from_utf8_lossy(&pulse.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&pulse.stdout).unwrap();
    assert!(v["samples"].as_u64().unwrap() >= 5, "{v}");
    assert!(
        v["energy_j"].is_null(),
        "no ground truth over a serial port: {v}"
    );
}

/// A board that vanishes midway (the served emulator stops after 3 s of an 18 s gait): the run
/// fails with one line that says when the board's watchdog switches its channels off and where
/// the telemetry received up to then is kept, and that file holds it.
#[test]
fn a_board_lost_midway_keeps_the_partial_data_and_says_when_its_channels_go_off() {
    let dir = tempfile::tempdir().unwrap();
    let (mut server, path) = support::serve(
        dir.path(),
        &["--out", "server", "serve", "--speed", "1", "--for-s", "3"],
    );
    let out_dir = dir.path().join("gait");
    let gait = bench(&out_dir)
        .args([
            "--port",
            &path,
            "gait",
            "--cycles",
            "5",
            "--settle-cycles",
            "0",
        ])
        .output()
        .unwrap();
    let _ = server.kill();
    let _ = server.wait();

    let stderr = String::from_utf8_lossy(&gait.stderr);
    assert!(!gait.status.success(), "the run cannot succeed: {stderr}");
    assert!(
        stderr.contains("watchdog switches every channel off"),
        "{stderr}"
    );
    let partial = out_dir.join("short-wave_sensors_partial.csv");
    assert!(
        stderr.contains(&partial.display().to_string()),
        "the error names the kept file: {stderr}"
    );
    let text = std::fs::read_to_string(&partial).unwrap();
    let rows = text.lines().count() - 1;
    assert!(
        rows >= 10,
        "telemetry at 20 ms for about 3 s is kept: {rows} rows"
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["status"], "failed", "{run}");
}
