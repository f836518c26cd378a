#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! Property test: random sequences of requests — valid, invalid, corrupt and raw bytes, at
//! random times — never break an interlock, as seen on the gate pins, and never panic.
//!
//! Checked independently of the firmware's own bookkeeping, from the recorded gate changes:
//! * no pulse lasts longer than the `max_on_ms` in force when it started;
//! * no channel restarts before `min_cooldown_ms` (in force at the restart) after its last off;
//! * never more channels on than the `max_channels_on` in force;
//! * the heat account, recomputed from the pin history (linear in the duty the gate applies:
//!   PWM of a current-regulated supply, see `meshworm_firmware::heat`), never passes the cap,
//!   and ends every pulse at or below the budget in force when the pulse started.

mod common;
use common::{Bench, frame, hello};
use meshworm_firmware::Config;
use meshworm_protocol::{
    ChannelSelect, ClosedLoopPulse, Direction, Duty, Gait, Limits, Pulse, Request, SensorWindow,
    Subscription,
};
use proptest::prelude::*;

const CASES: u32 = 1000;

fn duty() -> impl Strategy<Value = Duty> {
    prop_oneof![Just(1000u16), 0u16..=1000].prop_map(|p| Duty::from_permille(p).unwrap())
}

fn window() -> impl Strategy<Value = SensorWindow> {
    (0u8..10, 0u8..10).prop_map(|(first, count)| SensorWindow { first, count })
}

fn limits() -> impl Strategy<Value = Limits> {
    (
        0u16..2200,
        0u16..450,
        0u16..300,
        0u8..5,
        1u16..5200,
        0u16..=1000,
    )
        .prop_map(|(on, heat, cool, ch, wd, d)| Limits {
            max_on_ms: on,
            heat_budget_ms: heat,
            min_cooldown_ms: cool,
            max_channels_on: ch,
            watchdog_ms: wd,
            max_duty: Duty::from_permille(d).unwrap(),
        })
}

fn gait() -> impl Strategy<Value = Gait> {
    (
        0u8..3,
        0u8..3,
        0u8..9,
        0u16..3000,
        0u16..700,
        duty(),
        any::<bool>(),
        prop::option::of(0u16..4),
    )
        .prop_map(
            |(waves, wave_length, segments, period_ms, pulse_ms, duty, fwd, cycles)| Gait {
                waves,
                wave_length,
                segments,
                period_ms,
                pulse_ms,
                duty,
                direction: if fwd {
                    Direction::Forward
                } else {
                    Direction::Backward
                },
                cycles,
            },
        )
}

/// Gaits that mostly pass validation, so their slots run.
fn plausible_gait() -> impl Strategy<Value = Gait> {
    (
        1u8..=2,
        1u8..=2,
        1u8..=8,
        100u16..3000,
        5u16..400,
        duty(),
        any::<bool>(),
        prop::option::of(1u16..4),
    )
        .prop_map(
            |(waves, wave_length, segments, period_ms, pulse_ms, duty, fwd, cycles)| Gait {
                waves,
                wave_length,
                segments,
                period_ms,
                pulse_ms,
                duty,
                direction: if fwd {
                    Direction::Forward
                } else {
                    Direction::Backward
                },
                cycles,
            },
        )
}

