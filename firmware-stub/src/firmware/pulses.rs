//! Switching channels on and off, `Pulse`, pulse ends and faults.

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{ClosedLoopDone, ErrorCode, Pulse, TripReason, Uplink};

use super::channel::{Channel, EndReason, HeatModel, Owner};
use super::interlocks::{Refusal, Refuse};
use super::{ALL_CHANNELS, Fault, Firmware, SETTLED_MS};
use crate::hal::{HallAdc, gate_duty};
use crate::thermal::ThermalLimit;
use crate::time::Millis;

impl<G: SetDutyCycle, A: HallAdc, const N: usize> Firmware<G, A, N> {
    pub(super) fn write_gate(&mut self, index: usize, permille: u16) -> Result<(), Fault> {
        let gate = self.gates.get_mut(index).ok_or(Fault)?;
        let duty = gate_duty(permille, gate.max_duty_cycle());
        gate.set_duty_cycle(duty).map_err(|_| Fault)
    }

    /// The drive level a gate really applies for a requested level: the gate duty is rounded
    /// up to its resolution, so an [`OnOff`](crate::OnOff) gate drives any non-zero level at
    /// 1000 ‰. The heat account uses this level, never the (possibly lower) requested one.
    pub(super) fn effective_permille(&self, index: usize, permille: u16) -> u16 {
        let Some(gate) = self.gates.get(index) else {
            return permille;
        };
        let max = gate.max_duty_cycle();
        if max == 0 {
            return permille;
        }
        let applied = u32::from(gate_duty(permille, max));
        let effective = (applied * 1000).div_ceil(u32::from(max));
        u16::try_from(effective.min(1000)).unwrap_or(1000)
    }

    /// Switches a channel off (accounting its heat); on a gate error every channel goes off.
    pub(super) fn switch_off(&mut self, index: usize, now: Millis) -> Result<(), Fault> {
        let model = HeatModel::of(&self.state.config);
        let thermal = self.thermal_model();
        let Some(channel) = self.state.channels.get_mut(index) else {
            return Ok(());
        };
        if !channel.is_on() {
            return Ok(());
        }
        channel.set_off(now, model, thermal.as_ref());
        if self.write_gate(index, 0).is_err() {
            self.hardware_fault(now);
            return Err(Fault);
        }
        Ok(())
    }

    /// Switches a channel on for `on_ms` (already admitted).
    pub(super) fn switch_on(
        &mut self,
        index: usize,
        permille: u16,
        on_ms: u32,
        end_reason: EndReason,
        owner: Owner,
        now: Millis,
    ) -> Result<(), Fault> {
        let model = HeatModel::of(&self.state.config);
        let thermal = self.thermal_model();
        let effective = self.effective_permille(index, permille);
        let Some(channel) = self.state.channels.get_mut(index) else {
            return Err(Fault);
        };
        channel.set_on(
            now,
            model,
            thermal.as_ref(),
            effective,
            on_ms,
            end_reason,
            owner,
        );
        self.state.counters.pulses = self.state.counters.pulses.wrapping_add(1);
        if self.write_gate(index, permille).is_err() {
            self.hardware_fault(now);
            return Err(Fault);
        }
        Ok(())
    }

    /// Every gate off (errors ignored: every gate is tried), gait stopped, closed loop ended.
    /// Returns whether any gate reported an error.
    /// With `every_gate`, gates believed off are written too (after a hardware fault).
    pub(super) fn force_all_off(&mut self, now: Millis, every_gate: bool) -> bool {
        let model = HeatModel::of(&self.state.config);
        let thermal = self.thermal_model();
        let mut error = false;
        for (channel, gate) in self.state.channels.iter_mut().zip(self.gates.iter_mut()) {
            let was_on = channel.is_on();
            if was_on {
                channel.set_off(now, model, thermal.as_ref());
            }
            if was_on || every_gate {
                error |= gate.set_duty_cycle(0).is_err();
            }
        }
        self.state.gait = None;
        if let Some(run) = self.state.closed_loop.take() {
            // the sensor is not read again here (it may be what failed)
            self.event(&Uplink::ClosedLoopDone(ClosedLoopDone {
                channel: run.channel,
                reached: false,
                on_ms: 0,
                start_counts: run.start_counts,
                end_counts: run.start_counts,
            }));
        }
        error
    }

