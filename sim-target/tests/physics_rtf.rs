//! Physics-only real-time factor (simulated s per wall s) of paper, worm-100 and stiff, and the
//! thermal safety figures for the firmware's I²t interlock. Prints; asserts only physics.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Instant;

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

#[test]
fn print_physics_real_time_factor() {
    let adaptive =
        "base = \"paper\"\nname = \"paper-adaptive\"\n[numerics]\nfraction_tolerance = 0.005\n";
    for (name, waves) in [
        ("paper", 1),
        ("paper-adaptive", 1),
        ("worm-100", 1),
        ("stiff", 1),
    ] {
        let scene = if name == "paper-adaptive" {
            Scene::from_toml(adaptive, name).unwrap()
        } else {
            Scene::builtin(name).unwrap()
        };
        let sched = GaitSchedule {
            waves,
            ..GaitSchedule::short_wave(scene.segments(), 2.5, 0.2)
        };
        let mut world = World::new(&scene, 1).unwrap();
        let seconds = 10.0;
        // Calls at the gait's switching instants only, as the board does when the firmware is
        // idle between deadlines (it skips idle ticks).
        let start = Instant::now();
        sched.run(&mut world, seconds, 1.0, |_| {}).unwrap();
        let wall = start.elapsed().as_secs_f64();
        println!(
            "RTF {name}: {:.0}× (physics only, {} segments, calls at switches; {:?})",
            seconds / wall,
            scene.segments(),
            world.counters()
        );
        assert!(world.truth().time_s > seconds - 1e-9);
    }
}

/// The firmware's I²t account (docs/architecture.md): integrates duty²·dt, leaks with τ, a
/// start that would exceed the budget is refused and reaching it cuts. Modelled here only to
/// find the worst case the interlock permits.
fn interlock_worst_case(budget_ms: f64, tau_ms: f64, seconds: f64) -> (f64, f64) {
    let scene = Scene::builtin("segment-bench").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    let mut account = 0.0_f64;
    let mut peak_mesh = 0.0_f64;
    let dt = 1e-3;
    let steps = (seconds / dt) as usize;
    for k in 0..steps {
        let on = account + 1.0 <= budget_ms;
        let duty: f64 = if on { 1.0 } else { 0.0 };
        account = account * (-1.0 / tau_ms).exp() + duty * duty;
        world.advance((k + 1) as f64 * dt, &[duty]).unwrap();
        peak_mesh = peak_mesh.max(world.truth().segments[0].mesh_temperature_c);
    }
    (world.truth().segments[0].peak_temperature_c, peak_mesh)
}

#[test]
fn print_interlock_thermal_figures() {
    let scene = Scene::builtin("paper").unwrap();
    for (label, sched) in [
        ("short wave", GaitSchedule::short_wave(5, 2.5, 0.2)),
        ("long wave", GaitSchedule::long_wave(5, 2.5, 0.2)),
    ] {
        let mut world = World::new(&scene, 1).unwrap();
        sched.run(&mut world, 50.0, 0.01, |_| {}).unwrap();
        let t = world.truth();
        let peak = t
            .segments
            .iter()
            .map(|s| s.peak_temperature_c)
            .fold(f64::MIN, f64::max);
        println!(
            "{label}: peak wire {peak:.0} °C, peak mesh contact {:.0} °C",
            t.mesh_temperature_max_c
        );
    }
    let (w350, m350) = interlock_worst_case(350.0, 1000.0, 20.0);
    println!(
        "interlock worst case (budget 350 ms, τ 1000 ms, 400 mA): peak wire {w350:.0} °C, mesh {m350:.0} °C"
    );
    let (w200, m200) = interlock_worst_case(200.0, 1000.0, 20.0);
    println!(
        "interlock worst case (budget 200 ms, τ 1000 ms, 400 mA): peak wire {w200:.0} °C, mesh {m200:.0} °C"
    );
    // The account's leak matches the wire's cooling constant, so the permitted steady rise is
    // ≈ budget·P/(m·c): a smaller budget must give a cooler wire.
    assert!(w200 < w350);
}
