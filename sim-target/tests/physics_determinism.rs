//! One seed → bit-identical runs; another seed → different noise, same physics.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

fn run(seed: u64) -> (Vec<u16>, String) {
    let scene = Scene::builtin("paper").unwrap();
    let mut world = World::new(&scene, seed).unwrap();
    let mut counts = Vec::new();
    let mut truths = Vec::new();
    let sched = GaitSchedule::short_wave(5, 2.5, 0.2);
    let mut samples: Vec<(f64, Vec<f64>)> = Vec::new();
    sched
        .run(&mut world, 5.0, 0.05, |w| {
            let t = w.truth();
            samples.push((t.time_s, t.segments.iter().map(|s| s.radius_m).collect()));
            truths.push(format!("{t:?}"));
        })
        .unwrap();
    for ch in 0..5 {
        for _ in 0..50 {
            counts.push(world.hall_counts(ch));
        }
    }
    (counts, truths.join("\n"))
}

#[test]
fn same_seed_is_bit_identical() {
    let (c1, t1) = run(42);
    let (c2, t2) = run(42);
    assert_eq!(c1, c2);
    assert_eq!(t1, t2);
}

#[test]
fn different_seed_changes_only_the_noise() {
    let (c1, t1) = run(42);
    let (c2, t2) = run(43);
    assert_eq!(t1, t2, "the physics does not depend on the seed");
    assert_ne!(c1, c2, "the ADC noise does");
    let mean = |c: &[u16]| c.iter().map(|&x| f64::from(x)).sum::<f64>() / c.len() as f64;
    assert!((mean(&c1) - mean(&c2)).abs() < 1.0);
}

#[test]
fn hall_counts_follow_the_inverse_cube_law() {
    let scene = Scene::builtin("segment-bench").unwrap();
    let mut world = World::new(&scene, 1).unwrap();
    let v0 = world.hall_field_voltage(0).unwrap();
    let c0 = world.hall_counts(0);
    world.advance(0.25, &[1.0]).unwrap();
    let r = world.truth().segments[0].radius_m;
    let v1 = world.hall_field_voltage(0).unwrap();
    let c1 = world.hall_counts(0);
    assert!(c1 > c0 + 10, "contraction raises the field: {c0} → {c1}");
    // δ = V^(-1/3) is linear in the separation 2r − offset.
    let hall = scene.hall.as_ref().unwrap();
    let r0 = scene.mesh.as_ref().unwrap().rest_radius_m;
    let s0 = 2.0 * r0 - hall.mount_offset_m;
    let s1 = 2.0 * r - hall.mount_offset_m;
    let ratio = v1.powf(-1.0 / 3.0) / v0.powf(-1.0 / 3.0);
    assert!((ratio - s1 / s0).abs() < 1e-12, "{ratio} vs {}", s1 / s0);
    assert!(c1 <= 1023);
}

#[test]
fn world_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<World>();
}

#[test]
fn readings_do_not_depend_on_what_was_read_before() {
    // one world reads the hall field before the truth at every instant, its twin the truth
    // before the hall field at every other one: both read bit-identical values, and the twins
    // stay bit-identical (a reading never changes what happens)
    let scene = Scene::builtin("paper").unwrap();
    let mut a = World::new(&scene, 7).unwrap();
    let mut b = World::new(&scene, 7).unwrap();
    let mut t = 0.0;
    for k in 0..300 {
        t += 0.003;
        let on = if (20..90).contains(&k) { 1.0 } else { 0.0 };
        let gates = [on, 0.0, 0.0, 0.0, 0.0];
        a.advance(t, &gates).unwrap();
        b.advance(t, &gates).unwrap();
        let va = a.hall_field_voltage(0).unwrap();
        let ta = format!("{:?}", a.truth());
        if k % 2 == 0 {
            let tb = format!("{:?}", b.truth());
            assert_eq!(ta, tb, "truth at {t}");
            assert_eq!(va, b.hall_field_voltage(0).unwrap(), "hall at {t}");
        }
    }
    assert_eq!(format!("{:?}", a.truth()), format!("{:?}", b.truth()));
    assert_eq!(a.counters(), b.counters());
}
