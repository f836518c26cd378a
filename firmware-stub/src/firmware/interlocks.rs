//! The safety interlocks: admission of a start, refusals on the wire, limits and their caps,
//! the link watchdog.

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{
    Duty, ErrorCode, LimitKind, Limits, Refusal as LimitRefusal, TripReason, Uplink,
};

use super::Firmware;
use super::channel::{Channel, EndReason, HeatModel};
use super::gait::gait_within;
use crate::config::Config;
use crate::hal::HallAdc;
use crate::heat::HEAT_ONE_MS;
use crate::thermal::ThermalLimit;
use crate::time::Millis;

/// A refusal as it goes on the wire: a plain `Nack(code)`, or `Refused` naming the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Refuse {
    pub(super) code: ErrorCode,
    /// `(limit, its value, what the request could have had)`.
    pub(super) limit: Option<(LimitKind, i32, u32)>,
}

impl From<ErrorCode> for Refuse {
    fn from(code: ErrorCode) -> Refuse {
        Refuse { code, limit: None }
    }
}

impl Refuse {
    pub(super) const fn limit(
        code: ErrorCode,
        limit: LimitKind,
        value: i32,
        allowed: u32,
    ) -> Refuse {
        Refuse {
            code,
            limit: Some((limit, value, allowed)),
        }
    }

    pub(super) const fn uplink(self) -> Uplink {
        match self.limit {
            Some((limit, limit_value, allowed)) => Uplink::Refused(LimitRefusal {
                code: self.code,
                limit,
                limit_value,
                allowed,
            }),
            None => Uplink::Nack(self.code),
        }
    }
}

/// Why a channel may not start now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Refusal {
    Busy,
    /// In its cool-down for this many more ms.
    Cooldown(u32),
    ChannelBudget,
    /// The heat account would pass the budget; this many ms would fit.
    Heat(u32),
    /// A thermal bound would pass its limit; this many ms would fit.
    Overheat(ThermalLimit, u32),
    UnknownChannel,
}

impl Refusal {
    pub(super) const fn trip(self) -> TripReason {
        match self {
            Refusal::Busy | Refusal::Cooldown(_) => TripReason::Cooldown,
            Refusal::ChannelBudget => TripReason::ChannelBudget,
            Refusal::Heat(_) => TripReason::HeatBudget,
            Refusal::Overheat(ThermalLimit::Wire, _) => TripReason::WireTemperature,
            Refusal::Overheat(ThermalLimit::Mesh, _) => TripReason::MeshTemperature,
            Refusal::UnknownChannel => TripReason::HardwareFault,
        }
    }

    /// The wire form, naming the limit and its value.
    pub(super) fn refuse(self, limits: &Limits, config: &Config, channels_on: usize) -> Refuse {
        match self {
            Refusal::Busy => ErrorCode::Busy.into(),
            Refusal::UnknownChannel => ErrorCode::UnknownChannel.into(),
            Refusal::Cooldown(left) => Refuse::limit(
                ErrorCode::CoolingDown,
                LimitKind::MinCooldown,
                i32::from(limits.min_cooldown_ms),
                left,
            ),
            Refusal::ChannelBudget => Refuse::limit(
                ErrorCode::ChannelBudget,
                LimitKind::MaxChannelsOn,
                i32::from(limits.max_channels_on),
                u32::try_from(usize::from(limits.max_channels_on).saturating_sub(channels_on))
                    .unwrap_or(0),
            ),
            Refusal::Heat(allowed) => Refuse::limit(
                ErrorCode::LimitExceeded,
                LimitKind::HeatBudget,
                i32::from(limits.heat_budget_ms),
                allowed,
            ),
            Refusal::Overheat(ThermalLimit::Wire, allowed) => Refuse::limit(
                ErrorCode::Overheat,
                LimitKind::WireTemperature,
                i32::from(config.provisioning.wire_limit_dc),
                allowed,
            ),
            Refusal::Overheat(ThermalLimit::Mesh, allowed) => Refuse::limit(
                ErrorCode::Overheat,
                LimitKind::MeshTemperature,
                i32::from(config.provisioning.mesh_limit_dc),
                allowed,
            ),
        }
    }
}

