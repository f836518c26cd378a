//! `gait`: run a gait of the paper's Fig. 9 family and summarise it — δ per segment, distance,
//! speed and energy — with, on the emulator, the ground truth beside what the hall sensors saw.
//!
//! The gait runs in the firmware (`StartGait` with a cycle count); the bench subscribes to
//! telemetry (hall readings and channel states) and, on the emulator, samples the ground truth
//! at the same interval. δ of a segment is its length swing (max − min) within a wave cycle,
//! averaged over the cycles after the start-up transient (`--settle-cycles`); the measured
//! speed is the body displacement over those cycles divided by their duration.

use std::time::Duration;

use anyhow::{Context as _, Result, bail};
use meshworm_driver::Event;
use meshworm_protocol::{Direction, Duty, Gait, SensorWindow, Subscription};
use meshworm_sim::link::lock_sim;
use serde_json::{Value, json};

use super::Context;
use crate::cli::{GaitArgs, GaitMode, GaitParams};
use crate::hall::HallLaw;
use crate::output::partial::PartialData;
use crate::output::table::{num, rel_diff};
use crate::output::{Chart, Csv, Output, Series, Table};
use crate::stats;
use crate::target::{Target, TelemetryDrain, check_samples, summarize_events};
use crate::{bail_usage, usage::usage};

/// A gait to run and how to measure it.
#[derive(Debug, Clone)]
pub struct GaitSpec {
    /// The firmware gait request.
    pub gait: Gait,
    /// Cycles left out of δ and speed (start-up transient).
    pub settle_cycles: u16,
    /// Telemetry and truth sampling period (ms).
    pub telemetry_ms: u16,
    /// Short name for files ("short-wave", "long-wave", "custom").
    pub label: String,
}

impl GaitSpec {
    /// The spec from the command-line parameters, for `target`.
    pub fn from_params(params: &GaitParams, target: &Target) -> Result<GaitSpec> {
        let (waves, wave_length, label) = match params.mode {
            GaitMode::Short => (1, 1, "short-wave"),
            GaitMode::Long => (1, 2, "long-wave"),
            GaitMode::Custom => (
                params
                    .waves
                    .ok_or_else(|| usage("--mode custom needs --waves N"))?,
                params
                    .wave_length
                    .ok_or_else(|| usage("--mode custom needs --wave-length L"))?,
                "custom",
            ),
        };
        if params.mode != GaitMode::Custom
            && (params.waves.is_some() || params.wave_length.is_some())
        {
            bail_usage!("--waves and --wave-length need --mode custom");
        }
        let channels = usize::from(target.info().channels);
        let segments = match params.segments {
            Some(n) => usize::from(n),
            None => target
                .scene()
                .map(|s| s.segments())
                .unwrap_or(5)
                .min(channels),
        };
        if segments == 0 || segments > channels {
            bail_usage!("--segments {segments}: the board has {channels} channels");
        }
        if let Some(scene) = target.scene()
            && segments > scene.segments()
        {
            bail_usage!(
                "--segments {segments}: scene `{}` has {} segments",
                scene.name,
                scene.segments()
            );
        }
        let segments = u8::try_from(segments).context("more than 255 segments")?;
        if waves == 0
            || wave_length == 0
            || usize::from(waves) * usize::from(wave_length) > usize::from(segments)
        {
            bail_usage!(
                "a gait of {waves} wave(s) × {wave_length} segment(s) does not fit on {segments} segments"
            );
        }
        if params.period_ms == 0
            || params.pulse_ms == 0
            || params.cycles == 0
            || params.telemetry_ms == 0
        {
            bail_usage!("--period-ms, --pulse-ms, --cycles and --telemetry-ms must be > 0");
        }
        if params.settle_cycles >= params.cycles {
            bail_usage!(
                "--settle-cycles {} leaves nothing of --cycles {} to measure",
                params.settle_cycles,
                params.cycles
            );
        }
        let duty = duty_from_fraction(params.duty).map_err(|e| usage(e.to_string()))?;
        let record_ms = u32::from(params.period_ms).saturating_mul(u32::from(params.cycles));
        check_samples(
            record_ms,
            params.telemetry_ms,
            "--period-ms × --cycles",
            "--telemetry-ms",
        )?;
        let direction = if params.backward {
            Direction::Backward
        } else {
            Direction::Forward
        };
        Ok(GaitSpec {
            gait: Gait {
                waves,
                wave_length,
                segments,
                period_ms: params.period_ms,
                pulse_ms: params.pulse_ms,
                duty,
                direction,
                cycles: Some(params.cycles),
            },
            settle_cycles: params.settle_cycles,
            telemetry_ms: params.telemetry_ms,
            label: label.to_string(),
        })
    }

