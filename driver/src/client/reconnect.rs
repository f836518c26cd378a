//! The reconnect policy: riding out a board reset or a port that vanishes and returns.
//!
//! Off by default: without a policy a reset board or a lost port makes every call fail with
//! [`Error::BoardReset`] / [`Error::Disconnected`] until the application calls
//! [`Meshworm::reconnect`](crate::Meshworm::reconnect). With
//! [`Builder::reconnect`](crate::Builder::reconnect) the client does it itself, on the first
//! call (or [`Meshworm::sleep`](crate::Meshworm::sleep) / `wait_event`) that meets the loss:
//!
//! 1. **reopen** the transport (a serial port: the same path again — give it a name that
//!    survives re-enumeration, such as udev's `/dev/serial/by-id/…` or a symlink) and
//!    **re-handshake** (`Hello`, `GetProvisioning`), retrying every
//!    [`ReconnectPolicy::retry_every`] until [`ReconnectPolicy::give_up_after`] of the
//!    transport's time has passed;
//! 2. the new session starts from a known state: **every channel off**, no gait, no closed
//!    loop, no telemetry, the board's boot limits (that is what `Hello` does, whatever happened
//!    to the board during the gap);
//! 3. it puts back what the application had set and that cannot move anything: the limits of
//!    its last successful `set_limits` ([`ReconnectPolicy::restore_limits`]) and its telemetry
//!    subscription ([`ReconnectPolicy::restore_telemetry`]); it never restarts a gait or a
//!    pulse — resuming a robot is the application's decision;
//! 4. it reads `GetBootInfo` (why the board last reset and how long ago: a board whose uptime
//!    is shorter than the gap reset during it) and tells the application with an
//!    [`Event::Reconnected`] carrying the [`Gap`], and marks the gap in the telemetry stream
//!    ([`Meshworm::take_telemetry_marked`](crate::Meshworm::take_telemetry_marked)).
//!
//! The call that met the loss then:
//! * for a request that switches something on (`Pulse`, `StartGait`, `ClosedLoopPulse`, and a
//!   closed-loop wait): returns [`Error::Interrupted`] with the gap — the request was not
//!   carried out in the new session, and whatever it may have started before the gap is off
//!   now; call it again if the experiment should go on;
//! * for every other request (reads, heartbeats, `ChannelOff`, `StopGait`, `SetLimits`,
//!   `Subscribe`, `EmergencyStop`, …): is sent again in the new session and returns its reply
//!   as if nothing had happened (they are idempotent, or only stop things);
//! * `sleep` and `wait_event` carry on waiting.
//!
//! If the session cannot be reopened in time the call returns the original error and the
//! session stays lost; the next call tries again. While the client rides out a gap it holds
//! its lock: other handles (the embedded-hal facades, the heartbeat thread) wait. An explicit
//! [`Meshworm::reconnect`](crate::Meshworm::reconnect) is a fresh start: the policy forgets the
//! limits and subscription it would have put back. A board that answers with another protocol
//! version or schema hash is not retried: the call returns [`Error::Connect`].
//!
//! A link that only goes quiet (a broken wire, a silent cut) is not a loss: calls time out
//! ([`Error::Timeout`]), the board's watchdog switches everything off after `watchdog_ms`, and
//! the session carries on once the link returns, with a `WatchdogTripped` event.
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use std::time::Duration;
//! use meshworm_driver::{Event, Meshworm, ReconnectPolicy, SimTransport};
//! use meshworm_protocol::{ResetCause, SensorWindow, Subscription};
//!
//! let (transport, sim) = SimTransport::builtin("pins-only", 3)?;
//! let board = Meshworm::builder()
//!     .transport(transport)
//!     .reconnect(ReconnectPolicy::default())
//!     .open()?;
//! board.subscribe(&Subscription {
//!     period_ms: 50,
//!     sensors: SensorWindow { first: 0, count: 2 },
//!     channels_first: 0,
//! })?;
//! board.sleep(Duration::from_millis(200))?;
//! meshworm_sim::link::lock_sim(&sim).reset(ResetCause::BrownOut); // the board resets
//! board.sleep(Duration::from_millis(300))?; // ridden out: no error
//! let gap = board.take_events().into_iter().find_map(|e| match e {
//!     Event::Reconnected(gap) => Some(gap),
//!     _ => None,
//! });
//! let gap = gap.expect("the experiment is told");
//! assert_eq!(gap.boot.map(|b| b.cause), Some(ResetCause::BrownOut));
//! assert!(gap.restored_subscription.is_some()); // telemetry flows again
//! # }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::time::Duration;

