#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]
//! The provisioned thermal protection at the firmware level (`meshworm_firmware::thermal`):
//! what a pulse, a closed loop and a gait may do from cold, after a warm reset, on a coil
//! driven harder than it can bear and on a mesh-limited coil; the requests that report the
//! provisioning and the boot; and a property test recomputing the bounds from the gate pins.
//!
//! The expected on-times come from the public model ([`ThermalModel`]) the firmware is built
//! on, evaluated at the same edges: these tests check that the firmware admits, refuses, cuts
//! and clips exactly where its model says, to the millisecond. The property test at the end
//! checks the admission logic against an independent f64 recomputation of the bounds.

mod common;
use common::{Bench, ChannelReplay, refused, replay_schedule};
use meshworm_firmware::gait::{PAPER_SHORT_WAVE, short_wave};
use meshworm_firmware::thermal::{MARGIN_K, ThermalLimit, ThermalModel};
use meshworm_firmware::{Config, Millis};
use meshworm_protocol::{
    BootInfo, ClosedLoopDone, ClosedLoopPulse, Direction, Duty, ErrorCode, GaitDone, LimitKind,
    Provisioning, Pulse, Request, ResetCause, SafetyTrip, TripReason, Uplink,
};

fn pulse_at(channel: u8, ms: u16, permille: u16) -> Request {
    Request::Pulse(Pulse {
        channel,
        duration_ms: ms,
        duty: Duty::from_permille(permille).unwrap(),
    })
}

fn pulse(channel: u8, ms: u32) -> Request {
    pulse_at(channel, u16::try_from(ms).unwrap(), 1000)
}

fn closed_loop(channel: u8, max_on_ms: u16, permille: u16) -> Request {
    // the hall reading never moves (the bench holds it at 500): the target is never reached
    Request::ClosedLoopPulse(ClosedLoopPulse {
        channel,
        target_counts: 100,
        max_on_ms,
        duty: Duty::from_permille(permille).unwrap(),
    })
}

fn model_of(config: &Config) -> ThermalModel {
    ThermalModel::new(&config.provisioning).unwrap()
}

/// The board limits with the longest watchdog, so a test may leave it for 5 s.
fn long_watchdog(config: Config) -> Config {
    let mut limits = config.limits;
    limits.watchdog_ms = 5000;
    config.with_limits(limits)
}

/// The `Refused` reply of an over-long pulse the thermal model stopped at `allowed`.
fn overheat(config: &Config, limit: Option<ThermalLimit>, allowed: u32) -> Uplink {
    match limit.expect("a thermal limit binds") {
        ThermalLimit::Wire => refused(
            ErrorCode::Overheat,
            LimitKind::WireTemperature,
            i32::from(config.provisioning.wire_limit_dc),
            allowed,
        ),
        ThermalLimit::Mesh => refused(
            ErrorCode::Overheat,
            LimitKind::MeshTemperature,
            i32::from(config.provisioning.mesh_limit_dc),
            allowed,
        ),
    }
}

/// Highest wire excess (K above the rated ambient) the firmware admits.
fn wire_max_k(p: &Provisioning) -> f64 {
    f64::from(p.wire_limit_dc - p.rated_ambient_dc) / 10.0 - MARGIN_K
}

/// Highest mesh excess (K above the rated ambient) the firmware admits.
fn mesh_max_k(p: &Provisioning) -> f64 {
    f64::from(p.mesh_limit_dc - p.rated_ambient_dc) / 10.0 - MARGIN_K
}

/// PWM ripple of the wire temperature at duty `d`, from the provisioning (K).
fn ripple_k(p: &Provisioning, d: f64) -> f64 {
    if p.pwm_hz == 0 {
        return 0.0;
    }
    let i = f64::from(p.drive_current_ma) * 1e-3;
    let r = f64::from(
        p.resistance_martensite_mohm
            .max(p.resistance_austenite_mohm),
    ) * 1e-3;
    let c = f64::from(p.heat_capacity_uj_per_k) * 1e-6;
    i * i * r * d * (1.0 - d) / (c * f64::from(p.pwm_hz))
}

// ───────────────────────────── (1) from cold ─────────────────────────────

#[test]
fn a_cold_full_drive_pulse_is_admitted_up_to_the_model_on_time_and_no_further() {
    let config = Config::ATMEGA88PA;
    let model = model_of(&config);
    let (allowed, limit) = model.allowed_on_ms(model.cold(), 1.0, 1.0, 2000);
    println!("paper coil, full drive from cold: {allowed} ms");
    assert_eq!(limit, Some(ThermalLimit::Wire));
    assert!((330..380).contains(&allowed), "{allowed}");
    let mut bench = Bench::<8>::session(config);
    // one ms more than the model allows: refused, naming the wire limit and what fits
    assert_eq!(
        bench.request(0, &pulse(0, allowed + 1)),
        refused(
            ErrorCode::Overheat,
            LimitKind::WireTemperature,
            1500,
            allowed
        )
    );
    // a much longer one gets the same answer (the refusal says what would fit now)
    assert_eq!(
        bench.request(0, &pulse(0, 2000)),
        bench.request(0, &pulse(0, allowed + 1))
    );
    assert!(bench.changes().is_empty());
    // exactly what it allows is admitted and runs in full, with no trip
    assert_eq!(bench.request(0, &pulse(0, allowed)), Uplink::Ack);
    bench.run_deadlines(1000);
    assert_eq!(bench.edges(0), vec![(0, true), (allowed, false)]);
    assert!(bench.trips().is_empty());
    // the wire bound at its end is within the limit less the margin, one ms more is not
    let (wire_c, _) = bench.fw.thermal_bounds_c(0, Millis(allowed)).unwrap();
    let wire_max = wire_max_k(&config.provisioning);
    assert!(wire_c <= 25.0 + wire_max, "{wire_c}");
    assert!(f64::from(model.evolve(model.cold(), 1.0, allowed + 1).wire_k) > wire_max);
}

// ───────────────────────────── (2) warm reset ─────────────────────────────

