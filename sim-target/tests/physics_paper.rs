//! Paper figures from the model, driven by the test-only gait schedule applied to the World
//! directly (the firmware-driven versions are the board engineer's `paper_*.rs`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]
mod physics_support;

use meshworm_sim::physics::schedule::GaitSchedule;
use meshworm_sim::scene::Scene;

#[test]
#[ignore = "fails (issue 12 physics, docs/issue-12-status.md): the short wave runs above eq. 6 (7.85 vs 3.78 mm/s)"]
fn short_wave_length_change_speed_and_energy() {
    let scene = Scene::builtin("paper").unwrap();
    let f = physics_support::gait_figures(&scene, &GaitSchedule::short_wave(5, 2.5, 0.2), 20, 10);
    let wire = meshworm_sim::physics::World::new(&scene, 1)
        .unwrap()
        .wire()
        .unwrap()
        .clone();
    println!(
        "short wave: δ = {:.2} mm, speed = {:.2} mm/s, eq. 6 for that δ = {:.2} mm/s ({:.0} % below), \
         energy/pulse = {:.2} J (R_M {:.1} Ω, R_A {:.1} Ω; I²·R·t at 100 Ω = {:.2} J, at 82 Ω = {:.2} J), \
         peak wire {:.0} °C, peak mesh {:.0} °C",
        f.delta_m * 1e3,
        f.speed_m_s * 1e3,
        f.eq6_m_s * 1e3,
        100.0 * (1.0 - f.speed_m_s / f.eq6_m_s),
        f.energy_per_pulse_j,
        wire.resistance_martensite_ohm,
        wire.resistance_austenite_ohm,
        0.16 * 100.0 * 0.2,
        0.16 * 82.0 * 0.2,
        f.peak_wire_c,
        f.peak_mesh_c,
    );
    let paper_delta = 9.98e-3;
    let paper_speed = 3.47e-3;
    assert!(
        (f.delta_m / paper_delta - 1.0).abs() <= 0.15,
        "δ = {}",
        f.delta_m
    );
    assert!(
        f.speed_m_s < f.eq6_m_s,
        "speed {} not below eq. 6 {}",
        f.speed_m_s,
        f.eq6_m_s
    );
    assert!(
        (f.speed_m_s / paper_speed - 1.0).abs() <= 0.15,
        "speed = {}",
        f.speed_m_s
    );
    assert!(
        (f.energy_per_pulse_j / 3.2 - 1.0).abs() <= 0.25,
        "E = {}",
        f.energy_per_pulse_j
    );
    assert!(f.tendon_dev < 1e-9);
}

#[test]
fn long_wave_is_slower_than_short_wave() {
    let scene = Scene::builtin("paper").unwrap();
    let short =
        physics_support::gait_figures(&scene, &GaitSchedule::short_wave(5, 2.5, 0.2), 20, 10);
    let long = physics_support::gait_figures(&scene, &GaitSchedule::long_wave(5, 2.5, 0.2), 20, 10);
    println!(
        "long wave: δ = {:.2} mm, speed = {:.2} mm/s (short {:.2}), peak wire {:.0} °C, peak mesh {:.0} °C",
        long.delta_m * 1e3,
        long.speed_m_s * 1e3,
        short.speed_m_s * 1e3,
        long.peak_wire_c,
        long.peak_mesh_c
    );
    assert!(long.speed_m_s < short.speed_m_s);
}