use meshworm_protocol::{BootInfo, Limits, Request, ResetCause, Subscription, Telemetry, Uplink};

use super::{Builder, Event, Inner, Meshworm, SessionState};
use crate::error::{ConnectError, Error};
use crate::transport::{Clock, Transport};

/// How the client rides out a board reset or a lost port (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReconnectPolicy {
    /// Longest the client keeps trying, in the transport's time, before the call returns the
    /// original error (default 30 s: long enough for a USB adapter to re-enumerate).
    pub give_up_after: Duration,
    /// Pause between two attempts to reopen and re-handshake (default 250 ms).
    pub retry_every: Duration,
    /// Put back the limits of the application's last successful `set_limits` (default: yes;
    /// the boot limits are the board's loosest).
    pub restore_limits: bool,
    /// Subscribe to telemetry again with the application's last subscription (default: yes).
    pub restore_telemetry: bool,
}

impl Default for ReconnectPolicy {
    fn default() -> Self {
        ReconnectPolicy {
            give_up_after: Duration::from_secs(30),
            retry_every: Duration::from_millis(250),
            restore_limits: true,
            restore_telemetry: true,
        }
    }
}

/// Why a session was lost.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GapCause {
    /// The board reset (a `Booted` event mid-session, with its cause if it arrived, or a
    /// `Nack(NoSession)`).
    BoardReset(Option<ResetCause>),
    /// The link went away (port unplugged or closed, PTY server gone); the text is the
    /// transport's.
    Disconnected(String),
}

/// A gap in a session that the reconnect policy rode out (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gap {
    /// The transport's time when the client noticed the loss.
    pub lost_at: Duration,
    /// The transport's time when the new session was open (and restored).
    pub restored_at: Duration,
    /// What was lost.
    pub cause: GapCause,
    /// Attempts (reopen + handshake) it took.
    pub attempts: u32,
    /// Telemetry frames the client had received before the gap: the first frame after the
    /// gap has this index in the session's telemetry stream (counted from 0 at open).
    pub telemetry_index: u64,
    /// The board's timestamp of the last telemetry frame before the gap, if any. After a board
    /// reset the board's clock starts again, so timestamps after the gap may be smaller.
    pub last_telemetry_ms: Option<u32>,
    /// What `GetBootInfo` said right after the re-handshake: why the board last reset and its
    /// uptime (shorter than the gap: the board reset during it). `None` if the read failed.
    pub boot: Option<BootInfo>,
    /// The limits put back after the re-handshake (`None`: none were set, or
    /// [`ReconnectPolicy::restore_limits`] is off, or the board refused them — then the boot
    /// limits are in force).
    pub restored_limits: Option<Limits>,
    /// The telemetry subscription put back (`None`: none, off, or refused).
    pub restored_subscription: Option<Subscription>,
}

impl Gap {
    /// How long the session was lost, in the transport's time.
    pub fn duration(&self) -> Duration {
        self.restored_at.saturating_sub(self.lost_at)
    }

    /// Whether the board itself restarted during the gap (it reports an uptime shorter than
    /// the gap), as opposed to only the link going away. `None` if unknown.
    pub fn board_restarted(&self) -> Option<bool> {
        if let GapCause::BoardReset(_) = self.cause {
            return Some(true);
        }
        self.boot
            .map(|b| Duration::from_millis(u64::from(b.uptime_ms)) <= self.duration())
    }
}

impl std::fmt::Display for Gap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let cause = match &self.cause {
            GapCause::BoardReset(Some(cause)) => format!("board reset ({cause:?})"),
            GapCause::BoardReset(None) => "board reset".to_owned(),
            GapCause::Disconnected(why) => format!("link lost ({why})"),
        };
        write!(
            f,
            "{cause} at {:?}, session reopened after {:?} ({} attempts); every channel off",
            self.lost_at,
            self.duration(),
            self.attempts
        )
    }
}

/// One item of the telemetry stream with its gaps marked
/// ([`Meshworm::take_telemetry_marked`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TelemetryItem {
    /// A telemetry frame.
    Frame(Telemetry),
    /// The session was lost here and reopened: frames may be missing, and after a board reset
    /// the board's timestamps start again.
    Gap(Gap),
}

