//! # meshworm-firmware
//!
//! The Meshworm board's firmware core, written once: the real ATmega88PA board runs it over
//! its HAL, and the emulator (`meshworm-sim`) runs the very same code over emulated pins.
//! `#![no_std]`, no allocation, and no panic reachable from any input: whatever bytes arrive,
//! the worst outcome is a typed `Nack` and every MOSFET channel off.
//!
//! A NiTi coil left on burns through the polyester mesh, so the safety interlocks below are
//! enforced here, whatever the host asks.
//!
//! ## The shape of it
//!
//! [`Firmware<G, A, N>`](Firmware) owns `N` MOSFET gates `G`
//! ([`embedded_hal::pwm::SetDutyCycle`]; wrap plain digital outputs in [`OnOff`]) and a
//! hall-sensor ADC `A` ([`HallAdc`], our own trait: embedded-hal 1.0 has none). It never owns
//! a clock or a UART: the caller passes the time ([`Millis`]) and moves bytes.
//!
//! | call | when | does |
//! |---|---|---|
//! | [`Firmware::new`] | at reset | every gate off, boot limits, `Booted` event queued |
//! | [`Firmware::receive`] | bytes arrived | decode, dispatch, queue replies |
//! | [`Firmware::poll`] | at [`Firmware::next_deadline`] (or every ms) | pulse ends, gait slots, closed loop, telemetry, watchdog |
//! | [`Firmware::transmit`] | UART can send | drain queued frame bytes |
//!
//! ## For board integrators
//!
//! A 1 ms timer interrupt counts [`Millis`]; the main loop feeds received bytes, polls, and
//! sends. Everything is fixed-size: the firmware's own state is
//! [`Firmware::state_size`] bytes (≤ 512 for 8 channels, buffers included; less on AVR,
//! where `usize` is 2 bytes).
//!
//! ```
//! use meshworm_firmware::{Config, Firmware, Millis, NoAdc, OnOff};
//! use meshworm_protocol::ResetCause;
//! # struct Pin;
//! # impl embedded_hal::digital::ErrorType for Pin { type Error = core::convert::Infallible; }
//! # impl embedded_hal::digital::OutputPin for Pin {
//! #     fn set_low(&mut self) -> Result<(), Self::Error> { Ok(()) }
//! #     fn set_high(&mut self) -> Result<(), Self::Error> { Ok(()) }
//! # }
//! # fn millis() -> Millis { Millis(0) }
//! # fn uart_read(_: &mut [u8]) -> usize { 0 }
//! # fn uart_write(_: &[u8]) {}
//! // the board's eight MOSFET gates on digital pins (a HAL gives you these)
//! let gates = [(); 8].map(|()| OnOff(Pin));
//! let config = Config::ATMEGA88PA.with_adc_channels(0); // this sketch reads no sensors
//! let mut board = Firmware::new(gates, NoAdc, config, millis(), ResetCause::PowerOn);
//! # for _ in 0..3 {
//! // main loop
//! let mut rx = [0u8; 16];
//! let n = uart_read(&mut rx);
//! board.receive(millis(), &rx[..n]);
//! board.poll(millis());
//! let mut tx = [0u8; 16];
//! let n = board.transmit(&mut tx);
//! uart_write(&tx[..n]);
//! # }
//! ```
//!
//! [`Config::ATMEGA88PA`] is the board's compile-time configuration: its `caps` are the hard
//! limits no request can raise a limit past.
//!
//! ## For emulator authors
//!
//! * Give the firmware gates and an ADC that read and write your simulated hardware
//!   (e.g. through `Rc<RefCell<…>>`); [`Firmware::gates`] hands them back for inspection and
//!   [`Firmware::adc_mut`] lets you update readings.
//! * Step virtual time from deadline to deadline: call [`Firmware::poll`] exactly at
//!   [`Firmware::next_deadline`] and [`Firmware::receive`] whenever bytes arrive. Every
//!   switching edge lands on the call at (or after) its tick, and polling only at deadlines
//!   gives exactly the same edges and frames as polling every millisecond (a property test
//!   checks this). The heat accounts are evaluated in closed form ([`heat`]), so idle
//!   stretches cost nothing.
//! * Longer worms: `N` up to 256, and a [`Config`] built with
//!   [`Config::with_adc_channels`] / [`Config::with_max_channels_on`] for a bigger supply.
//!
//! ## Safety interlocks
//!
//! Enforced on every start, whoever asked (a `Pulse`, a gait slot or a closed loop):
//!
//! * **max on-time** — a longer `Pulse`/`ClosedLoopPulse`/gait pulse is refused
//!   (`Nack(LimitExceeded)`); a channel still on at `max_on_ms` (possible only if the host
//!   lowered the limit mid-pulse) is cut with `SafetyTrip{MaxOnTime}`.
//! * **heat account** per channel ([`heat`]): integrates the duty the gate really applies
//!   (linear in duty: PWM of a current-regulated supply puts `duty · I²R` into the coil; a
//!   board with a current-level drive sets [`heat::HeatLaw::Square`]) and leaks with the heat
//!   time constant. A `Pulse` whose full duration would take the account past
//!   `heat_budget_ms` is refused (`LimitExceeded`), never shortened; a closed loop may start
//!   if there is headroom and is cut at the tick the account reaches the budget
//!   (`SafetyTrip{HeatBudget}`, `ClosedLoopDone{reached: false}`); a gait pulse that would pass
//!   it is **clipped** to end at that tick (`SafetyTrip{HeatBudget}` at the cut), or skipped
//!   with the same trip if less than [`gait::MIN_CLIPPED_PULSE_MS`] of headroom is left, while
//!   the gait goes on; lowering the budget mid-pulse cuts at the new budget. The account never
//!   exceeds the budget, which bounds the wire's temperature rise to `(B/τ)·I²R/(hA)` for any
//!   request sequence (derivation in [`heat`] and [`Config::ATMEGA88PA_CAPS`]). The bound
//!   also holds across resets: after any reset but a power-on the coils may still be hot, so
//!   [`Firmware::new`] starts every account at the budget.
//! * **cool-down** `min_cooldown_ms` from a channel's last switch-off (`Nack(CoolingDown)`;
//!   skipped gait pulse: `SafetyTrip{Cooldown}`). A gait whose own schedule would break it is
//!   refused at `StartGait`.
//! * **simultaneous channels** `max_channels_on` (`Nack(ChannelBudget)`; skipped gait pulse:
//!   `SafetyTrip{ChannelBudget}`). A gait contracting more segments per slot is refused.
//! * **max duty** (`Nack(LimitExceeded)`; gait pulses are clamped to it).
//! * **link watchdog** — no valid frame for `watchdog_ms` during a session: every channel off,
//!   gait stopped, closed loop aborted; `WatchdogTripped` is queued when the next valid frame
//!   arrives (corrupt frames do not feed the watchdog).
//! * **emergency stop** — every channel off, latched until `Hello`: while latched, requests
//!   that would switch a channel on get `Nack(EmergencyStopped)`; reads, `ChannelOff` and
//!   `StopGait` still work.
//! * **hardware faults** — any gate or ADC error: every gate written off, gait stopped, closed
//!   loop aborted, `SafetyTrip{channel: 255, HardwareFault}`, and the request that hit it gets
//!   `Nack(HardwareFault)`. Not latched: the next request may try again.
//!
//! ## Protocol decisions
//!
//! * **Sessions.** Every request before a successful `Hello` is answered `Nack(NoSession)`,
//!   `Heartbeat` included (so a host learns that the board has reset). The exception besides
//!   `Hello` is `EmergencyStop`, honoured with or without a session (stopping is always safe).
//!   `Hello` starts a clean session: every channel off, gait and telemetry stopped, limits
//!   back to the boot limits, duplicate filter cleared, emergency stop cleared. A `Hello` with
//!   the wrong version or schema hash is refused and closes any open session (everything off).
//! * **Duplicates.** The last [`DUPLICATE_FILTER_LEN`] requests are remembered by
//!   `(seq, CRC of the raw frame bytes)` with their outcome. A retry is answered again (the same
//!   `Ack`/`Nack`; read-only replies — sensors, counters, limits — from the current state) and
//!   never executed again.
//! * **Counters.** `executed` counts requests carried out (`Ack` or data reply), `nacks` those
//!   refused; duplicates count in neither. `frames_bad` counts frames failing COBS, CRC or
//!   decoding; a frame with a good CRC but an unknown message is answered `Nack(BadFrame)`.
//! * **`SetLimits`** checks every field against its cap first (`Nack(LimitExceeded)`, nothing
//!   changed); it is refused with `Busy` if it would lower `max_channels_on` below the channels
//!   on now or `max_duty` below a running duty. The reply is the limits now in force.
//! * **Telemetry** never delays a reply: replies and events have their own queue, and a
//!   telemetry frame only starts on the wire when that queue is empty. A frame due while the
//!   previous one is still unsent is dropped, counted (`Counters::telemetry_dropped`) and
//!   reported in the next frame's `dropped`.
//! * **Events** carry the board's event counter in their `seq`; it advances for dropped
//!   frames too, so a host can see gaps.
//! * **Channel numbers** are `u8`: with `N = 256`, `HelloReply.channels` saturates at 255
//!   and `SafetyTrip.channel = 255` ([`ALL_CHANNELS`]) is ambiguous with channel 255.
#![no_std]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "std")]
extern crate std;

pub mod config;
mod firmware;
pub mod gait;
pub mod hal;
pub mod heat;
pub mod time;
pub mod tx;

pub use config::{Config, ConfigError, FIRMWARE_VERSION};
pub use firmware::{ALL_CHANNELS, DUPLICATE_FILTER_LEN, Firmware};
pub use hal::{HallAdc, NoAdc, NoAdcError, OnOff, OnOffError};
pub use time::Millis;
