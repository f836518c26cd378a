//! Gaits: the running gait ([`GaitRun`]), its slots and `StartGait`'s checks (the schedule
//! itself is [`crate::gait`]'s).

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{ErrorCode, Gait, GaitDone, LimitKind, Limits, TripReason, Uplink};

use super::channel::{EndReason, Owner};
use super::interlocks::Refuse;
use super::{Fault, Firmware};
use crate::gait;
use crate::hal::HallAdc;
use crate::time::Millis;

#[derive(Debug, Clone, Copy)]
pub(super) struct GaitRun {
    pub(super) gait: Gait,
    pub(super) cycle_start: Millis,
    /// Slot to start next; `segments` = the end of the cycle.
    pub(super) next_slot: u8,
    /// Slot most recently started (for telemetry).
    pub(super) slot: u8,
    pub(super) cycles_done: u16,
}

impl GaitRun {
    pub(super) fn next_time(&self) -> Millis {
        let offset = if self.next_slot >= self.gait.segments {
            u32::from(self.gait.period_ms)
        } else {
            gait::slot_offset_ms(&self.gait, self.next_slot)
        };
        self.cycle_start.wrapping_add(offset)
    }
}

/// Whether `gait` (shape already checked) fits `limits`: duty, pulse width, contracted
/// segments per slot, and its own schedule against the cool-down. The refusal names the limit.
pub(super) fn gait_within(gait: &Gait, limits: &Limits) -> Result<(), Refuse> {
    let max_duty = limits.max_duty.permille();
    if gait.duty.permille() > max_duty {
        return Err(Refuse::limit(
            ErrorCode::LimitExceeded,
            LimitKind::MaxDuty,
            i32::from(max_duty),
            u32::from(max_duty),
        ));
    }
    if gait.pulse_ms > limits.max_on_ms {
        return Err(Refuse::limit(
            ErrorCode::LimitExceeded,
            LimitKind::MaxOnTime,
            i32::from(limits.max_on_ms),
            u32::from(limits.max_on_ms),
        ));
    }
    let per_slot = u16::from(gait.waves) * u16::from(gait.wave_length);
    if per_slot > u16::from(limits.max_channels_on) {
        return Err(Refuse::limit(
            ErrorCode::ChannelBudget,
            LimitKind::MaxChannelsOn,
            i32::from(limits.max_channels_on),
            u32::from(limits.max_channels_on),
        ));
    }
    let gap = min_pulse_gap_ms(gait);
    if gap < u32::from(gait.pulse_ms) + u32::from(limits.min_cooldown_ms) {
        // `allowed`: the off-time the gait's own schedule leaves a segment
        return Err(Refuse::limit(
            ErrorCode::CoolingDown,
            LimitKind::MinCooldown,
            i32::from(limits.min_cooldown_ms),
            gap.saturating_sub(u32::from(gait.pulse_ms)),
        ));
    }
    Ok(())
}

/// Shortest time between the starts of two consecutive pulses of one segment in `gait`
/// (over a cycle and into the next); `u32::MAX` if no segment is pulsed twice per cycle.
pub(super) fn min_pulse_gap_ms(gait: &Gait) -> u32 {
    let period = u32::from(gait.period_ms);
    let mut best = u32::MAX;
    for segment in 0..gait.segments {
        let mut first: Option<u32> = None;
        let mut previous: Option<u32> = None;
        for slot in 0..gait.segments {
            if !gait::contracts(gait, slot, segment) {
                continue;
            }
            let t = gait::slot_offset_ms(gait, slot);
            if let Some(p) = previous {
                best = best.min(t - p);
            }
            first = first.or(Some(t));
            previous = Some(t);
        }
        if let (Some(f), Some(p)) = (first, previous) {
            // into the next cycle
            best = best.min(period + f - p);
        }
    }
    best
}