/// The policy's bookkeeping inside the client.
#[derive(Debug, Default)]
pub(super) struct Recovery {
    /// Telemetry frames received since open.
    pub(super) telemetry_received: u64,
    /// The timestamp of the last telemetry frame received.
    pub(super) last_telemetry_ms: Option<u32>,
    /// The application's last accepted `SetLimits`.
    limits: Option<Limits>,
    /// The application's telemetry subscription.
    subscription: Option<Subscription>,
    /// Gaps not yet handed out by `take_telemetry_marked`.
    gaps: Vec<Gap>,
}

impl Recovery {
    /// Forgets the settings to restore (after a `Hello` the application asked for).
    pub(super) fn forget_settings(&mut self) {
        self.limits = None;
        self.subscription = None;
    }

    /// Notes what a successful call set on the board.
    fn observe(&mut self, request: &Request, reply: &Uplink) {
        match (request, reply) {
            (Request::SetLimits(_), Uplink::Limits(limits)) => self.limits = Some(*limits),
            (Request::Subscribe(subscription), Uplink::Ack) => {
                self.subscription = Some(*subscription);
            }
            (Request::Unsubscribe, Uplink::Ack) => self.subscription = None,
            _ => {}
        }
    }
}

/// Whether a request switches a channel on (and so is not resent after a gap).
const fn actuates(request: &Request) -> bool {
    matches!(
        request,
        Request::Pulse(_) | Request::StartGait(_) | Request::ClosedLoopPulse(_)
    )
}

/// Whether an error is a lost session the policy rides out.
const fn is_loss(error: &Error) -> bool {
    matches!(error, Error::BoardReset { .. } | Error::Disconnected(_))
}

impl<T> Builder<T> {
    /// Rides out board resets and lost ports with `policy`: reopen, re-handshake, every channel
    /// known off, limits and telemetry put back, the application told with
    /// [`Event::Reconnected`] (see [`ReconnectPolicy`]). Off by default.
    #[must_use]
    pub fn reconnect(mut self, policy: ReconnectPolicy) -> Self {
        self.options.reconnect = Some(policy);
        self
    }
}

impl<T: Transport> Inner<T> {
    /// [`Inner::call`] under a reconnect policy.
    pub(super) fn call_riding_out(&mut self, request: &Request) -> Result<Uplink, Error> {
        if let Err(lost) = self.check_session() {
            let gap = self.ride_out(lost)?;
            if actuates(request) {
                return Err(Error::Interrupted(Box::new(gap)));
            }
        }
        let reply = match self.exchange(request) {
            Err(lost) if is_loss(&lost) => {
                let gap = self.ride_out(lost)?;
                if actuates(request) {
                    return Err(Error::Interrupted(Box::new(gap)));
                }
                // once more in the new session; a second loss is returned as it is
                self.exchange(request)?
            }
            other => other?,
        };
        self.recovery.observe(request, &reply);
        Ok(reply)
    }

    /// Whether `error` is a loss this client rides out.
    pub(super) fn rides_out(&self, error: &Error) -> bool {
        self.options.reconnect.is_some() && is_loss(error)
    }

