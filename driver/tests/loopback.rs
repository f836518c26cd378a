//! The client against the real firmware core running in-process over fake gates
//! (`common::Loopback`, virtual 1 ms ticks): no emulator physics involved.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::time::Duration;

use common::Loopback;
use meshworm_driver::{
    Error, Event, FaultConfig, FaultDirections, FaultyLink, Meshworm, Transport,
};
use meshworm_protocol::{Duty, ErrorCode};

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

    // a pulse past max_on is refused by the firmware
    let too_long = Duration::from_millis(u64::from(info.limits.max_on_ms) + 1);
    assert!(matches!(
        client.pulse(1, too_long, Duty::FULL),
        Err(Error::Refused(ErrorCode::LimitExceeded))
    ));
    // cool-down right after a pulse
    client
        .pulse(3, Duration::from_millis(20), Duty::FULL)
        .unwrap();
    client.sleep(Duration::from_millis(30)).unwrap();
    assert!(matches!(
        client.pulse(3, Duration::from_millis(20), Duty::FULL),
        Err(Error::Refused(ErrorCode::CoolingDown))
    ));
    assert!(client.with_transport(|t| t.duties().iter().all(|&d| d == 0)));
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
    let client = Meshworm::builder()
        .transport(link)
        .retries(8)
        .open()
        .unwrap();
    let mut acked = 0u32;
    for i in 0..60u8 {
        let channel = i % 8;
        match client.pulse(channel, Duration::from_millis(5), Duty::FULL) {
            Ok(()) => acked += 1,
            Err(Error::Refused(_)) => {}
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
