#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! Edge cases: faults at boot, a host that does not read, a new session mid-activity.

mod common;
use common::{Bench, FakeAdc, FakeGate, Hw, frame, hello};
use meshworm_firmware::{ALL_CHANNELS, Config, Firmware, Millis};
use meshworm_protocol::{
    Boot, Duty, ErrorCode, Limits, Pulse, Request, ResetCause, SafetyTrip, SensorWindow,
    Subscription, TripReason, Uplink,
};
use std::cell::RefCell;
use std::rc::Rc;

fn pulse_at(channel: u8, ms: u16, permille: u16) -> Request {
    Request::Pulse(Pulse {
        channel,
        duration_ms: ms,
        duty: Duty::from_permille(permille).unwrap(),
    })
}

#[test]
fn a_gate_error_at_boot_is_reported_after_booted() {
    let hw = Rc::new(RefCell::new(Hw {
        duty: vec![0; 8],
        max_duty: 1000,
        fail_gate: Some(3),
        ..Hw::default()
    }));
    let gates: [FakeGate; 8] = std::array::from_fn(|index| FakeGate {
        hw: hw.clone(),
        index,
    });
    let mut fw = Firmware::new(
        gates,
        FakeAdc { hw },
        Config::ATMEGA88PA,
        Millis(7),
        ResetCause::BrownOut,
    );
    let mut out = [0u8; 256];
    let n = fw.transmit(&mut out);
    let mut decoder: meshworm_protocol::Decoder<{ meshworm_protocol::UPLINK_FRAME_MAX }> =
        meshworm_protocol::Decoder::new();
    let frames: Vec<_> = out[..n]
        .iter()
        .filter_map(|&b| decoder.push::<Uplink>(b))
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(
        frames[0].body,
        Uplink::Booted(Boot {
            cause: ResetCause::BrownOut
        })
    );
    assert_eq!(
        frames[1].body,
        Uplink::SafetyTrip(SafetyTrip {
            channel: ALL_CHANNELS,
            reason: TripReason::HardwareFault,
            timestamp_ms: 7
        })
    );
    assert_eq!((frames[0].seq, frames[1].seq), (0, 1));
}

#[test]
fn set_limits_may_not_lower_max_duty_below_a_running_pulse() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    bench.request(0, &pulse_at(0, 200, 800));
    let lower = Limits {
        max_duty: Duty::from_permille(500).unwrap(),
        ..bench.limits()
    };
    assert_eq!(
        bench.request(1, &Request::SetLimits(lower)),
        Uplink::Nack(ErrorCode::Busy)
    );
    assert_eq!(bench.limits(), Config::ATMEGA88PA_LIMITS);
    bench.run_every_ms(2, 200);
    assert_eq!(
        bench.request(200, &Request::SetLimits(lower)),
        Uplink::Limits(lower)
    );
}

#[test]
fn a_reply_lost_to_a_full_queue_is_answered_on_retry() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    // the host sends without reading until the reply queue is full
    let counters = frame(500, &Request::GetCounters);
    for seq in 0..20u16 {
        bench.set_now(1);
        bench
            .fw
            .receive(Millis(1), &frame(seq, &Request::GetLimits));
    }
    bench.fw.receive(Millis(1), &counters);
    assert!(bench.fw.tx_pending() <= meshworm_firmware::tx::TX_RING);
    bench.drain(1);
    let got_counters = |b: &Bench<8>| b.uplinks.iter().any(|(_, e)| e.seq == 500);
    assert!(
        !got_counters(&bench),
        "the queue was full: that reply was dropped"
    );
    // the retry is answered (from the duplicate filter: not executed twice)
    bench.receive(2, &counters);
    assert!(got_counters(&bench));
    assert_eq!(bench.fw.counters().duplicates, 1);
}

#[test]
fn hello_mid_session_starts_clean() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    bench.request(0, &pulse_at(2, 200, 1000));
    let sub = Subscription {
        period_ms: 10,
        sensors: SensorWindow { first: 0, count: 1 },
        channels_first: 0,
    };
    bench.request(0, &Request::Subscribe(sub));
    bench.run_every_ms(1, 50);
    assert!(matches!(bench.request(50, &hello()), Uplink::HelloReply(_)));
    assert!(!bench.on(2));
    assert_eq!(bench.edges(2), vec![(0, true), (50, false)]);
    let before = bench.uplinks.len();
    bench.run_every_ms(51, 200);
    assert_eq!(
        bench.uplinks.len(),
        before,
        "telemetry stopped with the old session"
    );
}