/// The first field of `limits` above its cap in `caps` (an invalid duty counts as above),
/// with the cap.
pub(crate) fn above_cap(limits: &Limits, caps: &Limits) -> Option<(LimitKind, u32)> {
    let checks = [
        (
            LimitKind::MaxOnTime,
            u32::from(limits.max_on_ms),
            u32::from(caps.max_on_ms),
        ),
        (
            LimitKind::HeatBudget,
            u32::from(limits.heat_budget_ms),
            u32::from(caps.heat_budget_ms),
        ),
        (
            LimitKind::MinCooldown,
            u32::from(limits.min_cooldown_ms),
            u32::from(caps.min_cooldown_ms),
        ),
        (
            LimitKind::MaxChannelsOn,
            u32::from(limits.max_channels_on),
            u32::from(caps.max_channels_on),
        ),
        (
            LimitKind::Watchdog,
            u32::from(limits.watchdog_ms),
            u32::from(caps.watchdog_ms),
        ),
        (
            LimitKind::MaxDuty,
            if limits.max_duty.is_valid() {
                u32::from(limits.max_duty.permille())
            } else {
                u32::MAX
            },
            u32::from(caps.max_duty.permille().min(1000)),
        ),
    ];
    checks
        .into_iter()
        .find(|(_, value, cap)| value > cap)
        .map(|(kind, _, cap)| (kind, cap))
}

impl<G: SetDutyCycle, A: HallAdc, const N: usize> Firmware<G, A, N> {
    /// Whether `index` may start a pulse of up to `duration` ms at `permille` now; returns how
    /// long it may stay on (≤ `duration`) before its thermal bounds
    /// ([`thermal`](crate::thermal)) or its heat account would pass their limits, and which
    /// limit ends it if that is shorter than `duration`.
    pub(super) fn admit(
        &self,
        index: usize,
        permille: u16,
        duration: u32,
        now: Millis,
    ) -> Result<(u32, EndReason), Refusal> {
        let s = &self.state;
        let channel = s.channels.get(index).ok_or(Refusal::UnknownChannel)?;
        if channel.is_on() {
            return Err(Refusal::Busy);
        }
        let off_for = now.since(channel.edge);
        let cooldown = u32::from(s.limits.min_cooldown_ms);
        if !channel.rested() && off_for < cooldown {
            return Err(Refusal::Cooldown(cooldown - off_for));
        }
        if self.channels_on() >= usize::from(s.limits.max_channels_on) {
            return Err(Refusal::ChannelBudget);
        }
        let model = HeatModel::of(&s.config);
        let effective = self.effective_permille(index, permille);
        let Some(thermal) = self.thermal_model() else {
            return Err(Refusal::Overheat(ThermalLimit::Wire, 0));
        };
        let (thermal_ms, binding) = thermal.allowed_on_ms(
            channel.thermal_at(now, model, Some(&thermal)),
            model.rate(effective),
            f64::from(effective) / 1000.0,
            duration,
        );
        let budget = u32::from(s.limits.heat_budget_ms).saturating_mul(HEAT_ONE_MS);
        let heat_ms = model
            .ms_until(channel.heat_at(now, model), effective, budget, duration)
            .unwrap_or(0);
        if heat_ms < thermal_ms {
            return match heat_ms {
                0 => Err(Refusal::Heat(0)),
                ms => Ok((ms, EndReason::Heat)),
            };
        }
        match (thermal_ms, binding) {
            (0, limit) => Err(Refusal::Overheat(limit.unwrap_or(ThermalLimit::Wire), 0)),
            (ms, Some(limit)) => Ok((ms, EndReason::of(limit))),
            (ms, None) => Ok((ms, EndReason::Normal)),
        }
    }

