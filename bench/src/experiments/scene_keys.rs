//! Scene parameters addressed by dotted keys (`wire.convection_w_m2k`, `mesh.braid_turns`,
//! `ground.contact_stiffness_n_m`), read and overridden on the scene's effective TOML — so a
//! fit keeps working whatever physics parameters the scene format grows or loses: every
//! real-valued key of the scene is a parameter, and the scene's own validation checks each
//! overridden value.

use meshworm_sim::scene::Scene;

/// Why a key could not be read or set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneKeyError {
    /// No such key in the scene.
    #[error("scene `{scene}` has no parameter `{key}`{hint}")]
    Unknown {
        /// Scene name.
        scene: String,
        /// The key.
        key: String,
        /// A hint such as `" (real-valued in [wire]: a, b)"`, or empty.
        hint: String,
    },
    /// The key is not a real number (a name, a switch, a table).
    #[error("`{key}` is not a real-valued parameter (it is {what})")]
    NotReal {
        /// The key.
        key: String,
        /// What it is.
        what: String,
    },
    /// The value is not allowed by the scene (a physical range).
    #[error("{key} = {value}: {message}")]
    Invalid {
        /// The key.
        key: String,
        /// The value.
        value: f64,
        /// The scene's message.
        message: String,
    },
    /// The scene could not be written as TOML (cannot happen for a loaded scene).
    #[error("the scene cannot be written as TOML: {0}")]
    Toml(String),
}

fn table_of(scene: &Scene) -> Result<toml::Table, SceneKeyError> {
    let text = toml::to_string(scene).map_err(|e| SceneKeyError::Toml(e.to_string()))?;
    toml::from_str(&text).map_err(|e| SceneKeyError::Toml(e.to_string()))
}

fn real_keys(table: &toml::Table) -> Vec<String> {
    table
        .iter()
        .filter(|(_, v)| v.is_float())
        .map(|(k, _)| k.clone())
        .collect()
}

fn lookup<'a>(
    table: &'a mut toml::Table,
    scene: &str,
    key: &str,
) -> Result<&'a mut toml::Value, SceneKeyError> {
    let unknown = |hint: String| SceneKeyError::Unknown {
        scene: scene.to_string(),
        key: key.to_string(),
        hint,
    };
    let parts: Vec<&str> = key.split('.').collect();
    let (last, path) = parts.split_last().ok_or_else(|| unknown(String::new()))?;
    let mut here = table;
    for (depth, part) in path.iter().enumerate() {
        let known: Vec<String> = here.keys().cloned().collect();
        here = match here.get_mut(*part) {
            Some(toml::Value::Table(t)) => t,
            _ => {
                return Err(unknown(if depth == 0 {
                    format!(" (sections: {})", known.join(", "))
                } else {
                    String::new()
                }));
            }
        };
    }
    let hint = format!(
        " (real-valued in [{}]: {})",
        path.join("."),
        real_keys(here).join(", ")
    );
    here.get_mut(*last).ok_or_else(|| unknown(hint))
}

/// The value of `key` in `scene`.
///
/// # Errors
/// [`SceneKeyError::Unknown`] (naming the section's real-valued keys), [`SceneKeyError::NotReal`].
pub fn value(scene: &Scene, key: &str) -> Result<f64, SceneKeyError> {
    let mut table = table_of(scene)?;
    match lookup(&mut table, &scene.name, key)? {
        toml::Value::Float(x) => Ok(*x),
        other => Err(SceneKeyError::NotReal {
            key: key.to_string(),
            what: other.type_str().to_string(),
        }),
    }
}

/// `scene` with each `(key, value)` set, validated as a scene file would be.
///
/// # Errors
/// [`SceneKeyError`] for an unknown or non-real key or a value the scene does not allow.
pub fn with_values(scene: &Scene, values: &[(String, f64)]) -> Result<Scene, SceneKeyError> {
    let mut table = table_of(scene)?;
    for (key, v) in values {
        let slot = lookup(&mut table, &scene.name, key)?;
        if !slot.is_float() {
            return Err(SceneKeyError::NotReal {
                key: key.clone(),
                what: slot.type_str().to_string(),
            });
        }
        *slot = toml::Value::Float(*v);
    }
    let text = toml::to_string(&table).map_err(|e| SceneKeyError::Toml(e.to_string()))?;
    Scene::from_toml(&text, &format!("scene `{}` with overrides", scene.name)).map_err(|e| {
        let (key, value) = values.first().cloned().unwrap_or_default();
        SceneKeyError::Invalid {
            key,
            value,
            message: e.to_string(),
        }
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn keys_are_read_and_overridden_on_the_toml() {
        let paper = Scene::builtin("paper").unwrap();
        let h = value(&paper, "wire.convection_w_m2k").unwrap();
        let changed =
            with_values(&paper, &[("wire.convection_w_m2k".to_string(), h * 1.15)]).unwrap();
        assert_eq!(value(&changed, "wire.convection_w_m2k").unwrap(), h * 1.15);
        // everything else is unchanged
        let back = with_values(&changed, &[("wire.convection_w_m2k".to_string(), h)]).unwrap();
        assert_eq!(back, paper);
    }

    #[test]
    fn bad_keys_and_values_are_named() {
        let paper = Scene::builtin("paper").unwrap();
        let e = value(&paper, "wire.no_such_key").unwrap_err().to_string();
        assert!(e.contains("convection_w_m2k"), "{e}");
        let e = value(&paper, "nowhere.x").unwrap_err().to_string();
        assert!(e.contains("sections"), "{e}");
        assert!(matches!(
            value(&paper, "name"),
            Err(SceneKeyError::NotReal { .. })
        ));
        let e = with_values(&paper, &[("wire.diameter_m".to_string(), -1.0)]).unwrap_err();
        assert!(matches!(e, SceneKeyError::Invalid { .. }), "{e}");
    }
}
