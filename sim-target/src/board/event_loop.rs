//! The event loop: the next instant something happens, the firmware run at it, the UART
//! drained and the gates read back (see the [module docs](super)).

use std::time::Duration;

use meshworm_firmware::Millis;

use super::{GateEdge, IDLE_CHUNK_NS, Sim, SimError, TX_CHUNK, Watch, lock};
use crate::clock::{NS_PER_TICK, VirtualTime, deadline_tick, firmware_millis};

impl Sim {
    /// The event loop.
    pub(super) fn run(
        &mut self,
        end: VirtualTime,
        watch: Watch,
        cond: &mut dyn FnMut(&Sim) -> bool,
    ) -> Result<bool, SimError> {
        let check = watch != Watch::None;
        if check && cond(self) {
            return Ok(true);
        }
        while self.now < end {
            let next = self.next_event(end, watch);
            if next > self.now {
                let until = next.seconds();
                lock(&self.world).advance(until, &self.duties)?;
                self.account_gates(next);
                self.now = next;
            }
            if self.firmware_due() {
                self.run_firmware();
            }
            if let Some(t) = self.next_sample
                && t <= self.now
            {
                self.take_sample();
            }
            self.take_camera_frame();
            if check && cond(self) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The earliest instant something happens, capped at `end`.
    pub(super) fn next_event(&self, end: VirtualTime, watch: Watch) -> VirtualTime {
        let now = self.now.ns();
        let first_free_tick = self.last_tick + 1;
        let mut next = end.ns();
        if watch == Watch::Condition {
            next = next.min(now.saturating_add(IDLE_CHUNK_NS));
        }
        if watch != Watch::None
            && let Some(t) = self.board_to_host.next_arrival_after(now)
        {
            next = next.min(t);
        }
        // a poll runs at a whole tick after the firmware's last call, never in the past
        let first_free_tick = first_free_tick.max(self.now.tick_ceil());
        if let Some(t) = self.host_to_board.delimiter_arrival_ns() {
            // a complete frame: the firmware takes it at once
            next = next.min(t);
        }
        if let Some(t) = self.host_to_board.front_arrival_ns() {
            let tick = t.div_ceil(NS_PER_TICK).max(first_free_tick);
            next = next.min(tick.saturating_mul(NS_PER_TICK));
        }
        if let Some(Millis(d)) = self.core.next_deadline() {
            let tick = deadline_tick(self.last_tick, d).max(first_free_tick);
            next = next.min(tick.saturating_mul(NS_PER_TICK));
        }
        if self.tx_backlog {
            next = next.min(first_free_tick.saturating_mul(NS_PER_TICK));
        }
        if let Some(t) = self.next_sample {
            next = next.min(t.ns());
        }
        if let Some(camera) = &self.camera {
            next = next.min(u64::try_from(camera.next_time().as_nanos()).unwrap_or(u64::MAX));
        }
        VirtualTime::from_ns(next.max(now))
    }

    pub(super) fn tick_due(&self, tick: u64) -> bool {
        let tick_ns = tick.saturating_mul(NS_PER_TICK);
        self.tx_backlog
            || self
                .host_to_board
                .front_arrival_ns()
                .is_some_and(|t| t <= tick_ns)
            || self
                .core
                .next_deadline()
                .is_some_and(|Millis(d)| deadline_tick(self.last_tick, d) <= tick)
    }

    /// Whether the firmware runs at the current instant: a host frame's delimiter has arrived
    /// (RX), or this is a whole tick after the firmware's last call at which a deadline, a
    /// transmit backlog or a partial frame's bytes are due (timer).
    pub(super) fn firmware_due(&self) -> bool {
        let now = self.now.ns();
        if self
            .host_to_board
            .delimiter_arrival_ns()
            .is_some_and(|t| t <= now)
        {
            return true;
        }
        self.now.is_tick() && {
            let tick = self.now.tick_floor();
            tick > self.last_tick && self.tick_due(tick)
        }
    }

    /// Runs the firmware at the current instant (the physics is already here): `receive` with
    /// every host byte that has arrived, else `poll`, at firmware time `Millis(⌊now⌋)`; then
    /// drains its transmit queue and reads the gates back, both at this instant.
    pub(super) fn run_firmware(&mut self) {
        let now_ns = self.now.ns();
        let tick = self.now.tick_floor();
        let now = Millis(firmware_millis(tick));
        self.rx_scratch.clear();
        if self
            .host_to_board
            .drain_arrived_into(now_ns, &mut self.rx_scratch)
            > 0
        {
            // `receive` also runs everything `poll` runs, before and after the frames
            self.core.receive(now, &self.rx_scratch);
        } else {
            self.core.poll(now);
        }
        self.last_tick = self.last_tick.max(tick);
        self.drain_tx(now_ns);
        self.read_gates(now_ns);
    }

    /// Takes what the board → host line can carry before the next tick from the firmware; if
    /// the firmware still has bytes queued, the board comes back at the next tick for more.
    pub(super) fn drain_tx(&mut self, now_ns: u64) {
        let horizon = (now_ns / NS_PER_TICK)
            .saturating_add(1)
            .saturating_mul(NS_PER_TICK);
        while self.core.tx_pending() > 0 {
            let room = self
                .board_to_host
                .room_before(now_ns, horizon)
                .min(TX_CHUNK);
            if room == 0 {
                break;
            }
            let n = self.core.transmit(&mut self.tx_scratch[..room]);
            if n == 0 {
                break;
            }
            if !self.link_cut {
                self.board_to_host.write(now_ns, &self.tx_scratch[..n]);
            }
        }
        self.tx_backlog = self.core.tx_pending() > 0;
    }

    /// Reads the gate duties back from the firmware's HAL objects and records edges.
    pub(super) fn read_gates(&mut self, at_ns: u64) {
        let gates = self.core.gates();
        let mut on = 0;
        for (ch, gate) in gates.iter().enumerate().take(self.channels) {
            let duty = gate.fraction();
            if duty > 0.0 {
                on += 1;
            }
            let old = self.duties[ch];
            if duty != old {
                self.duties[ch] = duty;
                if old == 0.0 {
                    self.on_since[ch] = Some(at_ns);
                    self.stats.pulses[ch] += 1;
                } else if duty == 0.0
                    && let Some(start) = self.on_since[ch].take()
                {
                    let on = Duration::from_nanos(at_ns.saturating_sub(start));
                    if on > self.stats.max_on[ch] {
                        self.stats.max_on[ch] = on;
                    }
                }
                if let Some(h) = self.history.as_mut() {
                    h.push(GateEdge {
                        time: Duration::from_nanos(at_ns),
                        channel: ch,
                        duty,
                    });
                }
            }
        }
        self.stats.max_channels_on = self.stats.max_channels_on.max(on);
    }

    /// Integrates duty (mean coil power of a PWM-switched current source ∝ duty) over the interval that ends at `next` (gates constant over it).
    pub(super) fn account_gates(&mut self, next: VirtualTime) {
        let dt = next.ns().saturating_sub(self.now.ns());
        for (ch, &duty) in self.duties.iter().enumerate() {
            if duty > 0.0 {
                let add = Duration::from_nanos((duty * dt as f64).round() as u64);
                self.stats.full_duty_equivalent[ch] += add;
            }
        }
    }
}
