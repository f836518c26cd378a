//! The command line itself: help, bad flags, ports, info, missing ports, bad scenes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use predicates::prelude::*;
use support::{bench, fails, json};

#[test]
fn help_lists_every_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let out = bench(dir.path()).arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in [
        "ports",
        "info",
        "pulse",
        "gait",
        "sweep",
        "calibrate",
        "speed",
        "paper",
        "accuracy",
        "serve",
    ] {
        assert!(text.contains(sub), "help lacks {sub}: {text}");
    }
}

#[test]
fn unknown_flag_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let stderr = fails(dir.path(), &["info", "--no-such-flag"]);
    assert!(stderr.contains("--no-such-flag"), "{stderr}");
}

#[test]
fn missing_subcommand_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    fails(dir.path(), &[]);
}

#[test]
fn ports_lists_without_failing() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(dir.path(), &["ports"]);
    assert!(v["ports"].is_array(), "{v}");
    bench(dir.path()).arg("ports").assert().success();
}

#[test]
fn info_on_the_emulator_reports_board_and_limits() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(dir.path(), &["info"]);
    assert!(v["channels"].as_u64().unwrap() >= 5, "{v}");
    assert_eq!(v["adc_bits"], 10);
    assert!(v["limits"]["max_on_ms"].as_u64().unwrap() > 0);
    assert!(
        v["caps"]["heat_budget_ms"].as_u64().unwrap()
            >= v["limits"]["heat_budget_ms"].as_u64().unwrap()
    );
    assert_eq!(v["scene"]["name"], "paper");
    bench(dir.path())
        .args(["info"])
        .assert()
        .success()
        .stdout(predicate::str::contains("heat budget"));
}

#[test]
fn info_on_another_builtin_scene() {
    let dir = tempfile::tempdir().unwrap();
    let v = json(dir.path(), &["--sim", "segment-bench", "info"]);
    assert_eq!(v["scene"]["name"], "segment-bench");
}

#[test]
fn missing_port_is_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let stderr = fails(dir.path(), &["--port", "/dev/does-not-exist", "info"]);
    assert!(stderr.contains("/dev/does-not-exist"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

#[test]
fn port_and_sim_conflict() {
    let dir = tempfile::tempdir().unwrap();
    fails(
        dir.path(),
        &["--port", "/dev/null", "--sim", "paper", "info"],
    );
}

#[test]
fn unknown_scene_names_the_builtins() {
    let dir = tempfile::tempdir().unwrap();
    let stderr = fails(dir.path(), &["--sim", "no-such-scene", "info"]);
    assert!(stderr.contains("no-such-scene"), "{stderr}");
    assert!(stderr.contains("paper"), "{stderr}");
}

#[test]
fn bad_scene_file_names_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("broken.toml");
    std::fs::write(
        &scene,
        "base = \"paper\"\nname = \"broken\"\n\n[wire]\ndiameter_mm = 0.1\n",
    )
    .unwrap();
    let stderr = fails(dir.path(), &["--sim", scene.to_str().unwrap(), "info"]);
    assert!(stderr.contains("broken.toml"), "{stderr}");
    assert!(stderr.contains(":5"), "line 5 expected: {stderr}");
    assert!(stderr.contains("diameter_mm"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

#[test]
fn bad_scene_value_names_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("negative.toml");
    std::fs::write(
        &scene,
        "base = \"paper\"\nname = \"negative\"\n[board]\nchannels = 0\n",
    )
    .unwrap();
    let stderr = fails(dir.path(), &["--sim", scene.to_str().unwrap(), "info"]);
    assert!(stderr.contains("negative.toml"), "{stderr}");
    assert!(stderr.contains("channels"), "{stderr}");
}

#[test]
fn a_port_that_is_not_a_serial_port_is_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let stderr = fails(dir.path(), &["--port", "/dev/null", "info"]);
    assert!(stderr.contains("/dev/null"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

#[test]
fn a_silent_serial_port_times_out_with_one_clear_line() {
    use serialport::SerialPort;
    // a pseudo-terminal nobody answers on: the Hello goes unanswered
    let (_master, slave) = serialport::TTYPort::pair().unwrap();
    let path = slave.name().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let stderr = fails(dir.path(), &["--port", &path, "info"]);
    assert!(stderr.contains(&path), "{stderr}");
    assert!(stderr.contains("Hello"), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}
