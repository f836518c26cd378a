//! Fit: scene parameters (dotted keys) fitted to recordings by nonlinear least squares.
//!
//! # The problem
//!
//! A *model run* replays every recorded session on the emulator built from the start scene
//! with the parameters set ([`super::scene_keys`]), and returns the model's noise-free
//! expectation of every recorded hall reading and camera marker ([`super::replay`]). The
//! residuals are `(recorded − expected)/σ`: σ of a hall reading from the start scene's sensor
//! noise and the ADC's rounding, `√(noise² + 1/12)` counts; σ of a marker from the track (the
//! emulated camera states it) or `--camera-sigma-mm`. Model runs of one evaluation run in
//! parallel (rayon); each is deterministic for its seed, and the residual vector is assembled
//! in a fixed order, so a fit is deterministic for a seed whatever the thread count.
//!
//! # The method
//!
//! Levenberg–Marquardt from the `levenberg-marquardt` crate (0.15, on nalgebra 0.34 — not the
//! workspace's 0.35, so this module's matrices are `nalgebra_lm` types), on the logarithms of
//! the parameters relative to their start values (`p = p₀·eˣ`: physical parameters stay
//! positive, steps are relative). The Jacobian is by central differences (relative step
//! `rel_step`), its 2n model runs in parallel.
//!
//! # What is reported
//!
//! At the optimum the Jacobian's SVD gives the covariance `s²·(JᵀJ)⁻¹` (`s²` the residual
//! variance, SSR/(m − n)), the standard errors (delta method: `SE_p = p·SE_x`) and the
//! correlation matrix. A parameter the data cannot identify — a singular direction of J below
//! `1e-8·σ_max` that it dominates, or a standard error larger than the value itself — is
//! reported as *not identified*, held at its start value, and the others are fitted again
//! without it; it is never returned as a fitted number.
//!
//! Several starting points (`starts`, the first at the start scene, the others log-uniform in
//! ×0.7…×1.4 from the seed) guard against local minima; the best (lowest cost, then lowest
//! index) wins. Each start is independent, which is what [`super::shard`] splits.

use std::cell::RefCell;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use meshworm_sim::scene::Scene;
use nalgebra_lm::{DMatrix, DVector, Dyn, Owned};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::covariance::analyse;
use super::replay::{ReplayOptions, SessionReplay, replay_chain};
use super::residuals::{Against, ChannelResidual, HallToRadius, hall_residuals, marker_residuals};
use super::scene_keys::{self, SceneKeyError};
use crate::record::reader::Recording;

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// A parameter key is wrong for the start scene.
    #[error(transparent)]
    Key(#[from] SceneKeyError),
    /// A parameter's start value is not positive (the fit works on logarithms).
    #[error("`{key}` starts at {value}: the fit needs a positive start value")]
    NotPositive {
        /// The key.
        key: String,
        /// Its start value.
        value: f64,
    },
    /// The recordings hold nothing to fit to.
    #[error("the recordings hold no hall readings or camera markers to fit to")]
    NoData,
    /// More parameters than data.
    #[error("{params} parameters cannot be fitted to {data} residuals")]
    TooFewData {
        /// Parameters.
        params: usize,
        /// Residuals.
        data: usize,
    },
    /// A model run failed (the emulator's physics, or a value the scene rejects).
    #[error("model run failed: {0}")]
    Model(String),
}

/// What to fit and how.
#[derive(Debug, Clone)]
pub struct FitSpec {
    /// The start scene (its values are the start point).
    pub start: Scene,
    /// The parameters, as dotted scene keys.
    pub params: Vec<String>,
    /// Noise seed of the model runs (`None`: each session's recorded seed, else 1).
    pub seed: Option<u64>,
    /// σ of a hall reading (counts); `None`: from the start scene's sensor noise.
    pub hall_sigma: Option<f64>,
    /// Whether camera markers are fitted (when the recordings carry a track).
    pub use_camera: bool,
    /// σ of a marker coordinate (m) where the track does not say.
    pub camera_sigma_m: f64,
    /// Relative central-difference step of the Jacobian.
    pub rel_step: f64,
    /// Most residual evaluations per start (LM's patience).
    pub patience: usize,
    /// Seed of the starting points after the first.
    pub starts_seed: u64,
    /// Extra stops of the model runs (see [`ReplayOptions::stop_every`]).
    pub stop_every: Option<std::time::Duration>,
}

