#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! Pulse scheduling at exact ticks, drive levels, and every start/run interlock.

mod common;
use common::{Bench, expect_refused, limits_with, refused};
use meshworm_firmware::heat::{HEAT_ONE_MS, HeatLaw, heat_after, ms_until_budget};
use meshworm_firmware::thermal::ThermalModel;
use meshworm_firmware::{ALL_CHANNELS, Config, Millis};
use meshworm_protocol::{
    ChannelSelect, Duty, ErrorCode, LimitKind, Limits, Pulse, Request, SafetyTrip, TripReason,
    Uplink,
};

fn pulse(channel: u8, ms: u16) -> Request {
    Request::Pulse(Pulse {
        channel,
        duration_ms: ms,
        duty: Duty::FULL,
    })
}

fn pulse_at(channel: u8, ms: u16, permille: u16) -> Request {
    Request::Pulse(Pulse {
        channel,
        duration_ms: ms,
        duty: Duty::from_permille(permille).unwrap(),
    })
}

fn board() -> Bench<8> {
    Bench::session(Config::ATMEGA88PA)
}

fn trips(bench: &Bench<8>) -> Vec<SafetyTrip> {
    bench.trips()
}

/// The paper coil's thermal model (what `Config::ATMEGA88PA` is provisioned for).
fn paper_model() -> ThermalModel {
    ThermalModel::new(&Config::PAPER_COIL).unwrap()
}

#[test]
fn pulse_switches_on_and_off_at_exact_ticks() {
    let mut bench = board();
    assert_eq!(bench.request(100, &pulse(2, 200)), Uplink::Ack);
    for t in 101..=400 {
        bench.poll(t);
        assert_eq!(bench.on(2), t < 300, "channel 2 at t={t}");
    }
    assert_eq!(bench.edges(2), vec![(100, true), (300, false)]);
    assert_eq!(bench.fw.counters().pulses, 1);
}

#[test]
fn polling_only_at_deadlines_gives_the_same_edges() {
    let mut every = board();
    let mut lazy = board();
    for bench in [&mut every, &mut lazy] {
        bench.request(7, &pulse(0, 123));
        bench.request(9, &pulse(5, 77));
    }
    every.run_every_ms(10, 1000);
    lazy.run_deadlines(1000);
    assert_eq!(every.changes(), lazy.changes());
    assert_eq!(lazy.edges(0), vec![(7, true), (130, false)]);
    assert_eq!(lazy.edges(5), vec![(9, true), (86, false)]);
}

#[test]
fn next_deadline_is_the_pulse_end() {
    let mut bench = board();
    bench.request(50, &pulse(1, 40));
    assert_eq!(bench.fw.next_deadline().map(|m| m.0), Some(90));
}

#[test]
fn pwm_duty_is_rounded_up_to_the_gate_resolution() {
    let mut bench = Bench::<8>::with_max_duty(Config::ATMEGA88PA, 255);
    bench.request(0, &common::hello());
    bench.request(0, &pulse_at(0, 100, 500));
    bench.request(0, &pulse_at(1, 100, 1));
    bench.request(0, &pulse_at(2, 100, 1000));
    assert_eq!(bench.duty(0), 128); // ceil(0.5 · 255)
    assert_eq!(bench.duty(1), 1); // any non-zero level switches the gate on
    assert_eq!(bench.duty(2), 255);
    // the firmware reports (and accounts heat at) what the gate applies: 128/255 = 502 ‰
    assert_eq!(bench.fw.duty(0), Some(Duty::from_permille(502).unwrap()));
}

#[test]
fn pulse_longer_than_max_on_is_refused() {
    let mut bench = board();
    assert_eq!(
        bench.request(0, &pulse(0, 2001)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxOnTime, 2000, 2000)
    );
    // the refusal names the limit in force, not the cap
    let lower = limits_with(bench.limits(), |l| l.max_on_ms = 150);
    assert_eq!(
        bench.request(0, &Request::SetLimits(lower)),
        Uplink::Limits(lower)
    );
    assert_eq!(
        bench.request(0, &pulse(0, 151)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxOnTime, 150, 150)
    );
    assert!(bench.changes().is_empty());
    assert_eq!(bench.request(0, &pulse(0, 150)), Uplink::Ack);
}

