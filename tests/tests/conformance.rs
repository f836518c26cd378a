//! Conformance: the handshake, every request, every Nack code, every interlock, the watchdog,
//! telemetry, gait timing, the closed loop and retries — the same cases on every target.
//!
//! Each case runs as `<case>::sim` (emulator in-process, virtual time), `<case>::pty`
//! (emulator over a pseudo-terminal, wall time) and `<case>::board` (a real board on
//! `MESHWORM_PORT`; skipped with a printed line without one). Checks that need ground truth
//! run only where [`Target::sim`] is available and say so.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use meshworm_driver::{ConnectError, Error, Event, Meshworm, SessionState, SimTransport};
use meshworm_protocol::{
    ClosedLoopPulse, Direction, Duty, ErrorCode, Gait, Hello, Limits, PROTOCOL_VERSION, Request,
    SCHEMA_HASH, SensorWindow, Subscription, Telemetry, TripReason, Uplink,
};
use meshworm_sim::link::lock_sim;
use meshworm_tests::gates::{self, Bounds};
use meshworm_tests::tolerance::{SIM_RATE_FRAMES, TICK, WALL_RATE_TOLERANCE};
use meshworm_tests::{Target, TargetOptions, suite, wire};

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn duty(permille: u16) -> Duty {
    Duty::from_permille(permille).unwrap()
}

/// The board's refusal code, or a description of what came instead.
fn refusal<T: std::fmt::Debug>(result: Result<T, Error>) -> Result<ErrorCode, String> {
    match result {
        Err(Error::Refused(code)) => Ok(code),
        other => Err(format!("expected a refusal, got {other:?}")),
    }
}

fn assert_refused<T: std::fmt::Debug>(result: Result<T, Error>, code: ErrorCode, what: &str) {
    assert_eq!(refusal(result), Ok(code), "{what}");
}

/// A limits value with one change.
fn limits_with(t: &Target, change: impl FnOnce(&mut Limits)) -> Limits {
    let mut limits = t.board().limits();
    change(&mut limits);
    limits
}

/// Ground-truth interlock check of the whole gate history (emulator in-process only).
fn assert_interlocks_held(t: &Target, limits: &Limits) {
    if let Some(sim) = t.sim() {
        let sim = lock_sim(sim);
        let report = gates::check(
            sim.gate_history(),
            sim.now(),
            &Bounds::from_limits(limits, t.heat_tau_ms()),
        );
        assert!(
            report.violations.is_empty(),
            "interlock violations: {:#?}",
            report.violations
        );
    }
}

/// On-spans of one channel from the gate history (emulator in-process only).
fn spans_of(t: &Target, channel: usize) -> Option<Vec<gates::Span>> {
    t.sim().map(|sim| {
        gates::spans(lock_sim(sim).gate_history())
            .into_iter()
            .filter(|s| s.channel == channel)
            .collect()
    })
}

fn short_wave(segments: u8, period_ms: u16, pulse_ms: u16, cycles: Option<u16>) -> Gait {
    Gait {
        waves: 1,
        wave_length: 1,
        segments,
        period_ms,
        pulse_ms,
        duty: Duty::FULL,
        direction: Direction::Forward,
        cycles,
    }
}

/// Segments a gait can run over on this target (the paper's worm has 5).
fn gait_segments(t: &Target) -> u8 {
    let info = t.board().info();
    info.channels.min(5).min(info.adc_channels.max(1))
}

/// Waits for a safety trip of `reason` (on `channel`, if given).
fn wait_trip(
    t: &Target,
    reason: TripReason,
    channel: Option<u8>,
    timeout: Duration,
) -> Option<Event> {
    t.board()
        .wait_event(timeout, |e| {
            matches!(e, Event::SafetyTrip(trip) if trip.reason == reason && channel.is_none_or(|c| trip.channel == c))
        })
        .unwrap()
}

/// Channels on according to the last of a few telemetry frames.
fn channels_on_now(t: &Target) -> u32 {
    let board = t.board();
    board.take_telemetry();
    board
        .subscribe(&Subscription {
            period_ms: 10,
            sensors: SensorWindow { first: 0, count: 0 },
            channels_first: 0,
        })
        .unwrap();
    board.sleep(ms(60) + t.slack()).unwrap();
    board.unsubscribe().unwrap();
    let frames = board.take_telemetry();
    frames
        .last()
        .expect("telemetry frames while subscribed")
        .channels_on
}