    /// Wave frequency f = 1/period (Hz).
    pub fn frequency_hz(&self) -> f64 {
        1000.0 / f64::from(self.gait.period_ms)
    }

    /// Cycles the gait runs.
    pub fn cycles(&self) -> u16 {
        self.gait.cycles.unwrap_or(1)
    }

    /// "short-wave (N_w 1, l_w 1)".
    pub fn describe(&self) -> String {
        format!(
            "{} (N_w {}, l_w {}, {} segments, period {} ms, pulse {} ms at duty {}, {} cycles)",
            self.label,
            self.gait.waves,
            self.gait.wave_length,
            self.gait.segments,
            self.gait.period_ms,
            self.gait.pulse_ms,
            duty_text(self.gait.duty),
            self.cycles()
        )
    }
}

/// A duty as the fraction of full drive the command line takes ("0.25", "1"): the one
/// representation of a drive level in the bench's output.
pub fn duty_text(duty: Duty) -> String {
    crate::output::plot::axis_label(f64::from(duty.permille()) / 1000.0)
}

/// A duty from a fraction, with a clear message.
pub fn duty_from_fraction(fraction: f64) -> Result<Duty> {
    if !(0.0..=1.0).contains(&fraction) {
        bail!("duty must be a fraction in [0, 1], got {fraction}");
    }
    Duty::from_fraction(fraction as f32).context("duty must be a fraction in [0, 1]")
}

/// What the hall sensors reported (telemetry).
#[derive(Debug, Clone, Default)]
pub struct SensorTrace {
    /// Board time of each frame relative to the last reading before the start (s).
    pub t_s: Vec<f64>,
    /// Raw readings per frame, per sensor.
    pub counts: Vec<Vec<u16>>,
    /// Channel-on bit mask per frame (bit i = channel i on).
    pub on: Vec<u32>,
    /// Readings at rest (before the start).
    pub rest: Vec<u16>,
}

/// The emulator's ground truth sampled during the run.
#[derive(Debug, Clone, Default)]
pub struct TruthTrace {
    /// Time since the start (s).
    pub t_s: Vec<f64>,
    /// Segment lengths (m), per sample, per segment.
    pub lengths_m: Vec<Vec<f64>>,
    /// Segment radii (m).
    pub radii_m: Vec<Vec<f64>>,
    /// Coil temperatures (°C).
    pub temperatures_c: Vec<Vec<f64>>,
    /// Martensite fractions.
    pub martensite: Vec<Vec<f64>>,
    /// Body position (m).
    pub body_m: Vec<f64>,
    /// Electrical energy drawn since the start (J).
    pub energy_j: Vec<f64>,
    /// The hottest segment's mesh temperature at its coil contact, per sample (°C).
    pub mesh_temperature_c: Vec<f64>,
    /// Hottest wire over the run (°C): the physics' own running maximum, not the maximum of
    /// the recorded samples (a pulse's peak falls between samples).
    pub peak_wire_c: f64,
    /// Hottest mesh contact over the run (°C), likewise.
    pub peak_mesh_c: f64,
}

