#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! Edge cases: faults at boot, a host that does not read, a new session mid-activity.

mod common;
use common::{Bench, FakeAdc, FakeGate, Hw, frame, hello, limits_with, refused};
use meshworm_firmware::heat::{HEAT_ONE_MS, heat_after, ms_until_budget};
use meshworm_firmware::thermal::ThermalModel;
use meshworm_firmware::{ALL_CHANNELS, Config, Firmware, Millis};
use meshworm_protocol::{
    Boot, Duty, ErrorCode, LimitKind, Limits, Pulse, Request, ResetCause, SafetyTrip, SensorWindow,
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
    // a Hello cannot be used to dodge the interlocks: the cool-down, the thermal bounds and
    // the heat account are per channel, not per session
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    bench.set_heat_budget(0, 200);
    // 220 ms at full duty from cold: 1000·(1 − 0.999²²⁰) ≈ 197.5 ms-equivalent
    assert_eq!(bench.request(0, &pulse_at(0, 220, 1000)), Uplink::Ack);
    bench.run_every_ms(1, 220);
    let bounds = bench.fw.thermal_bounds_c(0, Millis(221)).unwrap();
    assert!(bounds.0 > 90.0, "wire bound {bounds:?}");
    assert!(matches!(
        bench.request(221, &hello()),
        Uplink::HelloReply(_)
    ));
    assert_eq!(bench.fw.thermal_bounds_c(0, Millis(221)), Some(bounds));
    // the cool-down still runs from the off edge at 220
    assert_eq!(
        bench.request(222, &pulse_at(0, 10, 1000)),
        refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 100, 98)
    );
    // the Hello put the boot limits back (no host budget), but the wire's bound still holds
    // the 220 ms pulse: a 200 ms pulse at 500 is refused with what the model allows
    let model = ThermalModel::new(&Config::PAPER_COIL).unwrap();
    let wire = model.evolve(model.evolve(model.cold(), 1.0, 220), 0.0, 280);
    let thermal_fits = model.allowed_on_ms(wire, 1.0, 1.0, 200).0;
    assert!((140..195).contains(&thermal_fits), "{thermal_fits}");
    assert_eq!(
        bench.request(500, &pulse_at(0, 200, 1000)),
        refused(
            ErrorCode::Overheat,
            LimitKind::WireTemperature,
            1500,
            thermal_fits
        )
    );
    // a host that lowers its budget again finds the account where the pulse left it
    bench.set_heat_budget(500, 200);
    let account = heat_after(heat_after(0, 1000, 220, 1000), 0, 280, 1000);
    let heat_fits = ms_until_budget(account, 1000, 200 * HEAT_ONE_MS, 200, 1000).unwrap();
    assert!(heat_fits < thermal_fits, "{heat_fits} vs {thermal_fits}");
    assert_eq!(
        bench.request(500, &pulse_at(0, 200, 1000)),
        refused(
            ErrorCode::LimitExceeded,
            LimitKind::HeatBudget,
            200,
            heat_fits
        )
    );
    assert!(!bench.on(0));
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
/// starts every account at the budget in force at boot — or at the account's own ceiling, its
/// time constant (the steady state at full drive), when the budget is above it — so drive
/// comes back only as the account leaks. (The thermal bounds start at their limits:
/// `tests/thermal.rs`.)
#[test]
fn a_warm_reset_starts_every_heat_account_at_the_budget() {
    // a board built with a 200 ms boot budget, so the account is what binds last
    let boot = limits_with(Config::ATMEGA88PA_LIMITS, |l| l.heat_budget_ms = 200);
    let budgeted = Config::ATMEGA88PA.with_limits(boot);
    let budget = 200 * HEAT_ONE_MS;
    let model = ThermalModel::new(&Config::PAPER_COIL).unwrap();
    // the ms a 200 ms full-drive pulse gets t ms after a warm reset, by each model
    let heat_fits = |t: u32| {
        ms_until_budget(heat_after(budget, 0, t, 1000), 1000, budget, 200, 1000).unwrap_or(0)
    };
    let thermal_fits = |t: u32| {
        let s = model.evolve(model.at_limits(), 0.0, t);
        model.allowed_on_ms(s, 1.0, 1.0, 200).0
    };
    let heat_from = (0..10_000).find(|&t| heat_fits(t) >= 200).unwrap();
    let thermal_from = (0..10_000).find(|&t| thermal_fits(t) >= 200).unwrap();
    // 200·e^(−t/τ)·e^(−0.2) + 181.3 ≤ 200 ⇔ t ≥ ≈ 2.17 s; the thermal bound relaxes sooner
    assert!((2100..2250).contains(&heat_from), "{heat_from}");
    assert!(thermal_from < heat_from, "{thermal_from} vs {heat_from}");
    for (cause, warm) in [
        (ResetCause::PowerOn, false),
        (ResetCause::BrownOut, true),
        (ResetCause::Watchdog, true),
        (ResetCause::External, true),
    ] {
        // the account starts at the boot budget or at its ceiling τ, whichever is lower (the
        // default budget, 65535 ms, is above the 1000 ms ceiling)
        for config in [Config::ATMEGA88PA, budgeted] {
            let mut bench = Bench::<8>::booted(config, 1000, cause);
            assert!(matches!(bench.request(0, &hello()), Uplink::HelloReply(_)));
            let account = bench.fw.heat_account_ms(0, Millis(0)).unwrap();
            let start = f32::from(
                config
                    .limits
                    .heat_budget_ms
                    .min(config.heat_time_constant_ms),
            );
            assert_eq!(account, if warm { start } else { 0.0 }, "{cause:?}");
        }
        let mut bench = Bench::<8>::booted(budgeted, 1000, cause);
        assert!(matches!(bench.request(0, &hello()), Uplink::HelloReply(_)));
        if warm {
            // the cool-down also starts at a warm boot …
            assert_eq!(
                bench.request(50, &pulse_at(0, 200, 1000)),
                refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 100, 50),
                "{cause:?}"
            );
            // … and once the thermal bound admits the pulse, the account still refuses it,
            // saying what it would take, until the very ms it has leaked enough
            let t = heat_from - 1;
            assert_eq!(thermal_fits(t), 200);
            assert_eq!(
                bench.request(t, &pulse_at(0, 200, 1000)),
                refused(
                    ErrorCode::LimitExceeded,
                    LimitKind::HeatBudget,
                    200,
                    heat_fits(t)
                ),
                "{cause:?}"
            );
            assert!(!bench.on(0));
            assert_eq!(
                bench.request(heat_from, &pulse_at(0, 200, 1000)),
                Uplink::Ack,
                "{cause:?}"
            );
            assert!(bench.on(0));
        } else {
            assert_eq!(bench.request(150, &pulse_at(0, 200, 1000)), Uplink::Ack);
        }
    }
}

