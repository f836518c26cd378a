#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! The gait sequencer: Fig. 9's general gait and Fig. 13's short- and long-wave patterns,
//! checked on the gate pins at exact ticks.

mod common;
use common::Bench;
use meshworm_firmware::Config;
use meshworm_firmware::gait::{
    PAPER_LONG_WAVE, PAPER_SHORT_WAVE, contracts, long_wave, short_wave,
};
use meshworm_protocol::{
    Direction, Duty, ErrorCode, Gait, GaitDone, GaitPhase, Pulse, Request, SafetyTrip, TripReason,
    Uplink,
};

/// The 8-channel board with the longest watchdog, so a test may run gaits for 5 s unattended.
fn board() -> Bench<8> {
    let mut limits = Config::ATMEGA88PA_LIMITS;
    limits.watchdog_ms = 5000;
    Bench::session(Config::ATMEGA88PA.with_limits(limits))
}

/// Which channels switched on at each slot start, as a slot × segment 0/1 matrix, and checks
/// every one switched off exactly `pulse_ms` later.
fn activation_matrix(bench: &Bench<8>, gait: &Gait, start: u32, cycle: u32) -> Vec<Vec<u8>> {
    let segments = u32::from(gait.segments);
    let period = u32::from(gait.period_ms);
    (0..segments)
        .map(|slot| {
            let slot_start = start + cycle * period + slot * period / segments;
            (0..usize::from(gait.segments))
                .map(|segment| {
                    let edges = bench.edges(segment);
                    let on = edges.contains(&(slot_start, true));
                    if on {
                        assert!(
                            edges.contains(&(slot_start + u32::from(gait.pulse_ms), false)),
                            "segment {segment} slot {slot}: no off edge {} ms later ({edges:?})",
                            gait.pulse_ms
                        );
                    }
                    u8::from(on)
                })
                .collect()
        })
        .collect()
}

#[rustfmt::skip]
const FIG13_SHORT: [[u8; 5]; 5] = [
    [1, 0, 0, 0, 0],
    [0, 1, 0, 0, 0],
    [0, 0, 1, 0, 0],
    [0, 0, 0, 1, 0],
    [0, 0, 0, 0, 1],
];

#[rustfmt::skip]
const FIG13_LONG: [[u8; 5]; 5] = [
    [1, 1, 0, 0, 0],
    [0, 1, 1, 0, 0],
    [0, 0, 1, 1, 0],
    [0, 0, 0, 1, 1],
    [1, 0, 0, 0, 1],
];

fn to_vec(m: &[[u8; 5]; 5]) -> Vec<Vec<u8>> {
    m.iter().map(|r| r.to_vec()).collect()
}

#[test]
fn fig13_short_wave_activation_pattern_on_the_pins() {
    let mut bench = board();
    assert_eq!(
        bench.request(1000, &Request::StartGait(PAPER_SHORT_WAVE)),
        Uplink::Ack
    );
    // keep the link alive while it runs
    for t in (1001..=8500).step_by(1) {
        if t % 500 == 0 {
            bench.request(t, &Request::Heartbeat);
        } else {
            bench.poll(t);
        }
    }
    for cycle in 0..3 {
        assert_eq!(
            activation_matrix(&bench, &PAPER_SHORT_WAVE, 1000, cycle),
            to_vec(&FIG13_SHORT),
            "cycle {cycle}"
        );
    }
    // nothing else ever switched: 5 segments × 3 cycles × (on + off), channels 5‥7 untouched
    assert_eq!(bench.changes().iter().filter(|c| c.tick < 8500).count(), 30);
    assert!(bench.changes().iter().all(|c| c.channel < 5));
    // and one channel at a time
    assert!(
        bench
            .events()
            .iter()
            .all(|e| !matches!(e, Uplink::SafetyTrip(_)))
    );
}

#[test]
fn fig13_long_wave_activation_pattern_on_the_pins() {
    let mut bench = board();
    assert_eq!(
        bench.request(0, &Request::StartGait(PAPER_LONG_WAVE)),
        Uplink::Ack
    );
    for t in 1..=5000 {
        if t % 500 == 250 {
            bench.request(t, &Request::Heartbeat);
        } else {
            bench.poll(t);
        }
    }
    for cycle in 0..2 {
        assert_eq!(
            activation_matrix(&bench, &PAPER_LONG_WAVE, 0, cycle),
            to_vec(&FIG13_LONG),
            "cycle {cycle}"
        );
    }
    assert!(
        bench
            .events()
            .iter()
            .all(|e| !matches!(e, Uplink::SafetyTrip(_))),
        "{:?}",
        bench.events()
    );
}

