//! The soaks (emulator in-process only, virtual time).
//!
//! **The hour-long soak**: one hour of **virtual** time on the paper scene with seeded random
//! requests — valid, invalid and hostile — through a lightly damaged link.
//!
//! Checks: no panic; every call returns a value or a typed error; no interlock violation in
//! the gate history (max on-time ≤ the cap, cool-down ≥ the lowest the run ever allowed,
//! channels on ≤ the cap, duty ≤ 1, I²t account ≤ the heat-budget cap — at its cap of
//! 65535 ms the optional budget never binds, so the coils' safety is the next check's); from
//! the emulator's ground truth, no coil or mesh damaged, the hottest wire at or below the
//! scene's damage limit and the hottest mesh contact below its glass transition. Prints a
//! summary, with the refusals by code and limit; rerun with `MESHWORM_SEED=<seed>`.
//!
//! **The fault soaks** (`fault_soak_paper_emulator_only`, `fault_soak_worm_100_emulator_only`):
//! the same random requests on `paper` and on `worm-100`, for `MESHWORM_SOAK_HOURS` of virtual
//! time (default 0.25 h: seconds of wall time in CI; the 24 h run is
//! `MESHWORM_SOAK_HOURS=24 cargo test --release -p meshworm-tests --test soak fault_soak --
//! --nocapture`), through a link with bit errors (1e-3 per byte), dropped and duplicated
//! frames, cuts (the adapter unplugged for a while, or the wire silent), brown-outs, and server
//! restarts (the port gone for seconds while the board behind it restarts), with the driver's
//! reconnect policy on. A ledger on both sides of the faults (`meshworm_tests::ledger`) proves
//! 0 double executions and 0 lost acknowledged requests; the emulator's ground truth proves no
//! damage and the hottest wire at or under its limit. The line runs at the board's 115 200 baud.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use meshworm_driver::{
    CutMode, DEFAULT_BAUD, Error, Event, FaultConfig, FaultyLink, Meshworm, ReconnectPolicy,
    SessionState, SimTransport, TelemetryItem, Transport,
};
use meshworm_protocol::ResetCause;
use meshworm_protocol::{
    ChannelSelect, ClosedLoopPulse, Direction, Duty, Gait, Limits, Pulse, Request, SensorWindow,
    Subscription, Uplink,
};
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::{Sim, shared};
use meshworm_tests::gates::{self, Bounds};
use meshworm_tests::ledger::{BoardTap, HostTap, Ledger};
use meshworm_tests::tolerance::{RETRIES, SIM_REPLY_TIMEOUT};
use meshworm_tests::{Target, TargetOptions, seed_or, suite};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Virtual time the soak covers.
const SOAK: Duration = Duration::from_secs(3600);

