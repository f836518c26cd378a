//! `perf`: measured budgets for the protocol, the link, the emulator, the numerics and memory,
//! each against its baseline in the same run (see `BENCHMARKS.md`).
//!
//! Always runs on the emulator and this machine's pseudo-terminals: the baselines need both
//! ends in this process, so `--port` and `--sim` are refused (exit 2) rather than ignored.

use anyhow::{Context as _, Result};
use clap::Args;

use super::Context;
use crate::output::Table;
use crate::output::table::num;
use crate::perf::{self, Options, Report};

/// `perf` options.
#[derive(Debug, Args, Clone)]
pub struct PerfArgs {
    /// Reduced mode: short runs and few repeats (seconds; rough figures, for smoke tests).
    #[arg(long)]
    pub quick: bool,
    /// Skip the numerics work-precision sweep (the slowest section).
    #[arg(long)]
    pub skip_numerics: bool,
    /// Skip the peak-RSS run of `meshworm-bench paper`.
    #[arg(long)]
    pub skip_memory: bool,
    /// Run only these sections (comma separated: protocol, link, emulator, numerics, memory).
    #[arg(long, value_delimiter = ',', value_parser = ["protocol", "link", "emulator", "numerics", "memory"])]
    pub only: Vec<String>,
}

/// Runs `perf`.
pub fn run(ctx: &Context, args: &PerfArgs) -> Result<()> {
    if let Some(port) = &ctx.global.port {
        crate::bail_usage!(
            "--port {}: `perf` measures the emulator and this machine's pseudo-terminals with \
             both ends in this process; it cannot run on a board",
            port.display()
        );
    }
    if ctx.global.sim.is_some() {
        crate::bail_usage!(
            "--sim: `perf` runs its own fixed set of scenes (paper, stiff, worm-100 …)"
        );
    }
    let exe = if args.skip_memory {
        None
    } else {
        std::env::current_exe().ok()
    };
    let options = Options {
        quick: args.quick,
        seed: ctx.global.seed,
        exe,
        skip_numerics: args.skip_numerics,
        only: args.only.clone(),
    };
    let report = perf::run(&options, &|line| ctx.out.note(line))?;
    let value = report.to_json()?;
    if ctx.out.is_json() {
        return ctx.out.json(&value);
    }
    print_report(ctx, &report);
    // the full figures as JSON next to the tables (what BENCHMARKS.md quotes)
    let dir = ctx.out.dir();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join("perf.json");
    let text = serde_json::to_string_pretty(&value).context("cannot encode the JSON result")?;
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    ctx.out.say(format!("wrote {}", path.display()));
    Ok(())
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| num(v, digits))
}