#[test]
fn pure_schedule_matches_fig13() {
    for slot in 0..5u8 {
        for segment in 0..5u8 {
            assert_eq!(
                u8::from(contracts(&PAPER_SHORT_WAVE, slot, segment)),
                FIG13_SHORT[usize::from(slot)][usize::from(segment)]
            );
            assert_eq!(
                u8::from(contracts(&PAPER_LONG_WAVE, slot, segment)),
                FIG13_LONG[usize::from(slot)][usize::from(segment)]
            );
        }
    }
}

#[test]
fn backward_wave_travels_from_the_last_segment() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Backward, Some(1));
    bench.request(0, &Request::StartGait(gait));
    bench.run_deadlines(1000);
    let first_on: Vec<u32> = (0..5).map(|s| bench.edges(s)[0].0).collect();
    assert_eq!(first_on, vec![800, 600, 400, 200, 0]);
}

#[test]
fn general_gait_with_two_waves() {
    let mut bench = board();
    // 6 segments, N_w = 2, l_w = 1: slot k contracts k and k + 3
    let gait = Gait {
        waves: 2,
        wave_length: 1,
        segments: 6,
        period_ms: 1200,
        pulse_ms: 50,
        duty: Duty::FULL,
        direction: Direction::Forward,
        cycles: Some(1),
    };
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    bench.run_deadlines(1200);
    for segment in 0..6usize {
        let slot = u32::try_from(segment % 3).unwrap();
        let edges = bench.edges(segment);
        assert_eq!(edges[0], (slot * 200, true), "segment {segment}");
        assert_eq!(edges[1], (slot * 200 + 50, false));
        assert_eq!(edges[2], ((slot + 3) * 200, true));
    }
}

#[test]
fn slot_starts_never_drift_with_uneven_slot_lengths() {
    let mut bench = board();
    // 1000 / 3 is not whole: slots at 0, 333, 666 of every cycle
    let gait = short_wave(3, 1000, 10, Duty::FULL, Direction::Forward, Some(3));
    bench.request(0, &Request::StartGait(gait));
    bench.run_deadlines(3000);
    let starts: Vec<u32> = (0..3)
        .flat_map(|s| bench.edges(s))
        .filter(|e| e.1)
        .map(|e| e.0)
        .collect();
    let mut sorted = starts.clone();
    sorted.sort_unstable();
    assert_eq!(
        sorted,
        vec![0, 333, 666, 1000, 1333, 1666, 2000, 2333, 2666]
    );
}

#[test]
fn finite_gait_reports_done_after_its_last_cycle() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Forward, Some(2));
    bench.request(0, &Request::StartGait(gait));
    bench.run_every_ms(1, 1999);
    assert_eq!(bench.fw.gait_phase(), Some(GaitPhase { cycle: 1, slot: 4 }));
    assert!(
        !bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 2 }))
    );
    bench.poll(2000);
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 2 }))
    );
    assert_eq!(bench.fw.gait_phase(), None);
    assert_eq!(bench.changes().len(), 20);
}

#[test]
fn stop_gait_switches_its_channels_off_now() {
    let mut bench = board();
    bench.request(0, &Request::StartGait(PAPER_LONG_WAVE));
    bench.run_every_ms(1, 550);
    assert!(bench.on(1) && bench.on(2));
    assert_eq!(bench.request(550, &Request::StopGait), Uplink::Ack);
    assert!(!bench.on(1) && !bench.on(2));
    bench.run_deadlines(3000);
    assert_eq!(bench.edges(2), vec![(500, true), (550, false)]);
    assert_eq!(bench.fw.gait_phase(), None);
}

