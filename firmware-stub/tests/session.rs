#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! Sessions, Hello, NoSession, EmergencyStop, the duplicate filter, bad frames, counters.

mod common;
use common::{Bench, frame, hello};
use meshworm_firmware::{ALL_CHANNELS, Config};
use meshworm_protocol::{
    Boot, ChannelSelect, Duty, ErrorCode, Hello, LimitKind, Pulse, Refusal, Request, ResetCause,
    SCHEMA_HASH, SafetyTrip, TripReason, Uplink,
};

fn pulse(channel: u8, ms: u16) -> Request {
    Request::Pulse(Pulse {
        channel,
        duration_ms: ms,
        duty: Duty::FULL,
    })
}

#[test]
fn booted_event_is_queued_at_construction_with_event_counter_zero() {
    let mut bench = Bench::<8>::board();
    bench.drain(0);
    assert_eq!(bench.uplinks.len(), 1);
    let (_, envelope) = &bench.uplinks[0];
    assert_eq!(envelope.seq, 0, "first event carries event counter 0");
    assert_eq!(
        envelope.body,
        Uplink::Booted(Boot {
            cause: ResetCause::PowerOn
        })
    );
    // every gate is off from the start
    assert!((0..8).all(|c| !bench.on(c)));
}

#[test]
fn hello_reply_reports_board_limits_and_caps() {
    let mut bench = Bench::<8>::board();
    let Uplink::HelloReply(info) = bench.request(3, &hello()) else {
        panic!()
    };
    assert_eq!(info.channels, 8);
    assert_eq!(info.adc_channels, 8);
    assert_eq!(info.adc_bits, 10);
    assert_eq!(info.schema_hash, SCHEMA_HASH);
    assert_eq!(info.limits, Config::ATMEGA88PA_LIMITS);
    assert_eq!(info.caps, Config::ATMEGA88PA_CAPS);
    assert_eq!(info.limits.max_on_ms, 2000);
    // the coils are protected by the provisioned thermal model; the host heat budget is
    // optional and starts at its cap, where it never binds
    assert_eq!(info.limits.heat_budget_ms, u16::MAX);
    assert_eq!(info.caps.heat_budget_ms, u16::MAX);
    assert_eq!(info.limits.min_cooldown_ms, 100);
    assert_eq!(info.limits.max_channels_on, 3);
    assert_eq!(info.limits.watchdog_ms, 1000);
    assert_eq!(info.caps.watchdog_ms, 5000);
    assert!(bench.fw.session_open());
}

#[test]
fn requests_before_hello_get_no_session_and_do_nothing() {
    let mut bench = Bench::<8>::board();
    for request in [
        Request::Heartbeat,
        pulse(0, 100),
        Request::GetLimits,
        Request::GetCounters,
        Request::StopGait,
    ] {
        assert_eq!(
            bench.request(1, &request),
            Uplink::Nack(ErrorCode::NoSession),
            "{request:?}"
        );
    }
    assert!(!bench.on(0));
    assert!(bench.changes().is_empty());
    assert_eq!(bench.fw.counters().nacks, 5);
    assert_eq!(bench.fw.counters().executed, 0);
}

#[test]
fn hello_with_wrong_version_or_hash_is_refused() {
    let mut bench = Bench::<8>::board();
    let bad = Request::Hello(Hello {
        protocol_version: 99,
        schema_hash: SCHEMA_HASH,
    });
    assert_eq!(
        bench.request(1, &bad),
        Uplink::Nack(ErrorCode::VersionMismatch)
    );
    let bad = Request::Hello(Hello {
        protocol_version: meshworm_protocol::PROTOCOL_VERSION,
        schema_hash: 1,
    });
    assert_eq!(
        bench.request(2, &bad),
        Uplink::Nack(ErrorCode::VersionMismatch)
    );
    assert!(!bench.fw.session_open());
    assert_eq!(
        bench.request(3, &Request::Heartbeat),
        Uplink::Nack(ErrorCode::NoSession)
    );
}

#[test]
fn a_failed_hello_closes_an_open_session_and_stops_everything() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    assert_eq!(bench.request(10, &pulse(1, 200)), Uplink::Ack);
    assert!(bench.on(1));
    let bad = Request::Hello(Hello {
        protocol_version: 0,
        schema_hash: 0,
    });
    assert_eq!(
        bench.request(20, &bad),
        Uplink::Nack(ErrorCode::VersionMismatch)
    );
    assert!(!bench.on(1));
    assert_eq!(bench.edges(1), vec![(10, true), (20, false)]);
    assert!(!bench.fw.session_open());
}

