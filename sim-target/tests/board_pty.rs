//! The PTY server ([`meshworm_sim::serve::PtyServer`], behind `meshworm-bench serve`) gives a
//! pseudo-terminal that a host opens with `serialport` exactly as a real board, and a session
//! opens over it through the driver (twice: the server survives a host closing the port and
//! opening it again).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use meshworm_driver::Meshworm;
use meshworm_protocol::{PROTOCOL_VERSION, SCHEMA_HASH};
use meshworm_sim::scene::Scene;
use meshworm_sim::serve::{
    LoadSceneError, PtyServer, ServeError, ServeOptions, ServeSummary, load_scene,
};

struct Server {
    path: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<ServeSummary, ServeError>>>,
}

impl Server {
    fn finish(mut self) -> ServeSummary {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap().unwrap()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn start_server(scene: &str, options: &ServeOptions) -> Server {
    let mut server = PtyServer::open(&Scene::builtin(scene).unwrap(), options).unwrap();
    let path = server.path().to_owned();
    assert!(path.starts_with("/dev/"), "{path}");
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let thread = std::thread::spawn(move || server.run(&flag));
    Server {
        path,
        stop,
        thread: Some(thread),
    }
}

#[test]
fn served_paper_board_opens_a_session_over_pty_with_serialport() {
    let server = start_server("paper", &ServeOptions::default());
    {
        let board = Meshworm::builder()
            .port(&server.path)
            .baud(115_200)
            .open()
            .expect("open the PTY like a real board");
        let info = board.info();
        assert_eq!(info.protocol_version, PROTOCOL_VERSION);
        assert_eq!(info.schema_hash, SCHEMA_HASH);
        assert!(info.channels >= 5, "paper board has ≥ 5 channels: {info:?}");
    }
    // the host closed the port; the server keeps the slave alive, a new host can open it again
    let board = Meshworm::builder()
        .port(&server.path)
        .open()
        .expect("reopen the PTY");
    board.heartbeat().unwrap();
    drop(board);
    let summary = server.finish();
    assert!(summary.bytes_in > 0 && summary.bytes_out > 0, "{summary:?}");
}

#[test]
fn served_board_paced_at_9600_baud_still_opens_a_session() {
    let options = ServeOptions {
        seed: 3,
        baud: Some(9600),
        ..ServeOptions::default()
    };
    let server = start_server("pins-only", &options);
    let board = Meshworm::builder()
        .port(&server.path)
        .baud(9600)
        .timeout(Duration::from_millis(500))
        .open()
        .expect("open the PTY");
    board.heartbeat().unwrap();
}

#[test]
fn server_refuses_bad_options_and_scenes() {
    let scene = Scene::builtin("pins-only").unwrap();
    let speed = ServeOptions {
        speed: 0.0,
        ..ServeOptions::default()
    };
    assert!(matches!(
        PtyServer::open(&scene, &speed),
        Err(ServeError::BadSpeed(s)) if s == 0.0
    ));
    let baud = ServeOptions {
        baud: Some(0),
        ..ServeOptions::default()
    };
    assert!(matches!(
        PtyServer::open(&scene, &baud),
        Err(ServeError::BadBaud)
    ));
    assert!(matches!(
        load_scene("no-such-scene"),
        Err(LoadSceneError::Unknown { .. })
    ));
    assert!(matches!(
        load_scene("/nonexistent/scene.toml"),
        Err(LoadSceneError::Unknown { .. })
    ));
}

#[test]
fn server_stops_after_its_virtual_duration() {
    let options = ServeOptions {
        speed: 100.0,
        duration: Some(Duration::from_secs(2)),
        ..ServeOptions::default()
    };
    let mut server = PtyServer::open(&Scene::builtin("pins-only").unwrap(), &options).unwrap();
    let summary = server.run(&AtomicBool::new(false)).unwrap();
    assert_eq!(summary.virtual_time, Duration::from_secs(2));
    assert!(summary.damage.is_empty());
}
