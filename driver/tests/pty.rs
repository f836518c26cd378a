//! The client through `serialport` against the emulator behind a pseudo-terminal (the sim's
//! PTY server, run in-process on a thread), and Done-when 3: cutting the PTY mid-session.
//!
//! These tests run on the wall clock (the PTY server paces the board to it); nothing asserts
//! wall-clock durations — device-time facts are read from the emulator's ground truth.
#![cfg(all(feature = "sim", unix))]
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::io::{ErrorKind, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use meshworm_driver::{Error, Event, Meshworm, SerialTransport, SessionState};
use meshworm_protocol::Duty;
use meshworm_sim::SharedSim;
use meshworm_sim::link::lock_sim;
use meshworm_sim::scene::Scene;
use meshworm_sim::serve::{PtyServer, ServeOptions};
use serialport::{SerialPort, TTYPort};

/// The sim crate's PTY server on a thread.
struct Served {
    path: String,
    sim: SharedSim,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Served {
    fn start(scene: &str, seed: u64) -> Served {
        let options = ServeOptions {
            seed,
            ..ServeOptions::default()
        };
        let mut server = PtyServer::open(&Scene::builtin(scene).unwrap(), &options).unwrap();
        let path = server.path().to_owned();
        let sim = server.sim().clone();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        // the server (and with it the PTY master) is dropped when `run` returns
        let thread = std::thread::spawn(move || {
            let _ = server.run(&flag);
        });
        Served {
            path,
            sim,
            stop,
            thread: Some(thread),
        }
    }

    /// Stops the server and closes its PTY: for the host, the port vanishes.
    fn cut(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            thread.join().unwrap();
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        self.cut();
    }
}

/// A test-local PTY bridge onto an *existing* emulated board (to plug the same board back in
/// after a cut), paced to the wall clock like the sim's server.
struct Bridge {
    path: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Bridge {
    fn start(sim: SharedSim) -> Bridge {
        let (mut master, slave) = TTYPort::pair().unwrap();
        master.set_timeout(Duration::from_millis(1)).unwrap();
        let path = slave.name().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let _slave = slave;
            let wall = Instant::now();
            let start = lock_sim(&sim).now();
            let mut buf = [0u8; 512];
            while !flag.load(Ordering::Relaxed) {
                match master.read(&mut buf) {
                    Ok(n) if n > 0 => lock_sim(&sim).write_uart(&buf[..n]),
                    Ok(_) => {}
                    Err(e) if e.kind() == ErrorKind::TimedOut => {}
                    Err(_) => std::thread::sleep(Duration::from_millis(1)),
                }
                let mut board = lock_sim(&sim);
                let target = start + wall.elapsed();
                let now = board.now();
                if target > now {
                    board.advance(target - now).unwrap();
                }
                let n = board.read_uart(&mut buf);
                drop(board);
                if n > 0 {
                    let _ = master.write_all(&buf[..n]);
                }
            }
        });
        Bridge {
            path,
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn open(path: &str) -> Meshworm<SerialTransport> {
    Meshworm::builder()
        .port(path)
        .baud(115_200)
        .timeout(Duration::from_millis(300))
        .retries(3)
        .open()
        .unwrap()
}

#[test]
fn a_session_through_the_sim_pty_server() {
    let served = Served::start("pins-only", 11);
    let board = open(&served.path);
    assert_eq!(board.info().channels, 8);
    board
        .pulse(5, Duration::from_millis(200), Duty::FULL)
        .unwrap();
    board.sleep(Duration::from_millis(50)).unwrap();
    assert!(
        lock_sim(&served.sim).gate_duties()[5] > 0.0,
        "ground truth: on"
    );
    board.sleep(Duration::from_millis(300)).unwrap();
    assert_eq!(lock_sim(&served.sim).gate_duties()[5], 0.0);
    let on = lock_sim(&served.sim).gate_stats().max_on[5];
    assert!(
        on >= Duration::from_millis(199) && on <= Duration::from_millis(201),
        "{on:?}"
    );
    for _ in 0..50 {
        board.read_sensors(0, 8).unwrap();
    }
    let counters = board.counters().unwrap();
    assert!(counters.executed >= 53, "{counters:?}");
    assert_eq!(counters.frames_bad, 0);
    // the background heartbeat keeps the watchdog fed while the app does nothing
    std::thread::sleep(Duration::from_millis(1500));
    board.heartbeat().unwrap();
    assert!(
        board
            .take_events()
            .iter()
            .all(|e| !matches!(e, Event::WatchdogTripped(_)))
    );
    assert!(board.stats().heartbeats >= 1);
}

#[test]
fn cutting_the_pty_mid_session_reports_disconnected_and_reconnect_works() {
    let mut served = Served::start("pins-only", 12);
    let board = open(&served.path);
    let timeout_total = Duration::from_millis(300 * 4);
    let watchdog = Duration::from_millis(u64::from(board.info().limits.watchdog_ms));
    lock_sim(&served.sim).record_gate_history();
    board
        .pulse(
            0,
            Duration::from_millis(1500),
            Duty::from_permille(150).unwrap(),
        )
        .unwrap();
    let last_frame = lock_sim(&served.sim).now(); // the board saw our last frame before this
    assert!(lock_sim(&served.sim).gate_duties()[0] > 0.0);

    served.cut(); // the port vanishes mid-session
    let before = board.now();
    let error = board.read_sensors(0, 1).unwrap_err();
    let took = board.now() - before;
    println!(
        "after the cut: {error} (in {took:?} of the transport's clock; budget {timeout_total:?})"
    );
    assert!(matches!(error, Error::Disconnected(_)), "{error:?}");
    assert!(matches!(board.session(), SessionState::Disconnected(_)));
    assert!(
        matches!(board.heartbeat(), Err(Error::Disconnected(_))),
        "stays disconnected, no hang"
    );

    // ground truth: with the host gone, the board switched everything off within its watchdog
    let sim = served.sim.clone();
    {
        let mut board_sim = lock_sim(&sim);
        let until = last_frame + watchdog + Duration::from_millis(5);
        if board_sim.now() < until {
            let dt = until - board_sim.now();
            board_sim.advance(dt).unwrap();
        }
        assert!(board_sim.gate_duties().iter().all(|&d| d == 0.0));
        let off = board_sim
            .gate_history()
            .iter()
            .rev()
            .find(|e| e.channel == 0 && e.duty == 0.0)
            .copied()
            .expect("channel 0 switched off");
        println!(
            "last frame at {last_frame:?}, channel 0 off at {:?}: {:?} after (watchdog {watchdog:?})",
            off.time,
            off.time - last_frame
        );
        assert!(
            off.time <= last_frame + watchdog + Duration::from_millis(1),
            "{off:?}"
        );
    }

    // plug the same board back in on a new PTY and reconnect
    let bridge = Bridge::start(sim.clone());
    board.with_transport(|t| t.set_path(&bridge.path));
    let info = board.reconnect().unwrap();
    assert_eq!(info.channels, 8);
    assert_eq!(board.session(), SessionState::Open);
    board.heartbeat().unwrap();
    board.sleep(Duration::from_millis(50)).unwrap();
    let events = board.take_events();
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::WatchdogTripped(_))),
        "{events:?}"
    );
    board
        .pulse(1, Duration::from_millis(50), Duty::FULL)
        .unwrap();
    board.sleep(Duration::from_millis(20)).unwrap();
    assert!(
        lock_sim(&sim).gate_duties()[1] > 0.0,
        "the reconnected session drives the board"
    );
    drop(board); // all off, best effort, while the bridge still runs
    std::thread::sleep(Duration::from_millis(50));
    assert!(lock_sim(&sim).gate_duties().iter().all(|&d| d == 0.0));
    drop(bridge);
}

/// Points `link` at `target` atomically (as udev does for `/dev/serial/by-id/…` when an adapter
/// re-enumerates under another name).
fn relink(target: &str, link: &std::path::Path) {
    let tmp = link.with_extension("new");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).unwrap();
    std::fs::rename(&tmp, link).unwrap();
}