fn request() -> impl Strategy<Value = Request> {
    prop_oneof![
        8 => (prop_oneof![4 => 0u8..8, 1 => 0u8..10], prop_oneof![4 => 1u16..450, 1 => 0u16..2100], duty())
            .prop_map(|(channel, duration_ms, duty)| Request::Pulse(Pulse { channel, duration_ms, duty })),
        1 => Just(hello()),
        2 => Just(Request::Heartbeat),
        1 => prop_oneof![Just(ChannelSelect::All), (0u8..10).prop_map(ChannelSelect::One)].prop_map(Request::ChannelOff),
        1 => gait().prop_map(Request::StartGait),
        2 => plausible_gait().prop_map(Request::StartGait),
        1 => Just(Request::StopGait),
        1 => window().prop_map(Request::ReadSensors),
        1 => (0u16..300, window(), 0u8..10).prop_map(|(period_ms, sensors, channels_first)| {
            Request::Subscribe(Subscription { period_ms, sensors, channels_first })
        }),
        1 => Just(Request::Unsubscribe),
        2 => (0u8..10, 0u16..200, 0u16..2100, duty()).prop_map(|(channel, target_counts, max_on_ms, duty)| {
            Request::ClosedLoopPulse(ClosedLoopPulse { channel, target_counts, max_on_ms, duty })
        }),
        1 => Just(Request::GetLimits),
        2 => limits().prop_map(Request::SetLimits),
        1 => Just(Request::EmergencyStop),
        1 => Just(Request::GetCounters),
    ]
}

#[derive(Debug, Clone)]
enum Input {
    Frame {
        seq: u16,
        request: Request,
    },
    Corrupt {
        seq: u16,
        request: Request,
        at: usize,
        xor: u8,
    },
    Raw(Vec<u8>),
    Nothing,
    AdcFault(bool),
}

#[derive(Debug, Clone)]
struct Op {
    dt: u32,
    adc: u16,
    input: Input,
}

fn op() -> impl Strategy<Value = Op> {
    let input = prop_oneof![
        10 => (0u16..16, request()).prop_map(|(seq, request)| Input::Frame { seq, request }),
        2 => (0u16..16, request(), any::<usize>(), 1u8..=255)
            .prop_map(|(seq, request, at, xor)| Input::Corrupt { seq, request, at, xor }),
        1 => prop::collection::vec(any::<u8>(), 0..40).prop_map(Input::Raw),
        2 => Just(Input::Nothing),
        1 => any::<bool>().prop_map(Input::AdcFault),
    ];
    (
        prop_oneof![2 => 0u32..5, 4 => 0u32..300, 1 => 0u32..1500],
        0u16..1024,
        input,
    )
        .prop_map(|(dt, adc, input)| Op { dt, adc, input })
}

/// Limits in force from each tick on.
struct LimitLog(Vec<(u32, Limits)>);

impl LimitLog {
    /// The loosest of the limits in force at any moment of tick `t` (several requests may
    /// change them within one tick, around the switching done in that tick).
    fn at(&self, t: u32) -> Limits {
        let before = self
            .0
            .iter()
            .rev()
            .find(|(from, _)| *from < t)
            .map(|(_, l)| *l);
        let during = self
            .0
            .iter()
            .filter(|(from, _)| *from == t)
            .map(|(_, l)| *l);
        before
            .into_iter()
            .chain(during)
            .reduce(|a, b| Limits {
                max_on_ms: a.max_on_ms.max(b.max_on_ms),
                heat_budget_ms: a.heat_budget_ms.max(b.heat_budget_ms),
                min_cooldown_ms: a.min_cooldown_ms.min(b.min_cooldown_ms),
                max_channels_on: a.max_channels_on.max(b.max_channels_on),
                watchdog_ms: a.watchdog_ms.max(b.watchdog_ms),
                max_duty: a.max_duty.max(b.max_duty),
            })
            .unwrap()
    }
}

