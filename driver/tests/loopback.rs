//! The client against the real firmware core running in-process over fake gates
//! (`common::Loopback`, virtual 1 ms ticks): no emulator physics involved.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::time::Duration;

use common::Loopback;
use meshworm_driver::thermal::{ThermalLimit, ThermalModel};
use meshworm_driver::{
    Error, Event, FaultConfig, FaultDirections, FaultyLink, Meshworm, Transport,
};
use meshworm_firmware::Config;
use meshworm_protocol::{BootInfo, Duty, ErrorCode, LimitKind, Refusal, ResetCause};

#[test]
fn handshake_pulse_and_interlocks_on_the_real_firmware() {
    let client = Meshworm::builder()
        .transport(Loopback::new())
        .open()
        .unwrap();
    let info = client.info();
    assert_eq!(info.channels, 8);
    assert_eq!(info.protocol_version, meshworm_protocol::PROTOCOL_VERSION);

    client
        .pulse(2, Duration::from_millis(100), Duty::FULL)
        .unwrap();
    client.sleep(Duration::from_millis(10)).unwrap();
    assert!(client.with_transport(|t| t.duties()[2]) > 0, "channel 2 on");
    client.sleep(Duration::from_millis(150)).unwrap();
    assert_eq!(
        client.with_transport(|t| t.duties()[2]),
        0,
        "and off after its pulse"
    );

    // a pulse past max_on is refused by the firmware, naming the limit
    let max_on = info.limits.max_on_ms;
    let too_long = Duration::from_millis(u64::from(max_on) + 1);
    match client.pulse(1, too_long, Duty::FULL) {
        Err(Error::Limit(refusal)) => assert_eq!(
            refusal,
            Refusal {
                code: ErrorCode::LimitExceeded,
                limit: LimitKind::MaxOnTime,
                limit_value: i32::from(max_on),
                allowed: u32::from(max_on),
            }
        ),
        other => panic!("{other:?}"),
    }
    // cool-down right after a pulse: refused with the time left (the pulse ended 20 ms after
    // it started, the retry comes ≥ 30 ms after the start)
    let cooldown = info.limits.min_cooldown_ms;
    client
        .pulse(3, Duration::from_millis(20), Duty::FULL)
        .unwrap();
    client.sleep(Duration::from_millis(30)).unwrap();
    match client.pulse(3, Duration::from_millis(20), Duty::FULL) {
        Err(Error::Limit(r)) => {
            assert_eq!(
                (r.code, r.limit, r.limit_value),
                (
                    ErrorCode::CoolingDown,
                    LimitKind::MinCooldown,
                    i32::from(cooldown)
                )
            );
            let left = u32::from(cooldown) - 10;
            assert!(
                (left - 2..=left).contains(&r.allowed),
                "{r:?}: about {left} ms left"
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(client.with_transport(|t| t.duties().iter().all(|&d| d == 0)));
}

/// The board's thermal protection, predicted on the host with the driver's copy of the
/// firmware's model: a full-drive max_on pulse is refused with `Overheat`, naming the wire
/// limit and the on-time the model says fits now; exactly that on-time is then admitted.
#[test]
fn overheat_refusals_match_the_host_side_thermal_model() {
    let client = Meshworm::builder()
        .transport(Loopback::new())
        .open()
        .unwrap();
    let provisioning = client.provisioning();
    assert_eq!(provisioning, Config::ATMEGA88PA.provisioning);
    let model = ThermalModel::new(&provisioning).unwrap();
    let max_on = client.limits().max_on_ms;
    client.sleep(Duration::from_millis(500)).unwrap();
    // the loopback delivers a frame at the transport's time: the board's clock, ms since
    // power-on, when the channel was cold
    let at = u32::try_from(client.now().as_millis()).unwrap();
    let state = model.evolve(model.cold(), 0.0, at);
    let (predicted, binding) = model.allowed_on_ms(state, 1.0, 1.0, u32::from(max_on));
    assert_eq!(
        binding,
        Some(ThermalLimit::Wire),
        "the paper coil: the wire binds first"
    );
    assert!(
        predicted > 200 && predicted < u32::from(max_on),
        "{predicted}"
    );
    let refusal = match client.pulse(6, Duration::from_millis(u64::from(max_on)), Duty::FULL) {
        Err(Error::Limit(r)) => r,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        refusal,
        Refusal {
            code: ErrorCode::Overheat,
            limit: LimitKind::WireTemperature,
            limit_value: i32::from(provisioning.wire_limit_dc),
            allowed: predicted,
        }
    );
    // exactly `allowed` fits (the coil only cooled since: the admission can only grow)
    let ons_before = client.with_transport(|t| *t.gates[6].switch_ons.lock().unwrap());
    let start = client.now();
    client
        .pulse(
            6,
            Duration::from_millis(u64::from(refusal.allowed)),
            Duty::FULL,
        )
        .unwrap();
    client
        .sleep(Duration::from_millis(u64::from(refusal.allowed) - 1) - (client.now() - start))
        .unwrap();
    assert!(
        client.with_transport(|t| t.duties()[6]) > 0,
        "still on at allowed − 1 ms"
    );
    client.sleep(Duration::from_millis(2)).unwrap();
    assert_eq!(
        client.with_transport(|t| t.duties()[6]),
        0,
        "off after allowed ms"
    );
    let ons = client.with_transport(|t| *t.gates[6].switch_ons.lock().unwrap());
    assert_eq!(ons - ons_before, 1, "one pulse");
    // and the wire bound the board keeps is at its limit (150 °C less the model's margin)
    let now = u32::try_from(client.now().as_millis()).unwrap();
    let (wire_c, mesh_c) = client
        .with_transport(|t| {
            t.firmware
                .thermal_bounds_c(6, meshworm_firmware::Millis(now))
        })
        .unwrap();
    let limit_c = f64::from(provisioning.wire_limit_dc) / 10.0;
    assert!(
        wire_c <= limit_c && wire_c > limit_c - 3.0,
        "wire bound {wire_c:.1} °C after the longest admitted pulse"
    );
    assert!(mesh_c < f64::from(provisioning.mesh_limit_dc) / 10.0);
}

#[test]
fn provisioning_and_boot_info_come_from_the_firmware() {
    let client = Meshworm::builder()
        .transport(Loopback::new())
        .open()
        .unwrap();
    assert_eq!(client.provisioning(), Config::ATMEGA88PA.provisioning);
    client.sleep(Duration::from_millis(250)).unwrap();
    let now = u32::try_from(client.now().as_millis()).unwrap();
    assert_eq!(
        client.boot_info().unwrap(),
        BootInfo {
            cause: ResetCause::PowerOn,
            uptime_ms: now,
        },
        "the loopback's firmware booted at t = 0"
    );
}

#[test]
fn the_watchdog_trips_when_the_host_goes_silent() {
    let client = Meshworm::builder()
        .transport(Loopback::new())
        .open()
        .unwrap();
    client
        .pulse(
            0,
            Duration::from_millis(1500),
            Duty::from_permille(150).unwrap(),
        )
        .unwrap();
    // time passes on the board with nothing from the host (no client call, so no heartbeat)
    client.with_transport(|t| {
        let mut buf = [0u8; 64];
        let until = t.now() + Duration::from_millis(1200);
        while t.now() < until {
            let left = until - t.now();
            t.recv(&mut buf, left).unwrap();
        }
        assert!(
            t.duties().iter().all(|&d| d == 0),
            "watchdog switched everything off"
        );
    });
    // the next frame brings the WatchdogTripped event back
    client.heartbeat().unwrap();
    client.sleep(Duration::from_millis(5)).unwrap();
    let events = client.take_events();
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::WatchdogTripped(_))),
        "{events:?}"
    );
}

