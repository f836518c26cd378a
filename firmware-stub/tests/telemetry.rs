#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! Telemetry: rate, content, drop counting, and replies never queued behind it.

mod common;
use common::{Bench, frame};
use meshworm_firmware::Config;
use meshworm_protocol::{
    Decoder, Duty, ErrorCode, Pulse, Request, SensorWindow, Subscription, Telemetry,
    UPLINK_FRAME_MAX, Uplink,
};

fn board() -> Bench<8> {
    let mut limits = Config::ATMEGA88PA_LIMITS;
    limits.watchdog_ms = 5000;
    Bench::session(Config::ATMEGA88PA.with_limits(limits))
}

fn subscribe(period_ms: u16) -> Request {
    Request::Subscribe(Subscription {
        period_ms,
        sensors: SensorWindow { first: 1, count: 3 },
        channels_first: 0,
    })
}

fn telemetry(bench: &Bench<8>) -> Vec<(u16, Telemetry)> {
    bench
        .uplinks
        .iter()
        .filter_map(|(_, e)| {
            if let Uplink::Telemetry(t) = &e.body {
                Some((e.seq, t.clone()))
            } else {
                None
            }
        })
        .collect()
}

#[test]
fn frames_arrive_at_the_requested_period_with_state_and_readings() {
    let mut bench = board();
    bench.set_adc(1, 11);
    bench.set_adc(2, 22);
    bench.set_adc(3, 33);
    assert_eq!(bench.request(0, &subscribe(100)), Uplink::Ack);
    bench.run_every_ms(1, 149);
    bench.request(
        150,
        &Request::Pulse(Pulse {
            channel: 5,
            duration_ms: 100,
            duty: Duty::FULL,
        }),
    );
    bench.run_every_ms(151, 1000);
    let frames = telemetry(&bench);
    let stamps: Vec<u32> = frames.iter().map(|(_, t)| t.timestamp_ms).collect();
    assert_eq!(stamps, (1..=10).map(|k| k * 100).collect::<Vec<_>>());
    assert!(
        frames
            .iter()
            .all(|(_, t)| t.counts.as_slice() == [11, 22, 33] && t.sensors_first == 1)
    );
    assert!(frames.iter().all(|(_, t)| t.dropped == 0));
    let on_at_200 = &frames[1].1;
    assert_eq!(on_at_200.channels_on, 1 << 5);
    assert_eq!(frames[2].1.channels_on, 0);
    // events carry consecutive event numbers
    let seqs: Vec<u16> = frames.iter().map(|(s, _)| *s).collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
    assert_eq!(bench.fw.counters().telemetry_dropped, 0);
}

#[test]
fn polling_at_deadlines_gives_the_same_telemetry() {
    let mut bench = board();
    bench.request(3, &subscribe(37));
    bench.run_deadlines(1000);
    let stamps: Vec<u32> = telemetry(&bench)
        .iter()
        .map(|(_, t)| t.timestamp_ms)
        .collect();
    assert_eq!(stamps, (1..=26).map(|k| 3 + k * 37).collect::<Vec<_>>());
}

#[test]
fn a_slow_link_drops_frames_and_counts_them() {
    let mut bench = board();
    bench.request(0, &subscribe(100));
    // the host does not read for a second: only the first frame waits, nine are dropped
    for t in 1..=1000 {
        bench.set_now(t);
        bench.fw.poll(meshworm_firmware::Millis(t));
    }
    assert_eq!(bench.fw.counters().telemetry_dropped, 9);
    bench.drain(1000);
    bench.run_every_ms(1001, 1100);
    let frames = telemetry(&bench);
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0].1.timestamp_ms, 100);
    assert_eq!(frames[1].1.timestamp_ms, 1100);
    assert_eq!(
        frames[1].1.dropped, 9,
        "the next frame reports what was dropped"
    );
    // event numbers advance for dropped frames too, so a host can see the gap
    assert_eq!(frames[1].0 - frames[0].0, 10);
}

#[test]
fn replies_go_before_telemetry_that_has_not_started() {
    let mut bench = board();
    bench.request(0, &subscribe(10));
    bench.set_now(10);
    bench.fw.poll(meshworm_firmware::Millis(10)); // telemetry frame waiting, not drained
    bench.uplinks.clear();
    bench.set_now(11);
    bench.fw.receive(
        meshworm_firmware::Millis(11),
        &frame(900, &Request::Heartbeat),
    );
    bench.drain(11);
    let order: Vec<bool> = bench
        .uplinks
        .iter()
        .map(|(_, e)| e.body.is_reply())
        .collect();
    assert_eq!(order, vec![true, false], "Ack first, then the telemetry");
}

#[test]
fn a_telemetry_frame_already_on_the_wire_is_finished_first() {
    let mut bench = board();
    bench.request(0, &subscribe(10));
    bench.set_now(10);
    bench.fw.poll(meshworm_firmware::Millis(10));
    let mut wire = vec![0u8; 4];
    assert_eq!(bench.fw.transmit(&mut wire), 4); // telemetry started
    bench.fw.receive(
        meshworm_firmware::Millis(11),
        &frame(901, &Request::Heartbeat),
    );
    let mut rest = [0u8; 256];
    let n = bench.fw.transmit(&mut rest);
    wire.extend_from_slice(&rest[..n]);
    let mut decoder: Decoder<UPLINK_FRAME_MAX> = Decoder::new();
    let frames: Vec<Uplink> = wire
        .iter()
        .filter_map(|&b| decoder.push::<Uplink>(b))
        .map(|r| r.unwrap().body)
        .collect();
    assert!(matches!(frames[0], Uplink::Telemetry(_)));
    assert_eq!(frames[1], Uplink::Ack);
}

#[test]
fn unsubscribe_stops_and_subscribe_is_validated() {
    let mut bench = board();
    bench.request(0, &subscribe(50));
    bench.run_every_ms(1, 100);
    assert_eq!(bench.request(100, &Request::Unsubscribe), Uplink::Ack);
    bench.run_every_ms(101, 400);
    assert_eq!(telemetry(&bench).len(), 2);
    assert_eq!(
        bench.request(400, &subscribe(0)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    let bad_window = Request::Subscribe(Subscription {
        period_ms: 10,
        sensors: SensorWindow { first: 6, count: 3 },
        channels_first: 0,
    });
    assert_eq!(
        bench.request(400, &bad_window),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    let bad_channel = Request::Subscribe(Subscription {
        period_ms: 10,
        sensors: SensorWindow { first: 0, count: 1 },
        channels_first: 8,
    });
    assert_eq!(
        bench.request(400, &bad_channel),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
}

#[test]
fn telemetry_reports_the_gait_phase() {
    let mut bench = board();
    bench.request(
        0,
        &Request::StartGait(meshworm_firmware::gait::PAPER_SHORT_WAVE),
    );
    bench.request(0, &subscribe(500));
    bench.run_every_ms(1, 1600);
    let phases: Vec<_> = telemetry(&bench)
        .iter()
        .map(|(_, t)| t.gait.map(|g| g.slot))
        .collect();
    assert_eq!(phases, vec![Some(1), Some(2), Some(3)]);
}
