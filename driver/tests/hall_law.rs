#![cfg(feature = "sim")]
#![allow(clippy::unwrap_used, missing_docs)]
//! The driver's hall law against the emulator's ground truth: the sensor model of
//! `meshworm_sim::physics::hall` (field ∝ 1/separation³, 10-bit ADC), noise off.

use meshworm_driver::hall::HallLaw;
use meshworm_sim::physics::hall::Hall;
use meshworm_sim::scene::HallSpec;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

fn sensor(spec: &HallSpec, rest_radius_m: f64) -> Hall {
    Hall::new(spec, rest_radius_m, ChaCha8Rng::seed_from_u64(7))
}

#[test]
fn counts_invert_to_the_sensor_s_field_voltage_within_half_a_step() {
    for (supply_v, reference_v) in [(5.0, 5.0), (5.0, 3.3), (3.3, 5.0)] {
        let spec = HallSpec {
            supply_v,
            adc_reference_v: reference_v,
            noise_counts_rms: 0.0,
            ..HallSpec::default()
        };
        let rest = 0.011;
        let mut hall = sensor(&spec, rest);
        let law = HallLaw::new(10, reference_v, supply_v, f64::from(hall.sample(rest)));
        let step_v = reference_v / 1024.0;
        for k in 0..=40 {
            let r = rest - 0.0001 * f64::from(k);
            let counts = hall.sample(r);
            if counts >= 1023 {
                break; // clipped at full scale: nothing to invert
            }
            let truth = hall.field_voltage(r);
            let error = law.field_volts(f64::from(counts)) - truth;
            assert!(
                error.abs() <= 0.5 * step_v + 1e-12,
                "supply {supply_v} V, ref {reference_v} V, r {r}: {error} V off ({counts} counts)"
            );
        }
    }
}

#[test]
fn the_deflection_is_proportional_to_the_change_of_magnet_separation() {
    let spec = HallSpec {
        noise_counts_rms: 0.0,
        ..HallSpec::default()
    };
    let rest = 0.011;
    let mut hall = sensor(&spec, rest);
    let law = HallLaw::new(
        10,
        spec.adc_reference_v,
        spec.supply_v,
        f64::from(hall.sample(rest)),
    );
    // V^(−1/3) = c·s with s = 2r − offset; c from the rest reading
    let s = |r: f64| 2.0 * r - spec.mount_offset_m;
    let c = law.delta0 / s(rest);
    for k in 1..=30 {
        let r = rest - 0.0001 * f64::from(k);
        let counts = hall.sample(r);
        if counts >= 1023 {
            break;
        }
        let measured = law.deflection(f64::from(counts)) / c;
        let truth = s(rest) - s(r);
        // half an ADC step of the field signal, through the cube root
        let tolerance = 0.01 * s(rest);
        assert!(
            (measured - truth).abs() < tolerance,
            "r {r}: separation change {measured} m measured, {truth} m true"
        );
    }
}