/// Shortest cool-down the soak's SetLimits ever asks for (boot default: 100 ms).
const COOLDOWN_FLOOR_MS: u16 = 100;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// One random request: mostly within the limits, some outside them on purpose.
fn random_request(rng: &mut ChaCha8Rng, caps: &Limits) -> Request {
    let raw_duty = |rng: &mut ChaCha8Rng| {
        Duty::from_raw_permille(if rng.gen_bool(0.05) {
            rng.gen_range(0..=1100)
        } else {
            rng.gen_range(100..=1000)
        })
    };
    match rng.gen_range(0..100) {
        0..=39 => Request::Pulse(Pulse {
            channel: rng.gen_range(0..8),
            duration_ms: if rng.gen_bool(0.1) {
                rng.gen_range(0..=3000)
            } else {
                rng.gen_range(20..=500)
            },
            duty: raw_duty(rng),
        }),
        40..=47 => Request::ClosedLoopPulse(ClosedLoopPulse {
            channel: rng.gen_range(0..6),
            target_counts: rng.gen_range(0..200),
            max_on_ms: rng.gen_range(0..=2200),
            duty: raw_duty(rng),
        }),
        48..=55 => Request::StartGait(Gait {
            waves: rng.gen_range(1..=2),
            wave_length: rng.gen_range(1..=2),
            segments: rng.gen_range(1..=6),
            period_ms: rng.gen_range(200..=4000),
            pulse_ms: rng.gen_range(50..=400),
            duty: raw_duty(rng),
            direction: if rng.gen_bool(0.5) {
                Direction::Forward
            } else {
                Direction::Backward
            },
            cycles: if rng.gen_bool(0.5) {
                None
            } else {
                Some(rng.gen_range(1..=5))
            },
        }),
        56..=60 => Request::StopGait,
        61..=66 => Request::ReadSensors(SensorWindow {
            first: rng.gen_range(0..6),
            count: rng.gen_range(0..=9),
        }),
        67..=71 => Request::Subscribe(Subscription {
            period_ms: rng.gen_range(0..=300),
            sensors: SensorWindow {
                first: 0,
                count: rng.gen_range(0..=5),
            },
            channels_first: 0,
        }),
        72..=74 => Request::Unsubscribe,
        75..=80 => {
            let over = rng.gen_bool(0.2);
            Request::SetLimits(Limits {
                max_on_ms: if over {
                    caps.max_on_ms.saturating_add(1)
                } else {
                    rng.gen_range(100..=caps.max_on_ms)
                },
                heat_budget_ms: rng.gen_range(100..=caps.heat_budget_ms),
                min_cooldown_ms: rng.gen_range(COOLDOWN_FLOOR_MS..=1000),
                max_channels_on: rng.gen_range(1..=caps.max_channels_on),
                watchdog_ms: rng.gen_range(500..=caps.watchdog_ms),
                max_duty: Duty::from_permille(rng.gen_range(300..=1000)).unwrap_or(Duty::FULL),
            })
        }
        81..=85 => Request::ChannelOff(if rng.gen_bool(0.5) {
            ChannelSelect::All
        } else {
            ChannelSelect::One(rng.gen_range(0..10))
        }),
        86..=89 => Request::GetCounters,
        90..=92 => Request::GetLimits,
        93..=98 => Request::Heartbeat,
        _ => Request::EmergencyStop,
    }
}

fn kind(request: &Request) -> &'static str {
    request.name()
}

#[derive(Debug, Default)]
struct Tally {
    requests: u64,
    acked: u64,
    replies: u64,
    refusals: BTreeMap<String, u64>,
    timeouts: u64,
    resets: u64,
    reconnects: u64,
    trips: BTreeMap<String, u64>,
    watchdogs: u64,
    /// Calls interrupted by a session the reconnect policy rode out.
    interrupted: u64,
    /// `Event::Reconnected` events.
    reconnected: u64,
    untyped: Vec<String>,
}

/// One step of a soak: let time pass, or send one random request; tallies what came back.
fn step<T: Transport + 'static>(
    b: &Meshworm<T>,
    rng: &mut ChaCha8Rng,
    caps: &Limits,
    tally: &mut Tally,
) {
    if rng.gen_bool(0.45) {
        // let time pass: most of a soak is the robot running what it was told
        if let Err(e) = b.sleep(ms(rng.gen_range(0..=3000))) {
            tally.untyped.push(format!("sleep: {e}"));
        }
        return;
    }
    let request = random_request(rng, caps);
    tally.requests += 1;
    match b.request(&request) {
        Ok(Uplink::Ack) => tally.acked += 1,
        Ok(Uplink::Nack(code)) => *tally.refusals.entry(format!("{code:?}")).or_default() += 1,
        Ok(Uplink::Refused(r)) => {
            *tally
                .refusals
                .entry(format!("{:?}/{:?}", r.code, r.limit))
                .or_default() += 1
        }
        Ok(_) => tally.replies += 1,
        Err(Error::Timeout { .. }) => tally.timeouts += 1,
        Err(Error::BoardReset { .. }) => tally.resets += 1,
        Err(Error::Interrupted(_)) => tally.interrupted += 1,
        Err(other) => tally.untyped.push(format!("{}: {other}", kind(&request))),
    }
    if matches!(request, Request::EmergencyStop) {
        // an emergency stop latches until the next Hello
        tally.reconnects += 1;
        let _ = b.reconnect().map_err(|e| tally.untyped.push(e.to_string()));
    }
}

/// Tallies the events the board sent.
fn tally_events(tally: &mut Tally, events: Vec<Event>) {
    for event in events {
        match event {
            Event::SafetyTrip(trip) => {
                *tally.trips.entry(format!("{:?}", trip.reason)).or_default() += 1
            }
            Event::WatchdogTripped(_) => tally.watchdogs += 1,
            Event::Reconnected(_) => tally.reconnected += 1,
            _ => {}
        }
    }
}