impl TruthTrace {
    /// The trace from a sim recording, times and energy relative to its first sample.
    pub fn from_recording(recording: &meshworm_sim::board::Recording) -> TruthTrace {
        let mut trace = TruthTrace::default();
        let (t0, e0) = recording
            .samples
            .first()
            .map(|s| (s.truth.time_s, s.truth.energy_j))
            .unwrap_or((0.0, 0.0));
        for sample in &recording.samples {
            let truth = &sample.truth;
            trace.t_s.push(truth.time_s - t0);
            trace
                .lengths_m
                .push(truth.segments.iter().map(|s| s.length_m).collect());
            trace
                .radii_m
                .push(truth.segments.iter().map(|s| s.radius_m).collect());
            trace
                .temperatures_c
                .push(truth.segments.iter().map(|s| s.temperature_c).collect());
            trace.martensite.push(
                truth
                    .segments
                    .iter()
                    .map(|s| s.martensite_fraction)
                    .collect(),
            );
            trace.body_m.push(truth.body_position_m);
            trace.energy_j.push(truth.energy_j - e0);
            trace.mesh_temperature_c.push(
                truth
                    .segments
                    .iter()
                    .map(|s| s.mesh_temperature_c)
                    .fold(f64::NAN, f64::max),
            );
            trace.peak_wire_c = truth.wire_temperature_max_c;
            trace.peak_mesh_c = truth.mesh_temperature_max_c;
        }
        trace
    }

    /// One segment's series of a per-segment field.
    pub fn column(rows: &[Vec<f64>], segment: usize) -> Vec<f64> {
        rows.iter()
            .map(|r| r.get(segment).copied().unwrap_or(f64::NAN))
            .collect()
    }
}

/// One gait run.
#[derive(Debug, Clone)]
pub struct GaitRun {
    /// What ran.
    pub spec: GaitSpec,
    /// Telemetry.
    pub sensors: SensorTrace,
    /// Ground truth (emulator only).
    pub truth: Option<TruthTrace>,
    /// Pulses the board started during the run (its counters).
    pub pulses: u32,
    /// Interlock trips and other events (gait completions left out).
    pub events: Vec<Event>,
    /// Hall law per sensor (δ0 from the reading at rest).
    pub hall: Vec<HallLaw>,
    /// mm of radius per hall unit, from the scene's rest geometry (emulator only).
    pub hall_mm_per_unit: Option<f64>,
    /// What the target was.
    pub target: String,
}

/// Hall law and, on the emulator, the mm-per-unit scale of the sensors of `target`.
///
/// `V^(−1/3)` is proportional to the magnet separation; at rest the separation is known from
/// the scene (2·r_rest − mount offset), which fixes the scale. Δ separation = 2·Δr.
pub fn hall_laws(target: &Target, rest: &[u16]) -> (Vec<HallLaw>, Option<f64>) {
    let bits = target.info().adc_bits.max(1);
    let mut laws: Vec<HallLaw> = rest
        .iter()
        .map(|&c| HallLaw::new(bits, f64::from(c)))
        .collect();
    let mut mm_per_unit = None;
    if let Some(scene) = target.scene()
        && let (Some(hall), Some(mesh)) = (&scene.hall, &scene.mesh)
    {
        let full = f64::from(1u32 << bits.min(16));
        let quiescent = hall.supply_v / 2.0 / hall.adc_reference_v * full;
        for (law, &c) in laws.iter_mut().zip(rest) {
            law.quiescent_counts = quiescent;
            law.delta0 = law.inverse_cube_root(f64::from(c));
        }
        let separation_mm = (2.0 * mesh.rest_radius_m - hall.mount_offset_m) * 1000.0;
        let d0 = crate::stats::mean(&laws.iter().map(|l| l.delta0).collect::<Vec<_>>());
        if d0.is_finite() && d0 > 0.0 {
            // separation = k·V^(−1/3); δ (units of V^(−1/3)) × k = Δseparation = 2Δr.
            mm_per_unit = Some(separation_mm / d0 / 2.0);
        }
    }
    (laws, mm_per_unit)
}

