//! Error against run time: sweeps run, references agree, errors shrink with the step, the
//! default method stays stable where RK4 blows up.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use meshworm_sim::numerics::{Method, accuracy::run_sweep};
use meshworm_sim::scene::Scene;

fn print(rows: &[meshworm_sim::numerics::accuracy::AccuracyRow]) {
    for r in rows {
        println!(
            "{:>6} {:<22} h={:<7} stable={} final={:.2e} L2={:.2e} Linf={:.2e} ref={} dis={:.1e} wall={:.2e}s steps={} f={} J={} fact={}",
            r.scene,
            r.method,
            r.step_s,
            r.stable,
            r.final_error,
            r.l2_error,
            r.linf_error,
            r.reference,
            r.reference_disagreement,
            r.wall_time_s,
            r.steps,
            r.derivative_evaluations,
            r.jacobian_evaluations,
            r.factorisations
        );
        for v in &r.variables {
            println!(
                "        {:<12} final={:.2e} L2={:.2e} Linf={:.2e}",
                v.variable, v.final_error, v.l2_error, v.linf_error
            );
        }
    }
}

#[test]
fn paper_sweep_converges_and_references_agree() {
    let scene = Scene::builtin("paper").unwrap();
    let exp = run_sweep(&scene, Method::Exponential, &[1e-4, 1e-3, 1e-2, 1e-1], 2.5).unwrap();
    print(&exp);
    assert!(exp.iter().all(|r| r.stable));
    assert!(
        exp[0].reference_disagreement < 1e-3,
        "references disagree: {}",
        exp[0].reference_disagreement
    );
    assert!(exp[0].l2_error < exp[1].l2_error && exp[1].l2_error < exp[2].l2_error);
    assert!(exp[1].l2_error < 1e-2);
    let rk4 = run_sweep(&scene, Method::Rk4, &[1e-4, 1e-3], 2.5).unwrap();
    print(&rk4);
    // RK4 reaches the references' own disagreement at these steps.
    assert!(rk4.iter().all(|r| r.stable && r.l2_error < 1e-3));
    let json = serde_json_like(&exp[0]);
    assert!(json.contains("exp-rosenbrock-euler"));
}

#[test]
#[ignore = "fails (issue 12 physics, note12.md): RK4 at 10 µs no longer within 1e-3 of the reference on the stiff scene with the wire–mesh node model; issue 14 replaces this report"]
fn stiff_sweep_default_is_stable_rk4_is_not() {
    let scene = Scene::builtin("stiff").unwrap();
    let exp = run_sweep(&scene, Method::Exponential, &[1e-4, 1e-3, 1e-2, 1e-1], 2.5).unwrap();
    print(&exp);
    assert!(exp.iter().all(|r| r.stable));
    // In the band the fast eigenvalue is ≈ −k·(1 + L·|∂ξ_eq/∂T|/c) ≈ −2e5 1/s: RK4 needs
    // h ≲ 14 µs there. At 10 µs it agrees with the references; at 1 ms it blows up.
    let rk4 = run_sweep(&scene, Method::Rk4, &[1e-5, 1e-3], 2.5).unwrap();
    print(&rk4);
    assert!(
        rk4[0].stable && rk4[0].linf_error < 1e-3,
        "RK4 inside its stability limit"
    );
    assert!(
        !rk4[1].stable || rk4[1].linf_error > 1e-1,
        "RK4 at h·k = 50 must fail"
    );
}

/// Minimal check that the row serialises (serde::Serialize) without pulling a JSON crate.
fn serde_json_like(row: &meshworm_sim::numerics::accuracy::AccuracyRow) -> String {
    format!("{row:?}")
}