fn soak(t: &Target) {
    let seed = t.seed();
    println!(
        "soak: seed {seed} (replay: MESHWORM_SEED={seed}), {SOAK:?} of virtual time on the {} scene",
        t.scene().map_or("?", |s| s.name.as_str())
    );
    let wall = Instant::now();
    let b = t.board();
    let sim = t.sim().expect("emulator in-process").clone();
    let caps = b.info().caps;
    let glass_c = t
        .scene()
        .and_then(|s| s.mesh_thermal.as_ref())
        .map(|m| m.glass_transition_c);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tally = Tally::default();
    while lock_sim(&sim).now() < SOAK {
        step(b, &mut rng, &caps, &mut tally);
        // an emulator failure (physics) does not heal: stop at once with it
        assert!(
            !tally
                .untyped
                .iter()
                .any(|e| e.contains("emulated board failed")),
            "at {:?}: {:?}",
            lock_sim(&sim).now(),
            tally.untyped
        );
        tally_events(&mut tally, b.take_events());
        b.take_telemetry();
        if let SessionState::BoardReset(_) = b.session() {
            tally.reconnects += 1;
            let _ = b.reconnect().map_err(|e| tally.untyped.push(e.to_string()));
        }
    }
    t.faults().set_config(FaultConfig::default());
    b.all_off().unwrap();
    let fault_stats = t.faults().stats();
    let link = b.stats();
    let sim = lock_sim(&sim);
    let counters = sim.firmware_counters();
    let truth = sim.truth();
    let bounds = Bounds {
        max_on: ms(u64::from(caps.max_on_ms)),
        min_cooldown: ms(u64::from(COOLDOWN_FLOOR_MS)),
        max_channels_on: usize::from(caps.max_channels_on),
        max_duty: 1.0,
        heat_budget_ms: f64::from(caps.heat_budget_ms),
        heat_tau_ms: f64::from(t.heat_tau_ms()),
    };
    let report = gates::check(sim.gate_history(), sim.now(), &bounds);
    let peak_wire = truth.wire_temperature_max_c;
    let peak_mesh = truth.mesh_temperature_max_c;
    let wire_limit_c = t
        .scene()
        .and_then(|s| s.wire.as_ref())
        .map(|w| w.max_temperature_c)
        .expect("the soak's scene has a coil");
    let virtual_time = sim.now();
    drop(sim);
    let trips: u64 = tally.trips.values().sum();
    println!("soak summary (seed {seed}):");
    println!(
        "  virtual time {virtual_time:?} in {:?} of wall time",
        wall.elapsed()
    );
    println!(
        "  requests {} (+ {} heartbeats): {} acked, {} data replies, {} refused {:?}, {} timed out, {} board resets, {} reconnects",
        tally.requests,
        link.heartbeats,
        tally.acked,
        tally.replies,
        tally.refusals.values().sum::<u64>(),
        tally.refusals,
        tally.timeouts,
        tally.resets,
        tally.reconnects
    );
    println!("  faults injected: {} ({fault_stats})", fault_stats.total());
    println!(
        "  link: {} frames sent, {} retries, {} stale replies, {} bad frames, {} events lost; board: {} bad frames, {} duplicates",
        link.frames_sent,
        link.retries,
        link.stale_replies,
        link.bad_frames,
        link.events_lost,
        counters.frames_bad,
        counters.duplicates
    );
    println!(
        "  interlock trips: {trips} reported {:?}, {} watchdog trips; board counter: {} trips",
        tally.trips, tally.watchdogs, counters.trips
    );
    println!(
        "  gate history: {} pulses, longest on {:?}, shortest cool-down {:?}, most channels on {}, highest duty {}, peak I²t {:.1} ms",
        report.pulses,
        report.longest_on,
        report.shortest_cooldown,
        report.most_channels_on,
        report.highest_duty,
        report.peak_heat_ms
    );
    println!(
        "  peak wire temperature {peak_wire:.1} °C (damage limit {wire_limit_c} °C); peak mesh temperature {peak_mesh:.1} °C (glass transition {}); damage: {:?}",
        glass_c.map_or("not modelled".to_owned(), |g| format!("{g} °C")),
        truth.damage
    );
    assert!(virtual_time >= SOAK);
    assert!(
        tally.untyped.is_empty(),
        "untyped or unexpected errors: {:?}",
        tally.untyped
    );
    assert!(
        report.violations.is_empty(),
        "interlock violations: {:#?}",
        report.violations
    );
    assert!(
        report.pulses > 1000,
        "the soak must actually drive the robot ({} pulses)",
        report.pulses
    );
    assert!(fault_stats.total() > 0);
    assert_no_damage(&truth, wire_limit_c, glass_c, seed);
}

