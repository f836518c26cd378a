//! Scenes: what a simulation run contains, read from TOML.
//!
//! A scene is a TOML file. The built-in scenes (`scenes/*.toml`) are compiled into the crate with
//! `include_str!`, so the default (`paper`) needs no file on disk. Every table uses
//! `deny_unknown_fields`: a misspelt key is an error that names the file, the line and the field.
//!
//! **Only the models a scene needs are built.** A physics section that is absent is not built
//! and not stepped: `pins-only` has a `[board]` and a constant `[hall]` only; `segment-bench`
//! has no `[tendons]` and no `[ground]`; `thermal-only` has no `[phase]` (no transformation), no
//! mechanics. [`Scene::active_models`] lists what is active.
//!
//! A scene may start from another built-in scene with `base = "paper"` and override single
//! keys; `without = ["ground", "tendons"]` removes whole sections of the base.
//!
//! ```
//! use meshworm_sim::scene::Scene;
//! let paper = Scene::builtin("paper").unwrap();
//! assert_eq!(paper.segments(), 5);
//! assert!(paper.active_models().contains(&"tendons"));
//! let bench = Scene::builtin("segment-bench").unwrap();
//! assert!(!bench.active_models().contains(&"ground"));
//! ```

mod builtin;
mod locate;
mod schema;
mod validation;

use std::path::Path;

use serde::{Deserialize, Serialize};

use builtin::{BUILTIN_NAMES, builtin_text, merge_tables, resolved_builtin_table};
use locate::{field_from_message, find_field_line, find_key_line, locate_span, qualify};
pub use schema::{
    AtolSpec, BoardSpec, CalibrationSpec, CoilSpec, EnvironmentSpec, GroundSpec, HallSpec,
    HysteronShape, LoadModel, MeshSpec, MeshThermalSpec, MethodSpec, NumericsSpec, PhaseKinetics,
    PhaseSpec, ProvisioningSpec, PwmMode, SupplySpec, TendonSpec, WireSpec,
};

/// Why a scene could not be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The file is not valid TOML, has an unknown or missing field, a wrong type, or a value
    /// outside its physical range.
    #[error("{file}:{line}: field `{field}`: {message}")]
    Invalid {
        /// File name (or origin label) of the scene.
        file: String,
        /// 1-based line of the offending key (0 if it could not be located).
        line: usize,
        /// Dotted path of the field (`wire.diameter_m`), or the best name known.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// No built-in scene has this name.
    #[error("unknown built-in scene `{name}` (built-in: {known})")]
    UnknownBuiltin {
        /// The name asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// The scene file could not be read.
    #[error("cannot read scene file {file}: {message}")]
    Io {
        /// Path of the file.
        file: String,
        /// The operating system's message.
        message: String,
    },
}

/// A scene: the board plus the physics sections that are simulated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene name.
    pub name: String,
    /// One-paragraph description.
    pub description: String,
    /// Board description.
    pub board: BoardSpec,
    /// Surroundings.
    #[serde(default)]
    pub environment: EnvironmentSpec,
    /// Coil supply (absent: no drive model, no thermal model).
    #[serde(default)]
    pub supply: Option<SupplySpec>,
    /// NiTi wire (needed by the thermal model).
    #[serde(default)]
    pub wire: Option<WireSpec>,
    /// Phase model (absent: no transformation, constant martensite: thermal only).
    #[serde(default)]
    pub phase: Option<PhaseSpec>,
    /// Coil spring (mechanics).
    #[serde(default)]
    pub coil: Option<CoilSpec>,
    /// Mesh segments (mechanics).
    #[serde(default)]
    pub mesh: Option<MeshSpec>,
    /// Tendons (absent: each segment's length is free).
    #[serde(default)]
    pub tendons: Option<TendonSpec>,
    /// Ground contact (absent: no locomotion).
    #[serde(default)]
    pub ground: Option<GroundSpec>,
    /// Hall sensors.
    #[serde(default)]
    pub hall: Option<HallSpec>,
    /// Mesh temperature near the coil.
    #[serde(default)]
    pub mesh_thermal: Option<MeshThermalSpec>,
    /// Numerical settings.
    #[serde(default)]
    pub numerics: NumericsSpec,
    /// Closed-loop calibration drive.
    #[serde(default)]
    pub calibration: Option<CalibrationSpec>,
}

impl Scene {
    /// A built-in scene by name (see [`Scene::builtin_names`]).
    ///
    /// # Errors
    /// [`SceneError::UnknownBuiltin`] for an unknown name; [`SceneError::Invalid`] if the
    /// built-in file is broken (a test guards against that).
    pub fn builtin(name: &str) -> Result<Scene, SceneError> {
        let text = builtin_text(name).ok_or_else(|| SceneError::UnknownBuiltin {
            name: name.to_string(),
            known: BUILTIN_NAMES.join(", "),
        })?;
        Scene::from_toml(text, &format!("{name}.toml"))
    }

