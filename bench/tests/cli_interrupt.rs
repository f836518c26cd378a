//! Ctrl-C stops the running experiment, switches every channel off and exits non-zero.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn interrupt(pid: u32) {
    let status = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

fn wait_with_deadline(
    child: &mut std::process::Child,
    limit: Duration,
) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("the bench did not stop within {limit:?} of Ctrl-C");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn ctrl_c_stops_a_long_recording_and_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    // 46 days of device time (sampled every 5 s, so it fits in memory): only Ctrl-C ends it
    let mut child = Command::new(env!("CARGO_BIN_EXE_meshworm-bench"))
        .arg("--out")
        .arg(dir.path())
        .args([
            "--quiet",
            "pulse",
            "--duty",
            "1",
            "--ms",
            "200",
            "--record-ms",
            "4000000000",
            "--sample-ms",
            "5000",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    interrupt(child.id());
    let status = wait_with_deadline(&mut child, Duration::from_secs(20));
    let mut stderr = String::new();
    for line in BufReader::new(child.stderr.take().unwrap()).lines() {
        stderr.push_str(&line.unwrap());
        stderr.push('\n');
    }
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(stderr.contains("channel"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Over a serial port (the emulator served on a PTY), the interrupted bench leaves the board
/// with every channel off: a second session's telemetry shows no channel on.
#[test]
fn ctrl_c_over_a_serial_port_leaves_every_channel_off() {
    let dir = tempfile::tempdir().unwrap();
    let (mut server, path) = support::serve(
        dir.path(),
        &["--out", "server", "serve", "--speed", "1", "--for-s", "60"],
    );

    // a gait of many cycles, interrupted while it runs
    let mut gait = Command::new(env!("CARGO_BIN_EXE_meshworm-bench"))
        .arg("--out")
        .arg(dir.path())
        .args([
            "--quiet",
            "--port",
            &path,
            "gait",
            "--cycles",
            "100",
            "--period-ms",
            "500",
            "--pulse-ms",
            "100",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1200));
    interrupt(gait.id());
    let status = wait_with_deadline(&mut gait, Duration::from_secs(20));

    // a new session watches the channels for a while: none comes on again
    let watch = Command::new(env!("CARGO_BIN_EXE_meshworm-bench"))
        .arg("--out")
        .arg(dir.path())
        .args([
            "--quiet",
            "--json",
            "--port",
            &path,
            "pulse",
            "--channel",
            "4",
            "--ms",
            "1",
            "--duty",
            "0.1",
            "--record-ms",
            "1200",
            "--sample-ms",
            "20",
        ])
        .output()
        .unwrap();
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(status.code(), Some(130));
    assert!(
        watch.status.success(),
        "{}",
        String::from_utf8_lossy(&watch.stderr)
    );
    let csv = std::fs::read_to_string(dir.path().join("pulse_sensor.csv")).unwrap();
    assert!(csv.lines().count() > 10, "{csv}");
    let v: serde_json::Value = serde_json::from_slice(&watch.stdout).unwrap();
    assert_eq!(v["other_channels_seen_on"], 0, "{v}");
}
