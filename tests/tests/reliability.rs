//! Reliability, on the emulator in-process only (fault injection, ground truth, brown-out):
//! link faults at several rates, a cut serial line, a brown-out in the middle of a gait, a
//! request flood on a slow line. Every scenario is seeded and prints its seed; rerun one with
//! `MESHWORM_SEED=<seed>`. The hour-long soak is in `soak.rs`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_driver::{Error, Event, FaultConfig, SessionState};
use meshworm_protocol::{Duty, Request, ResetCause, SensorWindow, Uplink};
use meshworm_sim::link::lock_sim;
use meshworm_tests::gates::{self, Bounds};
use meshworm_tests::tolerance::TICK;
use meshworm_tests::{Target, TargetOptions, seed_or, suite, wire};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// What the calls of a run returned.
#[derive(Debug, Default)]
struct Outcomes {
    ok: u32,
    refused: u32,
    timeouts: u32,
    resets: u32,
    other: Vec<String>,
}

impl Outcomes {
    fn record<T>(&mut self, result: &Result<T, Error>) {
        match result {
            Ok(_) => self.ok += 1,
            // plain refusals (`Nack`) and limit refusals (`Refused`) alike
            Err(Error::Refused(_) | Error::Limit(_)) => self.refused += 1,
            Err(Error::Timeout { .. }) => self.timeouts += 1,
            Err(Error::BoardReset { .. }) => self.resets += 1,
            Err(other) => self.other.push(other.to_string()),
        }
    }
}

fn interlock_report(t: &Target) -> gates::Report {
    let sim = lock_sim(t.sim().expect("emulator in-process"));
    let limits = t.board().info().limits;
    gates::check(
        sim.gate_history(),
        sim.now(),
        &Bounds::from_limits(&limits, t.heat_tau_ms()),
    )
}

fn faults(bit_flip: f64, frame: f64) -> FaultConfig {
    FaultConfig {
        bit_flip_per_byte: bit_flip,
        drop_frame: frame,
        duplicate_frame: frame,
        delay_frame: frame,
        delay: ms(50),
        ..FaultConfig::default()
    }
}

/// Random pulses, reads, counters, heartbeats and sleeps through a damaged link. Every call
/// returns a value or a typed error; no request is executed twice; no interlock breaks.
fn fault_run(t: &Target, requests: u32) {
    let seed = t.seed();
    let config = t.faults().config();
    println!("seed {seed} (replay: MESHWORM_SEED={seed}); faults {config:?}");
    let b = t.board();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x00fa_017e);
    let mut outcomes = Outcomes::default();
    let (mut pulse_calls, mut pulse_ok, mut pulse_refused) = (0u32, 0u32, 0u32);
    let before = lock_sim(t.sim().unwrap()).firmware_counters();
    // only wired channels leave gate edges to count
    let channels = t.scene().map_or(1, |s| s.board.channels).clamp(1, 5) as u8;
    for _ in 0..requests {
        match rng.gen_range(0..6) {
            0 | 1 => {
                pulse_calls += 1;
                let channel = rng.gen_range(0..channels);
                let on = ms(rng.gen_range(10..400));
                let duty = Duty::from_permille(rng.gen_range(200..=1000)).unwrap();
                let result = b.pulse(channel, on, duty);
                match &result {
                    Ok(()) => pulse_ok += 1,
                    Err(e) if e.refusal_code().is_some() => pulse_refused += 1,
                    Err(_) => {}
                }
                outcomes.record(&result);
            }
            2 => outcomes.record(&b.read_sensors(0, rng.gen_range(1..=5))),
            3 => outcomes.record(&b.counters()),
            4 => outcomes.record(&b.heartbeat()),
            _ => outcomes.record(&b.sleep(ms(rng.gen_range(0..300)))),
        }
        if let SessionState::BoardReset(_) = b.session() {
            b.reconnect().unwrap();
        }
    }
    t.faults().set_config(FaultConfig::default());
    b.sleep(ms(500)).unwrap();
    let stats = b.stats();
    let fault_stats = t.faults().stats();
    let sim = lock_sim(t.sim().unwrap());
    let counters = sim.firmware_counters();
    let started = counters.pulses - before.pulses;
    let edges = gates::spans(sim.gate_history()).len() as u32;
    drop(sim);
    println!("faults injected: {fault_stats}");
    println!(
        "calls: {} ok, {} refused, {} timed out, {} resets; pulses: {pulse_calls} asked, {pulse_ok} acked, \
         {pulse_refused} refused, {started} started; link: {} retries, {} stale, {} bad frames; board: {} bad frames, {} duplicates",
        outcomes.ok,
        outcomes.refused,
        outcomes.timeouts,
        outcomes.resets,
        stats.retries,
        stats.stale_replies,
        stats.bad_frames,
        counters.frames_bad,
        counters.duplicates
    );
    assert!(
        outcomes.other.is_empty(),
        "untyped or unexpected errors: {:?}",
        outcomes.other
    );
    assert!(fault_stats.total() > 0, "the run injected no fault");
    assert_eq!(
        started, edges,
        "every pulse the firmware started is one gate edge"
    );
    assert!(
        started <= pulse_calls - pulse_refused,
        "a pulse executed twice: {started} started for {pulse_calls} asked, {pulse_refused} refused"
    );
    assert!(started >= pulse_ok, "an acknowledged pulse never ran");
    assert!(
        u64::from(counters.executed + counters.nacks) <= stats.requests + 1,
        "the board executed more requests than were issued"
    );
    let report = interlock_report(t);
    assert!(report.violations.is_empty(), "{:#?}", report.violations);
}

