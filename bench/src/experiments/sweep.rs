//! `sweep`: the Fig. 12 experiment — drive levels × pulse widths on one segment, the radius
//! against time, the time to reach a given contraction and the energy spent reaching it; and
//! the paper's ordering: the higher current with a shorter pulse is faster and spends less.
//!
//! A drive level in mA is applied as the duty with the same Joule power from the supply
//! regulated at its full-duty current (`duty = (I/I_full)²`, see [`super::pulse`]). Pulse
//! widths default to those the board's interlocks allow at each level (max on-time and the
//! I²t budget). On the emulator every run starts from a fresh board (same scene and seed), so
//! runs do not heat each other; on a board they run one after the other, each recording long
//! enough for the coil to recover.

use anyhow::{Result, bail};
use meshworm_protocol::{Duty, Limits};

use super::pulse::{
    PulseRun, PulseSpec, duty_for_current, full_scale_a, heat_limited_ms, run_pulse,
};
use crate::cli::{GlobalArgs, SweepArgs};
use crate::output::Output;
use crate::stats;
use crate::target::{Target, check_samples, load_scene};
use crate::{bail_usage, usage::usage};

/// Pulse widths tried when none are given (ms); each level keeps those its interlocks allow.
const DEFAULT_WIDTHS_MS: [u16; 12] = [
    100, 200, 300, 400, 500, 600, 800, 1000, 1200, 1400, 1600, 2000,
];

/// A planned point: drive level (mA), its duty, pulse width (ms).
type Planned = (f64, Duty, u16);

/// One point of the sweep.
#[derive(Debug, Clone)]
pub struct SweepPoint {
    /// Drive level (mA).
    pub current_ma: f64,
    /// Its duty.
    pub duty: Duty,
    /// Pulse width (ms).
    pub pulse_ms: u16,
    /// The recording, or why the board refused.
    pub run: Result<PulseRun, String>,
}

impl SweepPoint {
    /// The response curve: contraction in mm (truth) or hall δ on a board.
    pub fn response(&self) -> Vec<(f64, f64)> {
        match &self.run {
            Ok(run) if run.truth.is_some() => run.contraction_mm(),
            Ok(run) => run.hall_deflection(),
            Err(_) => Vec::new(),
        }
    }

    /// The largest contraction of the response (mm or hall deflection).
    pub fn peak(&self) -> f64 {
        self.response()
            .iter()
            .map(|p| p.1)
            .filter(|v| v.is_finite())
            .fold(f64::NAN, f64::max)
    }
}

/// The best a drive level does at reaching the target contraction.
#[derive(Debug, Clone, Copy)]
pub struct LevelResult {
    /// Drive level (mA).
    pub current_ma: f64,
    /// Shortest time to the target over its pulse widths (s).
    pub time_to_target_s: f64,
    /// Pulse width of that run (ms).
    pub fastest_pulse_ms: u16,
    /// Least energy spent by the time the target is reached (J).
    pub energy_to_target_j: f64,
    /// Pulse width of that run (ms).
    pub cheapest_pulse_ms: u16,
}

/// The whole sweep.
#[derive(Debug, Clone)]
pub struct SweepResult {
    /// Every point.
    pub points: Vec<SweepPoint>,
    /// Target contraction (mm on the emulator, hall δ on a board).
    pub target: f64,
    /// Unit of `target`.
    pub unit: &'static str,
    /// Per level.
    pub levels: Vec<LevelResult>,
    /// What ran.
    pub target_description: String,
    /// Full-duty current (A).
    pub full_scale_a: f64,
}

impl SweepResult {
    fn level(&self, ma: f64) -> Option<&LevelResult> {
        self.levels
            .iter()
            .find(|l| (l.current_ma - ma).abs() < 1e-6)
    }

    /// Whether the highest drive level reaches the target sooner than the lowest.
    pub fn high_faster(&self) -> Option<bool> {
        let (lo, hi) = self.extremes()?;
        let (a, b) = (
            self.level(lo)?.time_to_target_s,
            self.level(hi)?.time_to_target_s,
        );
        Self::better(a, b)
    }

    /// `Some(b better than a)` for two costs where NaN means "never reached".
    fn better(a: f64, b: f64) -> Option<bool> {
        match (a.is_finite(), b.is_finite()) {
            (false, false) => None,
            (true, true) => Some(b < a),
            (a_reached, _) => Some(!a_reached),
        }
    }

