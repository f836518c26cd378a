//! `meshworm-bench perf`: measured budgets for the protocol, the link, the emulator, the
//! numerics and memory, each against its baseline in the same run (issue 8).
//!
//! Every section is measured independently; a section that cannot run here (no PTY, say)
//! records its error and leaves its figures empty instead of failing the whole report.

pub mod emulator;
pub mod link;
pub mod machine;
pub mod memory;
pub mod numerics;
pub mod protocol;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context as _, Result};
use meshworm_sim::scene::Scene;
use serde::{Deserialize, Serialize};

use self::emulator::RtfRun;
use self::link::{PacedLatency, RoundTrips};
use self::machine::Machine;
use self::memory::{FirmwareState, PeakRss};
use self::numerics::Numerics;
use self::protocol::KindCost;

/// What to run and how long.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Reduced mode: short runs, few repeats (for smoke tests; figures are rough).
    pub quick: bool,
    /// Emulator noise seed.
    pub seed: u64,
    /// The `meshworm-bench` executable whose `paper` command is measured for peak RSS
    /// (`None`: skip the memory run).
    pub exe: Option<PathBuf>,
    /// Skip the numerics sweep (the slowest section).
    pub skip_numerics: bool,
    /// Run only these sections (`protocol`, `link`, `emulator`, `numerics`, `memory`); empty =
    /// all.
    pub only: Vec<String>,
}

impl Options {
    /// Whether `section` runs.
    fn runs(&self, section: &str) -> bool {
        self.only.is_empty() || self.only.iter().any(|s| s == section)
    }
}

/// Round trips over the links, with the raw echo baseline.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Link {
    /// Driver ↔ emulator over the in-process link.
    pub in_process: Vec<RoundTrips>,
    /// Driver (`SerialTransport`) ↔ the sim's PTY server, unpaced, real-time speed.
    pub pty: Vec<RoundTrips>,
    /// The same with the server's virtual time at 100 × the wall clock (diagnostic: the
    /// firmware's 1 ms tick is then 10 µs of wall time).
    pub pty_fast_server: Vec<RoundTrips>,
    /// Raw PTY echo of the same frame sizes, interleaved with `pty`.
    pub pty_echo: Vec<RoundTrips>,
    /// Raw PTY echo interleaved with `pty_fast_server`.
    pub pty_fast_server_echo: Vec<RoundTrips>,
    /// Latency on a paced 115200-baud line against the wire time of the two frames.
    pub paced: Vec<PacedLatency>,
}

/// Emulator speed.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Emulator {
    /// Real-time factor of the built-in paper, stiff and worm-100 scenes.
    pub scenes: Vec<RtfRun>,
    /// Cost against segment count (the worm scene resized).
    pub scaling: Vec<RtfRun>,
}

/// Memory.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Memory {
    /// Peak RSS of `meshworm-bench paper`.
    pub paper: Option<PeakRss>,
    /// Peak RSS of this `perf` process so far (KiB).
    pub perf_self_peak_kib: Option<u64>,
    /// Firmware state sizes.
    pub firmware: Option<FirmwareState>,
}

/// Everything `perf` measured.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Report {
    /// The machine, with the load when the run started.
    pub machine: Machine,
    /// Load averages when the run ended.
    pub load_end: [f64; 3],
    /// Whether this was the reduced mode.
    pub quick: bool,
    /// Protocol cost per message kind.
    pub protocol: Vec<KindCost>,
    /// Link rates and latency.
    pub link: Link,
    /// Emulator speed.
    pub emulator: Emulator,
    /// Numerics work-precision.
    pub numerics: Option<Numerics>,
    /// Memory.
    pub memory: Memory,
    /// Sections that could not run, with why.
    pub errors: BTreeMap<String, String>,
}

