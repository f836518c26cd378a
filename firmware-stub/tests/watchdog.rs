#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! The link watchdog.

mod common;
use common::{Bench, frame};
use meshworm_firmware::{Config, Millis};
use meshworm_protocol::{ClosedLoopPulse, Direction, Duty, Request, Uplink, WatchdogTrip};

fn board() -> Bench<8> {
    Bench::session(Config::ATMEGA88PA)
}

fn start_activity(bench: &mut Bench<8>) {
    // a two-segment gait on channels 0‥1 and a gentle closed loop on channel 2 (150 ‰: its
    // heat account settles at 150 ms-equivalent, under the 200 ms budget)
    let gait =
        meshworm_firmware::gait::short_wave(2, 1000, 100, Duty::FULL, Direction::Forward, None);
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    let closed_loop = ClosedLoopPulse {
        channel: 2,
        target_counts: 100,
        max_on_ms: 2000,
        duty: Duty::from_permille(150).unwrap(),
    };
    assert_eq!(
        bench.request(0, &Request::ClosedLoopPulse(closed_loop)),
        Uplink::Ack
    );
}

#[test]
fn silence_switches_everything_off_and_reports_when_the_link_returns() {
    let mut bench = board();
    start_activity(&mut bench);
    bench.run_every_ms(1, 999);
    assert!(bench.on(2));
    bench.poll(1000);
    assert!(!bench.on(2));
    assert_eq!(bench.fw.channels_on(), 0);
    assert_eq!(bench.fw.gait_phase(), None);
    assert!(
        !bench
            .events()
            .iter()
            .any(|e| matches!(e, Uplink::WatchdogTripped(_)))
    );
    bench.run_every_ms(1001, 2999);
    let edges_after: Vec<_> = bench
        .changes()
        .into_iter()
        .filter(|c| c.tick > 1000)
        .collect();
    assert!(
        edges_after.is_empty(),
        "nothing switches while the link is down: {edges_after:?}"
    );
    assert_eq!(bench.request(3000, &Request::Heartbeat), Uplink::Ack);
    assert!(
        bench
            .events()
            .contains(&Uplink::WatchdogTripped(WatchdogTrip {
                timestamp_ms: 1000
            }))
    );
    assert_eq!(bench.fw.counters().trips, 1);
    // re-armed by the frame
    assert_eq!(bench.fw.next_deadline(), Some(Millis(4000)));
}

#[test]
fn heartbeats_keep_it_quiet() {
    let mut bench = board();
    start_activity(&mut bench);
    for t in 1..=3000 {
        if t % 900 == 0 {
            bench.request(t, &Request::Heartbeat);
        } else {
            bench.poll(t);
        }
    }
    assert_eq!(bench.fw.counters().trips, 0);
    assert!(bench.fw.gait_phase().is_some());
}

#[test]
fn corrupt_frames_do_not_feed_it() {
    let mut bench = board();
    start_activity(&mut bench);
    let mut corrupt = frame(5, &Request::Heartbeat);
    corrupt[2] ^= 1;
    bench.run_every_ms(1, 500);
    bench.receive(500, &corrupt);
    bench.run_every_ms(501, 1000);
    assert_eq!(bench.fw.channels_on(), 0);
    assert_eq!(bench.fw.counters().trips, 1);
}

#[test]
fn no_watchdog_without_a_session() {
    let bench = Bench::<8>::board();
    assert_eq!(bench.fw.next_deadline(), None);
}

#[test]
fn the_watchdog_limit_can_be_changed() {
    let mut bench = board();
    let mut limits = bench.limits();
    limits.watchdog_ms = 250;
    bench.request(100, &Request::SetLimits(limits));
    assert_eq!(bench.fw.next_deadline(), Some(Millis(350)));
    bench.run_deadlines(400);
    assert_eq!(bench.fw.counters().trips, 1);
}

/// wire-format §8.4: frames answered `Nack(BadFrame)` do not feed the watchdog either; a trip
/// sends no `SafetyTrip`, and the session survives it with its limits and its telemetry.
#[test]
fn bad_frame_nacks_do_not_feed_it_and_the_session_survives_a_trip() {
    let mut bench = board();
    let lowered = common::limits_with(bench.limits(), |l| l.min_cooldown_ms = 150);
    bench.request(0, &Request::SetLimits(lowered));
    let subscription = meshworm_protocol::Subscription {
        period_ms: 100,
        sensors: meshworm_protocol::SensorWindow { first: 0, count: 1 },
        channels_first: 0,
    };
    assert_eq!(
        bench.request(0, &Request::Subscribe(subscription)),
        Uplink::Ack
    );
    start_activity(&mut bench);
    // seq 9, no such request variant, good CRC: answered, but not a request
    let content = [9u8, 200];
    let crc = meshworm_protocol::CRC16.checksum(&content);
    let mut raw = content.to_vec();
    raw.extend(crc.to_le_bytes());
    let mut encoded = [0u8; 16];
    let n = cobs::encode(&raw, &mut encoded);
    let mut bad = encoded[..n].to_vec();
    bad.push(0);
    bench.run_every_ms(1, 600);
    bench.receive(600, &bad);
    assert!(
        bench
            .uplinks
            .iter()
            .any(|(_, e)| e.seq == 9
                && e.body == Uplink::Nack(meshworm_protocol::ErrorCode::BadFrame))
    );
    bench.run_every_ms(601, 1000);
    assert_eq!(
        bench.fw.channels_on(),
        0,
        "tripped at 1000 ms despite the frame at 600"
    );
    assert_eq!(bench.fw.counters().trips, 1);
    let after_trip = bench.uplinks.len();
    bench.run_every_ms(1001, 1500);
    assert!(bench.fw.session_open(), "the session survives a trip");
    assert_eq!(bench.limits(), lowered, "and its limits");
    let later: Vec<_> = bench.uplinks[after_trip..]
        .iter()
        .map(|(_, e)| e.body.clone())
        .collect();
    assert!(
        later
            .iter()
            .filter(|b| matches!(b, Uplink::Telemetry(_)))
            .count()
            >= 4,
        "telemetry keeps running: {later:?}"
    );
    assert!(
        bench
            .events()
            .iter()
            .all(|e| !matches!(e, Uplink::SafetyTrip(_))),
        "no SafetyTrip for a watchdog trip"
    );
    assert_eq!(bench.request(1500, &Request::Heartbeat), Uplink::Ack);
    assert!(
        bench
            .events()
            .iter()
            .any(|e| matches!(e, Uplink::WatchdogTripped(_)))
    );
}
