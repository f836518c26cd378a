//! The session: one request in flight, its frame sent and resent, the reply matched by
//! sequence number, events sorted out, the handshake and the reconnect call (see the
//! [module docs](super) for how a call works).

use std::time::Duration;

use meshworm_protocol::{
    BoardInfo, ChannelSelect, ErrorCode, Hello, REQUEST_FRAME_MAX, Request, Seq, Uplink,
    encode_frame,
};

use super::{
    Event, Inner, MIN_HEARTBEAT, Meshworm, RawExchange, SLEEP_SLICE, SessionState, unexpected,
};
use crate::error::{ConnectError, Error, ProtocolError};
use crate::transport::{Transport, TransportError};

impl<T: Transport> Inner<T> {
    pub(super) fn check_session(&self) -> Result<(), Error> {
        match &self.session {
            SessionState::Open => Ok(()),
            SessionState::BoardReset(cause) => Err(Error::BoardReset { cause: *cause }),
            SessionState::Disconnected(why) => Err(Error::Disconnected(why.clone())),
        }
    }

    pub(super) fn transport_error(&mut self, error: TransportError) -> Error {
        if let TransportError::Disconnected(why) = &error {
            self.session = SessionState::Disconnected(why.clone());
        }
        Error::from(error)
    }

    /// Sends `request` and waits for its reply, with retries. Does not check the session.
    pub(super) fn exchange(&mut self, request: &Request) -> Result<Uplink, Error> {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1);
        let mut frame = [0u8; REQUEST_FRAME_MAX];
        let len = encode_frame(seq, request, &mut frame).map_err(ProtocolError::from)?;
        let frame = &frame[..len];
        self.stats.requests += 1;
        let start = self.transport.now();
        let mut attempts = 0;
        while attempts <= self.options.retries {
            if attempts > 0 {
                self.stats.retries += 1;
            }
            attempts += 1;
            if let Err(e) = self.transport.send(frame) {
                return Err(self.transport_error(e));
            }
            self.stats.frames_sent += 1;
            self.last_tx = self.transport.now();
            let deadline = self.last_tx + self.options.timeout;
            loop {
                let now = self.transport.now();
                if now >= deadline {
                    break;
                }
                if let Some(reply) = self.read_once(deadline - now, Some(seq), None)? {
                    self.stats.replies += 1;
                    if let Uplink::Refused(_) = reply {
                        self.stats.refused += 1;
                    }
                    if let Uplink::Nack(code) = reply {
                        self.stats.refused += 1;
                        if code == ErrorCode::NoSession && !self.handshaking {
                            self.session = SessionState::BoardReset(None);
                            return Err(Error::BoardReset { cause: None });
                        }
                    }
                    return Ok(reply);
                }
                if let (false, SessionState::BoardReset(cause)) = (self.handshaking, &self.session)
                {
                    return Err(Error::BoardReset { cause: *cause });
                }
            }
        }
        self.stats.timeouts += 1;
        Err(Error::Timeout {
            seq,
            waited: self.transport.now().saturating_sub(start),
            attempts,
        })
    }

    /// Sends `frame` as it is, once, and waits until `timeout` at most for the reply echoing
    /// `seq`, keeping every byte received. Does not check the session.
    pub(super) fn raw_exchange(
        &mut self,
        frame: &[u8],
        seq: Seq,
        timeout: Duration,
    ) -> Result<RawExchange, Error> {
        if let Err(e) = self.transport.send(frame) {
            return Err(self.transport_error(e));
        }
        self.stats.frames_sent += 1;
        self.last_tx = self.transport.now();
        let deadline = self.last_tx + timeout;
        let mut bytes = Vec::new();
        loop {
            let now = self.transport.now();
            if now >= deadline {
                return Ok(RawExchange { reply: None, bytes });
            }
            if let Some(reply) = self.read_once(deadline - now, Some(seq), Some(&mut bytes))? {
                self.stats.replies += 1;
                return Ok(RawExchange {
                    reply: Some(reply),
                    bytes,
                });
            }
        }
    }

    /// One `recv` of at most `wait`; handles every frame in it (and appends its bytes to
    /// `received`). Returns the reply to `awaiting` if it came.
    pub(super) fn read_once(
        &mut self,
        wait: Duration,
        awaiting: Option<Seq>,
        received: Option<&mut Vec<u8>>,
    ) -> Result<Option<Uplink>, Error> {
        let mut buf = [0u8; 256];
        let n = match self.transport.recv(&mut buf, wait) {
            Ok(n) => n,
            Err(e) => return Err(self.transport_error(e)),
        };
        if let Some(received) = received {
            received.extend_from_slice(buf.get(..n).unwrap_or_default());
        }
        let mut found = None;
        for &byte in buf.iter().take(n) {
            match self.decoder.push::<Uplink>(byte) {
                None => {}
                Some(Err(_)) => self.stats.bad_frames += 1,
                Some(Ok(envelope)) => {
                    if envelope.body.is_reply() {
                        if found.is_none() && Some(envelope.seq) == awaiting {
                            found = Some(envelope.body);
                        } else {
                            self.stats.stale_replies += 1;
                        }
                    } else {
                        self.on_event(envelope.seq, envelope.body);
                    }
                }
            }
        }
        Ok(found)
    }

    pub(super) fn on_event(&mut self, seq: Seq, event: Uplink) {
        // A reboot restarts the board's event counter: always accept it.
        let booted = matches!(event, Uplink::Booted(_));
        if let (false, Some(last)) = (booted, self.last_event_seq) {
            let ahead = seq.wrapping_sub(last);
            if ahead == 0 || ahead >= 0x8000 {
                self.stats.duplicate_events += 1;
                return;
            }
            self.stats.events_lost += u64::from(ahead - 1);
        }
        self.last_event_seq = Some(seq);
        self.stats.events += 1;
        let event = match event {
            Uplink::Telemetry(t) => {
                self.recovery.telemetry_received += 1;
                self.recovery.last_telemetry_ms = Some(t.timestamp_ms);
                if self.telemetry.len() >= self.options.telemetry_capacity {
                    self.telemetry.pop_front();
                    self.telemetry_dropped += 1;
                }
                self.telemetry.push_back(t);
                return;
            }
            Uplink::SafetyTrip(t) => Event::SafetyTrip(t),
            Uplink::WatchdogTripped(w) => Event::WatchdogTripped(w),
            Uplink::ClosedLoopDone(c) => Event::ClosedLoopDone(c),
            Uplink::GaitDone(g) => Event::GaitDone(g),
            Uplink::Booted(b) => {
                if !self.handshaking && self.session == SessionState::Open {
                    self.session = SessionState::BoardReset(Some(b.cause));
                }
                Event::Booted(b)
            }
            // replies are never routed here
            _ => return,
        };
        if self.events.len() >= self.options.event_capacity {
            self.events.pop_front();
            self.stats.events_overflowed += 1;
        }
        self.events.push_back(event);
    }

    pub(super) fn handshake(&mut self) -> Result<BoardInfo, ConnectError> {
        self.decoder.reset();
        self.handshaking = true;
        // A lone delimiter flushes any half frame the board holds from before.
        let flushed = self.transport.send(&[0x00]);
        let result = match flushed {
            Ok(()) => self.exchange(&Request::Hello(Hello {
                protocol_version: self.options.host_version,
                schema_hash: self.options.host_hash,
            })),
            Err(e) => Err(Error::from(e)),
        };
        self.handshaking = false;
        let mismatch = |board_version, board_hash| ConnectError::VersionMismatch {
            host_version: self.options.host_version,
            host_hash: self.options.host_hash,
            board_version,
            board_hash,
        };
        let info = match result.map_err(handshake_failed)? {
            Uplink::HelloReply(info) => {
                if info.protocol_version != self.options.host_version
                    || info.schema_hash != self.options.host_hash
                {
                    return Err(mismatch(
                        Some(info.protocol_version),
                        Some(info.schema_hash),
                    ));
                }
                info
            }
            Uplink::Nack(ErrorCode::VersionMismatch) => return Err(mismatch(None, None)),
            Uplink::Nack(code) => return Err(ConnectError::Refused(code)),
            other => {
                return Err(ConnectError::Protocol(ProtocolError::UnexpectedReply {
                    request: "Hello",
                    reply: Box::new(other),
                }));
            }
        };
        // what the board's thermal protection is built for: part of knowing the board, so
        // the session opens only once it is known
        self.handshaking = true;
        let provisioning = self.exchange(&Request::GetProvisioning);
        self.handshaking = false;
        let provisioning = match provisioning.map_err(handshake_failed) {
            Ok(Uplink::Provisioning(p)) => p,
            Ok(other) => {
                self.session = SessionState::Disconnected("handshake incomplete".into());
                return Err(ConnectError::Protocol(ProtocolError::UnexpectedReply {
                    request: "GetProvisioning",
                    reply: Box::new(other),
                }));
            }
            Err(e) => {
                self.session = SessionState::Disconnected("handshake incomplete".into());
                return Err(e);
            }
        };
        self.provisioning = provisioning;
        self.info = info;
        self.limits = info.limits;
        self.session = SessionState::Open;
        self.last_event_seq = None;
        self.heartbeat = self.options.heartbeat.unwrap_or_else(|| {
            (Duration::from_millis(u64::from(info.limits.watchdog_ms)) / 4).max(MIN_HEARTBEAT)
        });
        Ok(info)
    }

    pub(super) fn call(&mut self, request: &Request) -> Result<Uplink, Error> {
        if self.options.reconnect.is_some() {
            return self.call_riding_out(request);
        }
        self.check_session()?;
        self.exchange(request)
    }

    pub(super) fn call_ack(&mut self, request: &Request, name: &'static str) -> Result<(), Error> {
        match self.call(request)? {
            Uplink::Ack => Ok(()),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected(name, &other)),
        }
    }

    pub(super) fn send_heartbeat(&mut self) -> bool {
        self.stats.heartbeats += 1;
        let ok = matches!(self.call(&Request::Heartbeat), Ok(Uplink::Ack));
        if !ok {
            self.stats.heartbeat_failures += 1;
        }
        ok
    }

    /// Waits until `deadline` (transport time) at most, feeding the watchdog and collecting
    /// events; stops early when `stop` matches a queued event (which is then removed).
    pub(super) fn pump_until(
        &mut self,
        deadline: Duration,
        stop: &mut dyn FnMut(&Event) -> bool,
    ) -> Result<Option<Event>, Error> {
        loop {
            if let Some(index) = self.events.iter().position(&mut *stop) {
                return Ok(self.events.remove(index));
            }
            let now = self.transport.now();
            if now >= deadline {
                return Ok(None);
            }
            self.check_session()?;
            let next_beat = self.last_tx + self.heartbeat;
            if now >= next_beat {
                self.send_heartbeat();
                continue;
            }
            let wait = (deadline.min(next_beat) - now).min(SLEEP_SLICE);
            if self.read_once(wait, None, None)?.is_some() {
                self.stats.stale_replies += 1;
            }
        }
    }
}