/// A channel never on since a power-on has no cool-down pending, whatever the cool-down; after
/// any other reset its cool-down runs from the reset.
#[test]
fn a_power_on_channel_has_no_cooldown_pending() {
    for cause in [ResetCause::PowerOn, ResetCause::BrownOut] {
        let mut bench = Bench::<8>::booted(Config::ATMEGA88PA, 1000, cause);
        assert!(matches!(bench.request(0, &hello()), Uplink::HelloReply(_)));
        let longest = limits_with(bench.limits(), |l| l.min_cooldown_ms = u16::MAX);
        assert_eq!(
            bench.request(0, &Request::SetLimits(longest)),
            Uplink::Limits(longest)
        );
        let reply = bench.request(1, &pulse_at(0, 100, 1000));
        if cause == ResetCause::PowerOn {
            assert_eq!(reply, Uplink::Ack);
            bench.run_every_ms(2, 101);
            assert_eq!(bench.edges(0), vec![(1, true), (101, false)]);
            // after its first pulse it cools down like any other
            assert_eq!(
                bench.request(102, &pulse_at(0, 100, 1000)),
                refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 65535, 65534)
            );
        } else {
            assert_eq!(
                reply,
                refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 65535, 65534)
            );
            assert!(bench.changes().is_empty());
        }
    }
}
