//! The client against a scripted fake board (protocol only): sequence matching, stale replies,
//! retries, timeouts, telemetry drop counting, the version check and the reset policy.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{Answer, FakeBoard, answer, board_info};
use embedded_hal::digital::OutputPin;
use meshworm_driver::{ConnectError, Error, Event, Meshworm, SessionState};
use meshworm_protocol::{
    AdcCounts, Boot, BootInfo, ChannelSelect, Duty, ErrorCode, LimitKind, Refusal, Request,
    ResetCause, Telemetry, Uplink,
};

fn open(board: FakeBoard) -> Meshworm<FakeBoard> {
    Meshworm::builder()
        .transport(board)
        .timeout(Duration::from_millis(50))
        .retries(2)
        .open()
        .unwrap()
}

#[test]
fn replies_are_matched_by_seq_and_stale_ones_dropped() {
    // Before each real reply the board sends a reply with a wrong seq and a duplicate of the
    // previous reply: the client must skip both and return the right one.
    let board = FakeBoard::new(|seq, _| {
        vec![
            answer(seq.wrapping_add(100), Uplink::Nack(ErrorCode::Busy)),
            answer(seq.wrapping_sub(1), Uplink::Ack),
            answer(seq, Uplink::Ack),
        ]
    });
    let client = open(board);
    for _ in 0..10 {
        client.heartbeat().unwrap();
    }
    let stats = client.stats();
    assert_eq!(stats.replies, 12); // Hello + GetProvisioning + 10
    assert_eq!(stats.stale_replies, 20);
    assert_eq!(stats.retries, 0);
}

#[test]
fn a_lost_reply_is_retried_with_the_same_seq() {
    let mut calls = 0;
    let board = FakeBoard::new(move |seq, request| {
        calls += 1;
        // the first Pulse attempt gets no answer
        if matches!(request, Request::Pulse(_)) && calls == 1 {
            return vec![];
        }
        vec![answer(seq, Uplink::Ack)]
    });
    let log = board.log.clone();
    let client = open(board);
    client
        .pulse(1, Duration::from_millis(100), Duty::FULL)
        .unwrap();
    let log = log.lock().unwrap();
    let pulses: Vec<_> = log
        .iter()
        .filter(|(_, r)| matches!(r, Request::Pulse(_)))
        .collect();
    assert_eq!(pulses.len(), 2, "one resend");
    assert_eq!(pulses[0].0, pulses[1].0, "the resend keeps the seq");
    assert_eq!(client.stats().retries, 1);
}

#[test]
fn a_late_reply_to_an_earlier_attempt_completes_the_call_once() {
    // The reply comes after the first timeout, so the retry's reply is a duplicate.
    let board = FakeBoard::new(|seq, _| {
        vec![Answer {
            after: Duration::from_millis(70),
            seq,
            body: Uplink::Ack,
        }]
    });
    let client = open(board);
    client.all_off().unwrap();
    // the second answer (to the retry) is stale when the next call runs
    client.heartbeat().unwrap_or(());
    assert!(client.stats().stale_replies >= 1);
}

#[test]
fn no_answer_gives_a_timeout_after_bounded_retries() {
    let board = FakeBoard::new(|_, _| vec![]);
    let client = open(board);
    let start = client.now();
    match client.counters() {
        Err(Error::Timeout {
            attempts, waited, ..
        }) => {
            assert_eq!(attempts, 3);
            assert!(waited >= Duration::from_millis(150));
        }
        other => panic!("expected a timeout, got {other:?}"),
    }
    // virtual time: exactly 3 × 50 ms passed
    assert_eq!(client.now() - start, Duration::from_millis(150));
    assert_eq!(client.session(), SessionState::Open);
}