/// Runs `spec` on `target`, with a progress bar labelled `what`.
pub fn run_gait(target: &Target, spec: &GaitSpec, out: &Output, what: &str) -> Result<GaitRun> {
    target
        .purpose
        .set(format!("{what}: gait {}", spec.describe()));
    let n = usize::from(spec.gait.segments);
    let sensor_count = n
        .min(usize::from(target.info().adc_channels))
        .min(meshworm_protocol::MAX_SENSORS_PER_FRAME);
    let sensor_count_u8 = u8::try_from(sensor_count).unwrap_or(0);
    let rest = if sensor_count > 0 {
        target
            .board
            .read_sensors(0, sensor_count_u8)
            .context("cannot read the hall sensors")?
    } else {
        meshworm_protocol::Sensors {
            timestamp_ms: 0,
            first: 0,
            counts: Default::default(),
        }
    };
    let ts0 = rest.timestamp_ms;
    let (hall, hall_mm_per_unit) = hall_laws(target, rest.counts.as_slice());
    if sensor_count > 0 {
        target
            .board
            .subscribe(&Subscription {
                period_ms: spec.telemetry_ms,
                sensors: SensorWindow {
                    first: 0,
                    count: sensor_count_u8,
                },
                channels_first: 0,
            })
            .context("cannot subscribe to telemetry")?;
    }
    let _ = target.board.take_telemetry();
    let _ = target.board.take_events();
    let mut drain = TelemetryDrain::new(target);
    let pulses0 = target
        .board
        .counters()
        .context("cannot read the board's counters")?
        .pulses;
    if let Some(side) = &target.sim {
        lock_sim(&side.sim).start_recording(Duration::from_millis(u64::from(spec.telemetry_ms)));
    }
    target
        .board
        .start_gait(&spec.gait)
        .with_context(|| format!("the board refused the gait {}", spec.describe()))?;

    let period = Duration::from_millis(u64::from(spec.gait.period_ms));
    let slot = period / u32::from(spec.gait.segments.max(1));
    let total = period * u32::from(spec.cycles()) + slot.min(period);
    let bar = out.progress(total.as_millis() as u64, what);
    let start = target.now();
    let mut sensors = SensorTrace {
        rest: rest.counts.as_slice().to_vec(),
        ..SensorTrace::default()
    };
    let mut events = Vec::new();
    let mut collect = |t: &Target, sensors: &mut SensorTrace, events: &mut Vec<Event>| {
        for frame in drain.take(t)? {
            sensors
                .t_s
                .push(f64::from(frame.timestamp_ms.wrapping_sub(ts0)) / 1000.0);
            sensors.counts.push(frame.counts.as_slice().to_vec());
            sensors.on.push(frame.channels_on);
        }
        for event in t.board.take_events() {
            match event {
                Event::GaitDone(_) => {}
                other => events.push(other),
            }
        }
        anyhow::Ok(())
    };
    let waited = target.wait(total, Duration::from_millis(100), |t| {
        collect(t, &mut sensors, &mut events)?;
        let elapsed = t.now().saturating_sub(start);
        bar.set_position(elapsed.as_millis() as u64);
        if let Some(truth) = t.truth() {
            bar.set_message(format!(
                "{what}: x = {:.1} mm",
                truth.body_position_m * 1000.0
            ));
        }
        Ok(())
    });
    bar.finish_and_clear();
    // A board lost (or Ctrl-C) midway: the telemetry received so far is kept.
    let stopped_early = |error: anyhow::Error, sensors: &SensorTrace| {
        let partial = GaitRun {
            spec: spec.clone(),
            sensors: sensors.clone(),
            truth: None,
            pulses: 0,
            events: Vec::new(),
            hall: hall.clone(),
            hall_mm_per_unit,
            target: target.description.clone(),
        };
        PartialData::wrap(
            error,
            format!("{}_sensors", spec.label),
            partial.sensors_csv(),
            sensors.t_s.len(),
            sensors.t_s.last().copied(),
        )
    };
    if let Err(error) = waited {
        return Err(stopped_early(error, &sensors));
    }
    let _ = target.board.stop_gait();
    let finished = if sensor_count > 0 {
        target.board.unsubscribe().context("cannot stop telemetry")
    } else {
        Ok(())
    }
    .and_then(|()| collect(target, &mut sensors, &mut events));
    if let Err(error) = finished {
        return Err(stopped_early(error, &sensors));
    }
    let truth = target
        .sim
        .as_ref()
        .and_then(|side| lock_sim(&side.sim).take_recording())
        .map(|rec| TruthTrace::from_recording(&rec));
    let pulses = target
        .board
        .counters()
        .context("cannot read the board's counters")?
        .pulses
        .wrapping_sub(pulses0);
    Ok(GaitRun {
        spec: spec.clone(),
        sensors,
        truth,
        pulses,
        events,
        hall,
        hall_mm_per_unit,
        target: target.description.clone(),
    })
}

