//! The I²t heat account, in fixed point, evaluated in closed form so it never needs ticks.
//!
//! Each channel integrates the square of its drive level and leaks with the board's heat
//! time constant τ. In discrete time (1 ms ticks), with `d` the duty fraction:
//!
//! `H[k+1] = a · H[k] + d²`, `a = 1 − 1/τ`
//!
//! whose closed form over `k` ticks at constant `d` is
//!
//! `H[k] = S + (H[0] − S) · aᵏ`, `S = d² · τ` (the steady state).
//!
//! `H` is in full-duty-equivalent milliseconds: a cold channel driven at full duty for
//! `t ≪ τ` ms has `H ≈ t`. The firmware stores `H` only at switching edges and evaluates it
//! from the last edge in closed form, so the account — and every decision taken from it — is
//! the same however often [`poll`](crate::Firmware::poll) runs.
//!
//! Fixed point: `H` in 1/65536 ms (`u32`, Q16), `aᵏ` in Q31 by binary exponentiation.

/// One full-duty-equivalent millisecond in the account's unit.
pub const HEAT_ONE_MS: u32 = 1 << 16;

const Q31: u64 = 1 << 31;

/// `a = 1 − 1/τ` in Q31.
const fn decay_q31(tau_ms: u16) -> u64 {
    let tau = if tau_ms == 0 { 1 } else { tau_ms as u64 };
    ((tau - 1) << 31) / tau
}

/// `aᵏ` in Q31.
const fn pow_q31(mut base: u64, mut k: u32) -> u64 {
    let mut result = Q31;
    while k > 0 {
        if k & 1 == 1 {
            result = (result * base) >> 31;
        }
        base = (base * base) >> 31;
        k >>= 1;
        if base == 0 {
            // every further factor is zero
            return if k > 0 { 0 } else { result };
        }
    }
    result
}

/// Steady state `S = d² · τ` in Q16 for a duty in permille.
const fn steady_q16(duty_permille: u16, tau_ms: u16) -> u64 {
    let d = if duty_permille > 1000 {
        1000
    } else {
        duty_permille
    } as u64;
    let tau = if tau_ms == 0 { 1 } else { tau_ms as u64 };
    d * d * tau * (HEAT_ONE_MS as u64) / 1_000_000
}

/// The account `k` ms after an edge where it was `h0` (Q16), driven at `duty_permille`
/// throughout, with time constant `tau_ms`.
///
/// ```
/// use meshworm_firmware::heat::{heat_after, HEAT_ONE_MS};
/// // full duty for 100 ms from cold, τ = 1000 ms: ≈ 95.2 ms-equivalent (1000·(1 − 0.999¹⁰⁰))
/// let h = heat_after(0, 1000, 100, 1000);
/// assert!((h as f64 / HEAT_ONE_MS as f64 - 95.2).abs() < 0.1);
/// // and it leaks back to nothing when off
/// assert_eq!(heat_after(h, 0, 100_000, 1000), 0);
/// ```
#[must_use]
pub const fn heat_after(h0: u32, duty_permille: u16, k: u32, tau_ms: u16) -> u32 {
    let s = steady_q16(duty_permille, tau_ms);
    let ak = pow_q31(decay_q31(tau_ms), k);
    let h0 = h0 as u64;
    let h = if h0 >= s {
        s + (((h0 - s) * ak) >> 31)
    } else {
        s - (((s - h0) * ak) >> 31)
    };
    if h > u32::MAX as u64 {
        u32::MAX
    } else {
        h as u32
    }
}

/// The largest `k ≤ k_max` such that the account stays at or below `budget` (Q16) for the
/// first `k` ms of driving at `duty_permille` from `h0`; `None` if even `k = 0` is over.
/// Assumes the account rises monotonically while on (true up to rounding).
#[must_use]
pub const fn ms_until_budget(
    h0: u32,
    duty_permille: u16,
    budget: u32,
    k_max: u32,
    tau_ms: u16,
) -> Option<u32> {
    if h0 > budget {
        return None;
    }
    if heat_after(h0, duty_permille, k_max, tau_ms) <= budget {
        return Some(k_max);
    }
    // invariant: H(lo) ≤ budget < H(hi)
    let (mut lo, mut hi) = (0u32, k_max);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if heat_after(h0, duty_permille, mid, tau_ms) <= budget {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
}
