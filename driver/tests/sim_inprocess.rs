//! The client against the in-process emulator (`SimTransport`, virtual time), with ground
//! truth read through the emulator's own API.
#![cfg(feature = "sim")]
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use embedded_hal::digital::OutputPin;
use meshworm_driver::thermal::ThermalModel;
use meshworm_driver::{ConnectError, Error, Event, Meshworm, SessionState, SimTransport, gait};
use meshworm_firmware::HallAdc;
use meshworm_protocol::{
    ClosedLoopPulse, Duty, ErrorCode, LimitKind, Refusal, Request, ResetCause, SensorWindow,
    Subscription, Uplink,
};
use meshworm_sim::SharedSim;
use meshworm_sim::link::lock_sim;

fn open(scene: &str, seed: u64) -> (Meshworm<SimTransport>, SharedSim) {
    let (transport, sim) = SimTransport::builtin(scene, seed).unwrap();
    (
        Meshworm::builder().transport(transport).open().unwrap(),
        sim,
    )
}

fn duties(sim: &SharedSim) -> Vec<f64> {
    lock_sim(sim).gate_duties()
}

#[test]
fn handshake_reports_the_scene_board() {
    for scene in ["pins-only", "paper"] {
        let (board, sim) = open(scene, 1);
        let info = board.info();
        assert_eq!(
            usize::from(info.channels),
            lock_sim(&sim).firmware_channels(),
            "{scene}"
        );
        assert_eq!(info.schema_hash, meshworm_protocol::SCHEMA_HASH);
        assert_eq!(info.adc_bits, 10);
        assert_eq!(board.session(), SessionState::Open);
        // the power-on Booted event is reported, not treated as a reset
        assert!(
            board
                .take_events()
                .iter()
                .any(|e| matches!(e, Event::Booted(_))),
            "{scene}"
        );
    }
}

#[test]
fn pulse_switches_the_emulated_gate_for_its_duration() {
    let (board, sim) = open("pins-only", 2);
    let t0 = board.now();
    board
        .pulse(
            4,
            Duration::from_millis(250),
            Duty::from_permille(500).unwrap(),
        )
        .unwrap();
    board.sleep(Duration::from_millis(100)).unwrap();
    assert!((duties(&sim)[4] - 0.5).abs() < 1e-9, "{:?}", duties(&sim));
    board.sleep(Duration::from_millis(200)).unwrap();
    assert_eq!(duties(&sim)[4], 0.0);
    let stats = lock_sim(&sim).gate_stats();
    assert_eq!(stats.pulses[4], 1);
    let on = stats.max_on[4];
    assert!(
        on >= Duration::from_millis(249) && on <= Duration::from_millis(251),
        "{on:?}"
    );
    assert!(board.now() - t0 >= Duration::from_millis(300));
}

#[test]
fn every_request_kind_works_against_the_emulator() {
    let (board, sim) = open("paper", 3);
    let limits = board.get_limits().unwrap();
    assert_eq!(limits, board.info().limits);
    let lowered = board
        .set_limits(&meshworm_protocol::Limits {
            max_on_ms: 1000,
            ..limits
        })
        .unwrap();
    assert_eq!(lowered.max_on_ms, 1000);
    match board.pulse(0, Duration::from_millis(1500), Duty::FULL) {
        Err(Error::Limit(refusal)) => assert_eq!(
            refusal,
            Refusal {
                code: ErrorCode::LimitExceeded,
                limit: LimitKind::MaxOnTime,
                limit_value: 1000,
                allowed: 1000,
            },
            "refused at the lowered max on-time, which it names"
        ),
        other => panic!("{other:?}"),
    }
    // what the board is provisioned for (read at the handshake, and on request) and why it
    // last reset (a fresh emulator: power-on at t = 0)
    let provisioning = lock_sim(&sim).firmware_config().provisioning;
    assert_eq!(board.provisioning(), provisioning);
    assert_eq!(
        board.request(&Request::GetProvisioning).unwrap(),
        Uplink::Provisioning(provisioning)
    );
    let before = board.now();
    let boot = board.boot_info().unwrap();
    let after = board.now();
    assert_eq!(boot.cause, ResetCause::PowerOn);
    let uptime = Duration::from_millis(u64::from(boot.uptime_ms));
    assert!(
        uptime + Duration::from_millis(1) >= before && uptime <= after,
        "uptime {uptime:?} between {before:?} and {after:?} (virtual time since power-on)"
    );
    let sensors = board.read_sensors(0, 5).unwrap();
    assert_eq!(sensors.counts.as_slice().len(), 5);
    board.heartbeat().unwrap();
    board.channel_off(1).unwrap();
    board.all_off().unwrap();
    board
        .subscribe(&Subscription {
            period_ms: 20,
            sensors: SensorWindow { first: 0, count: 5 },
            channels_first: 0,
        })
        .unwrap();
    board.sleep(Duration::from_millis(500)).unwrap();
    let frames = board.take_telemetry();
    assert!(
        (20..=27).contains(&frames.len()),
        "{} frames in 500 ms at 20 ms",
        frames.len()
    );
    board.unsubscribe().unwrap();
    board.sleep(Duration::from_millis(100)).unwrap();
    let _ = board.take_telemetry();
    board.sleep(Duration::from_millis(100)).unwrap();
    assert!(board.take_telemetry().is_empty());
    let counters = board.counters().unwrap();
    assert!(counters.executed >= 9);
    let truth = lock_sim(&sim).firmware_counters();
    assert_eq!(counters.frames_ok, truth.frames_ok);
    assert!(truth.executed >= counters.executed && truth.executed <= counters.executed + 1);
    board.emergency_stop().unwrap();
    assert!(matches!(
        board.pulse(0, Duration::from_millis(100), Duty::FULL),
        Err(Error::Refused(ErrorCode::EmergencyStopped))
    ));
    board.reconnect().unwrap(); // a fresh Hello clears the emergency stop
    board
        .pulse(0, Duration::from_millis(100), Duty::FULL)
        .unwrap();
}