/// The mean over cycles `from..to` of the swing (max − min) of `x` within each cycle.
pub fn mean_cycle_swing(t: &[f64], x: &[f64], period_s: f64, from: u16, to: u16) -> f64 {
    let swings: Vec<f64> = (from..to)
        .filter_map(|c| {
            let (a, b) = (f64::from(c) * period_s, f64::from(c + 1) * period_s);
            stats::min_max(
                t.iter()
                    .zip(x)
                    .filter(|(ti, _)| **ti >= a && **ti < b)
                    .map(|(_, v)| *v),
            )
            .map(|(lo, hi)| hi - lo)
        })
        .collect();
    stats::mean(&swings)
}

/// Linear interpolation of a sampled series at `at` (clamped to the ends).
pub fn sample_at(t: &[f64], x: &[f64], at: f64) -> f64 {
    let pairs: Vec<(f64, f64)> = t.iter().copied().zip(x.iter().copied()).collect();
    match pairs.iter().position(|&(ti, _)| ti >= at) {
        None => pairs.last().map(|p| p.1).unwrap_or(f64::NAN),
        Some(0) => pairs.first().map(|p| p.1).unwrap_or(f64::NAN),
        Some(i) => {
            let (t0, x0) = pairs[i - 1];
            let (t1, x1) = pairs[i];
            if t1 > t0 {
                x0 + (x1 - x0) * (at - t0) / (t1 - t0)
            } else {
                x1
            }
        }
    }
}

/// The figures of a gait run.
#[derive(Debug, Clone)]
pub struct GaitSummary {
    /// δ per segment from the ground truth: length swing per cycle (mm).
    pub delta_truth_mm: Vec<f64>,
    /// Mean of `delta_truth_mm`.
    pub delta_truth_mean_mm: f64,
    /// Radius swing per segment from the ground truth (mm).
    pub radius_swing_truth_mm: Vec<f64>,
    /// Hall deflection swing per segment (units of V^(−1/3)).
    pub delta_hall: Vec<f64>,
    /// Hall-derived radius swing per segment (mm, emulator scale).
    pub radius_swing_hall_mm: Vec<f64>,
    /// Body displacement over the measured cycles (mm, ground truth).
    pub distance_mm: f64,
    /// Body displacement over the whole run (mm).
    pub distance_total_mm: f64,
    /// Measured speed over the measured cycles (mm/s).
    pub speed_measured_mm_s: f64,
    /// Eq. 6: δ·N_w·l_w·f with the run's δ (mm/s).
    pub speed_theory_mm_s: f64,
    /// Energy drawn during the whole run (J, ground truth).
    pub energy_j: f64,
    /// Energy per pulse (J).
    pub energy_per_pulse_j: f64,
    /// Pulses started.
    pub pulses: u32,
    /// Hottest coil (°C).
    pub peak_coil_c: f64,
    /// Hottest mesh contact (°C).
    pub peak_mesh_c: f64,
    /// Measured window (s since the start).
    pub window_s: (f64, f64),
}

