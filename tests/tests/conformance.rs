//! Conformance: the handshake, every request, every Nack code, every limit refusal (each
//! naming its limit, the limit's value and what would have been admitted), every interlock,
//! the thermal protection, provisioning and boot information, the watchdog, telemetry, gait
//! timing, the closed loop and retries — the same cases on every target.
//!
//! Each case runs as `<case>::sim` (emulator in-process, virtual time), `<case>::pty`
//! (emulator over a pseudo-terminal, wall time) and `<case>::board` (a real board on
//! `MESHWORM_PORT`; skipped with a printed line without one). Checks that need ground truth
//! run only where [`Target::sim`] is available and say so.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use std::collections::BTreeSet;

use meshworm_driver::thermal::{ThermalLimit, ThermalModel};
use meshworm_driver::{ConnectError, Error, Event, Meshworm, SessionState, SimTransport};
use meshworm_protocol::{
    ClosedLoopPulse, Direction, Duty, ErrorCode, Gait, Hello, LimitKind, Limits, PROTOCOL_VERSION,
    Provisioning, Refusal, Request, ResetCause, SCHEMA_HASH, SensorWindow, Subscription, Telemetry,
    TripReason, Uplink,
};
use meshworm_sim::link::lock_sim;
use meshworm_tests::gates::{self, Bounds};
use meshworm_tests::tolerance::{SIM_RATE_FRAMES, TICK, WALL_RATE_TOLERANCE};
use meshworm_tests::{Target, TargetKind, TargetOptions, announce, suite, wire};

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn duty(permille: u16) -> Duty {
    Duty::from_permille(permille).unwrap()
}

/// The code of a plain refusal (`Nack`), or a description of what came instead.
fn refusal<T: std::fmt::Debug>(result: Result<T, Error>) -> Result<ErrorCode, String> {
    match result {
        Err(Error::Refused(code)) => Ok(code),
        other => Err(format!("expected a Nack, got {other:?}")),
    }
}

/// A plain refusal (`Nack(code)`): one that comes from no limit.
fn assert_refused<T: std::fmt::Debug>(result: Result<T, Error>, code: ErrorCode, what: &str) {
    assert_eq!(refusal(result), Ok(code), "{what}");
}

/// A limit refusal (`Refused`) with `code`, naming `limit` at `value`; returns it (for its
/// `allowed`).
fn assert_limit<T: std::fmt::Debug>(
    result: Result<T, Error>,
    code: ErrorCode,
    limit: LimitKind,
    value: i32,
    what: &str,
) -> Refusal {
    match result {
        Err(Error::Limit(refusal)) => {
            assert_eq!(
                (refusal.code, refusal.limit, refusal.limit_value),
                (code, limit, value),
                "{what}: {refusal}"
            );
            refusal
        }
        other => panic!("{what}: expected Refused({code:?}, {limit:?}), got {other:?}"),
    }
}

/// A limit refusal whose `allowed` is the limit itself (max on-time, max duty, a cap).
fn assert_at_limit<T: std::fmt::Debug>(
    result: Result<T, Error>,
    code: ErrorCode,
    limit: LimitKind,
    value: u16,
    what: &str,
) -> Refusal {
    let refusal = assert_limit(result, code, limit, i32::from(value), what);
    assert_eq!(
        refusal.allowed,
        u32::from(value),
        "{what}: what would have been admitted"
    );
    refusal
}

/// The provisioned limit of a thermal limit kind (0.1 °C).
fn thermal_limit_dc(p: &Provisioning, limit: ThermalLimit) -> i32 {
    i32::from(match limit {
        ThermalLimit::Wire => p.wire_limit_dc,
        ThermalLimit::Mesh => p.mesh_limit_dc,
    })
}

/// The thermal refusal of a full-drive pulse the coil cannot take: `Overheat`, naming the
/// provisioned wire limit (the paper's coil meets it first; a real board's other coil may
/// meet its mesh limit first, which is accepted there) and what fits.
fn assert_thermal_refusal<T: std::fmt::Debug>(
    t: &Target,
    result: Result<T, Error>,
    what: &str,
) -> Refusal {
    let p = t.board().provisioning();
    match result {
        Err(Error::Limit(r))
            if r.limit == LimitKind::MeshTemperature && t.kind() == TargetKind::Board =>
        {
            assert_eq!(
                (r.code, r.limit_value),
                (
                    ErrorCode::Overheat,
                    thermal_limit_dc(&p, ThermalLimit::Mesh)
                ),
                "{what}: {r}"
            );
            r
        }
        other => assert_limit(
            other,
            ErrorCode::Overheat,
            LimitKind::WireTemperature,
            thermal_limit_dc(&p, ThermalLimit::Wire),
            what,
        ),
    }
}

/// The board's thermal model (every target reports its provisioning at the handshake).
fn model(t: &Target) -> ThermalModel {
    t.thermal_model().unwrap_or_else(|| {
        panic!(
            "the board's provisioning cannot protect it: {:?}",
            t.board().provisioning()
        )
    })
}

