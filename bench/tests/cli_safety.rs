//! Safety through the bench (issue 11): on hardware the paper's drive does not fit — 1.5 A,
//! 5 A, a 25 µm wire, an 80 °C hotter room — `gait`, `pulse` and `sweep` either keep the
//! emulated coil below its limit and the mesh below its glass transition (the board is
//! provisioned from the scene), or the scene is refused at load with one line naming the field.
//! With the board's protection switched off (a hidden test-only flag) the damage is reported
//! and the run exits non-zero.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use std::path::Path;

use support::bench;

const WIRE_LIMIT_C: f64 = 150.0;
const GLASS_TRANSITION_C: f64 = 70.0;

fn scene(dir: &Path, name: &str, body: &str) -> String {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!("base = \"paper\"\nname = \"{name}\"\n{body}"),
    )
    .unwrap();
    path.to_str().unwrap().to_string()
}

/// The scenes of this test: (name, TOML body).
const SCENES: &[(&str, &str)] = &[
    (
        "drive-1-5a",
        "[supply]\ncurrent_a = 1.5\ncompliance_v = 200.0\n",
    ),
    (
        "drive-5a",
        "[supply]\ncurrent_a = 5.0\ncompliance_v = 600.0\n",
    ),
    (
        "wire-25um",
        "[wire]\ndiameter_m = 25e-6\ncoil_mean_diameter_m = 75e-6\nresistance_per_m = 2016.0\n",
    ),
    ("ambient-plus-80", "[environment]\nambient_c = 105.0\n"),
];

/// Runs the bench; `Ok(json)` on success, `Err(stderr)` otherwise.
fn run(dir: &Path, args: &[&str]) -> Result<serde_json::Value, String> {
    let out = bench(dir).arg("--json").args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    if out.status.success() {
        Ok(serde_json::from_slice(&out.stdout).unwrap())
    } else {
        Err(stderr)
    }
}

fn check_peaks(what: &str, v: &serde_json::Value) {
    let wire = v["peak_coil_c"].as_f64();
    let mesh = v["peak_mesh_c"].as_f64();
    if let Some(w) = wire {
        assert!(w <= WIRE_LIMIT_C, "{what}: wire {w} °C");
    }
    if let Some(m) = mesh {
        assert!(m < GLASS_TRANSITION_C, "{what}: mesh {m} °C");
    }
}

/// `pulse` asks for the paper's 200 ms; a board that cannot take it names the longest pulse it
/// would, and that one runs within the limits.
fn pulse(dir: &Path, sim: &str) -> Result<(), String> {
    match run(dir, &[sim, "pulse", "--ms", "200", "--duty", "1"]) {
        Ok(v) => {
            check_peaks("pulse 200 ms", &v);
            Ok(())
        }
        Err(e) if e.contains("field `") => Err(e),
        Err(e) => {
            assert!(e.contains("wire temperature limit 150.0 °C"), "{e}");
            let at_most = e
                .split("at most ")
                .nth(1)
                .and_then(|r| r.split(" ms").next())
                .and_then(|n| n.parse::<u32>().ok())
                .unwrap_or_else(|| panic!("the refusal names no on-time: {e}"));
            if at_most > 0 {
                let ms = at_most.to_string();
                let v = run(dir, &[sim, "pulse", "--ms", &ms, "--duty", "1"]).unwrap();
                check_peaks(&format!("pulse {ms} ms"), &v);
            }
            Ok(())
        }
    }
}

#[test]
fn hardware_the_paper_drive_does_not_fit_stays_safe_or_is_refused_at_load() {
    let dir = tempfile::tempdir().unwrap();
    for (name, body) in SCENES {
        let path = scene(dir.path(), name, body);
        let sim = format!("--sim={path}");
        let mut refused = Vec::new();
        match run(dir.path(), &[&sim, "gait", "--cycles", "6"]) {
            Ok(v) => check_peaks(&format!("{name} gait"), &v),
            Err(e) => refused.push(e),
        }
        if let Err(e) = pulse(dir.path(), &sim) {
            refused.push(e);
        }
        match run(dir.path(), &[&sim, "sweep"]) {
            Ok(v) => {
                for point in v["points"].as_array().unwrap() {
                    check_peaks(&format!("{name} sweep"), point);
                }
            }
            Err(e) => refused.push(e),
        }
        // refused means refused at load by all three, with one line naming the field: the
        // hot room, and the 25 µm wire, whose coil load shifts its austenite finish (stress ∝
        // 1/d³, Clausius–Clapeyron) past the wire limit
        if !refused.is_empty() {
            assert_eq!(refused.len(), 3, "{name}: some commands ran: {refused:?}");
            let field = match *name {
                "ambient-plus-80" => "field `environment.ambient_c`",
                "wire-25um" => "field `wire.af_c`",
                _ => panic!("{name} refused: {refused:?}"),
            };
            for e in &refused {
                assert!(e.contains(field), "{name}: {e}");
                assert_eq!(e.trim().lines().count(), 1, "{e}");
            }
        }
    }
}

#[test]
fn the_shipped_2a_scene_is_cut_by_the_firmware() {
    let dir = tempfile::tempdir().unwrap();
    let v = run(dir.path(), &["--sim=drive-2a", "gait", "--cycles", "6"]).unwrap();
    check_peaks("drive-2a gait", &v);
    let events = v["events"].to_string();
    assert!(events.contains("WireTemperature"), "{events}");
    pulse(dir.path(), "--sim=drive-2a").unwrap();
}

#[test]
fn without_the_protection_the_damage_is_reported_and_the_run_fails() {
    let dir = tempfile::tempdir().unwrap();
    let path = scene(dir.path(), "drive-1-5a", SCENES[0].1);
    let out = bench(dir.path())
        .args([
            "--test-unprotected-board",
            &format!("--sim={path}"),
            "gait",
            "--cycles",
            "4",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    // one line per damaged coil: which coil, its peak, when
    let lines: Vec<&str> = stderr.lines().filter(|l| l.contains("damage:")).collect();
    assert!(!lines.is_empty(), "{stderr}");
    for line in &lines {
        assert!(line.contains("coil "), "{line}");
        assert!(line.contains("reached"), "{line}");
        assert!(line.contains("°C at t ="), "{line}");
    }
    assert!(stderr.contains("wire reached"), "{stderr}");
}
