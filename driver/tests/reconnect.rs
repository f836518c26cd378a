//! The reconnect policy (`Builder::reconnect`) against the emulator in-process, in virtual
//! time: a brown-out mid-gait, a port unplugged mid-gait that comes back, an actuating call
//! caught in a gap, giving up, and the options it refuses. (Killing and restarting the PTY
//! server is in `pty.rs`.)
#![cfg(feature = "sim")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_driver::{
    ConnectError, CutMode, Error, Event, FaultConfig, FaultHandle, FaultyLink, Gap, GapCause,
    MAX_RETRIES, Meshworm, ReconnectPolicy, SessionState, SimTransport, TelemetryItem,
};
use meshworm_protocol::{Duty, Limits, ResetCause, SensorWindow, Subscription};
use meshworm_sim::SharedSim;
use meshworm_sim::link::lock_sim;

type Board = Meshworm<FaultyLink<SimTransport>>;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn open(
    scene: &str,
    seed: u64,
    policy: Option<ReconnectPolicy>,
) -> (Board, SharedSim, FaultHandle) {
    let (transport, sim) = SimTransport::builtin(scene, seed).unwrap();
    let link = FaultyLink::new(transport, FaultConfig::default(), seed);
    let faults = link.handle();
    let mut builder = Meshworm::builder().transport(link).timeout(ms(100));
    if let Some(policy) = policy {
        builder = builder.reconnect(policy);
    }
    let board = builder.open().unwrap();
    lock_sim(&sim).record_gate_history();
    (board, sim, faults)
}

fn subscription() -> Subscription {
    Subscription {
        period_ms: 50,
        sensors: SensorWindow { first: 0, count: 5 },
        channels_first: 0,
    }
}

fn gaps(events: &[Event]) -> Vec<Gap> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Reconnected(gap) => Some(gap.clone()),
            _ => None,
        })
        .collect()
}

/// Gate edges (channel, on?) at or after `t`.
fn edges_since(sim: &SharedSim, t: Duration) -> Vec<(usize, bool, Duration)> {
    lock_sim(sim)
        .gate_history()
        .iter()
        .filter(|e| e.time >= t)
        .map(|e| (e.channel, e.duty > 0.0, e.time))
        .collect()
}

#[test]
fn a_brown_out_mid_gait_is_ridden_out_and_the_experiment_is_told() {
    let (board, sim, _) = open("paper", 21, Some(ReconnectPolicy::default()));
    let lowered = Limits {
        max_on_ms: 1500,
        ..board.limits()
    };
    board.set_limits(&lowered).unwrap();
    board.subscribe(&subscription()).unwrap();
    let gait = meshworm_driver::gait::short_wave(5, 2500, 200, Duty::FULL, None);
    board.start_gait(&gait).unwrap();
    board.sleep(ms(3100)).unwrap(); // cycle 2, slot 1: segment 1 mid-pulse
    let reset_at = {
        let mut s = lock_sim(&sim);
        assert!(s.gate_duties().iter().any(|&d| d > 0.0), "a segment is on");
        s.reset(ResetCause::BrownOut);
        s.now()
    };
    // the application just goes on waiting: the policy rides the reset out
    board.sleep(ms(2000)).unwrap();
    assert_eq!(board.session(), SessionState::Open);
    let events = board.take_events();
    let gaps = gaps(&events);
    assert_eq!(gaps.len(), 1, "{events:?}");
    let gap = &gaps[0];
    println!("{gap}");
    assert_eq!(gap.cause, GapCause::BoardReset(Some(ResetCause::BrownOut)));
    assert_eq!(gap.boot.map(|b| b.cause), Some(ResetCause::BrownOut));
    assert_eq!(gap.board_restarted(), Some(true));
    assert_eq!(
        gap.restored_limits,
        Some(lowered),
        "the lowered limits are back"
    );
    assert_eq!(board.limits(), lowered);
    assert_eq!(gap.restored_subscription, Some(subscription()));
    assert!(gap.lost_at >= reset_at);
    assert_eq!(board.stats().reconnects, 1);
    // ground truth: off at the reset and nothing switched on since (the gait is not resumed)
    assert!(
        edges_since(&sim, reset_at).iter().all(|(_, on, _)| !on),
        "no channel on after the reset: {:?}",
        edges_since(&sim, reset_at)
    );
    // the telemetry stream carries the gap where it fell, and flows again after it
    let items = board.take_telemetry_marked();
    let at = items
        .iter()
        .position(|i| matches!(i, TelemetryItem::Gap(_)))
        .expect("the gap is marked");
    let frames_before = items[..at].len();
    let after: Vec<_> = items[at + 1..]
        .iter()
        .map(|i| match i {
            TelemetryItem::Frame(f) => f.clone(),
            TelemetryItem::Gap(g) => panic!("one gap only: {g:?}"),
        })
        .collect();
    assert!(frames_before > 50, "{frames_before} frames before the gap");
    assert!(after.len() >= 20, "{} frames after the gap", after.len());
    assert!(
        after.iter().all(|f| f.channels_on == 0),
        "everything off after the gap"
    );
    assert_eq!(u64::try_from(frames_before).unwrap(), gap.telemetry_index);
    // the experiment decides to go on: the gait starts again in the new session
    board.sleep(ms(2500)).unwrap(); // let the coils cool (the reset took them to be hot)
    board.start_gait(&gait).unwrap();
    board.sleep(ms(600)).unwrap();
    assert!(
        edges_since(&sim, reset_at).iter().any(|(_, on, _)| *on),
        "the restarted gait drives the robot"
    );
}

