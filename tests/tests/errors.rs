//! Issue 15, Done-when 3: every public error type of `meshworm-protocol`, `meshworm-driver` and
//! `meshworm-sim` prints its own message once and gives its cause through `source()`: a value
//! of each (with a nested cause where it has one) is built, its `source()` chain walked, and
//! no message may repeat text of a message further down the chain.
//!
//! A second test reads the three crates' sources and checks that every error type they
//! declare is one this test builds, so a new error type cannot slip past it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::error::Error as StdError;
use std::time::Duration;

use meshworm_driver::calibrate::CalibrationError;
use meshworm_driver::tap::TapError;
use meshworm_driver::{
    ConnectError, Error, Gap, GapCause, ProtocolError, RemoteError, SimSetupError, TransportError,
};
use meshworm_protocol::{Duty, EncodeError, ErrorCode, FrameError, LimitKind, Refusal, Uplink};
use meshworm_sim::SimError;
use meshworm_sim::board::AdcError;
use meshworm_sim::numerics::stepper::StepFailure;
use meshworm_sim::physics::PhysicsError;
use meshworm_sim::physics::coil::CoilError;
use meshworm_sim::scene::SceneError;
use meshworm_sim::serve::{LoadSceneError, ServeError};

/// The messages down the chain of `error`, outermost first.
fn chain(error: &(dyn StdError + 'static)) -> Vec<String> {
    let mut out = vec![error.to_string()];
    let mut cause = error.source();
    while let Some(c) = cause {
        out.push(c.to_string());
        cause = c.source();
    }
    out
}

/// Checks one error: every message non-empty, and none contains a message further down.
fn check(name: &str, error: &(dyn StdError + 'static), problems: &mut Vec<String>) -> usize {
    let messages = chain(error);
    for (i, outer) in messages.iter().enumerate() {
        if outer.trim().is_empty() {
            problems.push(format!("{name}: empty message at depth {i}"));
        }
        for inner in &messages[i + 1..] {
            if !inner.trim().is_empty() && outer.contains(inner.as_str()) {
                problems.push(format!(
                    "{name}: `{outer}` repeats its cause `{inner}` (chain: {messages:?})"
                ));
            }
        }
    }
    messages.len()
}

fn io() -> std::io::Error {
    std::io::Error::other("EIO: input/output error on /dev/ttyUSB0")
}

fn serial() -> serialport::Error {
    serialport::Error::new(
        serialport::ErrorKind::NoDevice,
        "no such device /dev/ttyUSB9",
    )
}

fn physics() -> PhysicsError {
    PhysicsError::NonFinite {
        time_s: 1.5,
        segment: 2,
    }
}

fn sim_error() -> SimError {
    SimError::Physics(physics())
}

fn scene_error() -> SceneError {
    SceneError::Invalid {
        file: "broken.toml".into(),
        line: 5,
        field: "wire.diameter_m".into(),
        message: "must be > 0".into(),
    }
}

fn refusal() -> Refusal {
    Refusal {
        code: ErrorCode::CoolingDown,
        limit: LimitKind::MinCooldown,
        limit_value: 100,
        allowed: 40,
    }
}

fn transport_errors() -> Vec<(&'static str, TransportError)> {
    vec![
        (
            "TransportError::Disconnected",
            TransportError::Disconnected("unplugged".into()),
        ),
        ("TransportError::Io", TransportError::Io(io())),
        (
            "TransportError::Open",
            TransportError::Open {
                path: "/dev/ttyUSB9".into(),
                source: serial(),
            },
        ),
        (
            "TransportError::Tap",
            TransportError::Tap(TapError("disk full".into())),
        ),
        (
            "TransportError::Emulator",
            TransportError::Emulator(sim_error()),
        ),
    ]
}

fn protocol_errors() -> Vec<(&'static str, ProtocolError)> {
    vec![
        (
            "ProtocolError::UnexpectedReply",
            ProtocolError::UnexpectedReply {
                request: "GetLimits",
                reply: Box::new(Uplink::Ack),
            },
        ),
        (
            "ProtocolError::MissingReading",
            ProtocolError::MissingReading { channel: 3 },
        ),
        (
            "ProtocolError::Encode",
            ProtocolError::Encode(EncodeError::BufferTooSmall),
        ),
        (
            "ProtocolError::Frame",
            ProtocolError::Frame(FrameError::Crc {
                got: 0x1234,
                computed: 0x4321,
            }),
        ),
    ]
}

fn connect_errors() -> Vec<(&'static str, ConnectError)> {
    let mut out = vec![
        ("ConnectError::NoTransport", ConnectError::NoTransport),
        (
            "ConnectError::InvalidOption",
            ConnectError::InvalidOption {
                option: "retries",
                reason: "at most 7".into(),
            },
        ),
        (
            "ConnectError::VersionMismatch",
            ConnectError::VersionMismatch {
                host_version: 1,
                host_hash: 0xabc,
                board_version: None,
                board_hash: None,
            },
        ),
        (
            "ConnectError::Timeout",
            ConnectError::Timeout {
                waited: Duration::from_millis(800),
                attempts: 4,
            },
        ),
        (
            "ConnectError::Refused",
            ConnectError::Refused(ErrorCode::Busy),
        ),
        ("ConnectError::BoardReset", ConnectError::BoardReset),
    ];
    for (name, e) in transport_errors() {
        out.push((name, ConnectError::Transport(e)));
    }
    for (name, e) in protocol_errors() {
        out.push((name, ConnectError::Protocol(e)));
    }
    out
}

fn driver_errors() -> Vec<(String, Error)> {
    let mut out: Vec<(String, Error)> = vec![
        (
            "Error::Timeout".into(),
            Error::Timeout {
                seq: 7,
                waited: Duration::from_millis(800),
                attempts: 4,
            },
        ),
        (
            "Error::Disconnected".into(),
            Error::Disconnected("unplugged".into()),
        ),
        (
            "Error::Refused".into(),
            Error::Refused(ErrorCode::UnknownChannel),
        ),
        ("Error::Limit".into(), Error::Limit(refusal())),
        (
            "Error::BoardReset".into(),
            Error::BoardReset {
                cause: Some(meshworm_protocol::ResetCause::BrownOut),
            },
        ),
        (
            "Error::InvalidArgument".into(),
            Error::InvalidArgument {
                what: "pulse",
                duration: Duration::from_secs(70),
            },
        ),
        (
            "Error::Interrupted".into(),
            Error::Interrupted(Box::new(Gap {
                lost_at: Duration::from_secs(1),
                restored_at: Duration::from_secs(2),
                cause: GapCause::Disconnected("unplugged".into()),
                attempts: 2,
                telemetry_index: 10,
                last_telemetry_ms: Some(900),
                boot: None,
                restored_limits: None,
                restored_subscription: None,
            })),
        ),
    ];
    for (name, e) in transport_errors() {
        out.push((format!("Error::Transport/{name}"), Error::Transport(e)));
    }
    for (name, e) in protocol_errors() {
        out.push((format!("Error::Protocol/{name}"), Error::Protocol(e)));
    }
    for (name, e) in connect_errors() {
        out.push((
            format!("Error::Reconnect/{name}"),
            Error::Reconnect(Box::new(e)),
        ));
    }
    out
}

fn sim_errors() -> Vec<(&'static str, Box<dyn StdError>)> {
    use meshworm_sim::fitting::MeasureError;
    vec![
        (
            "MeasureError::Board",
            Box::new(MeasureError::Board(sim_error())),
        ),
        (
            "MeasureError::Session",
            Box::new(MeasureError::Session(Box::new(ConnectError::from(
                TransportError::Io(std::io::Error::other("EIO")),
            )))),
        ),
        (
            "MeasureError::Refused",
            Box::new(MeasureError::Refused {
                what: "StartGait",
                reply: meshworm_protocol::Uplink::Ack,
            }),
        ),
        ("MeasureError::NoTruth", Box::new(MeasureError::NoTruth)),
        (
            "MeasureError::Fit",
            Box::new(MeasureError::Fit {
                key: "mesh.braid_turns",
                why: "δ does not bracket 9.98 mm".into(),
            }),
        ),
        ("SimError::Physics", Box::new(sim_error())),
        (
            "SimError::TooManyChannels",
            Box::new(SimError::TooManyChannels { channels: 300 }),
        ),
        (
            "SimError::TooManyAdcChannels",
            Box::new(SimError::TooManyAdcChannels { adc_channels: 300 }),
        ),
        (
            "SimError::Unprotectable",
            Box::new(SimError::Unprotectable {
                field: "wire.limit_c".into(),
                message: "below the rated ambient".into(),
            }),
        ),
        (
            "AdcError::NoSuchChannel",
            Box::new(AdcError::NoSuchChannel {
                channel: 9,
                channels: 5,
            }),
        ),
        (
            "LoadSceneError::Unknown",
            Box::new(LoadSceneError::Unknown {
                name: "nope".into(),
                builtin: "paper, pins-only".into(),
            }),
        ),
        (
            "LoadSceneError::Scene",
            Box::new(LoadSceneError::Scene(scene_error())),
        ),
        ("ServeError::BadSpeed", Box::new(ServeError::BadSpeed(0.0))),
        ("ServeError::BadBaud", Box::new(ServeError::BadBaud)),
        ("ServeError::Pty", Box::new(ServeError::Pty(serial()))),
        ("ServeError::NoPath", Box::new(ServeError::NoPath)),
        ("ServeError::Io", Box::new(ServeError::Io(io()))),
        ("ServeError::Sim", Box::new(ServeError::Sim(sim_error()))),
        (
            "ServeError::BadCamera",
            Box::new(ServeError::BadCamera(
                meshworm_sim::camera::CameraSpec::default(),
            )),
        ),
        ("ServeError::Camera", Box::new(ServeError::Camera(io()))),
        ("PhysicsError::NonFinite", Box::new(physics())),
        (
            "PhysicsError::GateCount",
            Box::new(PhysicsError::GateCount {
                expected: 5,
                got: 4,
            }),
        ),
        (
            "PhysicsError::StepControl",
            Box::new(PhysicsError::StepControl {
                time_s: 1.0,
                segment: 1,
                message: "step size underflow".into(),
            }),
        ),
        (
            "CoilError::StepControl",
            Box::new(CoilError::StepControl {
                time_s: 1.0,
                failure: StepFailure::NonFinite,
            }),
        ),
        (
            "StepFailure::Underflow",
            Box::new(StepFailure::Underflow {
                step_s: 1e-14,
                rejections: 60,
            }),
        ),
        ("SceneError::Invalid", Box::new(scene_error())),
        (
            "SceneError::UnknownBuiltin",
            Box::new(SceneError::UnknownBuiltin {
                name: "nope".into(),
                known: "paper".into(),
            }),
        ),
        (
            "SceneError::Io",
            Box::new(SceneError::Io {
                file: "x.toml".into(),
                message: "not found".into(),
            }),
        ),
    ]
}

fn other_driver_errors() -> Vec<(&'static str, Box<dyn StdError>)> {
    let board = || Error::Transport(TransportError::Io(io()));
    vec![
        (
            "SimSetupError::Scene",
            Box::new(SimSetupError::Scene(scene_error())),
        ),
        (
            "SimSetupError::Sim",
            Box::new(SimSetupError::Sim(sim_error())),
        ),
        ("RemoteError", Box::new(RemoteError(board()))),
        ("TapError", Box::new(TapError("disk full".into()))),
        (
            "CalibrationError::Board",
            Box::new(CalibrationError::Board(board())),
        ),
        (
            "CalibrationError::ZeroDuration",
            Box::new(CalibrationError::ZeroDuration { field: "t_max" }),
        ),
        (
            "CalibrationError::NoRoom",
            Box::new(CalibrationError::NoRoom {
                ceiling_ms: 150.0,
                gradient_step_ms: 60.0,
            }),
        ),
        (
            "CalibrationError::TauTooLong",
            Box::new(CalibrationError::TauTooLong {
                tau: Duration::from_secs(70),
            }),
        ),
        (
            "CalibrationError::Refused",
            Box::new(CalibrationError::Refused {
                tau_ms: 400.0,
                duty: Duty::FULL,
                max_on_ms: 2000,
            }),
        ),
        (
            "CalibrationError::Trial",
            Box::new(CalibrationError::Trial {
                tau_ms: 400.0,
                source: board(),
            }),
        ),
        (
            "CalibrationError::NoReading",
            Box::new(CalibrationError::NoReading { tau_ms: 400.0 }),
        ),
    ]
}

fn protocol_level_errors() -> Vec<(&'static str, Box<dyn StdError>)> {
    vec![
        (
            "EncodeError::BufferTooSmall",
            Box::new(EncodeError::BufferTooSmall),
        ),
        (
            "EncodeError::MessageTooLarge",
            Box::new(EncodeError::MessageTooLarge),
        ),
        (
            "FrameError::Oversize",
            Box::new(FrameError::Oversize { max: 64 }),
        ),
        ("FrameError::Cobs", Box::new(FrameError::Cobs)),
        (
            "FrameError::TooShort",
            Box::new(FrameError::TooShort { len: 2 }),
        ),
        (
            "FrameError::Crc",
            Box::new(FrameError::Crc {
                got: 1,
                computed: 2,
            }),
        ),
        ("FrameError::Header", Box::new(FrameError::Header)),
        (
            "FrameError::Message",
            Box::new(FrameError::Message { seq: 9 }),
        ),
        ("ErrorCode::Overheat", Box::new(ErrorCode::Overheat)),
    ]
}

#[test]
fn no_error_repeats_its_cause() {
    let mut problems = Vec::new();
    let mut checked = 0;
    let mut nested = 0;
    let mut tally = |depth: usize| {
        checked += 1;
        if depth > 1 {
            nested += 1;
        }
    };
    for (name, e) in driver_errors() {
        tally(check(&name, &e, &mut problems));
    }
    for (name, e) in connect_errors() {
        tally(check(name, &e, &mut problems));
    }
    for (name, e) in transport_errors() {
        tally(check(name, &e, &mut problems));
    }
    for (name, e) in protocol_errors() {
        tally(check(name, &e, &mut problems));
    }
    for (name, e) in sim_errors()
        .into_iter()
        .chain(other_driver_errors())
        .chain(protocol_level_errors())
    {
        tally(check(name, e.as_ref(), &mut problems));
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    eprintln!("{checked} errors checked, {nested} with a nested cause");
    assert!(nested >= 30, "the nested causes are exercised: {nested}");
}

#[test]
fn the_chain_keeps_every_cause() {
    // a transport I/O error under a call: three messages, each once, the OS's last
    let error = Error::Transport(TransportError::Io(io()));
    let messages = chain(&error);
    assert_eq!(
        messages,
        [
            "the transport failed",
            "transport I/O error",
            "EIO: input/output error on /dev/ttyUSB0"
        ]
    );
    // the emulator's physics failure stays typed down to the physics
    let error = Error::Transport(TransportError::Emulator(sim_error()));
    let physics = error
        .source()
        .and_then(StdError::source)
        .and_then(StdError::source)
        .and_then(|e| e.downcast_ref::<PhysicsError>());
    assert_eq!(physics, Some(&self::physics()));
    assert_eq!(
        error.kind(),
        meshworm_driver::ErrorKind::Transport,
        "{error:?}"
    );
}

/// The identifier at the start of `text`.
fn ident(text: &str) -> String {
    text.split(|c: char| !c.is_alphanumeric() && c != '_')
        .next()
        .unwrap_or_default()
        .to_owned()
}

/// Every error type declared in the three crates' sources (a `thiserror::Error` derive or an
/// `Error` impl) is one [`no_error_repeats_its_cause`] builds.
#[test]
fn every_public_error_type_is_covered() {
    let covered = [
        "EncodeError",
        "FrameError",
        "ErrorCode",
        "Error",
        "ConnectError",
        "ProtocolError",
        "TransportError",
        "SimSetupError",
        "RemoteError",
        "TapError",
        "CalibrationError",
        "SimError",
        "AdcError",
        "LoadSceneError",
        "ServeError",
        "PhysicsError",
        "CoilError",
        "StepFailure",
        "SceneError",
        "MeasureError",
    ];
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut missing = Vec::new();
    let mut found = 0;
    for krate in ["protocol/src", "driver/src", "sim-target/src"] {
        let mut stack = vec![root.join(krate)];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                    continue;
                }
                if path.extension().is_none_or(|e| e != "rs") {
                    continue;
                }
                let text = std::fs::read_to_string(&path).unwrap();
                let lines: Vec<&str> = text.lines().collect();
                for (i, line) in lines.iter().enumerate() {
                    let line = line.trim_start();
                    let name = if line.starts_with("#[derive") && line.contains("thiserror::Error")
                    {
                        lines[i + 1..].iter().find_map(|l| {
                            let l = l.trim_start();
                            l.strip_prefix("pub enum ")
                                .or_else(|| l.strip_prefix("pub struct "))
                                .map(ident)
                        })
                    } else {
                        line.strip_prefix("impl core::error::Error for ")
                            .or_else(|| line.strip_prefix("impl std::error::Error for "))
                            .map(ident)
                    };
                    if let Some(name) = name {
                        found += 1;
                        if !covered.contains(&name.as_str()) {
                            missing.push(format!("{name} ({})", path.display()));
                        }
                    }
                }
            }
        }
    }
    assert!(found >= covered.len(), "the scan found {found} error types");
    assert!(
        missing.is_empty(),
        "error types the chain test does not build: {missing:?}"
    );
}
