//! Record, replay and fit (issue 13): recordings read back with the `mcap` crate, a lossless
//! recording at 115200 baud, sharded fits equal to the unsharded one, and the round trip over
//! a PTY — the emulator served with a changed scene, recorded with `--port`, fitted from
//! `paper`. Every scene change is relative to `paper`'s values of the day.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use std::collections::BTreeMap;
use std::path::Path;

use meshworm_sim::scene::Scene;
use serde_json::Value;
use support::bench;
use support::serve;

/// The tests of this file run one at a time: two of them pace an emulator to the wall clock
/// over a PTY, and sub-millisecond timing matters to the fit (see docs/recording.md, Fit).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Every message of a recording: (topic, JSON).
fn messages(path: &Path) -> Vec<(String, Value)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (
                m.channel.topic.clone(),
                serde_json::from_slice(&m.data).unwrap(),
            )
        })
        .collect()
}

fn run_ok(cmd: &mut assert_cmd::Command) -> String {
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "failed: {stderr}");
    String::from_utf8_lossy(&out.stdout).to_string()
}

#[test]
fn a_recording_reads_back_with_message_counts_equal_to_the_session_counters() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("pulse.mcap");
    run_ok(bench(dir.path()).args([
        "--seed",
        "5",
        "--record",
        file.to_str().unwrap(),
        "pulse",
        "--ms",
        "150",
        "--duty",
        "1",
        "--record-ms",
        "800",
    ]));
    let all = messages(&file);
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for (topic, _) in &all {
        *counts.entry(topic.clone()).or_default() += 1;
    }
    // the recorder's own per-topic counters of the session
    let end = &all
        .iter()
        .find(|(t, _)| t == "/meshworm/session_end")
        .unwrap()
        .1;
    let recorded: BTreeMap<String, u64> = serde_json::from_value(end["counts"].clone()).unwrap();
    assert_eq!(recorded, counts);
    // the client's and the board's counters at the end of the session
    let summary_at = all
        .iter()
        .position(|(t, _)| t == "/meshworm/session_summary")
        .unwrap();
    let summary = &all[summary_at].1;
    let before = &all[..summary_at];
    let count = |pred: &dyn Fn(&str, &Value) -> bool| {
        before.iter().filter(|(t, v)| pred(t, v)).count() as u64
    };
    let link = &summary["link"];
    let board = &summary["board_counters"];
    // every request frame the client sent is on /meshworm/frame/to_board, decoded, …
    let requests = count(&|t, v| t == "/meshworm/frame/to_board" && v["seq"].is_u64());
    assert_eq!(requests, link["frames_sent"].as_u64().unwrap());
    // … and every one the board took (the GetCounters included)
    assert_eq!(requests, board["frames_ok"].as_u64().unwrap());
    let decoded = count(&|t, _| t.starts_with("/meshworm/request/"));
    assert_eq!(decoded, requests);
    let events =
        count(&|t, v| t.starts_with("/meshworm/uplink/") && !v["reply"].as_bool().unwrap());
    assert_eq!(
        events,
        link["events"].as_u64().unwrap() + link["duplicate_events"].as_u64().unwrap()
    );
    let replies =
        count(&|t, v| t.starts_with("/meshworm/uplink/") && v["reply"].as_bool().unwrap());
    assert_eq!(
        replies,
        link["replies"].as_u64().unwrap() + link["stale_replies"].as_u64().unwrap()
    );
    let nacks = count(&|t, _| t == "/meshworm/uplink/Nack" || t == "/meshworm/uplink/Refused");
    assert_eq!(nacks, board["nacks"].as_u64().unwrap());
    // ground truth at the telemetry rate, the scene by name and hash, purposes
    assert_eq!(
        counts["/meshworm/truth"],
        counts["/meshworm/uplink/Telemetry"]
    );
    let session = &all
        .iter()
        .find(|(t, _)| t == "/meshworm/session")
        .unwrap()
        .1;
    assert_eq!(session["scene"]["name"], "paper");
    assert_eq!(session["scene"]["hash"].as_str().unwrap().len(), 64);
    assert!(counts["/meshworm/camera"] >= 10, "{counts:?}");
    let pulse = &all
        .iter()
        .find(|(t, _)| t == "/meshworm/request/Pulse")
        .unwrap()
        .1;
    assert!(
        pulse["purpose"].as_str().unwrap().contains("pulse"),
        "{pulse}"
    );
    // and replaying it on the same scene and seed gives back every reading and reply
    let out = run_ok(bench(dir.path()).args(["--json", "replay", file.to_str().unwrap()]));
    let r: Value = serde_json::from_str(&out).unwrap();
    let all_channels = r["hall_vs_replayed"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .clone();
    assert_eq!(all_channels["rms"], 0.0, "{r}");
    assert_eq!(
        r["agreement"]["replies"], r["agreement"]["replies_agree"],
        "{r}"
    );
}