#[test]
fn gait_requests_are_validated() {
    let mut bench = board();
    let ok = PAPER_SHORT_WAVE;
    let start = |g: Gait| Request::StartGait(g);
    let mut b = ok;
    b.waves = 0;
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    b = ok;
    b.period_ms = 4;
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    b = ok;
    b.cycles = Some(0);
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    b = ok;
    b.segments = 9;
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    b = ok;
    b.pulse_ms = 2001;
    b.period_ms = 20_000;
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::LimitExceeded)
    );
    // 2 waves × 2 segments = 4 on at once > 3
    b = Gait {
        waves: 2,
        wave_length: 2,
        segments: 8,
        ..ok
    };
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::ChannelBudget)
    );
    // long wave pulses a segment in consecutive 500 ms slots: 450 + 100 ms cool-down > 500
    b = long_wave(5, 2500, 450, Duty::FULL, Direction::Forward, None);
    assert_eq!(
        bench.request(0, &start(b)),
        Uplink::Nack(ErrorCode::CoolingDown)
    );
    assert!(bench.changes().is_empty());
    assert_eq!(bench.request(0, &start(ok)), Uplink::Ack);
    assert_eq!(bench.request(0, &start(ok)), Uplink::Nack(ErrorCode::Busy));
}

#[test]
fn manual_pulses_on_gait_channels_are_busy_others_allowed() {
    let mut bench = board();
    bench.request(0, &Request::StartGait(PAPER_SHORT_WAVE));
    let pulse = |c| {
        Request::Pulse(Pulse {
            channel: c,
            duration_ms: 100,
            duty: Duty::FULL,
        })
    };
    assert_eq!(bench.request(100, &pulse(3)), Uplink::Nack(ErrorCode::Busy));
    assert_eq!(bench.request(100, &pulse(6)), Uplink::Ack);
}

#[test]
fn gait_pulse_over_the_heat_budget_is_skipped_and_reported_gait_goes_on() {
    let mut bench = board();
    // one segment, a 400 ms pulse every 500 ms: the first fits (330 ms-equivalent), the next
    // ones would pass 350 until the account has leaked enough
    let gait = short_wave(1, 500, 400, Duty::FULL, Direction::Forward, Some(8));
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    for t in 1..=4000 {
        if t % 400 == 0 {
            bench.request(t, &Request::Heartbeat);
        } else {
            bench.poll(t);
        }
    }
    let on_ticks: Vec<u32> = bench.edges(0).iter().filter(|e| e.1).map(|e| e.0).collect();
    assert_eq!(on_ticks, vec![0, 3000]);
    let heat_trips: Vec<u32> = bench
        .events()
        .iter()
        .filter_map(|e| match e {
            Uplink::SafetyTrip(SafetyTrip {
                channel: 0,
                reason: TripReason::HeatBudget,
                timestamp_ms,
            }) => Some(*timestamp_ms),
            _ => None,
        })
        .collect();
    assert_eq!(heat_trips, vec![500, 1000, 1500, 2000, 2500, 3500]);
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 8 }))
    );
}

#[test]
fn a_very_late_poll_skips_missed_cycles_and_keeps_the_schedule() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Forward, None);
    bench.request(0, &Request::StartGait(gait));
    bench.poll(4210); // cycles 0‥3 missed entirely, cycle 4 slot 1 (4200) due
    assert_eq!(bench.fw.gait_phase(), Some(GaitPhase { cycle: 4, slot: 1 }));
    assert!(bench.on(1));
    bench.run_deadlines(4999);
    // slot 1 started late, at the poll; slot 0 (4000) was skipped as its successor was due
    assert_eq!(bench.edges(1), vec![(4210, true), (4310, false)]);
    // (slot 0 of cycle 0 started with the request; its end, due at 100, lands on this poll)
    assert_eq!(bench.edges(0), vec![(0, true), (4210, false)]);
    // back on schedule: slot 4 of cycle 4 at 4800
    assert_eq!(bench.edges(4), vec![(4800, true), (4900, false)]);
}

#[test]
fn a_late_poll_on_a_finite_gait_finishes_it_with_its_cycle_count() {
    let mut bench = board();
    let gait = short_wave(5, 1000, 100, Duty::FULL, Direction::Forward, Some(3));
    bench.request(0, &Request::StartGait(gait));
    bench.poll(4500);
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 3 }))
    );
    assert_eq!(bench.fw.gait_phase(), None);
    assert_eq!(bench.fw.channels_on(), 0);
}