#[test]
fn an_unplugged_port_that_returns_is_ridden_out_mid_gait() {
    let policy = ReconnectPolicy {
        retry_every: ms(100),
        ..ReconnectPolicy::default()
    };
    let (board, sim, faults) = open("paper", 22, Some(policy));
    let gait = meshworm_driver::gait::short_wave(5, 2500, 200, Duty::FULL, None);
    board.start_gait(&gait).unwrap();
    board.sleep(ms(600)).unwrap();
    let watchdog = ms(u64::from(board.limits().watchdog_ms));
    let unplugged_at = board.now();
    // the adapter vanishes for 3 s (longer than the watchdog) and re-enumerates
    faults.cut_until(CutMode::Unplugged, unplugged_at + ms(3000));
    let reading = board.read_sensors(0, 5).unwrap(); // a read rides it out and is answered
    assert_eq!(reading.counts.0.len(), 5);
    let events = board.take_events();
    let gaps = gaps(&events);
    assert_eq!(gaps.len(), 1, "{events:?}");
    let gap = &gaps[0];
    println!("{gap}");
    assert!(matches!(gap.cause, GapCause::Disconnected(_)), "{gap:?}");
    assert!(gap.restored_at >= unplugged_at + ms(3000));
    assert_eq!(
        gap.board_restarted(),
        Some(false),
        "only the link went away"
    );
    assert!(
        gap.attempts >= 30,
        "{} attempts, every 100 ms",
        gap.attempts
    );
    // the board's watchdog stopped the gait during the gap; the new session starts all off
    let s = lock_sim(&sim);
    assert!(s.gate_duties().iter().all(|&d| d == 0.0));
    let last_on = s
        .gate_history()
        .iter()
        .filter(|e| e.duty > 0.0)
        .map(|e| e.time)
        .max()
        .unwrap();
    assert!(
        last_on < unplugged_at + watchdog,
        "no pulse after the watchdog"
    );
}

#[test]
fn an_actuating_call_caught_in_a_gap_is_not_repeated() {
    let (board, sim, _) = open("pins-only", 23, Some(ReconnectPolicy::default()));
    board.sleep(ms(100)).unwrap();
    lock_sim(&sim).reset(ResetCause::Watchdog);
    let pulses_before: u32 = lock_sim(&sim).gate_stats().pulses.iter().sum();
    // the pulse meets the reset (the Booted event or a NoSession refusal): interrupted
    let error = board.pulse(0, ms(50), Duty::FULL).unwrap_err();
    let Error::Interrupted(gap) = &error else {
        panic!("{error:?}")
    };
    assert!(matches!(gap.cause, GapCause::BoardReset(_)), "{gap:?}");
    assert!(error.to_string().contains("not repeated"), "{error}");
    board.sleep(ms(100)).unwrap();
    let pulses_after: u32 = lock_sim(&sim).gate_stats().pulses.iter().sum();
    assert_eq!(pulses_after, pulses_before, "the pulse was not sent again");
    // the application asks again, once the coils may have cooled (after a warm reset the
    // board takes them to be at their limits): it runs in the new session
    board.sleep(ms(3000)).unwrap();
    board.pulse(0, ms(50), Duty::FULL).unwrap();
    board.sleep(ms(10)).unwrap();
    assert!(lock_sim(&sim).gate_duties()[0] > 0.0);
    assert_eq!(gaps(&board.take_events()).len(), 1);
}

#[test]
fn without_a_policy_nothing_changes() {
    let (board, sim, _) = open("pins-only", 24, None);
    board.sleep(ms(100)).unwrap();
    lock_sim(&sim).reset(ResetCause::BrownOut);
    let error = board.sleep(ms(100)).unwrap_err();
    assert!(matches!(error, Error::BoardReset { .. }), "{error:?}");
    assert!(matches!(board.heartbeat(), Err(Error::BoardReset { .. })));
    board.reconnect().unwrap();
    assert_eq!(board.stats().reconnects, 0);
}

