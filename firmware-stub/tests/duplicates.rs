#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]
//! The duplicate window (`meshworm_firmware::duplicates`): its exact edge, the bound
//! `F · (R + 1) ≤ DUPLICATE_WINDOW` for a host with `F` requests in flight and `R` resends each,
//! and how retried reads are answered (fresh, never executed twice).

mod common;
use common::{Bench, frame};
use meshworm_firmware::{Config, DUPLICATE_FILTER_LEN};
use meshworm_protocol::{
    DUPLICATE_WINDOW, Duty, Pulse, Request, SensorWindow, Seq, Uplink, encode_frame,
};
use proptest::prelude::*;

fn pulse(channel: u8, ms: u16) -> Request {
    Request::Pulse(Pulse {
        channel,
        duration_ms: ms,
        duty: Duty::FULL,
    })
}

#[test]
fn the_window_is_the_protocol_constant() {
    assert_eq!(DUPLICATE_FILTER_LEN, DUPLICATE_WINDOW);
    assert_eq!(DUPLICATE_WINDOW, 8);
}

/// The edge, exactly: a retry after `W − 1` other requests is caught; after `W` others the
/// entry is gone and the frame runs again. (Hence the bound: a host must never let `W` other
/// requests reach the board between two frames of one request.)
#[test]
fn a_retry_is_caught_after_w_minus_one_others_and_runs_again_after_w() {
    let w = u16::try_from(DUPLICATE_FILTER_LEN).unwrap();
    for others in [w - 1, w] {
        let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
        let first = frame(1000, &pulse(0, 100));
        bench.receive(0, &first);
        for seq in 0..others {
            bench.receive(1, &frame(2000 + seq, &Request::Heartbeat));
        }
        bench.run_every_ms(2, 400);
        bench.receive(400, &first);
        let starts = bench.edges(0).iter().filter(|(_, on)| *on).count();
        let duplicates = bench.fw.counters().duplicates;
        if others < w {
            assert_eq!(starts, 1, "{others} others: the retry must be caught");
            assert_eq!(duplicates, 1);
        } else {
            assert_eq!(
                starts, 2,
                "{others} others: the entry is gone, the frame runs again"
            );
            assert_eq!(duplicates, 0);
        }
    }
}

/// A retried `ReadSensors` is counted as a duplicate, is not executed again (`executed`
/// unchanged), and is answered with a **fresh** reading: the ADC now, its own timestamp.
#[test]
fn a_retried_read_is_answered_fresh_and_not_executed_again() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let read = frame(
        77,
        &Request::ReadSensors(SensorWindow { first: 0, count: 2 }),
    );
    bench.set_adc(0, 100);
    bench.receive(10, &read);
    let executed = bench.fw.counters().executed;
    bench.set_adc(0, 900);
    bench.receive(25, &read);
    let replies: Vec<_> = bench
        .uplinks
        .iter()
        .filter(|(_, e)| e.seq == 77)
        .map(|(_, e)| e.body.clone())
        .collect();
    let [Uplink::Sensors(first), Uplink::Sensors(retry)] = replies.as_slice() else {
        panic!("{replies:?}")
    };
    assert_eq!((first.timestamp_ms, first.counts.0[0]), (10, 100));
    assert_eq!((retry.timestamp_ms, retry.counts.0[0]), (25, 900), "fresh");
    let counters = bench.fw.counters();
    assert_eq!(counters.duplicates, 1);
    assert_eq!(counters.executed, executed, "a retry is not executed again");
}

/// A retried `SetLimits` is not executed again: it reports the limits in force now, even if
/// another request changed them in between.
#[test]
fn a_retried_set_limits_reports_the_limits_now_without_running_again() {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let boot = bench.limits();
    let lower = meshworm_protocol::Limits {
        max_on_ms: 500,
        ..boot
    };
    let lowest = meshworm_protocol::Limits {
        max_on_ms: 300,
        ..boot
    };
    let retried = frame(5, &Request::SetLimits(lower));
    bench.receive(0, &retried);
    bench.receive(1, &frame(6, &Request::SetLimits(lowest)));
    bench.receive(2, &retried);
    let replies: Vec<_> = bench
        .uplinks
        .iter()
        .map(|(_, e)| (e.seq, e.body.clone()))
        .collect();
    assert_eq!(
        replies,
        vec![
            (5, Uplink::Limits(lower)),
            (6, Uplink::Limits(lowest)),
            (5, Uplink::Limits(lowest)),
        ]
    );
    assert_eq!(bench.limits(), lowest, "the retry did not set 500 ms again");
}

