//! The client against a scripted fake board (protocol only): sequence matching, stale replies,
//! retries, timeouts, telemetry drop counting, the version check and the reset policy.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{Answer, FakeBoard, answer, board_info};
use meshworm_driver::{ConnectError, Error, Event, Meshworm, SessionState};
use meshworm_protocol::{
    AdcCounts, Boot, ChannelSelect, Duty, ErrorCode, Request, ResetCause, Telemetry, Uplink,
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
    assert_eq!(stats.replies, 11); // Hello + 10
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
        Err(Error::InvalidArgument(_))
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