impl<T: Transport> Drop for Inner<T> {
    fn drop(&mut self) {
        if !matches!(self.session, SessionState::Disconnected(_)) {
            // Best effort: one attempt with its reply awaited; errors are ignored.
            self.options.retries = self.options.retries.min(1);
            let _ = self.exchange(&Request::ChannelOff(ChannelSelect::All));
        }
    }
}

impl<T: Transport> Meshworm<T> {
    /// Re-opens the transport if it was disconnected, then handshakes again. Works after a
    /// disconnect, a board reset, or on an open session (a fresh `Hello` also clears an
    /// emergency stop).
    ///
    /// # Errors
    /// As [`Builder::open`](super::Builder::open).
    pub fn reconnect(&self) -> Result<BoardInfo, ConnectError> {
        let mut inner = self.lock();
        if matches!(inner.session, SessionState::Disconnected(_)) {
            inner.transport.reopen()?;
        }
        let result = inner.handshake();
        if let Err(ConnectError::Transport(TransportError::Disconnected(why))) = &result {
            inner.session = SessionState::Disconnected(why.clone());
        }
        if result.is_ok() {
            // a Hello the application asked for: its earlier limits and subscription are gone
            // on purpose, so the reconnect policy does not put them back later
            inner.recovery.forget_settings();
        }
        result
    }