fn print_report(ctx: &Context, report: &Report) {
    let m = &report.machine;
    ctx.out.say(format!(
        "machine: {} ({} cores), load {:.2} {:.2} {:.2} at start, {:.2} {:.2} {:.2} at end{}",
        m.cpu,
        m.cores,
        m.load[0],
        m.load[1],
        m.load[2],
        report.load_end[0],
        report.load_end[1],
        report.load_end[2],
        if report.quick { " (quick mode)" } else { "" }
    ));

    let mut t = Table::new(&[
        "message",
        "bytes",
        "encode ns",
        "crc+cobs ns",
        "ratio",
        "decode ns",
        "cobs+crc ns",
        "ratio",
    ]);
    for k in &report.protocol {
        t.row(&[
            format!("{}::{}", k.direction, k.kind),
            k.frame_bytes.to_string(),
            num(k.encode_ns, 0),
            num(k.encode_baseline_ns, 0),
            num(k.encode_ratio, 2),
            num(k.decode_ns, 0),
            num(k.decode_baseline_ns, 0),
            num(k.decode_ratio, 2),
        ]);
    }
    ctx.out
        .say("\nprotocol (quick loop; `cargo bench -p meshworm-protocol` is the precise one)");
    ctx.out.say(t);

    let mut t = Table::new(&[
        "link",
        "exchange",
        "req B",
        "reply B",
        "round trips/s",
        "mean µs",
        "virtual ms",
    ]);
    let l = &report.link;
    for r in l
        .in_process
        .iter()
        .chain(&l.pty)
        .chain(&l.pty_fast_server)
        .chain(&l.pty_echo)
        .chain(&l.pty_fast_server_echo)
    {
        t.row(&[
            r.link.clone(),
            r.exchange.clone(),
            num(r.request_bytes, 1),
            num(r.reply_bytes, 1),
            num(r.per_second, 0),
            num(r.mean_us, 1),
            opt(r.virtual_ms, 3),
        ]);
    }
    ctx.out.say("\nlink round trips (driver request → reply)");
    ctx.out.say(t);
    let mut t = Table::new(&[
        "paced 115200 baud",
        "exchange",
        "req B",
        "reply B",
        "wire ms",
        "latency ms",
        "ratio",
    ]);
    for p in &l.paced {
        t.row(&[
            p.link.clone(),
            p.exchange.clone(),
            num(p.request_bytes, 1),
            num(p.reply_bytes, 1),
            num(p.wire_ms, 3),
            num(p.latency_ms, 3),
            num(p.ratio, 2),
        ]);
    }
    ctx.out.say(t);

    let mut t = Table::new(&[
        "scene",
        "segments",
        "simulated s",
        "wall s",
        "RTF",
        "µs/(seg·s)",
        "steps/s",
        "solves/s",
    ]);
    for r in report
        .emulator
        .scenes
        .iter()
        .chain(&report.emulator.scaling)
    {
        t.row(&[
            r.scene.clone(),
            r.segments.to_string(),
            num(r.simulated_s, 1),
            num(r.wall_s, 3),
            num(r.rtf, 0),
            num(r.us_per_segment_second, 2),
            num(r.steps_per_second, 0),
            num(r.mechanics_solves_per_second, 0),
        ]);
    }
    ctx.out
        .say("\nemulator real-time factor (driver + link + firmware + physics, one core)");
    ctx.out.say(t);

    if let Some(n) = &report.numerics {
        let mut t = Table::new(&[
            "method",
            "setting",
            "rel. error",
            "time s",
            "steps",
            "rejected",
            "f evals",
            "status",
        ]);
        for p in &n.points {
            t.row(&[
                p.method.clone(),
                p.label.clone(),
                if p.error.is_finite() {
                    format!("{:.2e}", p.error)
                } else {
                    "—".to_string()
                },
                if p.time_s.is_finite() {
                    num(p.time_s, 5)
                } else {
                    "—".into()
                },
                p.steps.to_string(),
                p.rejected.to_string(),
                p.evaluations.to_string(),
                p.failure
                    .clone()
                    .map_or("ok".into(), |f| format!("FAILED: {f}")),
            ]);
        }
        ctx.out.say(format!(
            "\nnumerics: scene {} over {} s (reference {} steps; cross-check {}); time to {:.0e}: default {}, RK4 {}, diffsol {}",
            n.scene,
            n.span_s,
            n.reference_steps,
            n.cross_check
                .as_ref()
                .map_or("none".to_string(), |(m, e)| format!("{m} agrees to {e:.1e}")),
            crate::perf::numerics::TARGET_ERROR,
            n.default_time_s.map_or("–".into(), |t| format!("{t:.2e} s")),
            n.rk4_time_s.map_or("–".into(), |t| format!("{t:.2e} s")),
            n.peer_times_s
                .iter()
                .map(|(m, t)| format!("{m} {}", t.map_or("–".into(), |t| format!("{t:.2e} s"))))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        ctx.out.say(t);
    }

    let h = report.headline();
    let mut t = Table::new(&["figure", "value", "goal"]);
    let rows: [(&str, String, &str); 16] = [
        (
            "PTY / raw echo round-trip rate",
            opt(h.pty_echo_ratio, 3),
            "≥ 0.7",
        ),
        (
            "  same, PTY server at 100x speed",
            opt(h.pty_fast_server_echo_ratio, 3),
            "(diagnostic)",
        ),
        (
            "paced latency / wire time (in-process)",
            opt(h.paced_latency_over_wire, 2),
            "≤ 1.1",
        ),
        (
            "paced latency / wire time (PTY)",
            opt(h.paced_pty_latency_over_wire, 2),
            "≤ 1.1",
        ),
        ("RTF paper", opt(h.rtf_paper, 0), "≥ 20000"),
        ("RTF stiff", opt(h.rtf_stiff, 0), ""),
        ("RTF worm-100", opt(h.rtf_worm100, 0), "≥ 1000"),
        (
            "wall time ∝ segments^p, fitted p",
            opt(h.segment_cost_exponent, 2),
            "≈ 1",
        ),
        (
            "cost per segment, 200 / 5",
            opt(h.segment_cost_200_over_5, 2),
            "≈ 1",
        ),
        (
            "stiff: default / best diffsol time at 1e-6",
            opt(h.stiff_default_over_peer_time, 3),
            "≤ 0.5",
        ),
        (
            "stiff: default / RK4 time at 1e-6",
            opt(h.stiff_default_over_rk4_time, 3),
            "≤ 0.1",
        ),
        (
            "stiff: smallest error of the default",
            h.accuracy_floor_default
                .map_or("–".into(), |e| format!("{e:.1e}")),
            "≤ 1e-8",
        ),
        (
            "protocol encode / CRC+COBS (geo-mean)",
            opt(h.protocol_encode_ratio, 2),
            "",
        ),
        (
            "protocol decode / COBS+CRC (geo-mean)",
            opt(h.protocol_decode_ratio, 2),
            "",
        ),
        (
            "firmware state, 8 channels (B)",
            h.firmware_state_bytes.map_or("–".into(), |b| b.to_string()),
            "",
        ),
        (
            "peak RSS of `paper` (KiB)",
            h.paper_peak_rss_kib.map_or("–".into(), |k| k.to_string()),
            "",
        ),
    ];
    for (name, value, goal) in rows {
        t.row(&[name.to_string(), value, goal.to_string()]);
    }
    ctx.out.say("\nsummary");
    ctx.out.say(t);
    for (section, error) in &report.errors {
        ctx.out.say(format!("not measured: {section}: {error}"));
    }
}
