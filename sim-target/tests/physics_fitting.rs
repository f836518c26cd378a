//! Fit little, predict much: the one fitted parameter of the paper scene is refitted from
//! scratch and lands on the scene's value (issue 12, "a test reruns the fit and gets the
//! scene's values"); the figures it does not fit are predicted, and friction matters.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use meshworm_sim::fitting::{
    DELTA_TOLERANCE_M, FITTED, PAPER_DELTA_M, fit_braid_turns, measure_gait, paper_gait,
};
use meshworm_sim::scene::Scene;

#[test]
fn refitting_braid_turns_gives_the_scenes_value() {
    let scene = Scene::builtin("paper").unwrap();
    assert_eq!(FITTED.len(), 1, "one fitted parameter: {FITTED:?}");
    assert_eq!(FITTED[0].key, "mesh.braid_turns");
    let shipped = scene.mesh.as_ref().unwrap().braid_turns;
    let (n, delta) = fit_braid_turns(&scene, 1).unwrap();
    eprintln!(
        "refit mesh.braid_turns = {n:.5} (δ {:.3} mm); scene {shipped}",
        delta * 1e3
    );
    assert!((delta - PAPER_DELTA_M).abs() <= DELTA_TOLERANCE_M);
    // the scene's value is the refit's, to the bisection's resolution of δ (δ ∝ N roughly:
    // 0.02 mm of 9.98 mm is 0.2 %)
    assert!(
        (n - shipped).abs() <= 0.004 * shipped,
        "refit N = {n:.5}, scene has {shipped}: update scenes/paper.toml"
    );
}

#[test]
fn friction_matters_anchors_slip_when_mu_is_small() {
    let nominal = Scene::builtin("paper").unwrap();
    let slippery = Scene::from_toml(
        "base = \"paper\"\nname = \"slippery\"\n[ground]\nfriction_coefficient = 0.03\n",
        "slippery.toml",
    )
    .unwrap();
    let a = measure_gait(&nominal, paper_gait(1, 8), 2, 1).unwrap();
    let b = measure_gait(&slippery, paper_gait(1, 8), 2, 1).unwrap();
    eprintln!(
        "μ 0.3: {:.2} mm/s, back-slip {:.2} mm/cycle; μ 0.03: {:.2} mm/s, back-slip {:.2}",
        a.speed_m_s * 1e3,
        a.back_slip_per_cycle_m * 1e3,
        b.speed_m_s * 1e3,
        b.back_slip_per_cycle_m * 1e3
    );
    assert!(a.speed_m_s > 0.0);
    assert!(
        b.speed_m_s < 0.5 * a.speed_m_s,
        "with μ = 0.03 the leads' drag beats the anchors: {b:?} vs {a:?}"
    );
    assert!(b.back_slip_per_cycle_m >= a.back_slip_per_cycle_m);
}
