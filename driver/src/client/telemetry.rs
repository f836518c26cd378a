//! Waiting in the transport's time, events and telemetry.

use std::time::Duration;

use meshworm_protocol::Telemetry;

use super::{Event, Meshworm, SLEEP_SLICE};
use crate::error::Error;
use crate::transport::Transport;

impl<T: Transport> Meshworm<T> {
    /// Waits `duration` in the transport's time (virtual on the emulator, wall on a board),
    /// feeding the watchdog and collecting telemetry and events.
    ///
    /// # Errors
    /// Link errors, and [`Error::BoardReset`] if the board reset meanwhile.
    pub fn sleep(&self, duration: Duration) -> Result<(), Error> {
        let deadline = self.now() + duration;
        self.wait_until(deadline, &mut |_| false).map(|_| ())
    }

    /// Waits at most `timeout` (transport time) for an event matching `matches`, feeding the
    /// watchdog meanwhile; returns it (removed from the queue), or `None` on timeout. Events
    /// already queued are considered first.
    ///
    /// # Errors
    /// Link errors, and [`Error::BoardReset`].
    pub fn wait_event(
        &self,
        timeout: Duration,
        mut matches: impl FnMut(&Event) -> bool,
    ) -> Result<Option<Event>, Error> {
        let deadline = self.now() + timeout;
        self.wait_until(deadline, &mut matches)
    }

    pub(super) fn wait_until(
        &self,
        deadline: Duration,
        matches: &mut dyn FnMut(&Event) -> bool,
    ) -> Result<Option<Event>, Error> {
        loop {
            // Slices keep other handles (facade objects, the heartbeat thread) responsive.
            let mut inner = self.lock();
            let now = inner.transport.now();
            let slice_end = deadline.min(now + SLEEP_SLICE);
            match inner.pump_until(slice_end, matches) {
                Ok(Some(event)) => return Ok(Some(event)),
                Ok(None) => {}
                // the reconnect policy rides it out (or gives up with the error)
                Err(lost) if inner.rides_out(&lost) => {
                    inner.ride_out(lost)?;
                    continue;
                }
                Err(e) => return Err(e),
            }
            if inner.transport.now() >= deadline {
                return Ok(None);
            }
        }
    }

    /// Reads whatever the board has sent by now without waiting (events and telemetry).
    ///
    /// # Errors
    /// Link errors.
    pub fn poll(&self) -> Result<(), Error> {
        let mut inner = self.lock();
        if inner.read_once(Duration::ZERO, None, None)?.is_some() {
            inner.stats.stale_replies += 1;
        }
        Ok(())
    }

    /// Takes every queued event.
    pub fn take_events(&self) -> Vec<Event> {
        self.lock().events.drain(..).collect()
    }

    /// Takes the oldest queued event.
    pub fn next_event(&self) -> Option<Event> {
        self.lock().events.pop_front()
    }

    /// Takes every buffered telemetry frame, oldest first.
    pub fn take_telemetry(&self) -> Vec<Telemetry> {
        self.lock().telemetry.drain(..).collect()
    }

    /// Telemetry frames the host dropped because its ring was full (the board's own drops are
    /// in [`Telemetry::dropped`] and [`Counters::telemetry_dropped`](meshworm_protocol::Counters::telemetry_dropped)).
    pub fn telemetry_dropped(&self) -> u64 {
        self.lock().telemetry_dropped
    }
}