fn cut_line(t: &Target, cut: bool) {
    lock_sim(t.sim().unwrap()).set_link_cut(cut);
}

suite! {
    /// Link faults, light: bit flips 1e-3 per byte, 1 % of frames dropped, duplicated, delayed.
    case link_faults_light_emulator_only(t) [sim]
        with TargetOptions { seed: seed_or(101), faults: faults(1e-3, 0.01), ..TargetOptions::default() } => {
        fault_run(t, 300);
        Ok(())
    }

    /// Link faults, moderate: bit flips 5e-3 per byte, 5 % of frames dropped, duplicated, delayed.
    case link_faults_moderate_emulator_only(t) [sim]
        with TargetOptions { seed: seed_or(202), faults: faults(5e-3, 0.05), ..TargetOptions::default() } => {
        fault_run(t, 300);
        Ok(())
    }

    /// Link faults, heavy: bit flips 2e-2 per byte, 15 % of frames dropped, duplicated, delayed.
    case link_faults_heavy_emulator_only(t) [sim]
        with TargetOptions { seed: seed_or(303), faults: faults(2e-2, 0.15), ..TargetOptions::default() } => {
        fault_run(t, 300);
        Ok(())
    }

    /// The serial line itself cut (the emulator's UART drops bytes both ways) and restored:
    /// calls time out, the board's watchdog switches the running pulse off, and after the
    /// line returns the session carries on and reports the watchdog trip.
    case serial_line_cut_and_restore_emulator_only(t) [sim] with TargetOptions::default() => {
        let b = t.board();
        let watchdog = ms(u64::from(b.limits().watchdog_ms));
        // 200 ‰: a long pulse the thermal protection admits from cold
        b.pulse(0, ms(1800), Duty::from_permille(200).unwrap())?;
        let cut_at = t.device_now().unwrap();
        cut_line(t, true);
        let result = b.heartbeat();
        assert!(matches!(result, Err(Error::Timeout { .. })), "{result:?}");
        b.sleep(watchdog).ok();
        {
            let sim = lock_sim(t.sim().unwrap());
            assert!(sim.gate_duties().iter().all(|&d| d == 0.0), "all off while the line is cut");
            let spans = gates::spans(sim.gate_history());
            let off = spans[0].off.unwrap();
            assert!(off <= cut_at + watchdog + TICK, "watchdog cut at {off:?}, line cut at {cut_at:?}");
        }
        cut_line(t, false);
        b.heartbeat()?;
        let tripped = b.wait_event(ms(200), |e| matches!(e, Event::WatchdogTripped(_)))?;
        assert!(tripped.is_some(), "WatchdogTripped once the line is back");
        assert_eq!(b.session(), SessionState::Open);
        b.pulse(1, ms(50), Duty::FULL)?;
        Ok(())
    }

    /// A brown-out in the middle of a gait: the firmware restarts with every gate off, the
    /// driver reports BoardReset(BrownOut) and refuses to carry on by itself; the test
    /// re-handshakes and restarts the gait, which runs on schedule again.
    case brownout_mid_gait_emulator_only(t) [sim] with TargetOptions::default() => {
        let b = t.board();
        let gait = meshworm_driver::gait::short_wave(5, 2500, 200, Duty::FULL, None);
        b.start_gait(&gait)?;
        b.sleep(ms(3100))?; // cycle 2, slot 1: segment 1 is mid-pulse
        let reset_at = {
            let mut sim = lock_sim(t.sim().unwrap());
            assert!(sim.gate_duties().iter().any(|&d| d > 0.0), "a segment is on before the brown-out");
            sim.reset(ResetCause::BrownOut);
            assert!(sim.gate_duties().iter().all(|&d| d == 0.0), "every gate off at the reset");
            sim.now()
        };
        let result = b.sleep(ms(100));
        assert!(matches!(result, Err(Error::BoardReset { cause: Some(ResetCause::BrownOut) })), "{result:?}");
        assert!(matches!(b.pulse(0, ms(10), Duty::FULL), Err(Error::BoardReset { .. })), "no call goes through before reconnect");
        b.reconnect()?;
        let counters = b.counters()?;
        assert!(counters.executed <= 2, "a fresh firmware: {counters:?}");
        // The fresh firmware has lost its thermal bounds while the coils may still be warm
        // from the gait: it starts every channel at its limits, so a full-drive pulse right
        // away is refused by the thermal protection (and a gait restarted at once would have
        // its pulses clipped or skipped). The host lets the coils cool for one gait period
        // before it restarts the gait. (Every channel's cool-down also starts at the reset.)
        let cooldown = b.limits().min_cooldown_ms;
        match b.pulse(0, ms(u64::from(gait.pulse_ms)), Duty::FULL) {
            Err(Error::Limit(r)) => assert_eq!(r.code, meshworm_protocol::ErrorCode::CoolingDown, "{r}"),
            other => panic!("a pulse right after the brown-out: {other:?}"),
        }
        b.sleep(ms(u64::from(cooldown) + 10))?;
        match b.pulse(0, ms(u64::from(gait.pulse_ms)), Duty::FULL) {
            Err(Error::Limit(r)) => {
                assert_eq!(r.code, meshworm_protocol::ErrorCode::Overheat, "{r}");
                assert!(r.allowed < u32::from(gait.pulse_ms), "{r}");
            }
            other => panic!("a pulse after the brown-out's cool-down: {other:?}"),
        }
        b.sleep(ms(u64::from(gait.period_ms)))?;
        b.start_gait(&gait)?;
        let restarted_at = t.device_now().unwrap();
        b.sleep(ms(2400))?;
        let sim = lock_sim(t.sim().unwrap());
        let spans = gates::spans(sim.gate_history());
        let after: Vec<_> = spans.iter().filter(|s| s.on >= reset_at).collect();
        assert_eq!(after.len(), 5, "one cycle of five pulses after the restart: {after:?}");
        assert!(after[0].on.abs_diff(restarted_at) <= ms(5), "the restarted gait starts at once");
        for (k, span) in after.iter().enumerate() {
            assert_eq!(span.channel, k);
            let want = after[0].on + ms(500 * k as u64);
            assert!(span.on.abs_diff(want) <= TICK, "slot {k} at {:?}, want {want:?}", span.on);
        }
        drop(sim);
        let report = interlock_report(t);
        assert!(report.violations.is_empty(), "{:#?}", report.violations);
        Ok(())
    }

    /// Requests flooded faster than a 9600-baud line can answer: the board executes or
    /// refuses every request that reached it, replies that do not fit its transmit queue are
    /// dropped (counted here), the running pulse still ends on time, and the session recovers.
    case flood_backpressure_emulator_only(t) [sim]
        with TargetOptions { baud: Some(9600), seed: seed_or(404), ..TargetOptions::default() } => {
        let seed = t.seed();
        println!("seed {seed} (replay: MESHWORM_SEED={seed})");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let b = t.board();
        // 400 ms at 500 ‰ is well inside what the thermal protection admits from cold
        b.pulse(0, ms(400), Duty::from_permille(500).unwrap())?;
        let before = lock_sim(t.sim().unwrap()).firmware_counters();
        let mut flood = Vec::new();
        let n: u16 = 200;
        for i in 0..n {
            let request = if rng.gen_bool(0.7) {
                Request::ReadSensors(SensorWindow { first: 0, count: rng.gen_range(1..=5) })
            } else {
                Request::Pulse(meshworm_protocol::Pulse { channel: rng.gen_range(0..5), duration_ms: rng.gen_range(10..300), duty: Duty::FULL })
            };
            flood.extend(wire::request_frame(0x6000 + i, &request));
        }
        let got = t.raw_exchange(&flood, 0xffff, ms(8000))?;
        let replies: Vec<_> = wire::decode_uplinks(&got.bytes)
            .into_iter()
            .filter_map(Result::ok)
            .filter(|e| e.body.is_reply() && (0x6000..0x6000 + n).contains(&e.seq))
            .collect();
        let nacks = replies.iter().filter(|e| matches!(e.body, Uplink::Nack(_) | Uplink::Refused(_))).count();
        let after = lock_sim(t.sim().unwrap()).firmware_counters();
        let handled = (after.executed + after.nacks) - (before.executed + before.nacks);
        println!(
            "flood: {n} requests ({} bytes) at 9600 baud; the board handled {handled}; {} replies reached the host \
             ({nacks} refusals), {} dropped for lack of transmit room",
            flood.len(),
            replies.len(),
            u32::from(n) - replies.len() as u32
        );
        assert_eq!(after.frames_ok - before.frames_ok, u32::from(n), "every request frame reached the board");
        assert_eq!(handled, u32::from(n), "every request was executed or refused exactly once");
        assert!(replies.len() < usize::from(n), "a 9600-baud line cannot carry every reply");
        assert!(!replies.is_empty());
        // the session recovers: a call succeeds within a few attempts
        let mut recovered = false;
        for _ in 0..5 {
            if b.heartbeat().is_ok() {
                recovered = true;
                break;
            }
        }
        assert!(recovered, "the session did not recover after the flood");
        let sim = lock_sim(t.sim().unwrap());
        let spans = gates::spans(sim.gate_history());
        let first = spans[0];
        assert_eq!(first.channel, 0);
        assert!((first.off.unwrap() - first.on).abs_diff(ms(400)) <= TICK, "the pulse ended on time despite the flood");
        drop(sim);
        let report = interlock_report(t);
        assert!(report.violations.is_empty(), "{:#?}", report.violations);
        Ok(())
    }
}

