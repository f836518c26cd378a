//! Fig. 12 on segment-bench: at 400 mA a given radius deflection is reached sooner and with
//! less energy than at 200 mA.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::World;
use meshworm_sim::scene::Scene;

/// Time (s) and energy (J) to reach `deflection_m` of radius with the gate on, from rest.
fn time_and_energy_to(current_a: f64, deflection_m: f64) -> (f64, f64, f64) {
    let text = format!("base = \"segment-bench\"\n[supply]\ncurrent_a = {current_a}\n");
    let scene = Scene::from_toml(&text, "fig12").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    let r0 = world.truth().segments[0].radius_m;
    let mut max_defl = 0.0_f64;
    while world.time() < 5.0 {
        let t = world.time() + 1e-3;
        world.advance(t, &[1.0]).unwrap();
        let tr = world.truth();
        let d = r0 - tr.segments[0].radius_m;
        max_defl = max_defl.max(d);
        if d >= deflection_m {
            return (tr.time_s, tr.energy_j, tr.segments[0].temperature_c);
        }
    }
    panic!("{current_a} A never reached {deflection_m} m (max {max_defl})");
}

#[test]
fn higher_current_shorter_pulse_is_quicker_and_cheaper() {
    for deflection_mm in [0.5, 1.0, 1.5] {
        let d = deflection_mm * 1e-3;
        let (t4, e4, temp4) = time_and_energy_to(0.4, d);
        let (t2, e2, temp2) = time_and_energy_to(0.2, d);
        println!(
            "Fig. 12: Δr = {deflection_mm} mm: 400 mA {:.0} ms {:.2} J ({temp4:.0} °C) | 200 mA {:.0} ms {:.2} J ({temp2:.0} °C)",
            t4 * 1e3,
            e4,
            t2 * 1e3,
            e2
        );
        assert!(t4 < t2 && e4 < e2);
    }
}
