//! The heat account, in fixed point, evaluated in closed form so it never needs ticks.
//!
//! Each channel integrates the heating rate of its drive and leaks with the board's heat
//! time constant τ. In discrete time (1 ms ticks), with `r` the heating rate as a fraction of
//! full drive:
//!
//! `H[k+1] = a · H[k] + r`, `a = 1 − 1/τ`
//!
//! whose closed form over `k` ticks at constant `r` is
//!
//! `H[k] = S + (H[0] − S) · aᵏ`, `S = r · τ` (the steady state).
//!
//! `H` is in full-duty-equivalent milliseconds: a cold channel driven at full duty for
//! `t ≪ τ` ms has `H ≈ t`. The firmware stores `H` only at switching edges and evaluates it
//! from the last edge in closed form, so the account — and every decision taken from it — is
//! the same however often [`poll`](crate::Firmware::poll) runs.
//!
//! ## Why the rate is linear in duty
//!
//! The board switches each MOSFET gate with PWM on a **current-regulated** supply (400 mA on
//! the paper's board): during the on-fraction `d` of every PWM period the coil carries the
//! full current `I`, otherwise none, so its mean power is `d · I²R`, not `d² · I²R`. The
//! account therefore integrates `r = d` ([`HeatLaw::Linear`], the default), with `d` the
//! level the gate really applies (rounded up to its resolution, so any non-zero level on an
//! [`OnOff`](crate::OnOff) gate counts as full duty). A board with a *linear* current-level
//! drive (a DAC-set current `d · I`) would heat with `d² · I²R`: [`HeatLaw::Square`]. Taking
//! `d²` on a PWM board under-counts a partial-duty pulse by `1/d` (2.2 times at 450 ‰).
//!
//! ## Why it bounds the wire temperature
//!
//! A lumped NiTi wire with cooling time constant `τ_w` obeys `τ_w · dΔT/dt = −ΔT + r · ΔT_full`
//! (`ΔT_full = I²R/(hA)`, the steady rise at full drive). `y = τ_w · ΔT/ΔT_full` then obeys the
//! account's own equation with `τ_w` in place of `τ`, so for `τ ≥ τ_w` the account never falls
//! below `y`, whatever the drive sequence. The firmware keeps `H ≤ B` (the heat budget), hence
//! **`ΔT ≤ (B/τ_w) · ΔT_full` for any request sequence**, and the long-run average rate is at
//! most `B/τ`. A single pulse from cold at full duty is cut at `H = τ(1 − aᵏ) = B`.
//! `ΔT` is the rise over the wire's surroundings with `ΔT_full` at the hot resistance: a mesh
//! warmed by neighbouring segments, or a resistance rising with temperature, eats into the
//! margin of a budget chosen from the cold figures.
//!
//! Fixed point: `H` in 1/65536 ms (`u32`, Q16), `aᵏ` in Q31 by binary exponentiation.

/// How a channel's drive level turns into heat (see the [module docs](self)).
///
/// ```
/// use meshworm_firmware::heat::HeatLaw;
/// assert_eq!(HeatLaw::Linear.rate_permille(450), 450);
/// assert_eq!(HeatLaw::Square.rate_permille(500), 250);
/// assert_eq!(HeatLaw::default(), HeatLaw::Linear);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeatLaw {
    /// Heat ∝ duty: PWM switching of a current-regulated supply (the Meshworm board).
    #[default]
    Linear,
    /// Heat ∝ duty²: a drive that sets a current proportional to the level.
    Square,
}

impl HeatLaw {
    /// The heating rate, in permille of full drive, of a drive level in permille (levels
    /// above 1000 ‰ count as 1000 ‰; the square law rounds up, so it never under-counts).
    #[must_use]
    pub const fn rate_permille(self, duty_permille: u16) -> u16 {
        let d = if duty_permille > 1000 {
            1000
        } else {
            duty_permille
        };
        match self {
            HeatLaw::Linear => d,
            HeatLaw::Square => ((d as u32 * d as u32).div_ceil(1000)) as u16,
        }
    }
}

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

/// Steady state `S = r · τ` in Q16 for a heating rate in permille.
const fn steady_q16(rate_permille: u16, tau_ms: u16) -> u64 {
    let r = if rate_permille > 1000 {
        1000
    } else {
        rate_permille
    } as u64;
    let tau = if tau_ms == 0 { 1 } else { tau_ms as u64 };
    r * tau * (HEAT_ONE_MS as u64) / 1000
}

/// The account `k` ms after an edge where it was `h0` (Q16), heated at `rate_permille`
/// throughout (see [`HeatLaw::rate_permille`]; 0 = off), with time constant `tau_ms`.
///
/// ```
/// use meshworm_firmware::heat::{heat_after, HEAT_ONE_MS};
/// // full duty for 100 ms from cold, τ = 1000 ms: ≈ 95.2 ms-equivalent (1000·(1 − 0.999¹⁰⁰))
/// let h = heat_after(0, 1000, 100, 1000);
/// assert!((h as f64 / HEAT_ONE_MS as f64 - 95.2).abs() < 0.1);
/// // half the rate, half the heat (a 500 ‰ PWM drive on a current-regulated supply)
/// let half = heat_after(0, 500, 100, 1000);
/// assert!((half as f64 / HEAT_ONE_MS as f64 - 47.6).abs() < 0.1);
/// // and it leaks back to nothing when off
/// assert_eq!(heat_after(h, 0, 100_000, 1000), 0);
/// ```
#[must_use]
pub const fn heat_after(h0: u32, rate_permille: u16, k: u32, tau_ms: u16) -> u32 {
    let s = steady_q16(rate_permille, tau_ms);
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
/// first `k` ms of heating at `rate_permille` from `h0`; `None` if even `k = 0` is over.
/// Assumes the account rises monotonically while on (true up to rounding).
///
/// ```
/// use meshworm_firmware::heat::{ms_until_budget, HEAT_ONE_MS};
/// // from cold at full duty, τ = 1000 ms, budget 200 ms: 1000·(1 − 0.999ᵏ) ≤ 200 ⇔ k ≤ 223
/// assert_eq!(ms_until_budget(0, 1000, 200 * HEAT_ONE_MS, 2000, 1000), Some(223));
/// // a 200 ‰ drive never gets there (its steady state is exactly 200 ms)
/// assert_eq!(ms_until_budget(0, 200, 200 * HEAT_ONE_MS, 2000, 1000), Some(2000));
/// ```
#[must_use]
pub const fn ms_until_budget(
    h0: u32,
    rate_permille: u16,
    budget: u32,
    k_max: u32,
    tau_ms: u16,
) -> Option<u32> {
    if h0 > budget {
        return None;
    }
    if heat_after(h0, rate_permille, k_max, tau_ms) <= budget {
        return Some(k_max);
    }
    // invariant: H(lo) ≤ budget < H(hi)
    let (mut lo, mut hi) = (0u32, k_max);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if heat_after(h0, rate_permille, mid, tau_ms) <= budget {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
}
