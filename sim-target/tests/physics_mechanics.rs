//! Mechanics: the Schur-complement Newton step equals a dense nalgebra LU solve of the KKT
//! system; tendons hold Σ lᵢ; the profile follows eqs. 3–5; hysteresis is continuous.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

#[test]
fn schur_newton_step_matches_dense_lu() {
    let scene = Scene::builtin("paper").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    GaitSchedule::short_wave(5, 2.5, 0.2)
        .run(&mut world, 3.1, 0.1, |_| {})
        .unwrap();
    let xis: Vec<f64> = world
        .truth()
        .segments
        .iter()
        .map(|s| s.martensite_fraction)
        .collect();
    let mut mech = world.mechanics().unwrap().clone();
    // Perturb away from equilibrium so the step is non-trivial.
    for (i, r) in mech.radii.iter_mut().enumerate() {
        *r += 1e-4 * (i as f64 - 2.0);
    }
    mech.tension_n += 0.01;
    let (k, rhs) = mech.kkt(&xis).unwrap();
    let dense = k.lu().solve(&rhs).unwrap();
    let schur = mech.newton_increment(&xis).unwrap();
    for (a, b) in dense.iter().zip(&schur) {
        assert!((a - b).abs() <= 1e-9 * (a.abs() + 1e-12), "{a} vs {b}");
    }
}

#[test]
fn tendon_length_is_held_to_1e9_and_profile_matches_eq2() {
    let scene = Scene::builtin("paper").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    let l0 = world.truth().tendon_length_m;
    let mut worst = 0.0_f64;
    GaitSchedule::short_wave(5, 2.5, 0.2)
        .run(&mut world, 10.0, 0.005, |w| {
            worst = worst.max(((w.truth().tendon_length_m - l0) / l0).abs());
        })
        .unwrap();
    println!("Σl relative deviation over 10 s: {worst:e}");
    assert!(worst < 1e-9);
    // A uniform segment's rhombus rows add up to its eq. 2 length.
    let mech = world.mechanics().unwrap();
    let m = &mech.model;
    let r = m.rest_radius_m;
    let e = m.side_m;
    let chord = 2.0 * r * (m.theta / 2.0).sin();
    let rows = m.rows;
    let z = rows * (e * e - chord * chord).sqrt();
    assert!((z - m.length(r).unwrap()).abs() < 1e-12);
    let profile = world.body_profile().unwrap();
    assert_eq!(profile.len(), 5 * rows.round() as usize + 1);
}

#[test]
fn kinematic_guards_clamp_rounding_and_report_real_violations() {
    let scene = Scene::builtin("paper").unwrap();
    let world = World::new(&scene, 1).unwrap();
    let m = &world.mechanics().unwrap().model;
    let r_max = m.max_radius();
    assert_eq!(m.length(r_max * (1.0 + 1e-15)).unwrap(), 0.0);
    assert!(m.length(r_max * 1.01).is_err());
    assert!(m.radius(m.fibre_length() * 1.01).is_err());
}

#[test]
fn hysteresis_is_continuous_through_minor_loops() {
    // Heat into the band, cool a little, re-heat: ξ never jumps.
    let scene = Scene::builtin("segment-bench").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    let mut last = 1.0;
    let mut max_jump = 0.0_f64;
    let mut t = 0.0;
    let plan: &[(f64, f64)] = &[
        (0.16, 1.0),
        (0.3, 0.0),
        (0.34, 1.0),
        (1.2, 0.0),
        (1.25, 1.0),
        (4.0, 0.0),
        (4.2, 1.0),
        (6.0, 0.0),
    ];
    for &(until, duty) in plan {
        while t < until - 1e-12 {
            t = (t + 1e-3).min(until);
            world.advance(t, &[duty]).unwrap();
            let xi = world.truth().segments[0].martensite_fraction;
            max_jump = max_jump.max((xi - last).abs());
            last = xi;
        }
    }
    println!("largest ξ change per ms: {max_jump}");
    assert!(max_jump < 0.1, "{max_jump}");
}

#[test]
fn switched_pwm_agrees_with_averaged_pwm() {
    let run = |name: &str| {
        let scene = Scene::builtin(name).unwrap();
        let mut world = World::new(&scene, 1).unwrap();
        world.advance(0.6, &[0.5, 0.0, 0.0, 0.0, 0.0]).unwrap();
        world.advance(1.5, &[0.0; 5]).unwrap();
        let t = world.truth();
        (t.segments[0].temperature_c, t.energy_j)
    };
    let (ta, ea) = run("paper");
    let (ts, es) = run("pwm-switched");
    println!("averaged {ta:.3} °C {ea:.4} J | switched {ts:.3} °C {es:.4} J");
    assert!((ta - ts).abs() < 0.5 && (ea - es).abs() / ea < 0.01);
}