#[test]
fn nack_is_a_typed_refusal() {
    let board = FakeBoard::new(|seq, _| vec![answer(seq, Uplink::Nack(ErrorCode::CoolingDown))]);
    let client = open(board);
    match client.pulse(0, Duration::from_millis(10), Duty::FULL) {
        Err(Error::Refused(ErrorCode::CoolingDown)) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn pulse_longer_than_the_wire_allows_is_rejected_host_side() {
    let board = FakeBoard::new(|seq, _| vec![answer(seq, Uplink::Ack)]);
    let client = open(board);
    assert!(matches!(
        client.pulse(0, Duration::from_secs(100), Duty::FULL),
        Err(Error::InvalidArgument { .. })
    ));
}

#[test]
fn unexpected_reply_kind_is_a_protocol_error() {
    let board = FakeBoard::new(|seq, _| vec![answer(seq, Uplink::Ack)]);
    let client = open(board);
    assert!(matches!(client.counters(), Err(Error::Protocol(_))));
}

fn telemetry(t: u32) -> Uplink {
    Uplink::Telemetry(Telemetry {
        timestamp_ms: t,
        channels_first: 0,
        channels_on: 0,
        sensors_first: 0,
        counts: AdcCounts::from_slice(&[512]).unwrap(),
        gait: None,
        dropped: 0,
    })
}

#[test]
fn telemetry_ring_drops_oldest_and_counts() {
    // Every heartbeat is answered after 10 telemetry events (event counter 0, 1, 2, ...).
    let event_seq = Arc::new(Mutex::new(0u16));
    let board = FakeBoard::new(move |seq, _| {
        let mut answers = Vec::new();
        for _ in 0..10 {
            let mut e = event_seq.lock().unwrap();
            answers.push(answer(*e, telemetry(u32::from(*e))));
            *e += 1;
        }
        answers.push(answer(seq, Uplink::Ack));
        answers
    });
    let client = Meshworm::builder()
        .transport(board)
        .telemetry_capacity(16)
        .open()
        .unwrap();
    for _ in 0..5 {
        client.heartbeat().unwrap();
    }
    // 50 telemetry frames for the heartbeats (the Hello gets none), ring holds 16
    let frames = client.take_telemetry();
    assert_eq!(frames.len(), 16);
    assert_eq!(client.telemetry_dropped(), 50 - 16);
    assert_eq!(
        frames.first().unwrap().timestamp_ms,
        34,
        "oldest dropped first"
    );
    assert_eq!(frames.last().unwrap().timestamp_ms, 49, "newest kept");
    assert_eq!(client.stats().events_lost, 0);
}

#[test]
fn duplicated_and_missing_events_are_sorted_out_by_the_event_counter() {
    let mut n = 0u16;
    let board = FakeBoard::new(move |seq, _| {
        n += 1;
        // event counter: 1, 1 (duplicate), 3 (2 lost)
        let trip = Uplink::GaitDone(meshworm_protocol::GaitDone { cycles: n });
        match n {
            1 => vec![
                answer(1, trip.clone()),
                answer(1, trip),
                answer(seq, Uplink::Ack),
            ],
            _ => vec![answer(3, trip), answer(seq, Uplink::Ack)],
        }
    });
    let client = open(board);
    client.heartbeat().unwrap();
    client.heartbeat().unwrap();
    let events = client.take_events();
    assert_eq!(events.len(), 2, "{events:?}");
    let stats = client.stats();
    assert_eq!(stats.duplicate_events, 1);
    assert_eq!(stats.events_lost, 1);
}

/// Issue 15 defect: `events_lost` counts every gap in the board's event counter — events lost
/// on the link **and** telemetry frames the board dropped (each still takes an event number,
/// and the next frame's `dropped` reports it), as its documentation says; the link's share is
/// `events_lost` minus the frames' `dropped`.
#[test]
fn events_lost_counts_board_dropped_telemetry_and_link_losses() {
    let telemetry = |ms: u32, dropped: u16| {
        Uplink::Telemetry(meshworm_protocol::Telemetry {
            timestamp_ms: ms,
            channels_first: 0,
            channels_on: 0,
            sensors_first: 0,
            counts: meshworm_protocol::AdcCounts::default(),
            gait: None,
            dropped,
        })
    };
    let mut n = 0u16;
    let board = FakeBoard::new(move |seq, _| {
        n += 1;
        match n {
            // event 1: telemetry; event 2: a telemetry frame the board dropped (not sent);
            // event 3: telemetry reporting that drop
            1 => vec![
                answer(1, telemetry(10, 0)),
                answer(3, telemetry(30, 1)),
                answer(seq, Uplink::Ack),
            ],
            // event 4 is lost on the link; event 5 arrives
            _ => vec![
                answer(
                    5,
                    Uplink::GaitDone(meshworm_protocol::GaitDone { cycles: 1 }),
                ),
                answer(seq, Uplink::Ack),
            ],
        }
    });
    let client = open(board);
    client.heartbeat().unwrap();
    client.heartbeat().unwrap();
    let frames = client.take_telemetry();
    assert_eq!(frames.len(), 2);
    let board_dropped: u64 = frames.iter().map(|f| u64::from(f.dropped)).sum();
    let stats = client.stats();
    assert_eq!(
        stats.events_lost, 2,
        "one dropped by the board, one lost on the link"
    );
    assert_eq!(board_dropped, 1);
    assert_eq!(stats.events_lost - board_dropped, 1, "the link's share");
    assert_eq!(stats.events, 3);
}

#[test]
fn a_board_reset_mid_session_is_reported_until_reconnect() {
    let mut resets = 0;
    let board = FakeBoard::new(move |seq, request| match request {
        Request::GetCounters if resets == 0 => {
            resets += 1;
            vec![answer(
                0,
                Uplink::Booted(Boot {
                    cause: ResetCause::BrownOut,
                }),
            )]
        }
        _ => vec![answer(seq, Uplink::Ack)],
    });
    let client = open(board);
    match client.counters() {
        Err(Error::BoardReset {
            cause: Some(ResetCause::BrownOut),
        }) => {}
        other => panic!("{other:?}"),
    }
    assert!(matches!(client.heartbeat(), Err(Error::BoardReset { .. })));
    assert!(
        client
            .take_events()
            .iter()
            .any(|e| matches!(e, Event::Booted(_)))
    );
    client.reconnect().unwrap();
    client.heartbeat().unwrap();
}

#[test]
fn nack_no_session_means_the_board_reset() {
    let board = FakeBoard::new(|seq, _| vec![answer(seq, Uplink::Nack(ErrorCode::NoSession))]);
    let client = open(board);
    assert!(matches!(
        client.heartbeat(),
        Err(Error::BoardReset { cause: None })
    ));
    assert!(matches!(client.session(), SessionState::BoardReset(None)));
}

#[test]
fn version_mismatch_in_hello_reply_names_both_sides() {
    let board = FakeBoard::raw(|seq, _| {
        let mut info = board_info();
        info.protocol_version = 9;
        info.schema_hash = 0x1234_5678_9abc_def0;
        vec![answer(seq, Uplink::HelloReply(info))]
    });
    let error = Meshworm::builder().transport(board).open().unwrap_err();
    let text = error.to_string();
    println!("{text}");
    match error {
        ConnectError::VersionMismatch {
            host_version,
            host_hash,
            board_version,
            board_hash,
        } => {
            assert_eq!(host_version, meshworm_protocol::PROTOCOL_VERSION);
            assert_eq!(host_hash, meshworm_protocol::SCHEMA_HASH);
            assert_eq!(board_version, Some(9));
            assert_eq!(board_hash, Some(0x1234_5678_9abc_def0));
        }
        other => panic!("{other:?}"),
    }
    assert!(text.contains("0x123456789abcdef0"), "{text}");
    assert!(
        text.contains(&format!("{:#018x}", meshworm_protocol::SCHEMA_HASH)),
        "{text}"
    );
}

#[test]
fn hello_without_answer_is_a_connect_timeout() {
    let board = FakeBoard::raw(|_, _| vec![]);
    let error = Meshworm::builder()
        .transport(board)
        .retries(1)
        .open()
        .unwrap_err();
    assert!(
        matches!(error, ConnectError::Timeout { attempts: 2, .. }),
        "{error}"
    );
}

#[test]
fn dropping_the_client_switches_everything_off() {
    let board = FakeBoard::new(|seq, _| vec![answer(seq, Uplink::Ack)]);
    let log = board.log.clone();
    let client = open(board);
    let clone = client.clone();
    drop(client);
    assert!(
        !log.lock()
            .unwrap()
            .iter()
            .any(|(_, r)| matches!(r, Request::ChannelOff(_)))
    );
    drop(clone); // the last handle
    let log = log.lock().unwrap();
    assert!(
        matches!(
            log.last(),
            Some((_, Request::ChannelOff(ChannelSelect::All)))
        ),
        "{log:?}"
    );
}

#[test]
fn sleep_feeds_the_watchdog_at_the_heartbeat_interval() {
    let board = FakeBoard::new(|seq, _| vec![answer(seq, Uplink::Ack)]);
    let log = board.log.clone();
    let client = Meshworm::builder()
        .transport(board)
        .heartbeat_interval(Duration::from_millis(100))
        .open()
        .unwrap();
    client.sleep(Duration::from_secs(1)).unwrap();
    let beats = log
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, r)| matches!(r, Request::Heartbeat))
        .count();
    assert!(
        (9..=11).contains(&beats),
        "{beats} heartbeats in 1 s at 100 ms"
    );
}