    /// Whether the highest drive level spends less energy reaching the target than the lowest.
    pub fn high_less_energy(&self) -> Option<bool> {
        let (lo, hi) = self.extremes()?;
        let (a, b) = (
            self.level(lo)?.energy_to_target_j,
            self.level(hi)?.energy_to_target_j,
        );
        Self::better(a, b)
    }

    /// Lowest and highest drive level.
    pub fn extremes(&self) -> Option<(f64, f64)> {
        stats::min_max(self.levels.iter().map(|l| l.current_ma)).filter(|(a, b)| a < b)
    }
}

/// The pulse widths a level allows: the max on-time and the I²t budget from cold (see
/// [`heat_limited_ms`]; `margin` keeps room for heat left from an earlier run).
pub fn allowed_widths(duty: Duty, limits: &Limits, margin: f64, candidates: &[u16]) -> Vec<u16> {
    let heat = heat_limited_ms(f64::from(duty.fraction()), limits.heat_budget_ms, margin);
    candidates
        .iter()
        .copied()
        .filter(|&t| t <= limits.max_on_ms && f64::from(t) <= heat)
        .collect()
}

/// Runs the sweep described by `args` with the global options (`--sim` default: segment-bench).
pub fn run_sweep(global: &GlobalArgs, args: &SweepArgs, out: &Output) -> Result<SweepResult> {
    if args.currents_ma.is_empty() {
        bail_usage!("--currents-ma needs at least one level");
    }
    if !(args.target_fraction > 0.0 && args.target_fraction <= 1.0) {
        bail_usage!(
            "--target-fraction must be in (0, 1], got {}",
            args.target_fraction
        );
    }
    check_samples(args.record_ms, 10, "--record-ms", "the 10 ms sampling")?;
    // One target to learn the limits and the supply (and, on a board, to run everything on).
    let probe = Target::open(global, "segment-bench")?;
    let info = probe.info();
    super::pulse::check_channel(args.channel, info.channels, info.adc_channels)?;
    let full = full_scale_a(&probe, args.full_scale_ma).ok_or_else(|| {
        usage("sweep needs the coil current at full duty: --full-scale-ma (this board does not report it)")
    })?;
    let limits = probe.board.limits();
    let mut plan = Vec::new();
    for &ma in &args.currents_ma {
        let duty = duty_for_current(ma / 1000.0, full).map_err(|e| usage(e.to_string()))?;
        let widths = if args.pulses_ms.is_empty() {
            // fresh emulated boards start cold; a board keeps a little heat between runs
            let margin = if probe.is_sim() { 0.02 } else { 0.1 };
            allowed_widths(duty, &limits, margin, &DEFAULT_WIDTHS_MS)
        } else {
            args.pulses_ms.clone()
        };
        if widths.is_empty() {
            bail_usage!("no pulse width is allowed at {ma} mA by the board's limits");
        }
        plan.extend(widths.into_iter().map(|w| (ma, duty, w)));
    }
    let spec_for = |duty: Duty, ms: u16| PulseSpec {
        channel: args.channel,
        ms,
        duty,
        record_ms: args.record_ms.max(u32::from(ms) + 200),
        sample_ms: 10,
    };
    let bar = out.progress(plan.len() as u64, "sweep");
    let points: Vec<SweepPoint> = if let Some(side) = &probe.sim {
        // Fresh emulated board per point, two at a time (the machine's cores).
        let scene = side.loaded.clone();
        let seed = global.seed;
        drop(probe);
        let mut results: Vec<Option<SweepPoint>> = vec![None; plan.len()];
        let workers = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
            .clamp(1, 4);
        std::thread::scope(|scope| -> Result<()> {
            let chunks: Vec<Vec<(usize, Planned)>> = (0..workers)
                .map(|w| {
                    plan.iter()
                        .copied()
                        .enumerate()
                        .filter(|(i, _)| i % workers == w)
                        .collect()
                })
                .collect();
            let handles: Vec<_> = chunks
                .into_iter()
                .map(|chunk| {
                    let scene = scene.clone();
                    let bar = bar.clone();
                    let spec_for = &spec_for;
                    scope.spawn(move || -> Result<Vec<(usize, SweepPoint)>> {
                        let mut done = Vec::new();
                        for (i, (ma, duty, w)) in chunk {
                            crate::interrupt::check()?;
                            let target = Target::emulator(scene.clone(), seed)?;
                            let run = run_pulse(&target, &spec_for(duty, w))
                                .map_err(|e| format!("{e:#}"));
                            if let Err(e) = &run
                                && crate::interrupt::requested()
                            {
                                bail!("{e}");
                            }
                            done.push((
                                i,
                                SweepPoint {
                                    current_ma: ma,
                                    duty,
                                    pulse_ms: w,
                                    run,
                                },
                            ));
                            bar.inc(1);
                        }
                        Ok(done)
                    })
                })
                .collect();
            for h in handles {
                let done = h
                    .join()
                    .map_err(|_| anyhow::anyhow!("a sweep worker failed"))??;
                for (i, p) in done {
                    results[i] = Some(p);
                }
            }
            Ok(())
        })?;
        crate::interrupt::check()?;
        results.into_iter().flatten().collect()
    } else {
        let mut points = Vec::new();
        for (ma, duty, w) in plan {
            crate::interrupt::check()?;
            let run = run_pulse(&probe, &spec_for(duty, w)).map_err(|e| format!("{e:#}"));
            crate::interrupt::check()?;
            points.push(SweepPoint {
                current_ma: ma,
                duty,
                pulse_ms: w,
                run,
            });
            bar.inc(1);
        }
        probe.safe_off();
        points
    };
    bar.finish_and_clear();
    let description = if global.port.is_some() {
        "board".to_string()
    } else {
        format!(
            "emulator, {}, seed {}",
            load_scene(global.sim.as_deref(), "segment-bench")?.description(),
            global.seed
        )
    };
    Ok(evaluate(points, args.target_fraction, description, full))
}

