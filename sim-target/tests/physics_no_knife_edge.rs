//! No knife-edge (issue 12, item 4): at the paper's nominal, no uncertain parameter moved
//! ±20 % on its own stops the worm or changes the short-wave speed by more than a factor of 2.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use meshworm_driver::SimSessions;
use meshworm_sim::scene::Scene;
use meshworm_sim::sensitivity::{Options, UNCERTAIN, sensitivity};

#[test]
#[ignore = "fails today (issue 12, docs/issue-12-status.md): wire.convection_w_m2k or \
            wire.exposed_fraction at -20 % (27 mesh-temperature trips, 8.16 -> 2.78 mm/s), \
            mesh_thermal.conductance_to_air_w_k -20 %, contact_conductance +20 % and ambient \
            +20 % trip the firmware's mesh bound (70 °C); with ground.load_model = \"beam\" \
            the speed itself is a knife edge (1.12 mm/s, convection ±20 % gives 0.49 / 3.10, \
            docs/issue-12-status.md); run with --ignored"]
fn no_uncertain_parameter_moved_20_percent_stops_the_worm_or_doubles_its_speed() {
    let paper = Scene::builtin("paper").unwrap();
    let bench = Scene::builtin("segment-bench").unwrap();
    let options = Options {
        long_wave: false,
        ..Options::default()
    };
    let s = sensitivity(&SimSessions, &paper, &bench, UNCERTAIN, &options).unwrap();
    let nominal = s.nominal["speed_measured_mm_s"];
    assert!(
        nominal > 0.0,
        "the nominal worm does not walk: {nominal} mm/s"
    );
    for (key, band) in &s.bands["speed_measured_mm_s"] {
        eprintln!(
            "{key:40} {:>7.3} {:>7.3} (nominal {nominal:.3}) elasticity {:?}",
            band.low.unwrap_or(f64::NAN),
            band.high.unwrap_or(f64::NAN),
            band.elasticity
        );
    }
    // every parameter was moved and every figure measured at both ends
    assert_eq!(s.bands["speed_measured_mm_s"].len(), UNCERTAIN.len());
    assert!(
        s.trips.is_empty(),
        "interlock trips under ±20 %: {:?}",
        s.trips
    );
    let edges = s.knife_edges();
    assert!(edges.is_empty(), "knife edges: {edges:#?}");
}