#[test]
fn the_handshake_reads_the_provisioning_every_time() {
    // the board reports another drive current at each handshake
    let mut handshakes = 0u16;
    let board = FakeBoard::raw(move |seq, request| match request {
        Request::Hello(_) => vec![answer(seq, Uplink::HelloReply(board_info()))],
        Request::GetProvisioning => {
            handshakes += 1;
            let mut p = common::provisioning();
            p.drive_current_ma = 400 + handshakes;
            vec![answer(seq, Uplink::Provisioning(p))]
        }
        _ => vec![answer(seq, Uplink::Ack)],
    });
    let log = board.log.clone();
    let client = open(board);
    assert_eq!(client.provisioning().drive_current_ma, 401);
    assert_eq!(
        client.provisioning(),
        meshworm_protocol::Provisioning {
            drive_current_ma: 401,
            ..common::provisioning()
        }
    );
    client.reconnect().unwrap();
    assert_eq!(client.provisioning().drive_current_ma, 402, "read again");
    let log = log.lock().unwrap();
    let kinds: Vec<&str> = log.iter().map(|(_, r)| r.name()).collect();
    assert_eq!(
        kinds,
        ["Hello", "GetProvisioning", "Hello", "GetProvisioning"],
        "the provisioning is read right after each Hello"
    );
}