#[test]
fn retried_requests_execute_once_on_the_real_firmware() {
    // 30 % of the board's frames are lost, so many replies go missing and requests are resent.
    let config = FaultConfig {
        drop_frame: 0.3,
        directions: FaultDirections::ToHost,
        ..FaultConfig::default()
    };
    let seed = 7;
    let link = FaultyLink::new(Loopback::new(), config, seed);
    let faults = link.handle();
    // the most resends the driver allows: still inside the board's duplicate window
    let client = Meshworm::builder()
        .transport(link)
        .retries(meshworm_driver::MAX_RETRIES)
        .open()
        .unwrap();
    let mut acked = 0u32;
    for i in 0..60u8 {
        let channel = i % 8;
        match client.pulse(channel, Duration::from_millis(5), Duty::FULL) {
            Ok(()) => acked += 1,
            Err(e) if e.refusal_code().is_some() => {}
            Err(e) => panic!("seed {seed}: {e}"),
        }
        client.sleep(Duration::from_millis(150)).unwrap();
    }
    let switch_ons: u32 = client.with_transport(|t| {
        t.inner()
            .gates
            .iter()
            .map(|g| *g.switch_ons.lock().unwrap())
            .sum()
    });
    let counters = client.with_transport(|t| t.inner().firmware.counters());
    println!(
        "seed {seed}: acked {acked}, switch-ons {switch_ons}, {counters:?}, faults {}",
        faults.stats()
    );
    assert!(client.stats().retries > 0);
    assert!(
        counters.duplicates > 0,
        "retries were answered from the duplicate filter"
    );
    assert_eq!(
        switch_ons, acked,
        "every acknowledged pulse ran exactly once"
    );
    assert_eq!(counters.pulses, acked);
}
