//! Board time: [`Millis`], a wrapping millisecond counter given to the firmware by its caller.
//!
//! The firmware never owns a clock. A board integrator passes the value of a 1 ms timer
//! interrupt counter; an emulator passes its virtual time. The counter wraps after
//! 2³² ms ≈ 49.7 days, so all comparisons use wrapping arithmetic: two instants are ordered
//! correctly as long as they are less than 2³¹ ms (≈ 24.8 days) apart. Call
//! [`Firmware::poll`](crate::Firmware::poll) at least once every 24 days (any real caller does).

/// Board time in milliseconds since boot (wrapping `u32`; compare with wrapping arithmetic).
///
/// ```
/// use meshworm_firmware::Millis;
/// let near_wrap = Millis(u32::MAX - 1);
/// let later = near_wrap.wrapping_add(5);
/// assert_eq!(later, Millis(3));
/// assert_eq!(later.since(near_wrap), 5);
/// assert!(later.is_at_or_after(near_wrap));
/// assert!(!near_wrap.is_at_or_after(later));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Millis(pub u32);

impl Millis {
    /// Time zero (boot).
    pub const ZERO: Millis = Millis(0);

    /// This instant plus `ms` milliseconds (wrapping).
    #[must_use]
    pub const fn wrapping_add(self, ms: u32) -> Millis {
        Millis(self.0.wrapping_add(ms))
    }

    /// Milliseconds from `earlier` to `self` (wrapping; meaningful when `earlier` is not after
    /// `self`).
    #[must_use]
    pub const fn since(self, earlier: Millis) -> u32 {
        self.0.wrapping_sub(earlier.0)
    }

    /// Whether `self` is at or after `t` (the two less than 2³¹ ms apart).
    #[must_use]
    pub const fn is_at_or_after(self, t: Millis) -> bool {
        (self.0.wrapping_sub(t.0) as i32) >= 0
    }

    /// Signed distance from `reference` to `self` in milliseconds (negative if `self` is
    /// earlier).
    #[must_use]
    pub const fn offset_from(self, reference: Millis) -> i32 {
        self.0.wrapping_sub(reference.0) as i32
    }
}

impl core::fmt::Display for Millis {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} ms", self.0)
    }
}