    /// Reopens and re-handshakes until the policy gives up; then restores what it can and
    /// tells the application. Returns `lost` itself when it gives up.
    pub(super) fn ride_out(&mut self, lost: Error) -> Result<Gap, Error> {
        let Some(policy) = self.options.reconnect else {
            return Err(lost);
        };
        let cause = match &lost {
            Error::BoardReset { cause } => GapCause::BoardReset(*cause),
            Error::Disconnected(why) => GapCause::Disconnected(why.clone()),
            _ => return Err(lost),
        };
        let lost_at = self.transport.now();
        let telemetry_index = self.recovery.telemetry_received;
        let last_telemetry_ms = self.recovery.last_telemetry_ms;
        // on a virtual clock that cannot advance while the link is gone, time may never reach
        // `give_up_after`: bound the attempts too
        let most = policy
            .give_up_after
            .as_nanos()
            .checked_div(policy.retry_every.as_nanos())
            .map_or(1, |n| {
                u32::try_from(n).unwrap_or(u32::MAX).saturating_add(1)
            })
            .max(1);
        let mut attempts = 0u32;
        loop {
            attempts = attempts.saturating_add(1);
            let reopened = if matches!(self.session, SessionState::Disconnected(_)) {
                self.transport.reopen().map_err(|e| self.transport_error(e))
            } else {
                Ok(())
            };
            if reopened.is_ok() {
                match self.handshake() {
                    Ok(_) => break,
                    // another firmware answered: retrying will not help
                    Err(e @ ConnectError::VersionMismatch { .. }) => {
                        self.session = SessionState::Disconnected(
                            "a board of another version answered".into(),
                        );
                        return Err(Error::from(e));
                    }
                    Err(ConnectError::Transport(e)) => {
                        let _ = self.transport_error(e);
                    }
                    Err(_) => {}
                }
            }
            let waited = self.transport.now().saturating_sub(lost_at);
            if waited >= policy.give_up_after || attempts >= most {
                return Err(lost);
            }
            self.pause(policy.retry_every);
        }
        // the new session: every channel off, boot limits, no telemetry
        let mut restored_limits = None;
        if let (true, Some(limits)) = (policy.restore_limits, self.recovery.limits)
            && let Ok(Uplink::Limits(now)) = self.exchange(&Request::SetLimits(limits))
        {
            self.limits = now;
            restored_limits = Some(now);
        }
        let mut restored_subscription = None;
        if let (true, Some(subscription)) = (policy.restore_telemetry, self.recovery.subscription)
            && let Ok(Uplink::Ack) = self.exchange(&Request::Subscribe(subscription))
        {
            restored_subscription = Some(subscription);
        }
        let boot = match self.exchange(&Request::GetBootInfo) {
            Ok(Uplink::BootInfo(info)) => Some(info),
            _ => None,
        };
        let gap = Gap {
            lost_at,
            restored_at: self.transport.now(),
            cause,
            attempts,
            telemetry_index,
            last_telemetry_ms,
            boot,
            restored_limits,
            restored_subscription,
        };
        self.stats.reconnects += 1;
        if self.recovery.gaps.len() >= self.options.event_capacity {
            self.recovery.gaps.remove(0);
        }
        self.recovery.gaps.push(gap.clone());
        if self.events.len() >= self.options.event_capacity {
            self.events.pop_front();
            self.stats.events_overflowed += 1;
        }
        self.events.push_back(Event::Reconnected(gap.clone()));
        Ok(gap)
    }

    /// Lets `duration` of the transport's time pass with no session (nothing is sent).
    fn pause(&mut self, duration: Duration) {
        match self.transport.clock() {
            Clock::Wall => std::thread::sleep(duration),
            Clock::Virtual => {
                // the target's time only runs inside `recv`; what it says is for no session
                let start = self.transport.now();
                let mut scratch = [0u8; 256];
                while self.transport.now().saturating_sub(start) < duration {
                    let left = duration.saturating_sub(self.transport.now().saturating_sub(start));
                    match self.transport.recv(&mut scratch, left) {
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
            }
        }
    }

    /// Drains the telemetry ring with the gaps marked where they fell.
    fn take_telemetry_marked(&mut self) -> Vec<TelemetryItem> {
        let frames: Vec<Telemetry> = self.telemetry.drain(..).collect();
        let first = self
            .recovery
            .telemetry_received
            .saturating_sub(frames.len() as u64);
        let mut gaps = std::mem::take(&mut self.recovery.gaps)
            .into_iter()
            .peekable();
        let mut items = Vec::with_capacity(frames.len());
        for (index, frame) in (first..).zip(frames) {
            while let Some(gap) = gaps.next_if(|g| g.telemetry_index <= index) {
                items.push(TelemetryItem::Gap(gap));
            }
            items.push(TelemetryItem::Frame(frame));
        }
        items.extend(gaps.map(TelemetryItem::Gap));
        items
    }
}

impl<T: Transport> Meshworm<T> {
    /// Takes every buffered telemetry frame, oldest first, with a [`TelemetryItem::Gap`] where
    /// the reconnect policy rode out a lost session (see [`Gap::telemetry_index`]). Without a
    /// policy there are no gaps and this is [`Meshworm::take_telemetry`] wrapped in
    /// [`TelemetryItem::Frame`]. Gaps are handed out once, here.
    pub fn take_telemetry_marked(&self) -> Vec<TelemetryItem> {
        self.lock().take_telemetry_marked()
    }

    /// Telemetry frames received since the session was opened (the index the next frame will
    /// have in the stream; see [`Gap::telemetry_index`]).
    pub fn telemetry_received(&self) -> u64 {
        self.lock().recovery.telemetry_received
    }
}
