//! Virtual time: integer nanoseconds since the emulated board was powered, never the wall clock.
//!
//! The firmware's tick is one millisecond ([`NS_PER_TICK`]): its clock counts whole ms, and the
//! board polls it at whole ticks. A host frame is handled at its arrival instant, inside a
//! tick, with the firmware clock at that tick's count (see [`crate::board`]). The physics sees
//! seconds as `f64` converted from the integer count, so the same virtual instant always maps
//! to the same `f64`.
//!
//! ```
//! use meshworm_sim::clock::{VirtualTime, NS_PER_TICK};
//! let t = VirtualTime::from_ns(2_500_000);
//! assert_eq!(t.tick_floor(), 2);
//! assert_eq!(t.tick_ceil(), 3);
//! assert_eq!(VirtualTime::from_tick(3).ns(), 3 * NS_PER_TICK);
//! assert_eq!(t.as_duration(), std::time::Duration::from_micros(2500));
//! assert_eq!(t.seconds(), 0.0025);
//! ```

use std::time::Duration;

/// Nanoseconds per firmware tick (1 ms).
pub const NS_PER_TICK: u64 = 1_000_000;

/// An instant of virtual time, in nanoseconds since power-on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct VirtualTime(u64);

impl VirtualTime {
    /// Power-on.
    pub const ZERO: VirtualTime = VirtualTime(0);

    /// From nanoseconds since power-on.
    pub const fn from_ns(ns: u64) -> Self {
        Self(ns)
    }

    /// The instant of firmware tick `tick` (milliseconds since power-on).
    pub const fn from_tick(tick: u64) -> Self {
        Self(tick.saturating_mul(NS_PER_TICK))
    }

    /// From a duration since power-on (saturating at `u64::MAX` ns, about 584 years).
    pub fn from_duration(d: Duration) -> Self {
        Self(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
    }

    /// Nanoseconds since power-on.
    pub const fn ns(self) -> u64 {
        self.0
    }

    /// Seconds since power-on, as the physics sees them.
    pub fn seconds(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// As a [`Duration`] since power-on.
    pub const fn as_duration(self) -> Duration {
        Duration::from_nanos(self.0)
    }

    /// The last whole tick at or before this instant.
    pub const fn tick_floor(self) -> u64 {
        self.0 / NS_PER_TICK
    }

    /// The first whole tick at or after this instant.
    pub const fn tick_ceil(self) -> u64 {
        self.0.div_ceil(NS_PER_TICK)
    }

    /// Whether this instant is a whole tick.
    pub const fn is_tick(self) -> bool {
        self.0.is_multiple_of(NS_PER_TICK)
    }

    /// This instant plus `d` (saturating).
    pub fn saturating_add(self, d: Duration) -> Self {
        Self(
            self.0
                .saturating_add(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)),
        )
    }
}

/// The firmware's wrapping 32-bit millisecond clock at tick `tick`.
///
/// ```
/// assert_eq!(meshworm_sim::clock::firmware_millis(u64::from(u32::MAX) + 3), 2);
/// ```
pub const fn firmware_millis(tick: u64) -> u32 {
    (tick & 0xFFFF_FFFF) as u32
}

/// The absolute tick (≥ `after_tick`) denoted by the firmware's wrapping deadline `deadline_ms`
/// seen at tick `now_tick`: deadlines in the past (or up to half the wrap range behind) are due at
/// `now_tick` itself.
///
/// ```
/// use meshworm_sim::clock::deadline_tick;
/// assert_eq!(deadline_tick(100, 150), 150);
/// assert_eq!(deadline_tick(100, 90), 100); // overdue: due now
/// assert_eq!(deadline_tick(u64::from(u32::MAX), 4), u64::from(u32::MAX) + 5); // across the wrap
/// ```
pub const fn deadline_tick(now_tick: u64, deadline_ms: u32) -> u64 {
    let delta = deadline_ms.wrapping_sub(firmware_millis(now_tick)) as i32;
    if delta <= 0 {
        now_tick
    } else {
        now_tick + delta as u64
    }
}
