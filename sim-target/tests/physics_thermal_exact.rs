//! The thermal-only case against its exact exponential solution between switches.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::numerics::{Method, accuracy::run_sweep};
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
fn sweep_against_exact_is_exact_for_the_exponential_method_and_not_for_rk4() {
    let scene = Scene::builtin("thermal-only").unwrap();
    let exp = run_sweep(&scene, Method::Exponential, &[1e-4, 1e-3, 1e-2, 1e-1], 3.0).unwrap();
    for row in &exp {
        assert_eq!(row.reference, "exact");
        assert!(row.stable);
        // At steps ≤ 1 ms the grid values are step ends: exact to rounding. Coarser steps add
        // linear interpolation between step ends on the 1 kHz grid.
        if row.step_s <= 1e-3 {
            assert!(row.linf_error < 1e-10, "{row:?}");
        }
        assert!(row.final_error < 1e-10, "{row:?}");
    }
    let rk4 = run_sweep(&scene, Method::Rk4, &[1e-3, 1e-2], 3.0).unwrap();
    assert!(rk4[1].final_error > rk4[0].final_error);
    assert!(rk4[1].final_error > 1e-12);
}
