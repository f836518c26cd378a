//! Done-when 4 (report side): prints the real-time factor of paper, worm-100 and stiff running
//! the short-wave gait through the firmware and the in-process link. Wall-clock figures are
//! printed, never asserted; the release-build figures come from `meshworm-sim rtf` or
//! `cargo bench -p meshworm-sim --bench board_rtf`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_sim::host::measure_rtf;
use meshworm_sim::scene::Scene;

#[test]
fn rtf_of_the_gait_scenes_is_printed() {
    for name in ["paper", "worm-100", "stiff"] {
        let scene = Scene::builtin(name).unwrap();
        let duration = Duration::from_secs(5);
        match measure_rtf(&scene, 0, duration) {
            Ok(r) => {
                eprintln!("rtf {name:<10} {:>10.0} x (test profile)", r.factor());
                assert_eq!(
                    r.simulated, duration,
                    "{name}: the whole duration was simulated"
                );
            }
            Err(e) => panic!("{name}: {e}"),
        }
    }
}
