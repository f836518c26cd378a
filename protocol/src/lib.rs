//! # meshworm-protocol
//!
//! The wire protocol spoken between a Meshworm host (the `meshworm-driver` crate, the bench,
//! third-party clients) and a Meshworm board (the real ATmega88PA board or the emulator in
//! `meshworm-sim`, both running `meshworm-firmware`).
//!
//! `#![no_std]`, no allocation: every message has a maximum encoded size known at compile time
//! ([`MaxSize`]), and every buffer is sized from it.
//!
//! ## Layers
//!
//! * [`message`] — the messages: [`Request`] (host → board) and [`Uplink`] (board → host: replies
//!   and events), encoded with [postcard](https://docs.rs/postcard).
//! * [`frame`] — one message per frame: `COBS( seq ‖ message ‖ CRC-16 ) 0x00`, with a streaming
//!   [`Decoder`] that resynchronises at the next `0x00` after any garbage.
//! * [`version`] — [`PROTOCOL_VERSION`] and [`SCHEMA_HASH`], checked at connect.
//!
//! The byte-level specification, with worked examples, is in `docs/wire-format.md`.
//!
//! ## Example
//!
//! ```
//! use meshworm_protocol::{encode_frame, Decoder, Duty, Envelope, Pulse, Request, REQUEST_FRAME_MAX};
//!
//! let request = Request::Pulse(Pulse { channel: 2, duration_ms: 200, duty: Duty::FULL });
//! let mut wire = [0u8; REQUEST_FRAME_MAX];
//! let n = encode_frame(7, &request, &mut wire).unwrap();
//!
//! let mut decoder: Decoder<REQUEST_FRAME_MAX> = Decoder::new();
//! let mut got = None;
//! for &byte in &wire[..n] {
//!     if let Some(frame) = decoder.push::<Request>(byte) {
//!         got = Some(frame.unwrap());
//!     }
//! }
//! assert_eq!(got, Some(Envelope { seq: 7, body: request }));
//! ```
#![no_std]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "std")]
extern crate std;

pub mod frame;
pub mod gait;
pub mod heat;
pub mod message;
pub mod samples;
pub mod version;

pub use frame::{
    CRC16, Decoder, EncodeError, Envelope, FrameError, REQUEST_FRAME_MAX, RunningCrc,
    UPLINK_FRAME_MAX, encode_frame,
};
pub use message::*;
pub use postcard::experimental::max_size::MaxSize;
pub use version::{PROTOCOL_VERSION, SCHEMA_HASH, schema_hash_of};