    /// Stops everything (every channel off, gait stopped, closed loop ended); returns whether
    /// anything was running.
    pub(super) fn stop_all(&mut self, now: Millis) -> Result<bool, Fault> {
        let active =
            self.channels_on() > 0 || self.state.gait.is_some() || self.state.closed_loop.is_some();
        if self.end_closed_loop(now, false, None).is_err() {
            return Err(Fault);
        }
        if self.force_all_off(now, false) {
            self.hardware_fault(now);
            return Err(Fault);
        }
        Ok(active)
    }

    /// A pin or ADC error: every channel off, gait stopped, closed loop aborted, trip reported.
    pub(super) fn hardware_fault(&mut self, now: Millis) {
        let _ = self.force_all_off(now, true);
        self.trip(ALL_CHANNELS, TripReason::HardwareFault, now);
    }

    pub(super) fn read_adc(&mut self, channel: u8, now: Millis) -> Result<u16, Fault> {
        match self.adc.read(channel) {
            Ok(value) => Ok(value),
            Err(_) => {
                self.hardware_fault(now);
                Err(Fault)
            }
        }
    }

    pub(super) fn pulse_ends(&mut self, now: Millis) -> Result<(), Fault> {
        let max_on = u32::from(self.state.limits.max_on_ms);
        for index in 0..N {
            let Some(channel) = self.state.channels.get(index).copied() else {
                continue;
            };
            if !channel.is_on() {
                continue;
            }
            let reason = if now.is_at_or_after(channel.end()) {
                channel.end_reason().trip()
            } else if now.since(channel.edge) >= max_on {
                Some(TripReason::MaxOnTime)
            } else {
                continue;
            };
            self.switch_off(index, now)?;
            if let Some(reason) = reason {
                self.trip(u8::try_from(index).unwrap_or(ALL_CHANNELS), reason, now);
            }
        }
        Ok(())
    }

    /// Resets long-settled channels so the wrapping clock can never alias their history.
    pub(super) fn settle_idle(&mut self, now: Millis) {
        let settled = self.thermal_model().map(|t| t.settled());
        for channel in self.state.channels.iter_mut().filter(|c| !c.is_on()) {
            if now.since(channel.edge) >= SETTLED_MS {
                *channel = Channel::off(now, settled.unwrap_or(channel.thermal));
            }
        }
    }

    pub(super) fn pulse(&mut self, pulse: &Pulse, now: Millis) -> Result<(), Refuse> {
        self.actuation_allowed()?;
        let index = usize::from(pulse.channel);
        if index >= self.channel_count() {
            return Err(ErrorCode::UnknownChannel.into());
        }
        let permille = self.duty_ok(pulse.duty)?;
        if pulse.duration_ms == 0 {
            return Err(ErrorCode::InvalidArgument.into());
        }
        if pulse.duration_ms > self.state.limits.max_on_ms {
            return Err(self.max_on_refusal());
        }
        if self.gait_owns(pulse.channel) {
            return Err(ErrorCode::Busy.into());
        }
        let duration = u32::from(pulse.duration_ms);
        let (allowed, reason) = self
            .admit(index, permille, duration, now)
            .map_err(|r| self.refuse(r))?;
        if allowed < duration {
            // a pulse is refused, never shortened: say which limit and what would fit
            let refusal = match reason {
                EndReason::Wire => Refusal::Overheat(ThermalLimit::Wire, allowed),
                EndReason::Mesh => Refusal::Overheat(ThermalLimit::Mesh, allowed),
                EndReason::Heat | EndReason::Normal => Refusal::Heat(allowed),
            };
            return Err(self.refuse(refusal));
        }
        self.switch_on(
            index,
            permille,
            duration,
            EndReason::Normal,
            Owner::Pulse,
            now,
        )
        .map_err(|Fault| ErrorCode::HardwareFault.into())
    }
}
