//! Done-when 5: the closed-loop calibration (paper §IV-B) converges on the paper scene and
//! prints its optimum and path. The drive level is the one the paper scene states in its
//! `[calibration]` section; the optimum comes from the emulator's model.
#![cfg(feature = "sim")]
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use meshworm_driver::calibrate::{CalibrationSpec, TrialDrive, steepest_descent};
use meshworm_driver::{Meshworm, SimTransport};
use meshworm_protocol::Duty;
use meshworm_sim::scene::Scene;

/// The paper's reported optimum, for the printed comparison only.
const PAPER_TAU_MS: f64 = 680.0;

#[test]
fn calibration_converges_on_the_paper_scene() {
    let scene = Scene::builtin("paper").unwrap();
    let section = scene
        .calibration
        .clone()
        .expect("the paper scene states its calibration drive");
    let duty = Duty::from_fraction(section.duty as f32).unwrap();
    let seed = 19;
    let (transport, sim) = SimTransport::for_scene(&scene, seed).unwrap();
    let board = Meshworm::builder().transport(transport).open().unwrap();
    let mut spec = CalibrationSpec::paper(0, duty);
    spec.t_max = Duration::from_secs_f64(section.t_max_s);
    let result = steepest_descent(&board, &spec).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    println!("seed {seed}, duty {duty}, t_max {:?}", spec.t_max);
    println!(
        "{:>4} {:>9} {:>10} {:>10} {:>12} {:>9}",
        "iter", "tau_ms", "delta", "f_obj", "df/dtau", "step_ms"
    );
    for (i, it) in result.path.iter().enumerate() {
        println!(
            "{i:>4} {:>9.1} {:>10.5} {:>10.5} {:>12.3e} {:>9.1}",
            it.tau_ms, it.delta, it.f_obj, it.gradient, it.step_ms
        );
    }
    println!(
        "optimum tau = {:.0} ms (paper: ~{PAPER_TAU_MS:.0} ms), converged {}, at bound {}, ceiling {:.0} ms, \
         {} trials ({} refused), {:?} virtual",
        result.optimum_ms,
        result.converged,
        result.at_bound,
        result.ceiling_ms,
        result.trials,
        result.refused,
        board.now()
    );
    assert!(result.converged, "seed {seed}: {result:?}");
    assert!(
        result.optimum_ms > 50.0 && result.optimum_ms < 1950.0,
        "interior optimum"
    );
    // converged: the last steps are below the tolerance scale and f_obj near the best seen
    let best = result
        .path
        .iter()
        .map(|it| it.f_obj)
        .fold(f64::MIN, f64::max);
    assert!(
        result.f_obj >= 0.9 * best,
        "ends near the best objective seen: {} vs {best}",
        result.f_obj
    );
    // the board is safe afterwards
    assert!(
        meshworm_sim::link::lock_sim(&sim)
            .gate_duties()
            .iter()
            .all(|&d| d == 0.0)
    );
}

#[test]
fn closed_loop_trials_find_the_same_optimum() {
    let scene = Scene::builtin("paper").unwrap();
    let section = scene.calibration.clone().unwrap();
    let duty = Duty::from_fraction(section.duty as f32).unwrap();
    let run = |drive| {
        let (transport, _sim) = SimTransport::for_scene(&scene, 23).unwrap();
        let board = Meshworm::builder().transport(transport).open().unwrap();
        let mut spec = CalibrationSpec::paper(1, duty);
        spec.drive = drive;
        steepest_descent(&board, &spec).unwrap()
    };
    let open_loop = run(TrialDrive::Pulse);
    let closed_loop = run(TrialDrive::ClosedLoop);
    println!(
        "channel 1: open-loop pulses → {:.0} ms ({} iterations), closed-loop pulses → {:.0} ms ({} iterations, ceiling {:.0} ms)",
        open_loop.optimum_ms,
        open_loop.path.len(),
        closed_loop.optimum_ms,
        closed_loop.path.len(),
        closed_loop.ceiling_ms
    );
    assert!(open_loop.converged && closed_loop.converged);
    assert!(
        (open_loop.optimum_ms - closed_loop.optimum_ms).abs() < 100.0,
        "both drives time the same pulse: {} vs {}",
        open_loop.optimum_ms,
        closed_loop.optimum_ms
    );
}

/// Driver bug (see the report): the calibration learns its ceiling from refused trials, but
/// only from `Nack(LimitExceeded)` (the old heat budget). The board now refuses a pulse its
/// coil cannot take with `Refused{Overheat}` (`Error::Limit`), which ends the run with an
/// error instead of lowering the ceiling. At 450 ‰ the first trial (1 s) is past what the
/// paper coil takes (≈ 0.6 s), so the run must learn the ceiling from the board's refusals.
#[test]
fn calibration_learns_its_ceiling_from_thermal_refusals() {
    let (transport, sim) = SimTransport::builtin("paper", 29).unwrap();
    let board = Meshworm::builder().transport(transport).open().unwrap();
    let spec = CalibrationSpec::paper(2, Duty::from_permille(450).unwrap());
    let result = steepest_descent(&board, &spec);
    println!("{result:?}");
    let result = result.expect("the refused trials lower the ceiling, the run goes on");
    assert!(result.refused > 0, "the 1 s trial is refused: {result:?}");
    assert!(result.ceiling_ms < 1000.0, "{result:?}");
    assert!(
        meshworm_sim::link::lock_sim(&sim).truth().damage.is_empty(),
        "and the coil was never overheated"
    );
}

/// Issue 15 defect: the calibration offers no trial the board's heat budget cannot admit.
/// With the budget lowered to 150 full-duty-equivalent ms, at the paper's calibration drive
/// no pulse may be longer than 150 ms / duty: every trial (τ and τ ± h) stays below that
/// ceiling, and none is refused for it.
#[test]
fn calibration_keeps_tau_inside_the_heat_budget() {
    let scene = Scene::builtin("paper").unwrap();
    let section = scene.calibration.clone().unwrap();
    let duty = Duty::from_fraction(section.duty as f32).unwrap();
    let (transport, _sim) = SimTransport::for_scene(&scene, 23).unwrap();
    let board = Meshworm::builder().transport(transport).open().unwrap();
    let mut limits = board.limits();
    limits.heat_budget_ms = 150;
    let limits = board.set_limits(&limits).unwrap();
    assert_eq!(limits.heat_budget_ms, 150);
    let ceiling_ms = 150.0 / f64::from(duty.fraction());
    let mut spec = CalibrationSpec::paper(0, duty);
    spec.t_max = Duration::from_secs_f64(section.t_max_s);
    assert!(
        ceiling_ms < spec.t_max.as_secs_f64() * 1e3 && ceiling_ms < f64::from(limits.max_on_ms),
        "the heat budget is what binds"
    );
    let h = spec.gradient_step.as_secs_f64() * 1e3;
    let result = steepest_descent(&board, &spec).unwrap();
    assert!(result.ceiling_ms <= ceiling_ms, "{result:?}");
    for it in &result.path {
        assert!(
            it.tau_ms + h <= ceiling_ms + 1.0,
            "trial past the budget: {it:?}"
        );
    }
    assert!(result.optimum_ms <= ceiling_ms, "{result:?}");
    assert_eq!(
        result.refused, 0,
        "no trial refused for the budget: {result:?}"
    );
}
