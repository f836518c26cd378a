//! Fit little, predict much: the one fitted parameter of the paper scene is refitted from
//! scratch and lands on the scene's value (issue 12, "a test reruns the fit and gets the
//! scene's values"); the figures it does not fit are predicted, and friction matters.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use meshworm_driver::SimSessions;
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
    let (n, delta) = fit_braid_turns(&SimSessions, &scene, 1).unwrap();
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
    let a = measure_gait(&SimSessions, &nominal, paper_gait(1, 8), 2, 1).unwrap();
    let b = measure_gait(&SimSessions, &slippery, paper_gait(1, 8), 2, 1).unwrap();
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

/// The beam load model (`ground.load_model = "beam"`, docs/issue-12-status.md): the tube
/// lying on the ground as a floppy beam shares the weight among the segments it rests on —
/// the paper's "three radially expanded segments hold the ground" — and friction still
/// matters. Its speed is reported, not asserted against the paper: with this branch's
/// mechanics (one segment expanded at a time) it is a small net of large forward and backward
/// steps (1.1 mm/s against the paper's 3.47: the miss the note explains).
#[test]
fn beam_ground_shares_the_weight_and_friction_still_matters() {
    let beam = |extra: &str| {
        Scene::from_toml(
            &format!("base = \"paper\"\nname = \"beam\"\n[ground]\nload_model = \"beam\"\n{extra}"),
            "beam.toml",
        )
        .unwrap()
    };
    let short = measure_gait(&SimSessions, &beam(""), paper_gait(1, 8), 2, 1).unwrap();
    let long = measure_gait(&SimSessions, &beam(""), paper_gait(2, 8), 2, 1).unwrap();
    let slippery = measure_gait(
        &SimSessions,
        &beam("friction_coefficient = 0.03\n"),
        paper_gait(1, 8),
        2,
        1,
    )
    .unwrap();
    for (name, m) in [
        ("short", &short),
        ("long", &long),
        ("short μ 0.03", &slippery),
    ] {
        eprintln!(
            "beam {name}: {:.3} mm/s (eq. 6 {:.3}), anchors {:.2}, largest share {:.2}, \
             back-slip {:.2} mm/cycle, trips {}",
            m.speed_m_s * 1e3,
            m.eq6_m_s * 1e3,
            m.mean_anchors,
            m.mean_max_load_fraction,
            m.back_slip_per_cycle_m * 1e3,
            m.trips.len()
        );
    }
    for m in [&short, &long] {
        assert!(m.mean_anchors >= 3.0, "{m:?}");
        assert!(m.mean_max_load_fraction < 0.5, "{m:?}");
        assert!(m.speed_m_s < m.eq6_m_s, "{m:?}");
        assert!(m.trips.is_empty(), "{m:?}");
    }
    assert!(
        slippery.speed_m_s < short.speed_m_s - 1e-3,
        "with μ = 0.03 the leads' drag beats the anchors: {slippery:?} vs {short:?}"
    );
}
