//! # meshworm-firmware
//!
//! The Meshworm board's firmware core, written once: the real ATmega88PA board runs it over
//! its HAL, and the emulator (`meshworm-sim`) runs the very same code over emulated pins.
//! `#![no_std]`, no allocation, and no panic reachable from any input: whatever bytes arrive,
//! the worst outcome is a typed `Nack`. A corrupt frame changes nothing (a running pulse runs to
//! its end); only when no request frame arrives for `watchdog_ms` does the link watchdog switch
//! every MOSFET channel off.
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
//! [`Firmware::state_size`] bytes (≤ 704 for 8 channels on a 64-bit host, buffers included,
//! of the ATmega88PA's 1 KiB SRAM; less on AVR, where `usize` is 2 bytes).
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
//!   (`Refused{LimitExceeded, MaxOnTime}`); a channel still on at `max_on_ms` (possible only if the host
//!   lowered the limit mid-pulse) is cut with `SafetyTrip{MaxOnTime}`.
//! * **thermal protection** per channel ([`thermal`]): the board is provisioned for its
//!   hardware ([`Config::provisioning`]: drive current, coil resistance, the wire's heat
//!   capacity and lowest conductance to the air, latent heat, wire limit, mesh model and
//!   limit, rated ambient — reported by `GetProvisioning`, never changed by a request) and
//!   keeps a bound on the wire's and the mesh's temperature, in closed form between edges. A
//!   `Pulse` that would take a bound past its limit is refused (`Refused{Overheat}`, naming
//!   the limit and the longest pulse that fits now), never shortened; a closed loop is cut at
//!   the last admissible tick (`SafetyTrip{WireTemperature | MeshTemperature}`,
//!   `ClosedLoopDone{reached: false}`); a gait pulse is **clipped** there, or skipped with the
//!   same trip if less than [`gait::MIN_CLIPPED_PULSE_MS`] fit, while the gait goes on. The
//!   bound holds for any request sequence and across resets: after any reset but a power-on
//!   the coils may still be hot, so [`Firmware::new`] starts every channel at its limits
//!   (derivation in [`thermal`] and `docs/safety.md`).
//! * **heat budget** (optional, [`heat`]): an I²t account a host may lower with `SetLimits`
//!   (`heat_budget_ms`; its cap and boot value of 65535 ms never bind) to drive more gently;
//!   refusals and cuts as above with `HeatBudget`.
//! * **cool-down** `min_cooldown_ms` from a channel's last switch-off (`Refused{CoolingDown}`, with the ms left;
//!   skipped gait pulse: `SafetyTrip{Cooldown}`). A gait whose own schedule would break it is
//!   refused at `StartGait`.
//! * **simultaneous channels** `max_channels_on` (`Refused{ChannelBudget}`; skipped gait pulse:
//!   `SafetyTrip{ChannelBudget}`). A gait contracting more segments per slot is refused.
//! * **max duty** (`Refused{LimitExceeded, MaxDuty}`; gait pulses are clamped to it).
//! * **link watchdog** — no request frame for `watchdog_ms` during a session: every channel off,
//!   gait stopped, closed loop aborted, no `SafetyTrip` (the session, limits and telemetry
//!   stay); `WatchdogTripped` is queued after the reply to the next request frame (corrupt
//!   frames, and frames answered `Nack(BadFrame)`, do not feed the watchdog).
//! * **emergency stop** — every channel off, latched until `Hello`: while latched, the three
//!   requests that switch a channel on (`Pulse`, `StartGait`, `ClosedLoopPulse`) get
//!   `Nack(EmergencyStopped)`; everything else still works.
//! * **hardware faults** — any gate or ADC error: every gate written off, gait stopped, closed
//!   loop aborted, `SafetyTrip{channel: 255, HardwareFault}`, and the request that hit it gets
//!   `Nack(HardwareFault)`. Not latched: the next request may try again.
//!
//! ## Protocol decisions
//!
//! * **Sessions.** Every request before a successful `Hello` is answered `Nack(NoSession)`,
//!   `Heartbeat` included (so a host learns that the board has reset). The exceptions besides
//!   `Hello` are `EmergencyStop`, honoured with or without a session (stopping is always
//!   safe), and the reads `GetProvisioning` and `GetBootInfo`, which change nothing.
//! * **Refusals.** A refusal that comes from a limit is `Refused{code, limit, limit_value,
//!   allowed}` (which limit, its value, what the request could have had now); any other is
//!   `Nack(code)`. Either way nothing was done.
//!   `Hello` starts a clean session: every channel off, gait and telemetry stopped, limits
//!   back to the boot limits, duplicate filter cleared, emergency stop cleared. A `Hello` with
//!   the wrong version or schema hash is refused and closes any open session (everything off).
//! * **Duplicates** ([`duplicates`]). The last [`DUPLICATE_FILTER_LEN`] (8) distinct requests
//!   of the session are remembered by `(seq, CRC of the raw frame bytes)` with their outcome. A
//!   retry is answered again and never executed again: the same `Ack`/`Nack`/`Refused`; a data
//!   reply (sensors, counters, limits, provisioning, boot info, board info) is built fresh from
//!   the current state. A host with `F` requests in flight and `R` resends each stays safe
//!   while `F · (R + 1) ≤ 8`.
//! * **Counters.** `executed` counts requests carried out (`Ack` or data reply), `nacks` those
//!   refused; duplicates count in neither. `frames_bad` counts frames failing COBS, CRC or
//!   decoding; a frame with a good CRC but an unknown message is answered `Nack(BadFrame)`.
//! * **`SetLimits`** checks every field against its cap first (`Refused{LimitExceeded}` naming
//!   the first field above its cap, nothing changed); then a limit that admits nothing
//!   (`max_on_ms`, `heat_budget_ms`, `max_channels_on`, `watchdog_ms` or `max_duty` of 0) is
//!   `Nack(InvalidArgument)`; then it is refused with `Busy` if it would break what runs now:
//!   `max_channels_on` below the channels on, `max_duty` below a running duty, or limits the
//!   running gait would no longer pass `StartGait` under (its duty, pulse width, segments per
//!   slot, or its schedule against a longer cool-down). `min_cooldown_ms` may be anything from
//!   0 to its cap (the NiTi's recovery, not the wire's protection). The reply is the limits now
//!   in force.
//! * **Telemetry** never delays a reply: replies and events have their own queue, and a
//!   telemetry frame only starts on the wire when that queue is empty. A frame due while the
//!   previous one is still unsent is dropped, counted (`Counters::telemetry_dropped`) and
//!   reported in the next frame's `dropped`.
//! * **Events** carry the board's event counter in their `seq`; it advances for dropped
//!   frames too, so a host can see gaps.
//! * **Channel numbers** are `u8` and 255 is reserved for "every channel"
//!   (`SafetyTrip.channel = 255`, [`ALL_CHANNELS`]): a build has at most 255 channels
//!   (`N ≤ 255`, checked at compile time), so `HelloReply.channels` is always exact.
#![no_std]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "std")]
extern crate std;

pub mod config;
pub mod duplicates;
mod firmware;
pub mod gait;
pub mod hal;
/// The heat account: the protocol's `heat` module, the law shared by the board, which keeps
/// it, and hosts, which plan within the budget.
pub use meshworm_protocol::heat;
pub mod thermal;
pub mod time;
pub mod tx;

pub use config::{Config, ConfigError, FIRMWARE_VERSION};
pub use duplicates::DUPLICATE_FILTER_LEN;
pub use firmware::{ALL_CHANNELS, Firmware};
pub use hal::{HallAdc, NoAdc, NoAdcError, OnOff, OnOffError};
pub use time::Millis;
