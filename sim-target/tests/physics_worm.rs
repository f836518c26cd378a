//! worm-100: plausibility of the speed and kinematic domains.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]
mod physics_support;

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

#[test]
fn diag() {
    let scene = Scene::builtin("worm-100").unwrap();
    let sched = GaitSchedule::short_wave(100, 2.5, 0.2);
    let mut world = World::new(&scene, 7).unwrap();
    let mut k = 0usize;
    sched.run(&mut world, 5.0, 0.05, |w| {
        k += 1;
        if k % 10 == 0 {
            let tr = w.truth();
            let ls: Vec<String> = tr.segments.iter().step_by(5).map(|s| format!("{:.1}", s.length_m * 1e3)).collect();
            let ns: Vec<String> = tr.segments.iter().step_by(5).map(|s| format!("{:.3}", s.normal_load_n)).collect();
            println!("t={:.2} head={:.2}mm T={:.3}N L=[{}]\n  N=[{}]", tr.time_s, tr.body_position_m*1e3, tr.tendon_tension_n, ls.join(" "), ns.join(" "));
        }
    }).unwrap();
}
