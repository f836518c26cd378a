//! Invariants on every shipped scene at every step from 0.1 ms to the control period (and
//! 10 ms, 100 ms): no NaN, 0 ≤ ξ ≤ 1, kinematics in their domain (else an error), an unheated
//! wire never below ambient, Σ lᵢ constant, energy balance.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

fn drive_for(scene: &Scene) -> GaitSchedule {
    let n = scene.segments();
    match scene.name.as_str() {
        "pulse-1ms" => GaitSchedule::short_wave(n, 0.5, 0.001),
        "drive-2a" => GaitSchedule::short_wave(n, 2.5, 0.02),
        // One segment at a time, each recovered before the next (slot 2.5 s). 300 ms pulses:
        // the strong coils hold a Clausius–Clapeyron shift of 47 K (A_f + S ≈ 125 °C), which a
        // 200 ms pulse does not reach (87 °C, ξ ≥ 0.67); 300 ms reaches 111 °C and ξ 0.22.
        "max-contraction" => GaitSchedule::short_wave(n, 12.5, 0.3),
        "worm-100" => GaitSchedule::short_wave(n, 2.5, 0.2),
        _ => GaitSchedule::short_wave(n, 2.5, 0.2),
    }
}

fn check_scene(name: &str, steps: &[f64], duration: f64) {
    let scene = Scene::builtin(name).unwrap();
    let sched = drive_for(&scene);
    for &h in steps {
        let mut world = World::new(&scene, 11).unwrap();
        world.set_step(h, scene.numerics.max_temperature_step_k);
        let ambient = scene.environment.ambient_c;
        let l0 = world.truth().tendon_length_m;
        let heated: Vec<bool> = (0..scene.segments())
            .map(|i| (0..scene.segments()).any(|k| sched.contracted(k, i)))
            .collect();
        let has_tendons = scene.tendons.is_some();
        sched
            .run(&mut world, duration, 0.05, |w| {
                let t = w.truth();
                for (i, s) in t.segments.iter().enumerate() {
                    assert!(
                        s.temperature_c.is_finite()
                            && s.radius_m.is_finite()
                            && s.length_m.is_finite(),
                        "{name} h={h}: NaN"
                    );
                    assert!(
                        (0.0..=1.0).contains(&s.martensite_fraction),
                        "{name} h={h}: ξ = {}",
                        s.martensite_fraction
                    );
                    assert!(
                        s.temperature_c >= ambient - 1e-9,
                        "{name} h={h} seg {i}: {} below ambient {ambient}",
                        s.temperature_c
                    );
                    if !heated[i] || scene.supply.as_ref().is_some_and(|s| s.current_a == 0.0) {
                        assert!(
                            (s.temperature_c - ambient).abs() < 1e-9,
                            "{name}: unheated wire moved"
                        );
                    }
                }
                if has_tendons {
                    let dev = ((t.tendon_length_m - l0) / l0).abs();
                    assert!(dev < 1e-9, "{name} h={h}: Σl deviates by {dev:e}");
                }
                assert!(t.energy_j.is_finite() && t.body_position_m.is_finite());
            })
            .unwrap_or_else(|e| panic!("{name} h={h}: {e}"));
        let b = world.energy_balance();
        if b.input_j > 0.0 {
            let rel = (b.residual_j() / b.input_j).abs();
            // Coarse steps are allowed to be inaccurate, not unphysical.
            let tol = if h <= 1e-3 { 5e-3 } else { 0.2 };
            assert!(rel < tol, "{name} h={h}: energy residual {rel:e}");
        }
        let profile = world
            .body_profile()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(profile.iter().all(|(z, r)| z.is_finite() && r.is_finite()));
    }
}

const STEPS: &[f64] = &[1e-4, 1e-3, 1e-2, 1e-1];

#[test]
fn paper() {
    check_scene("paper", STEPS, 6.0);
}
#[test]
fn segment_bench() {
    check_scene("segment-bench", STEPS, 6.0);
}
#[test]
fn stiff() {
    check_scene("stiff", STEPS, 6.0);
}
#[test]
fn worm_100() {
    check_scene("worm-100", &[1e-3, 1e-2, 1e-1], 3.0);
}
#[test]
fn worm_100_fine_step() {
    check_scene("worm-100", &[1e-4], 0.6);
}
#[test]
fn thermal_only() {
    check_scene("thermal-only", STEPS, 6.0);
}
#[test]
fn zero_drive() {
    check_scene("zero-drive", STEPS, 6.0);
}
#[test]
fn drive_2a() {
    check_scene("drive-2a", STEPS, 6.0);
}
#[test]
fn ambient_cold() {
    check_scene("ambient-cold", STEPS, 6.0);
}
#[test]
fn ambient_hot() {
    check_scene("ambient-hot", STEPS, 6.0);
}
#[test]
fn pulse_1ms() {
    check_scene("pulse-1ms", STEPS, 3.0);
}
#[test]
fn max_contraction() {
    check_scene("max-contraction", STEPS, 6.0);
}
#[test]
fn pwm_switched() {
    check_scene("pwm-switched", STEPS, 6.0);
}
#[test]
fn max_contraction_approaches_the_fibre_length() {
    let scene = Scene::builtin("max-contraction").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    let sched = drive_for(&scene);
    let b = world.mechanics().unwrap().model.fibre_length();
    let mut closest = f64::INFINITY;
    sched
        .run(&mut world, 12.5, 0.01, |w| {
            for s in w.truth().segments {
                closest = closest.min((b - s.length_m) / b);
            }
        })
        .unwrap();
    println!(
        "max-contraction: closest approach of l to b: {:.2} %",
        closest * 100.0
    );
    assert!(closest > 0.0 && closest < 0.05, "{closest}");
}

#[test]
fn pins_only() {
    let scene = Scene::builtin("pins-only").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    for k in 1..=100 {
        world.advance(k as f64 * 1e-3, &[0.5; 8]).unwrap();
    }
    assert!((world.time() - 0.1).abs() < 1e-15);
}

#[test]
fn bad_inputs_are_typed_errors() {
    use meshworm_sim::physics::PhysicsError;
    let scene = Scene::builtin("paper").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    assert!(matches!(
        world.advance(0.1, &[0.0; 4]),
        Err(PhysicsError::GateCount {
            expected: 5,
            got: 4
        })
    ));
    assert!(matches!(
        world.advance(0.1, &[0.0, 0.0, f64::NAN, 0.0, 0.0]),
        Err(PhysicsError::GateDuty { channel: 2, .. })
    ));
    assert!(matches!(
        world.advance(0.1, &[0.0, 0.0, 1.5, 0.0, 0.0]),
        Err(PhysicsError::GateDuty { .. })
    ));
    world.advance(0.2, &[0.0; 5]).unwrap();
    assert!(matches!(
        world.advance(0.1, &[0.0; 5]),
        Err(PhysicsError::TimeReversed { .. })
    ));
    assert_eq!(world.time(), 0.2);
}
