//! Error against run time: the reference agrees with an independent fixed-step run, the
//! default method meets its tolerance on every stiffness, the error shrinks with the tolerance,
//! and RK4 fails where the problem is stiff.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::numerics::Method;
use meshworm_sim::numerics::accuracy::{Drive, Reference, compare, run_coils};
use meshworm_sim::scene::Scene;

fn stiff_with(k: f64) -> Scene {
    let mut scene = Scene::builtin("stiff").unwrap();
    scene.phase.as_mut().unwrap().rate_per_s = k;
    scene.name = format!("stiff-k{k:e}");
    scene
}

#[test]
fn paper_reference_agrees_with_rk4_and_the_default_converges() {
    let scene = Scene::builtin("paper").unwrap();
    let drive = Drive::gait(&scene, 2.5);
    let reference = Reference::build(&scene, &drive).unwrap();
    let mut rk4 = reference.settings_at(&scene, 1e-4);
    rk4.method = Method::Rk4;
    rk4.max_step_s = 2e-5;
    let r = run_coils(&scene, &drive, &rk4, &|| false).unwrap();
    let e = compare(&r.trajectory, &reference);
    println!(
        "paper: RK4 at 20 µs against the reference: {:.2e}",
        e.worst()
    );
    assert!(e.worst() < 1e-6, "{e:?}");
    let mut last = f64::INFINITY;
    for rtol in [1e-3, 1e-5, 1e-7] {
        let run = run_coils(
            &scene,
            &drive,
            &reference.settings_at(&scene, rtol),
            &|| false,
        )
        .unwrap();
        let e = compare(&run.trajectory, &reference).worst();
        println!(
            "paper exprb43 rtol {rtol:e}: {e:.2e} ({} steps, {} rejected) {:?}",
            run.counters.steps,
            run.counters.rejected_steps,
            compare(&run.trajectory, &reference).max
        );
        assert!(e < 10.0 * rtol, "rtol {rtol}: error {e}");
        assert!(e < last);
        last = e;
    }
}

#[test]
fn the_default_meets_its_tolerance_up_to_k_1e7_and_rk4_fails_there() {
    for k in [5e4, 1e6, 1e7] {
        let scene = stiff_with(k);
        let drive = Drive::gait(&scene, 2.5);
        let reference = Reference::build(&scene, &drive).unwrap();
        let tol = scene.numerics.rtol;
        let run = run_coils(&scene, &drive, &reference.settings_at(&scene, tol), &|| {
            false
        })
        .unwrap();
        let e = compare(&run.trajectory, &reference);
        println!(
            "k = {k:e}: default error {:.2e} at rtol {tol:e} ({} steps, {} rejected), per kind {:?}",
            e.worst(),
            run.counters.steps,
            run.counters.rejected_steps,
            e.max
        );
        assert!(e.worst() < 10.0 * tol, "k = {k}: {e:?}");
        let mut rk4 = reference.settings_at(&scene, tol);
        rk4.method = Method::Rk4;
        rk4.max_step_s = 1e-3;
        let failed = match run_coils(&scene, &drive, &rk4, &|| false) {
            Err(_) => true,
            Ok(r) => compare(&r.trajectory, &reference).worst() > 1e-1,
        };
        assert!(failed, "RK4 at h·k = {} must fail", 1e-3 * k);
    }
}