#[test]
fn a_board_that_does_not_report_its_provisioning_fails_the_handshake() {
    // a board answering GetProvisioning with something else: typed error, no session
    let board = FakeBoard::raw(|seq, request| match request {
        Request::Hello(_) => vec![answer(seq, Uplink::HelloReply(board_info()))],
        _ => vec![answer(seq, Uplink::Nack(ErrorCode::BadFrame))],
    });
    let error = Meshworm::builder().transport(board).open().unwrap_err();
    assert!(matches!(error, ConnectError::Protocol(_)), "{error:?}");
    // and one that never answers it: a timeout
    let board = FakeBoard::raw(|seq, request| match request {
        Request::Hello(_) => vec![answer(seq, Uplink::HelloReply(board_info()))],
        _ => vec![],
    });
    let error = Meshworm::builder()
        .transport(board)
        .timeout(Duration::from_millis(50))
        .retries(1)
        .open()
        .unwrap_err();
    assert!(
        matches!(error, ConnectError::Timeout { attempts: 2, .. }),
        "{error:?}"
    );
}

/// Driver bug (see the report): `reconnect` sets the session `Open` as soon as the Hello is
/// answered, before `GetProvisioning`; when that then fails, `reconnect` returns an error but
/// the session stays `Open` (with the previous board's provisioning), so calls go through on
/// a handshake that failed.
#[test]
fn a_failed_reconnect_does_not_leave_the_session_open() {
    let mut provisioning_asked = 0;
    let board = FakeBoard::raw(move |seq, request| match request {
        Request::Hello(_) => vec![answer(seq, Uplink::HelloReply(board_info()))],
        Request::GetProvisioning => {
            provisioning_asked += 1;
            if provisioning_asked == 1 {
                vec![answer(seq, Uplink::Provisioning(common::provisioning()))]
            } else {
                vec![] // lost from the second handshake on
            }
        }
        _ => vec![answer(seq, Uplink::Ack)],
    });
    let client = open(board);
    let error = client.reconnect().unwrap_err();
    assert!(matches!(error, ConnectError::Timeout { .. }), "{error:?}");
    assert_ne!(
        client.session(),
        SessionState::Open,
        "the handshake failed, yet the session is open"
    );
    assert!(
        client.heartbeat().is_err(),
        "no call before a good handshake"
    );
}