#[test]
fn a_port_that_never_returns_gives_up_with_the_original_error() {
    let policy = ReconnectPolicy {
        give_up_after: ms(2000),
        retry_every: ms(200),
        ..ReconnectPolicy::default()
    };
    let (board, _, faults) = open("pins-only", 25, Some(policy));
    faults.cut();
    let start = board.now();
    let error = board.heartbeat().unwrap_err();
    assert!(matches!(error, Error::Disconnected(_)), "{error:?}");
    let waited = board.now() - start;
    assert!(waited >= ms(2000), "tried for {waited:?} of virtual time");
    assert!(matches!(board.session(), SessionState::Disconnected(_)));
    // repaired later: the next call rides it out
    faults.repair();
    board.heartbeat().unwrap();
    assert_eq!(board.stats().reconnects, 1);
}

#[test]
fn the_builder_refuses_retries_past_the_duplicate_window_and_a_zero_interval() {
    let (transport, _) = SimTransport::builtin("pins-only", 26).unwrap();
    let error = Meshworm::builder()
        .transport(transport)
        .retries(MAX_RETRIES + 1)
        .open()
        .unwrap_err();
    assert!(
        matches!(
            error,
            ConnectError::InvalidOption {
                option: "retries",
                ..
            }
        ),
        "{error:?}"
    );
    println!("{error}");
    let (transport, _) = SimTransport::builtin("pins-only", 26).unwrap();
    let error = Meshworm::builder()
        .transport(transport)
        .reconnect(ReconnectPolicy {
            retry_every: Duration::ZERO,
            ..ReconnectPolicy::default()
        })
        .open()
        .unwrap_err();
    assert!(matches!(
        error,
        ConnectError::InvalidOption {
            option: "reconnect",
            ..
        }
    ));
    let (transport, _) = SimTransport::builtin("pins-only", 26).unwrap();
    assert!(
        Meshworm::builder()
            .transport(transport)
            .retries(MAX_RETRIES)
            .open()
            .is_ok()
    );
}

/// A transport that resets its emulated board the first time its clock passes `at` (from
/// inside the driver's own `recv`, so the reset lands inside whatever call is running then).
struct ResetAt {
    inner: SimTransport,
    at: std::sync::Arc<std::sync::Mutex<Option<Duration>>>,
}

impl meshworm_driver::Transport for ResetAt {
    fn send(&mut self, bytes: &[u8]) -> Result<(), meshworm_driver::TransportError> {
        self.inner.send(bytes)
    }
    fn recv(
        &mut self,
        buf: &mut [u8],
        timeout: Duration,
    ) -> Result<usize, meshworm_driver::TransportError> {
        let mut at = self.at.lock().unwrap();
        if at.is_some_and(|t| self.inner.now() >= t) {
            *at = None;
            lock_sim(self.inner.sim()).reset(ResetCause::BrownOut);
        }
        drop(at);
        self.inner.recv(buf, timeout)
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
    fn reopen(&mut self) -> Result<(), meshworm_driver::TransportError> {
        self.inner.reopen()
    }
    fn clock(&self) -> meshworm_driver::Clock {
        self.inner.clock()
    }
}

/// A closed-loop pulse whose board resets while it runs returns `Interrupted` (its
/// `ClosedLoopDone` will never come), and an older, unconsumed gap does not interrupt the next
/// one.
#[test]
fn a_closed_loop_caught_in_a_gap_is_interrupted_and_an_old_gap_is_not() {
    use meshworm_protocol::ClosedLoopPulse;
    let (transport, sim) = SimTransport::builtin("paper", 27).unwrap();
    let at = std::sync::Arc::new(std::sync::Mutex::new(None));
    let board = Meshworm::builder()
        .transport(ResetAt {
            inner: transport,
            at: at.clone(),
        })
        .reconnect(ReconnectPolicy::default())
        .open()
        .unwrap();
    // an earlier gap the application has not looked at
    lock_sim(&sim).reset(ResetCause::BrownOut);
    board.sleep(ms(3000)).unwrap();
    assert_eq!(board.stats().reconnects, 1);
    // a target the reading cannot reach: the loop runs to its time cap
    let pulse = ClosedLoopPulse {
        channel: 0,
        target_counts: 1000,
        max_on_ms: 1500,
        duty: Duty::from_permille(150).unwrap(),
    };
    let done = board.closed_loop_pulse(&pulse).unwrap();
    assert!(!done.reached, "{done:?}");
    board.sleep(ms(3000)).unwrap(); // the coils cool
    // now the board resets 300 ms into the loop
    *at.lock().unwrap() = Some(board.now() + ms(300));
    match board.closed_loop_pulse(&pulse) {
        Err(Error::Interrupted(gap)) => {
            assert!(matches!(gap.cause, GapCause::BoardReset(_)), "{gap:?}")
        }
        other => panic!("{other:?}"),
    }
    assert!(
        board
            .take_events()
            .iter()
            .any(|e| matches!(e, Event::Reconnected(_))),
        "the application sees the gap too"
    );
}
