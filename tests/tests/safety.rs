//! Thermal safety from ground truth (emulator in-process only): the firmware's interlocks must
//! keep the NiTi wire at or below 150 °C and the mesh below its glass-transition temperature
//! for the worst request sequences a host can send — the longest pulse the heat budget admits
//! from cold, long pulses at partial duty, and pulsing one channel as often as the interlocks
//! allow for a minute.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use meshworm_driver::Error;
use meshworm_protocol::{ClosedLoopPulse, Duty};
use meshworm_sim::link::lock_sim;
use meshworm_tests::tolerance::WIRE_TEMPERATURE_MAX_C;
use meshworm_tests::{Target, TargetOptions, suite};

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// (peak wire temperature of channel 0's segment, peak mesh temperature, glass transition).
fn peaks(t: &Target) -> (f64, f64, Option<f64>) {
    let truth = lock_sim(t.sim().unwrap()).truth();
    let glass = t
        .scene()
        .and_then(|s| s.mesh_thermal.as_ref())
        .map(|m| m.glass_transition_c);
    (
        truth.segments[0].peak_temperature_c,
        truth.mesh_temperature_max_c,
        glass,
    )
}

fn assert_cool_enough(t: &Target, what: &str) {
    let (wire, mesh, glass) = peaks(t);
    println!("{what}: peak wire {wire:.1} °C, peak mesh {mesh:.1} °C (glass transition {glass:?})");
    assert!(
        wire <= WIRE_TEMPERATURE_MAX_C,
        "{what}: the wire reached {wire:.1} °C"
    );
    if let Some(glass) = glass {
        assert!(
            mesh < glass,
            "{what}: the mesh reached {mesh:.1} °C (glass transition {glass} °C)"
        );
    }
}

suite! {
    /// The longest full-duty on-time the heat budget admits from cold (a closed loop with an
    /// unreachable target, cut by the heat budget).
    case longest_admitted_pulse_stays_below_limits_emulator_only(t) [sim] with TargetOptions::default() => {
        let b = t.board();
        let done = b.closed_loop_pulse(&ClosedLoopPulse { channel: 0, target_counts: 1023, max_on_ms: 2000, duty: Duty::FULL })?;
        b.sleep(ms(3000))?;
        println!("closed loop cut after {} ms", done.on_ms);
        assert_cool_enough(t, "longest admitted pulse");
        Ok(())
    }

    /// The longest pulse (max_on) at partial duties on three channels at once. The gates are
    /// PWM: the average coil power is proportional to the duty, so a heat account that
    /// integrates duty² under-counts partial-duty pulses.
    case long_partial_duty_pulses_stay_below_limits_emulator_only(t) [sim] with TargetOptions::default() => {
        let b = t.board();
        let max_on = ms(u64::from(b.limits().max_on_ms));
        let duties = [300u16, 450, 600];
        let mut admitted = Vec::new();
        for (channel, permille) in (0u8..).zip(duties) {
            match b.pulse(channel, max_on, Duty::from_permille(permille).unwrap()) {
                Ok(()) => admitted.push((channel, permille)),
                Err(Error::Refused(code)) => println!("duty {permille} ‰ for {max_on:?}: refused ({code})"),
                Err(e) => return Err(e.into()),
            }
        }
        b.sleep(max_on + ms(3000))?;
        let truth = lock_sim(t.sim().unwrap()).truth();
        let mut hottest = Vec::new();
        for (channel, permille) in admitted {
            let peak = truth.segments[usize::from(channel)].peak_temperature_c;
            println!("duty {permille} ‰ for {max_on:?}: admitted, peak wire {peak:.1} °C");
            hottest.push((permille, peak));
        }
        let glass = t.scene().and_then(|s| s.mesh_thermal.as_ref()).map(|m| m.glass_transition_c);
        println!("peak mesh {:.1} °C (glass transition {glass:?})", truth.mesh_temperature_max_c);
        let too_hot: Vec<_> = hottest.iter().filter(|(_, peak)| *peak > WIRE_TEMPERATURE_MAX_C).collect();
        assert!(too_hot.is_empty(), "{max_on:?} pulses admitted that overheat the wire ((duty ‰, peak °C)): {too_hot:?}");
        if let Some(glass) = glass {
            assert!(truth.mesh_temperature_max_c < glass, "the mesh reached {:.1} °C", truth.mesh_temperature_max_c);
        }
        Ok(())
    }

    /// One channel pulsed at full duty as often as the interlocks allow, for a minute.
    case sustained_pulsing_stays_below_limits_emulator_only(t) [sim] with TargetOptions::default() => {
        let b = t.board();
        let end = b.now() + Duration::from_secs(60);
        let (mut started, mut refused) = (0u32, 0u32);
        while b.now() < end {
            match b.pulse(0, ms(200), Duty::FULL) {
                Ok(()) => started += 1,
                Err(Error::Refused(_)) => refused += 1,
                Err(e) => return Err(e.into()),
            }
            b.sleep(ms(10))?;
        }
        println!("{started} pulses started, {refused} refused in 60 s");
        assert_cool_enough(t, "sustained pulsing");
        Ok(())
    }
}
