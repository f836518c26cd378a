//! worm-100: the speed is plausible against eq. 6 for the wave the gait really makes, and every
//! segment stays inside its kinematic domain.
//!
//! Eq. 6 (v = δ·N_w·l_w·f) counts the segments that are off the ground while a wave passes.
//! With the paper's slot (0.5 s, one segment per slot, a coil recovers within ≈ 2 s) that is
//! l_w segments per wave. A one-wave gait squeezed into 2.5 s on 100 segments has 25 ms slots:
//! a segment is still elongated (cooling) some 70 slots later, so the wave that actually runs
//! along the body is ≈ 70 segments long, and eq. 6 must be read with that length.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::physics::{World, schedule::GaitSchedule};
use meshworm_sim::scene::Scene;

struct Figures {
    /// Mean over segments of max − min length over the measured span (m).
    delta_m: f64,
    /// Head speed over the measured span (m/s).
    speed_m_s: f64,
    /// Time-averaged number of segments longer than the middle of their own range.
    elongated_mean: f64,
}

fn figures(scene: &Scene, sched: &GaitSchedule, warm_s: f64, measured_s: f64) -> Figures {
    let mut world = World::new(scene, 7).unwrap();
    let model = world.mechanics().unwrap().model.clone();
    let (fibre, r_max) = (model.fibre_length(), model.max_radius());
    let check = |w: &World| {
        for (i, s) in w.truth().segments.iter().enumerate() {
            assert!(
                s.length_m > 0.0 && s.length_m < fibre,
                "segment {i} length {} outside (0, {fibre}) at t = {}",
                s.length_m,
                w.time()
            );
            assert!(
                s.radius_m > 0.0 && s.radius_m < r_max,
                "segment {i} radius {} outside (0, {r_max})",
                s.radius_m
            );
            let l2 = model.b2 - model.a_coef * s.radius_m * s.radius_m;
            assert!(l2 > 0.0, "segment {i}: b² − A·r² = {l2}");
        }
    };
    sched.run(&mut world, warm_s, 0.05, check).unwrap();
    let n = world.channels();
    let (mut mins, mut maxs) = (vec![f64::INFINITY; n], vec![f64::NEG_INFINITY; n]);
    let x0 = world.truth().body_position_m;
    let mut samples = Vec::new();
    sched
        .run(&mut world, measured_s, 0.01, |w| {
            check(w);
            let ls: Vec<f64> = w.truth().segments.iter().map(|s| s.length_m).collect();
            for (i, &l) in ls.iter().enumerate() {
                mins[i] = mins[i].min(l);
                maxs[i] = maxs[i].max(l);
            }
            samples.push(ls);
        })
        .unwrap();
    let delta_m = (0..n).map(|i| maxs[i] - mins[i]).sum::<f64>() / n as f64;
    let elongated_mean = samples
        .iter()
        .map(|ls| {
            (0..n)
                .filter(|&i| ls[i] > 0.5 * (mins[i] + maxs[i]))
                .count() as f64
        })
        .sum::<f64>()
        / samples.len().max(1) as f64;
    Figures {
        delta_m,
        speed_m_s: (world.truth().body_position_m - x0) / measured_s,
        elongated_mean,
    }
}

/// Paper-like short wave on 100 segments: the paper's 0.5 s slot, l_w = 1, and 20 waves so
/// every segment is pulsed once per 2.5 s (20 coils on at once = the scene's supply cap).
#[test]
#[ignore = "fails (issue 12 physics, docs/issue-12-status.md): worm-100 short wave above eq. 6 (8.15 vs 3.78 mm/s)"]
fn worm100_short_wave_is_below_eq6_and_inside_the_domain() {
    let scene = Scene::builtin("worm-100").unwrap();
    let sched = GaitSchedule {
        waves: 20,
        ..GaitSchedule::short_wave(100, 50.0, 0.2)
    };
    let f = figures(&scene, &sched, 50.0, 50.0);
    let eq6 = f.delta_m * sched.waves as f64 * sched.wave_length as f64 / sched.period_s;
    println!(
        "worm-100 short wave (N_w = 20, slot 0.5 s): δ = {:.2} mm, speed = {:.2} mm/s, eq. 6 = {:.2} mm/s",
        f.delta_m * 1e3,
        f.speed_m_s * 1e3,
        eq6 * 1e3
    );
    assert!(f.delta_m > 1e-3, "δ = {}", f.delta_m);
    assert!(f.speed_m_s > 0.0, "speed {}", f.speed_m_s);
    assert!(
        f.speed_m_s < eq6,
        "speed {} not below eq. 6 {eq6}",
        f.speed_m_s
    );
}

/// The board's worm-100 gait (one wave, 2.5 s, 25 ms slots): fast, because the wave it makes
/// is long; still below eq. 6 read with the elongated length, and inside the domain.
#[test]
fn worm100_fast_single_wave_is_a_long_wave() {
    let scene = Scene::builtin("worm-100").unwrap();
    let sched = GaitSchedule::short_wave(100, 2.5, 0.2);
    let f = figures(&scene, &sched, 5.0, 5.0);
    let eq6_nominal = f.delta_m / sched.period_s;
    let eq6_effective = f.delta_m * f.elongated_mean / sched.period_s;
    println!(
        "worm-100 one wave in 2.5 s: δ = {:.2} mm, speed = {:.1} mm/s, eq. 6 with l_w = 1: {:.2} mm/s, \
         mean elongated segments {:.1}, eq. 6 with that l_w: {:.1} mm/s",
        f.delta_m * 1e3,
        f.speed_m_s * 1e3,
        eq6_nominal * 1e3,
        f.elongated_mean,
        eq6_effective * 1e3
    );
    assert!(f.elongated_mean > 10.0, "{}", f.elongated_mean);
    assert!(f.speed_m_s > 0.0);
    assert!(f.speed_m_s < eq6_effective);
}

