//! The typed requests: one method per [`Request`], each built on the session's exchange.

use std::sync::MutexGuard;
use std::time::Duration;

use meshworm_protocol::{
    BoardInfo, BootInfo, ChannelSelect, ClosedLoopDone, ClosedLoopPulse, Counters, Duty, Gait,
    Limits, Provisioning, Pulse, Request, SensorWindow, Sensors, Seq, Subscription, Uplink,
};

use super::{
    Event, Inner, LinkStats, MIN_HEARTBEAT, Meshworm, RawExchange, SessionState, lock, ms,
    unexpected,
};
use crate::error::{Error, ProtocolError};
use crate::transport::Transport;

impl<T: Transport> Meshworm<T> {
    pub(super) fn lock(&self) -> MutexGuard<'_, Inner<T>> {
        lock(&self.inner)
    }

    pub(super) fn call(&self, request: &Request) -> Result<Uplink, Error> {
        self.lock().call(request)
    }

    pub(super) fn call_ack(&self, request: &Request, name: &'static str) -> Result<(), Error> {
        self.lock().call_ack(request, name)
    }

    /// The hardware the board's thermal protection is built for, read at the handshake
    /// (`GetProvisioning`). Its model is [`crate::thermal::ThermalModel`]: the same code the
    /// board runs, so a host can predict what the board will admit.
    ///
    /// ```
    /// # #[cfg(feature = "sim")] {
    /// use meshworm_driver::{thermal::ThermalModel, Meshworm, SimTransport};
    /// let (transport, _sim) = SimTransport::builtin("paper", 1)?;
    /// let board = Meshworm::builder().transport(transport).open()?;
    /// let model = ThermalModel::new(&board.provisioning())?;
    /// let (ms, _) = model.allowed_on_ms(model.cold(), 1.0, 1.0, 2000);
    /// assert!(ms > 200); // the paper's 200 ms pulse fits from cold
    /// # }
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn provisioning(&self) -> Provisioning {
        self.lock().provisioning
    }

    /// Why the board last reset and how long it has run since (`GetBootInfo`; works even
    /// when the `Booted` event was sent before this host opened the port).
    ///
    /// # Errors
    /// Link errors.
    pub fn boot_info(&self) -> Result<BootInfo, Error> {
        match self.call(&Request::GetBootInfo)? {
            Uplink::BootInfo(info) => Ok(info),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            other => Err(unexpected("GetBootInfo", &other)),
        }
    }

    /// What the board said about itself at the handshake.
    pub fn info(&self) -> BoardInfo {
        self.lock().info
    }

    /// The limits in force as last reported by the board (handshake, `get_limits`, `set_limits`).
    pub fn limits(&self) -> Limits {
        self.lock().limits
    }

    /// The session state.
    pub fn session(&self) -> SessionState {
        self.lock().session.clone()
    }

    /// The transport's clock now (wall time for serial, virtual time for the emulator).
    pub fn now(&self) -> Duration {
        self.lock().transport.now()
    }

    /// Link statistics so far.
    pub fn stats(&self) -> LinkStats {
        self.lock().stats
    }

    /// Runs `f` on the transport (e.g. to point a serial transport at a new path before
    /// [`Meshworm::reconnect`]). The client's lock is held meanwhile.
    pub fn with_transport<R>(&self, f: impl FnOnce(&mut T) -> R) -> R {
        f(&mut self.lock().transport)
    }

    /// Sends any request and returns the board's reply as it came (`Nack`s and `Refused`
    /// included). The typed methods are built on this; use it for raw protocol tests.
    ///
    /// # Errors
    /// [`Error::Timeout`], [`Error::Disconnected`], [`Error::BoardReset`], [`Error::Transport`].
    pub fn request(&self, request: &Request) -> Result<Uplink, Error> {
        self.call(request)
    }

    /// Sends `frame` exactly as given — any bytes, e.g. a hand-built, corrupt or foreign frame
    /// that the typed methods never send — once (no retries), and waits at most `timeout`
    /// (transport time) for a reply echoing `seq`. The bytes go through the client's one
    /// request/reply loop: events and telemetry meanwhile are queued as always, and every byte
    /// received is returned too. For raw protocol tests; the session is not checked.
    ///
    /// # Errors
    /// [`Error::Disconnected`] and [`Error::Transport`] from the link.
    pub fn raw_exchange(
        &self,
        frame: &[u8],
        seq: Seq,
        timeout: Duration,
    ) -> Result<RawExchange, Error> {
        self.lock().raw_exchange(frame, seq, timeout)
    }

    /// Feeds the watchdog now.
    ///
    /// # Errors
    /// As [`Meshworm::request`], and [`Error::Refused`].
    pub fn heartbeat(&self) -> Result<(), Error> {
        let mut inner = self.lock();
        inner.stats.heartbeats += 1;
        inner.call_ack(&Request::Heartbeat, "Heartbeat")
    }

    /// Switches `channel` on for `on` at `duty` (bounded by the board's interlocks).
    ///
    /// # Errors
    /// [`Error::Limit`] when a limit refuses it, naming the limit and what would have been
    /// admitted (max on-time, max duty, cool-down, channel budget, heat budget, the thermal
    /// protection's `Overheat`: a pulse is refused, never shortened), [`Error::Refused`] for
    /// other refusals (`UnknownChannel`, `Busy`, `InvalidArgument`, `EmergencyStopped` …),
    /// [`Error::InvalidArgument`] above 65 535 ms, and link errors.
    pub fn pulse(&self, channel: u8, on: Duration, duty: Duty) -> Result<(), Error> {
        let duration_ms = ms(on, "pulse")?;
        self.call_ack(
            &Request::Pulse(Pulse {
                channel,
                duration_ms,
                duty,
            }),
            "Pulse",
        )
    }

    /// Switches one channel off now (also cancels its pending pulse or closed loop).
    ///
    /// # Errors
    /// [`Error::Refused`] (`UnknownChannel`) and link errors.
    pub fn channel_off(&self, channel: u8) -> Result<(), Error> {
        self.call_ack(
            &Request::ChannelOff(ChannelSelect::One(channel)),
            "ChannelOff",
        )
    }

    /// Switches every channel off now.
    ///
    /// # Errors
    /// Link errors.
    pub fn all_off(&self) -> Result<(), Error> {
        self.call_ack(&Request::ChannelOff(ChannelSelect::All), "ChannelOff")
    }

    /// Starts a gait (paper Fig. 9); see [`crate::gait`] for the short and long wave.
    ///
    /// # Errors
    /// [`Error::Limit`] (max on-time, max duty, channel budget, a schedule inside the
    /// cool-down), [`Error::Refused`] (`InvalidArgument`, `Busy` …) and link errors.
    pub fn start_gait(&self, gait: &Gait) -> Result<(), Error> {
        self.call_ack(&Request::StartGait(*gait), "StartGait")
    }

    /// Stops the running gait and switches its channels off.
    ///
    /// # Errors
    /// Link errors.
    pub fn stop_gait(&self) -> Result<(), Error> {
        self.call_ack(&Request::StopGait, "StopGait")
    }

    /// Reads `count` hall channels from `first`.
    ///
    /// # Errors
    /// [`Error::Refused`] (`UnknownChannel`, `InvalidArgument`) and link errors.
    pub fn read_sensors(&self, first: u8, count: u8) -> Result<Sensors, Error> {
        match self.call(&Request::ReadSensors(SensorWindow { first, count }))? {
            Uplink::Sensors(sensors) => Ok(sensors),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("ReadSensors", &other)),
        }
    }

    /// Reads one hall channel.
    ///
    /// # Errors
    /// As [`Meshworm::read_sensors`].
    pub fn read_sensor(&self, channel: u8) -> Result<u16, Error> {
        let sensors = self.read_sensors(channel, 1)?;
        sensors
            .counts
            .as_slice()
            .first()
            .copied()
            .ok_or_else(|| Error::Protocol(ProtocolError::MissingReading { channel }))
    }

    /// Subscribes to periodic telemetry (replaces any earlier subscription).
    ///
    /// # Errors
    /// [`Error::Refused`] (`InvalidArgument`, `UnknownChannel`) and link errors.
    pub fn subscribe(&self, subscription: &Subscription) -> Result<(), Error> {
        self.call_ack(&Request::Subscribe(*subscription), "Subscribe")
    }

    /// Stops telemetry.
    ///
    /// # Errors
    /// Link errors.
    pub fn unsubscribe(&self) -> Result<(), Error> {
        self.call_ack(&Request::Unsubscribe, "Unsubscribe")
    }

    /// Runs a closed-loop pulse and waits (feeding the watchdog) for its `ClosedLoopDone`
    /// event, which it returns (and removes from the event queue).
    ///
    /// # Errors
    /// [`Error::Limit`] / [`Error::Refused`] if the board refuses to start it (a closed loop
    /// with any thermal headroom starts, and is cut at the last admissible tick with a
    /// `SafetyTrip`), link errors, and [`Error::Timeout`] if the event does not come within
    /// `max_on_ms` plus one request timeout per retry.
    pub fn closed_loop_pulse(&self, pulse: &ClosedLoopPulse) -> Result<ClosedLoopDone, Error> {
        let mut inner = self.lock();
        inner.call_ack(&Request::ClosedLoopPulse(*pulse), "ClosedLoopPulse")?;
        let grace = inner.options.timeout * (inner.options.retries + 1);
        let start = inner.transport.now();
        let deadline = start + Duration::from_millis(u64::from(pulse.max_on_ms)) + grace;
        let channel = pulse.channel;
        drop(inner);
        // a session ridden out meanwhile (reconnect policy) ended the closed loop
        let found = self.wait_until(deadline, &mut |e| {
            matches!(e, Event::ClosedLoopDone(d) if d.channel == channel)
                || matches!(e, Event::Reconnected(gap) if gap.lost_at >= start)
        })?;
        match found {
            Some(Event::ClosedLoopDone(done)) => Ok(done),
            Some(Event::Reconnected(gap)) => {
                // the application sees the event too
                self.lock()
                    .events
                    .push_front(Event::Reconnected(gap.clone()));
                Err(Error::Interrupted(Box::new(gap)))
            }
            _ => {
                let waited = self.now().saturating_sub(start);
                Err(Error::Timeout {
                    seq: self.lock().next_seq.wrapping_sub(1),
                    waited,
                    attempts: 1,
                })
            }
        }
    }

    /// Reads the limits in force.
    ///
    /// # Errors
    /// Link errors.
    pub fn get_limits(&self) -> Result<Limits, Error> {
        let mut inner = self.lock();
        match inner.call(&Request::GetLimits)? {
            Uplink::Limits(limits) => {
                inner.limits = limits;
                Ok(limits)
            }
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("GetLimits", &other)),
        }
    }

    /// Lowers the safety limits; returns the limits now in force.
    ///
    /// # Errors
    /// [`Error::Limit`]`(LimitExceeded)` past a hard cap (naming the first field above its cap
    /// and the cap), [`Error::Refused`]`(Busy)` below what is running now, and link errors.
    pub fn set_limits(&self, limits: &Limits) -> Result<Limits, Error> {
        let mut inner = self.lock();
        match inner.call(&Request::SetLimits(*limits))? {
            Uplink::Limits(limits) => {
                inner.limits = limits;
                let watchdog = Duration::from_millis(u64::from(limits.watchdog_ms));
                if inner.options.heartbeat.is_none() {
                    inner.heartbeat = (watchdog / 4).max(MIN_HEARTBEAT);
                }
                Ok(limits)
            }
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("SetLimits", &other)),
        }
    }

    /// Every channel off, gait stopped, closed loops aborted; latched on the board until the
    /// next `Hello` ([`Meshworm::reconnect`]).
    ///
    /// # Errors
    /// Link errors.
    pub fn emergency_stop(&self) -> Result<(), Error> {
        self.call_ack(&Request::EmergencyStop, "EmergencyStop")
    }

    /// Reads the board's counters.
    ///
    /// # Errors
    /// Link errors.
    pub fn counters(&self) -> Result<Counters, Error> {
        match self.call(&Request::GetCounters)? {
            Uplink::Counters(counters) => Ok(counters),
            Uplink::Nack(code) => Err(Error::Refused(code)),
            Uplink::Refused(refusal) => Err(Error::Limit(refusal)),
            other => Err(unexpected("GetCounters", &other)),
        }
    }
}
