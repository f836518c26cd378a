//! Dispatch: frames in, requests carried out, replies and events queued, the clock serviced.

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{
    ChannelSelect, Envelope, ErrorCode, FrameError, Hello, PROTOCOL_VERSION, Request, SCHEMA_HASH,
    SafetyTrip, Sensors, Seq, TripReason, UPLINK_FRAME_MAX, Uplink, WatchdogTrip, encode_frame,
};

use super::channel::Owner;
use super::interlocks::Refuse;
use super::telemetry::TelemetryRun;
use super::{ALL_CHANNELS, Fault, Firmware};
use crate::config::clamp;
use crate::duplicates::{DuplicateFilter, Outcome};
use crate::hal::HallAdc;
use crate::time::Millis;

impl<G: SetDutyCycle, A: HallAdc, const N: usize> Firmware<G, A, N> {
    pub(super) fn reply(&mut self, seq: Seq, body: &Uplink) {
        let mut frame = [0u8; UPLINK_FRAME_MAX];
        if let Ok(n) = encode_frame(seq, body, &mut frame) {
            let _queued = self.state.tx.push(frame.get(..n).unwrap_or(&[]));
        }
    }

    /// Queues an event with the next event number (numbers advance even if the queue is full,
    /// so a host can count lost events).
    pub(super) fn event(&mut self, body: &Uplink) {
        let seq = self.state.event_seq;
        self.state.event_seq = seq.wrapping_add(1);
        self.reply(seq, body);
    }

    pub(super) fn trip(&mut self, channel: u8, reason: TripReason, now: Millis) {
        self.state.counters.trips = self.state.counters.trips.wrapping_add(1);
        self.event(&Uplink::SafetyTrip(SafetyTrip {
            channel,
            reason,
            timestamp_ms: now.0,
        }));
    }

    pub(super) fn service(&mut self, now: Millis) {
        self.state.now = now;
        // every step stops at a hardware fault: the fault has switched everything off
        let _ = self.service_steps(now);
        self.settle_idle(now);
    }

    pub(super) fn service_steps(&mut self, now: Millis) -> Result<(), Fault> {
        self.watchdog(now);
        self.closed_loop_step(now)?;
        self.pulse_ends(now)?;
        self.gait_step(now)?;
        self.telemetry_step(now)?;
        Ok(())
    }

    pub(super) fn bad_frame(&mut self, error: FrameError) {
        let c = &mut self.state.counters;
        c.frames_bad = c.frames_bad.wrapping_add(1);
        if let FrameError::Message { seq } = error {
            c.nacks = c.nacks.wrapping_add(1);
            self.reply(seq, &Uplink::Nack(ErrorCode::BadFrame));
        }
    }

    pub(super) fn handle_frame(&mut self, now: Millis, envelope: Envelope<Request>, crc: u16) {
        let Envelope { seq, body: request } = envelope;
        let s = &mut self.state;
        s.counters.frames_ok = s.counters.frames_ok.wrapping_add(1);
        s.last_valid = now;
        let watchdog_fired = core::mem::take(&mut s.watchdog_fired).then_some(s.watchdog_at);

        let reply = if let Some(outcome) = s.filter.find(seq, crc).filter(|_| s.session) {
            s.counters.duplicates = s.counters.duplicates.wrapping_add(1);
            match outcome.reply() {
                Some(reply) => reply,
                None => self
                    .fresh_reply(&request, now)
                    .unwrap_or(Uplink::Nack(ErrorCode::HardwareFault)),
            }
        } else {
            let reply = match self.execute(&request, now) {
                Ok(Some(reply)) => reply,
                Ok(None) => Uplink::Ack,
                Err(refuse) => refuse.uplink(),
            };
            let outcome = Outcome::of(&reply);
            let c = &mut self.state.counters;
            if outcome.is_refusal() {
                c.nacks = c.nacks.wrapping_add(1);
            } else {
                c.executed = c.executed.wrapping_add(1);
            }
            let no_session = outcome == Outcome::Nack(ErrorCode::NoSession);
            if self.state.session && !no_session {
                self.state.filter.record(seq, crc, outcome);
            }
            reply
        };
        self.reply(seq, &reply);
        if let Some(at) = watchdog_fired {
            self.event(&Uplink::WatchdogTripped(WatchdogTrip {
                timestamp_ms: at.0,
            }));
        }
    }

    /// The reply of a read-only request, from the current state (used for duplicates).
    pub(super) fn fresh_reply(&mut self, request: &Request, now: Millis) -> Result<Uplink, Fault> {
        Ok(match request {
            Request::Hello(_) => Uplink::HelloReply(self.board_info()),
            Request::GetCounters => Uplink::Counters(self.state.counters),
            Request::ReadSensors(window) => Uplink::Sensors(Sensors {
                timestamp_ms: now.0,
                first: window.first,
                counts: self.read_window(*window, now)?,
            }),
            Request::GetProvisioning => Uplink::Provisioning(self.state.config.provisioning),
            Request::GetBootInfo => Uplink::BootInfo(self.boot_info(now)),
            _ => Uplink::Limits(self.state.limits),
        })
    }

