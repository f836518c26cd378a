//! The emulated board runs the real firmware unchanged: a frame is handled at its arrival
//! instant and time-driven edges land on whole millisecond ticks (every edge within one tick of
//! its schedule), the coil heats in the ground truth, the UART paces bytes, resets restart the firmware
//! while the physics keeps going, and runs are deterministic.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_protocol::{
    ChannelSelect, Decoder, Duty, Hello, PROTOCOL_VERSION, Pulse, REQUEST_FRAME_MAX, Request,
    ResetCause, SCHEMA_HASH, UPLINK_FRAME_MAX, Uplink, encode_frame,
};
use meshworm_sim::clock::NS_PER_TICK;
mod host_support;
use host_support::SimHost;
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::{Sim, SimPort, shared};

fn frame(seq: u16, request: &Request) -> Vec<u8> {
    let mut buf = [0u8; REQUEST_FRAME_MAX];
    let n = encode_frame(seq, request, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn hello() -> Request {
    Request::Hello(Hello {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
    })
}

/// Reads from `port` until the reply to `seq` (or `limit` of virtual time) and returns it with
/// the virtual time it was complete.
fn reply(port: &mut SimPort, seq: u16, limit: Duration) -> Option<(Uplink, Duration)> {
    let mut decoder = Decoder::<UPLINK_FRAME_MAX>::new();
    let end = port.now() + limit;
    let mut buf = [0u8; 1];
    while port.now() < end {
        let n = port.read(&mut buf, end - port.now()).unwrap();
        if n == 1
            && let Some(Ok(env)) = decoder.push::<Uplink>(buf[0])
            && env.body.is_reply()
            && env.seq == seq
        {
            return Some((env.body, port.now()));
        }
    }
    None
}

#[test]
fn pulse_starts_at_arrival_ends_on_a_tick_and_the_coil_heats() {
    let scene = Scene::builtin("segment-bench").unwrap();
    let sim = shared(Sim::new(&scene, 1).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    let ambient = lock_sim(&sim).truth().segments[0].temperature_c;
    {
        let mut s = lock_sim(&sim);
        s.record_gate_history();
        // move off the tick grid: the request is written 0.4 ms after a tick
        s.advance(Duration::from_micros(400)).unwrap();
        assert_ne!(s.now().subsec_nanos() as u64 % NS_PER_TICK, 0);
    }
    let written_at = lock_sim(&sim).now();
    let pulse = Request::Pulse(Pulse {
        channel: 0,
        duration_ms: 200,
        duty: Duty::FULL,
    });
    assert_eq!(host.request(&pulse).unwrap(), Uplink::Ack);
    let peak = {
        let mut s = lock_sim(&sim);
        s.advance(Duration::from_millis(150)).unwrap();
        let during = s.truth();
        assert_eq!(s.gate_duties()[0], 1.0);
        s.advance(Duration::from_millis(300)).unwrap();
        during.segments[0].temperature_c
    };
    let s = lock_sim(&sim);
    let edges = s.gate_history();
    assert_eq!(edges.len(), 2, "{edges:?}");
    let on = edges[0];
    let off = edges[1];
    assert_eq!((on.channel, on.duty), (0, 1.0));
    assert_eq!((off.channel, off.duty), (0, 0.0));
    // on at the instant the (unpaced) request arrived, as the real board's RX interrupt does;
    // off at the firmware's poll 200 ms after the tick count it saw (⌊written_at⌋): 199.6 ms on,
    // within one tick of the schedule
    let written_ms =
        Duration::from_nanos((written_at.as_nanos() as u64) / NS_PER_TICK * NS_PER_TICK);
    assert_eq!(on.time, written_at);
    assert_eq!(off.time, written_ms + Duration::from_millis(200));
    assert_eq!(
        off.time.subsec_nanos() as u64 % NS_PER_TICK,
        0,
        "off on a tick"
    );
    let on_time = off.time - on.time;
    assert_eq!(on_time, Duration::from_micros(199_600));
    assert!(on_time > Duration::from_millis(199) && on_time <= Duration::from_millis(200));
    assert_eq!(s.gate_stats().max_on[0], on_time);
    assert_eq!(s.gate_stats().pulses[0], 1);
    assert_eq!(s.firmware_counters().pulses, 1);
    // the coil heated while the gate was on and the supply drew energy
    assert!(
        peak > ambient + 10.0,
        "coil at {peak} °C during the pulse, ambient {ambient} °C"
    );
    assert!(s.truth().energy_j > 0.0);
    assert_eq!(s.gate_duties(), vec![0.0]);
}

#[test]
fn unpaced_reply_comes_at_once() {
    let scene = Scene::builtin("pins-only").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut port = SimPort::new(sim.clone());
    lock_sim(&sim).advance(Duration::from_micros(5300)).unwrap();
    port.write(&frame(9, &hello()));
    let (body, at) = reply(&mut port, 9, Duration::from_millis(100)).unwrap();
    assert!(matches!(body, Uplink::HelloReply(_)));
    // no virtual time passes: the firmware handled the frame the instant it arrived
    assert_eq!(at, Duration::from_micros(5300));
}

#[test]
fn unpaced_round_trips_cost_no_virtual_time() {
    let scene = Scene::builtin("segment-bench").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    lock_sim(&sim).advance(Duration::from_micros(2700)).unwrap();
    let t0 = lock_sim(&sim).now();
    for _ in 0..50 {
        assert_eq!(host.request(&Request::Heartbeat).unwrap(), Uplink::Ack);
        let reply = host
            .request(&Request::ReadSensors(meshworm_protocol::SensorWindow {
                first: 0,
                count: 1,
            }))
            .unwrap();
        assert!(matches!(reply, Uplink::Sensors(_)), "{reply:?}");
    }
    assert_eq!(lock_sim(&sim).now(), t0);
}

#[test]
fn a_poll_and_a_receive_in_the_same_millisecond_both_take_effect() {
    let scene = Scene::builtin("pins-only").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    let pulse = |channel| {
        Request::Pulse(Pulse {
            channel,
            duration_ms: 10,
            duty: Duty::FULL,
        })
    };
    lock_sim(&sim).advance(Duration::from_micros(300)).unwrap();
    lock_sim(&sim).record_gate_history();
    let t0 = lock_sim(&sim).now();
    let t0_ms = Duration::from_millis(t0.as_millis() as u64);
    assert_eq!(host.request(&pulse(0)).unwrap(), Uplink::Ack);
    // to the tick where the pulse ends (the poll at t0_ms + 10 ms switches it off) and, in that
    // same millisecond, a pulse on the next channel: the receive after the poll switches it on
    {
        let mut s = lock_sim(&sim);
        let end = t0_ms + Duration::from_millis(10);
        let now = s.now();
        s.advance(end - now).unwrap();
        assert_eq!(s.gate_duties()[0], 0.0);
    }
    assert_eq!(host.request(&pulse(1)).unwrap(), Uplink::Ack);
    assert_eq!(lock_sim(&sim).gate_duties()[1], 1.0);
    // 0.6 ms later, still in that millisecond, a channel-off: the receive sees the same ms
    lock_sim(&sim).advance(Duration::from_micros(600)).unwrap();
    assert_eq!(
        host.request(&Request::ChannelOff(ChannelSelect::All))
            .unwrap(),
        Uplink::Ack
    );
    lock_sim(&sim).advance(Duration::from_millis(30)).unwrap();
    let s = lock_sim(&sim);
    let edges: Vec<(Duration, usize, f64)> = s
        .gate_history()
        .iter()
        .map(|e| (e.time, e.channel, e.duty))
        .collect();
    let tick = t0_ms + Duration::from_millis(10);
    assert_eq!(
        edges,
        vec![
            (t0, 0, 1.0),
            (tick, 0, 0.0),
            (tick, 1, 1.0),
            (tick + Duration::from_micros(600), 1, 0.0),
        ]
    );
    assert_eq!(s.firmware_counters().pulses, 2);
}

#[test]
fn a_paced_frame_switches_the_gate_when_its_delimiter_arrives() {
    let mut scene = Scene::builtin("pins-only").unwrap();
    scene.board.baud = Some(115_200);
    let byte = 10_000_000_000u64.div_ceil(115_200);
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    let request = frame(
        40,
        &Request::Pulse(Pulse {
            channel: 1,
            duration_ms: 50,
            duty: Duty::FULL,
        }),
    );
    let mut port = SimPort::new(sim.clone());
    {
        let mut s = lock_sim(&sim);
        s.advance(Duration::from_micros(100)).unwrap();
        s.record_gate_history();
    }
    let t0 = port.now();
    port.write(&request);
    lock_sim(&sim).advance(Duration::from_millis(80)).unwrap();
    let s = lock_sim(&sim);
    let edges = s.gate_history();
    assert_eq!(edges.len(), 2, "{edges:?}");
    let arrival = t0 + Duration::from_nanos(byte * request.len() as u64);
    assert_eq!((edges[0].time, edges[0].duty), (arrival, 1.0));
    let arrival_ms = Duration::from_millis(arrival.as_millis() as u64);
    assert_eq!(
        (edges[1].time, edges[1].duty),
        (arrival_ms + Duration::from_millis(50), 0.0)
    );
}

#[test]
fn paced_uart_delays_bytes_by_ten_bits_each() {
    let mut scene = Scene::builtin("pins-only").unwrap();
    scene.board.baud = Some(9600);
    let byte = Duration::from_nanos(10_000_000_000u64.div_ceil(9600));
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut port = SimPort::new(sim.clone());
    // let the Booted event drain first
    lock_sim(&sim).advance(Duration::from_millis(100)).unwrap();
    let mut sink = [0u8; 256];
    lock_sim(&sim).read_uart(&mut sink);
    let request = frame(3, &hello());
    let t0 = port.now();
    port.write(&request);
    let (body, at) = reply(&mut port, 3, Duration::from_millis(500)).unwrap();
    let Uplink::HelloReply(info) = body else {
        panic!("{body:?}")
    };
    let mut reply_frame = [0u8; UPLINK_FRAME_MAX];
    let reply_len = encode_frame(3, &Uplink::HelloReply(info), &mut reply_frame).unwrap();
    let min = byte * u32::try_from(request.len() + reply_len).unwrap();
    let elapsed = at - t0;
    assert!(
        elapsed >= min,
        "reply after {elapsed:?}, the line needs ≥ {min:?}"
    );
    // the firmware answers the instant the request's delimiter arrives and the reply leaves
    // back to back: the round trip is the wire time of the two frames
    assert_eq!(elapsed, min, "reply after {elapsed:?}, wire time {min:?}");
}

#[test]
fn read_times_out_in_virtual_time() {
    let scene = Scene::builtin("pins-only").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut port = SimPort::new(sim);
    let mut buf = [0u8; 256];
    assert!(port.read(&mut buf, Duration::from_millis(10)).unwrap() > 0); // Booted
    let t0 = port.now();
    assert_eq!(port.read(&mut buf, Duration::from_millis(750)).unwrap(), 0);
    assert_eq!(port.now() - t0, Duration::from_millis(750));
}

#[test]
fn link_cut_loses_bytes_until_restored() {
    let scene = Scene::builtin("pins-only").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut port = SimPort::new(sim.clone());
    port.set_cut(true);
    port.write(&frame(1, &hello()));
    assert!(reply(&mut port, 1, Duration::from_millis(50)).is_none());
    port.set_cut(false);
    port.write(&frame(2, &hello()));
    assert!(matches!(
        reply(&mut port, 2, Duration::from_millis(50)),
        Some((Uplink::HelloReply(_), _))
    ));
}

#[test]
fn reset_restarts_the_firmware_and_keeps_the_physics() {
    let scene = Scene::builtin("segment-bench").unwrap();
    let sim = shared(Sim::new(&scene, 4).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    let pulse = Request::Pulse(Pulse {
        channel: 0,
        duration_ms: 200,
        duty: Duty::FULL,
    });
    assert_eq!(host.request(&pulse).unwrap(), Uplink::Ack);
    let before = {
        let mut s = lock_sim(&sim);
        s.advance(Duration::from_millis(100)).unwrap();
        assert_eq!(s.gate_duties(), vec![1.0]);
        let before = s.truth();
        s.reset(ResetCause::BrownOut);
        // gates off at the reset instant, physics untouched
        assert_eq!(s.gate_duties(), vec![0.0]);
        assert_eq!(
            s.truth().segments[0].temperature_c,
            before.segments[0].temperature_c
        );
        assert_eq!(s.resets(), 1);
        before
    };
    // the driver reads the Booted event and stops there (the session is gone): fine
    host.sleep(Duration::from_millis(50)).ok();
    lock_sim(&sim).advance(Duration::from_millis(50)).unwrap();
    assert!(
        host.events()
            .iter()
            .any(|e| matches!(e, Uplink::Booted(b) if b.cause == ResetCause::BrownOut)),
        "{:?}",
        host.events()
    );
    let s = lock_sim(&sim);
    assert!(s.truth().time_s > before.time_s);
    assert_eq!(s.gate_duties(), vec![0.0]);
    // the restarted firmware has fresh counters and no session: the pulse is not resumed
    assert_eq!(s.firmware_counters().pulses, 0);
}

#[test]
fn firmware_build_follows_the_scene_channel_count() {
    for (name, n) in [
        ("pins-only", 8),
        ("paper", 8),
        ("segment-bench", 8),
        ("worm-100", 128),
    ] {
        let sim = Sim::new(&Scene::builtin(name).unwrap(), 0).unwrap();
        assert_eq!(sim.firmware_channels(), n, "{name}");
        assert_eq!(
            sim.gate_duties().len(),
            Scene::builtin(name).unwrap().board.channels
        );
    }
    let mut scene = Scene::builtin("pins-only").unwrap();
    scene.board.channels = 300;
    assert!(Sim::new(&scene, 0).is_err());
}

#[test]
fn hello_reports_the_scene_board() {
    let scene = Scene::builtin("worm-100").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let info = SimHost::new(sim).hello().unwrap();
    assert_eq!(usize::from(info.channels), 128);
    assert_eq!(info.limits.max_channels_on, 20);
}

#[test]
fn emergency_stop_switches_everything_off_at_the_tick() {
    let scene = Scene::builtin("pins-only").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    for ch in 0..3 {
        let pulse = Request::Pulse(Pulse {
            channel: ch,
            duration_ms: 200,
            duty: Duty::FULL,
        });
        assert_eq!(host.request(&pulse).unwrap(), Uplink::Ack);
    }
    assert_eq!(
        lock_sim(&sim)
            .gate_duties()
            .iter()
            .filter(|&&d| d > 0.0)
            .count(),
        3
    );
    // a fourth channel is over the supply budget: refused, nothing switched
    let fourth = Request::Pulse(Pulse {
        channel: 3,
        duration_ms: 200,
        duty: Duty::FULL,
    });
    assert!(matches!(
        host.request(&fourth).unwrap(),
        Uplink::Refused(r) if r.limit == meshworm_protocol::LimitKind::MaxChannelsOn && r.allowed == 0
    ));
    assert_eq!(
        host.request(&Request::ChannelOff(ChannelSelect::All))
            .unwrap(),
        Uplink::Ack
    );
    let s = lock_sim(&sim);
    assert!(s.gate_duties().iter().all(|&d| d == 0.0));
    assert_eq!(s.gate_stats().max_channels_on, 3);
}

#[test]
fn same_seed_same_bits() {
    let run = |seed: u64| {
        let scene = Scene::builtin("segment-bench").unwrap();
        let sim = shared(Sim::new(&scene, seed).unwrap());
        let mut host = SimHost::new(sim.clone());
        host.hello().unwrap();
        let pulse = Request::Pulse(Pulse {
            channel: 0,
            duration_ms: 200,
            duty: Duty::FULL,
        });
        host.request(&pulse).unwrap();
        let sensors = host
            .request(&Request::ReadSensors(meshworm_protocol::SensorWindow {
                first: 0,
                count: 1,
            }))
            .unwrap();
        host.sleep(Duration::from_secs(2)).unwrap();
        let t = lock_sim(&sim).truth();
        (format!("{t:?}"), format!("{sensors:?}"))
    };
    assert_eq!(run(11), run(11));
}

#[test]
fn recorder_samples_at_its_interval() {
    let scene = Scene::builtin("segment-bench").unwrap();
    let mut sim = Sim::new(&scene, 0).unwrap();
    sim.start_recording(Duration::from_millis(10));
    sim.advance(Duration::from_millis(1000)).unwrap();
    let rec = sim.take_recording().unwrap();
    assert_eq!(rec.samples.len(), 101);
    for (k, sample) in rec.samples.iter().enumerate() {
        assert!((sample.truth.time_s - k as f64 * 0.01).abs() < 1e-9);
    }
    assert!(rec.peak_coil_temperature_c.is_finite());
}

#[test]
fn shared_sim_crosses_threads() {
    let scene = Scene::builtin("pins-only").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let reader = sim.clone();
    let handle = std::thread::spawn(move || {
        let mut host = SimHost::new(sim);
        host.hello().unwrap();
        host.sleep(Duration::from_secs(1)).unwrap();
    });
    handle.join().unwrap();
    assert!(lock_sim(&reader).now() >= Duration::from_secs(1));
}

#[test]
fn silent_host_trips_the_watchdog_and_gates_go_off() {
    let scene = Scene::builtin("pins-only").unwrap();
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut host = SimHost::new(sim.clone());
    let info = host.hello().unwrap();
    let pulse = Request::Pulse(Pulse {
        channel: 0,
        duration_ms: 2000,
        duty: Duty::FULL,
    });
    // a 2 s full-drive pulse would take the (paper-provisioned) coil past 150 °C: refused,
    // naming the limit and the longest pulse it would take
    assert!(matches!(
        host.request(&pulse).unwrap(),
        Uplink::Refused(r) if r.code == meshworm_protocol::ErrorCode::Overheat && r.allowed > 200 && r.allowed < 400
    ));
    let gait = meshworm_protocol::Gait {
        waves: 1,
        wave_length: 1,
        segments: 8,
        period_ms: 800,
        pulse_ms: 50,
        duty: Duty::FULL,
        direction: meshworm_protocol::Direction::Forward,
        cycles: None,
    };
    assert_eq!(
        host.request(&Request::StartGait(gait)).unwrap(),
        Uplink::Ack
    );
    let mut s = lock_sim(&sim);
    let t0 = s.now();
    s.record_gate_history();
    // no heartbeats: the firmware's watchdog stops the gait after watchdog_ms
    s.advance(Duration::from_secs(3)).unwrap();
    let last_on = s
        .gate_history()
        .iter()
        .filter(|e| e.duty > 0.0)
        .map(|e| e.time)
        .max()
        .unwrap();
    assert!(last_on - t0 < Duration::from_millis(u64::from(info.limits.watchdog_ms)));
    assert!(s.gate_duties().iter().all(|&d| d == 0.0));
}

mod interlocks {
    use super::*;
    use proptest::prelude::*;

    #[derive(Debug, Clone)]
    enum Op {
        Pulse {
            channel: u8,
            duration_ms: u16,
            permille: u16,
        },
        Off,
        Wait {
            ms: u16,
        },
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            4 => (
                prop_oneof![8 => Just(0u8), 1 => 1u8..10],
                prop_oneof![6 => 1u16..400, 1 => 400u16..3000],
                prop_oneof![4 => Just(1000u16), 1 => 0u16..1100],
            )
                .prop_map(|(channel, duration_ms, permille)| Op::Pulse {
                    channel,
                    duration_ms,
                    permille
                }),
            1 => Just(Op::Off),
            3 => (0u16..400).prop_map(|ms| Op::Wait { ms }),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

        /// Whatever the host sends, the gate history the board observes keeps the firmware's
        /// interlocks: no pulse longer than max_on, never more than max_channels_on at once,
        /// and the coil on the segment bench stays far from damage.
        #[test]
        fn any_request_sequence_keeps_the_interlocks(ops in proptest::collection::vec(op(), 1..40)) {
            let scene = Scene::builtin("segment-bench").unwrap();
            let sim = shared(Sim::new(&scene, 0).unwrap());
            let mut host = SimHost::new(sim.clone());
            let info = host.hello().unwrap();
            lock_sim(&sim).start_recording(Duration::from_millis(5));
            for op in ops {
                match op {
                    Op::Pulse { channel, duration_ms, permille } => {
                        let duty = Duty::from_permille(permille).unwrap_or(Duty::FULL);
                        let reply = host.request(&Request::Pulse(Pulse { channel, duration_ms, duty })).unwrap();
                        prop_assert!(matches!(reply, Uplink::Ack | Uplink::Nack(_) | Uplink::Refused(_)));
                    }
                    Op::Off => {
                        host.request(&Request::ChannelOff(ChannelSelect::All)).unwrap();
                    }
                    Op::Wait { ms } => host.sleep(Duration::from_millis(u64::from(ms))).unwrap(),
                }
            }
            host.sleep(Duration::from_secs(3)).unwrap();
            let mut s = lock_sim(&sim);
            let stats = s.gate_stats();
            let max_on = Duration::from_millis(u64::from(info.limits.max_on_ms));
            prop_assert!(stats.max_on.iter().all(|d| *d <= max_on), "{stats:?}");
            prop_assert!(stats.max_channels_on <= usize::from(info.limits.max_channels_on));
            prop_assert!(s.gate_duties().iter().all(|&d| d == 0.0));
            let rec = s.take_recording().unwrap();
            // the heat account bounds the wire temperature for any sequence (≈ 225 °C seen at
            // 400 mA with the default heat budget: hot, but far from annealing the NiTi)
            prop_assert!(
                rec.peak_coil_temperature_c < 300.0,
                "peak coil {} °C, mesh {} °C",
                rec.peak_coil_temperature_c,
                rec.peak_mesh_temperature_c
            );
        }
    }
}

#[test]
fn slow_line_backs_up_into_the_firmware_queue() {
    let mut scene = Scene::builtin("pins-only").unwrap();
    scene.board.baud = Some(2400); // 240 bytes/s
    let sim = shared(Sim::new(&scene, 0).unwrap());
    let mut host = SimHost::new(sim.clone());
    host.hello().unwrap();
    let subscribe = Request::Subscribe(meshworm_protocol::Subscription {
        period_ms: 5,
        sensors: meshworm_protocol::SensorWindow { first: 0, count: 8 },
        channels_first: 0,
    });
    assert_eq!(host.request(&subscribe).unwrap(), Uplink::Ack);
    let mut port = SimPort::new(sim.clone());
    let t0 = port.now();
    let mut received = 0usize;
    let mut buf = [0u8; 256];
    while port.now() - t0 < Duration::from_secs(2) {
        received += port.read(&mut buf, Duration::from_millis(50)).unwrap();
    }
    let elapsed = (port.now() - t0).as_secs_f64();
    // the line never carries more than its baud allows (plus one byte of rounding)
    assert!(
        received as f64 <= 240.0 * elapsed + 1.0,
        "{received} bytes in {elapsed} s"
    );
    assert!(
        received as f64 >= 0.8 * 240.0 * elapsed,
        "the line stays busy: {received}"
    );
    // telemetry the line could not carry was dropped by the firmware, not by the board
    assert!(lock_sim(&sim).firmware_counters().telemetry_dropped > 0);
}