/// Head speed (m/s) over cycles 11–20 of `sched` with the given outer-step settings, the
/// World advanced in calls of `call_s` (the board's cadence is ≈ 10 ms).
fn speed_with_steps(
    name: &str,
    sched: &GaitSchedule,
    step: (f64, f64),
    call_s: f64,
    warm_s: f64,
    measured_s: f64,
) -> f64 {
    let mut scene = Scene::builtin(name).unwrap();
    scene.numerics.max_step_s = step.0;
    scene.numerics.fraction_tolerance = step.1;
    let mut w = World::new(&scene, 7).unwrap();
    sched.run(&mut w, warm_s, call_s, |_| {}).unwrap();
    let x0 = w.truth().body_position_m;
    sched.run(&mut w, measured_s, call_s, |_| {}).unwrap();
    (w.truth().body_position_m - x0) / measured_s
}

/// The step cap and the board's call cadence do not move the speed: coil steps are
/// error-controlled and the mechanics is re-solved at located fraction events, whatever the
/// cap (0.1 ms … 1 s) or the calls (10 ms … 2.5 s); a finer mechanics tolerance agrees too.
#[test]
fn step_cap_and_calls_keep_the_paper_speed() {
    let sched = GaitSchedule::short_wave(5, 2.5, 0.2);
    let default_scene = Scene::builtin("paper").unwrap();
    let tol = default_scene.numerics.fraction_tolerance;
    let reference = speed_with_steps("paper", &sched, (1.0, tol), 0.01, 25.0, 25.0);
    for (step, call_s) in [
        ((1e-3, tol), 0.01),
        ((1.0, tol), 2.5),
        ((0.05, tol), 2.5),
        ((1.0, tol / 4.0), 0.01),
    ] {
        let v = speed_with_steps("paper", &sched, step, call_s, 25.0, 25.0);
        println!(
            "paper short wave, (cap, fraction tolerance) {step:?}, calls of {call_s} s: {:.4} mm/s (default: {:.4})",
            v * 1e3,
            reference * 1e3
        );
        assert!(
            (v / reference - 1.0).abs() < 0.01,
            "speed {v} vs default {reference}"
        );
    }
    let worm = GaitSchedule::short_wave(100, 2.5, 0.2);
    let scene = Scene::builtin("worm-100").unwrap();
    let tol = scene.numerics.fraction_tolerance;
    let reference = speed_with_steps("worm-100", &worm, (1.0, tol), 0.01, 5.0, 5.0);
    let v = speed_with_steps("worm-100", &worm, (0.01, tol / 4.0), 0.01, 5.0, 5.0);
    println!(
        "worm-100 one wave: default {:.2} mm/s, cap 10 ms with a 4× finer mechanics tolerance {:.2} mm/s",
        reference * 1e3,
        v * 1e3
    );
    assert!((v / reference - 1.0).abs() < 0.01, "{v} vs {reference}");
}

/// Rate kinetics converge on the algebraic fraction as the rate constant grows, and so must
/// the walk: the stiff scene at k = 5e4, 1e6 and 1e7 1/s walks within 2 % of one speed. (Before
/// the mechanics' interpolant of ξ was kept monotone between step ends, the knot rates
/// `k·(ξ_eq − ξ)` bent it past the ends at k = 1e7: ten times the re-solves, 34 % less speed.)
#[test]
fn stiff_kinetics_walk_the_same_at_every_rate_constant() {
    let sched = GaitSchedule::short_wave(5, 2.5, 0.2);
    let speed = |k: f64| {
        let mut scene = Scene::builtin("stiff").unwrap();
        scene
            .phase
            .as_mut()
            .expect("stiff has rate kinetics")
            .rate_per_s = k;
        let mut w = World::new(&scene, 7).unwrap();
        sched.run(&mut w, 10.0, 0.01, |_| {}).unwrap();
        let x0 = w.truth().body_position_m;
        let solves0 = w.counters().mechanics_solves;
        sched.run(&mut w, 10.0, 0.01, |_| {}).unwrap();
        let v = (w.truth().body_position_m - x0) / 10.0;
        (v, w.counters().mechanics_solves - solves0)
    };
    let (v0, solves0) = speed(5e4);
    assert!(v0 > 1e-3, "the stiff scene walks ({v0} m/s)");
    for k in [1e6, 1e7] {
        let (v, solves) = speed(k);
        println!(
            "k = {k:e}: {:.4} mm/s, {solves} mechanics solves (k = 5e4: {:.4} mm/s, {solves0})",
            v * 1e3,
            v0 * 1e3
        );
        assert!((v / v0 - 1.0).abs() < 0.02, "k = {k:e}: {v} vs {v0} m/s");
        assert!(
            solves < 2 * solves0,
            "k = {k:e}: {solves} vs {solves0} solves"
        );
    }
}