/// The ledger of the fault soaks (`meshworm_tests::ledger`) catches what it is there to catch:
/// a frame the board executes a second time (resent after 8 other requests, past the board's
/// duplicate window), and a reply the driver took that the board never sent.
#[test]
fn the_ledger_catches_a_double_execution_and_a_lost_acknowledgement() {
    use meshworm_driver::{SimTransport, Transport, TransportError};
    use meshworm_tests::ledger::{BoardTap, HostTap, Ledger};

    let (transport, sim) = SimTransport::builtin("pins-only", 5).unwrap();
    let ledger = Ledger::new();
    let mut board = BoardTap::new(transport, &ledger);
    let mut exchange = |bytes: &[u8]| {
        board.send(bytes).unwrap();
        let mut buf = [0u8; 256];
        let _ = board.recv(&mut buf, ms(20)).unwrap();
    };
    exchange(&wire::request_frame(
        1,
        &Request::Hello(meshworm_protocol::Hello {
            protocol_version: meshworm_protocol::PROTOCOL_VERSION,
            schema_hash: meshworm_protocol::SCHEMA_HASH,
        }),
    ));
    let pulse = wire::request_frame(
        100,
        &Request::Pulse(meshworm_protocol::Pulse {
            channel: 0,
            duration_ms: 5,
            duty: Duty::FULL,
        }),
    );
    exchange(&pulse);
    exchange(&pulse); // a retry inside the window: answered from the filter
    let window = u16::try_from(meshworm_protocol::DUPLICATE_WINDOW).unwrap();
    for seq in 0..window {
        exchange(&wire::request_frame(200 + seq, &Request::Heartbeat));
    }
    exchange(&pulse); // past the window: the board runs it again
    let report = ledger.finish(&lock_sim(&sim).firmware_counters());
    println!("{report:?}");
    assert_eq!(report.repeats, 2);
    assert_eq!(report.double_executions, 1, "{report:?}");
    assert_eq!(report.frame_count_mismatches, 0, "{report:?}");

    /// A "board" that acknowledges everything without a board tap seeing anything.
    struct Forger(Vec<u8>, Duration);
    impl Transport for Forger {
        fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
            for envelope in wire::decode_requests(bytes).into_iter().flatten() {
                let reply = match envelope.body {
                    // the sample HelloReply speaks this protocol version and schema
                    Request::Hello(_) => meshworm_protocol::samples::uplinks()[0].1.clone(),
                    Request::GetProvisioning => {
                        Uplink::Provisioning(meshworm_protocol::samples::provisioning())
                    }
                    _ => Uplink::Ack,
                };
                self.0.extend(wire::uplink_frame(envelope.seq, &reply));
            }
            Ok(())
        }
        fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
            if self.0.is_empty() {
                self.1 += timeout;
                return Ok(0);
            }
            let n = buf.len().min(self.0.len());
            buf[..n].copy_from_slice(&self.0[..n]);
            self.0.drain(..n);
            Ok(n)
        }
        fn now(&self) -> Duration {
            self.1
        }
        fn reopen(&mut self) -> Result<(), TransportError> {
            Ok(())
        }
    }
    let ledger = Ledger::new();
    let client = meshworm_driver::Meshworm::builder()
        .transport(HostTap::new(Forger(Vec::new(), Duration::ZERO), &ledger))
        .open()
        .unwrap();
    client.heartbeat().unwrap();
    let report = ledger.report();
    assert!(report.lost_acknowledged >= 1, "{report:?}");
}

