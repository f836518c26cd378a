//! The built-in scenes compiled into the crate, and the `base` inheritance between scenes.

/// Built-in scene files, by name.
const BUILTIN: &[(&str, &str)] = &[
    ("paper", include_str!("../../scenes/paper.toml")),
    (
        "segment-bench",
        include_str!("../../scenes/segment-bench.toml"),
    ),
    ("worm-100", include_str!("../../scenes/worm-100.toml")),
    ("stiff", include_str!("../../scenes/stiff.toml")),
    ("pins-only", include_str!("../../scenes/pins-only.toml")),
    (
        "thermal-only",
        include_str!("../../scenes/thermal-only.toml"),
    ),
    ("zero-drive", include_str!("../../scenes/zero-drive.toml")),
    ("drive-2a", include_str!("../../scenes/drive-2a.toml")),
    (
        "ambient-cold",
        include_str!("../../scenes/ambient-cold.toml"),
    ),
    ("ambient-hot", include_str!("../../scenes/ambient-hot.toml")),
    ("pulse-1ms", include_str!("../../scenes/pulse-1ms.toml")),
    (
        "max-contraction",
        include_str!("../../scenes/max-contraction.toml"),
    ),
    (
        "pwm-switched",
        include_str!("../../scenes/pwm-switched.toml"),
    ),
    ("thin-wire", include_str!("../../scenes/thin-wire.toml")),
];

/// Names of the built-in scenes (the first, `paper`, is the default).
pub(super) const BUILTIN_NAMES: &[&str] = &[
    "paper",
    "segment-bench",
    "worm-100",
    "stiff",
    "pins-only",
    "thermal-only",
    "zero-drive",
    "drive-2a",
    "ambient-cold",
    "ambient-hot",
    "pulse-1ms",
    "max-contraction",
    "pwm-switched",
    "thin-wire",
];

/// The fully resolved table of a built-in scene (its own `base` and `without` applied).
pub(super) fn resolved_builtin_table(name: &str, depth: usize) -> Result<toml::Table, String> {
    if depth > 8 {
        return Err(format!(
            "`base` chain through `{name}` is too deep (a cycle?)"
        ));
    }
    let text = builtin_text(name).ok_or_else(|| format!("unknown built-in scene `{name}`"))?;
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| format!("built-in `{name}` is broken: {e}"))?;
    let base = table.remove("base");
    let without = table.remove("without");
    if let Some(b) = base {
        let b = b
            .as_str()
            .ok_or_else(|| format!("`base` of `{name}` is not a string"))?;
        let mut merged = resolved_builtin_table(b, depth + 1)?;
        merge_tables(&mut merged, table);
        table = merged;
    }
    if let Some(list) = without.as_ref().and_then(|w| w.as_array()) {
        for section in list.iter().filter_map(|v| v.as_str()) {
            table.remove(section);
        }
    }
    Ok(table)
}

pub(super) fn builtin_text(name: &str) -> Option<&'static str> {
    BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Recursively overlays `over` onto `base`.
pub(super) fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}
