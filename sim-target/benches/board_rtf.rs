//! Real-time factor of the emulated board (simulated seconds per wall second, one core),
//! firmware, in-process link and host heartbeats included, running the short-wave gait on the
//! paper, worm-100 and stiff scenes.
//!
//! `cargo bench -p meshworm-sim --bench board_rtf` prints one `rtf` line per scene before the
//! criterion timings (each criterion iteration simulates `SIMULATED` of virtual time).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use meshworm_protocol::Request;
use meshworm_sim::host::{GaitKind, gait_for};
use meshworm_sim::scene::Scene;
use meshworm_sim::{Sim, shared};

// the driver's request/reply loop, as the board's tests use it
#[path = "../tests/host_support/mod.rs"]
mod host_support;
use host_support::SimHost;

const SCENES: [&str; 3] = ["paper", "worm-100", "stiff"];
const SIMULATED: Duration = Duration::from_secs(5);

fn rtf(c: &mut Criterion) {
    for name in SCENES {
        let scene = Scene::builtin(name).unwrap();
        let wall = std::time::Instant::now();
        match host_support::run_gait(&scene, 0, Some(GaitKind::Short), Duration::from_secs(25)) {
            Ok(r) => {
                let simulated = r.end.time_s - r.start.time_s;
                let wall = wall.elapsed();
                println!(
                    "rtf {name:<10} {:>10.0} x ({simulated:.1} s simulated in {wall:?})",
                    simulated / wall.as_secs_f64().max(1e-9)
                );
            }
            Err(e) => println!("rtf {name:<10} failed: {e}"),
        }
    }
    let mut group = c.benchmark_group("board_rtf_5s_gait");
    group.sample_size(10);
    for name in SCENES {
        let scene = Scene::builtin(name).unwrap();
        group.bench_function(name, |b| {
            b.iter_batched(
                || {
                    let sim = shared(Sim::new(&scene, 0).unwrap());
                    let mut host = SimHost::new(sim);
                    host.hello().unwrap();
                    host.request(&Request::StartGait(gait_for(&scene, GaitKind::Short, None)))
                        .unwrap();
                    host
                },
                |mut host| {
                    // a physics error ends the run early; the rtf line above reports it
                    let _ = host.sleep(SIMULATED);
                    host
                },
                criterion::BatchSize::PerIteration,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, rtf);
criterion_main!(benches);
