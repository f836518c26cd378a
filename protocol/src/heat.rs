//! The board's heat account against [`Limits::heat_budget_ms`](crate::Limits::heat_budget_ms),
//! in fixed point, evaluated in closed form so it never needs ticks. It lives here, shared by
//! both ends, because it is what that limit means: the firmware keeps the account with these
//! functions (re-exported as `meshworm_firmware::heat`), and a host plans pulses within the
//! budget with [`ms_within_budget`] instead of a copy of the law.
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
//! the same however often the firmware is polled.
//!
//! ## Why the rate is linear in duty
//!
//! The board switches each MOSFET gate with PWM on a **current-regulated** supply (400 mA on
//! the paper's board): during the on-fraction `d` of every PWM period the coil carries the
//! full current `I`, otherwise none, so its mean power is `d · I²R`, not `d² · I²R`. The
//! account therefore integrates `r = d` ([`HeatLaw::Linear`], the default), with `d` the
//! level the gate really applies (rounded up to its resolution, so any non-zero level on an
//! on/off gate counts as full duty). A board with a *linear* current-level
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
/// use meshworm_protocol::heat::HeatLaw;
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
/// use meshworm_protocol::heat::{heat_after, HEAT_ONE_MS};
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
/// use meshworm_protocol::heat::{ms_until_budget, HEAT_ONE_MS};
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

/// The longest pulse (ms, up to `k_max`) at `rate_permille` that keeps the account of a cold
/// channel within `budget_ms` (full-duty-equivalent ms) **whatever the board's time
/// constant**: the account gains at most the rate per ms, so `⌊budget / rate⌋` ms fit (and,
/// for a time constant much longer than the pulse, no more do), less the few Q16 units the
/// board's fixed point may over-count (in its own favour; under a millisecond for pulses up
/// to ≈ 30 s at full rate). This is what a host can know from what the board reports
/// ([`Limits`](crate::Limits)); the board admits at least this much, more when its account
/// leaks during the pulse. `k_max` for a rate of 0.
///
/// ```
/// use meshworm_protocol::heat::{ms_until_budget, ms_within_budget, HEAT_ONE_MS};
/// // a 200 ms budget at full drive: 199 ms, never refused by the account...
/// assert_eq!(ms_within_budget(1000, 200, 2000), 199);
/// // ...which the board's own account (here τ = 1000 ms) admits, with room to spare
/// assert!(ms_until_budget(0, 1000, 200 * HEAT_ONE_MS, 2000, 1000) >= Some(199));
/// // half the rate, twice as long; the boot budget (65535 ms) never binds a 2 s pulse
/// assert_eq!(ms_within_budget(500, 200, 2000), 399);
/// assert_eq!(ms_within_budget(1000, u16::MAX, 2000), 2000);
/// ```
#[must_use]
pub const fn ms_within_budget(rate_permille: u16, budget_ms: u16, k_max: u32) -> u32 {
    let r = if rate_permille > 1000 {
        1000
    } else {
        rate_permille
    } as u64;
    if r == 0 {
        return k_max;
    }
    let budget = budget_ms as u64 * HEAT_ONE_MS as u64;
    // the steady state for the longest time constant, and the fixed point's worst over-count
    // of `k` ms from it: `aᵏ` (Q31) is low by at most (k + 64) ulp, each product rounds once
    let steady_max = steady_q16(r as u16, u16::MAX);
    let k_exact = budget * 1000 / (r * HEAT_ONE_MS as u64);
    let over = (steady_max * (k_exact + 64)).div_ceil(Q31) + 2;
    let budget = budget.saturating_sub(over);
    let k = budget * 1000 / (r * HEAT_ONE_MS as u64);
    if k < k_max as u64 { k as u32 } else { k_max }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The host's bound never promises more than the board's account admits, for any time
    /// constant, rate and budget.
    #[test]
    fn the_bound_within_the_budget_is_admitted_for_every_time_constant() {
        for tau in [1u16, 2, 3, 7, 13, 100, 999, 1000, 4000, 30_000, 65535] {
            for rate in [1u16, 3, 250, 320, 450, 999, 1000] {
                for budget in [1u16, 2, 17, 200, 1000, 20_000, u16::MAX] {
                    let k_max = 70_000;
                    let bound = ms_within_budget(rate, budget, k_max);
                    let board =
                        ms_until_budget(0, rate, u32::from(budget) * HEAT_ONE_MS, k_max, tau);
                    assert!(
                        board.is_some_and(|k| k >= bound),
                        "τ {tau}, rate {rate}, budget {budget}: host {bound}, board {board:?}"
                    );
                }
            }
        }
    }
}
