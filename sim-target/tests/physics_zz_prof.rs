#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;
use std::time::Instant;
#[test]
fn prof() {
    for (label, text) in [
        ("thermal", "base = \"paper\"\nwithout = [\"coil\", \"mesh\", \"tendons\", \"ground\", \"hall\"]\n"),
        ("no-ground", "base = \"paper\"\nwithout = [\"ground\"]\n"),
        ("paper", "base = \"paper\"\n"),
    ] {
        let scene = Scene::from_toml(text, label).unwrap();
        let mut w = World::new(&scene, 1).unwrap();
        let s = GaitSchedule::short_wave(5, 2.5, 0.2);
        let t = Instant::now();
        s.run(&mut w, 10.0, 1e-3, |_| {}).unwrap();
        let el = t.elapsed().as_secs_f64();
        println!("{label}: {:.2} us per ms, counters {:?}", el / 10.0 * 1e3 * 1e3 / 1e3, w.counters());
    }
}