/// The headline figures of a report (the keys `perf --json` prints at the top level).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Headline {
    /// Driver-over-PTY round trips/s over the raw PTY echo rate (goal ≥ 0.7), Heartbeat.
    pub pty_echo_ratio: Option<f64>,
    /// The same ratio with the PTY server's virtual time at 100 × the wall clock (the
    /// firmware's 1 ms tick shrunk to 10 µs of wall time: the driver + PTY + server cost alone).
    pub pty_fast_server_echo_ratio: Option<f64>,
    /// Driver-over-PTY round trips/s (Heartbeat).
    pub pty_round_trips_per_s: Option<f64>,
    /// Raw PTY echo round trips/s (Heartbeat frame sizes).
    pub pty_echo_round_trips_per_s: Option<f64>,
    /// Driver ↔ emulator in-process round trips/s (wall clock, Heartbeat).
    pub in_process_round_trips_per_s: Option<f64>,
    /// Paced 115200 baud, in-process (virtual time): latency / wire time (goal ≤ 1.1), worst
    /// exchange.
    pub paced_latency_over_wire: Option<f64>,
    /// Paced 115200 baud through the PTY server (wall time): latency / wire time, worst
    /// exchange.
    pub paced_pty_latency_over_wire: Option<f64>,
    /// Real-time factor of the paper scene (goal ≥ 10,000).
    pub rtf_paper: Option<f64>,
    /// Real-time factor of the stiff scene.
    pub rtf_stiff: Option<f64>,
    /// Real-time factor of the worm-100 scene (goal ≥ 500).
    pub rtf_worm100: Option<f64>,
    /// Wall µs per simulated second and segment at 200 over that at 5 segments (1 = linear).
    pub segment_cost_200_over_5: Option<f64>,
    /// Exponent p of a least-squares fit wall time ∝ segmentsᵖ over the table (1 = linear).
    pub segment_cost_exponent: Option<f64>,
    /// The default's run time to 1e-6 relative error on `stiff` over the fastest diffsol
    /// method's, same run (goal ≤ 0.5).
    pub stiff_default_over_peer_time: Option<f64>,
    /// The fastest diffsol method on `stiff`.
    pub stiff_best_peer: Option<String>,
    /// The default's run time to 1e-6 relative error over fixed-step RK4's, same run (goal
    /// ≤ 0.1; subnormals flushed).
    pub stiff_default_over_rk4_time: Option<f64>,
    /// The smallest error the default reaches on `stiff` (goal ≤ 1e-8).
    pub accuracy_floor_default: Option<f64>,
    /// Firmware state of the 8-channel board build (bytes, this host).
    pub firmware_state_bytes: Option<usize>,
    /// Peak RSS of `meshworm-bench paper` (KiB).
    pub paper_peak_rss_kib: Option<u64>,
    /// Geometric mean over message kinds of encode+frame time / CRC+COBS time.
    pub protocol_encode_ratio: Option<f64>,
    /// Geometric mean over message kinds of decode time / COBS+CRC time.
    pub protocol_decode_ratio: Option<f64>,
}

fn heartbeat(rows: &[RoundTrips]) -> Option<&RoundTrips> {
    rows.iter().find(|r| r.exchange.starts_with("Heartbeat"))
}