#[test]
fn recording_at_115200_baud_with_the_fastest_telemetry_loses_no_frame() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let (mut server, pty) = serve(dir.path(), &["--baud", "115200", "serve", "--for-s", "30"]);
    let file = dir.path().join("fast.mcap");
    // 2 ms telemetry: the fastest 115200 baud carries for one sensor (a 16-byte frame takes
    // 1.4 ms; at 1 ms the board drops frames, says so, and the bench refuses the record)
    run_ok(bench(dir.path()).args([
        "--port",
        &pty,
        "--baud",
        "115200",
        "--record",
        file.to_str().unwrap(),
        "pulse",
        "--ms",
        "100",
        "--duty",
        "1",
        "--record-ms",
        "1500",
        "--sample-ms",
        "2",
    ]));
    let _ = server.kill();
    let all = messages(&file);
    // Every event frame carries the board's event counter; a telemetry frame also says how
    // many the board itself dropped since the last one (the line is slower than 1 ms frames).
    // So the counter's gaps must be exactly the board's declared drops: nothing was lost
    // between the board and the recording.
    let events: Vec<(u64, u64)> = all
        .iter()
        .filter(|(t, v)| t.starts_with("/meshworm/uplink/") && v["reply"] == false)
        .map(|(t, v)| {
            let dropped = if t == "/meshworm/uplink/Telemetry" {
                v["message"]["dropped"].as_u64().unwrap()
            } else {
                0
            };
            (v["seq"].as_u64().unwrap(), dropped)
        })
        .collect();
    let telemetry = all
        .iter()
        .filter(|(t, _)| t == "/meshworm/uplink/Telemetry")
        .count();
    assert!(telemetry > 500, "{telemetry} telemetry frames");
    let mut board_dropped = 0;
    for w in events.windows(2) {
        let gap = (w[1].0 + 65_536 - w[0].0 - 1) % 65_536;
        assert_eq!(
            gap, w[1].1,
            "an event frame is missing after event {}",
            w[0].0
        );
        board_dropped += gap;
    }
    let bad = all
        .iter()
        .filter(|(t, v)| t == "/meshworm/frame/to_host" && v["kind"] == "bad")
        .count();
    assert_eq!(bad, 0);
    let summary = &all
        .iter()
        .find(|(t, _)| t == "/meshworm/session_summary")
        .unwrap()
        .1;
    assert_eq!(summary["link"]["events_lost"], board_dropped, "{summary}");
    let events = all
        .iter()
        .filter(|(t, v)| t.starts_with("/meshworm/uplink/") && v["reply"] == false)
        .count() as u64;
    assert_eq!(
        events,
        summary["link"]["events"].as_u64().unwrap()
            + summary["link"]["duplicate_events"].as_u64().unwrap()
    );
    eprintln!(
        "115200 baud, 2 ms telemetry: {telemetry} telemetry frames recorded, {board_dropped} \
         dropped by the board (declared), 0 lost by the recording"
    );
}