#[test]
fn after_a_warm_reset_a_pulse_waits_until_the_bound_has_relaxed() {
    let config = Config::ATMEGA88PA;
    let model = model_of(&config);
    // a warm reset starts every channel at its limits; when does a 200 ms pulse fit again?
    let fits = |t: u32| model.allowed_on_ms(model.evolve(model.at_limits(), 0.0, t), 1.0, 1.0, 200);
    let from = (0..20_000).find(|&t| fits(t).0 >= 200).unwrap();
    println!("paper coil after a warm reset: a 200 ms pulse fits from {from} ms");
    assert!((1500..3000).contains(&from), "{from}");
    for cause in [
        ResetCause::BrownOut,
        ResetCause::Watchdog,
        ResetCause::External,
    ] {
        let mut bench = Bench::<8>::booted(config, 1000, cause);
        assert!(matches!(
            bench.request(0, &common::hello()),
            Uplink::HelloReply(_)
        ));
        // past the cool-down nothing fits at first: the mesh, at its limit, is still warming
        let (at_150, limit_150) = fits(150);
        assert_eq!(at_150, 0);
        assert_eq!(
            bench.request(150, &pulse(0, 200)),
            overheat(&config, limit_150, 0),
            "{cause:?}"
        );
        // one ms before the instant: refused with what the model allows then
        let (before, limit) = fits(from - 1);
        assert!(before < 200);
        assert_eq!(
            bench.request(from - 1, &pulse(0, 200)),
            overheat(&config, limit, before),
            "{cause:?}"
        );
        assert!(bench.changes().is_empty());
        // at the instant: admitted, and it runs in full
        assert_eq!(
            bench.request(from, &pulse(0, 200)),
            Uplink::Ack,
            "{cause:?}"
        );
        bench.run_deadlines(from + 300);
        assert_eq!(bench.edges(0), vec![(from, true), (from + 200, false)]);
        assert!(bench.trips().is_empty());
        // every other channel starts at its limits too
        let (wire_c, mesh_c) = bench.fw.thermal_bounds_c(5, Millis(0)).unwrap();
        let p = config.provisioning;
        assert!((wire_c - (25.0 + wire_max_k(&p))).abs() < 1e-4, "{wire_c}");
        assert!((mesh_c - (25.0 + mesh_max_k(&p))).abs() < 1e-4, "{mesh_c}");
    }
    // after a power-on the same request is admitted at once
    let mut cold = Bench::<8>::session(config);
    assert_eq!(cold.request(150, &pulse(0, 200)), Uplink::Ack);
}

// ───────────────────────────── (3) closed loop ─────────────────────────────

#[test]
fn a_closed_loop_that_never_reaches_its_target_is_cut_at_the_last_admissible_tick() {
    let config = long_watchdog(Config::ATMEGA88PA);
    let model = model_of(&config);
    let p = config.provisioning;
    for permille in [1000u16, 300] {
        let d = f64::from(permille) / 1000.0;
        let (cut, limit) = model.allowed_on_ms(model.cold(), d, d, 2000);
        println!(
            "paper coil, closed loop at {permille} permille from cold: cut at {cut} ms ({limit:?})"
        );
        // full drive heats the wire past its limit first; at 30 % the mesh node (warmed for
        // over a second) reaches its glass transition first
        let reason = match limit {
            Some(ThermalLimit::Wire) => TripReason::WireTemperature,
            Some(ThermalLimit::Mesh) => TripReason::MeshTemperature,
            None => panic!("a closed loop of 2 s at {permille} permille fits: {cut}"),
        };
        assert!(cut < 2000);
        let mut bench = Bench::<8>::session(config);
        assert_eq!(
            bench.request(0, &closed_loop(1, 2000, permille)),
            Uplink::Ack
        );
        bench.run_deadlines(3000);
        assert_eq!(bench.edges(1), vec![(0, true), (cut, false)], "{permille}");
        assert_eq!(
            bench.trips(),
            vec![SafetyTrip {
                channel: 1,
                reason,
                timestamp_ms: cut
            }]
        );
        let done: Vec<_> = bench
            .events()
            .into_iter()
            .filter_map(|e| match e {
                Uplink::ClosedLoopDone(d) => Some(d),
                _ => None,
            })
            .collect();
        assert_eq!(
            done,
            vec![ClosedLoopDone {
                channel: 1,
                reached: false,
                on_ms: u16::try_from(cut).unwrap(),
                start_counts: 500,
                end_counts: 500
            }]
        );
        // the last admissible tick: at the cut the wire bound plus the PWM ripple is within the
        // limit, one ms later it would not be
        assert_eq!(model.allowed_on_ms(model.cold(), d, d, cut).1, None);
        assert_eq!(model.allowed_on_ms(model.cold(), d, d, cut + 1).1, limit);
        if limit == Some(ThermalLimit::Wire) {
            let ripple = ripple_k(&p, d);
            let wire_max = wire_max_k(&p);
            let (wire_c, _) = bench.fw.thermal_bounds_c(1, Millis(cut)).unwrap();
            assert!(wire_c - 25.0 + ripple <= wire_max, "{wire_c} + {ripple}");
            assert!(f64::from(model.evolve(model.cold(), d, cut + 1).wire_k) + ripple > wire_max);
        }
    }
}

// ───────────────────────────── (4) gaits ─────────────────────────────

#[test]
fn a_gait_the_coil_cannot_sustain_is_clipped_and_keeps_running() {
    let mut coil = Config::PAPER_COIL;
    coil.drive_current_ma = 1500; // 14× the paper's I²R
    let config = long_watchdog(Config::ATMEGA88PA.with_provisioning(coil)).with_channels(5);
    let gait = short_wave(5, 2500, 200, Duty::FULL, Direction::Forward, Some(3));
    let mut bench = Bench::<8>::session(config);
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    bench.run_with_heartbeats(0, 8000, 2000);
    // every pulse is clipped where the model says, with a wire trip at the cut
    let mut expected_trips = Vec::new();
    for segment in 0..5u8 {
        let mut replay = ChannelReplay::cold(&config, config.limits.heat_budget_ms, 0);
        let starts: Vec<u32> = (0..3)
            .map(|c| 2500 * c + 500 * u32::from(segment))
            .collect();
        let (edges, trips) = replay_schedule(&mut replay, &starts, 1000, 200);
        assert_eq!(
            bench.edges(usize::from(segment)),
            edges,
            "segment {segment}"
        );
        assert_eq!(
            trips.len(),
            3,
            "every pulse of segment {segment} is clipped"
        );
        for (t, reason) in trips {
            assert_eq!(reason, TripReason::WireTemperature);
            expected_trips.push(SafetyTrip {
                channel: segment,
                reason,
                timestamp_ms: t,
            });
        }
        let first = edges[1].0 - edges[0].0;
        println!("1500 mA coil, segment {segment}: first pulse clipped to {first} ms");
        assert!((10..30).contains(&first), "{first}");
    }
    let mut trips = bench.trips();
    trips.sort_by_key(|t| t.timestamp_ms);
    expected_trips.sort_by_key(|t| t.timestamp_ms);
    assert_eq!(trips, expected_trips);
    // and the gait ran all its cycles
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 3 }))
    );
}