#[test]
fn heartbeat_needs_a_session_and_is_acked_in_one() {
    let mut bench = Bench::<8>::board();
    assert_eq!(
        bench.request(0, &Request::Heartbeat),
        Uplink::Nack(ErrorCode::NoSession)
    );
    bench.request(1, &hello());
    assert_eq!(bench.request(2, &Request::Heartbeat), Uplink::Ack);
}

#[test]
fn emergency_stop_switches_everything_off_and_latches_until_hello() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    assert_eq!(bench.request(0, &pulse(0, 200)), Uplink::Ack);
    assert_eq!(bench.request(0, &pulse(2, 200)), Uplink::Ack);
    assert!(bench.on(0) && bench.on(2));
    assert_eq!(bench.request(40, &Request::EmergencyStop), Uplink::Ack);
    assert!(!bench.on(0) && !bench.on(2));
    assert_eq!(bench.edges(0), vec![(0, true), (40, false)]);
    assert!(bench.events().contains(&Uplink::SafetyTrip(SafetyTrip {
        channel: ALL_CHANNELS,
        reason: TripReason::EmergencyStop,
        timestamp_ms: 40
    })));
    assert!(bench.fw.emergency_stopped());
    // latched: actuation refused, reads still answered
    assert_eq!(
        bench.request(500, &pulse(4, 100)),
        Uplink::Nack(ErrorCode::EmergencyStopped)
    );
    assert!(matches!(
        bench.request(501, &Request::GetLimits),
        Uplink::Limits(_)
    ));
    assert_eq!(
        bench.request(502, &Request::ChannelOff(ChannelSelect::All)),
        Uplink::Ack
    );
    assert!(!bench.on(4));
    // Hello clears it
    assert!(matches!(
        bench.request(600, &hello()),
        Uplink::HelloReply(_)
    ));
    assert!(!bench.fw.emergency_stopped());
    assert_eq!(bench.request(601, &pulse(4, 100)), Uplink::Ack);
    assert!(bench.on(4));
}

#[test]
fn emergency_stop_is_honoured_without_a_session() {
    let mut bench = Bench::<8>::board();
    assert_eq!(bench.request(0, &Request::EmergencyStop), Uplink::Ack);
    assert!(bench.fw.emergency_stopped());
    // nothing was on, so no trip event
    assert!(
        bench
            .events()
            .iter()
            .all(|e| !matches!(e, Uplink::SafetyTrip(_)))
    );
}

#[test]
fn retried_request_is_answered_again_not_executed_again() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let bytes = frame(42, &pulse(3, 200));
    bench.receive(10, &bytes);
    assert!(bench.on(3));
    let pulses = bench.fw.counters().pulses;
    // the host did not see the Ack and retries (same seq, same content) while it runs …
    bench.receive(50, &bytes);
    // … and after it ended: still no second pulse, even though cool-down has passed
    bench.run_every_ms(51, 400);
    bench.receive(400, &bytes);
    let acks: Vec<_> = bench
        .uplinks
        .iter()
        .filter(|(_, e)| e.seq == 42)
        .map(|(_, e)| e.body.clone())
        .collect();
    assert_eq!(acks, vec![Uplink::Ack, Uplink::Ack, Uplink::Ack]);
    assert_eq!(bench.edges(3), vec![(10, true), (210, false)]);
    let counters = bench.fw.counters();
    assert_eq!(counters.pulses, pulses);
    assert_eq!(counters.duplicates, 2);
}

#[test]
fn retried_nack_is_answered_with_the_same_nack() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let bytes = frame(7, &pulse(9, 100));
    bench.receive(1, &bytes);
    bench.receive(2, &bytes);
    let replies: Vec<_> = bench
        .uplinks
        .iter()
        .map(|(_, e)| (e.seq, e.body.clone()))
        .collect();
    assert_eq!(
        replies,
        vec![(7, Uplink::Nack(ErrorCode::UnknownChannel)); 2]
    );
    assert_eq!(bench.fw.counters().duplicates, 1);
    assert_eq!(bench.fw.counters().nacks, 1);
}