    /// Names of the built-in scenes; the first (`paper`) is the default.
    pub fn builtin_names() -> &'static [&'static str] {
        BUILTIN_NAMES
    }

    /// Reads a scene from a file.
    ///
    /// # Errors
    /// [`SceneError::Io`] if the file cannot be read, [`SceneError::Invalid`] naming the file,
    /// line and field otherwise.
    pub fn from_path(path: &Path) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            file: file.clone(),
            message: e.to_string(),
        })?;
        Scene::from_toml(&text, &file)
    }

    /// Parses a scene from TOML text; `origin` names it in errors.
    ///
    /// # Errors
    /// [`SceneError::Invalid`] naming `origin`, the line and the field.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scene, SceneError> {
        let invalid = |line: usize, field: &str, message: String| SceneError::Invalid {
            file: origin.to_string(),
            line,
            field: field.to_string(),
            message,
        };
        // 1. Syntax, with spans.
        let mut table: toml::Table = toml::from_str(text).map_err(|e| {
            let (line, field) = match e.span() {
                Some(span) => locate_span(text, span.start),
                None => (0, String::from("?")),
            };
            invalid(line, &field, e.message().to_string())
        })?;
        // 2. Inheritance.
        let inherited = table.contains_key("base") || table.contains_key("without");
        if let Some(base) = table.remove("base") {
            let Some(base_name) = base.as_str() else {
                return Err(invalid(
                    find_key_line(text, None, "base"),
                    "base",
                    "must be a string naming a built-in scene".into(),
                ));
            };
            if builtin_text(base_name).is_none() {
                return Err(invalid(
                    find_key_line(text, None, "base"),
                    "base",
                    format!("unknown built-in scene `{base_name}`"),
                ));
            }
            let mut merged = resolved_builtin_table(base_name, 0)
                .map_err(|message| invalid(find_key_line(text, None, "base"), "base", message))?;
            merge_tables(&mut merged, table);
            table = merged;
        }
        if let Some(without) = table.remove("without") {
            let line = find_key_line(text, None, "without");
            let Some(list) = without.as_array() else {
                return Err(invalid(
                    line,
                    "without",
                    "must be an array of section names".into(),
                ));
            };
            for item in list {
                let Some(section) = item.as_str() else {
                    return Err(invalid(line, "without", "must contain strings".into()));
                };
                if table.remove(section).is_none() {
                    return Err(invalid(
                        line,
                        "without",
                        format!("no section `{section}` to remove"),
                    ));
                }
            }
        }
        // 3. Types, unknown and missing fields: straight from the text (with spans) when the
        //    scene stands alone, from the merged table otherwise.
        let scene: Scene = if inherited {
            Scene::deserialize(toml::Value::Table(table)).map_err(|e| {
                let message = e.message().to_string();
                let (line, field) = match field_from_message(&message) {
                    Some(f) => {
                        let line = find_field_line(text, &f);
                        (line, qualify(text, line, &f))
                    }
                    None => (0, String::from("?")),
                };
                invalid(line, &field, message)
            })?
        } else {
            toml::from_str::<Scene>(text).map_err(|e| {
                let message = e.message().to_string();
                let (line, mut field) = match e.span() {
                    Some(span) => locate_span(text, span.start),
                    None => (0, String::from("?")),
                };
                if let Some(f) = field_from_message(&message)
                    && !field.ends_with(&f)
                {
                    let l = find_field_line(text, &f);
                    if l != 0 {
                        return invalid(l, &qualify(text, l, &f), message);
                    }
                    field = f;
                }
                invalid(line, &field, message)
            })?
        };
        // 4. Physical ranges.
        scene.validate().map_err(|(field, message)| {
            let line = find_field_line(text, &field);
            invalid(line, &field, message)
        })?;
        Ok(scene)
    }

    /// Names of the models this scene builds and steps, e.g.
    /// `["supply", "thermal", "phase", "mechanics", "tendons", "ground", "hall"]`.
    pub fn active_models(&self) -> Vec<&'static str> {
        let mut models = Vec::new();
        let thermal = self.supply.is_some() && self.wire.is_some();
        if self.supply.is_some() {
            models.push("supply");
        }
        if thermal {
            models.push("thermal");
            if self.phase.is_some() {
                models.push("phase");
            }
            if self.mesh_thermal.is_some() {
                models.push("mesh-thermal");
            }
        }
        let mechanics = self.has_mechanics();
        if mechanics {
            models.push("mechanics");
            if self.tendons.is_some() {
                models.push("tendons");
            }
            if self.ground.is_some() {
                models.push("ground");
            }
        }
        if let Some(hall) = &self.hall {
            if hall.constant_counts.is_some() {
                models.push("hall-constant");
            } else {
                models.push("hall");
            }
        }
        models
    }

    /// True if the segment mechanics (coil, mesh) are simulated.
    pub fn has_mechanics(&self) -> bool {
        self.supply.is_some()
            && self.wire.is_some()
            && self.phase.is_some()
            && self.coil.is_some()
            && self.mesh.is_some()
    }

    /// Number of simulated segments (= MOSFET channels).
    pub fn segments(&self) -> usize {
        self.board.channels
    }
}