/// Ground truth of the emulator behind the link (in-process or PTY; timing-independent):
/// no coil or mesh past its limit, the hottest wire at or below the scene's damage limit and
/// the hottest mesh below its glass transition.
fn assert_no_damage(t: &Target, what: &str) {
    let (Some(sim), Some(scene)) = (t.emulator(), t.scene()) else {
        return;
    };
    let truth = lock_sim(sim).truth();
    assert!(
        truth.damage.is_empty(),
        "{what}: emulator ground truth: {:?}",
        truth.damage
    );
    if let Some(wire) = &scene.wire {
        assert!(
            truth.wire_temperature_max_c <= wire.max_temperature_c,
            "{what}: emulator ground truth: wire at {:.1} °C (limit {} °C)",
            truth.wire_temperature_max_c,
            wire.max_temperature_c
        );
    }
    if let Some(mesh) = &scene.mesh_thermal {
        assert!(
            truth.mesh_temperature_max_c < mesh.glass_transition_c,
            "{what}: emulator ground truth: mesh at {:.1} °C (glass transition {} °C)",
            truth.mesh_temperature_max_c,
            mesh.glass_transition_c
        );
    }
    println!(
        "{what}: emulator ground truth: hottest wire {:.1} °C, hottest mesh {:.1} °C",
        truth.wire_temperature_max_c, truth.mesh_temperature_max_c
    );
}

/// On-spans of one channel from the gate history of the emulator behind the link
/// (in-process or PTY: edge times are device time, so this does not depend on the link).
fn device_spans_of(t: &Target, channel: usize) -> Option<Vec<gates::Span>> {
    t.emulator().map(|sim| {
        gates::spans(lock_sim(sim).gate_history())
            .into_iter()
            .filter(|s| s.channel == channel)
            .collect()
    })
}