#[test]
fn short_wave_gait_runs_and_reports_done() {
    let (board, sim) = open("paper", 4);
    let g = gait::short_wave(
        5,
        2500,
        200,
        Duty::FULL,
        meshworm_protocol::Direction::Forward,
        Some(1),
    );
    board.start_gait(&g).unwrap();
    let done = board
        .wait_event(Duration::from_secs(4), |e| matches!(e, Event::GaitDone(_)))
        .unwrap();
    assert!(
        matches!(done, Some(Event::GaitDone(d)) if d.cycles == 1),
        "{done:?}"
    );
    let stats = lock_sim(&sim).gate_stats();
    assert_eq!(
        stats.pulses,
        vec![1; 5],
        "each segment pulsed once per cycle"
    );
    assert_eq!(
        stats.max_channels_on, 1,
        "short wave: one segment at a time"
    );
    board.start_gait(&gait::PAPER_LONG_WAVE).unwrap();
    board.sleep(Duration::from_millis(800)).unwrap();
    board.stop_gait().unwrap();
    board.sleep(Duration::from_millis(10)).unwrap();
    assert!(duties(&sim).iter().all(|&d| d == 0.0));
}

#[test]
fn closed_loop_pulse_returns_its_done_event() {
    let (board, _sim) = open("paper", 5);
    let done = board
        .closed_loop_pulse(&ClosedLoopPulse {
            channel: 2,
            target_counts: 1023,
            max_on_ms: 300,
            duty: Duty::from_permille(500).unwrap(), // inside the heat budget for 300 ms
        })
        .unwrap();
    assert_eq!(done.channel, 2);
    assert!(!done.reached, "an unreachable target ends at the time cap");
    assert!((299..=301).contains(&done.on_ms), "{done:?}");
    assert!(
        board
            .take_events()
            .iter()
            .all(|e| !matches!(e, Event::ClosedLoopDone(_))),
        "consumed"
    );
}

#[test]
fn embedded_hal_facade_drives_channels_and_reads_halls() {
    let (board, sim) = open("paper", 6);
    lock_sim(&sim).record_gate_history();
    let max_on = board.limits().max_on_ms;
    let model = ThermalModel::new(&board.provisioning()).unwrap();
    // the longest full-drive pulse any state of the coil admits (cold: the latent heat credit)
    let (coldest, _) = model.allowed_on_ms(model.cold(), 1.0, 1.0, u32::from(max_on));
    assert!(
        coldest < u32::from(max_on),
        "the paper coil cannot take max_on at full drive"
    );
    let mut coil = board.remote_channel(1);
    let mut hall = board.remote_hall();
    let rest = hall.read(1).unwrap();
    let requests = board.stats().requests;
    coil.set_high().unwrap();
    // max_on is refused by the thermal protection, which says what fits: that is asked for
    assert_eq!(
        board.stats().requests - requests,
        2,
        "max_on, then the allowed on-time"
    );
    board.sleep(Duration::from_millis(50)).unwrap();
    assert!(duties(&sim)[1] > 0.0);
    // the pulse was admitted whole, so it ends by itself, without a trip
    board.sleep(Duration::from_secs(2)).unwrap();
    assert_eq!(duties(&sim)[1], 0.0, "off at the end of its pulse");
    let events = board.take_events();
    assert!(
        !events.iter().any(|e| matches!(e, Event::SafetyTrip(_))),
        "{events:?}"
    );
    let spans: Vec<(Duration, Duration)> = {
        let sim = lock_sim(&sim);
        let edges = sim.gate_history();
        let on: Vec<_> = edges.iter().filter(|e| e.channel == 1).collect();
        on.chunks(2).map(|p| (p[0].time, p[1].time)).collect()
    };
    assert_eq!(spans.len(), 1, "one pulse: {spans:?}");
    let on_ms = (spans[0].1 - spans[0].0).as_secs_f64() * 1e3;
    println!("set_high: on for {on_ms:.1} ms (coldest admission {coldest} ms, max_on {max_on} ms)");
    assert!(
        on_ms > 200.0 && on_ms <= f64::from(coldest) + 1.0,
        "on for the board's admission: {on_ms} ms"
    );
    // ground truth: as long as the coil could take, and no longer
    let truth = lock_sim(&sim).truth();
    let scene = meshworm_sim::scene::Scene::builtin("paper").unwrap();
    let wire_max = scene.wire.as_ref().unwrap().max_temperature_c;
    assert!(truth.damage.is_empty(), "{:?}", truth.damage);
    assert!(
        truth.wire_temperature_max_c <= wire_max && truth.wire_temperature_max_c > 100.0,
        "peak wire {:.1} °C",
        truth.wire_temperature_max_c
    );
    let moved = hall.read(1).unwrap();
    assert_ne!(rest, moved, "the heated coil moved the magnet");
    coil.set_high().unwrap();
    board.sleep(Duration::from_millis(5)).unwrap();
    coil.set_low().unwrap();
    assert_eq!(duties(&sim)[1], 0.0, "set_low switches off at once");
    assert!(
        matches!(board.remote_channel(9).set_high(), Err(e) if matches!(e.0, Error::Refused(ErrorCode::UnknownChannel)))
    );
}