suite! {
    /// The handshake reports a matching protocol version and schema, sane limits within the
    /// caps, and a fresh Hello (reconnect) opens a new session.
    case handshake(t) [sim, pty, board] with TargetOptions::default() => {
        let info = t.board().info();
        assert_eq!(info.protocol_version, PROTOCOL_VERSION);
        assert_eq!(info.schema_hash, SCHEMA_HASH);
        assert!(info.channels >= 1 && info.adc_channels >= 1, "{info:?}");
        assert_eq!(info.adc_bits, 10);
        let (l, c) = (info.limits, info.caps);
        assert!(l.max_on_ms <= c.max_on_ms && l.heat_budget_ms <= c.heat_budget_ms, "{info:?}");
        assert!(l.max_channels_on <= c.max_channels_on && l.watchdog_ms <= c.watchdog_ms, "{info:?}");
        assert!(l.max_duty <= c.max_duty && l.min_cooldown_ms <= c.min_cooldown_ms, "{info:?}");
        assert_eq!(t.board().session(), SessionState::Open);
        let again = t.board().reconnect()?;
        assert_eq!(again.schema_hash, SCHEMA_HASH);
        assert!(t.board().counters()?.executed >= 1);
        // emulator only: a second host with another schema gets a typed mismatch error
        if let Some(sim) = t.sim() {
            let other = Meshworm::builder()
                .transport(SimTransport::from_sim(sim.clone()))
                .schema_hash_override(SCHEMA_HASH ^ 1)
                .open();
            assert!(matches!(other, Err(ConnectError::VersionMismatch { .. })), "{other:?}");
        }
        Ok(())
    }

    /// Every request gets its typed reply.
    case every_request(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        b.heartbeat()?;
        let limits = b.get_limits()?;
        assert_eq!(b.set_limits(&limits)?, limits);
        let sensors = b.read_sensors(0, 1)?;
        assert_eq!(sensors.counts.as_slice().len(), 1);
        assert!(sensors.counts.as_slice()[0] <= 1023);
        b.pulse(0, ms(50), Duty::FULL)?;
        b.channel_off(0)?;
        b.all_off()?;
        b.subscribe(&Subscription { period_ms: 20, sensors: SensorWindow { first: 0, count: 1 }, channels_first: 0 })?;
        b.sleep(ms(100))?;
        b.unsubscribe()?;
        assert!(!b.take_telemetry().is_empty(), "telemetry after Subscribe");
        let segments = gait_segments(t);
        b.start_gait(&short_wave(segments, 1000, 50, Some(1)))?;
        b.stop_gait()?;
        let done = b.closed_loop_pulse(&ClosedLoopPulse { channel: 1, target_counts: 1023, max_on_ms: 50, duty: Duty::FULL })?;
        assert_eq!(done.channel, 1);
        let counters = b.counters()?;
        assert!(counters.executed >= 12, "{counters:?}");
        b.emergency_stop()?;
        b.reconnect()?;
        Ok(())
    }

    /// Nack(UnknownChannel): a channel or ADC window past the board's.
    case nack_unknown_channel(t) [sim, pty, board] with TargetOptions::default() => {
        let info = t.board().info();
        assert_refused(t.board().pulse(info.channels, ms(10), Duty::FULL), ErrorCode::UnknownChannel, "pulse past the channels");
        assert_refused(t.board().channel_off(info.channels), ErrorCode::UnknownChannel, "off past the channels");
        assert_refused(t.board().read_sensors(info.adc_channels, 1), ErrorCode::UnknownChannel, "ADC past the inputs");
        Ok(())
    }

    /// Nack(LimitExceeded): a pulse past max_on, a duty past max_duty, limits past the caps.
    case nack_limit_exceeded(t) [sim, pty, board] with TargetOptions::default() => {
        let info = t.board().info();
        let too_long = ms(u64::from(info.limits.max_on_ms) + 1);
        assert_refused(t.board().pulse(0, too_long, Duty::FULL), ErrorCode::LimitExceeded, "pulse past max_on");
        let mut raised = info.limits;
        raised.max_on_ms = info.caps.max_on_ms.saturating_add(1);
        assert_refused(t.board().set_limits(&raised), ErrorCode::LimitExceeded, "limits past the caps");
        let bad = t.board().request(&Request::Pulse(meshworm_protocol::Pulse { channel: 0, duration_ms: 10, duty: Duty::from_raw_permille(1500) }))?;
        assert_eq!(bad, Uplink::Nack(ErrorCode::LimitExceeded), "duty above 1000 ‰");
        Ok(())
    }

    /// Nack(Busy): a pulse on a channel the gait owns, a second gait, a second closed loop.
    case nack_busy(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        b.start_gait(&short_wave(gait_segments(t), 2000, 100, None))?;
        assert_refused(b.pulse(0, ms(10), Duty::FULL), ErrorCode::Busy, "pulse on a gait channel");
        assert_refused(b.start_gait(&short_wave(gait_segments(t), 2000, 100, None)), ErrorCode::Busy, "second gait");
        b.stop_gait()?;
        let first = Request::ClosedLoopPulse(ClosedLoopPulse { channel: 2, target_counts: 1023, max_on_ms: 300, duty: Duty::FULL });
        assert_eq!(b.request(&first)?, Uplink::Ack);
        let second = Request::ClosedLoopPulse(ClosedLoopPulse { channel: 3, target_counts: 1023, max_on_ms: 300, duty: Duty::FULL });
        assert_eq!(b.request(&second)?, Uplink::Nack(ErrorCode::Busy), "second closed loop");
        b.all_off()?;
        Ok(())
    }

    /// Nack(BadFrame): a CRC-valid frame whose body is not a request, sent as raw bytes.
    case nack_bad_frame(t) [sim, pty, board] with TargetOptions::default() => {
        let before = t.board().counters()?;
        let frame = wire::frame_with_body(0x7001, wire::UNDECODABLE_BODY);
        let got = t.raw_exchange(&frame, 0x7001, ms(500) + t.slack())?;
        assert_eq!(got.reply, Some(Uplink::Nack(ErrorCode::BadFrame)), "{got:?}");
        let after = t.board().counters()?;
        assert_eq!(after.frames_bad, before.frames_bad + 1);
        Ok(())
    }

    /// Nack(VersionMismatch) and Nack(NoSession): a raw Hello with another schema hash ends
    /// the session; requests are then refused until a good Hello.
    case nack_version_mismatch_and_no_session(t) [sim, pty, board] with TargetOptions::default() => {
        let hello = Request::Hello(Hello { protocol_version: PROTOCOL_VERSION, schema_hash: SCHEMA_HASH ^ 0xdead });
        let got = t.raw_request(0x7100, &hello, ms(500) + t.slack())?;
        assert_eq!(got.reply, Some(Uplink::Nack(ErrorCode::VersionMismatch)), "{got:?}");
        let hello = Request::Hello(Hello { protocol_version: PROTOCOL_VERSION.wrapping_add(1), schema_hash: SCHEMA_HASH });
        let got = t.raw_request(0x7101, &hello, ms(500) + t.slack())?;
        assert_eq!(got.reply, Some(Uplink::Nack(ErrorCode::VersionMismatch)), "{got:?}");
        let got = t.raw_request(0x7102, &Request::Pulse(meshworm_protocol::Pulse { channel: 0, duration_ms: 10, duty: Duty::FULL }), ms(500) + t.slack())?;
        assert_eq!(got.reply, Some(Uplink::Nack(ErrorCode::NoSession)), "{got:?}");
        // the driver sees the lost session as a board reset, and recovers with a new Hello
        let err = t.board().heartbeat();
        assert!(matches!(err, Err(Error::BoardReset { .. })), "{err:?}");
        t.board().reconnect()?;
        t.board().heartbeat()?;
        Ok(())
    }

    /// Nack(CoolingDown): a second pulse inside the cool-down.
    case nack_cooling_down(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let limits = b.set_limits(&limits_with(t, |l| l.min_cooldown_ms = 500))?;
        b.pulse(0, ms(50), Duty::FULL)?;
        b.sleep(ms(50) + t.slack())?;
        assert_refused(b.pulse(0, ms(50), Duty::FULL), ErrorCode::CoolingDown, "inside the cool-down");
        b.sleep(ms(500) + t.slack())?;
        b.pulse(0, ms(50), Duty::FULL)?;
        b.sleep(ms(60) + t.slack())?;
        assert_interlocks_held(t, &limits);
        if let Some(spans) = spans_of(t, 0) {
            assert_eq!(spans.len(), 2, "emulator ground truth: two pulses ran, {spans:?}");
        }
        Ok(())
    }

    /// Nack(ChannelBudget): one channel more than max_channels_on; lowering the cap below the
    /// channels running is refused (Busy) instead of cutting them.
    case nack_channel_budget(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let info = b.info();
        let cap = info.limits.max_channels_on;
        assert!(info.channels > cap, "the board must have more channels than its cap: {info:?}");
        // 300 ms at 500 ‰ is well inside the heat budget (≈ 130 ms of its 200 ms), so the only
        // limit the extra channel can meet is the channel budget
        for channel in 0..cap {
            b.pulse(channel, ms(300), duty(500))?;
        }
        assert_refused(b.pulse(cap, ms(300), duty(500)), ErrorCode::ChannelBudget, "one channel past the cap");
        assert_refused(b.set_limits(&limits_with(t, |l| l.max_channels_on = 1)), ErrorCode::Busy, "cap below the running channels");
        b.sleep(ms(400))?;
        assert_interlocks_held(t, &info.limits);
        if let Some(sim) = t.sim() {
            assert_eq!(lock_sim(sim).gate_stats().max_channels_on, usize::from(cap), "emulator ground truth");
        }
        Ok(())
    }

    /// Nack(InvalidArgument): zero durations, zero duty, zero telemetry period, an empty gait.
    case nack_invalid_argument(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        assert_refused(b.pulse(0, ms(0), Duty::FULL), ErrorCode::InvalidArgument, "zero duration");
        assert_refused(b.pulse(0, ms(10), Duty::OFF), ErrorCode::InvalidArgument, "zero duty");
        assert_refused(
            b.subscribe(&Subscription { period_ms: 0, sensors: SensorWindow { first: 0, count: 1 }, channels_first: 0 }),
            ErrorCode::InvalidArgument,
            "zero period",
        );
        assert_refused(b.start_gait(&short_wave(0, 1000, 100, None)), ErrorCode::InvalidArgument, "empty gait");
        assert_refused(b.read_sensors(0, 9), ErrorCode::InvalidArgument, "window of 9");
        Ok(())
    }

    /// Nack(EmergencyStopped): after an emergency stop nothing switches on until a new Hello.
    case nack_emergency_stopped(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        b.pulse(0, ms(1000), duty(300))?;
        b.emergency_stop()?;
        assert_refused(b.pulse(1, ms(10), Duty::FULL), ErrorCode::EmergencyStopped, "pulse after e-stop");
        assert_refused(b.start_gait(&short_wave(gait_segments(t), 1000, 100, None)), ErrorCode::EmergencyStopped, "gait after e-stop");
        assert_eq!(channels_on_now(t), 0, "every channel off after the e-stop");
        b.reconnect()?;
        b.pulse(1, ms(10), Duty::FULL)?;
        Ok(())
    }

    /// Interlock max on-time: longer requests are refused; a running pulse is cut at a lowered
    /// max_on with SafetyTrip(MaxOnTime).
    case interlock_max_on_time(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let max_on = b.info().limits.max_on_ms;
        assert_refused(b.pulse(0, ms(u64::from(max_on) + 1), duty(200)), ErrorCode::LimitExceeded, "past max_on");
        b.pulse(0, ms(600), duty(400))?;
        let lowered = b.set_limits(&limits_with(t, |l| l.max_on_ms = 100))?;
        let trip = wait_trip(t, TripReason::MaxOnTime, Some(0), ms(800));
        assert!(trip.is_some(), "no MaxOnTime trip");
        if let Some(spans) = spans_of(t, 0) {
            let on = spans[0].off.expect("emulator ground truth: the pulse ended") - spans[0].on;
            assert!(on <= ms(100) + TICK, "emulator ground truth: cut at the lowered max_on, on for {on:?}");
        }
        assert_interlocks_held(t, &lowered);
        Ok(())
    }

    /// Interlock heat budget (I²t): a start that would pass the budget is refused; a closed
    /// loop allowed only part of its time cap is cut with SafetyTrip(HeatBudget).
    case interlock_heat_budget(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let limits = b.info().limits;
        // from cold, a full-duty pulse fits while τ(1 − e^(−t/τ)) ≤ budget
        let tau = f64::from(t.heat_tau_ms());
        let budget = f64::from(limits.heat_budget_ms);
        let full_duty_limit_ms = -tau * (1.0 - budget / tau).ln();
        let too_long = full_duty_limit_ms.ceil() as u64 + 5;
        let fits = full_duty_limit_ms.floor() as u64 - 20;
        println!("full-duty pulse from cold: {full_duty_limit_ms:.1} ms allowed; refused {too_long} ms, run {fits} ms twice");
        assert_refused(b.pulse(0, ms(too_long), Duty::FULL), ErrorCode::LimitExceeded, "a single pulse from cold past the heat budget");
        b.pulse(0, ms(fits), Duty::FULL)?;
        b.sleep(ms(fits + u64::from(limits.min_cooldown_ms) + 50) + t.slack())?;
        assert_refused(b.pulse(0, ms(fits), Duty::FULL), ErrorCode::LimitExceeded, "second pulse past the heat budget (the first has not leaked away)");
        let done = b.closed_loop_pulse(&ClosedLoopPulse { channel: 1, target_counts: 1023, max_on_ms: 1500, duty: Duty::FULL })?;
        assert!(!done.reached, "{done:?}");
        assert!(done.on_ms < 1500, "the heat budget must end it before its cap: {done:?}");
        let trip = wait_trip(t, TripReason::HeatBudget, Some(1), ms(200));
        assert!(trip.is_some(), "no HeatBudget trip after {done:?}");
        assert_interlocks_held(t, &limits);
        if let Some(sim) = t.sim() {
            let sim = lock_sim(sim);
            let report = gates::check(sim.gate_history(), sim.now(), &Bounds::from_limits(&limits, t.heat_tau_ms()));
            assert!(report.peak_heat_ms > 0.9 * f64::from(limits.heat_budget_ms), "ground truth: the account reached the budget, {report:?}");
        }
        Ok(())
    }

    /// Interlock max duty: a lowered max_duty refuses pulses and gaits above it and the gate
    /// runs at the allowed duty.
    case interlock_max_duty(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let limits = b.set_limits(&limits_with(t, |l| l.max_duty = duty(500)))?;
        assert_refused(b.pulse(0, ms(50), duty(600)), ErrorCode::LimitExceeded, "above max_duty");
        let mut gait = short_wave(gait_segments(t), 1000, 100, None);
        gait.duty = duty(600);
        assert_refused(b.start_gait(&gait), ErrorCode::LimitExceeded, "gait above max_duty");
        b.pulse(0, ms(50), duty(500))?;
        b.sleep(ms(60) + t.slack())?;
        if let Some(spans) = spans_of(t, 0) {
            assert_eq!(spans.len(), 1);
            assert!((spans[0].duty - 0.5).abs() < 1e-9, "emulator ground truth: gate at 50 %, {spans:?}");
        }
        assert_interlocks_held(t, &limits);
        Ok(())
    }

    /// Watchdog: with the host silent (link cut silently) for longer than watchdog_ms every
    /// channel goes off; WatchdogTripped arrives when the link returns.
    case watchdog(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        b.set_limits(&limits_with(t, |l| l.watchdog_ms = 300))?;
        // 200 ‰: the heat account's steady state is 200 ms, so a long pulse fits the budget
        b.pulse(0, ms(1500), duty(200))?;
        let cut_at = t.device_now();
        t.faults().cut_with(meshworm_driver::CutMode::Silent);
        b.sleep(ms(900))?;
        t.faults().repair();
        b.heartbeat()?;
        let tripped = b.wait_event(ms(300) + t.slack(), |e| matches!(e, Event::WatchdogTripped(_)))?;
        assert!(tripped.is_some(), "no WatchdogTripped event");
        assert_eq!(channels_on_now(t), 0, "every channel off after the watchdog");
        if let (Some(spans), Some(cut_at)) = (spans_of(t, 0), cut_at) {
            let off = spans[0].off.expect("emulator ground truth: the pulse ended");
            assert!(off <= cut_at + ms(300) + TICK, "emulator ground truth: off at {off:?}, cut at {cut_at:?}");
            assert!(off < spans[0].on + ms(1500), "the pulse was cut before its end");
        }
        Ok(())
    }

    /// Telemetry arrives at the subscribed rate, stamped exactly one period apart.
    case telemetry_rate(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        b.subscribe(&Subscription { period_ms: 20, sensors: SensorWindow { first: 0, count: 2 }, channels_first: 0 })?;
        b.sleep(ms(1000))?;
        b.unsubscribe()?;
        let frames = b.take_telemetry();
        let n = frames.len() as f64;
        if t.kind().wall_clock() {
            assert!((n - 50.0).abs() <= 50.0 * WALL_RATE_TOLERANCE, "{n} frames in 1 s at 20 ms");
        } else {
            assert!((n - 50.0).abs() <= SIM_RATE_FRAMES as f64, "{n} frames in 1 s at 20 ms");
        }
        for pair in frames.windows(2) {
            assert_eq!(pair[1].dropped, 0, "no drops at this rate");
            assert_eq!(pair[1].timestamp_ms.wrapping_sub(pair[0].timestamp_ms), 20, "board-stamped period");
        }
        assert!(frames.iter().all(|f| f.counts.as_slice().len() == 2));
        Ok(())
    }

    /// Telemetry faster than the line: frames are dropped on the board, and every drop is
    /// counted — in the next frame's `dropped` and in the board's counters.
    case telemetry_drop_counting(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let before = b.counters()?.telemetry_dropped;
        b.subscribe(&Subscription { period_ms: 1, sensors: SensorWindow { first: 0, count: 8.min(b.info().adc_channels) }, channels_first: 0 })?;
        b.sleep(ms(500))?;
        b.unsubscribe()?;
        let after = b.counters()?.telemetry_dropped;
        let frames: Vec<Telemetry> = b.take_telemetry();
        assert!(!frames.is_empty());
        let reported: u64 = frames.iter().skip(1).map(|f| u64::from(f.dropped)).sum();
        let counted = u64::from(after.wrapping_sub(before));
        let first = frames.first().unwrap().timestamp_ms;
        let last = frames.last().unwrap().timestamp_ms;
        let generated = u64::from(last.wrapping_sub(first)) + 1;
        println!("telemetry at 1 ms over the line: {} received, {reported} reported dropped, {counted} counted, {generated} generated", frames.len());
        assert!(reported > 0, "a 1 ms subscription of 8 sensors must overrun the line");
        // every period between the first and the last frame is either received or reported dropped
        assert_eq!(frames.len() as u64 + reported, generated, "received + dropped = generated");
        assert!(counted >= reported, "board counter {counted} < reported {reported}");
        assert_eq!(b.telemetry_dropped(), 0, "the host's ring never overflowed");
        // a dropped frame still takes an event number: on a clean link the host's event-gap
        // count is exactly the board's drops
        assert_eq!(b.stats().events_lost, reported, "event gaps = board drops on a clean link");
        Ok(())
    }

    /// Gait timing: every pulse edge of a short-wave gait within one firmware tick of the
    /// schedule. All targets: from board-stamped telemetry (resolution one telemetry period);
    /// emulator in-process: from the gate history, to one tick.
    case gait_timing(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let segments = gait_segments(t);
        let gait = short_wave(segments, 1000, 100, Some(2));
        let period = 5u32;
        b.subscribe(&Subscription { period_ms: period as u16, sensors: SensorWindow { first: 0, count: 0 }, channels_first: 0 })?;
        b.sleep(ms(20))?;
        let history_from = t.sim().map(|s| lock_sim(s).gate_history().len());
        b.start_gait(&gait)?;
        let done = b.wait_event(ms(2000 + 500) + t.slack(), |e| matches!(e, Event::GaitDone(_)))?;
        assert_eq!(done, Some(Event::GaitDone(meshworm_protocol::GaitDone { cycles: 2 })));
        b.sleep(ms(20))?;
        b.unsubscribe()?;
        let frames = b.take_telemetry();
        // expected edges relative to the gait's start t0, per segment: (offset, on?)
        let mut expected: Vec<(u8, u32, bool)> = Vec::new();
        // the protocol's schedule (Gait docs): slot k starts ⌊k·period/segments⌋ into the
        // cycle; a forward short wave contracts segment k in slot k
        for cycle in 0..2u32 {
            for segment in 0..segments {
                let slot_offset = u32::from(segment) * u32::from(gait.period_ms) / u32::from(segments);
                let on = cycle * u32::from(gait.period_ms) + slot_offset;
                expected.push((segment, on, true));
                expected.push((segment, on + u32::from(gait.pulse_ms), false));
            }
        }
        // observed edges: (segment, after timestamp, at-or-before timestamp, on?)
        let mut observed: Vec<(u8, u32, u32, bool)> = Vec::new();
        for pair in frames.windows(2) {
            let changed = pair[0].channels_on ^ pair[1].channels_on;
            for segment in 0..segments {
                if changed & (1 << segment) != 0 {
                    observed.push((segment, pair[0].timestamp_ms, pair[1].timestamp_ms, pair[1].channels_on & (1 << segment) != 0));
                }
            }
        }
        assert_eq!(observed.len(), expected.len(), "edges seen in telemetry: {observed:?}");
        // one start time t0 must explain every edge: t0 + offset ∈ (after − 1, before + 1]
        let (mut lo, mut hi) = (i64::MIN, i64::MAX);
        for segment in 0..segments {
            let exp: Vec<_> = expected.iter().filter(|e| e.0 == segment).collect();
            let obs: Vec<_> = observed.iter().filter(|o| o.0 == segment).collect();
            assert_eq!(exp.len(), obs.len(), "segment {segment}");
            for (e, o) in exp.iter().zip(&obs) {
                assert_eq!(e.2, o.3, "segment {segment}: edge direction");
                lo = lo.max(i64::from(o.1) - i64::from(e.1) - 1);
                hi = hi.min(i64::from(o.2) - i64::from(e.1) + 1);
            }
        }
        assert!(lo < hi, "no single gait start explains every edge within a tick (window {lo}..{hi})");
        // emulator in-process: the gate history, to one tick
        if let (Some(sim), Some(from)) = (t.sim(), history_from) {
            let sim = lock_sim(sim);
            let edges = &sim.gate_history()[from..];
            assert_eq!(edges.len(), expected.len(), "gate edges: {edges:?}");
            let t0 = edges[0].time;
            let mut sorted = expected.clone();
            sorted.sort_by_key(|e| (e.1, e.0));
            let mut got: Vec<_> = edges.iter().map(|e| (e.time - t0, e.channel, e.duty > 0.0)).collect();
            got.sort_by_key(|g| (g.0, g.1));
            for (e, g) in sorted.iter().zip(&got) {
                let want = ms(u64::from(e.1));
                assert!(g.0.abs_diff(want) <= TICK, "edge of segment {} at {:?}, schedule {want:?}", g.1, g.0);
                assert_eq!((usize::from(e.0), e.2), (g.1, g.2));
            }
        }
        Ok(())
    }

    /// Closed loop: the pulse ends when the hall reading has moved by the target, or at its
    /// time cap — whichever first — and says which.
    case closed_loop_reaches_target_or_cap(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let pulse = ClosedLoopPulse { channel: 0, target_counts: 20, max_on_ms: 400, duty: Duty::FULL };
        let done = b.closed_loop_pulse(&pulse)?;
        println!("closed loop: {done:?}");
        if done.reached {
            assert!(done.end_counts.abs_diff(done.start_counts) >= pulse.target_counts, "{done:?}");
            assert!(done.on_ms <= pulse.max_on_ms, "{done:?}");
        } else if done.on_ms + 1 < pulse.max_on_ms {
            // at full duty the heat budget may end it first (≈ 223 ms from cold): then it says so
            let trip = wait_trip(t, TripReason::HeatBudget, Some(0), ms(100) + t.slack());
            assert!(trip.is_some(), "ended early without reaching and without a HeatBudget trip: {done:?}");
        }
        b.sleep(ms(u64::from(b.limits().min_cooldown_ms)) + t.slack())?;
        // an unreachable target ends exactly at the cap (board-measured on_ms); at 500 ‰ the
        // heat account stays far below the budget for 250 ms (≈ 110 ms of 200 ms)
        let capped = ClosedLoopPulse { channel: 1, target_counts: 1023, max_on_ms: 250, duty: duty(500) };
        let done = b.closed_loop_pulse(&capped)?;
        assert!(!done.reached, "{done:?}");
        assert!(done.on_ms.abs_diff(250) <= 1, "on for {} ms, cap 250", done.on_ms);
        if let Some(spans) = spans_of(t, 1) {
            let on = spans[0].off.expect("emulator ground truth: the pulse ended") - spans[0].on;
            assert!(on.abs_diff(ms(250)) <= TICK, "emulator ground truth: on for {on:?}");
        }
        // the same at full duty from cold: the heat budget ends it before the cap, at
        // τ(1 − e^(−t/τ)) = budget, with SafetyTrip(HeatBudget) — the other valid end
        let limits = b.limits();
        let tau = f64::from(t.heat_tau_ms());
        let budget_cut_ms = -tau * (1.0 - f64::from(limits.heat_budget_ms) / tau).ln();
        let full = ClosedLoopPulse { channel: 2, target_counts: 1023, max_on_ms: 250, duty: Duty::FULL };
        let done = b.closed_loop_pulse(&full)?;
        println!("full-duty closed loop: {done:?}, budget cut expected at {budget_cut_ms:.1} ms");
        assert!(!done.reached, "{done:?}");
        assert!(done.on_ms < full.max_on_ms, "the heat budget ends it before its cap: {done:?}");
        assert!((f64::from(done.on_ms) - budget_cut_ms).abs() <= 2.0, "cut at the budget ({budget_cut_ms:.1} ms): {done:?}");
        let trip = wait_trip(t, TripReason::HeatBudget, Some(2), ms(100) + t.slack());
        assert!(trip.is_some(), "no HeatBudget trip after {done:?}");
        assert_interlocks_held(t, &limits);
        Ok(())
    }

    /// A request whose replies are all lost is resent with the same sequence number and CRC,
    /// and the board executes it once (firmware counters: one pulse, the rest duplicates).
    case retried_request_executed_once(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let before = b.counters()?;
        let stats_before = b.stats();
        t.faults().set_config(meshworm_driver::FaultConfig { drop_frame: 1.0, directions: meshworm_driver::FaultDirections::ToHost, ..Default::default() });
        let result = b.pulse(0, ms(50), Duty::FULL);
        t.faults().set_config(meshworm_driver::FaultConfig::default());
        assert!(matches!(result, Err(Error::Timeout { attempts: 4, .. })), "{result:?}");
        let after = b.counters()?;
        let retries = b.stats().retries - stats_before.retries;
        assert_eq!(after.pulses - before.pulses, 1, "executed once");
        assert!(retries >= 3);
        assert_eq!(u64::from(after.duplicates - before.duplicates), retries, "every resend answered from the duplicate filter");
        if let Some(spans) = spans_of(t, 0) {
            assert_eq!(spans.len(), 1, "emulator ground truth: one pulse");
        }
        Ok(())
    }

    /// Link cut (adapter unplugged) and restore: calls fail with Disconnected, the board's
    /// watchdog switches everything off, and after repair a reconnect opens a session again.
    case link_cut_and_restore(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        // 200 ‰: the heat account's steady state is 200 ms, so a long pulse fits the budget
        b.pulse(0, ms(1500), duty(200))?;
        t.faults().cut();
        assert!(matches!(b.heartbeat(), Err(Error::Disconnected(_))));
        assert!(matches!(b.session(), SessionState::Disconnected(_)));
        assert!(b.reconnect().is_err(), "reconnect while still cut");
        let watchdog = ms(u64::from(b.limits().watchdog_ms));
        t.idle(watchdog + ms(200) + t.slack())?;
        if let Some(sim) = t.sim() {
            assert!(lock_sim(sim).gate_duties().iter().all(|&d| d == 0.0), "emulator ground truth: all off");
        }
        t.faults().repair();
        b.reconnect()?;
        let tripped = b.wait_event(ms(200) + t.slack(), |e| matches!(e, Event::WatchdogTripped(_)))?;
        assert!(tripped.is_some(), "no WatchdogTripped event after the link returned");
        b.pulse(1, ms(20), Duty::FULL)?;
        Ok(())
    }
}
