//! Done-when 3, through the real firmware: on the segment bench (one clamped segment), a given
//! radial deflection is reached sooner and with less energy at 400 mA than at 200 mA (paper
//! Fig. 12).
//!
//! How 200 mA is produced: the scene's supply is a 400 mA current source, and the firmware
//! drives the gate with PWM. With the scene's averaged PWM model a duty `D` delivers the mean
//! power `D·I²·R`, so a duty of 250 ‰ at 400 mA heats exactly like 200 mA DC
//! (I_rms² = 0.25 · 0.4² = 0.2²). Both drives are `Pulse` requests sent as protocol frames;
//! the 400 mA pulse is the paper's 200 ms, the 200 mA-equivalent pulse the longest (up to the
//! firmware's 2 s max on-time) that the firmware's thermal protection accepts at its duty (the board names it in its `Refused` reply). The target deflection is half of the largest deflection the 400 mA drive reaches,
//! so the test does not depend on the absolute stroke of the calibration; the 200 mA-equivalent
//! drive must reach it too (within its pulse).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_protocol::{Duty, Pulse, Request, Uplink};
mod host_support;
use host_support::SimHost;
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::{Sim, shared};

struct Drive {
    /// (seconds since the gate went on, radial deflection m, energy since on J)
    trace: Vec<(f64, f64, f64)>,
}

fn drive(duty_permille: u16, duration_ms: u16) -> Drive {
    let scene = Scene::builtin("segment-bench").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    host.sleep(Duration::from_millis(100)).unwrap();
    lock_sim(&sim).record_gate_history();
    lock_sim(&sim).start_recording(Duration::from_millis(1));
    // the longest pulse up to `duration_ms` the firmware's thermal protection accepts at this duty
    // (a refused pulse switches nothing)
    let mut duration_ms = duration_ms;
    loop {
        let pulse = Request::Pulse(Pulse {
            channel: 0,
            duration_ms,
            duty: Duty::from_permille(duty_permille).unwrap(),
        });
        match host.request(&pulse).unwrap() {
            Uplink::Ack => break,
            // the board names the longest pulse it would take now
            Uplink::Refused(r) if r.allowed > 0 && r.allowed < u32::from(duration_ms) => {
                duration_ms = u16::try_from(r.allowed).unwrap()
            }
            Uplink::Nack(_) if duration_ms > 50 => duration_ms -= 50,
            other => panic!("pulse of {duration_ms} ms refused: {other:?}"),
        }
    }
    host.sleep(Duration::from_millis(u64::from(duration_ms) + 1500))
        .unwrap();
    let mut s = lock_sim(&sim);
    let on = s
        .gate_history()
        .first()
        .expect("the gate switched on")
        .time
        .as_secs_f64();
    let rec = s.take_recording().unwrap();
    let before = rec
        .samples
        .iter()
        .rfind(|x| x.truth.time_s <= on)
        .unwrap()
        .truth
        .clone();
    let r0 = before.segments[0].radius_m;
    let e0 = before.energy_j;
    let trace = rec
        .samples
        .iter()
        .filter(|x| x.truth.time_s >= on)
        .map(|x| {
            (
                x.truth.time_s - on,
                r0 - x.truth.segments[0].radius_m,
                x.truth.energy_j - e0,
            )
        })
        .collect();
    assert_eq!(s.firmware_counters().trips, 0);
    Drive { trace }
}

/// First (time, energy) at which the deflection reaches `target`.
fn reach(d: &Drive, target: f64) -> Option<(f64, f64)> {
    d.trace
        .iter()
        .find(|(_, x, _)| *x >= target)
        .map(|&(t, _, e)| (t, e))
}

#[test]
fn fig12_higher_current_is_faster_and_cheaper() {
    let full = drive(1000, 200);
    let max_deflection = full.trace.iter().map(|x| x.1).fold(0.0, f64::max);
    eprintln!(
        "400 mA × 200 ms: largest radial deflection {:.3} mm",
        max_deflection * 1e3
    );
    assert!(
        max_deflection > 0.0,
        "the 400 mA pulse deflects the segment"
    );
    let target = 0.5 * max_deflection;
    let (t400, e400) = reach(&full, target).unwrap();
    let quarter = drive(250, 2000);
    let got200 = reach(&quarter, target);
    eprintln!(
        "deflection {:.3} mm: 400 mA after {:.0} ms / {:.3} J; 200 mA-equivalent {}",
        target * 1e3,
        t400 * 1e3,
        e400,
        got200.map_or("never within its pulse".to_owned(), |(t, e)| format!(
            "after {:.0} ms / {e:.3} J",
            t * 1e3
        ))
    );
    let (t200, e200) =
        got200.expect("the 200 mA-equivalent drive reaches the deflection within its pulse");
    assert!(t400 < t200, "400 mA must be sooner: {t400} s vs {t200} s");
    assert!(
        e400 < e200,
        "400 mA must use less energy: {e400} J vs {e200} J"
    );
}