impl GaitRun {
    /// The summary figures.
    pub fn summary(&self) -> GaitSummary {
        let spec = &self.spec;
        let period_s = f64::from(spec.gait.period_ms) / 1000.0;
        let (from, to) = (spec.settle_cycles, spec.cycles());
        let window_s = (f64::from(from) * period_s, f64::from(to) * period_s);
        let n = usize::from(spec.gait.segments);
        let sensors = &self.sensors;
        let delta_hall: Vec<f64> = (0..self.hall.len())
            .map(|i| {
                let law = self.hall[i];
                let x: Vec<f64> = sensors
                    .counts
                    .iter()
                    .map(|c| {
                        c.get(i)
                            .map(|&v| law.deflection(f64::from(v)))
                            .unwrap_or(f64::NAN)
                    })
                    .collect();
                mean_cycle_swing(&sensors.t_s, &x, period_s, from, to)
            })
            .collect();
        let radius_swing_hall_mm = delta_hall
            .iter()
            .map(|d| self.hall_mm_per_unit.map(|k| d * k).unwrap_or(f64::NAN))
            .collect();
        let mut summary = GaitSummary {
            delta_truth_mm: vec![f64::NAN; n],
            delta_truth_mean_mm: f64::NAN,
            radius_swing_truth_mm: vec![f64::NAN; n],
            delta_hall,
            radius_swing_hall_mm,
            distance_mm: f64::NAN,
            distance_total_mm: f64::NAN,
            speed_measured_mm_s: f64::NAN,
            speed_theory_mm_s: f64::NAN,
            energy_j: f64::NAN,
            energy_per_pulse_j: f64::NAN,
            pulses: self.pulses,
            peak_coil_c: f64::NAN,
            peak_mesh_c: f64::NAN,
            window_s,
        };
        if let Some(truth) = &self.truth {
            for i in 0..n {
                let l = TruthTrace::column(&truth.lengths_m, i);
                summary.delta_truth_mm[i] =
                    1000.0 * mean_cycle_swing(&truth.t_s, &l, period_s, from, to);
                let r = TruthTrace::column(&truth.radii_m, i);
                summary.radius_swing_truth_mm[i] =
                    1000.0 * mean_cycle_swing(&truth.t_s, &r, period_s, from, to);
            }
            summary.delta_truth_mean_mm = stats::mean(&summary.delta_truth_mm);
            let x0 = sample_at(&truth.t_s, &truth.body_m, window_s.0);
            let x1 = sample_at(&truth.t_s, &truth.body_m, window_s.1);
            summary.distance_mm = 1000.0 * (x1 - x0);
            summary.distance_total_mm = 1000.0
                * (truth.body_m.last().copied().unwrap_or(f64::NAN)
                    - truth.body_m.first().copied().unwrap_or(f64::NAN));
            summary.speed_measured_mm_s = summary.distance_mm / (window_s.1 - window_s.0);
            summary.speed_theory_mm_s = summary.delta_truth_mean_mm
                * f64::from(spec.gait.waves)
                * f64::from(spec.gait.wave_length)
                * spec.frequency_hz();
            summary.energy_j = truth.energy_j.last().copied().unwrap_or(f64::NAN);
            if self.pulses > 0 {
                summary.energy_per_pulse_j = summary.energy_j / f64::from(self.pulses);
            }
            summary.peak_coil_c = truth.peak_wire_c;
            summary.peak_mesh_c = truth.peak_mesh_c;
        }
        summary
    }

    /// The telemetry as a table: time, channels on, and each hall sensor's counts and δ.
    pub fn sensors_csv(&self) -> Csv {
        let n = self.hall.len();
        let mut header = vec![
            "t_s".to_string(),
            "channels_on_count".to_string(),
            "channels_on_mask".to_string(),
        ];
        header.extend((0..n).map(|i| format!("hall{i}_counts")));
        header.extend((0..n).map(|i| format!("hall{i}_delta")));
        let mut csv = Csv::new(&header);
        for (k, t) in self.sensors.t_s.iter().enumerate() {
            let counts = &self.sensors.counts[k];
            let mask = self.sensors.on.get(k).copied().unwrap_or(0);
            let mut row = vec![*t, f64::from(mask.count_ones()), f64::from(mask)];
            row.extend((0..n).map(|i| counts.get(i).map(|&c| f64::from(c)).unwrap_or(f64::NAN)));
            row.extend((0..n).map(|i| {
                counts
                    .get(i)
                    .map(|&c| self.hall[i].deflection(f64::from(c)))
                    .unwrap_or(f64::NAN)
            }));
            csv.push(&row);
        }
        csv
    }

