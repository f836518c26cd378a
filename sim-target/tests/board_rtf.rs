//! Done-when 4 (report side): prints the real-time factor of paper, worm-100 and stiff running
//! the short-wave gait through the firmware and the in-process link. Wall-clock figures are
//! printed, never asserted; the release-build figures come from `meshworm-bench perf` or
//! `cargo bench -p meshworm-sim --bench board_rtf`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_sim::host::GaitKind;
use meshworm_sim::scene::Scene;

mod host_support;

#[test]
fn rtf_of_the_gait_scenes_is_printed() {
    for name in ["paper", "worm-100", "stiff"] {
        let scene = Scene::builtin(name).unwrap();
        let duration = Duration::from_secs(5);
        // the wall clock is read only to print, never asserted
        let wall = std::time::Instant::now();
        match host_support::run_gait(&scene, 0, Some(GaitKind::Short), duration) {
            Ok(r) => {
                let simulated = r.end.time_s - r.start.time_s;
                let factor = simulated / wall.elapsed().as_secs_f64().max(1e-9);
                eprintln!("rtf {name:<10} {factor:>10.0} x (test profile)");
                assert!(
                    (simulated - duration.as_secs_f64()).abs() < 1e-6,
                    "{name}: the whole duration was simulated ({simulated} s)"
                );
            }
            Err(e) => panic!("{name}: {e}"),
        }
    }
}
