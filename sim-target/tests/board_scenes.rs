//! Every shipped scene runs through the board: the firmware's short-wave gait (sent as a
//! `StartGait` frame, heartbeats from the host) for a few virtual seconds, with the ground
//! truth finite and physical and the interlocks kept.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_protocol::Uplink;
mod host_support;
use host_support::run_gait;
use meshworm_sim::host::GaitKind;
use meshworm_sim::scene::Scene;

#[test]
fn every_builtin_scene_runs_the_firmware_gait() {
    for name in Scene::builtin_names() {
        let scene = Scene::builtin(name).unwrap();
        let report = run_gait(&scene, 0, Some(GaitKind::Short), Duration::from_secs(6))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(report.gait_reply, Some(Uplink::Ack), "{name}");
        let t = &report.end;
        assert!(
            (t.time_s - report.start.time_s - 6.0).abs() < 0.01,
            "{name}: {}",
            t.time_s
        );
        assert!(
            t.energy_j.is_finite() && t.energy_j >= 0.0,
            "{name}: energy {}",
            t.energy_j
        );
        assert!(t.body_position_m.is_finite(), "{name}");
        for (i, s) in t.segments.iter().enumerate() {
            assert!(s.temperature_c.is_finite(), "{name} segment {i}: {s:?}");
            assert!(
                (0.0..=1.0).contains(&s.martensite_fraction),
                "{name} segment {i}: {s:?}"
            );
            assert!(
                s.radius_m.is_finite() && s.length_m.is_finite(),
                "{name} segment {i}: {s:?}"
            );
        }
        // the interlocks held whatever the scene
        let limit = Duration::from_millis(2000);
        assert!(
            report.gates.max_on.iter().all(|d| *d <= limit),
            "{name}: {:?}",
            report.gates
        );
        let budget = usize::from(scene.board.max_channels_on.unwrap_or(3));
        assert!(
            report.gates.max_channels_on <= budget,
            "{name}: {:?}",
            report.gates
        );
        assert!(report.counters.pulses > 0, "{name}: the gait pulsed");
    }
}