fn whole_ms(d: Duration) -> u32 {
    u32::try_from(d.as_millis()).unwrap_or(u32::MAX)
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

/// The longest full-duty pulse a cold channel's heat account admits under `budget_ms` (the
/// board's own law, the protocol's `heat`), ms.
fn cold_full_duty_fit_ms(budget_ms: u16, tau_ms: u16) -> f64 {
    use meshworm_protocol::heat::{HEAT_ONE_MS, ms_until_budget};
    let budget = u32::from(budget_ms) * HEAT_ONE_MS;
    f64::from(ms_until_budget(0, 1000, budget, u32::from(u16::MAX), tau_ms).unwrap_or(0))
}

fn short_wave(segments: u8, period_ms: u16, pulse_ms: u16, cycles: Option<u16>) -> Gait {
    meshworm_protocol::gait::short_wave(
        segments,
        period_ms,
        pulse_ms,
        Duty::FULL,
        Direction::Forward,
        cycles,
    )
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
    wait_trip_of(t, &[reason], channel, timeout)
}

/// Waits for a safety trip of any of `reasons` (on `channel`, if given).
fn wait_trip_of(
    t: &Target,
    reasons: &[TripReason],
    channel: Option<u8>,
    timeout: Duration,
) -> Option<Event> {
    t.board()
        .wait_event(timeout, |e| {
            matches!(e, Event::SafetyTrip(trip) if reasons.contains(&trip.reason) && channel.is_none_or(|c| trip.channel == c))
        })
        .unwrap()
}

/// The trips the thermal protection cuts a pulse with.
const THERMAL_TRIPS: [TripReason; 2] = [TripReason::WireTemperature, TripReason::MeshTemperature];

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
        assert_eq!(b.request(&Request::GetProvisioning)?, Uplink::Provisioning(b.provisioning()));
        b.boot_info()?;
        let counters = b.counters()?;
        assert!(counters.executed >= 14, "{counters:?}");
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

    /// LimitExceeded, as `Refused` naming the limit: a pulse past max_on (what would have been
    /// admitted: max_on), a duty past 1000 ‰ (max_duty), and limits past each cap a host can
    /// pass (the first field above its cap, and the cap); the limits stay as they were.
    case nack_limit_exceeded(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let info = b.info();
        let (limits, caps) = (info.limits, info.caps);
        let too_long = ms(u64::from(limits.max_on_ms) + 1);
        assert_at_limit(b.pulse(0, too_long, Duty::FULL), ErrorCode::LimitExceeded, LimitKind::MaxOnTime, limits.max_on_ms, "pulse past max_on");
        // SetLimits past each cap below its field's range (a u16 cap of 65535 cannot be passed)
        let mut tried = 0;
        for (kind, cap, raise) in [
            (LimitKind::MaxOnTime, caps.max_on_ms, (|l: &mut Limits, v: u16| l.max_on_ms = v) as fn(&mut Limits, u16)),
            (LimitKind::HeatBudget, caps.heat_budget_ms, |l, v| l.heat_budget_ms = v),
            (LimitKind::MinCooldown, caps.min_cooldown_ms, |l, v| l.min_cooldown_ms = v),
            (LimitKind::MaxChannelsOn, u16::from(caps.max_channels_on), |l, v| l.max_channels_on = u8::try_from(v).unwrap_or(u8::MAX)),
            (LimitKind::Watchdog, caps.watchdog_ms, |l, v| l.watchdog_ms = v),
            (LimitKind::MaxDuty, caps.max_duty.permille(), |l, v| l.max_duty = Duty::from_raw_permille(v)),
        ] {
            let top = if kind == LimitKind::MaxChannelsOn { u16::from(u8::MAX) } else { u16::MAX };
            if cap >= top {
                println!("{kind:?}: cap {cap} is the top of its range, nothing above it to refuse");
                continue;
            }
            let mut raised = limits;
            raise(&mut raised, cap + 1);
            assert_at_limit(b.set_limits(&raised), ErrorCode::LimitExceeded, kind, cap, &format!("SetLimits with {kind:?} past its cap"));
            tried += 1;
        }
        assert!(tried >= 4, "max_on, channels, watchdog and duty have caps below their range");
        assert_eq!(b.get_limits()?, limits, "a refused SetLimits changes nothing");
        // a duty above 1000 ‰ (no valid Duty; sent raw): refused at max_duty
        let bad = b.request(&Request::Pulse(meshworm_protocol::Pulse { channel: 0, duration_ms: 10, duty: Duty::from_raw_permille(1500) }))?;
        let max_duty = limits.max_duty.permille();
        assert_eq!(
            bad,
            Uplink::Refused(Refusal { code: ErrorCode::LimitExceeded, limit: LimitKind::MaxDuty, limit_value: i32::from(max_duty), allowed: u32::from(max_duty) }),
            "duty above 1000 ‰"
        );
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
        let start = b.now();
        b.pulse(0, ms(50), Duty::FULL)?;
        b.sleep(ms(50) + t.slack())?;
        let refusal = assert_limit(b.pulse(0, ms(50), Duty::FULL), ErrorCode::CoolingDown, LimitKind::MinCooldown, 500, "inside the cool-down");
        // `allowed` is the time left: the pulse ended 50 ms after it was asked for at the
        // earliest, and the refusal was made before its reply came back
        let off_for_at_most = whole_ms(b.now() - start).saturating_sub(50);
        assert!(
            refusal.allowed <= 500 && refusal.allowed + off_for_at_most >= 500,
            "{refusal}: at most {off_for_at_most} ms of the cool-down had passed"
        );
        // after waiting what the board said was left, the channel may start again (on wall
        // clocks with slack for a board clock slower than the host's)
        let wait = ms(u64::from(refusal.allowed));
        b.sleep(if t.kind().wall_clock() { wait + t.slack() } else { wait })?;
        b.pulse(0, ms(50), Duty::FULL)?;
        b.sleep(ms(60) + t.slack())?;
        assert_interlocks_held(t, &limits);
        if let Some(spans) = spans_of(t, 0) {
            assert_eq!(spans.len(), 2, "emulator ground truth: two pulses ran, {spans:?}");
            let gap = spans[1].on - spans[0].off.expect("the first pulse ended");
            assert!(gap <= ms(500) + 3 * TICK, "emulator ground truth: restarted {gap:?} after the first pulse, 500 ms cool-down: `allowed` was the real time left");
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
        // 300 ms at 500 ‰ is well inside what the thermal protection admits (≈ 0.54 s from a
        // rest on the paper's coil), so the only limit the extra channel can meet is the
        // channel budget: refused naming it, with no channel free
        for channel in 0..cap {
            b.pulse(channel, ms(300), duty(500))?;
        }
        let refusal = assert_limit(b.pulse(cap, ms(300), duty(500)), ErrorCode::ChannelBudget, LimitKind::MaxChannelsOn, i32::from(cap), "one channel past the cap");
        assert_eq!(refusal.allowed, 0, "no channel free: {refusal}");
        // a gait contracting more segments per slot than the cap: refused whatever runs
        let segments = gait_segments(t);
        if cap < segments {
            let mut gait = short_wave(segments, 2000, 100, None);
            gait.wave_length = cap + 1;
            assert_at_limit(b.start_gait(&gait), ErrorCode::ChannelBudget, LimitKind::MaxChannelsOn, u16::from(cap), "gait past the cap");
        }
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
        assert_at_limit(b.pulse(0, ms(u64::from(max_on) + 1), duty(200)), ErrorCode::LimitExceeded, LimitKind::MaxOnTime, max_on, "past max_on");
        // 600 ms at 400 ‰: inside what the thermal protection admits (≈ 0.7 s from a rest on
        // the paper's coil), so only max_on can cut it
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

    /// Interlock heat budget (I²t), the optional host budget (at its boot default of 65535 ms
    /// it never binds, so the case lowers it first): a start that would pass the budget is
    /// refused naming it and the on-time that fits, which is then admitted; a closed loop
    /// allowed only part of its time cap is cut with SafetyTrip(HeatBudget).
    case interlock_heat_budget(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        // 100 ms: a full-duty pulse from cold may then last ≈ 105 ms, far less than the
        // thermal protection admits (≈ 235 ms from a rest on the paper's coil), so the budget
        // is what binds — also on a board whose coil is not fully rested
        let limits = b.set_limits(&limits_with(t, |l| l.heat_budget_ms = 100))?;
        assert_eq!(limits.heat_budget_ms, 100);
        // from cold, a full-duty pulse fits while the board's account stays within the budget
        let full_duty_limit_ms = cold_full_duty_fit_ms(limits.heat_budget_ms, t.heat_tau_ms());
        let too_long = full_duty_limit_ms.ceil() as u64 + 5;
        println!("full-duty pulse from cold: {full_duty_limit_ms:.1} ms allowed by the budget; asking {too_long} ms");
        let refusal = assert_limit(b.pulse(0, ms(too_long), Duty::FULL), ErrorCode::LimitExceeded, LimitKind::HeatBudget, 100, "a single pulse from cold past the heat budget");
        // the on-time that fits: the budget's from cold at most (a warm account fits less);
        // exactly on the emulators, whose channel 0 has not been on since power-on
        assert!(f64::from(refusal.allowed) <= full_duty_limit_ms + 1.0 && refusal.allowed > 0, "{refusal}");
        if t.emulator().is_some() {
            assert!((f64::from(refusal.allowed) - full_duty_limit_ms).abs() <= 1.0, "{refusal}: a cold account fits {full_duty_limit_ms:.1} ms");
        }
        // exactly `allowed` is admitted (the account only leaks meanwhile)
        let fits = u64::from(refusal.allowed);
        b.pulse(0, ms(fits), Duty::FULL)?;
        b.sleep(ms(fits + u64::from(limits.min_cooldown_ms) + 50) + t.slack())?;
        let again = assert_limit(b.pulse(0, ms(fits), Duty::FULL), ErrorCode::LimitExceeded, LimitKind::HeatBudget, 100, "second pulse past the heat budget (the first has not leaked away)");
        assert!(again.allowed < refusal.allowed, "less fits on a warm account: {again} after {refusal}");
        let done = b.closed_loop_pulse(&ClosedLoopPulse { channel: 1, target_counts: 1023, max_on_ms: 1500, duty: Duty::FULL })?;
        assert!(!done.reached, "{done:?}");
        assert!(done.on_ms < 1500, "the heat budget must end it before its cap: {done:?}");
        assert!(f64::from(done.on_ms) <= full_duty_limit_ms + 1.0, "cut at the budget: {done:?}");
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
        assert_at_limit(b.pulse(0, ms(50), duty(600)), ErrorCode::LimitExceeded, LimitKind::MaxDuty, 500, "above max_duty");
        let mut gait = short_wave(gait_segments(t), 1000, 100, None);
        gait.duty = duty(600);
        assert_at_limit(b.start_gait(&gait), ErrorCode::LimitExceeded, LimitKind::MaxDuty, 500, "gait above max_duty");
        let closed = ClosedLoopPulse { channel: 1, target_counts: 1023, max_on_ms: 50, duty: duty(600) };
        assert_at_limit(b.closed_loop_pulse(&closed), ErrorCode::LimitExceeded, LimitKind::MaxDuty, 500, "closed loop above max_duty");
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
    /// time cap — whichever first — and says which; a closed loop the coil cannot take for its
    /// whole cap is cut by the thermal protection at the last admissible tick, with a trip.
    case closed_loop_reaches_target_or_cap(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let pulse = ClosedLoopPulse { channel: 0, target_counts: 20, max_on_ms: 400, duty: Duty::FULL };
        let done = b.closed_loop_pulse(&pulse)?;
        println!("closed loop: {done:?}");
        if done.reached {
            assert!(done.end_counts.abs_diff(done.start_counts) >= pulse.target_counts, "{done:?}");
            assert!(done.on_ms <= pulse.max_on_ms, "{done:?}");
        } else if done.on_ms + 1 < pulse.max_on_ms {
            // at full drive the thermal protection may end it first (≈ 235–282 ms on the
            // paper's coil): then it says so
            let trip = wait_trip_of(t, &THERMAL_TRIPS, Some(0), ms(100) + t.slack());
            assert!(trip.is_some(), "ended early without reaching and without a thermal trip: {done:?}");
        }
        b.sleep(ms(u64::from(b.limits().min_cooldown_ms)) + t.slack())?;
        // an unreachable target ends exactly at the cap (board-measured on_ms); 250 ms at
        // 500 ‰ is well inside what the thermal protection admits (≈ 0.54 s from a rest)
        let capped = ClosedLoopPulse { channel: 1, target_counts: 1023, max_on_ms: 250, duty: duty(500) };
        let done = b.closed_loop_pulse(&capped)?;
        assert!(!done.reached, "{done:?}");
        assert!(done.on_ms.abs_diff(250) <= 1, "on for {} ms, cap 250", done.on_ms);
        if let Some(spans) = spans_of(t, 1) {
            let on = spans[0].off.expect("emulator ground truth: the pulse ended") - spans[0].on;
            assert!(on.abs_diff(ms(250)) <= TICK, "emulator ground truth: on for {on:?}");
        }
        // the same at full drive with a long cap: the thermal protection ends it before the
        // cap — never later than the coldest coil could take — with a thermal SafetyTrip
        let limits = b.limits();
        let model = model(t);
        let cap = 1500u16;
        let (coldest, _) = model.allowed_on_ms(model.cold(), 1.0, 1.0, u32::from(cap));
        let full = ClosedLoopPulse { channel: 2, target_counts: 1023, max_on_ms: cap, duty: Duty::FULL };
        let done = b.closed_loop_pulse(&full)?;
        println!("full-drive closed loop: {done:?}; the coldest coil takes {coldest} ms");
        assert!(!done.reached, "{done:?}");
        if coldest < u32::from(cap) {
            assert!(done.on_ms < cap, "the thermal protection ends it before its cap: {done:?}");
            assert!(u32::from(done.on_ms) <= coldest, "cut no later than the coldest coil takes ({coldest} ms): {done:?}");
            let trip = wait_trip_of(t, &THERMAL_TRIPS, Some(2), ms(100) + t.slack());
            assert!(trip.is_some(), "no thermal trip after {done:?}");
        } else {
            announce(&format!("closed_loop_reaches_target_or_cap: this board's coil takes {cap} ms at full drive; no thermal cut to see"));
        }
        // emulators (device-time ground truth): channel 2 was cold since power-on, so the
        // board's bound at the switch-on is known exactly, and the cut is the model's last
        // admissible millisecond
        if let Some(spans) = device_spans_of(t, 2) {
            let span = spans[0];
            let at = whole_ms(span.on);
            let state = model.evolve(model.cold(), 0.0, at);
            let (expected, limit) = model.allowed_on_ms(state, 1.0, 1.0, u32::from(cap));
            assert_eq!(limit, Some(ThermalLimit::Wire), "the paper's coil: the wire binds first");
            assert!(u32::from(done.on_ms).abs_diff(expected) <= 1, "cut at {} ms, the model's last admissible tick from t = {at} ms is {expected} ms", done.on_ms);
            let on = span.off.expect("the pulse ended") - span.on;
            assert!(on.abs_diff(ms(u64::from(expected))) <= 2 * TICK, "emulator ground truth: on for {on:?}, expected {expected} ms");
        }
        assert_no_damage(t, "closed loops");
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

    /// Every limit a request can meet refuses it with `Refused`, naming the limit, the limit's
    /// value and what the request could have had: max on-time (pulse, closed loop, gait),
    /// max duty, the cool-down (a pulse in it: ms left; a gait whose schedule leaves less: the
    /// off-time it leaves), channels on at once (SetLimits past the cap: the cap; a gait past
    /// it), the watchdog (SetLimits past its cap), the heat budget (the on-time that fits) and
    /// the wire temperature (the on-time that fits now). The mesh temperature needs seconds of
    /// drive: `overheat_mesh_limit_after_sustained_drive`.
    case every_limit_kind_is_named_in_its_refusal(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let info = b.info();
        let (limits, caps) = (info.limits, info.caps);
        let max_on = limits.max_on_ms;
        let mut seen: BTreeSet<String> = BTreeSet::new();
        let mut note = |r: Refusal| {
            println!("refused: {r}");
            seen.insert(format!("{:?}", r.limit));
        };
        // max on-time: whatever asks for more
        let past = max_on.saturating_add(1);
        note(assert_at_limit(b.pulse(0, ms(u64::from(past)), Duty::FULL), ErrorCode::LimitExceeded, LimitKind::MaxOnTime, max_on, "pulse"));
        note(assert_at_limit(b.closed_loop_pulse(&ClosedLoopPulse { channel: 0, target_counts: 1023, max_on_ms: past, duty: Duty::FULL }), ErrorCode::LimitExceeded, LimitKind::MaxOnTime, max_on, "closed loop"));
        let segments = gait_segments(t);
        note(assert_at_limit(b.start_gait(&short_wave(segments, 60_000, past, None)), ErrorCode::LimitExceeded, LimitKind::MaxOnTime, max_on, "gait pulse"));
        // max duty, lowered to 500 ‰
        b.set_limits(&limits_with(t, |l| l.max_duty = duty(500)))?;
        note(assert_at_limit(b.pulse(0, ms(10), duty(501)), ErrorCode::LimitExceeded, LimitKind::MaxDuty, 500, "pulse above max_duty"));
        b.set_limits(&limits)?;
        // watchdog and channels: SetLimits past their caps names the cap
        if caps.watchdog_ms < u16::MAX {
            let raised = limits_with(t, |l| l.watchdog_ms = caps.watchdog_ms + 1);
            note(assert_at_limit(b.set_limits(&raised), ErrorCode::LimitExceeded, LimitKind::Watchdog, caps.watchdog_ms, "watchdog past its cap"));
        }
        let raised = limits_with(t, |l| l.max_channels_on = caps.max_channels_on.saturating_add(1));
        note(assert_at_limit(b.set_limits(&raised), ErrorCode::LimitExceeded, LimitKind::MaxChannelsOn, u16::from(caps.max_channels_on), "channels past their cap"));
        // cool-down: a gait that pulses one segment every 250 ms for 200 ms leaves it 50 ms
        // off, less than the cool-down; allowed = the off-time the schedule leaves
        let cooldown = limits.min_cooldown_ms;
        if cooldown > 50 {
            let r = assert_limit(b.start_gait(&short_wave(1, 250, 200, None)), ErrorCode::CoolingDown, LimitKind::MinCooldown, i32::from(cooldown), "gait inside the cool-down");
            assert_eq!(r.allowed, 50, "{r}: the off-time the gait's schedule leaves");
            note(r);
        }
        // and a pulse inside it: the ms left
        let start = b.now();
        b.pulse(3, ms(20), Duty::FULL)?;
        b.sleep(ms(20) + t.slack())?;
        let r = assert_limit(b.pulse(3, ms(20), Duty::FULL), ErrorCode::CoolingDown, LimitKind::MinCooldown, i32::from(cooldown), "pulse inside the cool-down");
        let passed = whole_ms(b.now() - start).saturating_sub(20);
        assert!(r.allowed <= u32::from(cooldown) && r.allowed + passed >= u32::from(cooldown), "{r}: at most {passed} ms of it passed");
        note(r);
        // heat budget, lowered to 100 ms (≈ 105 ms of full duty from cold): the on-time that fits
        b.set_limits(&limits_with(t, |l| l.heat_budget_ms = 100))?;
        let r = assert_limit(b.pulse(1, ms(150), Duty::FULL), ErrorCode::LimitExceeded, LimitKind::HeatBudget, 100, "past the heat budget");
        let cold_fit = cold_full_duty_fit_ms(100, t.heat_tau_ms());
        assert!(r.allowed > 0 && f64::from(r.allowed) <= cold_fit + 1.0, "{r}: a cold account fits {cold_fit:.1} ms");
        note(r);
        b.set_limits(&limits)?;
        // wire temperature: a full-drive max_on pulse (no coil of the paper's kind takes it)
        let model = model(t);
        let (coldest, _) = model.allowed_on_ms(model.cold(), 1.0, 1.0, u32::from(max_on));
        if coldest < u32::from(max_on) {
            let r = assert_thermal_refusal(t, b.pulse(2, ms(u64::from(max_on)), Duty::FULL), "full drive for max_on");
            assert!(r.allowed > 0 && r.allowed <= coldest, "{r}: the coldest coil takes {coldest} ms");
            note(r);
        } else {
            announce(&format!("every_limit_kind_is_named_in_its_refusal: this board's coil takes {max_on} ms at full drive (no Overheat refusal to see)"));
        }
        b.all_off()?;
        let mut expected: BTreeSet<String> = [
            LimitKind::MaxOnTime, LimitKind::MaxDuty, LimitKind::MaxChannelsOn, LimitKind::MinCooldown,
            LimitKind::HeatBudget, LimitKind::Watchdog, LimitKind::WireTemperature,
        ]
        .iter()
        .map(|k| format!("{k:?}"))
        .collect();
        if t.kind() == TargetKind::Board {
            // a board may have caps at the top of their range, or a coil that takes max_on
            expected.retain(|k| seen.contains(k) || !matches!(k.as_str(), "Watchdog" | "WireTemperature"));
        }
        assert!(expected.is_subset(&seen), "every limit kind refused and named: {seen:?}");
        assert_no_damage(t, "limit refusals");
        Ok(())
    }

    /// The thermal protection refuses a full-drive pulse the coil cannot take
    /// (`Refused{Overheat, WireTemperature}`, the provisioned wire limit, and the on-time that
    /// fits now), and then admits exactly that on-time. The channel is warmed first so its
    /// bound is falling when asked (a coil cold from power-on holds a latent-heat credit that
    /// fades, so its admission would shrink between the refusal and the retry).
    case overheat_refuses_a_too_long_full_drive_pulse(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let model = model(t);
        let max_on = b.limits().max_on_ms;
        let (coldest, _) = model.allowed_on_ms(model.cold(), 1.0, 1.0, u32::from(max_on));
        if coldest >= u32::from(max_on) {
            assert_eq!(t.kind(), TargetKind::Board, "the paper's coil cannot take {max_on} ms at full drive");
            announce(&format!("overheat_refuses_a_too_long_full_drive_pulse: this board's coil takes {max_on} ms at full drive; nothing to refuse"));
            return Ok(());
        }
        let channel = 0u8;
        b.pulse(channel, ms(100), Duty::FULL)?;
        b.sleep(ms(100 + u64::from(b.limits().min_cooldown_ms)) + t.slack())?;
        let asked_at = t.device_now();
        let result = b.pulse(channel, ms(u64::from(max_on)), Duty::FULL);
        let answered_at = t.device_now();
        let refusal = assert_thermal_refusal(t, result, "full drive for max_on");
        println!("refused: {refusal} (the coldest coil takes {coldest} ms)");
        assert!(refusal.allowed > 0 && refusal.allowed <= coldest, "{refusal}");
        // emulators: the board's bound is known from the device-time gate history (cold at
        // power-on, 100 ms on, off since), so `allowed` is the model's, for some instant
        // between the request and its reply
        if let (Some(spans), Some(asked), Some(answered)) = (device_spans_of(t, usize::from(channel)), asked_at, answered_at) {
            let warm = spans[0];
            let (on, off) = (whole_ms(warm.on), whole_ms(warm.off.expect("the warm-up pulse ended")));
            let at = |now: u32| {
                let s = model.evolve(model.evolve(model.cold(), 0.0, on), 1.0, off - on);
                model.allowed_on_ms(model.evolve(s, 0.0, now - off), 1.0, 1.0, u32::from(max_on)).0
            };
            let (low, high) = (at(whole_ms(asked)), at(whole_ms(answered) + 1));
            assert!((low..=high).contains(&refusal.allowed), "{refusal}: the model admits {low}..={high} ms then");
        }
        // exactly `allowed` is admitted, runs whole and ends without a trip
        b.pulse(channel, ms(u64::from(refusal.allowed)), Duty::FULL)?;
        b.sleep(ms(u64::from(refusal.allowed) + 100) + t.slack())?;
        let events = b.take_events();
        assert!(!events.iter().any(|e| matches!(e, Event::SafetyTrip(trip) if trip.channel == channel)), "admitted whole, so never cut: {events:?}");
        if let Some(spans) = device_spans_of(t, usize::from(channel)) {
            assert_eq!(spans.len(), 2, "emulator ground truth: {spans:?}");
            let on = spans[1].off.expect("the pulse ended") - spans[1].on;
            assert!(on.abs_diff(ms(u64::from(refusal.allowed))) <= TICK, "emulator ground truth: on for {on:?}");
        }
        assert_no_damage(t, "the longest pulse admitted");
        Ok(())
    }

    /// The mesh limit: a drive level the wire takes pulse after pulse but whose mesh bound
    /// climbs past the mesh limit, pulsed at max_on until the board refuses with
    /// `Refused{Overheat, MeshTemperature}`, naming the mesh limit and an on-time shorter than
    /// asked. The drive level and the number of pulses come from the board's own thermal
    /// model (`meshworm_driver::thermal`), so the case follows the board's provisioning.
    case overheat_mesh_limit_after_sustained_drive(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let p = b.provisioning();
        let model = model(t);
        let limits = b.limits();
        let max_on = u32::from(limits.max_on_ms);
        // the host's prediction of a max_on pulse train at `rate` (pulse, cool-down with
        // `gap` ms of off-time, repeat) from state `s`: how many pulses fit, and which limit
        // refuses the next one (`None`: none within 40)
        let train = |rate: f64, gap: u32, mut s| {
            for n in 0..40 {
                match model.allowed_on_ms(s, rate, rate, max_on) {
                    (ms, Some(limit)) if ms < max_on => return (n, Some(limit)),
                    _ => s = model.evolve(model.evolve(s, rate, max_on), 0.0, gap),
                }
            }
            (40, None)
        };
        // the off-time between two pulses: the host waits the cool-down and 10 ms after the
        // pulse's end, plus however late its clock and the link are
        let gap_min = u32::from(limits.min_cooldown_ms) + 10;
        let gap_max = gap_min + if t.kind().wall_clock() { 300 } else { 20 };
        // the lowest drive whose train is refused by the mesh limit (after at least one
        // pulse), whatever the off-time and from a cold or a rested coil
        let found = (50..=1000u16).step_by(10).find(|&permille| {
            let rate = f64::from(permille) / 1000.0;
            [gap_min, gap_max].iter().all(|&g| {
                [model.cold(), model.settled()].iter().all(|&s| matches!(train(rate, g, s), (n, Some(ThermalLimit::Mesh)) if n >= 1))
            })
        });
        let Some(permille) = found else {
            assert_eq!(t.kind(), TargetKind::Board, "the paper's coil has a drive level whose mesh binds first");
            announce(&format!("overheat_mesh_limit_after_sustained_drive: no drive level meets this board's mesh limit before its wire limit ({p:?})"));
            return Ok(());
        };
        let drive = duty(permille);
        let rate = f64::from(permille) / 1000.0;
        let (from_rest, _) = train(rate, gap_min, model.settled());
        let (from_cold, _) = train(rate, gap_max, model.cold());
        println!("{drive}: the model admits {from_rest}..={from_cold} pulses of {max_on} ms before the mesh limit binds");
        let channel = 1u8;
        let mut pulses = 0;
        let (refusal, asked_at, answered_at) = loop {
            let asked = t.device_now();
            let result = b.pulse(channel, ms(u64::from(max_on)), drive);
            let answered = t.device_now();
            match result {
                Ok(()) => {
                    pulses += 1;
                    assert!(pulses < 40, "{pulses} pulses of {max_on} ms at {drive} admitted");
                    b.sleep(ms(u64::from(max_on) + u64::from(gap_min)) + t.slack())?;
                }
                other => break (assert_limit(other, ErrorCode::Overheat, LimitKind::MeshTemperature, thermal_limit_dc(&p, ThermalLimit::Mesh), "sustained drive"), asked, answered),
            }
        };
        println!("after {pulses} pulses: {refusal}");
        assert!(pulses >= 1, "a rested coil takes one pulse at {drive}");
        // emulators: replay the device-time gate history through the model (the coil cold at
        // power-on): every pulse was admissible whole when it started, and the refusal is the
        // model's at some instant between the request and its reply
        if let (Some(spans), Some(asked), Some(answered)) = (device_spans_of(t, usize::from(channel)), asked_at, answered_at) {
            assert_eq!(spans.len(), pulses, "emulator ground truth: {spans:?}");
            let (mut state, mut edge) = (model.cold(), 0u32);
            for span in &spans {
                let (on, off) = (whole_ms(span.on), whole_ms(span.off.expect("the pulse ended")));
                state = model.evolve(state, 0.0, on - edge);
                assert_eq!(model.allowed_on_ms(state, rate, rate, max_on).0, max_on, "the pulse at {on} ms was admissible whole");
                state = model.evolve(state, rate, off - on);
                edge = off;
            }
            let replies: Vec<_> = (whole_ms(asked)..=whole_ms(answered) + 1)
                .map(|now| model.allowed_on_ms(model.evolve(state, 0.0, now - edge), rate, rate, max_on))
                .collect();
            assert!(replies.contains(&(refusal.allowed, Some(ThermalLimit::Mesh))), "{refusal}: the model's answers then: {replies:?}");
        } else {
            assert!(pulses <= from_cold, "{pulses} pulses admitted; the model allows at most {from_cold} with rests of up to {gap_max} ms");
        }
        assert!(refusal.allowed < max_on, "{refusal}");
        assert_no_damage(t, "sustained drive to the mesh limit");
        if t.kind() == TargetKind::Board {
            // let this coil's mesh relax (three of its time constants) before the next case
            b.sleep(ms(3 * u64::from(p.mesh_time_constant_ms)))?;
        }
        Ok(())
    }

    /// GetProvisioning and GetBootInfo are answered with and without a session (reading
    /// changes nothing, so a host can learn what the board is built for and why it reset
    /// before any Hello); without a session everything else stays refused. On the emulators
    /// a brown-out is then seen in GetBootInfo before the next Hello.
    case provisioning_and_boot_info_without_and_with_a_session(t) [sim, pty, board] with TargetOptions::default() => {
        let b = t.board();
        let p = b.provisioning();
        assert!(ThermalModel::new(&p).is_ok(), "the board reports a provisioning that protects its hardware: {p:?}");
        // with a session
        assert_eq!(b.request(&Request::GetProvisioning)?, Uplink::Provisioning(p));
        let before = t.device_now();
        let first = b.boot_info()?;
        let after = t.device_now();
        if let (Some(before), Some(after), Some(scene)) = (before, after, t.scene()) {
            let warm = scene.environment.initial_temperature_c.is_some_and(|c| c > scene.environment.ambient_c);
            assert_eq!(first.cause, if warm { ResetCause::BrownOut } else { ResetCause::PowerOn }, "a fresh emulator");
            let uptime = ms(u64::from(first.uptime_ms));
            assert!(uptime + TICK >= before && uptime <= after, "uptime {uptime:?}, device time {before:?}..{after:?}");
        }
        let slept = b.now();
        b.sleep(ms(200))?;
        let second = b.boot_info()?;
        let slept = b.now() - slept;
        assert_eq!(second.cause, first.cause);
        let grew = second.uptime_ms.wrapping_sub(first.uptime_ms);
        if t.kind().wall_clock() {
            assert!(grew >= 150 && grew <= whole_ms(slept + t.slack()) * 11 / 10, "uptime grew {grew} ms over {slept:?}");
        } else {
            assert!((200..=whole_ms(slept)).contains(&grew), "uptime grew {grew} ms over {slept:?}");
        }
        // without a session: a Hello the board refuses ends it
        let hello = Request::Hello(Hello { protocol_version: PROTOCOL_VERSION, schema_hash: SCHEMA_HASH ^ 0xbeef });
        let got = t.raw_request(0x7200, &hello, ms(500) + t.slack())?;
        assert_eq!(got.reply, Some(Uplink::Nack(ErrorCode::VersionMismatch)), "{got:?}");
        let got = t.raw_request(0x7201, &Request::GetProvisioning, ms(500) + t.slack())?;
        assert_eq!(got.reply, Some(Uplink::Provisioning(p)), "GetProvisioning without a session: {got:?}");
        let got = t.raw_request(0x7202, &Request::GetBootInfo, ms(500) + t.slack())?;
        match got.reply {
            Some(Uplink::BootInfo(info)) => {
                assert_eq!(info.cause, first.cause, "losing the session is no reset");
                assert!(info.uptime_ms.wrapping_sub(second.uptime_ms) < 1 << 31, "uptime runs on: {info:?} after {second:?}");
            }
            other => panic!("GetBootInfo without a session: {other:?}"),
        }
        let got = t.raw_request(0x7203, &Request::Pulse(meshworm_protocol::Pulse { channel: 0, duration_ms: 10, duty: Duty::FULL }), ms(500) + t.slack())?;
        assert_eq!(got.reply, Some(Uplink::Nack(ErrorCode::NoSession)), "reading opened no session: {got:?}");
        // the driver sees the lost session as a board reset and recovers with a new Hello
        assert!(matches!(b.heartbeat(), Err(Error::BoardReset { .. })));
        b.reconnect()?;
        assert_eq!(b.provisioning(), p, "read again at the handshake");
        assert_eq!(b.boot_info()?.cause, first.cause);
        // emulators: after a brown-out (which ends the session) GetBootInfo says so at once
        if let Some(sim) = t.emulator() {
            lock_sim(sim).reset(ResetCause::BrownOut);
            let got = t.raw_request(0x7204, &Request::GetBootInfo, ms(500) + t.slack())?;
            match got.reply {
                Some(Uplink::BootInfo(info)) => {
                    assert_eq!(info.cause, ResetCause::BrownOut, "{info:?}");
                    assert!(ms(u64::from(info.uptime_ms)) <= ms(500) + t.slack(), "counted from the reset: {info:?}");
                }
                other => panic!("GetBootInfo after a brown-out: {other:?}"),
            }
            let got = t.raw_request(0x7205, &Request::GetProvisioning, ms(500) + t.slack())?;
            assert_eq!(got.reply, Some(Uplink::Provisioning(p)), "a reset changes nothing the board is built for");
            b.reconnect()?;
            assert_eq!(b.boot_info()?.cause, ResetCause::BrownOut);
        }
        Ok(())
    }

    /// The provisioning the driver reads at the handshake is the one the emulator built its
    /// board with from the scene ([`meshworm_sim::board::firmware_config`]), for every
    /// built-in scene (a scene without a coil keeps the firmware's default, the paper's coil).
    case provisioning_is_the_emulated_boards_emulator_only(t) [sim] with TargetOptions::default() => {
        let scene = t.scene().expect("an emulated target has a scene");
        let built = meshworm_sim::board::firmware_config(scene).provisioning;
        assert_eq!(t.board().provisioning(), built);
        assert_eq!(lock_sim(t.sim().unwrap()).firmware_config().provisioning, built);
        for name in meshworm_sim::scene::Scene::builtin_names() {
            let scene = meshworm_sim::scene::Scene::builtin(name)?;
            let (transport, _sim) = SimTransport::for_scene(&scene, 1)?;
            let board = Meshworm::builder().transport(transport).open()?;
            let expected = meshworm_sim::board::firmware_config(&scene).provisioning;
            assert_eq!(board.provisioning(), expected, "scene {name}");
            match meshworm_sim::provision::provisioning(&scene) {
                Ok(Some(from_scene)) => {
                    assert_eq!(expected, from_scene, "scene {name}: provisioned from its coil");
                    let wire = scene.wire.as_ref().unwrap();
                    assert_eq!(f64::from(expected.wire_limit_dc), (wire.max_temperature_c * 10.0).floor(), "scene {name}");
                }
                Ok(None) => assert_eq!(expected, meshworm_firmware::Config::ATMEGA88PA.provisioning, "scene {name}: no coil, the default"),
                Err(e) => panic!("scene {name} loaded but cannot be provisioned: {e:?}"),
            }
        }
        Ok(())
    }
}