#[test]
fn a_board_reset_is_reported_then_reconnect_recovers() {
    let (board, sim) = open("pins-only", 7);
    board
        .pulse(0, Duration::from_millis(150), Duty::FULL)
        .unwrap();
    lock_sim(&sim).reset(ResetCause::BrownOut);
    assert!(duties(&sim).iter().all(|&d| d == 0.0));
    let err = board
        .sleep(Duration::from_millis(50))
        .and_then(|()| board.heartbeat())
        .unwrap_err();
    assert!(matches!(err, Error::BoardReset { .. }), "{err}");
    assert!(
        matches!(board.heartbeat(), Err(Error::BoardReset { .. })),
        "stays lost until reconnect"
    );
    board.reconnect().unwrap();
    board.heartbeat().unwrap();
    assert_eq!(board.session(), SessionState::Open);
}

#[test]
fn schema_hash_mismatch_is_refused_naming_both_sides() {
    let (transport, sim) = SimTransport::builtin("pins-only", 8).unwrap();
    let bogus = meshworm_protocol::SCHEMA_HASH ^ 0xdead_beef;
    let error = Meshworm::builder()
        .transport(transport)
        .schema_hash_override(bogus)
        .open()
        .unwrap_err();
    let text = error.to_string();
    println!("{text}");
    match &error {
        ConnectError::VersionMismatch {
            host_version,
            host_hash,
            ..
        } => {
            assert_eq!(*host_version, meshworm_protocol::PROTOCOL_VERSION);
            assert_eq!(*host_hash, bogus);
        }
        other => panic!("{other:?}"),
    }
    assert!(
        text.contains(&format!("{bogus:#018x}")),
        "host side named: {text}"
    );
    assert!(text.contains("board"), "board side named: {text}");
    // the refused board never opened a session
    assert_eq!(lock_sim(&sim).firmware_counters().executed, 0);
    let (transport, _sim) = SimTransport::builtin("pins-only", 8).unwrap();
    let error = Meshworm::builder()
        .transport(transport)
        .protocol_version_override(99)
        .open()
        .unwrap_err();
    assert!(error.to_string().contains("version 99"), "{error}");
}

#[test]
fn the_watchdog_switches_off_when_the_host_stops_calling() {
    let (board, sim) = open("pins-only", 9);
    let watchdog = Duration::from_millis(u64::from(board.info().limits.watchdog_ms));
    board
        .pulse(
            3,
            Duration::from_millis(1500),
            Duty::from_permille(150).unwrap(),
        )
        .unwrap();
    let last_frame = lock_sim(&sim).now();
    // the host goes quiet: only the emulator runs
    lock_sim(&sim)
        .advance(watchdog + Duration::from_millis(2))
        .unwrap();
    assert!(
        duties(&sim).iter().all(|&d| d == 0.0),
        "off within the watchdog time"
    );
    assert!(lock_sim(&sim).now() - last_frame <= watchdog + Duration::from_millis(2));
    board.heartbeat().unwrap();
    board.sleep(Duration::from_millis(5)).unwrap();
    assert!(
        board
            .take_events()
            .iter()
            .any(|e| matches!(e, Event::WatchdogTripped(_)))
    );
}

#[test]
fn sleep_keeps_the_watchdog_fed_for_long_waits() {
    let (board, sim) = open("pins-only", 10);
    board.sleep(Duration::from_secs(5)).unwrap();
    assert!(
        board
            .take_events()
            .iter()
            .all(|e| !matches!(e, Event::WatchdogTripped(_)))
    );
    assert_eq!(lock_sim(&sim).firmware_counters().trips, 0);
    assert!(board.stats().heartbeats >= 15);
}