/// One parameter's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedParam {
    /// The dotted key.
    pub key: String,
    /// Start value.
    pub start: f64,
    /// Fitted value; `None` when not identified.
    pub value: Option<f64>,
    /// Standard error (noise and request timing); `None` when not identified.
    pub standard_error: Option<f64>,
    /// The part of it from the residual noise alone (without the request-timing term).
    #[serde(default)]
    pub standard_error_noise: Option<f64>,
    /// Why it is not identified, if so.
    pub not_identified: Option<String>,
}

/// The result of one starting point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartResult {
    /// Start index.
    pub index: usize,
    /// Start multipliers (of the start scene's values).
    pub multipliers: Vec<f64>,
    /// Per parameter.
    pub params: Vec<FittedParam>,
    /// ½·Σ residual² at the optimum.
    #[serde(with = "super::num::real")]
    pub cost: f64,
    /// ½·Σ residual² at the start scene.
    #[serde(with = "super::num::real")]
    pub cost_start: f64,
    /// Residuals (count of the vector).
    pub residuals: usize,
    /// s² = SSR/(m − n).
    #[serde(with = "super::num::real")]
    pub residual_variance: f64,
    /// Correlations between the identified parameters (in `params` order of those).
    #[serde(with = "super::num::matrix")]
    pub correlation: Vec<Vec<f64>>,
    /// Condition number of the scaled Jacobian at the optimum (identified parameters).
    #[serde(with = "super::num::real")]
    pub condition: f64,
    /// LM's termination, per pass.
    pub termination: Vec<String>,
    /// Residual evaluations (model evaluations of the whole data set), Jacobians included.
    pub evaluations: usize,
    /// Hall residuals (vs the model's expectation) per channel, before and after.
    pub hall_before: Vec<ChannelResidual>,
    /// After.
    pub hall_after: Vec<ChannelResidual>,
    /// Camera residuals (mm) per marker, before and after.
    pub markers_before: Vec<ChannelResidual>,
    /// After.
    pub markers_after: Vec<ChannelResidual>,
    /// Requests whose estimated arrival time enters the standard errors (0 on a virtual clock).
    #[serde(default)]
    pub timing_requests: usize,
    /// Their median arrival-time σ (ms).
    #[serde(default, with = "super::num::real")]
    pub timing_sigma_ms: f64,
    /// A plot series of the first session's first channel: [board s, recorded, before, after].
    #[serde(with = "super::num::matrix")]
    pub plot: Vec<Vec<f64>>,
}

/// The data: every session of every recording, in order.
struct Data<'a> {
    /// Sessions by board ([`super::board_chains`]).
    chains: Vec<Vec<&'a crate::record::reader::Session>>,
    hall_sigma: f64,
    camera_sigma_m: f64,
    use_camera: bool,
}

/// The replay options of a model run.
fn model_options(spec: &FitSpec) -> ReplayOptions {
    ReplayOptions {
        seed: spec.seed,
        tail: std::time::Duration::ZERO,
        expectations_only: true,
        stop_every: spec.stop_every,
        shift: None,
    }
}

/// Runs the model at `values` (in `keys` order) on every session.
fn run_model(
    spec: &FitSpec,
    data: &Data<'_>,
    keys: &[String],
    values: &[f64],
) -> Result<Vec<SessionReplay>, FitError> {
    let overrides: Vec<(String, f64)> = keys.iter().cloned().zip(values.iter().copied()).collect();
    let scene = scene_keys::with_values(&spec.start, &overrides)
        .map_err(|e| FitError::Model(e.to_string()))?;
    let options = model_options(spec);
    let runs: Vec<Vec<SessionReplay>> = data
        .chains
        .par_iter()
        .map(|c| replay_chain(c, &scene, &options).map_err(|e| FitError::Model(e.to_string())))
        .collect::<Result<_, _>>()?;
    Ok(runs.into_iter().flatten().collect())
}

fn residual_vector(data: &Data<'_>, runs: &[SessionReplay]) -> Vec<f64> {
    let mut r = Vec::new();
    for run in runs {
        for h in &run.hall {
            let d = (f64::from(h.recorded) - h.expected) / data.hall_sigma;
            r.push(if d.is_finite() { d } else { 0.0 });
        }
        if data.use_camera {
            for m in &run.markers {
                let sigma = m.sigma_m.unwrap_or(data.camera_sigma_m);
                let d = (m.recorded_m - m.expected_m) / sigma;
                r.push(if d.is_finite() { d } else { 0.0 });
            }
        }
    }
    r
}

