//! The messages of the Meshworm protocol, declared once for both ends.
//!
//! * [`Request`] travels host → board. Every request frame carries a sequence number
//!   ([`Seq`]); the board answers every request with exactly one reply that echoes it.
//! * [`Uplink`] travels board → host. Its *reply* variants ([`Uplink::is_reply`]) echo the
//!   request's sequence number; its *event* variants carry the board's own event counter in the
//!   sequence field instead, so a host can count lost events.
//!
//! Rules that keep the wire small and portable:
//! * no `usize`/`isize` anywhere (3 bytes on AVR, 10 on a 64-bit host);
//! * times are milliseconds in `u16` (durations, ≤ 65.5 s) or `u32` (board timestamps);
//! * channels and ADC inputs are numbered from 0 in a `u8`;
//! * bounded collections are `heapless` vectors behind newtypes with a stated capacity.
//!
//! Enum variants are encoded by their index (postcard varint): **append new variants at the
//! end, never reorder**. Any change to a type changes [`crate::SCHEMA_HASH`].

use core::fmt;

use postcard::experimental::max_size::MaxSize;
use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

mod request;
mod uplink;

pub use request::*;
pub use uplink::*;

/// A frame's sequence number. Wraps around at `u16::MAX`.
pub type Seq = u16;

/// Requests every board remembers in its duplicate filter: a frame whose `(seq, CRC)` is among
/// the last `DUPLICATE_WINDOW` distinct requests the board executed in this session is answered
/// again and never executed twice (docs/wire-format.md §8.2).
///
/// A host that keeps at most `F` requests in flight, sends a new one only when its oldest is
/// settled, and resends each at most `R` times over an order-preserving link can never make the
/// board execute a request twice if `F · (R + 1) ≤ DUPLICATE_WINDOW`. The Meshworm driver keeps
/// one request in flight, so it allows up to `DUPLICATE_WINDOW − 1` resends.
///
/// ```
/// use meshworm_protocol::DUPLICATE_WINDOW;
/// let (in_flight, retries) = (1, 3); // the driver's defaults
/// assert!(in_flight * (retries + 1) <= DUPLICATE_WINDOW);
/// ```
pub const DUPLICATE_WINDOW: usize = 8;

/// Most MOSFET channels a board may have: channels are numbered `0..=254` in a `u8`, and 255
/// is reserved ([`ALL_CHANNELS`]), so `HelloReply.channels` (a `u8`) always holds the exact
/// count and no channel is mistaken for "all". The firmware refuses to be built with more
/// (a compile-time check), the emulator refuses scenes with more.
pub const MAX_CHANNELS: usize = 255;

/// The channel number meaning "every channel" where a message names a channel
/// (`SafetyTrip.channel`); never a channel of its own ([`MAX_CHANNELS`]).
pub const ALL_CHANNELS: u8 = u8::MAX;

/// Most ADC readings one frame carries ([`AdcCounts`]).
pub const MAX_SENSORS_PER_FRAME: usize = 8;

/// Most channel states one telemetry frame carries (one bit each in a `u32`).
pub const MAX_CHANNELS_PER_TELEMETRY: usize = 32;

/// A drive level: PWM duty cycle in permille, `0..=1000` (1000 = gate fully on).
///
/// A board whose MOSFET gates are plain digital outputs treats any non-zero duty as fully on.
///
/// ```
/// use meshworm_protocol::Duty;
/// assert_eq!(Duty::FULL.permille(), 1000);
/// assert_eq!(Duty::from_permille(1500), None);
/// assert_eq!(Duty::from_fraction(0.25), Some(Duty::from_permille(250).unwrap()));
/// ```
#[derive(
    Serialize,
    Deserialize,
    MaxSize,
    Schema,
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
)]
pub struct Duty(u16);

impl Duty {
    /// Gate off.
    pub const OFF: Duty = Duty(0);
    /// Gate fully on (100 %).
    pub const FULL: Duty = Duty(1000);

    /// A duty from permille; `None` above 1000.
    pub const fn from_permille(permille: u16) -> Option<Duty> {
        if permille <= 1000 {
            Some(Duty(permille))
        } else {
            None
        }
    }

    /// A duty holding any raw permille value, as it may arrive from the wire (a peer can send
    /// any `u16`). For testing a receiver's range checks; senders use [`Duty::from_permille`].
    ///
    /// ```
    /// use meshworm_protocol::Duty;
    /// assert!(!Duty::from_raw_permille(1500).is_valid());
    /// ```
    pub const fn from_raw_permille(permille: u16) -> Duty {
        Duty(permille)
    }

    /// A duty from a fraction in `[0, 1]`, rounded to the nearest permille; `None` outside.
    pub fn from_fraction(fraction: f32) -> Option<Duty> {
        if (0.0..=1.0).contains(&fraction) {
            // fraction ∈ [0, 1] so the rounded product is in 0..=1000.
            Duty::from_permille((fraction * 1000.0 + 0.5) as u16)
        } else {
            None
        }
    }

    /// The duty in permille, `0..=1000`. A value decoded from the wire may exceed 1000; use
    /// [`Duty::is_valid`] before acting on it.
    pub const fn permille(self) -> u16 {
        self.0
    }

    /// The duty as a fraction in `[0, 1]` (values above 1000 ‰ saturate at 1).
    pub fn fraction(self) -> f32 {
        f32::from(self.0.min(1000)) / 1000.0
    }

    /// Whether the value is within `0..=1000` (a decoded value may not be).
    pub const fn is_valid(self) -> bool {
        self.0 <= 1000
    }
}

impl fmt::Display for Duty {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}%", self.0 / 10, self.0 % 10)
    }
}

/// Up to [`MAX_SENSORS_PER_FRAME`] raw 10-bit ADC readings (0‥1023), in channel order.
///
/// ```
/// use meshworm_protocol::AdcCounts;
/// let counts = AdcCounts::from_slice(&[512, 600]).unwrap();
/// assert_eq!(counts.as_slice(), &[512, 600]);
/// assert!(AdcCounts::from_slice(&[0; 9]).is_none());
/// ```
#[derive(Serialize, Deserialize, Schema, Debug, Clone, Default, PartialEq, Eq, Hash)]
#[serde(transparent)]
pub struct AdcCounts(pub heapless::Vec<u16, MAX_SENSORS_PER_FRAME>);

impl AdcCounts {
    /// Copies `counts`; `None` if there are more than [`MAX_SENSORS_PER_FRAME`].
    pub fn from_slice(counts: &[u16]) -> Option<AdcCounts> {
        heapless::Vec::from_slice(counts).ok().map(AdcCounts)
    }

    /// The readings.
    pub fn as_slice(&self) -> &[u16] {
        &self.0
    }
}

impl MaxSize for AdcCounts {
    // a varint length (one byte for ≤ 127) followed by up to 8 varint u16s.
    const POSTCARD_MAX_SIZE: usize = 1 + MAX_SENSORS_PER_FRAME * u16::POSTCARD_MAX_SIZE;
}