#[test]
fn the_paper_short_wave_runs_ten_cycles_without_a_trip() {
    let config = long_watchdog(Config::ATMEGA88PA).with_channels(5);
    let mut gait = PAPER_SHORT_WAVE;
    gait.cycles = Some(10);
    let mut bench = Bench::<8>::session(config);
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    bench.run_with_heartbeats(0, 25_100, 2000);
    assert!(bench.trips().is_empty(), "{:?}", bench.trips());
    assert!(
        bench
            .events()
            .contains(&Uplink::GaitDone(GaitDone { cycles: 10 }))
    );
    let model = model_of(&config);
    let (mut wire_peak, mut mesh_peak) = (f64::MIN, f64::MIN);
    for segment in 0..5u32 {
        let starts: Vec<u32> = (0..10).map(|c| 2500 * c + 500 * segment).collect();
        let expected: Vec<(u32, bool)> = starts
            .iter()
            .flat_map(|&t| [(t, true), (t + 200, false)])
            .collect();
        assert_eq!(bench.edges(segment as usize), expected, "segment {segment}");
        for &t in &starts {
            let (wire_c, _) = bench
                .fw
                .thermal_bounds_c(u8::try_from(segment).unwrap(), Millis(t + 200))
                .unwrap();
            wire_peak = wire_peak.max(wire_c);
        }
        // the mesh peaks after each pulse: replay the segment to find the highest peak
        let mut s = model.cold();
        let mut edge = 0;
        for &t in &starts {
            s = model.evolve(model.evolve(s, 0.0, t - edge), 1.0, 200);
            edge = t + 200;
            mesh_peak = mesh_peak.max(25.0 + model.peak_after_off(s).1);
        }
    }
    println!(
        "paper short wave, 10 cycles: wire bound peaks at {wire_peak:.1} °C (limit 150), mesh \
         bound at {mesh_peak:.1} °C (limit 70)"
    );
    let p = config.provisioning;
    assert!(wire_peak <= 25.0 + wire_max_k(&p));
    assert!(mesh_peak <= 25.0 + mesh_max_k(&p));
}

// ───────────────────────────── (5) the mesh limit ─────────────────────────────

#[test]
fn a_mesh_limited_coil_is_stopped_by_the_mesh_limit() {
    let mut coil = Config::PAPER_COIL;
    // a mesh that follows the wire 3× faster than the paper's, with a 48 °C limit: below what
    // a full wire-limited pulse would bring it to
    coil.mesh_time_constant_ms = 1000;
    coil.mesh_limit_dc = 480;
    let config = long_watchdog(Config::ATMEGA88PA.with_provisioning(coil));
    let model = model_of(&config);
    let (allowed, limit) = model.allowed_on_ms(model.cold(), 1.0, 1.0, 2000);
    println!("mesh limit 48 °C, full drive from cold: {allowed} ms");
    assert_eq!(limit, Some(ThermalLimit::Mesh));
    // the wire alone would allow longer
    let paper = model_of(&Config::ATMEGA88PA);
    assert!(paper.allowed_on_ms(paper.cold(), 1.0, 1.0, 2000).0 > allowed);

    // a pulse: refused one ms over, admitted at it
    let mut bench = Bench::<8>::session(config);
    assert_eq!(
        bench.request(0, &pulse(0, allowed + 1)),
        refused(
            ErrorCode::Overheat,
            LimitKind::MeshTemperature,
            480,
            allowed
        )
    );
    assert_eq!(bench.request(0, &pulse(0, allowed)), Uplink::Ack);
    // a closed loop on another channel: cut at the same tick with a mesh trip
    assert_eq!(bench.request(0, &closed_loop(1, 2000, 1000)), Uplink::Ack);
    bench.run_deadlines(allowed + 10);
    assert_eq!(bench.edges(0), vec![(0, true), (allowed, false)]);
    assert_eq!(bench.edges(1), vec![(0, true), (allowed, false)]);
    assert_eq!(
        bench.trips(),
        vec![SafetyTrip {
            channel: 1,
            reason: TripReason::MeshTemperature,
            timestamp_ms: allowed
        }]
    );
    assert!(
        bench
            .events()
            .contains(&Uplink::ClosedLoopDone(ClosedLoopDone {
                channel: 1,
                reached: false,
                on_ms: u16::try_from(allowed).unwrap(),
                start_counts: 500,
                end_counts: 500
            }))
    );
    // the mesh keeps warming after the pulse: its bound peaks later, right at the limit
    let mesh_max_c = 25.0 + mesh_max_k(&coil);
    let mut peak = (0, f64::MIN);
    for t in allowed..allowed + 20_000 {
        let (_, mesh_c) = bench.fw.thermal_bounds_c(0, Millis(t)).unwrap();
        if mesh_c > peak.1 {
            peak = (t, mesh_c);
        }
    }
    println!(
        "mesh bound peaks at {:.3} °C, {} ms after the pulse",
        peak.1,
        peak.0 - allowed
    );
    assert!(
        peak.0 > allowed + 100,
        "the peak comes after the pulse: {peak:?}"
    );
    assert!(
        peak.1 <= mesh_max_c + 1e-6 && peak.1 > mesh_max_c - 0.5,
        "{peak:?}"
    );

    // a gait: its first pulse clipped with a mesh trip, the next cycles as the model says
    let mut gaited = Bench::<8>::session(config);
    let gait = short_wave(1, 2500, 400, Duty::FULL, Direction::Forward, Some(3));
    assert_eq!(gaited.request(0, &Request::StartGait(gait)), Uplink::Ack);
    gaited.run_with_heartbeats(0, 7600, 2000);
    let mut replay = ChannelReplay::cold(&config, config.limits.heat_budget_ms, 0);
    let (edges, trips) = replay_schedule(&mut replay, &[0, 2500, 5000], 1000, 400);
    assert_eq!(gaited.edges(0), edges);
    assert_eq!(trips[0], (allowed, TripReason::MeshTemperature));
    let seen: Vec<_> = gaited
        .trips()
        .iter()
        .map(|t| (t.timestamp_ms, t.reason))
        .collect();
    assert_eq!(seen, trips);
}

// ───────────────────────────── (6) provisioning and boot ─────────────────────────────

