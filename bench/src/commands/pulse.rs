//! `pulse`: one pulse on one channel and the hall deflection response over time.
//!
//! The bench reads the hall sensor at rest (δ0 of the paper's law δ = V^(−1/3) − δ0), starts
//! the pulse, and records the sensor through telemetry in device time (the board's own
//! timestamps), plus the ground truth (radius, coil temperature, phase, energy) on the
//! emulator.

use std::time::Duration;

use anyhow::{Context as _, Result, bail};
use meshworm_protocol::{Duty, SensorWindow, Subscription};
use meshworm_sim::link::lock_sim;
use serde_json::{Value, json};

use super::Context;
use super::gait::{duty_from_fraction, duty_text, finite, hall_laws};
use crate::cli::{DriveArgs, PulseArgs};
use crate::hall::HallLaw;
use crate::output::partial::keep_on_error;
use crate::output::table::num;
use crate::output::{Csv, Output, Table};
use crate::target::{Target, TelemetryDrain, check_samples, summarize_events};
use crate::{bail_usage, usage::usage};

/// The full-duty coil current (A) of a target: `--full-scale-ma` when given, else the scene's
/// supply on the emulator, else the drive current the board is provisioned for (its
/// `Provisioning`; 0 there means the board does not say).
pub fn full_scale_a(target: &Target, full_scale_ma: Option<f64>) -> Option<f64> {
    full_scale_ma.map(|ma| ma / 1000.0).or_else(|| {
        target
            .scene()
            .and_then(|s| s.supply.as_ref())
            .map(|s| s.current_a)
            .or_else(|| {
                let ma = target.board.provisioning().drive_current_ma;
                (ma > 0).then(|| f64::from(ma) / 1000.0)
            })
    })
}

/// The duty that drives `current_a` worth of Joule heating from a supply regulated at
/// `full_a` with the gate fully on: P = duty·I_full²·R = I²·R ⇒ duty = (I/I_full)².
pub fn duty_for_current(current_a: f64, full_a: f64) -> Result<Duty> {
    if !(current_a.is_finite() && current_a > 0.0) {
        bail!("--current-ma must be > 0, got {} mA", current_a * 1000.0);
    }
    if !(full_a.is_finite() && full_a > 0.0) {
        bail!(
            "the full-duty current must be > 0, got {} mA",
            full_a * 1000.0
        );
    }
    if current_a > full_a * (1.0 + 1e-9) {
        bail!(
            "{:.0} mA is more than the supply's {:.0} mA with the gate fully on",
            current_a * 1000.0,
            full_a * 1000.0
        );
    }
    duty_from_fraction(((current_a / full_a).powi(2)).min(1.0))
}

/// The drive of a pulse from `--duty` / `--current-ma`.
pub fn drive_duty(target: &Target, drive: &DriveArgs, full_scale_ma: Option<f64>) -> Result<Duty> {
    match (drive.duty, drive.current_ma) {
        (Some(d), None) => duty_from_fraction(d),
        (None, Some(ma)) => {
            let full = full_scale_a(target, full_scale_ma).ok_or_else(|| {
                usage(
                    "--current-ma needs --full-scale-ma: this board does not report its coil current at full duty",
                )
            })?;
            duty_for_current(ma / 1000.0, full).map_err(|e| usage(e.to_string()))
        }
        (None, None) => bail_usage!("give a drive level: --duty D (0–1] or --current-ma I"),
        (Some(_), Some(_)) => bail_usage!("give --duty or --current-ma, not both"),
    }
}

/// The longest pulse (ms) at `duty` that the board's I²t heat account allows from a cold
/// channel, keeping `margin` (a fraction) of the budget for heat left from earlier pulses.
///
/// The firmware's account integrates the drive level (linear in duty for PWM on a
/// current-regulated supply; a square-law board counts less, so this bound is safe for both)
/// and leaks with time constant `heat_tau_ms`: after `t` ms at duty `d` from cold it holds
/// `d·τ·(1 − e^(−t/τ))`. Infinite when the steady state `d·τ` stays inside the budget.
pub fn heat_limited_ms(duty: f64, budget_ms: f64, heat_tau_ms: f64, margin: f64) -> f64 {
    let budget = budget_ms * (1.0 - margin.clamp(0.0, 1.0));
    let steady = duty * heat_tau_ms;
    if duty <= 0.0 || steady <= budget {
        f64::INFINITY
    } else {
        -heat_tau_ms * (1.0 - budget / steady).ln()
    }
}

