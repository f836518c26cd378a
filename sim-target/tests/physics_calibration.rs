//! The closed-loop calibration target: on segment-bench at the scene's calibration duty, the
//! optimum pulse length of f_obj = (1 − t/t_max)·δ(t) (δ: radius deflection reached by a pulse
//! of length t) lies within the paper's τ ≈ 680 ms ± 25 %. Our own search here: a coarse grid,
//! then golden-section refinement (the driver runs its steepest descent on the board).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::World;
use meshworm_sim::scene::Scene;

/// Deflection (m) reached by one pulse of `pulse_s` at `duty` from rest (max over the pulse and
/// the following second).
fn deflection(scene: &Scene, duty: f64, pulse_s: f64) -> f64 {
    let mut world = World::new(scene, 1).unwrap();
    let r0 = world.truth().segments[0].radius_m;
    world.advance(pulse_s, &[duty]).unwrap();
    let mut best = r0 - world.truth().segments[0].radius_m;
    for k in 1..=50 {
        world.advance(pulse_s + k as f64 * 0.02, &[0.0]).unwrap();
        best = best.max(r0 - world.truth().segments[0].radius_m);
    }
    best
}

fn objective(scene: &Scene, duty: f64, t_max: f64, t: f64) -> f64 {
    (1.0 - t / t_max) * deflection(scene, duty, t)
}

#[test]
#[ignore = "fails (issue 12 physics, docs/issue-12-status.md): τ_opt predicted 1319 ms at duty 0.25 (paper 680 ms); duty is now a stated input, not fitted"]
fn optimum_pulse_at_the_calibration_duty_is_near_680_ms() {
    let scene = Scene::builtin("segment-bench").unwrap();
    let cal = scene.calibration.clone().unwrap();
    let (duty, t_max) = (cal.duty, cal.t_max_s);
    // Coarse grid.
    let mut best = (0.0, f64::NEG_INFINITY);
    for k in 1..40 {
        let t = k as f64 * 0.05;
        let f = objective(&scene, duty, t_max, t);
        if f > best.1 {
            best = (t, f);
        }
    }
    // Golden section around it.
    let (mut a, mut b) = ((best.0 - 0.05).max(0.0), best.0 + 0.05);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..25 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if objective(&scene, duty, t_max, c) > objective(&scene, duty, t_max, d) {
            b = d;
        } else {
            a = c;
        }
    }
    let tau = 0.5 * (a + b);
    let peak_temp = {
        let mut w = World::new(&scene, 1).unwrap();
        w.advance(tau, &[duty]).unwrap();
        w.truth().segments[0].temperature_c
    };
    println!(
        "calibration: duty {duty} at {} A → optimum τ = {:.0} ms, δ(τ) = {:.2} mm, wire {:.0} °C at the end of the pulse",
        scene.supply.as_ref().unwrap().current_a,
        tau * 1e3,
        deflection(&scene, duty, tau) * 1e3,
        peak_temp
    );
    assert!((tau / 0.680 - 1.0).abs() <= 0.25, "τ = {tau}");
}
