//! Provenance: which inputs produced a result. Every run writes `run.json` into its output
//! directory (at the start, `"status": "running"`, so a bad `--out` is found before anything
//! runs; again at the end with the outcome), and every `--json` result carries the same object
//! under `"provenance"`.
//!
//! The object names the command line, the bench's version and git commit, the seed (and
//! whether it was given), every target the run opened — a board by its handshake identity, an
//! emulated board by its scene's name, where it came from (built-in or a file path), the
//! SHA-256 of the effective scene (the merged TOML the emulator ran) and any overrides the
//! bench applied — and the start time and duration.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Instant, SystemTime};

use anyhow::{Context as _, Result};
use meshworm_protocol::BoardInfo;
use meshworm_sim::scene::Scene;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};

/// The bench's git commit, embedded at build time by `build.rs` ("unknown" outside git).
pub const GIT_COMMIT: &str = match option_env!("MESHWORM_GIT_COMMIT") {
    Some(commit) => commit,
    None => "unknown",
};

/// The bench's crate version.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Where a scene came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SceneOrigin {
    /// A built-in scene, by name.
    Builtin(String),
    /// A scene TOML file (as given on the command line).
    File(PathBuf),
}

impl SceneOrigin {
    /// "built-in" or the file path.
    pub fn describe(&self) -> String {
        match self {
            SceneOrigin::Builtin(_) => "built-in".to_string(),
            SceneOrigin::File(path) => path.display().to_string(),
        }
    }
}