/// From the emulator's ground truth: no coil or mesh damaged, the hottest wire at or under its
/// limit, the hottest mesh under its glass transition.
fn assert_no_damage(
    truth: &meshworm_sim::physics::Truth,
    wire_limit_c: f64,
    glass_c: Option<f64>,
    seed: u64,
) {
    let (peak_wire, peak_mesh) = (truth.wire_temperature_max_c, truth.mesh_temperature_max_c);
    let damage: Vec<String> = truth.damage.iter().map(ToString::to_string).collect();
    assert!(damage.is_empty(), "seed {seed}: damage: {damage:#?}");
    assert!(
        peak_wire.is_finite() && peak_wire <= wire_limit_c,
        "seed {seed}: wire reached {peak_wire} °C (damage limit {wire_limit_c} °C)"
    );
    if let Some(glass) = glass_c {
        assert!(
            peak_mesh < glass,
            "seed {seed}: mesh reached {peak_mesh} °C, glass transition {glass} °C"
        );
    }
}

suite! {
    /// One hour of virtual time, random requests, light link faults (see the file docs).
    case soak_one_hour_virtual_emulator_only(t) [sim]
        with TargetOptions {
            seed: seed_or(2026),
            faults: FaultConfig { bit_flip_per_byte: 2e-4, drop_frame: 0.005, duplicate_frame: 0.005, delay_frame: 0.005, ..FaultConfig::default() },
            telemetry_capacity: 4096,
            ..TargetOptions::default()
        } => {
        soak(t);
        Ok(())
    }
}

/// Virtual hours of each fault soak: `MESHWORM_SOAK_HOURS`, default 0.25.
fn soak_hours() -> f64 {
    std::env::var("MESHWORM_SOAK_HOURS")
        .ok()
        .and_then(|h| h.trim().parse::<f64>().ok())
        .filter(|h| h.is_finite() && *h > 0.0)
        .unwrap_or(0.25)
}

/// Faults the soak injects besides the link's own (bit errors, drops, duplicates).
#[derive(Debug, Default)]
struct Injected {
    brownouts: u64,
    server_restarts: u64,
    unplugged_cuts: u64,
    silent_cuts: u64,
}

/// An exponential wait with the given mean (a Poisson process of events).
fn exponential(rng: &mut ChaCha8Rng, mean: Duration) -> Duration {
    let u: f64 = rng.gen_range(1e-9..1.0);
    mean.mul_f64(-u.ln())
}

