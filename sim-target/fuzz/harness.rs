//! The scene loader under arbitrary text: shared by the cargo-fuzz target `scene_parse`
//! (`sim-target/fuzz`) and its bounded property-test version (`sim-target/tests/fuzz_scene.rs`,
//! in CI).
//!
//! Whatever the text, loading a scene (`Scene::from_toml`, the provisioning check, building the
//! emulated board, its first 20 ms) either works or returns a typed error whose message names
//! the file; it never panics.
#![allow(dead_code)]

use std::time::Duration;

use meshworm_sim::Sim;
use meshworm_sim::scene::{Scene, SceneError};

/// The name the text is loaded under (every `Invalid` error must name it).
pub const ORIGIN: &str = "fuzz.toml";

/// How far a text got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Refused by the parser or its range checks.
    Invalid,
    /// Parsed, but its hardware cannot be protected (refused at load).
    Unprotectable,
    /// Parsed, but the board could not be built (a typed `SimError`).
    NotBuilt,
    /// Built, and its physics failed with a typed error in the first 20 ms.
    PhysicsFailed,
    /// Built and ran 20 ms.
    Ran,
}

/// Loads `text` as a scene file as `meshworm-sim serve --scene FILE` would.
///
/// # Errors
/// A violated contract (the fuzz target panics on it): an error without a message, or an
/// `Invalid` error that does not name the file.
pub fn run(text: &str) -> Result<Outcome, String> {
    let scene = match Scene::from_toml(text, ORIGIN) {
        Ok(scene) => scene,
        Err(error) => {
            let message = error.to_string();
            if let SceneError::Invalid { .. } = &error
                && !message.starts_with(ORIGIN)
            {
                return Err(format!(
                    "an invalid scene's error does not name the file: {message}"
                ));
            }
            if message.trim().is_empty() {
                return Err(format!("an error without a message: {error:?}"));
            }
            return Ok(Outcome::Invalid);
        }
    };
    let _ = scene.active_models();
    let _ = scene.segments();
    if let Err((field, message)) = meshworm_sim::provision::check(&scene) {
        if field.is_empty() || message.is_empty() {
            return Err(format!(
                "an unprotectable scene without a reason: {field:?} {message:?}"
            ));
        }
        return Ok(Outcome::Unprotectable);
    }
    let _ = meshworm_sim::board::firmware_config(&scene);
    let mut sim = match Sim::new(&scene, 1) {
        Ok(sim) => sim,
        Err(error) => {
            if error.to_string().trim().is_empty() {
                return Err(format!("a board error without a message: {error:?}"));
            }
            return Ok(Outcome::NotBuilt);
        }
    };
    match sim.advance(Duration::from_millis(20)) {
        Ok(()) => Ok(Outcome::Ran),
        Err(error) => {
            if error.to_string().trim().is_empty() {
                return Err(format!("a physics error without a message: {error:?}"));
            }
            Ok(Outcome::PhysicsFailed)
        }
    }
}