/// The duplicate window against the driver's retry policy: at the most resends the driver
/// allows (`MAX_RETRIES`), with every reply lost for long stretches (so every resend is used),
/// no request is executed twice — by the ledger on the board's side of the link — and the
/// builder refuses one resend more.
#[test]
fn at_the_most_retries_the_driver_allows_no_request_runs_twice_emulator_only() {
    use meshworm_driver::{FaultDirections, FaultyLink, MAX_RETRIES, Meshworm, SimTransport};
    use meshworm_tests::ledger::{BoardTap, Ledger};

    let seed = seed_or(505);
    println!("seed {seed} (replay: MESHWORM_SEED={seed})");
    let (transport, sim) = SimTransport::builtin("pins-only", seed).unwrap();
    let ledger = Ledger::new();
    let link = FaultyLink::new(
        BoardTap::new(transport, &ledger),
        FaultConfig {
            drop_frame: 0.6,
            directions: FaultDirections::ToHost,
            ..FaultConfig::default()
        },
        seed,
    );
    let faults = link.handle();
    let b = Meshworm::builder()
        .transport(link)
        .timeout(ms(30))
        .retries(MAX_RETRIES)
        .open()
        .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut outcomes = Outcomes::default();
    for i in 0..400u32 {
        // every fourth request in a stretch where every reply is lost
        let blackout = i % 4 == 0;
        faults.set_config(FaultConfig {
            drop_frame: if blackout { 1.0 } else { 0.6 },
            directions: FaultDirections::ToHost,
            ..FaultConfig::default()
        });
        let channel = rng.gen_range(0..8);
        match rng.gen_range(0..3) {
            0 => outcomes.record(&b.pulse(channel, ms(5), Duty::FULL)),
            1 => outcomes.record(&b.read_sensors(0, 2)),
            _ => outcomes.record(&b.heartbeat()),
        }
    }
    faults.set_config(FaultConfig::default());
    let stats = b.stats();
    drop(b);
    let report = ledger.finish(&lock_sim(&sim).firmware_counters());
    println!(
        "{} calls: {} ok, {} refused, {} timed out; {} frames sent, {} resends; ledger {report:?}",
        400, outcomes.ok, outcomes.refused, outcomes.timeouts, stats.frames_sent, stats.retries
    );
    assert!(outcomes.other.is_empty(), "{:?}", outcomes.other);
    assert!(outcomes.timeouts >= 90, "the blackouts used every resend");
    assert!(report.repeats >= u64::from(MAX_RETRIES) * 90, "{report:?}");
    assert_eq!(report.double_executions, 0, "{report:?}");
    assert!(report.problems.is_empty(), "{:#?}", report.problems);
    let (transport, _) = SimTransport::builtin("pins-only", seed).unwrap();
    assert!(
        Meshworm::builder()
            .transport(transport)
            .retries(MAX_RETRIES + 1)
            .open()
            .is_err()
    );
}