/// The least-squares problem on x = ln(p/p₀) of the free parameters.
struct Problem<'a> {
    spec: &'a FitSpec,
    data: &'a Data<'a>,
    keys: Vec<String>,
    /// Start values of `keys`.
    p0: Vec<f64>,
    /// Values of the parameters held fixed (key, value).
    fixed: Vec<(String, f64)>,
    x: DVector<f64>,
    cache: RefCell<Option<(Vec<f64>, DVector<f64>)>>,
    failure: RefCell<Option<String>>,
    evaluations: RefCell<usize>,
    /// Length of the residual vector (known after the first evaluation).
    size: RefCell<Option<usize>>,
    /// Trial points whose model run failed (answered with [`PENALTY`] residuals).
    rejected: RefCell<usize>,
}

/// Residual given to every datum at a trial point where the model run failed, so LM rejects
/// the step and shrinks its trust region (the start and the optimum must still run).
const PENALTY: f64 = 1e6;

impl Problem<'_> {
    fn values(&self, x: &[f64]) -> (Vec<String>, Vec<f64>) {
        let mut keys = self.keys.clone();
        let mut values: Vec<f64> = x.iter().zip(&self.p0).map(|(x, p)| p * x.exp()).collect();
        for (k, v) in &self.fixed {
            keys.push(k.clone());
            values.push(*v);
        }
        (keys, values)
    }

    fn evaluate_many(&self, points: &[Vec<f64>]) -> Result<Vec<DVector<f64>>, FitError> {
        *self.evaluations.borrow_mut() += points.len();
        let settings: Vec<(Vec<String>, Vec<f64>)> =
            points.iter().map(|x| self.values(x)).collect();
        let (spec, data) = (self.spec, self.data);
        settings
            .par_iter()
            .map(|(keys, values)| {
                let runs = run_model(spec, data, keys, values)?;
                Ok(DVector::from_vec(residual_vector(data, &runs)))
            })
            .collect()
    }

    fn record_failure(&self, e: &FitError) {
        self.failure
            .borrow_mut()
            .get_or_insert_with(|| e.to_string());
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let x: Vec<f64> = self.x.iter().copied().collect();
        if let Some((cx, r)) = self.cache.borrow().as_ref()
            && *cx == x
        {
            return Some(r.clone());
        }
        match self.evaluate_many(std::slice::from_ref(&x)) {
            Ok(mut r) => {
                let r = r.pop()?;
                if self.size.borrow().is_none() {
                    *self.size.borrow_mut() = Some(r.len());
                }
                *self.cache.borrow_mut() = Some((x, r.clone()));
                Some(r)
            }
            Err(e) => match *self.size.borrow() {
                // a trial point outside the model's domain: a step LM rejects, counted
                Some(m) => {
                    *self.rejected.borrow_mut() += 1;
                    Some(DVector::from_element(m, PENALTY))
                }
                None => {
                    self.record_failure(&e);
                    None
                }
            },
        }
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let x: Vec<f64> = self.x.iter().copied().collect();
        let h = self.spec.rel_step;
        let mut points = Vec::with_capacity(2 * x.len());
        for j in 0..x.len() {
            for sign in [1.0, -1.0] {
                let mut p = x.clone();
                p[j] += sign * h;
                points.push(p);
            }
        }
        let r = match self.evaluate_many(&points) {
            Ok(r) => r,
            Err(e) => {
                self.record_failure(&e);
                return None;
            }
        };
        let m = r.first().map_or(0, |v| v.len());
        let mut jac = DMatrix::zeros(m, x.len());
        for j in 0..x.len() {
            let col = (&r[2 * j] - &r[2 * j + 1]) / (2.0 * h);
            jac.set_column(j, &col);
        }
        Some(jac)
    }
}