#[test]
fn provisioning_and_boot_info_are_answered_without_a_session() {
    let mut coil = Config::PAPER_COIL;
    coil.drive_current_ma = 350;
    coil.wire_limit_dc = 1200;
    let config = Config::ATMEGA88PA.with_provisioning(coil);
    let mut bench = Bench::<8>::booted(config, 1000, ResetCause::BrownOut);
    assert_eq!(
        bench.request(1234, &Request::GetBootInfo),
        Uplink::BootInfo(BootInfo {
            cause: ResetCause::BrownOut,
            uptime_ms: 1234
        })
    );
    assert_eq!(
        bench.request(1300, &Request::GetProvisioning),
        Uplink::Provisioning(coil)
    );
    // still no session: other requests are refused, nothing switched
    assert!(!bench.fw.session_open());
    assert_eq!(
        bench.request(1301, &Request::Heartbeat),
        Uplink::Nack(ErrorCode::NoSession)
    );
    assert!(bench.changes().is_empty());
    let counters = bench.fw.counters();
    assert_eq!((counters.executed, counters.nacks), (2, 1));
    // in a session they are answered the same, and a retry is answered from the state now
    assert!(matches!(
        bench.request(2000, &common::hello()),
        Uplink::HelloReply(_)
    ));
    let bytes = common::frame(40, &Request::GetBootInfo);
    bench.receive(2100, &bytes);
    bench.receive(2500, &bytes);
    let uptimes: Vec<_> = bench
        .uplinks
        .iter()
        .filter(|(_, e)| e.seq == 40)
        .map(|(_, e)| e.body.clone())
        .collect();
    let info = |uptime_ms| {
        Uplink::BootInfo(BootInfo {
            cause: ResetCause::BrownOut,
            uptime_ms,
        })
    };
    assert_eq!(uptimes, vec![info(2100), info(2500)]);
    assert_eq!(bench.fw.counters().duplicates, 1);
    // the default board reports the paper's coil
    let mut paper = Bench::<8>::board();
    assert_eq!(
        paper.request(0, &Request::GetProvisioning),
        Uplink::Provisioning(Config::PAPER_COIL)
    );
}

#[test]
fn boot_info_uptime_is_counted_across_the_clock_wrap() {
    let start = u32::MAX - 10;
    let mut bench = Bench::<8>::booted_at(Config::ATMEGA88PA, 1000, ResetCause::Watchdog, start);
    assert_eq!(
        bench.request(20, &Request::GetBootInfo),
        Uplink::BootInfo(BootInfo {
            cause: ResetCause::Watchdog,
            uptime_ms: 31
        })
    );
    let mut cold = Bench::<8>::board();
    assert_eq!(
        cold.request(5, &Request::GetBootInfo),
        Uplink::BootInfo(BootInfo {
            cause: ResetCause::PowerOn,
            uptime_ms: 5
        })
    );
}

// ───────────────────────────── (7) monotone in the off-time ─────────────────────────────

/// The on-time the firmware says a `ms`-long request at `permille` on channel 0 could have at
/// `t` (from its refusal; `ms` must never fit).
fn allowed_at(bench: &mut Bench<8>, t: u32, ms: u16, permille: u16) -> u32 {
    let reply = bench.request(t, &pulse_at(0, ms, permille));
    match reply {
        Uplink::Refused(r) if r.code == ErrorCode::Overheat => r.allowed,
        other => panic!("t = {t}: {other:?}"),
    }
}

