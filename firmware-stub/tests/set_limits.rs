#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]
//! `SetLimits`' rules (docs/wire-format.md §8.5): caps first (`Refused{LimitExceeded}`), then
//! no limit that admits nothing (`Nack(InvalidArgument)`), then nothing running may be broken
//! behind the host's back (`Nack(Busy)`): channels on, their duty, and the running gait, which
//! must still pass every check `StartGait` made.

mod common;
use common::{Bench, limits_with};
use meshworm_firmware::Config;
use meshworm_firmware::gait::short_wave;
use meshworm_protocol::{Direction, Duty, ErrorCode, Limits, Request, Uplink};

/// A named change to a set of limits.
type Change = (&'static str, fn(&mut Limits));

fn board() -> Bench<8> {
    Bench::<8>::session(Config::ATMEGA88PA)
}

#[test]
fn a_limit_that_admits_nothing_is_an_invalid_argument() {
    let mut bench = board();
    let boot = bench.limits();
    let zeroes: [Change; 5] = [
        ("max_on_ms", |l| l.max_on_ms = 0),
        ("heat_budget_ms", |l| l.heat_budget_ms = 0),
        ("max_channels_on", |l| l.max_channels_on = 0),
        ("watchdog_ms", |l| l.watchdog_ms = 0),
        ("max_duty", |l| l.max_duty = Duty::OFF),
    ];
    for (field, zero) in zeroes {
        let limits = limits_with(boot, zero);
        assert_eq!(
            bench.request(0, &Request::SetLimits(limits)),
            Uplink::Nack(ErrorCode::InvalidArgument),
            "{field} = 0"
        );
        assert_eq!(bench.limits(), boot, "{field} = 0 changed nothing");
    }
    // the smallest values that admit something are accepted
    let smallest = Limits {
        max_on_ms: 1,
        heat_budget_ms: 1,
        min_cooldown_ms: 0,
        max_channels_on: 1,
        watchdog_ms: 1,
        max_duty: Duty::from_permille(1).unwrap(),
    };
    assert_eq!(
        bench.request(0, &Request::SetLimits(smallest)),
        Uplink::Limits(smallest)
    );
}

/// The cool-down may be set anywhere from 0 to its cap: it is the NiTi's recovery time, not
/// what keeps the wire below its limit (the provisioned thermal protection does that,
/// whatever the cool-down).
#[test]
fn the_cool_down_may_be_shortened_or_lengthened_when_no_gait_runs() {
    let mut bench = board();
    let boot = bench.limits();
    for cooldown in [10, 0, 2500, u16::MAX] {
        let limits = limits_with(boot, |l| l.min_cooldown_ms = cooldown);
        assert_eq!(
            bench.request(0, &Request::SetLimits(limits)),
            Uplink::Limits(limits)
        );
    }
}

#[test]
fn limits_the_running_gait_could_not_keep_are_refused_busy() {
    let mut bench = board();
    let boot = bench.limits();
    // the paper's short wave: 500 ms slots, each segment pulsed 200 ms once per 2500 ms cycle
    let gait = short_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None);
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    let broken: [Change; 3] = [
        // off-time per segment: 2300 ms; a cool-down of 2301 ms cannot be honoured
        ("min_cooldown_ms", |l| l.min_cooldown_ms = 2301),
        ("max_on_ms", |l| l.max_on_ms = 199),
        ("max_duty", |l| {
            l.max_duty = Duty::from_permille(999).unwrap()
        }),
    ];
    // at 300 ms no segment is on (slot 0 pulsed 0‥200 ms, slot 1 starts at 500 ms): only the
    // running gait's schedule can refuse these
    for (field, change) in broken {
        let limits = limits_with(boot, change);
        assert_eq!(
            bench.request(300, &Request::SetLimits(limits)),
            Uplink::Nack(ErrorCode::Busy),
            "{field}"
        );
        assert_eq!(bench.limits(), boot, "{field}: nothing changed");
    }
    // limits the gait still fits are accepted while it runs
    let fits = limits_with(boot, |l| {
        l.min_cooldown_ms = 2300;
        l.max_on_ms = 200;
        l.max_channels_on = 1;
        l.heat_budget_ms = 400;
    });
    assert_eq!(
        bench.request(300, &Request::SetLimits(fits)),
        Uplink::Limits(fits)
    );
    // one segment per slot: a cap of 1 channel fits; a long wave (2 per slot) would not start
    let long =
        meshworm_firmware::gait::long_wave(5, 2500, 200, Duty::FULL, Direction::Forward, None);
    bench.request(300, &Request::StopGait);
    match bench.request(300, &Request::StartGait(long)) {
        Uplink::Refused(r) => assert_eq!(r.code, ErrorCode::ChannelBudget, "{r:?}"),
        other => panic!("{other:?}"),
    }
    // once the gait is stopped the same limits are accepted
    let cool = limits_with(boot, |l| l.min_cooldown_ms = 2301);
    assert_eq!(
        bench.request(300, &Request::SetLimits(cool)),
        Uplink::Limits(cool)
    );
}
