//! How much a fit's parameters owe to the request times it had to estimate.
//!
//! Over a serial link the bench knows when it sent a request and when the reply came back,
//! not the instant the board took it ([`super::clock_map::arrival_sigma_s`]). A pulse's
//! on-time starts at that instant and ends on a whole firmware tick, so a sub-millisecond
//! error in it moves the response. For every request that changes what the board does
//! ([`super::clock_map::ACTING`]) the model is run with the request moved by ±σ, which gives
//! `j = ∂r/∂t`; the parameters' covariance then gets the sandwich term
//! `A⁻¹ (Σ σ² JᵀjjᵀJ) A⁻¹` (A = JᵀJ) on top of the noise term `s²A⁻¹`. On the emulator's
//! virtual clock every σ is 0 and nothing is added.

use meshworm_sim::scene::Scene;
use nalgebra_lm::{DMatrix, DVector};
use rayon::prelude::*;

use super::clock_map::{ACTING, ClockMap, arrival_sigma_s};
use super::replay::{ReplayOptions, replay_chain};
use crate::record::reader::Session;

/// The timing term of the covariance, with what went into it.
#[derive(Debug, Clone)]
pub struct TimingTerm {
    /// `Σ σ² (Jᵀj)(Jᵀj)ᵀ` (n × n, in the fit's parameters).
    pub meat: DMatrix<f64>,
    /// Requests whose time was uncertain.
    pub requests: usize,
    /// Median σ of those requests' arrival (s).
    pub median_sigma_s: f64,
}

/// The timing term at the fit's optimum: `scene` is the fitted scene, `chains` the data in the
/// fit's order, `residuals` turns one chain's replay into its part of the residual vector,
/// `jac` the Jacobian at the optimum (rows in the same order).
///
/// # Errors
/// A model run's message.
pub fn term(
    chains: &[Vec<&Session>],
    scene: &Scene,
    options: &ReplayOptions,
    residuals: &(dyn Fn(&[super::replay::SessionReplay]) -> Vec<f64> + Sync),
    jac: &DMatrix<f64>,
) -> Result<TimingTerm, String> {
    // each chain's part of the residual vector: its first row
    let mut offsets = Vec::with_capacity(chains.len());
    let mut items = Vec::new();
    let mut row = 0;
    for (ci, chain) in chains.iter().enumerate() {
        let base = replay_chain(chain, scene, options).map_err(|e| e.to_string())?;
        offsets.push(row);
        row += residuals(&base).len();
        for (pi, session) in chain.iter().enumerate() {
            let sigma = arrival_sigma_s(session, &ClockMap::of(session));
            for (fi, f) in session.sent.iter().enumerate() {
                if ACTING.contains(&f.kind.as_str()) && sigma[fi] > 0.0 {
                    items.push((ci, pi, fi, sigma[fi]));
                }
            }
        }
    }
    let n = jac.ncols();
    if items.is_empty() || row != jac.nrows() {
        return Ok(TimingTerm {
            meat: DMatrix::zeros(n, n),
            requests: 0,
            median_sigma_s: 0.0,
        });
    }
    let gs: Vec<DVector<f64>> = items
        .par_iter()
        .map(|&(ci, pi, fi, sigma)| {
            let h = sigma.max(50e-6);
            let run = |sign: f64| {
                let mut o = options.clone();
                o.shift = Some((pi, fi, (sign * h * 1e9) as i64));
                replay_chain(&chains[ci], scene, &o)
                    .map(|r| residuals(&r))
                    .map_err(|e| e.to_string())
            };
            let (plus, minus) = (run(1.0)?, run(-1.0)?);
            let rows = jac.rows(offsets[ci], plus.len().min(minus.len()));
            let j: DVector<f64> = DVector::from_iterator(
                rows.nrows(),
                plus.iter().zip(&minus).map(|(a, b)| (a - b) / (2.0 * h)),
            );
            Ok(rows.transpose() * j * sigma)
        })
        .collect::<Result<_, String>>()?;
    let mut meat = DMatrix::zeros(n, n);
    for g in &gs {
        meat += g * g.transpose();
    }
    let mut sigmas: Vec<f64> = items.iter().map(|i| i.3).collect();
    sigmas.sort_by(f64::total_cmp);
    Ok(TimingTerm {
        meat,
        requests: items.len(),
        median_sigma_s: sigmas[sigmas.len() / 2],
    })
}