impl<G: SetDutyCycle, A: HallAdc, const N: usize> Firmware<G, A, N> {
    pub(super) fn gait_step(&mut self, now: Millis) -> Result<(), Fault> {
        // a poll more than a cycle late skips the missed whole cycles arithmetically
        if let Some(mut run) = self.state.gait {
            let period = u32::from(run.gait.period_ms).max(1);
            let behind = now.offset_from(run.cycle_start);
            if behind > 0 && behind.unsigned_abs() / period >= 2 {
                let skip = behind.unsigned_abs() / period - 1;
                let skip16 = u16::try_from(skip).unwrap_or(u16::MAX);
                run.cycles_done = run.cycles_done.saturating_add(skip16.saturating_sub(1));
                if let Some(cycles) = run.gait.cycles {
                    run.cycles_done = run.cycles_done.min(cycles.saturating_sub(1));
                }
                run.cycle_start = run
                    .cycle_start
                    .wrapping_add(skip.saturating_sub(1).saturating_mul(period));
                // the last skipped cycle ends through the normal path below
                run.next_slot = run.gait.segments;
                self.state.gait = Some(run);
            }
        }
        // bounded: with the skip above at most two cycles of slots are walked here
        let mut guard = 0u16;
        while let Some(mut run) = self.state.gait {
            let due = run.next_time();
            if !now.is_at_or_after(due) {
                break;
            }
            guard = guard.saturating_add(1);
            if run.next_slot >= run.gait.segments {
                // end of a cycle
                run.cycles_done = run.cycles_done.wrapping_add(1);
                if run.gait.cycles.is_some_and(|c| run.cycles_done >= c) {
                    self.state.gait = None;
                    self.event(&Uplink::GaitDone(GaitDone {
                        cycles: run.cycles_done,
                    }));
                    break;
                }
                run.cycle_start = run.cycle_start.wrapping_add(u32::from(run.gait.period_ms));
                run.next_slot = 0;
                self.state.gait = Some(run);
                continue;
            }
            let slot = run.next_slot;
            run.next_slot = slot.saturating_add(1);
            run.slot = slot;
            self.state.gait = Some(run);
            // a late poll skips slots whose successor is also due (their pulses would be late)
            if now.is_at_or_after(run.next_time()) && guard < 600 {
                continue;
            }
            self.start_slot(&run, slot, now)?;
            if guard >= 600 {
                break;
            }
        }
        Ok(())
    }

    /// Pulses every segment contracted in `slot`; a segment that may not start is skipped and
    /// reported as a trip, the rest of the gait goes on. A pulse that would take its thermal
    /// bounds or heat account past a limit is clipped to end at the last admissible tick (the
    /// cut is reported as `SafetyTrip{WireTemperature | MeshTemperature | HeatBudget}` at that
    /// tick); it is skipped, with the same trip at once, if less than
    /// [`gait::MIN_CLIPPED_PULSE_MS`] of headroom is left.
    pub(super) fn start_slot(&mut self, run: &GaitRun, slot: u8, now: Millis) -> Result<(), Fault> {
        let gait = run.gait;
        let permille = gait
            .duty
            .permille()
            .min(self.state.limits.max_duty.permille());
        let on_ms = gait::slot_pulse_ms(&gait).min(u32::from(self.state.limits.max_on_ms));
        if permille == 0 || on_ms == 0 {
            return Ok(());
        }
        for segment in 0..gait.segments {
            if !gait::contracts(&gait, slot, segment) {
                continue;
            }
            let index = usize::from(segment);
            match self.admit(index, permille, on_ms, now) {
                Ok((ms, _)) if ms >= on_ms => {
                    self.switch_on(index, permille, on_ms, EndReason::Normal, Owner::Gait, now)?
                }
                Ok((ms, reason)) if ms >= gait::MIN_CLIPPED_PULSE_MS => {
                    // clipped: `pulse_ends` cuts it at `ms` with the limit's trip
                    self.switch_on(index, permille, ms, reason, Owner::Gait, now)?
                }
                Ok((_, reason)) => {
                    let trip = reason.trip().unwrap_or(TripReason::HeatBudget);
                    self.trip(segment, trip, now)
                }
                Err(refusal) => self.trip(segment, refusal.trip(), now),
            }
        }
        Ok(())
    }

    pub(super) fn gait_owns(&self, channel: u8) -> bool {
        self.state
            .gait
            .is_some_and(|run| channel < run.gait.segments)
    }

    pub(super) fn start_gait(&mut self, gait: &Gait, now: Millis) -> Result<(), Refuse> {
        self.actuation_allowed()?;
        gait::check_shape(gait).map_err(|_| Refuse::from(ErrorCode::InvalidArgument))?;
        if usize::from(gait.segments) > self.channel_count() {
            return Err(ErrorCode::UnknownChannel.into());
        }
        self.duty_ok(gait.duty)?;
        gait_within(gait, &self.state.limits)?;
        if self.state.gait.is_some() {
            return Err(ErrorCode::Busy.into());
        }
        self.state.gait = Some(GaitRun {
            gait: *gait,
            cycle_start: now,
            next_slot: 0,
            slot: 0,
            cycles_done: 0,
        });
        Ok(())
    }
}