    pub(super) fn watchdog(&mut self, now: Millis) {
        let s = &self.state;
        if !s.session || s.watchdog_fired {
            return;
        }
        if now.since(s.last_valid) >= u32::from(s.limits.watchdog_ms) {
            self.state.watchdog_fired = true;
            self.state.watchdog_at = now;
            self.state.counters.trips = self.state.counters.trips.wrapping_add(1);
            if self.stop_all(now).is_err() {
                // the fault has been reported; the watchdog event still follows
            }
        }
    }

    /// Checks common to every request that switches a channel on.
    pub(super) fn actuation_allowed(&self) -> Result<(), ErrorCode> {
        if self.state.estop {
            Err(ErrorCode::EmergencyStopped)
        } else {
            Ok(())
        }
    }

    pub(super) fn duty_ok(&self, duty: Duty) -> Result<u16, Refuse> {
        let max = self.state.limits.max_duty.permille();
        if !duty.is_valid() || duty.permille() > max {
            return Err(Refuse::limit(
                ErrorCode::LimitExceeded,
                LimitKind::MaxDuty,
                i32::from(max),
                u32::from(max),
            ));
        }
        if duty.permille() == 0 {
            return Err(ErrorCode::InvalidArgument.into());
        }
        Ok(duty.permille())
    }

    /// The refusal of an on-time above `max_on_ms`.
    pub(super) fn max_on_refusal(&self) -> Refuse {
        let max_on = self.state.limits.max_on_ms;
        Refuse::limit(
            ErrorCode::LimitExceeded,
            LimitKind::MaxOnTime,
            i32::from(max_on),
            u32::from(max_on),
        )
    }

    /// The wire form of a start refusal.
    pub(super) fn refuse(&self, refusal: Refusal) -> Refuse {
        refusal.refuse(&self.state.limits, &self.state.config, self.channels_on())
    }

    pub(super) fn set_limits(&mut self, limits: &Limits, now: Millis) -> Result<Uplink, Refuse> {
        if let Some((kind, cap)) = above_cap(limits, &self.state.config.caps) {
            return Err(Refuse::limit(
                ErrorCode::LimitExceeded,
                kind,
                i32::try_from(cap).unwrap_or(i32::MAX),
                cap,
            ));
        }
        // a limit that admits nothing is not a limit (stopping is EmergencyStop's job)
        if limits.max_on_ms == 0
            || limits.heat_budget_ms == 0
            || limits.max_channels_on == 0
            || limits.watchdog_ms == 0
            || limits.max_duty.permille() == 0
        {
            return Err(ErrorCode::InvalidArgument.into());
        }
        // never switch running channels off behind the host's back for these two: refuse
        let running_duty = self
            .state
            .channels
            .iter()
            .map(Channel::duty)
            .max()
            .unwrap_or(0);
        if self.channels_on() > usize::from(limits.max_channels_on)
            || running_duty > limits.max_duty.permille()
        {
            return Err(ErrorCode::Busy.into());
        }
        // nor change the schedule of the running gait: it must still pass what StartGait checks
        if let Some(run) = self.state.gait
            && gait_within(&run.gait, limits).is_err()
        {
            return Err(ErrorCode::Busy.into());
        }
        self.state.limits = *limits;
        // a lower heat budget shortens running pulses (they are then cut with a HeatBudget
        // trip); a lower max_on cuts them at the new max_on (MaxOnTime trip, in `pulse_ends`)
        let model = HeatModel::of(&self.state.config);
        let budget = u32::from(limits.heat_budget_ms).saturating_mul(HEAT_ONE_MS);
        for channel in self.state.channels.iter_mut().filter(|c| c.is_on()) {
            let planned = u32::from(channel.on_ms);
            let allowed = model
                .ms_until(channel.heat, channel.duty(), budget, planned)
                .unwrap_or(0);
            if allowed < planned {
                channel.set_end(allowed, EndReason::Heat);
            }
        }
        let _ = now;
        Ok(Uplink::Limits(self.state.limits))
    }
}