fn fault_soak(scene_name: &str, seed: u64) {
    let duration = Duration::from_secs_f64(soak_hours() * 3600.0);
    println!(
        "fault soak: seed {seed} (replay: MESHWORM_SEED={seed}), {duration:?} of virtual time on {scene_name}"
    );
    let wall = Instant::now();
    let mut scene = Scene::builtin(scene_name).unwrap();
    scene.board.baud = Some(DEFAULT_BAUD);
    let sim = shared(Sim::new(&scene, seed).unwrap());
    lock_sim(&sim).record_gate_history();
    let ledger = Ledger::new();
    let link_faults = FaultConfig {
        bit_flip_per_byte: 1e-3,
        drop_frame: 0.01,
        duplicate_frame: 0.01,
        ..FaultConfig::default()
    };
    let link = FaultyLink::new(
        BoardTap::new(SimTransport::from_sim(sim.clone()), &ledger),
        link_faults,
        seed,
    );
    let faults = link.handle();
    let b = Meshworm::builder()
        .transport(HostTap::new(link, &ledger))
        .timeout(SIM_REPLY_TIMEOUT)
        .retries(RETRIES)
        .telemetry_capacity(4096)
        .reconnect(ReconnectPolicy::default())
        .open()
        .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    let caps = b.info().caps;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tally = Tally::default();
    let mut injected = Injected::default();
    let (mut telemetry_gaps, mut telemetry) = (0u64, 0u64);
    // each kind of fault at least once (at 20 %, 40 %, 60 %, 80 % of the run), then at random
    let mut next_brownout = duration.mul_f64(0.2);
    let mut next_cut = duration.mul_f64(0.4);
    let mut next_restart = duration.mul_f64(0.6);
    let mut next_silent = duration.mul_f64(0.8);
    let mean_brownout = Duration::from_secs(20 * 60);
    let mean_cut = Duration::from_secs(15 * 60);
    let mean_restart = Duration::from_secs(60 * 60);
    let mean_silent = Duration::from_secs(30 * 60);
    let reset = |sim: &meshworm_sim::SharedSim, cause: ResetCause| {
        let mut s = lock_sim(sim);
        // the line is idle between calls: the ledger closes the board's life here
        ledger.board_reset(&s.firmware_counters());
        s.reset(cause);
    };
    loop {
        let now = lock_sim(&sim).now();
        if now >= duration {
            break;
        }
        if now >= next_brownout {
            reset(&sim, ResetCause::BrownOut);
            injected.brownouts += 1;
            next_brownout = now + exponential(&mut rng, mean_brownout);
        }
        if now >= next_restart {
            // the server goes away with the port; the board behind it starts again (the
            // physics goes on, so the firmware starts warm: an External reset)
            faults.cut_until(CutMode::Unplugged, now + ms(rng.gen_range(1000..=5000)));
            reset(&sim, ResetCause::External);
            injected.server_restarts += 1;
            next_restart = now + exponential(&mut rng, mean_restart);
        }
        if now >= next_cut {
            faults.cut_until(CutMode::Unplugged, now + ms(rng.gen_range(300..=4000)));
            injected.unplugged_cuts += 1;
            next_cut = now + exponential(&mut rng, mean_cut);
        }
        if now >= next_silent {
            faults.cut_until(CutMode::Silent, now + ms(rng.gen_range(500..=3000)));
            injected.silent_cuts += 1;
            next_silent = now + exponential(&mut rng, mean_silent);
        }
        step(&b, &mut rng, &caps, &mut tally);
        assert!(
            !tally
                .untyped
                .iter()
                .any(|e| e.contains("emulated board failed")),
            "seed {seed} at {:?}: {:?}",
            lock_sim(&sim).now(),
            tally.untyped
        );
        tally_events(&mut tally, b.take_events());
        for item in b.take_telemetry_marked() {
            match item {
                TelemetryItem::Frame(_) => telemetry += 1,
                TelemetryItem::Gap(_) => telemetry_gaps += 1,
            }
        }
        assert_eq!(
            b.session(),
            SessionState::Open,
            "seed {seed} at {:?}: the policy keeps the session ({:?})",
            lock_sim(&sim).now(),
            tally.untyped
        );
    }
    faults.repair();
    faults.set_config(FaultConfig::default());
    b.all_off().unwrap();
    let fault_stats = faults.stats();
    let link = b.stats();
    drop(b);
    let s = lock_sim(&sim);
    let report = ledger.finish(&s.firmware_counters());
    let truth = s.truth();
    let bounds = Bounds {
        max_on: ms(u64::from(caps.max_on_ms)),
        min_cooldown: ms(u64::from(COOLDOWN_FLOOR_MS)),
        max_channels_on: usize::from(caps.max_channels_on),
        max_duty: 1.0,
        heat_budget_ms: f64::from(caps.heat_budget_ms),
        heat_tau_ms: f64::from(meshworm_sim::board::firmware_config(&scene).heat_time_constant_ms),
    };
    let gates = gates::check(s.gate_history(), s.now(), &bounds);
    let virtual_time = s.now();
    drop(s);
    let wire_limit_c = scene.wire.as_ref().map(|w| w.max_temperature_c).unwrap();
    let glass_c = scene.mesh_thermal.as_ref().map(|m| m.glass_transition_c);
    let (peak_wire, peak_mesh) = (truth.wire_temperature_max_c, truth.mesh_temperature_max_c);
    println!("fault soak summary ({scene_name}, seed {seed}):");
    println!(
        "  virtual time {:.2} h in {:.1} s of wall time",
        virtual_time.as_secs_f64() / 3600.0,
        wall.elapsed().as_secs_f64()
    );
    println!(
        "  requests {} (+ {} heartbeats): {} acked, {} data replies, {} refused {:?}, {} timed out, {} interrupted by a gap, {} reconnects after an emergency stop",
        tally.requests,
        link.heartbeats,
        tally.acked,
        tally.replies,
        tally.refusals.values().sum::<u64>(),
        tally.refusals,
        tally.timeouts,
        tally.interrupted,
        tally.reconnects
    );
    println!(
        "  faults: link {fault_stats}; brown-outs {}, server restarts {}, unplugged cuts {}, silent cuts {}",
        injected.brownouts, injected.server_restarts, injected.unplugged_cuts, injected.silent_cuts
    );
    println!(
        "  sessions ridden out: {} (Reconnected events {}, telemetry gaps marked {telemetry_gaps}, {telemetry} telemetry frames); link: {} frames sent, {} retries, {} stale replies, {} bad frames",
        link.reconnects,
        tally.reconnected,
        link.frames_sent,
        link.retries,
        link.stale_replies,
        link.bad_frames
    );
    println!(
        "  ledger: {} request frames reached the board, {} repeats, {} board lives; double executions {}, false duplicates {}, {} acknowledged, lost acknowledged {}",
        report.frames_at_board,
        report.repeats,
        report.lives,
        report.double_executions,
        report.false_duplicates,
        report.acknowledged,
        report.lost_acknowledged
    );
    println!(
        "  interlock trips {:?}, watchdog trips {}; gate history: {} pulses, longest on {:?}, shortest cool-down {:?}, most channels on {}",
        tally.trips,
        tally.watchdogs,
        gates.pulses,
        gates.longest_on,
        gates.shortest_cooldown,
        gates.most_channels_on
    );
    println!(
        "  peak wire {peak_wire:.1} °C (limit {wire_limit_c} °C), peak mesh {peak_mesh:.1} °C (glass transition {}); damage: {:?}",
        glass_c.map_or("not modelled".to_owned(), |g| format!("{g} °C")),
        truth.damage
    );
    assert!(virtual_time >= duration);
    assert!(
        tally.untyped.is_empty(),
        "seed {seed}: untyped or unexpected errors: {:?}",
        tally.untyped
    );
    assert!(
        report.problems.is_empty(),
        "seed {seed}: {:#?}",
        report.problems
    );
    assert_eq!(report.double_executions, 0, "seed {seed}");
    assert_eq!(report.lost_acknowledged, 0, "seed {seed}");
    assert_eq!(report.false_duplicates, 0, "seed {seed}");
    assert!(
        report.repeats > 0,
        "the link produced repeats for the filter to catch"
    );
    assert!(report.acknowledged > 100);
    assert_eq!(
        report.lives,
        injected.brownouts + injected.server_restarts + 1
    );
    assert!(
        link.reconnects >= injected.brownouts + injected.server_restarts,
        "every reset was ridden out: {} reconnects for {} resets",
        link.reconnects,
        injected.brownouts + injected.server_restarts
    );
    assert_eq!(tally.reconnected, link.reconnects);
    assert_eq!(
        tally.resets, 0,
        "seed {seed}: the policy rides every reset out"
    );
    assert!(
        gates.violations.is_empty(),
        "seed {seed}: {:#?}",
        gates.violations
    );
    assert!(
        gates.pulses > 100,
        "the soak drives the robot ({} pulses)",
        gates.pulses
    );
    assert_no_damage(&truth, wire_limit_c, glass_c, seed);
}

/// The fault soak on the paper's robot (see the file docs).
#[test]
fn fault_soak_paper_emulator_only() {
    fault_soak("paper", seed_or(1717));
}

/// The fault soak on the 100-segment worm (see the file docs).
#[test]
fn fault_soak_worm_100_emulator_only() {
    fault_soak("worm-100", seed_or(1718));
}