/// `paper` with each key multiplied by its factor (and any extra lines), as a scene file.
fn changed_paper(dir: &Path, name: &str, changes: &[(&str, &str, f64)], extra: &str) -> String {
    let paper = Scene::builtin("paper").unwrap();
    let table: toml::Table = toml::from_str(&toml::to_string(&paper).unwrap()).unwrap();
    let mut over = toml::Table::new();
    for (section, key, factor) in changes {
        let v = table[*section][*key].as_float().unwrap();
        over.entry(section.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap()
            .insert(key.to_string(), toml::Value::Float(v * factor));
    }
    let mut text = format!(
        "base = \"paper\"\nname = \"{name}\"\ndescription = \"paper, changed\"\n{}",
        toml::to_string(&over).unwrap()
    );
    text.push_str(extra);
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().to_string()
}

fn fitted(out: &str) -> (Value, Value) {
    let v: Value = serde_json::from_str(out).unwrap();
    (v["fit"]["best"]["params"].clone(), v["validation"].clone())
}

#[test]
fn sharded_fits_merge_to_the_unsharded_result_bit_for_bit() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let truth = changed_paper(
        dir.path(),
        "truth",
        &[
            ("wire", "convection_w_m2k", 1.15),
            ("mesh", "braid_turns", 1.15),
        ],
        "",
    );
    let rec = dir.path().join("sweep.mcap");
    run_ok(bench(dir.path()).args([
        &format!("--sim={truth}"),
        "--record",
        rec.to_str().unwrap(),
        "sweep",
        "--currents-ma",
        "400",
        "--pulses-ms",
        "150",
        "--record-ms",
        "1500",
    ]));
    let fit = |out: &Path, extra: &[&str]| {
        let mut cmd = bench(out);
        cmd.env("SOURCE_DATE_EPOCH", "1700000000")
            .args(["--sim=paper", "fit", rec.to_str().unwrap()])
            .args([
                "--params",
                "wire.convection_w_m2k,mesh.braid_turns",
                "--starts",
                "4",
            ])
            .args(extra);
        run_ok(&mut cmd);
    };
    let whole = dir.path().join("whole");
    fit(&whole, &[]);
    let shards = dir.path().join("shards");
    for i in 0..4 {
        fit(&shards, &["--shard", &format!("{i}/4")]);
    }
    // a rerun of a shard reproduces its file
    let again = dir.path().join("again");
    fit(&again, &["--shard", "2/4"]);
    assert_eq!(
        std::fs::read(again.join("fit-shard-2-of-4.json")).unwrap(),
        std::fs::read(shards.join("fit-shard-2-of-4.json")).unwrap()
    );
    let merged = dir.path().join("merged");
    let mut cmd = bench(&merged);
    cmd.env("SOURCE_DATE_EPOCH", "1700000000")
        .args(["merge", shards.to_str().unwrap()]);
    run_ok(&mut cmd);
    for f in ["fit.json", "paper-fit.toml"] {
        let a = std::fs::read(whole.join(f)).unwrap();
        let b = std::fs::read(merged.join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the unsharded run and the merged shards"
        );
    }
    // an incomplete set is an infrastructure failure (exit 5), not a result
    std::fs::remove_file(shards.join("fit-shard-1-of-4.json")).unwrap();
    let out = bench(&merged)
        .args(["merge", shards.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(5));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing shard(s) 1/4"));
    // a parameter the data cannot resolve is reported so, never returned as a number: the
    // ground contact moves the body only, and single-segment pulses barely move it
    let out = run_ok(bench(&dir.path().join("unidentified")).args([
        "--json",
        "--sim=paper",
        "fit",
        rec.to_str().unwrap(),
        "--params",
        "wire.convection_w_m2k,ground.friction_coefficient",
    ]));
    let (params, _) = fitted(&out);
    let friction = &params[1];
    assert_eq!(friction["key"], "ground.friction_coefficient");
    assert!(friction["value"].is_null(), "{friction}");
    assert!(friction["not_identified"].is_string(), "{friction}");
    assert!(params[0]["value"].is_number(), "{}", params[0]);
}

#[test]
fn round_trip_over_the_pty_recovers_the_changed_parameters() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();

    // the "board": paper with its uncertain parameters changed, and its own sensor noise
    let changes = [
        ("wire", "convection_w_m2k", 1.15),
        ("mesh", "braid_turns", 1.15),
        ("mesh", "radial_stiffness_n_m", 0.87),
    ];
    let truth = changed_paper(
        dir.path(),
        "board",
        &changes,
        "[hall]\nnoise_counts_rms = 1.5\n",
    );
    let board = Scene::from_path(Path::new(&truth)).unwrap();
    let track = dir.path().join("track.csv");
    let seed = "11";
    let (mut server, pty) = serve(
        dir.path(),
        &[
            &format!("--sim={truth}"),
            "--seed",
            seed,
            "serve",
            "--for-s",
            "60",
            "--camera",
            track.to_str().unwrap(),
        ],
    );
    let pulses = dir.path().join("pulses.mcap");
    let gait = dir.path().join("gait.mcap");
    run_ok(bench(dir.path()).args([
        "--port",
        &pty,
        "--record",
        pulses.to_str().unwrap(),
        "sweep",
        "--full-scale-ma",
        "400",
        "--currents-ma",
        "300,400",
        "--pulses-ms",
        "150,250",
        "--record-ms",
        "2500",
    ]));
    run_ok(bench(dir.path()).args([
        "--port",
        &pty,
        "--record",
        gait.to_str().unwrap(),
        "gait",
        "--cycles",
        "3",
        "--settle-cycles",
        "1",
    ]));
    let _ = server.kill();
    let _ = server.wait();
    for rec in [&pulses, &gait] {
        run_ok(bench(dir.path()).args([
            "import-track",
            rec.to_str().unwrap(),
            track.to_str().unwrap(),
        ]));
    }
    let params = "wire.convection_w_m2k,mesh.braid_turns,mesh.radial_stiffness_n_m";
    let check = |params_json: &Value, what: &str| {
        for (section, key, _) in &changes {
            let dotted = format!("{section}.{key}");
            let truth_value = toml::from_str::<toml::Table>(&toml::to_string(&board).unwrap())
                .unwrap()[*section][*key]
                .as_float()
                .unwrap();
            let p = params_json
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["key"] == dotted.as_str())
                .unwrap();
            let value = p["value"]
                .as_f64()
                .unwrap_or_else(|| panic!("{what}: {dotted} not identified: {p}"));
            let se = p["standard_error"].as_f64().unwrap();
            let off = (value - truth_value).abs();
            eprintln!(
                "{what}: {dotted}: true {truth_value:.6} fitted {value:.6} ± {se:.2e} ({:+.3} %, {:.2} SE)",
                100.0 * (value / truth_value - 1.0),
                off / se
            );
            assert!(
                off <= 3.0 * se,
                "{what}: {dotted} {value} ± {se} vs {truth_value} (seed {seed})"
            );
            assert!(
                off <= 0.05 * truth_value,
                "{what}: {dotted} {value} vs {truth_value}"
            );
        }
    };
    // 1. pulses and gait, with the camera track: every changed parameter back. Four starts:
    // from paper itself LM can stop in a local minimum (h ≈ 180, braid_turns ≈ 0.83, radial
    // stiffness ≈ 520 N/m, cost ≈ 4.2e5 against ≈ 1.1e4 at the truth; note13_replay.md)
    let out = run_ok(bench(&dir.path().join("fit")).args([
        "--json",
        "--sim=paper",
        "fit",
        pulses.to_str().unwrap(),
        gait.to_str().unwrap(),
        "--params",
        params,
        "--stop-every-ms",
        "1",
        "--starts",
        "4",
    ]));
    check(&fitted(&out).0, "pulses + gait");
    // 2. held out: fitted on the single-segment pulses only, the gait replays far better.
    // The gait ran on the board the sweep had just warmed, so it is replayed after the
    // pulses (the fit's `--validate` and `replay --after` do so; replayed on a cold board even
    // the true scene misses it by 3.6 counts RMS, note13_replay.md).
    //
    // What is compared is the part of the residual a scene can remove. The recorded board's
    // hall noise (1.5 counts) and the replaying board's own (the paper's 0.5) leave a floor of
    // ≈ √(1.5² + 0.5² + 2/12) ≈ 1.63 counts RMS that no scene goes below, above a third of the
    // paper scene's ≈ 3.2 counts; so the floor is measured — the true parameters with the
    // paper's sensor noise, replayed the same way — and the criterion is on the excess over it:
    // the fitted scene's excess is under a third of the paper scene's.
    let quiet_truth = changed_paper(dir.path(), "truth-quiet", &changes, "");
    let out = run_ok(bench(dir.path()).args([
        "--json",
        &format!("--sim={quiet_truth}"),
        "replay",
        gait.to_str().unwrap(),
        "--after",
        pulses.to_str().unwrap(),
    ]));
    let r: Value = serde_json::from_str(&out).unwrap();
    let floor = r["hall_vs_replayed"].as_array().unwrap().last().unwrap()["rms"]
        .as_f64()
        .unwrap();
    let out = run_ok(bench(&dir.path().join("held-out")).args([
        "--json",
        "--sim=paper",
        "fit",
        pulses.to_str().unwrap(),
        "--params",
        params,
        "--stop-every-ms",
        "1",
        "--starts",
        "4",
        "--validate",
        gait.to_str().unwrap(),
    ]));
    let (_, validation) = fitted(&out);
    let v = &validation[0];
    let before = v["start_scene"]["vs_replayed"]["rms"].as_f64().unwrap();
    let after = v["fitted_scene"]["vs_replayed"]["rms"].as_f64().unwrap();
    let excess = |rms: f64| (rms * rms - floor * floor).max(0.0).sqrt();
    eprintln!(
        "held out gait: hall RMS {before:.3} counts with paper, {after:.3} fitted, {floor:.3} \
         true parameters (the floor); excess over the floor {:.3} vs {:.3} (ratio {:.3})",
        excess(before),
        excess(after),
        excess(after) / excess(before)
    );
    assert!(
        floor < before && after < before,
        "held-out gait: paper {before}, fitted {after}, truth {floor} (seed {seed})"
    );
    assert!(
        excess(after) < excess(before) / 3.0,
        "held-out gait: excess over the floor {floor}: fitted {after} vs paper {before} (seed {seed})"
    );
}