#[test]
fn retried_refusal_is_answered_with_the_same_refusal() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let bytes = frame(7, &pulse(0, 2001));
    bench.receive(1, &bytes);
    bench.receive(2, &bytes);
    let replies: Vec<_> = bench
        .uplinks
        .iter()
        .map(|(_, e)| (e.seq, e.body.clone()))
        .collect();
    let refusal = Uplink::Refused(Refusal {
        code: ErrorCode::LimitExceeded,
        limit: LimitKind::MaxOnTime,
        limit_value: 2000,
        allowed: 2000,
    });
    assert_eq!(replies, vec![(7, refusal); 2]);
    assert_eq!(bench.fw.counters().duplicates, 1);
    assert_eq!(bench.fw.counters().nacks, 1);
    assert!(bench.changes().is_empty());
}

#[test]
fn same_seq_with_other_content_is_a_new_request() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    bench.receive(0, &frame(5, &pulse(0, 100)));
    bench.receive(0, &frame(5, &pulse(1, 100)));
    assert!(bench.on(0) && bench.on(1));
    assert_eq!(bench.fw.counters().duplicates, 0);
}

#[test]
fn delayed_duplicate_is_still_caught_after_other_requests() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let first = frame(100, &pulse(0, 100));
    bench.receive(0, &first);
    // as many other requests in between as the filter has room for besides this one
    let others = u16::try_from(meshworm_firmware::DUPLICATE_FILTER_LEN - 1).unwrap();
    for seq in 101..101 + others {
        bench.receive(1, &frame(seq, &Request::Heartbeat));
    }
    bench.run_every_ms(2, 300);
    bench.receive(300, &first);
    assert_eq!(bench.edges(0), vec![(0, true), (100, false)]);
    assert_eq!(bench.fw.counters().duplicates, 1);
}

#[test]
fn hello_clears_the_duplicate_filter() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let bytes = frame(9, &pulse(0, 100));
    bench.receive(0, &bytes);
    bench.run_every_ms(1, 199);
    bench.receive(200, &frame(50, &hello()));
    bench.receive(300, &bytes);
    assert_eq!(bench.edges(0), vec![(0, true), (100, false), (300, true)]);
    assert_eq!(bench.fw.counters().duplicates, 0);
}

#[test]
fn read_only_duplicates_are_answered_from_current_state() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let bytes = frame(11, &Request::GetCounters);
    bench.receive(0, &bytes);
    bench.receive(1, &bytes);
    let replies: Vec<_> = bench.uplinks.iter().map(|(_, e)| e.body.clone()).collect();
    let (Uplink::Counters(a), Uplink::Counters(b)) = (&replies[0], &replies[1]) else {
        panic!("{replies:?}")
    };
    assert_eq!(b.duplicates, a.duplicates + 1);
    // the first GetCounters is counted once (after its reply was built); the retry is not
    assert_eq!(b.executed, a.executed + 1);
    assert_eq!(bench.fw.counters().executed, b.executed);
}

#[test]
fn corrupt_frames_are_counted_and_the_decoder_resynchronises() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let mut bytes = frame(3, &Request::Heartbeat);
    bytes[1] ^= 0x40; // CRC will fail
    bench.receive(0, &bytes);
    bench.receive(0, &[0x55; 40]); // oversize garbage …
    bench.receive(0, &[0x00]); // … ended by a delimiter
    assert!(bench.uplinks.is_empty(), "corrupt frames get no reply");
    assert_eq!(bench.fw.counters().frames_bad, 2);
    assert_eq!(bench.request(1, &Request::Heartbeat), Uplink::Ack);
    assert_eq!(bench.fw.counters().frames_ok, 2); // Hello + Heartbeat
}

#[test]
fn undecodable_message_with_good_crc_gets_bad_frame_nack() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    // seq 77, variant index 200 (no such request), valid CRC
    let content = [77u8, 200];
    let crc = meshworm_protocol::CRC16.checksum(&content);
    let mut raw = content.to_vec();
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut encoded = vec![0u8; 16];
    let n = cobs::encode(&raw, &mut encoded);
    encoded.truncate(n);
    encoded.push(0);
    bench.receive(5, &encoded);
    let (_, reply) = bench.uplinks.last().unwrap();
    assert_eq!(reply.seq, 77);
    assert_eq!(reply.body, Uplink::Nack(ErrorCode::BadFrame));
    assert_eq!(bench.fw.counters().frames_bad, 1);
}