    /// Writes the CSV files and plots under names starting with `stem`; `figs` names the
    /// paper's figures for the lengths and motion plots, e.g. ("fig14", "fig15").
    pub fn write(&self, out: &Output, stem: &str, figs: (&str, &str)) -> Result<()> {
        let n = self.hall.len();
        out.csv(&format!("{stem}_sensors"), &self.sensors_csv())?;

        let segs = usize::from(self.spec.gait.segments);
        let lengths_title = format!("Segment lengths, {} ({})", self.spec.label, figs.0);
        let motion_title = format!("Displacement, {} ({})", self.spec.label, figs.1);
        if let Some(truth) = &self.truth {
            let mut header = vec![
                "t_s".to_string(),
                "body_mm".to_string(),
                "energy_j".to_string(),
            ];
            for i in 0..segs {
                header.extend([
                    format!("length{i}_mm"),
                    format!("radius{i}_mm"),
                    format!("temperature{i}_c"),
                    format!("martensite{i}"),
                ]);
            }
            let mut csv = Csv::new(&header);
            for k in 0..truth.t_s.len() {
                let mut row = vec![truth.t_s[k], truth.body_m[k] * 1000.0, truth.energy_j[k]];
                for i in 0..segs {
                    let get = |rows: &[Vec<f64>]| rows[k].get(i).copied().unwrap_or(f64::NAN);
                    row.extend([
                        get(&truth.lengths_m) * 1000.0,
                        get(&truth.radii_m) * 1000.0,
                        get(&truth.temperatures_c),
                        get(&truth.martensite),
                    ]);
                }
                csv.push(&row);
            }
            out.csv(&format!("{stem}_truth"), &csv)?;

            let mut lengths = Chart::new(lengths_title, "time (s)", "segment length (mm)");
            for i in 0..segs {
                let pts = truth
                    .t_s
                    .iter()
                    .zip(&truth.lengths_m)
                    .map(|(&t, l)| (t, l.get(i).copied().unwrap_or(f64::NAN) * 1000.0));
                lengths = lengths.with(Series::line(format!("segment {}", i + 1), pts.collect()));
            }
            out.plot(&format!("{}_{stem}_segment_lengths", figs.0), &[lengths])?;

            let body: Vec<(f64, f64)> = truth
                .t_s
                .iter()
                .zip(&truth.body_m)
                .map(|(&t, &x)| (t, x * 1000.0))
                .collect();
            let velocity = stats::low_pass(&stats::derivative(&body), 5.0);
            let displacement = Chart::new(motion_title, "time (s)", "displacement (mm)")
                .with(Series::line("body (truth)", body));
            let speed = Chart::new("Velocity (5 Hz low-pass)", "time (s)", "velocity (mm/s)")
                .with(Series::line("body (truth)", velocity));
            out.plot(
                &format!("{}_{stem}_displacement_velocity", figs.1),
                &[displacement, speed],
            )?;
        } else {
            // On a board, the hall deflections stand in for the lengths (no camera here).
            let mut chart = Chart::new(
                format!("Hall deflection, {}", self.spec.label),
                "time (s)",
                "hall δ (V^−1/3)",
            );
            for i in 0..n {
                let pts = self
                    .sensors
                    .t_s
                    .iter()
                    .zip(&self.sensors.counts)
                    .map(|(&t, c)| {
                        (
                            t,
                            c.get(i)
                                .map(|&v| self.hall[i].deflection(f64::from(v)))
                                .unwrap_or(f64::NAN),
                        )
                    });
                chart = chart.with(Series::line(format!("segment {}", i + 1), pts.collect()));
            }
            out.plot(&format!("{}_{stem}_hall_deflection", figs.0), &[chart])?;
        }
        Ok(())
    }
}

/// The summary as JSON.
pub fn summary_json(run: &GaitRun, s: &GaitSummary) -> Value {
    json!({
        "gait": run.spec.label,
        "waves": run.spec.gait.waves,
        "wave_length": run.spec.gait.wave_length,
        "segments": run.spec.gait.segments,
        "period_ms": run.spec.gait.period_ms,
        "pulse_ms": run.spec.gait.pulse_ms,
        "duty": run.spec.gait.duty.fraction(),
        "cycles": run.spec.cycles(),
        "settle_cycles": run.spec.settle_cycles,
        "target": run.target,
        "delta_mm": finite(s.delta_truth_mean_mm),
        "delta_per_segment_mm": s.delta_truth_mm.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "radius_swing_truth_mm": s.radius_swing_truth_mm.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "hall_delta_per_segment": s.delta_hall.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "radius_swing_hall_mm": s.radius_swing_hall_mm.iter().map(|&v| finite(v)).collect::<Vec<_>>(),
        "distance_mm": finite(s.distance_mm),
        "distance_total_mm": finite(s.distance_total_mm),
        "speed_measured_mm_s": finite(s.speed_measured_mm_s),
        "speed_theory_mm_s": finite(s.speed_theory_mm_s),
        "energy_j": finite(s.energy_j),
        "energy_per_pulse_j": finite(s.energy_per_pulse_j),
        "pulses": s.pulses,
        "peak_coil_c": finite(s.peak_coil_c),
        "peak_mesh_c": finite(s.peak_mesh_c),
        "rest_counts": run.sensors.rest,
        "measured_window_s": [s.window_s.0, s.window_s.1],
        "events": summarize_events(&run.events),
    })
}

