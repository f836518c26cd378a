//! Unit tests of the bound model: its closed form against a numerical integration of (2), the
//! peaks against dense scans, the admitted on-time.
#![allow(clippy::unwrap_used)]

use super::*;
use crate::Config;

fn model() -> ThermalModel {
    ThermalModel::new(&Config::ATMEGA88PA.provisioning).unwrap()
}

/// The paper coil with a strong node, so the feedback and the pieces of `D` matter.
fn strong_node() -> ThermalModel {
    let mut p = Config::ATMEGA88PA.provisioning;
    p.mesh_contact_uw_per_k = 20_000;
    p.mesh_coupling_permille = 600;
    p.mesh_time_constant_ms = 500;
    ThermalModel::new(&p).unwrap()
}

/// A fine RK4 integration of (2): `(W, M, max W, max M)` after `ms`.
fn integrate(m: &ThermalModel, w0: f64, m0: f64, rate: f64, ms: f64) -> (f64, f64, f64, f64) {
    let f = |w: f64, mm: f64| {
        (
            rate * m.heating - m.loss * w + m.feedback * mm,
            m.beta * (m.coupling * m.mesh_drive(w) - mm),
        )
    };
    let h = 0.01; // ms
    let (mut w, mut mm) = (w0, m0);
    let (mut pw, mut pm) = (w0, m0);
    for _ in 0..(ms / h) as u64 {
        let k1 = f(w, mm);
        let k2 = f(w + 0.5 * h * k1.0, mm + 0.5 * h * k1.1);
        let k3 = f(w + 0.5 * h * k2.0, mm + 0.5 * h * k2.1);
        let k4 = f(w + h * k3.0, mm + h * k3.1);
        w += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        mm += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        pw = pw.max(w);
        pm = pm.max(mm);
    }
    (w, mm, pw, pm)
}

/// The piecewise closed form against a fine RK4 integration of (2) with the same drive, with
/// and without the node warming the wire back.
#[test]
fn closed_form_matches_a_numerical_integration() {
    for m in [model(), strong_node()] {
        for &(w0, m0, rate, ms) in &[
            (-28.9, 0.0, 1.0, 300.0),
            (120.0, 40.0, 0.0, 5000.0),
            (10.0, 5.0, 0.3, 4000.0),
            (60.0, 20.0, 0.05, 8000.0),
            (-10.0, 30.0, 0.0, 3000.0),
            (5.0, 90.0, 0.0, 3000.0),
        ] {
            let r = m.run(w0, m0, rate, ms);
            let (w, mm, pw, pm) = integrate(&m, w0, m0, rate, ms);
            assert!(
                (w - r.w).abs() < 1e-5,
                "W {w} vs {} ({w0}, {m0}, {rate}, {ms})",
                r.w
            );
            assert!(
                (mm - r.m).abs() < 1e-5,
                "M {mm} vs {} ({w0}, {m0}, {rate}, {ms})",
                r.m
            );
            assert!((pw - r.max_w).abs() < 1e-4, "max W {pw} vs {}", r.max_w);
            assert!((pm - r.max_m).abs() < 1e-4, "max M {pm} vs {}", r.max_m);
        }
    }
}

/// The closed-form peaks after a switch-off against a dense scan of the off trajectory.
#[test]
fn peak_after_off_matches_a_scan() {
    for m in [model(), strong_node()] {
        for (w, mesh) in [
            (120.0, 20.0),
            (120.0, 60.0),
            (-28.0, 0.0),
            (5.0, 30.0),
            (300.0, 0.0),
            (2.0, 80.0),
        ] {
            let s = ThermalState {
                wire_k: w as f32,
                mesh_k: mesh as f32,
            };
            let (pw, pm) = m.peak_after_off(s);
            let (w, mesh) = (f64::from(s.wire_k), f64::from(s.mesh_k));
            let (mut sw, mut sm) = (w, mesh);
            for t in 0..60_000 {
                let r = m.run(w, mesh, 0.0, f64::from(t));
                sw = sw.max(r.w);
                sm = sm.max(r.m);
            }
            assert!(
                (pw - sw.max(0.0)).abs() < 1e-6 * sw.abs().max(1.0),
                "{w} {mesh}: {pw} vs {sw}"
            );
            assert!(
                (pm - sm).abs() < 1e-6 * sm.abs().max(1.0),
                "{w} {mesh}: {pm} vs {sm}"
            );
        }
    }
}

/// With the node warming the wire back, the wire's bound can rise after the switch-off.
#[test]
fn the_node_warms_the_wire_back() {
    let m = strong_node();
    let s = ThermalState {
        wire_k: 5.0,
        mesh_k: 80.0,
    };
    let (pw, _) = m.peak_after_off(s);
    assert!(pw > 5.0 + 1.0, "{pw}");
}

#[test]
fn equal_time_constants_are_handled() {
    let mut p = Config::ATMEGA88PA.provisioning;
    p.mesh_time_constant_ms = 1000;
    p.mesh_contact_uw_per_k = 0;
    p.conductance_uw_per_k = p.heat_capacity_uj_per_k; // τ = 1000 ms
    let m = ThermalModel::new(&p).unwrap();
    let r = m.run(100.0, 10.0, 0.0, f64::INFINITY);
    let mut scan = 10.0f64;
    for t in 0..30_000 {
        scan = scan.max(m.run(100.0, 10.0, 0.0, f64::from(t)).m);
    }
    assert!(
        (r.max_m - scan).abs() < 1e-6 * scan,
        "{} vs {scan}",
        r.max_m
    );
}

#[test]
fn allowed_on_time_is_the_longest_that_fits() {
    for m in [model(), strong_node()] {
        let s = m.cold();
        let (k, _) = m.allowed_on_ms(s, 1.0, 1.0, 2000);
        assert!(k > 0);
        assert!(m.violation(f64::from(s.wire_k), 0.0, 1.0, 1.0, k).is_none());
        assert!(
            m.violation(f64::from(s.wire_k), 0.0, 1.0, 1.0, k + 1)
                .is_some()
        );
    }
}

#[test]
fn settled_state_is_an_equilibrium() {
    for m in [model(), strong_node()] {
        let s = m.settled();
        let later = m.evolve(s, 0.0, 100_000);
        assert!((later.wire_k - s.wire_k).abs() < 1e-3 && (later.mesh_k - s.mesh_k).abs() < 1e-3);
    }
}