/// Done-when (issue 17): the PTY server is killed mid-gait and restarted — the port vanishes
/// and comes back under a new `/dev/pts/N` behind a stable name — and the reconnect policy
/// rides it out: re-handshake, the experiment told (an `Event::Reconnected`, a gap in the
/// telemetry stream), every channel known off, telemetry and limits put back; the application
/// restarts the gait on the new board.
#[test]
fn killing_and_restarting_the_pty_server_mid_gait_is_ridden_out() {
    use meshworm_driver::{GapCause, ReconnectPolicy, TelemetryItem};
    use meshworm_protocol::{Limits, SensorWindow, Subscription};

    let dir = std::env::temp_dir().join(format!("meshworm-reconnect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("board");
    let mut first = Served::start("paper", 31);
    relink(&first.path, &link);
    let policy = ReconnectPolicy {
        give_up_after: Duration::from_secs(20),
        retry_every: Duration::from_millis(100),
        ..ReconnectPolicy::default()
    };
    let board = Meshworm::builder()
        .port(link.to_str().unwrap())
        .baud(115_200)
        .timeout(Duration::from_millis(300))
        .retries(3)
        .reconnect(policy)
        .open()
        .unwrap();
    let lowered = Limits {
        max_on_ms: 1000,
        ..board.limits()
    };
    board.set_limits(&lowered).unwrap();
    let subscription = Subscription {
        period_ms: 20,
        sensors: SensorWindow { first: 0, count: 5 },
        channels_first: 0,
    };
    board.subscribe(&subscription).unwrap();
    let gait = meshworm_driver::gait::short_wave(5, 1000, 150, Duty::FULL, None);
    board.start_gait(&gait).unwrap();
    board.sleep(Duration::from_millis(1300)).unwrap(); // mid-gait
    let frames_before = board.telemetry_received();
    assert!(
        frames_before > 30,
        "{frames_before} telemetry frames before the kill"
    );
    let pulses_on_first: u32 = lock_sim(&first.sim).gate_stats().pulses.iter().sum();
    assert!(pulses_on_first >= 5, "the gait ran on the first server");

    // kill the server; restart it 800 ms later on a new PTY, behind the same name
    first.cut();
    let (tx, rx) = std::sync::mpsc::channel();
    let restarter = {
        let link = link.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(800));
            let second = Served::start("paper", 32);
            relink(&second.path, &link);
            tx.send(second.sim.clone()).unwrap();
            second
        })
    };
    // the application just keeps waiting; the policy rides the gap out
    board.sleep(Duration::from_millis(3000)).unwrap();
    let second_sim = rx.recv().unwrap();
    let second = restarter.join().unwrap();
    assert_eq!(board.session(), SessionState::Open);

    // the experiment is told …
    let events = board.take_events();
    let gap = events
        .iter()
        .find_map(|e| match e {
            Event::Reconnected(gap) => Some(gap.clone()),
            _ => None,
        })
        .unwrap_or_else(|| panic!("no Reconnected event: {events:?}"));
    println!("{gap}; boot info after it: {:?}", gap.boot);
    assert!(matches!(gap.cause, GapCause::Disconnected(_)), "{gap:?}");
    assert_eq!(
        gap.board_restarted(),
        Some(true),
        "a new server is a new board"
    );
    assert!(
        gap.duration() >= Duration::from_millis(700),
        "{:?}",
        gap.duration()
    );
    assert!(gap.attempts >= 2, "{gap:?}");
    assert_eq!(gap.restored_limits, Some(lowered));
    assert_eq!(gap.restored_subscription, Some(subscription));
    assert_eq!(board.limits(), lowered);
    // … and sees the gap in its telemetry stream, with everything off after it
    let items = board.take_telemetry_marked();
    let at = items
        .iter()
        .position(|i| matches!(i, TelemetryItem::Gap(_)))
        .expect("the gap is marked in the telemetry stream");
    assert_eq!(at as u64, gap.telemetry_index);
    let after: Vec<_> = items[at + 1..]
        .iter()
        .filter_map(|i| match i {
            TelemetryItem::Frame(f) => Some(f.clone()),
            TelemetryItem::Gap(_) => None,
        })
        .collect();
    assert!(
        after.len() >= 10,
        "telemetry flows again: {} frames",
        after.len()
    );
    assert!(
        after.iter().all(|f| f.channels_on == 0),
        "every channel off after the gap"
    );
    // ground truth on the new board: nothing on, nothing ever switched on
    assert!(
        lock_sim(&second_sim)
            .gate_duties()
            .iter()
            .all(|&d| d == 0.0)
    );
    assert_eq!(
        lock_sim(&second_sim)
            .gate_stats()
            .pulses
            .iter()
            .sum::<u32>(),
        0
    );
    // the application restarts the gait on the new board
    board.start_gait(&gait).unwrap();
    board.sleep(Duration::from_millis(1200)).unwrap();
    assert!(
        lock_sim(&second_sim)
            .gate_stats()
            .pulses
            .iter()
            .sum::<u32>()
            >= 3,
        "the restarted gait drives the new board"
    );
    drop(board);
    drop(second);
    let _ = std::fs::remove_dir_all(&dir);
}