/// The board's heat time constant (ms): the scene's override on the emulator, else the
/// firmware default of docs/architecture.md (1000 ms, the 100 µm wire's cooling constant).
pub fn heat_tau_ms(target: &Target) -> f64 {
    target
        .scene()
        .and_then(|s| s.board.heat_tau_ms)
        .map_or(1000.0, f64::from)
}

/// One pulse to apply and record.
#[derive(Debug, Clone)]
pub struct PulseSpec {
    /// Channel (and hall sensor).
    pub channel: u8,
    /// On-time (ms).
    pub ms: u16,
    /// Drive.
    pub duty: Duty,
    /// Recording length from the pulse start (ms).
    pub record_ms: u32,
    /// Sampling period (ms).
    pub sample_ms: u16,
}

/// The emulator's ground truth for one segment during a pulse.
#[derive(Debug, Clone, Default)]
pub struct PulseTruth {
    /// Time since the pulse start (s).
    pub t_s: Vec<f64>,
    /// Radius (m).
    pub radius_m: Vec<f64>,
    /// Coil temperature (°C).
    pub temperature_c: Vec<f64>,
    /// Martensite fraction.
    pub martensite: Vec<f64>,
    /// Energy drawn since the start (J).
    pub energy_j: Vec<f64>,
    /// Mesh temperature at this segment's coil contact (°C; ambient if not modelled).
    pub mesh_temperature_c: Vec<f64>,
    /// Hottest wire over the run (°C): the physics' own running maximum (a pulse's peak falls
    /// between samples).
    pub peak_wire_c: f64,
    /// Hottest mesh contact over the run (°C), likewise.
    pub peak_mesh_c: f64,
}

/// A recorded pulse.
#[derive(Debug, Clone)]
pub struct PulseRun {
    /// What was applied.
    pub spec: PulseSpec,
    /// Sensor sample times since the pulse start (s).
    pub t_s: Vec<f64>,
    /// Raw hall readings.
    pub counts: Vec<u16>,
    /// Channel-on bit mask (bit i = channel i on) of each telemetry frame.
    pub channels_on_mask: Vec<u32>,
    /// The hall law (δ0 at rest).
    pub hall: HallLaw,
    /// mm of radius per hall unit (emulator scale).
    pub hall_mm_per_unit: Option<f64>,
    /// Ground truth (emulator).
    pub truth: Option<PulseTruth>,
    /// Events during the run (interlock trips …).
    pub events: Vec<meshworm_driver::Event>,
}

