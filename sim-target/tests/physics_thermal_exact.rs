//! The thermal-only case against its exact exponential solution between switches.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::numerics::Method;
use meshworm_sim::numerics::accuracy::{Drive, Reference, compare, run_coils};
use meshworm_sim::physics::World;
use meshworm_sim::scene::Scene;

/// Irregular on/off schedule (switch instants not on the step grid).
const SWITCHES: &[(f64, f64)] = &[
    (0.0, 1.0),
    (0.2373, 0.0),
    (0.9, 0.35),
    (1.4141, 1.0),
    (1.6, 0.0),
    (3.0, 0.0),
];

#[test]
fn thermal_only_matches_the_exact_solution_at_the_default_step() {
    let scene = Scene::builtin("thermal-only").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    let wire = world.wire().unwrap().clone();
    let mut exact = scene.environment.ambient_c;
    let mut worst = 0.0_f64;
    for pair in SWITCHES.windows(2) {
        let (t0, duty) = pair[0];
        let (t1, _) = pair[1];
        // Sample inside the interval too.
        let mut t = t0;
        while t < t1 - 1e-12 {
            let stop = (t + 0.05).min(t1);
            world.advance(stop, &[duty]).unwrap();
            exact = wire.exact_thermal_only(exact, duty, stop - t);
            let sim = world.truth().segments[0].temperature_c;
            let rel = ((sim - exact) / (exact - scene.environment.ambient_c + 1.0)).abs();
            worst = worst.max(((sim - exact) / exact).abs());
            assert!(rel < 1e-9, "t = {stop}: sim {sim} exact {exact}");
            t = stop;
        }
    }
    println!("thermal-only worst relative error: {worst:e}");
    assert!(worst <= 1e-9);
}

#[test]
fn thermal_only_energy_balance_is_exact() {
    let scene = Scene::builtin("thermal-only").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    world.advance(0.5, &[1.0]).unwrap();
    world.advance(2.0, &[0.0]).unwrap();
    let b = world.energy_balance();
    assert!(b.input_j > 0.0);
    assert!((b.residual_j() / b.input_j).abs() < 1e-10, "{b:?}");
    assert_eq!(b.latent_j, 0.0);
}

#[test]
fn every_tolerance_is_exact_on_the_thermal_only_case_and_rk4_is_not() {
    let scene = Scene::builtin("thermal-only").unwrap();
    let drive = Drive::gait(&scene, 3.0);
    let reference = Reference::build(&scene, &drive).unwrap();
    // the reference itself against the closed form at its own points
    let wire = World::new(&scene, 1).unwrap().wire().unwrap().clone();
    let mut worst = 0.0_f64;
    for k in &reference.run.trajectory.coils[0] {
        let mut t = 0.0;
        let mut temp = scene.environment.ambient_c;
        let mut duty = drive.initial[0];
        for s in drive.switches.iter().filter(|s| s.coil == 0 && s.t <= k.t) {
            temp = wire.exact_thermal_only(temp, duty, s.t - t);
            t = s.t;
            duty = s.duty;
        }
        temp = wire.exact_thermal_only(temp, duty, k.t - t);
        worst = worst.max((k.temperature_c - temp).abs());
    }
    assert!(worst < 1e-9, "reference off the closed form by {worst} K");
    for rtol in [1e-2, 1e-4, 1e-8] {
        let run = run_coils(
            &scene,
            &drive,
            &reference.settings_at(&scene, rtol),
            &|| false,
        )
        .unwrap();
        let e = compare(&run.trajectory, &reference);
        println!(
            "exprb43 rtol {rtol:e}: error {:.2e}, steps {}",
            e.worst(),
            run.counters.steps
        );
        assert!(e.worst() < 1e-10, "{e:?}");
    }
    let mut fixed = reference.settings_at(&scene, 1e-4);
    fixed.method = Method::Rk4;
    fixed.max_step_s = 1e-2;
    let run = run_coils(&scene, &drive, &fixed, &|| false).unwrap();
    let e = compare(&run.trajectory, &reference);
    assert!(e.worst() > 1e-12, "RK4 is not exact: {e:?}");
}