fn check(bench: &Bench<8>, log: &LimitLog, end: u32, config: &Config) -> Result<(), TestCaseError> {
    let changes = bench.changes();
    let caps = config.caps;
    let tau = f64::from(config.heat_time_constant_ms);
    let a = 1.0 - 1.0 / tau;
    let max_gate_duty = f64::from(bench.hw.borrow().max_duty);
    assert_eq!(config.heat_law, meshworm_firmware::heat::HeatLaw::Linear);
    let mut on_count_at: std::collections::BTreeMap<u32, i32> = std::collections::BTreeMap::new();
    for channel in 0..8 {
        let edges: Vec<_> = changes.iter().filter(|c| c.channel == channel).collect();
        // on intervals
        let mut last_off: Option<u32> = None;
        let mut on_since: Option<(u32, u16)> = None;
        for change in &edges {
            match (on_since, change.duty) {
                (None, d) if d > 0 => {
                    let limits = log.at(change.tick);
                    if let Some(off) = last_off {
                        prop_assert!(
                            change.tick - off >= u32::from(limits.min_cooldown_ms),
                            "channel {channel}: restarted {} ms after its last off at {off}, cool-down {}",
                            change.tick - off,
                            limits.min_cooldown_ms
                        );
                    }
                    on_since = Some((change.tick, d));
                    *on_count_at.entry(change.tick).or_default() += 1;
                }
                (Some((start, _)), 0) => {
                    let limits = log.at(start);
                    prop_assert!(
                        change.tick - start <= u32::from(limits.max_on_ms),
                        "channel {channel}: on {} ms from {start}, max_on {}",
                        change.tick - start,
                        limits.max_on_ms
                    );
                    last_off = Some(change.tick);
                    on_since = None;
                    *on_count_at.entry(change.tick).or_default() -= 1;
                }
                (state, d) => prop_assert!(
                    false,
                    "channel {channel}: unexpected change to {d} in {state:?}"
                ),
            }
        }
        if let Some((start, _)) = on_since {
            prop_assert!(
                end - start <= u32::from(log.at(start).max_on_ms),
                "channel {channel} still on since {start}"
            );
        }
        // heat account, per ms, from the pin history
        let mut heat = 0.0f64;
        let mut duty = 0.0f64;
        let mut next = edges.iter().peekable();
        let mut pulse_start_budget = f64::from(caps.heat_budget_ms);
        for t in 0..=end {
            while let Some(change) = next.peek() {
                if change.tick != t {
                    break;
                }
                let new_duty = f64::from(change.duty) / max_gate_duty;
                if duty > 0.0 && new_duty == 0.0 {
                    prop_assert!(
                        heat <= pulse_start_budget + 0.05,
                        "channel {channel}: pulse ended at {t} with heat {heat:.2} > budget {pulse_start_budget}"
                    );
                }
                if duty == 0.0 && new_duty > 0.0 {
                    pulse_start_budget = f64::from(log.at(t).heat_budget_ms);
                }
                duty = new_duty;
                next.next();
            }
            // mean coil power ∝ duty (not duty²): the gate switches a regulated current
            heat = a * heat + duty;
            prop_assert!(
                heat <= f64::from(caps.heat_budget_ms) + 0.05,
                "channel {channel}: heat {heat:.2} at {t}"
            );
        }
    }
    // simultaneous channels
    let mut on = 0;
    for (tick, delta) in on_count_at {
        on += delta;
        let cap = log.at(tick).max_channels_on;
        prop_assert!(
            on <= i32::from(cap),
            "{on} channels on at {tick}, cap {cap}"
        );
    }
    Ok(())
}

fn run(ops: &[Op], every_ms: bool) -> Result<(), TestCaseError> {
    let config = Config::ATMEGA88PA;
    let mut bench = Bench::<8>::new(config);
    let mut log = LimitLog(vec![(0, bench.limits())]);
    let mut t = 0u32;
    for op in ops {
        let target = t + op.dt;
        if every_ms {
            bench.run_every_ms(t + 1, target);
        } else {
            while let Some(deadline) = bench.fw.next_deadline() {
                if deadline.0 > target || deadline.0 <= t {
                    break;
                }
                bench.poll(deadline.0);
            }
        }
        t = target;
        for channel in 0..8 {
            bench.set_adc(
                channel,
                op.adc.wrapping_add(u16::try_from(channel * 37).unwrap()) % 1024,
            );
        }
        match &op.input {
            Input::Frame { seq, request } => bench.receive(t, &frame(*seq, request)),
            Input::Corrupt {
                seq,
                request,
                at,
                xor,
            } => {
                let mut bytes = frame(*seq, request);
                let len = bytes.len();
                bytes[at % len] ^= xor;
                bench.receive(t, &bytes);
            }
            Input::Raw(bytes) => bench.receive(t, bytes),
            Input::Nothing => bench.poll(t),
            Input::AdcFault(on) => {
                bench.hw.borrow_mut().fail_adc = *on;
                bench.poll(t);
            }
        }
        if log.0.last().unwrap().1 != bench.limits() {
            log.0.push((t, bench.limits()));
        }
        prop_assert!(bench.fw.channels_on() <= usize::from(bench.limits().max_channels_on));
    }
    // let everything finish
    bench.hw.borrow_mut().fail_adc = false;
    if every_ms {
        bench.run_every_ms(t + 1, t + 2500);
    } else {
        bench.run_deadlines(t + 2500);
    }
    check(&bench, &log, t + 2500, &config)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, ..ProptestConfig::default() })]

    #[test]
    fn random_traffic_never_breaks_an_interlock(
        ops in prop::collection::vec(op(), 1..60),
        every_ms in any::<bool>(),
        open_session in prop::bool::weighted(0.9),
    ) {
        let mut ops = ops;
        if open_session {
            ops.insert(0, Op { dt: 0, adc: 500, input: Input::Frame { seq: 999, request: hello() } });
        }
        run(&ops, every_ms)?;
    }
}