/// Applies and records one pulse on `target`.
pub fn run_pulse(target: &Target, spec: &PulseSpec) -> Result<PulseRun> {
    let info = target.info();
    check_channel(spec.channel, info.channels, info.adc_channels)?;
    if spec.sample_ms == 0 {
        bail_usage!("--sample-ms must be > 0");
    }
    check_samples(spec.record_ms, spec.sample_ms, "--record-ms", "--sample-ms")?;
    target.purpose.set(format!(
        "pulse {} ms at duty {} on channel {}, recorded {} ms every {} ms",
        spec.ms, spec.duty, spec.channel, spec.record_ms, spec.sample_ms
    ));
    let rest = target
        .board
        .read_sensors(spec.channel, 1)
        .context("cannot read the hall sensor")?;
    let ts0 = rest.timestamp_ms;
    let (laws, hall_mm_per_unit) = hall_laws(target, rest.counts.as_slice());
    let hall = laws
        .first()
        .copied()
        .unwrap_or_else(|| HallLaw::new(info.adc_bits, 0.0));
    target
        .board
        .subscribe(&Subscription {
            period_ms: spec.sample_ms,
            sensors: SensorWindow {
                first: spec.channel,
                count: 1,
            },
            channels_first: 0,
        })
        .context("cannot subscribe to telemetry")?;
    let _ = target.board.take_telemetry();
    let _ = target.board.take_events();
    let mut drain = TelemetryDrain::new(target);
    if let Some(side) = &target.sim {
        lock_sim(&side.sim).start_recording(Duration::from_millis(u64::from(spec.sample_ms)));
    }
    let start_ms = ts0;
    target
        .board
        .pulse(
            spec.channel,
            Duration::from_millis(u64::from(spec.ms)),
            spec.duty,
        )
        .with_context(|| {
            format!(
                "the board refused a {} ms pulse at duty {} on channel {}",
                spec.ms,
                duty_text(spec.duty),
                spec.channel
            )
        })?;
    let mut t_s = Vec::new();
    let mut counts = Vec::new();
    let mut channels_on_mask = Vec::new();
    let mut collect = |frames: Vec<meshworm_protocol::Telemetry>| {
        for frame in frames {
            if let Some(&c) = frame.counts.as_slice().first() {
                t_s.push(f64::from(frame.timestamp_ms.wrapping_sub(start_ms)) / 1000.0);
                counts.push(c);
                channels_on_mask.push(frame.channels_on);
            }
        }
    };
    // Drained every 100 ms of device time, so the driver's ring never overflows.
    let recorded = target
        .wait(
            Duration::from_millis(u64::from(spec.record_ms)),
            Duration::from_millis(100),
            |t| {
                collect(drain.take(t)?);
                Ok(())
            },
        )
        .and_then(|()| target.board.unsubscribe().context("cannot stop telemetry"))
        .and_then(|()| {
            collect(drain.take(target)?);
            Ok(())
        });
    // A board lost (or Ctrl-C) midway: the hall readings received so far are kept.
    keep_on_error(
        recorded,
        &format!("pulse_ch{}_sensor", spec.channel),
        || {
            let mut csv = Csv::new(&["t_s", "hall_counts", "hall_delta", "channels_on_mask"]);
            for ((t, &c), &mask) in t_s.iter().zip(&counts).zip(&channels_on_mask) {
                csv.push(&[
                    *t,
                    f64::from(c),
                    hall.deflection(f64::from(c)),
                    f64::from(mask),
                ]);
            }
            (csv, t_s.len(), t_s.last().copied())
        },
    )?;
    let events = target.board.take_events();
    let ch = usize::from(spec.channel);
    let truth = target
        .sim
        .as_ref()
        .and_then(|side| lock_sim(&side.sim).take_recording())
        .map(|rec| {
            let mut truth = PulseTruth::default();
            let (t0, e0) = rec
                .samples
                .first()
                .map(|s| (s.truth.time_s, s.truth.energy_j))
                .unwrap_or((0.0, 0.0));
            for sample in &rec.samples {
                let seg = sample.truth.segments.get(ch);
                truth.t_s.push(sample.truth.time_s - t0);
                truth
                    .radius_m
                    .push(seg.map(|s| s.radius_m).unwrap_or(f64::NAN));
                truth
                    .temperature_c
                    .push(seg.map(|s| s.temperature_c).unwrap_or(f64::NAN));
                truth
                    .martensite
                    .push(seg.map(|s| s.martensite_fraction).unwrap_or(f64::NAN));
                truth.energy_j.push(sample.truth.energy_j - e0);
                truth
                    .mesh_temperature_c
                    .push(seg.map(|s| s.mesh_temperature_c).unwrap_or(f64::NAN));
                truth.peak_wire_c = sample.truth.wire_temperature_max_c;
                truth.peak_mesh_c = sample.truth.mesh_temperature_max_c;
            }
            truth
        });
    Ok(PulseRun {
        spec: spec.clone(),
        t_s,
        counts,
        channels_on_mask,
        hall,
        hall_mm_per_unit,
        truth,
        events,
    })
}

impl PulseRun {
    /// Telemetry frames in which a channel other than the pulsed one was on.
    pub fn other_channels_seen_on(&self) -> usize {
        let own = 1u32.checked_shl(u32::from(self.spec.channel)).unwrap_or(0);
        self.channels_on_mask
            .iter()
            .filter(|&&mask| mask & !own != 0)
            .count()
    }

    /// Hall deflection over time (units of V^(−1/3)).
    pub fn hall_deflection(&self) -> Vec<(f64, f64)> {
        self.t_s
            .iter()
            .zip(&self.counts)
            .map(|(&t, &c)| (t, self.hall.deflection(f64::from(c))))
            .collect()
    }