/// Starting multipliers of start `index` (start 0: the start scene itself).
pub fn start_multipliers(index: usize, params: usize, seed: u64) -> Vec<f64> {
    if index == 0 {
        return vec![1.0; params];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    (0..params)
        .map(|_| (rng.gen_range(0.7f64.ln()..1.4f64.ln())).exp())
        .collect()
}

/// Checks the spec against the start scene; returns the parameters' start values.
///
/// # Errors
/// [`FitError::Key`], [`FitError::NotPositive`].
pub fn start_values(spec: &FitSpec) -> Result<Vec<f64>, FitError> {
    spec.params
        .iter()
        .map(|k| {
            let v = scene_keys::value(&spec.start, k)?;
            if v > 0.0 && v.is_finite() {
                Ok(v)
            } else {
                Err(FitError::NotPositive {
                    key: k.clone(),
                    value: v,
                })
            }
        })
        .collect()
}

/// Runs start `index` of the fit of `spec` to `recordings`.
///
/// # Errors
/// [`FitError`]: bad keys, no data, a failed model run.
pub fn fit_start(
    spec: &FitSpec,
    recordings: &[Recording],
    index: usize,
) -> Result<StartResult, FitError> {
    let p0 = start_values(spec)?;
    let hall_sigma = spec.hall_sigma.unwrap_or_else(|| {
        let noise = spec.start.hall.as_ref().map_or(0.5, |h| h.noise_counts_rms);
        (noise * noise + 1.0 / 12.0).sqrt()
    });
    let data = Data {
        chains: super::board_chains(recordings.iter().flat_map(|r| r.sessions.iter())),
        hall_sigma,
        camera_sigma_m: spec.camera_sigma_m,
        use_camera: spec.use_camera,
    };
    let multipliers = start_multipliers(index, p0.len(), spec.starts_seed);
    // the start scene, for "before"
    let before = run_model(spec, &data, &spec.params, &p0)?;
    let r0 = residual_vector(&data, &before);
    if r0.is_empty() {
        return Err(FitError::NoData);
    }
    if r0.len() <= p0.len() {
        return Err(FitError::TooFewData {
            params: p0.len(),
            data: r0.len(),
        });
    }
    let cost_start = 0.5 * r0.iter().map(|r| r * r).sum::<f64>();
    let mut free: Vec<usize> = (0..p0.len()).collect();
    let mut x_free: Vec<f64> = multipliers.iter().map(|m| m.ln()).collect();
    let mut reasons: Vec<Option<String>> = vec![None; p0.len()];
    let mut termination = Vec::new();
    let mut evaluations = 1;
    loop {
        let problem = Problem {
            spec,
            data: &data,
            keys: free.iter().map(|&j| spec.params[j].clone()).collect(),
            p0: free.iter().map(|&j| p0[j]).collect(),
            fixed: (0..p0.len())
                .filter(|j| !free.contains(j))
                .map(|j| (spec.params[j].clone(), p0[j]))
                .collect(),
            x: DVector::from_vec(x_free.clone()),
            cache: RefCell::new(None),
            failure: RefCell::new(None),
            evaluations: RefCell::new(0),
            size: RefCell::new(None),
            rejected: RefCell::new(0),
        };
        // ln p is already scaled (relative): steps start within ±30 %, since far trial points
        // can leave the model's domain
        let (problem, report) = LevenbergMarquardt::new()
            .with_patience(spec.patience.max(1))
            .with_stepbound(0.3)
            .with_scale_diag(false)
            .minimize(problem);
        if let Some(failure) = problem.failure.borrow().clone() {
            return Err(FitError::Model(failure));
        }
        let rejected = *problem.rejected.borrow();
        termination.push(if rejected > 0 {
            format!(
                "{:?} ({rejected} trial point(s) outside the model's domain rejected)",
                report.termination
            )
        } else {
            format!("{:?}", report.termination)
        });
        x_free = problem.x.iter().copied().collect();
        let jac = problem.jacobian();
        evaluations += *problem.evaluations.borrow();
        if let Some(failure) = problem.failure.borrow().clone() {
            return Err(FitError::Model(failure));
        }
        let r = problem.residuals().unwrap_or_default();
        let m = r.len();
        let n = free.len();
        let s2 = r.norm_squared() / (m.saturating_sub(n).max(1)) as f64;
        let Some(jac) = jac else {
            return Err(FitError::Model("no Jacobian at the optimum".into()));
        };
        let (se_noise, corr, condition, unresolved) = analyse(&jac, s2, None);
        if unresolved.is_empty() || free.len() == 1 {
            // the final pass: add what the estimated request times contribute
            let (keys_now, values_now) = problem.values(&x_free);
            let fitted_scene = scene_keys::with_values(
                &spec.start,
                &keys_now
                    .iter()
                    .cloned()
                    .zip(values_now.iter().copied())
                    .collect::<Vec<_>>(),
            )
            .map_err(|e| FitError::Model(e.to_string()))?;
            let timing = super::timing::term(
                &data.chains,
                &fitted_scene,
                &model_options(spec),
                &|runs| residual_vector(&data, runs),
                &jac,
            )
            .map_err(FitError::Model)?;
            evaluations += 2 * timing.requests;
            let (se, corr, condition, unresolved) = if timing.requests > 0 {
                analyse(&jac, s2, Some(&timing.meat))
            } else {
                (se_noise.clone(), corr, condition, unresolved)
            };
            let mut params: Vec<FittedParam> = spec
                .params
                .iter()
                .zip(&p0)
                .map(|(k, &v)| FittedParam {
                    key: k.clone(),
                    start: v,
                    value: None,
                    standard_error: None,
                    standard_error_noise: None,
                    not_identified: None,
                })
                .collect();
            for (pos, &j) in free.iter().enumerate() {
                if let Some((_, why)) = unresolved.iter().find(|(k, _)| *k == pos) {
                    reasons[j] = Some(why.clone());
                    continue;
                }
                let value = p0[j] * x_free[pos].exp();
                if !(value.is_finite() && se[pos].is_finite()) {
                    reasons[j] = Some(format!(
                        "no finite value or standard error ({value}, {})",
                        se[pos]
                    ));
                    continue;
                }
                params[j].value = Some(value);
                params[j].standard_error = Some(value * se[pos]);
                params[j].standard_error_noise = Some(value * se_noise[pos]);
            }
            for (j, p) in params.iter_mut().enumerate() {
                p.not_identified = reasons[j].clone();
            }
            let values: Vec<f64> = params.iter().map(|p| p.value.unwrap_or(p.start)).collect();
            let after = run_model(spec, &data, &spec.params, &values)?;
            let cost = 0.5 * r.norm_squared();
            let mut result = finish(
                index,
                multipliers,
                params,
                (cost, cost_start, m, s2),
                (corr, condition),
                termination,
                evaluations,
                &before,
                &after,
                &spec.start,
            );
            result.timing_requests = timing.requests;
            result.timing_sigma_ms = timing.median_sigma_s * 1000.0;
            return Ok(result);
        }
        // hold the unresolved parameters at their start values and fit the rest again
        let drop: Vec<usize> = unresolved.iter().map(|(pos, _)| free[*pos]).collect();
        for (pos, why) in &unresolved {
            reasons[free[*pos]] = Some(why.clone());
        }
        let kept: Vec<(usize, f64)> = free
            .iter()
            .zip(&x_free)
            .filter(|(j, _)| !drop.contains(j))
            .map(|(&j, &x)| (j, x))
            .collect();
        free = kept.iter().map(|k| k.0).collect();
        x_free = kept.iter().map(|k| k.1).collect();
        if free.is_empty() {
            return Err(FitError::Model(
                "no parameter is identified by these recordings".into(),
            ));
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn finish(
    index: usize,
    multipliers: Vec<f64>,
    params: Vec<FittedParam>,
    (cost, cost_start, residuals, residual_variance): (f64, f64, usize, f64),
    (correlation, condition): (Vec<Vec<f64>>, f64),
    termination: Vec<String>,
    evaluations: usize,
    before: &[SessionReplay],
    after: &[SessionReplay],
    scene: &Scene,
) -> StartResult {
    let law = HallToRadius::of(scene);
    let hall = |runs: &[SessionReplay]| {
        let all: Vec<_> = runs.iter().flat_map(|r| r.hall.iter()).collect();
        hall_residuals(&all, Against::Expected, law.as_ref())
    };
    let marks = |runs: &[SessionReplay]| {
        let all: Vec<_> = runs.iter().flat_map(|r| r.markers.iter()).collect();
        marker_residuals(&all)
    };
    let mut plot = Vec::new();
    if let (Some(b), Some(a)) = (before.first(), after.first())
        && let Some(channel) = b.hall.first().map(|h| h.channel)
    {
        for (hb, ha) in b
            .hall
            .iter()
            .zip(&a.hall)
            .filter(|(h, _)| h.channel == channel)
        {
            plot.push(vec![
                f64::from(hb.board_ms) / 1000.0,
                f64::from(hb.recorded),
                hb.expected,
                ha.expected,
            ]);
        }
    }
    StartResult {
        index,
        multipliers,
        params,
        cost,
        cost_start,
        residuals,
        residual_variance,
        correlation,
        condition,
        termination,
        evaluations,
        timing_requests: 0,
        timing_sigma_ms: 0.0,
        hall_before: hall(before),
        hall_after: hall(after),
        markers_before: marks(before),
        markers_after: marks(after),
        plot,
    }
}

/// The best of several starts: lowest cost, then lowest index.
pub fn best(results: &[StartResult]) -> Option<&StartResult> {
    results.iter().min_by(|a, b| {
        a.cost
            .total_cmp(&b.cost)
            .then_with(|| a.index.cmp(&b.index))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_are_deterministic_and_the_first_is_the_scene() {
        assert_eq!(start_multipliers(0, 3, 5), vec![1.0; 3]);
        let a = start_multipliers(2, 3, 5);
        assert_eq!(a, start_multipliers(2, 3, 5));
        assert_ne!(a, start_multipliers(3, 3, 5));
        assert!(a.iter().all(|m| (0.7..1.4).contains(m)));
    }
}