/// Feeds the same traffic to two boards, one polled every millisecond and one polled only at
/// its `next_deadline`, and returns both (gate changes, uplink frames).
type Trace = (Vec<common::Change>, Vec<(u16, meshworm_protocol::Uplink)>);

fn twin_run(ops: &[Op]) -> [Trace; 2] {
    let mut every = Bench::<8>::new(Config::ATMEGA88PA);
    let mut lazy = Bench::<8>::new(Config::ATMEGA88PA);
    let mut t = 0u32;
    for op in ops {
        let target = t + op.dt;
        every.run_every_ms(t + 1, target);
        while let Some(deadline) = lazy.fw.next_deadline() {
            if deadline.0 > target || deadline.0 <= t {
                break;
            }
            lazy.poll(deadline.0);
        }
        t = target;
        for bench in [&mut every, &mut lazy] {
            for channel in 0..8 {
                bench.set_adc(
                    channel,
                    op.adc.wrapping_add(
                        u16::try_from(channel * 37).unwrap() * u16::try_from(t % 7).unwrap(),
                    ) % 1024,
                );
            }
            match &op.input {
                Input::Frame { seq, request } => bench.receive(t, &frame(*seq, request)),
                Input::Corrupt {
                    seq,
                    request,
                    at,
                    xor,
                } => {
                    let mut bytes = frame(*seq, request);
                    let len = bytes.len();
                    bytes[at % len] ^= xor;
                    bench.receive(t, &bytes);
                }
                Input::Raw(bytes) => bench.receive(t, bytes),
                Input::Nothing | Input::AdcFault(_) => bench.poll(t),
            }
        }
    }
    every.run_every_ms(t + 1, t + 3000);
    lazy.run_deadlines(t + 3000);
    [every, lazy].map(|bench| {
        let uplinks = bench
            .uplinks
            .iter()
            .map(|(_, e)| (e.seq, e.body.clone()))
            .collect();
        (bench.changes(), uplinks)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Polling only at `next_deadline` switches the gates at exactly the same ticks, and sends
    /// exactly the same frames, as polling every millisecond (with the sensors held constant
    /// between requests, as the closed loop samples every tick in both).
    #[test]
    fn polling_at_deadlines_equals_polling_every_ms(ops in prop::collection::vec(op(), 1..40)) {
        let mut ops = ops;
        ops.insert(0, Op { dt: 0, adc: 500, input: Input::Frame { seq: 999, request: hello() } });
        let [every, lazy] = twin_run(&ops);
        prop_assert_eq!(&every.0, &lazy.0, "gate changes differ");
        prop_assert_eq!(&every.1, &lazy.1, "uplink frames differ");
    }
}

#[test]
fn proptest_case_count_is_at_least_1000() {
    println!("interlock proptest: {CASES} random sequences");
    const { assert!(CASES >= 1000) };
}