/// A finite number as JSON, NaN/∞ as null.
pub fn finite(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// The per-segment table: truth beside sensors.
pub fn segment_table(run: &GaitRun, s: &GaitSummary) -> Table {
    let mut table = Table::new(&[
        "segment",
        "δ truth (mm)",
        "Δr truth (mm)",
        "Δr hall (mm)",
        "hall δ (V^-1/3)",
    ]);
    for i in 0..usize::from(run.spec.gait.segments) {
        table.row(&[
            format!("{}", i + 1),
            num(s.delta_truth_mm.get(i).copied().unwrap_or(f64::NAN), 2),
            num(
                s.radius_swing_truth_mm.get(i).copied().unwrap_or(f64::NAN),
                2,
            ),
            num(
                s.radius_swing_hall_mm.get(i).copied().unwrap_or(f64::NAN),
                2,
            ),
            num(s.delta_hall.get(i).copied().unwrap_or(f64::NAN), 4),
        ]);
    }
    table
}

/// Runs `gait`.
pub fn run(ctx: &Context, args: &GaitArgs) -> Result<()> {
    let target = Target::open(&ctx.global, "paper")?;
    let spec = GaitSpec::from_params(&args.gait, &target)?;
    ctx.out
        .note(format!("{}: {}", target.description, spec.describe()));
    let run = run_gait(&target, &spec, &ctx.out, &spec.label)?;
    target.safe_off();
    let s = run.summary();
    let figs = if spec.gait.wave_length >= 2 {
        ("fig16", "fig17")
    } else {
        ("fig14", "fig15")
    };
    run.write(&ctx.out, &spec.label, figs)?;
    if ctx.out.is_json() {
        return ctx.out.json(&summary_json(&run, &s));
    }
    ctx.out
        .say(format!("gait {} on {}", spec.describe(), run.target));
    ctx.out.say(segment_table(&run, &s));
    let mut t = Table::new(&["quantity", "value", "source"]);
    let truth_src = if run.truth.is_some() {
        "ground truth (emulator)"
    } else {
        "n/a on a board (external tracking)"
    };
    t.row(&[
        "δ mean (mm)".to_string(),
        num(s.delta_truth_mean_mm, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        format!(
            "distance over t = {:.1}–{:.1} s (mm)",
            s.window_s.0, s.window_s.1
        ),
        num(s.distance_mm, 1),
        truth_src.to_string(),
    ]);
    t.row(&[
        "measured speed (mm/s)".to_string(),
        num(s.speed_measured_mm_s, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        "eq. 6 speed δ·N_w·l_w·f (mm/s)".to_string(),
        num(s.speed_theory_mm_s, 2),
        "from the run's δ".to_string(),
    ]);
    t.row(&[
        "measured vs eq. 6".to_string(),
        rel_diff(s.speed_measured_mm_s, s.speed_theory_mm_s),
        String::new(),
    ]);
    t.row(&[
        "energy (J)".to_string(),
        num(s.energy_j, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        "pulses".to_string(),
        s.pulses.to_string(),
        "board counters".to_string(),
    ]);
    t.row(&[
        "energy per pulse (J)".to_string(),
        num(s.energy_per_pulse_j, 2),
        truth_src.to_string(),
    ]);
    t.row(&[
        "hottest coil / mesh (°C)".to_string(),
        format!("{} / {}", num(s.peak_coil_c, 0), num(s.peak_mesh_c, 0)),
        truth_src.to_string(),
    ]);
    ctx.out.say(t);
    for e in summarize_events(&run.events) {
        ctx.out.say(format!("event: {e}"));
    }
    ctx.out.say_written();
    Ok(())
}