/// Time and energy to the target for every level.
pub fn evaluate(
    points: Vec<SweepPoint>,
    fraction: f64,
    description: String,
    full: f64,
) -> SweepResult {
    let truth = points
        .iter()
        .any(|p| matches!(&p.run, Ok(r) if r.truth.is_some()));
    let mut levels_ma: Vec<f64> = Vec::new();
    for p in &points {
        if !levels_ma.iter().any(|&m| (m - p.current_ma).abs() < 1e-9) {
            levels_ma.push(p.current_ma);
        }
    }
    let best_peak = |ma: f64| {
        points
            .iter()
            .filter(|p| (p.current_ma - ma).abs() < 1e-9)
            .map(SweepPoint::peak)
            .filter(|v| v.is_finite())
            .fold(f64::NAN, f64::max)
    };
    // The target is a fraction of the smallest contraction the levels reach; a level that
    // barely moves (under 5 % of the best, i.e. no transformation) never reaches it and is left
    // out of the minimum.
    let peaks: Vec<f64> = levels_ma.iter().map(|&m| best_peak(m)).collect();
    let best = peaks.iter().copied().fold(f64::NAN, f64::max);
    let target = fraction
        * peaks
            .iter()
            .copied()
            .filter(|&p| p > 0.05 * best)
            .fold(f64::NAN, f64::min);
    let levels = levels_ma
        .iter()
        .map(|&ma| {
            let mut level = LevelResult {
                current_ma: ma,
                time_to_target_s: f64::NAN,
                fastest_pulse_ms: 0,
                energy_to_target_j: f64::NAN,
                cheapest_pulse_ms: 0,
            };
            for p in points.iter().filter(|p| (p.current_ma - ma).abs() < 1e-9) {
                let Ok(run) = &p.run else { continue };
                let Some(t) = stats::first_crossing(&p.response(), target) else {
                    continue;
                };
                if level.time_to_target_s.is_nan() || t < level.time_to_target_s {
                    level.time_to_target_s = t;
                    level.fastest_pulse_ms = p.pulse_ms;
                }
                let e = run.energy_by(t);
                if e.is_finite()
                    && (level.energy_to_target_j.is_nan() || e < level.energy_to_target_j)
                {
                    level.energy_to_target_j = e;
                    level.cheapest_pulse_ms = p.pulse_ms;
                }
            }
            level
        })
        .collect();
    SweepResult {
        points,
        target,
        unit: if truth { "mm" } else { "hall δ" },
        levels,
        target_description: description,
        full_scale_a: full,
    }
}
