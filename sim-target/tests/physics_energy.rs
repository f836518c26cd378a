//! Energy bookkeeping: ∫I²R dt = m·c·ΔT + ∫h·A·(T − T_amb) dt + latent heat, on the paper scene.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

fn residual(scene: &str, sched: GaitSchedule, seconds: f64) -> (f64, f64) {
    let scene = Scene::builtin(scene).unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    sched.run(&mut world, seconds, 0.1, |_| {}).unwrap();
    let b = world.energy_balance();
    println!(
        "{}: {b:?} → residual {:.2e} of input",
        scene.name,
        b.residual_j() / b.input_j
    );
    (b.residual_j() / b.input_j, b.latent_j)
}

#[test]
fn energy_balance_closes_within_a_tenth_of_a_percent_on_paper() {
    // Stop mid-transformation too (after 20 cycles + 0.3 s) so the latent term is non-zero.
    let (rel, latent) = residual("paper", GaitSchedule::short_wave(5, 2.5, 0.2), 50.3);
    assert!(rel.abs() < 1e-3, "{rel}");
    assert!(
        latent.abs() > 1e-3,
        "latent term should be active: {latent}"
    );
}

#[test]
fn energy_balance_closes_on_the_stiff_scene() {
    let (rel, _) = residual("stiff", GaitSchedule::short_wave(5, 2.5, 0.2), 10.3);
    assert!(rel.abs() < 1e-3, "{rel}");
}

#[test]
fn energy_balance_closes_on_switched_pwm() {
    let sched = GaitSchedule {
        duty: 0.5,
        ..GaitSchedule::short_wave(5, 2.5, 0.4)
    };
    let (rel, _) = residual("pwm-switched", sched, 10.3);
    assert!(rel.abs() < 1e-3, "{rel}");
}