    /// Switches every channel off and closes this handle (the session ends when the last
    /// handle is dropped).
    ///
    /// # Errors
    /// Link errors from the final `ChannelOff(All)`.
    pub fn close(self) -> Result<(), Error> {
        self.all_off()
    }
}

/// How a failed exchange of the handshake reads as a connect failure: each failure onto its
/// own [`ConnectError`] variant, the transport's and the protocol's errors kept as they are.
fn handshake_failed(error: Error) -> ConnectError {
    match error {
        Error::Timeout {
            waited, attempts, ..
        } => ConnectError::Timeout { waited, attempts },
        Error::Disconnected(why) => ConnectError::Transport(TransportError::Disconnected(why)),
        Error::Transport(e) => ConnectError::Transport(e),
        Error::Refused(code) => ConnectError::Refused(code),
        Error::Limit(refusal) => ConnectError::Refused(refusal.code),
        Error::Protocol(e) => ConnectError::Protocol(e),
        Error::BoardReset { .. } | Error::Interrupted(_) => ConnectError::BoardReset,
        Error::Reconnect(inner) => *inner,
        Error::InvalidArgument { what, duration } => ConnectError::InvalidOption {
            option: what,
            reason: format!("{duration:?} exceeds 65535 ms"),
        },
    }
}