    /// Radius contraction r0 − r over time (mm): ground truth on the emulator, the hall-derived
    /// figure otherwise (NaN without a scale).
    pub fn contraction_mm(&self) -> Vec<(f64, f64)> {
        match &self.truth {
            Some(truth) => {
                let r0 = truth.radius_m.first().copied().unwrap_or(f64::NAN);
                truth
                    .t_s
                    .iter()
                    .zip(&truth.radius_m)
                    .map(|(&t, &r)| (t, (r0 - r) * 1000.0))
                    .collect()
            }
            None => {
                let k = self.hall_mm_per_unit.unwrap_or(f64::NAN);
                self.hall_deflection()
                    .into_iter()
                    .map(|(t, d)| (t, d * k))
                    .collect()
            }
        }
    }

    /// Radius over time (mm), ground truth.
    pub fn radius_mm(&self) -> Vec<(f64, f64)> {
        self.truth
            .as_ref()
            .map(|t| {
                t.t_s
                    .iter()
                    .zip(&t.radius_m)
                    .map(|(&t, &r)| (t, r * 1000.0))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Energy drawn by time `at` (J, ground truth), NaN without truth.
    pub fn energy_by(&self, at: f64) -> f64 {
        match &self.truth {
            Some(t) if at.is_finite() => super::gait::sample_at(&t.t_s, &t.energy_j, at),
            _ => f64::NAN,
        }
    }

    /// Total energy drawn (J).
    pub fn energy_total(&self) -> f64 {
        self.truth
            .as_ref()
            .and_then(|t| t.energy_j.last().copied())
            .unwrap_or(f64::NAN)
    }

    /// Peak contraction (mm) and when (s).
    pub fn peak(&self) -> (f64, f64) {
        self.contraction_mm()
            .into_iter()
            .filter(|p| p.1.is_finite())
            .fold((f64::NAN, f64::NAN), |(best, at), (t, v)| {
                if best.is_nan() || v > best {
                    (v, t)
                } else {
                    (best, at)
                }
            })
    }

    /// Hottest coil temperature (°C), from the physics' running maximum.
    pub fn peak_temperature(&self) -> f64 {
        self.truth.as_ref().map_or(f64::NAN, |t| t.peak_wire_c)
    }

    /// Hottest mesh contact (°C), from the physics' running maximum.
    pub fn peak_mesh_temperature(&self) -> f64 {
        self.truth.as_ref().map_or(f64::NAN, |t| t.peak_mesh_c)
    }

    /// Writes `stem.csv` (sensor and truth series).
    pub fn write_csv(&self, out: &Output, stem: &str) -> Result<()> {
        let mut csv = Csv::new(&["t_s", "hall_counts", "hall_delta"]);
        for (t, &c) in self.t_s.iter().zip(&self.counts) {
            csv.push(&[*t, f64::from(c), self.hall.deflection(f64::from(c))]);
        }
        out.csv(&format!("{stem}_sensor"), &csv)?;
        if let Some(truth) = &self.truth {
            let mut csv = Csv::new(&[
                "t_s",
                "radius_mm",
                "temperature_c",
                "martensite",
                "energy_j",
                "mesh_temperature_c",
            ]);
            for k in 0..truth.t_s.len() {
                csv.push(&[
                    truth.t_s[k],
                    truth.radius_m[k] * 1000.0,
                    truth.temperature_c[k],
                    truth.martensite[k],
                    truth.energy_j[k],
                    truth.mesh_temperature_c[k],
                ]);
            }
            out.csv(&format!("{stem}_truth"), &csv)?;
        }
        Ok(())
    }
}

/// Checks a channel number against the board (MOSFETs and hall sensors): a usage error.
pub fn check_channel(channel: u8, channels: u8, sensors: u8) -> Result<()> {
    if channel >= channels || channel >= sensors {
        let last = channels.min(sensors).saturating_sub(1);
        bail_usage!(
            "--channel {channel}: the board has {} channel(s) with hall sensors (0 to {last})",
            channels.min(sensors)
        );
    }
    Ok(())
}

/// The record as JSON.
pub fn pulse_json(run: &PulseRun) -> Value {
    let (peak, at) = run.peak();
    let hall = run.hall_deflection();
    let hall_peak = hall
        .iter()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold(f64::NAN, f64::max);
    json!({
        "channel": run.spec.channel,
        "pulse_ms": run.spec.ms,
        "duty": run.spec.duty.fraction(),
        "samples": run.t_s.len(),
        "rest_counts": run.counts.first(),
        "hall_delta_peak": finite(hall_peak),
        "contraction_peak_mm": finite(peak),
        "contraction_peak_at_s": finite(at),
        "energy_j": finite(run.energy_total()),
        "peak_coil_c": finite(run.peak_temperature()),
        "peak_mesh_c": finite(run.peak_mesh_temperature()),
        "other_channels_seen_on": run.other_channels_seen_on(),
        "events": summarize_events(&run.events),
    })
}

/// Runs `pulse`.
pub fn run(ctx: &Context, args: &PulseArgs) -> Result<()> {
    let target = Target::open(&ctx.global, "paper")?;
    let duty = drive_duty(&target, &args.drive, args.full_scale_ma)?;
    let spec = PulseSpec {
        channel: args.channel,
        ms: args.ms,
        duty,
        record_ms: args.record_ms.unwrap_or(u32::from(args.ms) + 3000),
        sample_ms: args.sample_ms,
    };
    ctx.out.note(format!(
        "{}: {} ms pulse at duty {} on channel {}",
        target.description,
        spec.ms,
        duty_text(duty),
        spec.channel
    ));
    let run = run_pulse(&target, &spec)?;
    target.safe_off();
    run.write_csv(&ctx.out, "pulse")?;
    ctx.out.figure(
        "pulse_response",
        &crate::output::figures::pulse_response(&run),
    )?;
    if ctx.out.is_json() {
        return ctx.out.json(&pulse_json(&run));
    }
    let (peak, at) = run.peak();
    let hall_peak = run
        .hall_deflection()
        .iter()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold(f64::NAN, f64::max);
    let mut t = Table::new(&["quantity", "value"]);
    t.row(&["target".to_string(), target.description.clone()]);
    t.row(&[
        "pulse".to_string(),
        format!(
            "{} ms at duty {} on channel {}",
            spec.ms,
            duty_text(duty),
            spec.channel
        ),
    ]);
    t.row(&["samples".to_string(), run.t_s.len().to_string()]);
    t.row(&["peak hall δ (V^-1/3 units)".to_string(), num(hall_peak, 4)]);
    t.row(&["peak contraction (mm)".to_string(), num(peak, 2)]);
    t.row(&["at (s)".to_string(), num(at, 3)]);
    t.row(&["energy (J)".to_string(), num(run.energy_total(), 3)]);
    t.row(&[
        "hottest coil (°C)".to_string(),
        num(run.peak_temperature(), 1),
    ]);
    ctx.out.say(t);
    for e in summarize_events(&run.events) {
        ctx.out.say(format!("event: {e}"));
    }
    ctx.out.say_written();
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn current_to_duty_is_equal_joule_power() {
        assert_eq!(duty_for_current(0.2, 0.4).unwrap().permille(), 250);
        assert_eq!(duty_for_current(0.4, 0.4).unwrap(), Duty::FULL);
        assert!(duty_for_current(0.5, 0.4).is_err());
        assert!(duty_for_current(0.0, 0.4).is_err());
        assert!(duty_for_current(f64::NAN, 0.4).is_err());
    }

    #[test]
    fn heat_limit_follows_the_leaky_account() {
        // full duty, τ = 1000 ms, budget 200 ms: 1000·(1 − e^(−t/1000)) = 200 ⇒ t ≈ 223 ms
        let t = heat_limited_ms(1.0, 200.0, 1000.0, 0.0);
        assert!((t - 223.1).abs() < 0.5, "{t}");
        // a duty whose steady state stays inside the budget is never cut
        assert!(heat_limited_ms(0.1, 200.0, 1000.0, 0.0).is_infinite());
        assert!(heat_limited_ms(0.0, 200.0, 1000.0, 0.0).is_infinite());
        // a margin shortens it
        assert!(heat_limited_ms(1.0, 200.0, 1000.0, 0.1) < t);
    }
}