/// Least-squares slope of ln(wall per simulated s) against ln(segments).
fn scaling_exponent(runs: &[RtfRun]) -> Option<f64> {
    let points: Vec<(f64, f64)> = runs
        .iter()
        .filter(|r| r.segments > 0 && r.rtf > 0.0)
        .map(|r| ((r.segments as f64).ln(), (1.0 / r.rtf).ln()))
        .collect();
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let sxx: f64 = points.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
    let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

fn rtf_of(runs: &[RtfRun], scene: &str) -> Option<f64> {
    runs.iter().find(|r| r.scene == scene).map(|r| r.rtf)
}

impl Report {
    /// The headline figures.
    pub fn headline(&self) -> Headline {
        let pty = heartbeat(&self.link.pty).map(|r| r.per_second);
        let echo = heartbeat(&self.link.pty_echo).map(|r| r.per_second);
        let fast = heartbeat(&self.link.pty_fast_server).map(|r| r.per_second);
        let fast_echo = heartbeat(&self.link.pty_fast_server_echo).map(|r| r.per_second);
        let worst = |prefix: &str| {
            self.link
                .paced
                .iter()
                .filter(|p| p.link.starts_with(prefix))
                .map(|p| p.ratio)
                .reduce(f64::max)
        };
        let cost = |n: usize| {
            self.emulator
                .scaling
                .iter()
                .find(|r| r.segments == n)
                .map(|r| r.us_per_segment_second)
        };
        let ratio = |v: Vec<f64>| (!v.is_empty()).then(|| protocol::geometric_mean(v));
        Headline {
            pty_echo_ratio: pty.zip(echo).map(|(p, e)| p / e.max(1e-9)),
            pty_fast_server_echo_ratio: fast.zip(fast_echo).map(|(p, e)| p / e.max(1e-9)),
            pty_round_trips_per_s: pty,
            pty_echo_round_trips_per_s: echo,
            in_process_round_trips_per_s: heartbeat(&self.link.in_process).map(|r| r.per_second),
            paced_latency_over_wire: worst("in-process"),
            paced_pty_latency_over_wire: worst("pty"),
            rtf_paper: rtf_of(&self.emulator.scenes, "paper"),
            rtf_stiff: rtf_of(&self.emulator.scenes, "stiff"),
            rtf_worm100: rtf_of(&self.emulator.scenes, "worm-100"),
            segment_cost_200_over_5: cost(200).zip(cost(5)).map(|(a, b)| a / b.max(1e-12)),
            segment_cost_exponent: scaling_exponent(&self.emulator.scaling),
            stiff_default_over_peer_time: self
                .numerics
                .as_ref()
                .and_then(|n| n.default_over_peer_time),
            stiff_best_peer: self.numerics.as_ref().and_then(|n| n.best_peer.clone()),
            stiff_default_over_rk4_time: self
                .numerics
                .as_ref()
                .and_then(|n| n.default_over_rk4_time),
            accuracy_floor_default: self
                .numerics
                .as_ref()
                .and_then(|n| n.accuracy_floor_default),
            firmware_state_bytes: self.memory.firmware.as_ref().map(|f| f.channels_8),
            paper_peak_rss_kib: self.memory.paper.as_ref().map(|p| p.peak_kib),
            protocol_encode_ratio: ratio(self.protocol.iter().map(|k| k.encode_ratio).collect()),
            protocol_decode_ratio: ratio(self.protocol.iter().map(|k| k.decode_ratio).collect()),
        }
    }

    /// The JSON object `perf --json` prints: the headline keys at the top level, then the
    /// machine and every section in detail.
    ///
    /// # Errors
    /// Serialisation failed (cannot happen for these types).
    pub fn to_json(&self) -> Result<serde_json::Value> {
        let mut value = serde_json::to_value(self.headline()).context("headline")?;
        let detail = serde_json::to_value(self).context("report")?;
        if let (Some(top), serde_json::Value::Object(rest)) = (value.as_object_mut(), detail) {
            top.extend(rest);
        }
        Ok(value)
    }
}

/// Records `result` into `errors` under `section`; returns the value if any.
fn record<T>(errors: &mut BTreeMap<String, String>, section: &str, result: Result<T>) -> Option<T> {
    match result {
        Ok(v) => Some(v),
        Err(e) => {
            errors.insert(section.to_string(), format!("{e:#}"));
            None
        }
    }
}

/// Runs every section (or those of [`Options::only`]); `note` receives progress lines.
///
/// # Errors
/// Never for a section failure (recorded in [`Report::errors`]); only if the built-in scenes
/// themselves are missing.
pub fn run(options: &Options, note: &dyn Fn(&str)) -> Result<Report> {
    let machine = Machine::now();
    let quick = options.quick;
    let mut errors = BTreeMap::new();
    let paper = Scene::builtin("paper").context("no built-in `paper` scene")?;

    let mut protocol = Vec::new();
    if options.runs("protocol") {
        note("protocol: encode+frame and decode per message kind vs CRC+COBS");
        protocol = record(&mut errors, "protocol", protocol::measure(quick)).unwrap_or_default();
    }
    let mut link = Link::default();
    if options.runs("link") {
        note("link: driver round trips in-process, over the PTY server, raw PTY echo");
        link = measure_link(options, &paper, &mut errors);
    }
    let mut emulator = Emulator::default();
    if options.runs("emulator") {
        note("emulator: real-time factor of paper, stiff, worm-100; cost against segment count");
        emulator = measure_emulator(options, &mut errors)?;
    }
    let mut numerics = None;
    if options.runs("numerics") && !options.skip_numerics {
        note("numerics: work-precision on the stiff scene, default vs RK4 vs diffsol");
        numerics = record(&mut errors, "numerics", numerics::measure(quick));
    }
    let mut memory = Memory {
        firmware: Some(memory::firmware_state()),
        ..Memory::default()
    };
    if options.runs("memory") {
        note("memory: peak RSS of `meshworm-bench paper`, firmware state size");
        measure_paper_rss(options, &mut memory, &mut errors);
    }
    memory.perf_self_peak_kib = memory::own_vm_hwm_kib();

    Ok(Report {
        machine,
        load_end: machine::load(),
        quick,
        protocol,
        link,
        emulator,
        numerics,
        memory,
        errors,
    })
}

fn measure_link(options: &Options, paper: &Scene, errors: &mut BTreeMap<String, String>) -> Link {
    let seed = options.seed;
    let (count, paced_count) = if options.quick {
        (100, 10)
    } else {
        (3_000, 200)
    };
    let mut link = Link {
        in_process: record(
            errors,
            "link.in_process",
            link::in_process(paper, seed, count),
        )
        .unwrap_or_default(),
        ..Link::default()
    };
    let blocks = if options.quick { 2 } else { 10 };
    let paired = link::pty_against_echo(paper, seed, count, 1.0, blocks);
    if let Some((pty, echo)) = record(errors, "link.pty", paired) {
        link.pty = pty;
        link.pty_echo = echo;
    }
    let paired = link::pty_against_echo(paper, seed, count, 100.0, blocks);
    if let Some((pty, echo)) = record(errors, "link.pty_fast_server", paired) {
        link.pty_fast_server = pty;
        link.pty_fast_server_echo = echo;
    }
    let paced = link::paced_in_process(paper, seed, paced_count);
    if let Some(p) = record(errors, "link.paced_in_process", paced) {
        link.paced.extend(p);
    }
    if let Some(p) = record(
        errors,
        "link.paced_pty",
        link::paced_pty(paper, seed, paced_count),
    ) {
        link.paced.extend(p);
    }
    link
}

fn measure_emulator(options: &Options, errors: &mut BTreeMap<String, String>) -> Result<Emulator> {
    let seed = options.seed;
    let mut emulator = Emulator::default();
    let spans: [(&str, f64); 3] = if options.quick {
        [("paper", 5.0), ("stiff", 2.5), ("worm-100", 1.0)]
    } else {
        [("paper", 300.0), ("stiff", 100.0), ("worm-100", 30.0)]
    };
    let repeats = if options.quick { 1 } else { 3 };
    for (name, span) in spans {
        let result = Scene::builtin(name)
            .map_err(anyhow::Error::from)
            .and_then(|scene| emulator::rtf(&scene, seed, Duration::from_secs_f64(span), repeats));
        if let Some(r) = record(errors, &format!("emulator.{name}"), result) {
            emulator.scenes.push(r);
        }
    }
    let worm = Scene::builtin("worm-100").context("no built-in `worm-100` scene")?;
    let scaling_span = if options.quick { 0.5 } else { 30.0 };
    for n in emulator::SEGMENT_COUNTS {
        let result = emulator::worm_with_segments(&worm, n).and_then(|scene| {
            emulator::rtf(&scene, seed, Duration::from_secs_f64(scaling_span), repeats)
        });
        if let Some(r) = record(errors, &format!("emulator.segments {n}"), result) {
            emulator.scaling.push(r);
        }
    }
    Ok(emulator)
}

fn measure_paper_rss(
    options: &Options,
    memory: &mut Memory,
    errors: &mut BTreeMap<String, String>,
) {
    let Some(exe) = &options.exe else {
        return;
    };
    let out_dir = std::env::temp_dir().join(format!("meshworm-perf-paper-{}", std::process::id()));
    let out = out_dir.to_string_lossy().to_string();
    let mut args = vec!["--quiet", "--out", out.as_str(), "paper"];
    if options.quick {
        args.extend(["--cycles", "1", "--iterations", "1"]);
    }
    let limit = Duration::from_secs(if options.quick { 300 } else { 1200 });
    let result = memory::peak_rss_of(exe, &args, limit);
    let _ = std::fs::remove_dir_all(&out_dir);
    memory.paper = record(errors, "memory.paper", result);
    if let Some(p) = &memory.paper
        && !p.success
    {
        errors.insert(
            "memory.paper".into(),
            format!("`{}` did not exit successfully", p.command),
        );
    }
}
