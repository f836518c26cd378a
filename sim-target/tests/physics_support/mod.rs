//! Shared helpers of the physics tests: gait figures from the test-only schedule.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    missing_docs
)]

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

/// Figures of a gait run.
#[derive(Debug, Clone)]
pub struct GaitFigures {
    /// Mean (over segments and measured cycles) of max − min segment length per cycle (m).
    pub delta_m: f64,
    /// Mean head speed over the measured cycles (m/s).
    pub speed_m_s: f64,
    /// Eq. 6 speed for the simulated δ (m/s).
    pub eq6_m_s: f64,
    /// Electrical energy per pulse (J).
    pub energy_per_pulse_j: f64,
    /// Peak wire temperature (°C).
    pub peak_wire_c: f64,
    /// Peak mesh temperature (°C).
    pub peak_mesh_c: f64,
    /// Largest relative deviation of Σ lᵢ from the tendon length.
    pub tendon_dev: f64,
    /// Relative energy-balance residual at the end.
    pub energy_residual: f64,
}

pub fn gait_figures(
    scene: &Scene,
    sched: &GaitSchedule,
    cycles: usize,
    measured: usize,
) -> GaitFigures {
    let mut world = World::new(scene, 7).unwrap();
    let n = world.channels();
    let tendon0 = world.truth().tendon_length_m;
    let warm = cycles - measured;
    let period = sched.period_s;
    // Warm-up.
    sched
        .run(&mut world, warm as f64 * period, 0.01, |_| {})
        .unwrap();
    let t_start = world.truth();
    let mut mins = vec![vec![f64::INFINITY; n]; measured];
    let mut maxs = vec![vec![f64::NEG_INFINITY; n]; measured];
    let mut peak_wire = f64::NEG_INFINITY;
    let mut dev = 0.0_f64;
    let t0 = world.time();
    sched
        .run(&mut world, measured as f64 * period, 0.01, |w| {
            let tr = w.truth();
            let c = (((w.time() - t0) / period) - 1e-9).floor().max(0.0) as usize;
            let c = c.min(measured - 1);
            for (i, s) in tr.segments.iter().enumerate() {
                mins[c][i] = mins[c][i].min(s.length_m);
                maxs[c][i] = maxs[c][i].max(s.length_m);
                peak_wire = peak_wire.max(s.temperature_c);
            }
            dev = dev.max(((tr.tendon_length_m - tendon0) / tendon0).abs());
        })
        .unwrap();
    let t_end = world.truth();
    let mut sum = 0.0;
    for c in 0..measured {
        for i in 0..n {
            sum += maxs[c][i] - mins[c][i];
        }
    }
    let delta = sum / (measured * n) as f64;
    let span = t_end.time_s - t_start.time_s;
    let speed = (t_end.body_position_m - t_start.body_position_m) / span;
    let pulses_per_cycle = (sched.segments * sched.wave_length * sched.waves) as f64;
    let energy_per_pulse =
        (t_end.energy_j - t_start.energy_j) / (measured as f64 * pulses_per_cycle);
    let b = world.energy_balance();
    GaitFigures {
        delta_m: delta,
        speed_m_s: speed,
        eq6_m_s: delta * sched.waves as f64 * sched.wave_length as f64 / period,
        energy_per_pulse_j: energy_per_pulse,
        peak_wire_c: peak_wire,
        peak_mesh_c: t_end.mesh_temperature_max_c,
        tendon_dev: dev,
        energy_residual: b.residual_j() / b.input_j.max(1e-30),
    }
}