    /// Carries out a request: `Ok(None)` = Ack, `Ok(Some(reply))`, or `Err(refusal)` = Nack
    /// or Refused.
    pub(super) fn execute(
        &mut self,
        request: &Request,
        now: Millis,
    ) -> Result<Option<Uplink>, Refuse> {
        match request {
            Request::Hello(hello) => return self.hello(hello, now).map(Some).map_err(Refuse::from),
            // reading what the board is built for, or why it reset, changes nothing
            Request::GetProvisioning => {
                return Ok(Some(Uplink::Provisioning(self.state.config.provisioning)));
            }
            Request::GetBootInfo => return Ok(Some(Uplink::BootInfo(self.boot_info(now)))),
            Request::EmergencyStop => {
                // honoured with or without a session: stopping is always safe
                self.state.estop = true;
                let active = self
                    .stop_all(now)
                    .map_err(|Fault| ErrorCode::HardwareFault)?;
                if active {
                    self.trip(ALL_CHANNELS, TripReason::EmergencyStop, now);
                }
                return Ok(None);
            }
            _ => {}
        }
        if !self.state.session {
            return Err(ErrorCode::NoSession.into());
        }
        let fault = |Fault| Refuse::from(ErrorCode::HardwareFault);
        match request {
            Request::Hello(_)
            | Request::EmergencyStop
            | Request::Heartbeat
            | Request::GetProvisioning
            | Request::GetBootInfo => Ok(None),
            Request::Pulse(pulse) => self.pulse(pulse, now).map(|()| None),
            Request::ChannelOff(ChannelSelect::All) => {
                self.stop_all(now).map_err(fault)?;
                Ok(None)
            }
            Request::ChannelOff(ChannelSelect::One(channel)) => {
                let index = usize::from(*channel);
                if index >= self.channel_count() {
                    return Err(ErrorCode::UnknownChannel.into());
                }
                if self
                    .state
                    .closed_loop
                    .is_some_and(|run| run.channel == *channel)
                {
                    self.end_closed_loop(now, false, None).map_err(fault)?;
                }
                self.switch_off(index, now).map_err(fault)?;
                Ok(None)
            }
            Request::StartGait(gait) => self.start_gait(gait, now).map(|()| None),
            Request::StopGait => {
                self.state.gait = None;
                for index in 0..N {
                    if self
                        .state
                        .channels
                        .get(index)
                        .is_some_and(|c| c.owner() == Owner::Gait)
                    {
                        self.switch_off(index, now).map_err(fault)?;
                    }
                }
                Ok(None)
            }
            Request::ReadSensors(window) => {
                self.window_ok(*window)?;
                let counts = self.read_window(*window, now).map_err(fault)?;
                Ok(Some(Uplink::Sensors(Sensors {
                    timestamp_ms: now.0,
                    first: window.first,
                    counts,
                })))
            }
            Request::Subscribe(subscription) => {
                if subscription.period_ms == 0 {
                    return Err(ErrorCode::InvalidArgument.into());
                }
                self.window_ok(subscription.sensors)?;
                if usize::from(subscription.channels_first) >= self.channel_count() {
                    return Err(ErrorCode::UnknownChannel.into());
                }
                self.state.telemetry = Some(TelemetryRun {
                    subscription: *subscription,
                    next: now.wrapping_add(u32::from(subscription.period_ms)),
                    dropped: 0,
                });
                Ok(None)
            }
            Request::Unsubscribe => {
                self.state.telemetry = None;
                Ok(None)
            }
            Request::ClosedLoopPulse(request) => self.closed_loop(request, now).map(|()| None),
            Request::GetLimits => Ok(Some(Uplink::Limits(self.state.limits))),
            Request::SetLimits(limits) => self.set_limits(limits, now).map(Some),
            Request::GetCounters => Ok(Some(Uplink::Counters(self.state.counters))),
        }
    }

    pub(super) fn hello(&mut self, hello: &Hello, now: Millis) -> Result<Uplink, ErrorCode> {
        // a Hello always starts from a clean, safe state
        let stopped = self.stop_all(now);
        self.state.telemetry = None;
        if hello.protocol_version != PROTOCOL_VERSION || hello.schema_hash != SCHEMA_HASH {
            self.state.session = false;
            return Err(ErrorCode::VersionMismatch);
        }
        stopped.map_err(|Fault| ErrorCode::HardwareFault)?;
        let s = &mut self.state;
        s.session = true;
        s.estop = false;
        s.filter = DuplicateFilter::new();
        s.limits = clamp(&s.config.limits, &s.config.caps);
        s.last_valid = now;
        Ok(Uplink::HelloReply(self.board_info()))
    }
}
