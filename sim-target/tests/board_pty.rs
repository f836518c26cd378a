//! Done-when 5: `meshworm-sim serve` creates a PTY that a host opens with `serialport` exactly as
//! a real board, and a Hello exchange completes over it (twice: the server survives a host
//! closing the port and opening it again).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use meshworm_protocol::{
    Decoder, Hello, PROTOCOL_VERSION, REQUEST_FRAME_MAX, Request, SCHEMA_HASH, UPLINK_FRAME_MAX,
    Uplink, encode_frame,
};

struct Server {
    child: Child,
    path: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        // closing stdin asks the server to stop (--exit-on-stdin-eof); kill if it does not
        drop(self.child.stdin.take());
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_server(args: &[&str]) -> Server {
    let mut child = Command::new(env!("CARGO_BIN_EXE_meshworm-sim"))
        .args(["serve", "--exit-on-stdin-eof"])
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn meshworm-sim serve");
    let stdout = child.stdout.take().unwrap();
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).unwrap();
    let path = line
        .trim()
        .strip_prefix("pty: ")
        .expect("first line is `pty: PATH`")
        .to_owned();
    assert!(path.starts_with("/dev/"), "{path}");
    Server { child, path }
}

/// Sends Hello with `seq` and waits (wall time, generous) for the HelloReply.
fn hello_round_trip(port: &mut dyn serialport::SerialPort, seq: u16) -> Uplink {
    let hello = Request::Hello(Hello {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
    });
    let mut frame = [0u8; REQUEST_FRAME_MAX];
    let n = encode_frame(seq, &hello, &mut frame).unwrap();
    port.write_all(&frame[..n]).unwrap();
    port.flush().unwrap();
    let mut decoder = Decoder::<UPLINK_FRAME_MAX>::new();
    let mut buf = [0u8; 256];
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(10) {
        match port.read(&mut buf) {
            Ok(n) => {
                for &b in &buf[..n] {
                    if let Some(Ok(env)) = decoder.push::<Uplink>(b)
                        && env.seq == seq
                        && env.body.is_reply()
                    {
                        return env.body;
                    }
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) => panic!("read: {e}"),
        }
    }
    panic!("no HelloReply within 10 s");
}

#[test]
fn serve_paper_hello_over_pty_with_serialport() {
    let server = start_server(&["--scene", "paper"]);
    let wall = Instant::now();
    {
        let mut port = serialport::new(&server.path, 115_200)
            .timeout(Duration::from_millis(50))
            .open()
            .expect("open the PTY like a real board");
        match hello_round_trip(port.as_mut(), 1) {
            Uplink::HelloReply(info) => {
                assert_eq!(info.protocol_version, PROTOCOL_VERSION);
                assert_eq!(info.schema_hash, SCHEMA_HASH);
                assert!(info.channels >= 5, "paper board has ≥ 5 channels: {info:?}");
            }
            other => panic!("expected HelloReply, got {other:?}"),
        }
        eprintln!("PTY Hello round trip (incl. open): {:?}", wall.elapsed());
    }
    // the host closed the port; the server keeps the slave alive, a new host can open it again
    let mut port = serialport::new(&server.path, 115_200)
        .timeout(Duration::from_millis(50))
        .open()
        .expect("reopen the PTY");
    assert!(matches!(
        hello_round_trip(port.as_mut(), 2),
        Uplink::HelloReply(_)
    ));
}

#[test]
fn serve_rejects_bad_flags_and_scenes_with_one_line() {
    for args in [
        &["serve", "--scene", "no-such-scene"][..],
        &["serve", "--speed", "0"][..],
        &["serve", "--baud", "0"][..],
        &["run", "--scene", "/nonexistent/scene.toml"][..],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_meshworm-sim"))
            .args(args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?} must fail");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            stderr.trim().lines().count(),
            1,
            "{args:?}: one error line, got {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(out.stdout.is_empty(), "{args:?}: nothing on stdout");
    }
}

#[test]
fn serve_stops_after_its_virtual_duration() {
    let out = Command::new(env!("CARGO_BIN_EXE_meshworm-sim"))
        .args([
            "serve",
            "--scene",
            "pins-only",
            "--speed",
            "100",
            "--seconds",
            "2",
        ])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.lines().count(), 1);
    assert!(stdout.starts_with("pty: /dev/"), "{stdout}");
}

#[test]
fn serve_exits_cleanly_on_sigint() {
    stops_cleanly_on("-INT");
}

#[test]
fn serve_exits_cleanly_on_sigterm() {
    stops_cleanly_on("-TERM");
}

fn stops_cleanly_on(signal: &str) {
    let mut server = start_server(&["--scene", "pins-only"]);
    let pid = server.child.id().to_string();
    let status = Command::new("kill").args([signal, &pid]).status().unwrap();
    assert!(status.success());
    let t0 = Instant::now();
    loop {
        if let Some(status) = server.child.try_wait().unwrap() {
            assert!(status.success(), "exit status after {signal}: {status:?}");
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "server did not stop on {signal}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn serve_paced_at_9600_baud_still_answers_hello() {
    let server = start_server(&["--scene", "pins-only", "--baud", "9600", "--seed", "3"]);
    let mut port = serialport::new(&server.path, 9600)
        .timeout(Duration::from_millis(50))
        .open()
        .expect("open the PTY");
    assert!(matches!(
        hello_round_trip(port.as_mut(), 5),
        Uplink::HelloReply(_)
    ));
}
