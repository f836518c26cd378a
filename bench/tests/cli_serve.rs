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
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};

    let dir = tempfile::tempdir().unwrap();
    let mut server = Command::new(env!("CARGO_BIN_EXE_meshworm-bench"))
        .arg("--out")
        .arg(dir.path().join("server"))
        .args(["--quiet", "serve", "--speed", "1", "--for-s", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(server.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let path = line
        .trim()
        .strip_prefix("pty: ")
        .expect("pty line")
        .to_string();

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
