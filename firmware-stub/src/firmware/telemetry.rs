//! Telemetry frames and sensor windows.

use embedded_hal::pwm::SetDutyCycle;
use meshworm_protocol::{
    AdcCounts, ErrorCode, MAX_CHANNELS_PER_TELEMETRY, MAX_SENSORS_PER_FRAME, SensorWindow,
    Subscription, Telemetry, UPLINK_FRAME_MAX, Uplink, encode_frame,
};

use super::channel::Channel;
use super::{Fault, Firmware};
use crate::hal::HallAdc;
use crate::time::Millis;

#[derive(Debug, Clone, Copy)]
pub(super) struct TelemetryRun {
    pub(super) subscription: Subscription,
    pub(super) next: Millis,
    pub(super) dropped: u16,
}

impl<G: SetDutyCycle, A: HallAdc, const N: usize> Firmware<G, A, N> {
    pub(super) fn telemetry_step(&mut self, now: Millis) -> Result<(), Fault> {
        let Some(mut run) = self.state.telemetry else {
            return Ok(());
        };
        if !now.is_at_or_after(run.next) {
            return Ok(());
        }
        let period = u32::from(run.subscription.period_ms.max(1));
        // next period strictly after now (a late poll sends one frame, not a burst)
        let late = now.since(run.next);
        run.next = run
            .next
            .wrapping_add(period.saturating_mul(late / period + 1));
        if self.state.tx.telemetry_busy() {
            // the dropped frame still takes an event number, so the host sees the gap
            self.state.event_seq = self.state.event_seq.wrapping_add(1);
            run.dropped = run.dropped.saturating_add(1);
            self.state.counters.telemetry_dropped =
                self.state.counters.telemetry_dropped.wrapping_add(1);
            self.state.telemetry = Some(run);
            return Ok(());
        }
        self.state.telemetry = Some(run);
        let sub = run.subscription;
        let counts = self.read_window(sub.sensors, now)?;
        let mut channels_on = 0u32;
        for bit in 0..MAX_CHANNELS_PER_TELEMETRY {
            let index = usize::from(sub.channels_first).saturating_add(bit);
            if self.state.channels.get(index).is_some_and(Channel::is_on) {
                channels_on |= 1 << bit;
            }
        }
        let telemetry = Uplink::Telemetry(Telemetry {
            timestamp_ms: now.0,
            channels_first: sub.channels_first,
            channels_on,
            sensors_first: sub.sensors.first,
            counts,
            gait: self.gait_phase(),
            dropped: run.dropped,
        });
        let seq = self.state.event_seq;
        self.state.event_seq = seq.wrapping_add(1);
        let mut frame = [0u8; UPLINK_FRAME_MAX];
        let queued = encode_frame(seq, &telemetry, &mut frame)
            .is_ok_and(|n| self.state.tx.push_telemetry(frame.get(..n).unwrap_or(&[])));
        if let Some(run) = self.state.telemetry.as_mut() {
            if queued {
                run.dropped = 0;
            } else {
                run.dropped = run.dropped.saturating_add(1);
                self.state.counters.telemetry_dropped =
                    self.state.counters.telemetry_dropped.wrapping_add(1);
            }
        }
        Ok(())
    }

    pub(super) fn read_window(
        &mut self,
        window: SensorWindow,
        now: Millis,
    ) -> Result<AdcCounts, Fault> {
        let mut counts = AdcCounts::default();
        for offset in 0..window.count {
            let reading = self.read_adc(window.first.wrapping_add(offset), now)?;
            let _ = counts.0.push(reading);
        }
        Ok(counts)
    }

    pub(super) fn window_ok(&self, window: SensorWindow) -> Result<(), ErrorCode> {
        if usize::from(window.count) > MAX_SENSORS_PER_FRAME {
            return Err(ErrorCode::InvalidArgument);
        }
        if u16::from(window.first) + u16::from(window.count)
            > u16::from(self.state.config.adc_channels)
        {
            return Err(ErrorCode::UnknownChannel);
        }
        Ok(())
    }
}
