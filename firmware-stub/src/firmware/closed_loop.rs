//! The closed-loop pulse: `ClosedLoopPulse`, sampling its sensor, ending it.

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{ClosedLoopDone, ClosedLoopPulse, ErrorCode, TripReason, Uplink};

use super::channel::Owner;
use super::interlocks::Refuse;
use super::{Fault, Firmware};
use crate::hal::HallAdc;
use crate::time::Millis;

#[derive(Debug, Clone, Copy)]
pub(super) struct ClosedLoopRun {
    pub(super) channel: u8,
    pub(super) target_counts: u16,
    pub(super) start_counts: u16,
}

impl<G: SetDutyCycle, A: HallAdc, const N: usize> Firmware<G, A, N> {
    /// Ends the running closed loop (if any): channel off, `ClosedLoopDone` queued.
    pub(super) fn end_closed_loop(
        &mut self,
        now: Millis,
        reached: bool,
        end_counts: Option<u16>,
    ) -> Result<(), Fault> {
        let Some(run) = self.state.closed_loop.take() else {
            return Ok(());
        };
        let index = usize::from(run.channel);
        let on_ms = self
            .state
            .channels
            .get(index)
            .filter(|c| c.is_on())
            .map_or(0, |c| u16::try_from(now.since(c.edge)).unwrap_or(u16::MAX));
        self.switch_off(index, now)?;
        self.event(&Uplink::ClosedLoopDone(ClosedLoopDone {
            channel: run.channel,
            reached,
            on_ms,
            start_counts: run.start_counts,
            end_counts: end_counts.unwrap_or(run.start_counts),
        }));
        Ok(())
    }

    pub(super) fn closed_loop_step(&mut self, now: Millis) -> Result<(), Fault> {
        let Some(run) = self.state.closed_loop else {
            return Ok(());
        };
        let index = usize::from(run.channel);
        let Some(channel) = self.state.channels.get(index).copied() else {
            self.state.closed_loop = None;
            return Ok(());
        };
        if !channel.is_on() {
            self.state.closed_loop = None;
            return Ok(());
        }
        if now == channel.edge {
            // just started: the start reading was taken this tick
            return Ok(());
        }
        let reading = self.read_adc(run.channel, now)?;
        if reading.abs_diff(run.start_counts) >= run.target_counts {
            return self.end_closed_loop(now, true, Some(reading));
        }
        let max_on = u32::from(self.state.limits.max_on_ms);
        if now.is_at_or_after(channel.end()) || now.since(channel.edge) >= max_on {
            let reason = if now.is_at_or_after(channel.end()) {
                channel.end_reason().trip()
            } else {
                Some(TripReason::MaxOnTime)
            };
            self.end_closed_loop(now, false, Some(reading))?;
            if let Some(reason) = reason {
                self.trip(run.channel, reason, now);
            }
        }
        Ok(())
    }

    pub(super) fn closed_loop(
        &mut self,
        request: &ClosedLoopPulse,
        now: Millis,
    ) -> Result<(), Refuse> {
        self.actuation_allowed()?;
        let index = usize::from(request.channel);
        if index >= self.channel_count() || request.channel >= self.state.config.adc_channels {
            return Err(ErrorCode::UnknownChannel.into());
        }
        let permille = self.duty_ok(request.duty)?;
        if request.max_on_ms == 0 || request.target_counts == 0 {
            return Err(ErrorCode::InvalidArgument.into());
        }
        if request.max_on_ms > self.state.limits.max_on_ms {
            return Err(self.max_on_refusal());
        }
        if self.state.closed_loop.is_some() || self.gait_owns(request.channel) {
            return Err(ErrorCode::Busy.into());
        }
        let max_on = u32::from(request.max_on_ms);
        // a closed loop starts with any headroom and is cut at the last admissible tick
        let (allowed, end_reason) = self
            .admit(index, permille, max_on, now)
            .map_err(|r| self.refuse(r))?;
        let start_counts = self
            .read_adc(request.channel, now)
            .map_err(|Fault| Refuse::from(ErrorCode::HardwareFault))?;
        self.switch_on(index, permille, allowed, end_reason, Owner::ClosedLoop, now)
            .map_err(|Fault| Refuse::from(ErrorCode::HardwareFault))?;
        self.state.closed_loop = Some(ClosedLoopRun {
            channel: request.channel,
            target_counts: request.target_counts,
            start_counts,
        });
        Ok(())
    }
}