/// One step of the adversary that schedules a host's frames.
#[derive(Debug, Clone, Copy)]
enum Step {
    /// Send the next new request, if the window allows.
    New { dropped: bool },
    /// Resend the `k`-th unsettled request (mod their number), if it has resends left.
    Resend { k: usize, dropped: bool },
    /// Settle the `k`-th unsettled request (it was answered, or the host gave up on it).
    Settle { k: usize },
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        any::<bool>().prop_map(|dropped| Step::New { dropped }),
        (any::<usize>(), any::<bool>()).prop_map(|(k, dropped)| Step::Resend { k, dropped }),
        any::<usize>().prop_map(|k| Step::Settle { k }),
    ]
}

#[derive(Debug)]
struct InFlight {
    seq: Seq,
    frame: Vec<u8>,
    resends_left: u32,
}

/// Runs a host that keeps at most `f` requests in flight (a new `seq` only while
/// `new − oldest unsettled < f`), resends each at most `r` times, over an order-preserving link
/// that may lose any frame, against the firmware; returns how often each `seq` was executed.
fn run(f: u16, r: u32, steps: &[Step]) -> std::collections::BTreeMap<Seq, u32> {
    let mut bench = Bench::<8>::session(Config::ATMEGA88PA);
    let mut executed = std::collections::BTreeMap::new();
    let mut unsettled: Vec<InFlight> = Vec::new();
    let mut next: Seq = 100;
    let mut t = 0u32;
    let mut deliver = |bench: &mut Bench<8>, seq: Seq, bytes: &[u8], t: u32| {
        let before = bench.fw.counters();
        bench.receive(t, bytes);
        let after = bench.fw.counters();
        let ran = (after.executed + after.nacks) - (before.executed + before.nacks);
        *executed.entry(seq).or_insert(0) += ran;
    };
    for step in steps {
        t += 1;
        match *step {
            Step::New { dropped } => {
                let oldest = unsettled.first().map_or(next, |i| i.seq);
                if next - oldest >= f {
                    continue;
                }
                // alternate requests that act with ones that only read
                let request = match next % 3 {
                    0 => Request::Heartbeat,
                    1 => Request::GetCounters,
                    _ => pulse(u8::try_from(next % 8).unwrap(), 10),
                };
                let mut buf = [0u8; 32];
                let n = encode_frame(next, &request, &mut buf).unwrap();
                let bytes = buf[..n].to_vec();
                if !dropped {
                    deliver(&mut bench, next, &bytes, t);
                }
                unsettled.push(InFlight {
                    seq: next,
                    frame: bytes,
                    resends_left: r,
                });
                next += 1;
            }
            Step::Resend { k, dropped } => {
                if unsettled.is_empty() {
                    continue;
                }
                let i = k % unsettled.len();
                if unsettled[i].resends_left == 0 {
                    continue;
                }
                unsettled[i].resends_left -= 1;
                if !dropped {
                    let (seq, bytes) = (unsettled[i].seq, unsettled[i].frame.clone());
                    deliver(&mut bench, seq, &bytes, t);
                }
            }
            Step::Settle { k } => {
                if !unsettled.is_empty() {
                    let i = k % unsettled.len();
                    unsettled.remove(i);
                }
            }
        }
    }
    executed
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Inside the bound `F · (R + 1) ≤ W`, no schedule of new frames, resends, losses and
    /// settlements makes the board execute any request twice.
    #[test]
    fn inside_the_bound_no_request_runs_twice(
        (f, r) in (1u16..=8).prop_flat_map(|f| {
            let w = u32::try_from(DUPLICATE_WINDOW).unwrap();
            let r_max = w / u32::from(f) - 1;
            (Just(f), 0..=r_max)
        }),
        steps in prop::collection::vec(step(), 1..300),
    ) {
        prop_assume!(u32::from(f) * (r + 1) <= u32::try_from(DUPLICATE_WINDOW).unwrap());
        let executed = run(f, r, &steps);
        for (seq, times) in &executed {
            prop_assert!(*times <= 1, "seq {seq} executed {times} times (F = {f}, R = {r})");
        }
    }
}

/// Outside the bound a re-execution is possible: with 9 requests in flight, the first one's
/// resend arrives after 8 others were recorded (so the window is not oversized by accident).
#[test]
fn outside_the_bound_a_request_can_run_twice() {
    let mut steps = vec![Step::New { dropped: false }];
    steps.extend(std::iter::repeat_n(
        Step::New { dropped: false },
        DUPLICATE_WINDOW,
    ));
    steps.push(Step::Resend {
        k: 0,
        dropped: false,
    });
    let f = u16::try_from(DUPLICATE_WINDOW + 1).unwrap();
    let executed = run(f, 1, &steps);
    assert_eq!(executed[&100], 2, "{executed:?}");
}