#[test]
fn bad_pulse_arguments_are_refused() {
    let mut bench = board();
    assert_eq!(
        bench.request(0, &pulse(8, 100)),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    assert_eq!(
        bench.request(0, &pulse(0, 0)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    assert_eq!(
        bench.request(0, &pulse_at(0, 10, 0)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    assert!(bench.changes().is_empty());
}

#[test]
fn duty_above_max_duty_is_refused() {
    let mut bench = board();
    let lower = limits_with(bench.limits(), |l| {
        l.max_duty = Duty::from_permille(600).unwrap()
    });
    assert!(matches!(
        bench.request(0, &Request::SetLimits(lower)),
        Uplink::Limits(_)
    ));
    assert_eq!(
        bench.request(1, &pulse_at(0, 10, 601)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxDuty, 600, 600)
    );
    assert!(bench.changes().is_empty());
    assert_eq!(bench.request(2, &pulse_at(0, 10, 600)), Uplink::Ack);
}

#[test]
fn cooldown_is_enforced_to_the_millisecond() {
    let mut bench = board();
    bench.request(0, &pulse(4, 100));
    bench.run_every_ms(1, 100); // off at 100
    // cool-down 100 ms: refused at 199 (1 ms left), accepted at 200
    assert_eq!(
        bench.request(150, &pulse(4, 50)),
        refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 100, 50)
    );
    assert_eq!(
        bench.request(199, &pulse(4, 50)),
        refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 100, 1)
    );
    assert_eq!(bench.request(200, &pulse(4, 50)), Uplink::Ack);
    assert_eq!(bench.edges(4), vec![(0, true), (100, false), (200, true)]);
}

#[test]
fn a_running_channel_is_busy() {
    let mut bench = board();
    bench.request(0, &pulse(4, 100));
    assert_eq!(
        bench.request(10, &pulse(4, 50)),
        Uplink::Nack(ErrorCode::Busy)
    );
}

#[test]
fn channel_budget_caps_simultaneous_channels() {
    let mut bench = board();
    for channel in 0..3 {
        assert_eq!(bench.request(0, &pulse(channel, 200)), Uplink::Ack);
    }
    // no channel free of the 3
    assert_eq!(
        bench.request(1, &pulse(3, 200)),
        refused(ErrorCode::ChannelBudget, LimitKind::MaxChannelsOn, 3, 0)
    );
    assert_eq!(bench.fw.channels_on(), 3);
    bench.run_every_ms(2, 200);
    assert_eq!(bench.request(200, &pulse(3, 200)), Uplink::Ack);
}

#[test]
fn heat_budget_refuses_a_pulse_that_would_pass_it() {
    // cold channel, full duty, τ = 1000 ms, budget 200 ms: 1000·(1 − 0.999ᵏ) ≤ 200 ⇔ k ≤ 223
    // (the thermal model would allow 282 ms here: the host's budget is what refuses)
    let mut bench = board();
    bench.set_heat_budget(0, 200);
    assert_eq!(
        bench.request(0, &pulse(0, 224)),
        refused(ErrorCode::LimitExceeded, LimitKind::HeatBudget, 200, 223)
    );
    assert_eq!(bench.request(0, &pulse(0, 223)), Uplink::Ack);
    bench.run_every_ms(1, 223);
    let heat = bench
        .fw
        .heat_account_ms(0, meshworm_firmware::Millis(223))
        .unwrap();
    assert!((199.0..=200.0).contains(&heat), "heat {heat}");
    // right after: a short pulse is refused until the account has leaked; the refusal says
    // exactly what still fits (the account replayed: 223 ms on, 177 ms off)
    let reply = bench.request(400, &pulse(0, 100));
    let refusal = expect_refused(&reply, ErrorCode::LimitExceeded, LimitKind::HeatBudget);
    let at_400 = heat_after(heat_after(0, 1000, 223, 1000), 0, 177, 1000);
    let fits = ms_until_budget(at_400, 1000, 200 * HEAT_ONE_MS, 100, 1000).unwrap();
    assert_eq!((refusal.limit_value, refusal.allowed), (200, fits));
    assert!((30..50).contains(&fits), "{fits}");
    // (the thermal bound alone would have allowed longer)
    let model = paper_model();
    let wire = model.evolve(model.evolve(model.cold(), 1.0, 223), 0.0, 177);
    assert!(model.allowed_on_ms(wire, 1.0, 1.0, 100).0 > fits);
    // what it says fits does, one more ms does not
    assert_eq!(
        bench.request(400, &pulse(0, u16::try_from(fits + 1).unwrap())),
        reply
    );
    assert_eq!(
        bench.request(400, &pulse(0, u16::try_from(fits).unwrap())),
        Uplink::Ack
    );
    // half duty heats half as fast (PWM of a current-regulated supply): 400 ms at 500 ‰ fits
    // (500·(1 − 0.999⁴⁰⁰) ≈ 165) where 400 ms at full duty did not
    assert_eq!(bench.request(400, &pulse_at(1, 400, 500)), Uplink::Ack);
}

#[test]
fn partial_duty_is_accounted_linearly_not_squared() {
    // The emulator measurement behind the linear law: 2 s at 450 ‰ reached 248 °C when the
    // account took duty². Linear: 450·(1 − 0.999ᵏ) ≤ 200 ⇔ k ≤ 587.
    let mut bench = board();
    bench.set_heat_budget(0, 200);
    let over = refused(ErrorCode::LimitExceeded, LimitKind::HeatBudget, 200, 587);
    assert_eq!(bench.request(0, &pulse_at(0, 2000, 450)), over);
    assert_eq!(bench.request(0, &pulse_at(0, 588, 450)), over);
    assert_eq!(bench.request(0, &pulse_at(0, 587, 450)), Uplink::Ack);
    // a board configured for a current-level drive (heat ∝ duty²) accepts the 2 s pulse:
    // 0.45² ≈ 0.203 per ms, 203·(1 − 0.999²⁰⁰⁰) ≈ 176 ≤ 200
    let mut square = Bench::<8>::session(Config::ATMEGA88PA.with_heat_law(HeatLaw::Square));
    square.set_heat_budget(0, 200);
    assert_eq!(square.request(0, &pulse_at(0, 2000, 450)), Uplink::Ack);
}

#[test]
fn heat_account_leaks_exponentially() {
    let mut bench = board();
    bench.request(0, &pulse(0, 200));
    bench.run_every_ms(1, 200);
    let at = |t| {
        bench
            .fw
            .heat_account_ms(0, meshworm_firmware::Millis(t))
            .unwrap()
    };
    let h0 = at(200);
    let expected_h0 = 1000.0 * (1.0 - 0.999f32.powi(200));
    assert!((h0 - expected_h0).abs() < 0.05, "{h0} vs {expected_h0}");
    let h1 = at(1200);
    assert!((h1 / h0 - 0.999f32.powi(1000)).abs() < 1e-3, "{h1} / {h0}");
}

#[test]
fn lowering_max_on_cuts_a_running_pulse_as_defence_in_depth() {
    let mut bench = board();
    assert_eq!(bench.request(0, &pulse(1, 200)), Uplink::Ack);
    bench.run_every_ms(1, 50);
    let lower = limits_with(bench.limits(), |l| l.max_on_ms = 120);
    assert!(
        matches!(bench.request(50, &Request::SetLimits(lower)), Uplink::Limits(l) if l.max_on_ms == 120)
    );
    bench.run_every_ms(51, 400);
    assert_eq!(bench.edges(1), vec![(0, true), (120, false)]);
    assert_eq!(
        trips(&bench),
        vec![SafetyTrip {
            channel: 1,
            reason: TripReason::MaxOnTime,
            timestamp_ms: 120
        }]
    );
    assert_eq!(bench.fw.counters().trips, 1);
}

#[test]
fn lowering_the_heat_budget_cuts_a_running_pulse_at_the_new_budget() {
    let mut bench = board();
    assert_eq!(bench.request(0, &pulse(1, 200)), Uplink::Ack);
    let lower = limits_with(bench.limits(), |l| l.heat_budget_ms = 100);
    bench.request(10, &Request::SetLimits(lower));
    bench.run_deadlines(400);
    // 1000·(1 − 0.999ᵏ) ≤ 100 ⇔ k ≤ 105
    assert_eq!(bench.edges(1), vec![(0, true), (105, false)]);
    assert_eq!(
        trips(&bench),
        vec![SafetyTrip {
            channel: 1,
            reason: TripReason::HeatBudget,
            timestamp_ms: 105
        }]
    );
}

#[test]
fn set_limits_above_a_cap_is_refused_and_changes_nothing() {
    let mut bench = board();
    let before = bench.limits();
    let too_high = limits_with(before, |l| {
        l.min_cooldown_ms = 50; // a legal lowering …
        l.max_on_ms = 2001; // … with one field past its cap
    });
    // the refusal names the field and its cap (value = allowed = the cap)
    assert_eq!(
        bench.request(0, &Request::SetLimits(too_high)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxOnTime, 2000, 2000)
    );
    assert_eq!(bench.limits(), before);
    let too_many = limits_with(before, |l| l.max_channels_on = 4);
    assert_eq!(
        bench.request(0, &Request::SetLimits(too_many)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxChannelsOn, 3, 3)
    );
    let watchdog = limits_with(before, |l| l.watchdog_ms = 5001);
    assert_eq!(
        bench.request(0, &Request::SetLimits(watchdog)),
        refused(ErrorCode::LimitExceeded, LimitKind::Watchdog, 5000, 5000)
    );
    let bad_duty = limits_with(before, |l| l.max_duty = Duty::from_raw_permille(1001));
    assert_eq!(
        bench.request(0, &Request::SetLimits(bad_duty)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxDuty, 1000, 1000)
    );
    // several fields past their caps: the first one (in `Limits` order) is named
    let both = limits_with(before, |l| {
        l.watchdog_ms = 5001;
        l.max_on_ms = 2001;
    });
    assert_eq!(
        bench.request(0, &Request::SetLimits(both)),
        refused(ErrorCode::LimitExceeded, LimitKind::MaxOnTime, 2000, 2000)
    );
    assert_eq!(bench.limits(), before);
    // a board built with a heat-budget cap refuses a budget past it the same way
    let caps = limits_with(Config::ATMEGA88PA_CAPS, |l| l.heat_budget_ms = 200);
    let boot = limits_with(Config::ATMEGA88PA_LIMITS, |l| l.heat_budget_ms = 200);
    let mut capped = Bench::<8>::session(Config::ATMEGA88PA.with_caps(caps).with_limits(boot));
    let over_budget = limits_with(boot, |l| {
        l.max_on_ms = 100;
        l.heat_budget_ms = 201;
    });
    assert_eq!(
        capped.request(0, &Request::SetLimits(over_budget)),
        refused(ErrorCode::LimitExceeded, LimitKind::HeatBudget, 200, 200)
    );
    assert_eq!(capped.limits(), boot);
}

#[test]
fn set_limits_may_raise_up_to_the_cap_and_replies_with_limits_in_force() {
    let mut bench = board();
    let lowered = limits_with(bench.limits(), |l| l.heat_budget_ms = 100);
    assert_eq!(
        bench.request(0, &Request::SetLimits(lowered)),
        Uplink::Limits(lowered)
    );
    // with 100 ms a 150 ms full-duty pulse does not fit (1000·(1 − 0.999¹⁵⁰) ≈ 139);
    // 1000·(1 − 0.999ᵏ) ≤ 100 ⇔ k ≤ 105 would
    assert_eq!(
        bench.request(1, &pulse(0, 150)),
        refused(ErrorCode::LimitExceeded, LimitKind::HeatBudget, 100, 105)
    );
    let raised = limits_with(bench.limits(), |l| {
        l.heat_budget_ms = Config::ATMEGA88PA_CAPS.heat_budget_ms;
        l.watchdog_ms = 5000;
    });
    assert_eq!(
        bench.request(2, &Request::SetLimits(raised)),
        Uplink::Limits(raised)
    );
    assert_eq!(
        bench.request(3, &Request::GetLimits),
        Uplink::Limits(raised)
    );
    // back at the cap (65535 ms: no host budget) it fits again
    assert_eq!(bench.request(4, &pulse(0, 150)), Uplink::Ack);
}

#[test]
fn lowering_limits_then_raising_them_back() {
    let mut bench = board();
    let defaults = bench.limits();
    let lower = Limits {
        max_channels_on: 1,
        ..defaults
    };
    assert_eq!(
        bench.request(0, &Request::SetLimits(lower)),
        Uplink::Limits(lower)
    );
    bench.request(0, &pulse(0, 100));
    assert_eq!(
        bench.request(0, &pulse(1, 100)),
        refused(ErrorCode::ChannelBudget, LimitKind::MaxChannelsOn, 1, 0)
    );
    // a cap of zero channels admits nothing: not a limit (EmergencyStop stops everything)
    let zero = Limits {
        max_channels_on: 0,
        ..defaults
    };
    assert_eq!(
        bench.request(1, &Request::SetLimits(zero)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
    assert_eq!(
        bench.request(2, &Request::SetLimits(defaults)),
        Uplink::Limits(defaults)
    );
    assert_eq!(bench.request(2, &pulse(1, 100)), Uplink::Ack);
    // cannot lower the cap below what is on now (two channels)
    assert_eq!(
        bench.request(2, &Request::SetLimits(lower)),
        Uplink::Nack(ErrorCode::Busy)
    );
    assert_eq!(
        bench.limits(),
        defaults,
        "a refused SetLimits changes nothing"
    );
    // Hello restores the boot-time limits
    bench.request(3, &Request::SetLimits(lower));
    let Uplink::HelloReply(info) = bench.request(4, &common::hello()) else {
        panic!()
    };
    assert_eq!(info.limits, defaults);
}

#[test]
fn channel_off_one_and_all() {
    let mut bench = board();
    bench.request(0, &pulse(0, 200));
    bench.request(0, &pulse(1, 200));
    assert_eq!(
        bench.request(10, &Request::ChannelOff(ChannelSelect::One(0))),
        Uplink::Ack
    );
    assert!(!bench.on(0) && bench.on(1));
    assert_eq!(
        bench.request(20, &Request::ChannelOff(ChannelSelect::All)),
        Uplink::Ack
    );
    assert!(!bench.on(1));
    assert_eq!(bench.edges(0), vec![(0, true), (10, false)]);
    assert_eq!(bench.edges(1), vec![(0, true), (20, false)]);
    assert_eq!(
        bench.request(21, &Request::ChannelOff(ChannelSelect::One(8))),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    // switching off counts as the end of a pulse: cool-down runs from there (off at 10)
    assert_eq!(
        bench.request(100, &pulse(0, 50)),
        refused(ErrorCode::CoolingDown, LimitKind::MinCooldown, 100, 10)
    );
    assert!(trips(&bench).is_empty());
}

#[test]
fn gate_error_switches_every_channel_off_with_a_hardware_fault_trip() {
    let mut bench = board();
    bench.request(0, &pulse(0, 200));
    bench.hw.borrow_mut().fail_gate = Some(5);
    assert_eq!(
        bench.request(5, &pulse(5, 100)),
        Uplink::Nack(ErrorCode::HardwareFault)
    );
    assert!(!bench.on(0));
    assert_eq!(bench.edges(0), vec![(0, true), (5, false)]);
    assert_eq!(
        trips(&bench),
        vec![SafetyTrip {
            channel: ALL_CHANNELS,
            reason: TripReason::HardwareFault,
            timestamp_ms: 5
        }]
    );
    assert_eq!(bench.fw.channels_on(), 0);
}

#[test]
fn adc_error_switches_every_channel_off() {
    let mut bench = board();
    bench.request(0, &pulse(0, 200));
    bench.hw.borrow_mut().fail_adc = true;
    let window = meshworm_protocol::SensorWindow { first: 0, count: 2 };
    assert_eq!(
        bench.request(7, &Request::ReadSensors(window)),
        Uplink::Nack(ErrorCode::HardwareFault)
    );
    assert!(!bench.on(0));
    assert!(
        trips(&bench)
            .iter()
            .any(|t| t.reason == TripReason::HardwareFault)
    );
}

#[test]
fn read_sensors_returns_a_window() {
    let mut bench = board();
    bench.set_adc(3, 700);
    bench.set_adc(4, 12);
    let window = meshworm_protocol::SensorWindow { first: 3, count: 2 };
    let Uplink::Sensors(sensors) = bench.request(9, &Request::ReadSensors(window)) else {
        panic!()
    };
    assert_eq!(sensors.first, 3);
    assert_eq!(sensors.timestamp_ms, 9);
    assert_eq!(sensors.counts.as_slice(), &[700, 12]);
    let outside = meshworm_protocol::SensorWindow { first: 7, count: 2 };
    assert_eq!(
        bench.request(9, &Request::ReadSensors(outside)),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    let too_many = meshworm_protocol::SensorWindow { first: 0, count: 9 };
    assert_eq!(
        bench.request(9, &Request::ReadSensors(too_many)),
        Uplink::Nack(ErrorCode::InvalidArgument)
    );
}

#[test]
fn a_255_channel_board_addresses_every_channel_and_reports_its_exact_count() {
    // the largest build: channel 255 is reserved for "all" (`ALL_CHANNELS`), so the board has
    // channels 0..=254 and `HelloReply.channels` holds the exact count
    let config = Config::ATMEGA88PA
        .with_adc_channels(255)
        .with_max_channels_on(255);
    let mut bench = Bench::<255>::session(config);
    assert_eq!(bench.request(0, &pulse(254, 100)), Uplink::Ack);
    assert_eq!(bench.request(0, &pulse(0, 100)), Uplink::Ack);
    assert!(bench.on(254) && bench.on(0));
    assert_eq!(
        bench.request(0, &pulse(ALL_CHANNELS, 100)),
        Uplink::Nack(ErrorCode::UnknownChannel),
        "255 is no channel"
    );
    bench.run_deadlines(300);
    assert_eq!(bench.edges(254), vec![(0, true), (100, false)]);
    let Uplink::HelloReply(info) = bench.request(400, &common::hello()) else {
        panic!()
    };
    assert_eq!(info.channels, 255, "exact, never saturated");
}

#[test]
fn heat_is_accounted_at_the_level_the_gate_really_applies() {
    // digital gates (max duty 1): a 25 % request drives the coil fully on, and is accounted so
    let mut digital = Bench::<8>::with_max_duty(Config::ATMEGA88PA, 1);
    digital.request(0, &common::hello());
    assert_eq!(digital.request(0, &pulse_at(0, 100, 250)), Uplink::Ack);
    assert_eq!(digital.duty(0), 1);
    assert_eq!(digital.fw.duty(0), Some(Duty::FULL));
    let heat = digital
        .fw
        .heat_account_ms(0, meshworm_firmware::Millis(100))
        .unwrap();
    assert!((heat - 95.2).abs() < 0.1, "digital gate heat {heat}");
    // so a long "low duty" pulse that fits on a PWM gate is refused on a digital one: by the
    // thermal model, which sees full drive (the on-time a full-drive pulse from cold gets) …
    let model = paper_model();
    let full_drive = model.allowed_on_ms(model.cold(), 1.0, 1.0, 1000).0;
    assert!((330..380).contains(&full_drive), "{full_drive}");
    assert_eq!(
        digital.request(0, &pulse_at(1, 1000, 250)),
        refused(
            ErrorCode::Overheat,
            LimitKind::WireTemperature,
            1500,
            full_drive
        )
    );
    // … and by a 200 ms heat budget, which binds first (223 ms at full drive from cold)
    digital.set_heat_budget(0, 200);
    assert_eq!(
        digital.request(0, &pulse_at(1, 1000, 250)),
        refused(ErrorCode::LimitExceeded, LimitKind::HeatBudget, 200, 223)
    );
    assert!(!digital.on(1));
    // a PWM gate really applies 250 ‰: 250·(1 − e⁻¹) ≈ 158 ≤ 200, and the wire stays cool
    let mut pwm = board();
    pwm.set_heat_budget(0, 200);
    assert_eq!(pwm.request(0, &pulse_at(1, 1000, 250)), Uplink::Ack);
    let pwm_heat = pwm.fw.heat_account_ms(1, Millis(1000)).unwrap();
    assert!((pwm_heat - 158.0).abs() < 0.5, "PWM gate heat {pwm_heat}");
}

#[test]
fn a_board_using_fewer_channels_than_n_refuses_the_rest() {
    let mut bench = Bench::<32>::new(Config::ATMEGA88PA.with_channels(10));
    let Uplink::HelloReply(info) = bench.request(0, &common::hello()) else {
        panic!()
    };
    assert_eq!(info.channels, 10);
    assert_eq!(bench.request(0, &pulse(9, 100)), Uplink::Ack);
    assert_eq!(
        bench.request(0, &pulse(10, 100)),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    let gait = meshworm_firmware::gait::short_wave(
        11,
        1100,
        50,
        Duty::FULL,
        meshworm_protocol::Direction::Forward,
        None,
    );
    assert_eq!(
        bench.request(0, &Request::StartGait(gait)),
        Uplink::Nack(ErrorCode::UnknownChannel)
    );
    assert_eq!(bench.fw.channel_count(), 10);
}