#[test]
fn cooldown_and_heat_survive_a_new_session() {
    // a Hello cannot be used to dodge the interlocks: the accounts are per channel, not per session
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    // 220 ms at full duty from cold: 1000·(1 − 0.999²²⁰) ≈ 197.5 ms-equivalent
    bench.request(0, &pulse_at(0, 220, 1000));
    bench.run_every_ms(1, 220);
    bench.request(221, &hello());
    assert_eq!(
        bench.request(222, &pulse_at(0, 10, 1000)),
        Uplink::Nack(ErrorCode::CoolingDown)
    );
    assert_eq!(
        bench.request(500, &pulse_at(0, 200, 1000)),
        Uplink::Nack(ErrorCode::LimitExceeded)
    );
}

#[test]
fn wrapping_clock_keeps_exact_ticks() {
    // a board booted 50 ms before its u32 millisecond clock wraps
    let start = u32::MAX - 50;
    let hw = Rc::new(RefCell::new(Hw {
        duty: vec![0; 8],
        max_duty: 1000,
        adc: vec![0; 8],
        now: start,
        ..Hw::default()
    }));
    let gates: [FakeGate; 8] = std::array::from_fn(|index| FakeGate {
        hw: hw.clone(),
        index,
    });
    let mut fw = Firmware::new(
        gates,
        FakeAdc { hw: hw.clone() },
        Config::ATMEGA88PA,
        Millis(start),
        ResetCause::PowerOn,
    );
    fw.receive(Millis(start), &frame(1, &hello()));
    fw.receive(Millis(start), &frame(2, &pulse_at(1, 100, 1000)));
    let end = Millis(start).wrapping_add(100);
    assert_eq!(end, Millis(49));
    assert_eq!(fw.next_deadline(), Some(end));
    hw.borrow_mut().now = end.0;
    fw.poll(end);
    let changes: Vec<_> = hw
        .borrow()
        .changes
        .iter()
        .map(|c| (c.tick, c.duty))
        .collect();
    assert_eq!(changes, vec![(start, 1000), (49, 0)]);
    // and the cool-down is measured across the wrap
    hw.borrow_mut().now = 148;
    fw.receive(Millis(148), &frame(3, &pulse_at(1, 10, 1000)));
    assert_eq!(
        fw.duty(1),
        Some(Duty::OFF),
        "99 ms after the off edge: still cooling down"
    );
    hw.borrow_mut().now = 149;
    fw.receive(Millis(149), &frame(4, &pulse_at(1, 10, 1000)));
    assert_eq!(
        hw.borrow().changes.last().map(|c| (c.tick, c.duty)),
        Some((149, 1000))
    );
}

/// After a brown-out the coils may still be hot and the heat accounts are lost: the firmware
/// starts every account at the budget, so drive comes back only as the account leaks.
#[test]
fn a_warm_reset_starts_every_heat_account_at_the_budget() {
    for (cause, refused_at_boot) in [
        (ResetCause::PowerOn, false),
        (ResetCause::BrownOut, true),
        (ResetCause::Watchdog, true),
        (ResetCause::External, true),
    ] {
        let mut bench = Bench::<8>::board();
        let gates: [FakeGate; 8] = std::array::from_fn(|index| FakeGate {
            hw: bench.hw.clone(),
            index,
        });
        let adc = FakeAdc {
            hw: bench.hw.clone(),
        };
        bench.fw = Firmware::new(gates, adc, Config::ATMEGA88PA, Millis(0), cause);
        assert!(matches!(bench.request(0, &hello()), Uplink::HelloReply(_)));
        let budget = f32::from(Config::ATMEGA88PA.limits.heat_budget_ms);
        let account = bench.fw.heat_account_ms(0, Millis(0)).unwrap();
        assert_eq!(
            account,
            if refused_at_boot { budget } else { 0.0 },
            "{cause:?}"
        );
        // past the cool-down (which also starts at a warm boot), the heat account still refuses
        let reply = bench.request(150, &pulse_at(0, 200, 1000));
        if refused_at_boot {
            assert_eq!(reply, Uplink::Nack(ErrorCode::LimitExceeded), "{cause:?}");
            assert!(!bench.on(0));
            // 2.5 s later the account has leaked to 200·e^(−2.5) ≈ 16 ms: a 200 ms pulse fits.
            assert_eq!(
                bench.request(2500, &pulse_at(0, 200, 1000)),
                Uplink::Ack,
                "{cause:?}"
            );
            assert!(bench.on(0));
        } else {
            assert_eq!(reply, Uplink::Ack);
        }
    }
}