#[test]
fn a_limit_refusal_is_typed_with_its_limit() {
    let refusal = Refusal {
        code: ErrorCode::Overheat,
        limit: LimitKind::WireTemperature,
        limit_value: 1500,
        allowed: 18,
    };
    let board = FakeBoard::new(move |seq, request| match request {
        Request::Pulse(_) => vec![answer(seq, Uplink::Refused(refusal))],
        Request::SetLimits(l) if l.watchdog_ms > 5000 => vec![answer(
            seq,
            Uplink::Refused(Refusal {
                code: ErrorCode::LimitExceeded,
                limit: LimitKind::Watchdog,
                limit_value: 5000,
                allowed: 5000,
            }),
        )],
        _ => vec![answer(seq, Uplink::Nack(ErrorCode::Busy))],
    });
    let client = open(board);
    let before = client.stats().refused;
    match client.pulse(0, Duration::from_millis(100), Duty::FULL) {
        Err(Error::Limit(got)) => assert_eq!(got, refusal),
        other => panic!("{other:?}"),
    }
    let error = client
        .pulse(0, Duration::from_millis(100), Duty::FULL)
        .unwrap_err();
    assert_eq!(error.refusal_code(), Some(ErrorCode::Overheat));
    let text = error.to_string();
    assert!(
        text.contains("150.0 °C") && text.contains("18 ms"),
        "the message names the limit and what would fit: {text}"
    );
    let mut limits = board_info().limits;
    limits.watchdog_ms = 6000;
    match client.set_limits(&limits) {
        Err(Error::Limit(r)) => {
            assert_eq!(
                (r.code, r.limit, r.allowed),
                (ErrorCode::LimitExceeded, LimitKind::Watchdog, 5000)
            );
        }
        other => panic!("{other:?}"),
    }
    // a refusal without a limit stays a plain Nack
    let error = client.channel_off(0).unwrap_err();
    assert!(
        matches!(error, Error::Refused(ErrorCode::Busy)),
        "{error:?}"
    );
    assert_eq!(error.refusal_code(), Some(ErrorCode::Busy));
    assert_eq!(
        Error::Timeout {
            seq: 1,
            waited: Duration::ZERO,
            attempts: 1
        }
        .refusal_code(),
        None
    );
    assert_eq!(
        client.stats().refused - before,
        4,
        "each refusal counted once"
    );
}