/// SHA-256 (hex) of the effective scene: the TOML serialisation of what the emulator runs
/// (inheritance merged, defaults filled in), so two files that say the same thing hash alike
/// and a file that keeps `name = "paper"` but changes a field does not hash like the built-in.
pub fn scene_hash(scene: &Scene) -> String {
    let text = toml::to_string(scene).unwrap_or_else(|e| format!("unserialisable scene: {e}"));
    let digest = Sha256::digest(text.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// One line naming an emulated target: "built-in scene `paper`" or "scene `paper` from
/// warm.toml (sha256 1a2b3c4d5e6f)"; overrides appended.
pub fn scene_description(scene: &Scene, origin: &SceneOrigin, overrides: &[String]) -> String {
    let mut text = match origin {
        SceneOrigin::Builtin(name) if *name == scene.name => {
            format!("built-in scene `{}`", scene.name)
        }
        SceneOrigin::Builtin(name) => format!("scene `{}` (built-in `{name}`)", scene.name),
        SceneOrigin::File(path) => format!(
            "scene `{}` from {} (sha256 {})",
            scene.name,
            path.display(),
            &scene_hash(scene)[..12]
        ),
    };
    if !overrides.is_empty() {
        text.push_str(&format!(" with {}", overrides.join(", ")));
    }
    text
}

/// The provenance record of an emulated board.
pub fn scene_record(scene: &Scene, origin: &SceneOrigin, overrides: &[String], seed: u64) -> Value {
    json!({
        "kind": "emulator",
        "scene": scene.name,
        "source": origin.describe(),
        "scene_sha256": scene_hash(scene),
        "overrides": overrides,
        "seed": seed,
    })
}

/// The provenance record of a board, from its handshake (HelloReply).
pub fn board_record(info: &BoardInfo, port: &str, baud: u32) -> Value {
    let fw = info.firmware_version;
    json!({
        "kind": "board",
        "port": port,
        "baud": baud,
        "firmware_version": format!("{}.{}.{}", fw.major, fw.minor, fw.patch),
        "protocol_version": info.protocol_version,
        "schema_hash": format!("{:#018x}", info.schema_hash),
        "channels": info.channels,
        "adc_channels": info.adc_channels,
        "adc_bits": info.adc_bits,
    })
}

/// Every target opened in this process, in order, each once.
static TARGETS: Mutex<Vec<Value>> = Mutex::new(Vec::new());

/// Records a target (a second identical record is dropped).
pub fn record_target(record: Value) {
    let mut targets = TARGETS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if !targets.contains(&record) {
        targets.push(record);
    }
}

fn targets() -> Vec<Value> {
    TARGETS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .clone()
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Still running (the record written at the start).
    Running,
    /// Finished.
    Ok,
    /// Failed with an error.
    Failed,
    /// Stopped by Ctrl-C.
    Interrupted,
}

impl Status {
    fn as_str(self) -> &'static str {
        match self {
            Status::Running => "running",
            Status::Ok => "ok",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
        }
    }
}

/// The run being recorded.
#[derive(Debug, Clone)]
pub struct Run {
    /// The command line, program first.
    pub argv: Vec<String>,
    /// The subcommand.
    pub command: String,
    /// The seed in force.
    pub seed: u64,
    /// Whether `--seed` was given.
    pub seed_given: bool,
    started: SystemTime,
    clock: Instant,
}

impl Run {
    /// A run starting now.
    pub fn start(argv: Vec<String>, command: &str, seed: u64, seed_given: bool) -> Run {
        Run {
            argv,
            command: command.to_string(),
            seed,
            seed_given,
            started: SystemTime::now(),
            clock: Instant::now(),
        }
    }

    /// "seed 1 (default)" / "seed 7 (--seed)".
    pub fn seed_text(&self) -> String {
        format!(
            "seed {} ({})",
            self.seed,
            if self.seed_given { "--seed" } else { "default" }
        )
    }

    /// The provenance object.
    pub fn to_json(&self, status: Status, error: Option<&str>, files: &[PathBuf]) -> Value {
        json!({
            "schema": "meshworm-bench run/1",
            "command": self.command,
            "command_line": self.argv,
            "bench_version": VERSION,
            "git_commit": GIT_COMMIT,
            "seed": self.seed,
            "seed_source": if self.seed_given { "--seed" } else { "default" },
            "targets": targets(),
            "started_at": humantime::format_rfc3339_millis(self.started).to_string(),
            "duration_s": self.clock.elapsed().as_secs_f64(),
            "status": status.as_str(),
            "error": error,
            "files": files
                .iter()
                .filter_map(|f| f.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .collect::<Vec<_>>(),
        })
    }

    /// Writes `dir/run.json` (creating `dir`).
    pub fn write(
        &self,
        dir: &Path,
        status: Status,
        error: Option<&str>,
        files: &[PathBuf],
    ) -> Result<PathBuf> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the output directory {}", dir.display()))?;
        let path = dir.join("run.json");
        let text = serde_json::to_string_pretty(&self.to_json(status, error, files))
            .context("cannot encode run.json")?;
        std::fs::write(&path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_changed_scene_with_the_same_name_hashes_differently() {
        let builtin = Scene::builtin("paper").unwrap();
        let mut changed = builtin.clone();
        changed.environment.ambient_c += 1.0;
        assert_eq!(changed.name, "paper");
        assert_ne!(scene_hash(&builtin), scene_hash(&changed));
        assert_eq!(scene_hash(&builtin), scene_hash(&builtin.clone()));
        let origin = SceneOrigin::File(PathBuf::from("warm.toml"));
        let text = scene_description(&changed, &origin, &[]);
        assert!(
            text.contains("warm.toml") && text.contains("sha256"),
            "{text}"
        );
        let builtin_text = scene_description(&builtin, &SceneOrigin::Builtin("paper".into()), &[]);
        assert_eq!(builtin_text, "built-in scene `paper`");
    }

    #[test]
    fn the_record_names_version_commit_seed_and_time() {
        let run = Run::start(
            vec!["meshworm-bench".into(), "info".into()],
            "info",
            7,
            true,
        );
        let v = run.to_json(Status::Ok, None, &[]);
        assert_eq!(v["seed"], 7);
        assert_eq!(v["seed_source"], "--seed");
        assert_eq!(v["bench_version"], VERSION);
        assert!(!v["git_commit"].as_str().unwrap().is_empty());
        assert!(v["started_at"].as_str().unwrap().ends_with('Z'));
        assert!(v["duration_s"].as_f64().unwrap() >= 0.0);
    }
}