#[test]
fn bytes_may_arrive_split_anywhere() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let bytes = frame(12, &pulse(2, 150));
    for (i, byte) in bytes.iter().enumerate() {
        bench.receive(u32::try_from(i).unwrap(), &[*byte]);
    }
    let last = u32::try_from(bytes.len() - 1).unwrap();
    assert_eq!(bench.edges(2), vec![(last, true)]);
}

#[test]
fn counters_request_matches_the_api() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    bench.request(0, &pulse(0, 100));
    let Uplink::Counters(counters) = bench.request(1, &Request::GetCounters) else {
        panic!()
    };
    assert_eq!(counters.pulses, 1);
    assert_eq!(counters.frames_ok, 3);
    // the API view counts the GetCounters itself as executed
    assert_eq!(bench.fw.counters().executed, counters.executed + 1);
}

/// wire-format §8.9 and the README: a corrupt frame of any kind changes nothing — a running
/// pulse runs to its end, nothing is answered but a good-CRC undecodable frame.
#[test]
fn a_corrupt_frame_leaves_a_running_pulse_on() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    assert_eq!(bench.request(0, &pulse(4, 250)), Uplink::Ack);
    bench.uplinks.clear();
    let mut crc_fail = frame(3, &Request::ChannelOff(ChannelSelect::All));
    crc_fail[2] ^= 0x01;
    let mut truncated = frame(4, &Request::ChannelOff(ChannelSelect::All));
    truncated.remove(truncated.len() - 2);
    let garbage = [0x42u8; 60];
    for (t, bytes) in [
        (50, crc_fail.as_slice()),
        (60, truncated.as_slice()),
        (70, garbage.as_slice()),
        (71, &[0x00][..]),
        (80, &[0x01, 0x00][..]),
    ] {
        bench.receive(t, bytes);
        assert!(bench.on(4), "still on after the corrupt frame at {t} ms");
    }
    assert!(
        bench.uplinks.is_empty(),
        "no reply to corrupt frames: {:?}",
        bench.uplinks
    );
    bench.run_every_ms(81, 300);
    assert_eq!(
        bench.edges(4),
        vec![(0, true), (250, false)],
        "ran to its end"
    );
    assert_eq!(bench.fw.counters().frames_bad, 4);
}

/// wire-format §8.6: while an emergency stop is latched exactly `Pulse`, `StartGait` and
/// `ClosedLoopPulse` are refused; every other request works as usual.
#[test]
fn an_emergency_stop_refuses_exactly_the_three_requests_that_switch_on() {
    use meshworm_protocol::{ClosedLoopPulse, SensorWindow, Subscription};
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    assert_eq!(bench.request(0, &Request::EmergencyStop), Uplink::Ack);
    let gait = meshworm_firmware::gait::short_wave(
        5,
        2500,
        200,
        Duty::FULL,
        meshworm_protocol::Direction::Forward,
        None,
    );
    let closed_loop = ClosedLoopPulse {
        channel: 0,
        target_counts: 10,
        max_on_ms: 100,
        duty: Duty::FULL,
    };
    for refused in [
        pulse(0, 100),
        Request::StartGait(gait),
        Request::ClosedLoopPulse(closed_loop),
    ] {
        assert_eq!(
            bench.request(1, &refused),
            Uplink::Nack(ErrorCode::EmergencyStopped),
            "{refused:?}"
        );
    }
    let limits = bench.limits();
    let window = SensorWindow { first: 0, count: 2 };
    for works in [
        Request::Heartbeat,
        Request::ChannelOff(ChannelSelect::All),
        Request::ChannelOff(ChannelSelect::One(1)),
        Request::StopGait,
        Request::ReadSensors(window),
        Request::Subscribe(Subscription {
            period_ms: 100,
            sensors: window,
            channels_first: 0,
        }),
        Request::Unsubscribe,
        Request::GetLimits,
        Request::SetLimits(limits),
        Request::GetCounters,
        Request::GetProvisioning,
        Request::GetBootInfo,
        Request::EmergencyStop,
    ] {
        let reply = bench.request(2, &works);
        assert!(
            !matches!(reply, Uplink::Nack(_) | Uplink::Refused(_)),
            "{works:?} while latched: {reply:?}"
        );
    }
    assert!(bench.fw.emergency_stopped());
    bench.request(3, &hello());
    assert!(!bench.fw.emergency_stopped(), "Hello clears it");
    assert_eq!(bench.request(3, &pulse(0, 100)), Uplink::Ack);
}