#[test]
fn boot_info_is_read_from_the_board() {
    let info = BootInfo {
        cause: ResetCause::Watchdog,
        uptime_ms: 123_456,
    };
    let board = FakeBoard::new(move |seq, request| match request {
        Request::GetBootInfo => vec![answer(seq, Uplink::BootInfo(info))],
        _ => vec![answer(seq, Uplink::Ack)],
    });
    let log = board.log.clone();
    let client = open(board);
    assert_eq!(client.boot_info().unwrap(), info);
    assert!(
        log.lock()
            .unwrap()
            .iter()
            .any(|(_, r)| matches!(r, Request::GetBootInfo))
    );
    // a board answering with anything else: a protocol error, not a made-up value
    let board = FakeBoard::new(|seq, _| vec![answer(seq, Uplink::Ack)]);
    let client = open(board);
    assert!(matches!(client.boot_info(), Err(Error::Protocol(_))));
}

/// Driver bug (see the report): `RemoteChannel::set_high` takes the `allowed` of *any* limit
/// refusal as an on-time, but for a cool-down `allowed` is the milliseconds left until it
/// ends (for channels: the channels free; for duty: permille). A channel still cooling down
/// for 40 ms is then pulsed for 40 ms (if the cool-down has ended when the retry arrives)
/// instead of its max on-time, or refused twice.
#[test]
fn set_high_does_not_take_a_cool_down_for_an_on_time() {
    let max_on = board_info().limits.max_on_ms;
    // the board is cooling down at the first request and done by the second
    let mut pulses = 0;
    let board = FakeBoard::new(move |seq, request| match request {
        Request::Pulse(_) => {
            pulses += 1;
            if pulses == 1 {
                vec![answer(
                    seq,
                    Uplink::Refused(Refusal {
                        code: ErrorCode::CoolingDown,
                        limit: LimitKind::MinCooldown,
                        limit_value: 100,
                        allowed: 40,
                    }),
                )]
            } else {
                vec![answer(seq, Uplink::Ack)]
            }
        }
        _ => vec![answer(seq, Uplink::Ack)],
    });
    let log = board.log.clone();
    let client = open(board);
    let result = client.remote_channel(0).set_high();
    let durations: Vec<u16> = log
        .lock()
        .unwrap()
        .iter()
        .filter_map(|(_, r)| match r {
            Request::Pulse(p) => Some(p.duration_ms),
            _ => None,
        })
        .collect();
    // expected: the cool-down refusal is the answer (no second pulse sized by `allowed`)
    assert!(
        matches!(&result, Err(e) if e.0.refusal_code() == Some(ErrorCode::CoolingDown)),
        "{result:?}; pulses asked: {durations:?}"
    );
    assert_eq!(durations, [max_on], "one pulse of the max on-time asked");
}

#[test]
fn set_high_asks_for_the_on_time_the_board_says_fits() {
    let max_on = board_info().limits.max_on_ms;
    let board = FakeBoard::new(move |seq, request| match request {
        Request::Pulse(p) if p.duration_ms > 240 => vec![answer(
            seq,
            Uplink::Refused(Refusal {
                code: ErrorCode::Overheat,
                limit: LimitKind::WireTemperature,
                limit_value: 1500,
                allowed: 240,
            }),
        )],
        _ => vec![answer(seq, Uplink::Ack)],
    });
    let log = board.log.clone();
    let client = open(board);
    client.remote_channel(3).set_high().unwrap();
    let pulses: Vec<(u8, u16, Duty)> = log
        .lock()
        .unwrap()
        .iter()
        .filter_map(|(_, r)| match r {
            Request::Pulse(p) => Some((p.channel, p.duration_ms, p.duty)),
            _ => None,
        })
        .collect();
    assert_eq!(
        pulses,
        [(3, max_on, Duty::FULL), (3, 240, Duty::FULL)],
        "the max on-time, then what the board said would fit, at the highest duty"
    );
}