#[test]
fn waiting_longer_never_shortens_the_admitted_on_time() {
    let config = long_watchdog(Config::ATMEGA88PA);
    let model = model_of(&config);
    // channel 0 heated in four ways, then probed every ms for 8 s (refusals change nothing)
    // (name, reset cause if not a power-on, heating pulse (ms, permille))
    type Setup = (&'static str, Option<ResetCause>, Option<(u16, u16)>);
    let setups: [Setup; 4] = [
        ("after a full-drive 200 ms pulse", None, Some((200, 1000))),
        (
            "after a 282 ms pulse (to the wire limit)",
            None,
            Some((282, 1000)),
        ),
        (
            "after a 1300 ms pulse at 300 permille",
            None,
            Some((1300, 300)),
        ),
        ("after a warm reset", Some(ResetCause::BrownOut), None),
    ];
    for (name, cause, heat) in setups {
        let mut bench = Bench::<8>::booted(config, 1000, cause.unwrap_or(ResetCause::PowerOn));
        assert!(matches!(
            bench.request(0, &common::hello()),
            Uplink::HelloReply(_)
        ));
        let off = match heat {
            Some((ms, permille)) => {
                assert_eq!(bench.request(0, &pulse_at(0, ms, permille)), Uplink::Ack);
                bench.run_deadlines(u32::from(ms));
                u32::from(ms)
            }
            None => 0,
        };
        let mut last = [0u32; 2];
        let mut first = [None; 2];
        // (every probe is a valid frame: the link watchdog never fires)
        for t in off + 100..off + 8000 {
            for (i, (ms, permille)) in [(2000u16, 1000u16), (2000, 300)].into_iter().enumerate() {
                let now = allowed_at(&mut bench, t, ms, permille);
                assert!(
                    now >= last[i],
                    "{name}: {permille} permille: {now} ms at {t} < {} ms before",
                    last[i]
                );
                first[i].get_or_insert(now);
                last[i] = now;
            }
        }
        println!(
            "{name}: full drive {:?} → {} ms, 300 permille {:?} → {} ms",
            first[0], last[0], first[1], last[1]
        );
        // and it approaches the settled coil's on-time
        let settled = model.allowed_on_ms(model.settled(), 1.0, 1.0, 2000).0;
        assert!(
            last[0] <= settled && last[0] + 3 >= settled,
            "{name}: {} vs {settled}",
            last[0]
        );
    }
}

/// A coil never on since power-on starts with the latent heat credited (W = −Λ) and loses the
/// credit as its bound relaxes: the first pulse may be longer right after power-on than later.
#[test]
fn a_power_on_coil_loses_its_latent_credit_as_it_idles() {
    let config = long_watchdog(Config::ATMEGA88PA);
    let model = model_of(&config);
    let mut bench = Bench::<8>::session(config);
    let at = |t: u32| model.allowed_on_ms(model.evolve(model.cold(), 0.0, t), 1.0, 1.0, 2000);
    let mut last = u32::MAX;
    for t in (0..10_000).step_by(50) {
        let now = allowed_at(&mut bench, t, 2000, 1000);
        assert_eq!(now, at(t).0, "t = {t}");
        assert!(now <= last);
        last = now;
    }
    let settled = model.allowed_on_ms(model.settled(), 1.0, 1.0, 2000).0;
    println!(
        "power-on coil: {} ms at t = 0, {last} ms after 10 s, {settled} ms settled",
        at(0).0
    );
    assert!(at(0).0 > settled + 30);
    assert!(last <= settled + 1);
}

/// With a mesh-limited coil the admitted on-time may *drop* while the channel stays off: after
/// a pulse the mesh bound keeps rising towards its post-pulse peak, and a pulse started later
/// adds its own mesh rise closer to that peak. That is the model, not a fault (every admitted
/// pulse still keeps both bounds within the limits). What does hold, since the model is
/// cooperative and the admission monotone in the state: while neither bound rises, waiting
/// never shortens the admitted on-time; and it only ever drops while the mesh bound rises.
#[test]
fn on_a_mesh_limited_coil_the_on_time_only_drops_while_the_mesh_bound_rises() {
    // the lag model (no node feedback): there the wire bound only relaxes while off (with a
    // node that warms the wire back it may rise again, see the thermal module's unit tests)
    let mut coil = Config::PAPER_COIL;
    coil.mesh_contact_uw_per_k = 0;
    coil.mesh_time_constant_ms = 1000;
    coil.mesh_limit_dc = 480;
    let config = long_watchdog(Config::ATMEGA88PA.with_provisioning(coil));
    let model = model_of(&config);
    let (cold_ms, _) = model.allowed_on_ms(model.cold(), 1.0, 1.0, 2000);
    let on = cold_ms / 2;
    let mut bench = Bench::<8>::session(config);
    assert_eq!(bench.request(0, &pulse(0, on)), Uplink::Ack);
    bench.run_deadlines(on);
    let after = model.evolve(model.cold(), 1.0, on);
    let state = |t: u32| model.evolve(after, 0.0, t - on);
    let (mut relaxing, mut drops, mut largest) = (0, 0, 0);
    let mut last = allowed_at(&mut bench, on + 100, 2000, 1000);
    for t in on + 101..on + 8000 {
        let now = allowed_at(&mut bench, t, 2000, 1000);
        let (before, s) = (state(t - 1), state(t));
        assert!(
            s.wire_k <= before.wire_k,
            "the wire bound only relaxes when off"
        );
        if s.mesh_k <= before.mesh_k {
            relaxing += 1;
            assert!(
                now >= last,
                "{now} ms at {t} < {last} ms at {} with both bounds relaxing",
                t - 1
            );
        } else if now < last {
            drops += 1;
            largest = largest.max(last - now);
        }
        last = now;
    }
    println!(
        "mesh-limited coil after a {on} ms pulse: {drops} one-ms steps where the on-time dropped \
         (by at most {largest} ms) while the mesh bound rose; {relaxing} steps with both relaxing"
    );
    assert!(relaxing > 3000, "{relaxing}");
    let settled = model.allowed_on_ms(model.settled(), 1.0, 1.0, 2000).0;
    assert!(
        last <= settled && last + 3 >= settled,
        "{last} vs {settled}"
    );
}

// ───────────────────────────── unusable provisioning ─────────────────────────────

#[test]
fn a_board_whose_provisioning_cannot_protect_its_coils_never_switches_on() {
    let mut coil = Config::PAPER_COIL;
    coil.conductance_uw_per_k = 0;
    let config = long_watchdog(Config::ATMEGA88PA.with_provisioning(coil));
    assert!(config.validate().is_err());
    let mut bench = Bench::<8>::session(config);
    assert!(bench.fw.thermal_model().is_none());
    let none = refused(ErrorCode::Overheat, LimitKind::WireTemperature, 1500, 0);
    assert_eq!(bench.request(0, &pulse(0, 10)), none);
    assert_eq!(bench.request(0, &closed_loop(0, 10, 1000)), none);
    let gait = short_wave(2, 1000, 100, Duty::FULL, Direction::Forward, Some(1));
    assert_eq!(bench.request(0, &Request::StartGait(gait)), Uplink::Ack);
    bench.run_deadlines(1100);
    assert!(bench.changes().is_empty());
    let trips: Vec<_> = bench
        .trips()
        .iter()
        .map(|t| (t.timestamp_ms, t.channel, t.reason))
        .collect();
    assert_eq!(
        trips,
        vec![
            (0, 0, TripReason::WireTemperature),
            (500, 1, TripReason::WireTemperature)
        ]
    );
}

// ───────────────────────────── (8) property test ─────────────────────────────

mod reference {
    //! An independent f64 recomputation of the firmware's bound model (2)–(3) of
    //! `meshworm_firmware::thermal` from the provisioning figures: `W` in closed form, `M` in
    //! closed form on each piece of the mesh drive `k·D(W)`, `D(W) = min(W + Λ, max(A_f − T_r,
    //! W))`, and the post-switch-off mesh peak found by golden-section search on each piece
    //! (no closed-form extremum).
    use meshworm_protocol::Provisioning;

    /// One stretch of a run with the mesh drive `u + v·e^{−αt}`: its start `(W, M)`, length.
    type Piece = ((f64, f64), f64, f64, f64);

    #[derive(Debug, Clone, Copy)]
    pub struct Coil {
        /// 1/τ, 1/τₘ (1/ms).
        alpha: f64,
        beta: f64,
        /// Θ, Λ, A_f − T_r (K; −∞ without a transformation), coupling k.
        theta: f64,
        pub latent: f64,
        finish: f64,
        coupling: f64,
        pub wire_max: f64,
        /// `None` without a mesh model.
        pub mesh_max: Option<f64>,
        /// PWM ripple per d·(1 − d) (K).
        ripple: f64,
    }

    impl Coil {
        pub fn new(p: &Provisioning) -> Coil {
            let c = f64::from(p.heat_capacity_uj_per_k) * 1e-6;
            let g = f64::from(p.conductance_uw_per_k) * 1e-6;
            let r = f64::from(
                p.resistance_martensite_mohm
                    .max(p.resistance_austenite_mohm),
            ) * 1e-3;
            let i = f64::from(p.drive_current_ma) * 1e-3;
            let mesh = p.mesh_coupling_permille > 0;
            let rated = f64::from(p.rated_ambient_dc) / 10.0;
            Coil {
                alpha: g / c / 1000.0,
                beta: if mesh {
                    1.0 / f64::from(p.mesh_time_constant_ms)
                } else {
                    0.0
                },
                theta: i * i * r / g,
                latent: f64::from(p.latent_heat_uj) * 1e-6 / c,
                finish: if p.latent_heat_uj == 0 {
                    f64::NEG_INFINITY
                } else {
                    f64::from(p.austenite_finish_dc) / 10.0 - rated
                },
                coupling: f64::from(p.mesh_coupling_permille) / 1000.0,
                wire_max: f64::from(p.wire_limit_dc) / 10.0 - rated - 0.5,
                mesh_max: mesh.then(|| f64::from(p.mesh_limit_dc) / 10.0 - rated - 0.5),
                ripple: if p.pwm_hz == 0 {
                    0.0
                } else {
                    i * i * r / (c * f64::from(p.pwm_hz))
                },
            }
        }

        pub fn ripple(&self, d: f64) -> f64 {
            self.ripple * d * (1.0 - d)
        }

        pub fn coupling(&self) -> f64 {
            self.coupling
        }

        /// The wire excess the mesh is driven by: `D(W)`.
        pub fn drive(&self, w: f64) -> f64 {
            (w + self.latent).min(self.finish.max(w))
        }

        fn w_at(&self, w0: f64, s: f64, t: f64) -> f64 {
            s + (w0 - s) * (-self.alpha * t).exp()
        }

        /// When `W` (from `w0` towards `s`) reaches `x`, if it does, after now.
        fn reaches(&self, w0: f64, s: f64, x: f64) -> Option<f64> {
            let ratio = (x - s) / (w0 - s);
            (x.is_finite() && ratio > 0.0 && ratio < 1.0)
                .then(|| -ratio.ln() / self.alpha)
                .filter(|&t| t > 1e-9)
        }

        /// `M` after `t` on a piece where the mesh drive is `u + v·e^{−αt}`, from `m0`:
        /// `M' = β(u + v·e^{−αt} − M)`.
        fn m_piece(&self, m0: f64, u: f64, v: f64, t: f64) -> f64 {
            let (a, b) = (self.alpha, self.beta);
            let (ea, eb) = ((-a * t).exp(), (-b * t).exp());
            let phi = if ((b - a) * t).abs() < 1e-7 {
                t * ea * (1.0 - 0.5 * (b - a) * t)
            } else {
                (ea - eb) / (b - a)
            };
            u + (m0 - u) * eb + b * v * phi
        }

        /// The pieces of a run of `dt` ms (∞ allowed) at heating rate `r` from `(w, m)`:
        /// `(start state, length, u, v)` each, with the state at the end.
        fn pieces(&self, (w, m): (f64, f64), r: f64, dt: f64) -> (Vec<Piece>, (f64, f64)) {
            let s = r * self.theta;
            let (mut w, mut m) = (w, m);
            let mut out = Vec::new();
            let mut done = 0.0;
            for _ in 0..4 {
                let left = dt - done;
                if left <= 0.0 {
                    break;
                }
                let next = [self.finish - self.latent, self.finish]
                    .into_iter()
                    .filter_map(|x| self.reaches(w, s, x))
                    .fold(f64::INFINITY, f64::min);
                let step = next.min(left);
                // the drive's piece: where W is in the middle of the step
                let mid = if step.is_finite() {
                    self.w_at(w, s, step / 2.0)
                } else {
                    self.w_at(w, s, 1.0 / self.alpha)
                };
                let (slope, offset) = if mid < self.finish - self.latent {
                    (1.0, self.latent)
                } else if mid <= self.finish {
                    (0.0, self.finish)
                } else {
                    (1.0, 0.0)
                };
                let u = self.coupling * (slope * s + offset);
                let v = self.coupling * slope * (w - s);
                out.push(((w, m), step, u, v));
                if step.is_infinite() {
                    return (out, (s, u));
                }
                m = self.m_piece(m, u, v, step);
                w = self.w_at(w, s, step);
                done += step;
            }
            (out, (w, m))
        }

        /// `(W, M)` after `dt` ms at heating rate `r` from `state`.
        pub fn evolve(&self, state: (f64, f64), r: f64, dt: f64) -> (f64, f64) {
            if dt <= 0.0 {
                return state;
            }
            if self.beta == 0.0 {
                return (self.w_at(state.0, r * self.theta, dt), state.1);
            }
            self.pieces(state, r, dt).1
        }

        /// The highest `M` reaches from `state` with the channel off from now on.
        pub fn mesh_peak_after_off(&self, state: (f64, f64)) -> f64 {
            if self.beta == 0.0 {
                return state.1;
            }
            let (pieces, (_, limit)) = self.pieces(state, 0.0, f64::INFINITY);
            let horizon = 80.0 / self.alpha.min(self.beta);
            let mut peak = state.1.max(limit);
            for ((_, m0), len, u, v) in pieces {
                let len = len.min(horizon);
                let at = |t: f64| self.m_piece(m0, u, v, t);
                let (mut a, mut b) = (0.0, len);
                let g = (5f64.sqrt() - 1.0) / 2.0;
                for _ in 0..200 {
                    let (x1, x2) = (b - g * (b - a), a + g * (b - a));
                    if at(x1) < at(x2) {
                        a = x1;
                    } else {
                        b = x2;
                    }
                }
                peak = peak.max(at(0.0)).max(at(len)).max(at(0.5 * (a + b)));
            }
            peak
        }
    }
}

mod property {
    //! Random request sequences (pulses, closed loops, gaits, `SetLimits` within the caps,
    //! `Hello`, warm resets) at random times against a board provisioned for a random coil.
    //! From the recorded gate edges alone, per channel:
    //!
    //! * the bound of the *real* history (cold at power-on, continued through every warm
    //!   reset, which the firmware cannot see) keeps `W` + PWM ripple within the wire limit
    //!   less the margin and `M` within the mesh limit less the margin at every ms a channel is
    //!   on, and at every switch-off (whoever caused it: end, cut, clip, `ChannelOff`, `Hello`,
    //!   watchdog, reset) the post-switch-off mesh peak stays within the mesh limit: the
    //!   firmware's admission criterion, recomputed;
    //! * the firmware's own bookkeeping (`thermal_bounds_c` after every step) matches the
    //!   recomputation restarted at the limits at each warm reset: never below it, and at
    //!   most 1 mK above (`f32` rounding up).
    use super::common::Bench;
    use super::reference::Coil;
    use meshworm_firmware::{Config, Millis};
    use meshworm_protocol::{
        ChannelSelect, ClosedLoopPulse, Direction, Duty, Gait, Limits, Provisioning, Pulse,
        Request, ResetCause,
    };
    use proptest::prelude::*;

    /// Case count: `PROPTEST_CASES` if set, else a modest default for the normal test run.
    fn cases() -> u32 {
        std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(256)
    }

    /// NiTi wire in still air, scaled from the paper's 100 µm Flexinol (126 Ω/m, ρc = 5.40
    /// MJ/(m³·K), 24.2 kJ/kg latent): R' ∝ 1/d², C ∝ d², G ∝ d.
    fn provisioning() -> impl Strategy<Value = Provisioning> {
        (
            (50f64.ln()..5000f64.ln()),
            (25f64.ln()..500f64.ln()),
            0.1f64..1.0,
            80f64..200.0,
            (1100i16..2000, 150i16..450, 600i16..1000),
            prop_oneof![1 => Just(0u16), 4 => 100u16..=1000],
            (300u32..10_000, 0.0f64..1.0),
            prop_oneof![Just(0u16), Just(1000), Just(20_000)],
            1.0f64..1.3,
        )
            .prop_map(
                |(ln_i, ln_d, length, h, (wire, rated, finish), k, (tau_m, mesh_frac), pwm, ar)| {
                    let d = ln_d.exp() * 1e-6;
                    let area = std::f64::consts::PI * d * d / 4.0;
                    let r_m = 126.0 * (100e-6 / d).powi(2) * length; // Ω
                    let c = 6450.0 * 837.0 * area * length; // J/K
                    let g = h * std::f64::consts::PI * d * length; // W/K
                    let latent = 6450.0 * 24_200.0 * area * length; // J
                    let latent_k = latent / c;
                    // the mesh limit: above where a settled coil's bound rests (k·Λ), and
                    // anywhere up to k times the wire's allowed excess, so that it binds often
                    let coupling = f64::from(k) / 1000.0;
                    let mesh_floor = rated + 5 + (coupling * latent_k * 10.0) as i16;
                    let mesh_room = (mesh_frac * coupling * f64::from(wire - rated)) as i16;
                    Provisioning {
                        drive_current_ma: ln_i.exp() as u16,
                        resistance_martensite_mohm: (r_m * 1000.0) as u32,
                        resistance_austenite_mohm: (r_m * ar * 1000.0) as u32,
                        heat_capacity_uj_per_k: (c * 1e6) as u32,
                        conductance_uw_per_k: (g * 1e6) as u32,
                        latent_heat_uj: (latent * 1e6) as u32,
                        austenite_finish_dc: finish.min(wire),
                        wire_limit_dc: wire,
                        rated_ambient_dc: rated,
                        mesh_coupling_permille: k,
                        mesh_time_constant_ms: tau_m,
                        mesh_limit_dc: mesh_floor + mesh_room,
                        pwm_hz: pwm,
                        // the independent recomputation below is the lag model (no node
                        // feedback); the feedback is checked against an integration in the
                        // thermal module's unit tests
                        mesh_contact_uw_per_k: 0,
                    }
                },
            )
    }

    #[derive(Debug, Clone)]
    enum Op {
        Pulse(Pulse),
        ClosedLoop(ClosedLoopPulse),
        Gait(Gait),
        StopGait,
        AllOff,
        SetLimits(Limits),
        WarmReset(ResetCause),
        Hello,
    }

    fn duty() -> impl Strategy<Value = Duty> {
        prop_oneof![2 => Just(1000u16), 1 => 1u16..=1000]
            .prop_map(|p| Duty::from_permille(p).unwrap())
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            8 => (0u8..5, prop_oneof![3 => 1u16..400, 1 => 1u16..=2000], duty())
                .prop_map(|(channel, duration_ms, duty)| Op::Pulse(Pulse { channel, duration_ms, duty })),
            2 => (0u8..5, 1u16..=2000, duty()).prop_map(|(channel, max_on_ms, duty)| {
                // the hall reading never moves: the loop runs to its cut or its time cap
                Op::ClosedLoop(ClosedLoopPulse { channel, target_counts: 1000, max_on_ms, duty })
            }),
            2 => (1u8..=2, 1u8..=2, 1u8..=5, 200u16..3000, 5u16..600, duty(), prop::option::of(1u16..4))
                .prop_map(|(waves, wave_length, segments, period_ms, pulse_ms, duty, cycles)| {
                    Op::Gait(Gait { waves, wave_length, segments, period_ms, pulse_ms, duty, direction: Direction::Forward, cycles })
                }),
            1 => Just(Op::StopGait),
            1 => Just(Op::AllOff),
            2 => (0u16..=2000, prop_oneof![Just(u16::MAX), 0u16..2000], 0u16..300, 0u8..=3, 1u16..=1000)
                .prop_map(|(max_on_ms, heat_budget_ms, min_cooldown_ms, max_channels_on, duty)| {
                    Op::SetLimits(Limits {
                        max_on_ms,
                        heat_budget_ms,
                        min_cooldown_ms,
                        max_channels_on,
                        watchdog_ms: 5000,
                        max_duty: Duty::from_permille(duty).unwrap(),
                    })
                }),
            1 => prop_oneof![Just(ResetCause::BrownOut), Just(ResetCause::Watchdog), Just(ResetCause::External)]
                .prop_map(Op::WarmReset),
            1 => Just(Op::Hello),
        ]
    }

    fn request(op: &Op) -> Option<Request> {
        Some(match op {
            Op::Pulse(p) => Request::Pulse(*p),
            Op::ClosedLoop(c) => Request::ClosedLoopPulse(*c),
            Op::Gait(g) => Request::StartGait(*g),
            Op::StopGait => Request::StopGait,
            Op::AllOff => Request::ChannelOff(ChannelSelect::All),
            Op::SetLimits(l) => Request::SetLimits(*l),
            Op::Hello => super::common::hello(),
            Op::WarmReset(_) => return None,
        })
    }

    /// Channels the sequences use.
    const CHANNELS: usize = 5;
    /// Absolute tolerance of the comparisons (K): the firmware stores its bounds as `f32`
    /// rounded up, so it may only be above this recomputation, by rounding.
    const TOL: f64 = 1e-5;

    /// The gate history of one channel: `(index among all changes, tick, permille)`.
    fn history(bench: &Bench<8>, channel: usize) -> Vec<(usize, u32, u16)> {
        bench
            .changes()
            .iter()
            .enumerate()
            .filter(|(_, c)| c.channel == channel)
            .map(|(i, c)| (i, c.tick, c.duty))
            .collect()
    }

    /// A moment of the run: its tick, how many gate changes had been recorded by then, and
    /// the index of the step (request or reset) it belongs to.
    type Moment = (u32, usize, usize);

    /// Checks one channel's history against the reference and returns how many pulses it
    /// checked; `resets`: warm resets; `samples`: the firmware's bounds `(wire, mesh)`, K above
    /// the rated ambient.
    fn check_channel(
        coil: &Coil,
        edges: &[(usize, u32, u16)],
        resets: &[Moment],
        samples: &[(Moment, (f64, f64))],
        end: u32,
    ) -> Result<usize, TestCaseError> {
        let mesh_max = coil.mesh_max.unwrap_or(f64::INFINITY);
        // (b): the bound of the real history, through every reset
        let cold = (-coil.latent, 0.0);
        let mut real = cold;
        // (a): what the firmware itself computes: reset to its limits at a warm reset
        let at_limits = (coil.wire_max, coil.mesh_max.unwrap_or(0.0));
        let mut own = cold;
        let mut t_last = 0u32;
        let mut level = 0u16;
        let mut on_since = None;
        let mut pulses = 0;
        // events in the order they happened: by tick, then by the gate changes before them
        // (a change with index n happened before a reset or sample that saw n + 1 changes)
        // and, at the same moment, a step's reset before its sample, steps in order
        let mut events: Vec<((u32, usize, usize), u8, usize)> = Vec::new();
        events.extend(
            resets
                .iter()
                .map(|&(t, n, step)| ((t, 2 * n, 2 * step), 0, 0)),
        );
        events.extend(
            edges
                .iter()
                .enumerate()
                .map(|(i, e)| ((e.1, 2 * e.0 + 1, 0), 1, i)),
        );
        events.extend(
            samples
                .iter()
                .enumerate()
                .map(|(i, s)| ((s.0.0, 2 * s.0.1, 2 * s.0.2 + 1), 2, i)),
        );
        events.push(((end, usize::MAX, 0), 3, 0));
        events.sort_by_key(|e| e.0);
        for ((t, _, _), kind, i) in events {
            let r = f64::from(level) / 1000.0;
            // every ms of an on-interval: both bounds within their limits
            if level > 0 {
                let mut step = real;
                for k in t_last + 1..=t {
                    step = coil.evolve(step, r, 1.0);
                    let (w, m) = step;
                    prop_assert!(
                        w + coil.ripple(r) <= coil.wire_max + TOL,
                        "wire bound {w:.4} K > {:.4} K at {k} (on since {on_since:?})",
                        coil.wire_max
                    );
                    prop_assert!(
                        m <= mesh_max + TOL,
                        "mesh bound {m:.4} K > {mesh_max:.4} K at {k} (on since {on_since:?})"
                    );
                }
            }
            real = coil.evolve(real, r, f64::from(t - t_last));
            own = coil.evolve(own, r, f64::from(t - t_last));
            t_last = t;
            match kind {
                0 => own = at_limits,
                1 => {
                    let new = edges[i].2;
                    if level > 0 && new == 0 {
                        // the switch-off: the firmware's own admission criterion, recomputed
                        let d = f64::from(level) / 1000.0;
                        let ripple = coil.ripple(d);
                        prop_assert!(
                            real.0 + ripple <= coil.wire_max + TOL,
                            "pulse from {on_since:?} to {t}: wire bound {:.4} + ripple {ripple:.4} K > {:.4} K",
                            real.0,
                            coil.wire_max
                        );
                        let peak =
                            coil.mesh_peak_after_off((real.0, real.1 + coil.coupling() * ripple));
                        prop_assert!(
                            peak <= mesh_max + TOL,
                            "pulse from {on_since:?} to {t}: mesh peak {peak:.4} K > {mesh_max:.4} K"
                        );
                        pulses += 1;
                        on_since = None;
                    } else if level == 0 && new > 0 {
                        on_since = Some(t);
                    } else {
                        prop_assert!(false, "unexpected change {level} → {new} at {t}");
                    }
                    level = new;
                }
                2 => {
                    // the firmware's bookkeeping matches the recomputation from its pins (it
                    // reports the wire bound as D(W))
                    let (fw_w, fw_m) = samples[i].1;
                    let own_w = coil.drive(own.0);
                    prop_assert!(
                        fw_w >= own_w - TOL && fw_w <= own_w + 1e-3,
                        "wire bound at {t}: firmware {fw_w} K, recomputed {own_w} K"
                    );
                    if coil.mesh_max.is_some() {
                        prop_assert!(
                            fw_m >= own.1 - TOL && fw_m <= own.1 + 1e-3,
                            "mesh bound at {t}: firmware {fw_m} K, recomputed {} K",
                            own.1
                        );
                    }
                }
                _ => {}
            }
        }
        Ok(pulses)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

        /// Random requests, warm resets and limits against a board with a random coil: the
        /// bounds recomputed from the gate pins never pass the provisioned limits.
        #[test]
        fn admission_keeps_the_recomputed_bounds_within_the_limits(
            provisioning in provisioning(),
            ops in prop::collection::vec((prop_oneof![3 => 0u32..50, 4 => 0u32..800, 1 => 0u32..4000], op()), 1..60),
        ) {
            let mut limits = Config::ATMEGA88PA_LIMITS;
            limits.watchdog_ms = 5000;
            let config = Config::ATMEGA88PA.with_provisioning(provisioning).with_limits(limits);
            prop_assume!(config.validate().is_ok());
            let coil = Coil::new(&provisioning);
            let mut bench = Bench::<8>::session(config);
            let mut t = 0u32;
            let mut resets = Vec::new();
            let mut samples: Vec<Vec<(Moment, (f64, f64))>> = vec![Vec::new(); CHANNELS];
            let rated = f64::from(provisioning.rated_ambient_dc) / 10.0;
            for (step, (dt, op)) in ops.iter().enumerate() {
                bench.run_deadlines(t + dt);
                t += dt;
                match request(op) {
                    Some(request) => {
                        bench.request(t, &request);
                    }
                    None => {
                        let Op::WarmReset(cause) = op else { unreachable!() };
                        resets.push((t, bench.changes().len(), step));
                        bench.reset(t, *cause);
                        bench.request(t, &super::common::hello());
                    }
                }
                let seen = bench.changes().len();
                for (channel, samples) in samples.iter_mut().enumerate() {
                    let (w, m) = bench.fw.thermal_bounds_c(u8::try_from(channel).unwrap(), Millis(t)).unwrap();
                    samples.push(((t, seen, step), (w - rated, m - rated)));
                }
            }
            // let everything end (gaits stop with the watchdog at the latest)
            bench.run_deadlines(t + 12_000);
            let end = t + 12_000;
            prop_assert_eq!(bench.fw.channels_on(), 0);
            for (channel, samples) in samples.iter().enumerate() {
                check_channel(&coil, &history(&bench, channel), &resets, samples, end)?;
            }
        }
    }
}
