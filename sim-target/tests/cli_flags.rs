//! `meshworm-sim` takes the scene and the seed as `meshworm-bench` does: `--sim SCENE|FILE`
//! (`--scene` kept as an alias) and `--seed N` with the default 1.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::process::Command;

fn sim(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_meshworm-sim"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn scene_and_seed_flags_match_the_bench() {
    for sub in ["run", "serve"] {
        let (ok, help, _) = sim(&[sub, "--help"]);
        assert!(ok);
        assert!(help.contains("--sim <SCENE|FILE>"), "{sub}: {help}");
        let lines: Vec<&str> = help.lines().collect();
        let at = lines
            .iter()
            .position(|l| l.trim_start().starts_with("--seed <N>"))
            .unwrap_or_else(|| panic!("{sub}: {help}"));
        let entry = lines[at..(at + 5).min(lines.len())].join("\n");
        assert!(entry.contains("[default: 1]"), "{sub}: {entry}");
    }
    let (ok, out, err) = sim(&["run", "--sim", "segment-bench", "--seconds", "0.2"]);
    assert!(ok, "{err}");
    assert!(out.contains("scene segment-bench"), "{out}");
    let (ok, out, err) = sim(&["run", "--scene", "segment-bench", "--seconds", "0.2"]);
    assert!(ok, "the old name still works: {err}");
    assert!(out.contains("scene segment-bench"), "{out}");
    assert!(!out.contains('‰'), "duty as a fraction: {out}");
}
