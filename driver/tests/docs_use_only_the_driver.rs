//! The library's doc examples compile as an application would write them: with
//! `meshworm-driver` as its only meshworm dependency (the protocol, the emulator, the
//! embedded-hal traits and the firmware's `HallAdc` trait come through its re-exports).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::path::Path;

/// Crates an application that depends only on the driver cannot name.
const FOREIGN: [&str; 4] = [
    "meshworm_protocol",
    "meshworm_sim",
    "meshworm_firmware",
    "embedded_hal::",
];

#[test]
fn doc_examples_name_only_the_driver() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut offending = Vec::new();
    let mut doc_lines = 0;
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for (n, line) in text.lines().enumerate() {
            let trimmed = line.trim_start();
            if !(trimmed.starts_with("///") || trimmed.starts_with("//!")) {
                continue;
            }
            doc_lines += 1;
            let code = trimmed.trim_start_matches(['/', '!']).trim_start();
            let code = code.strip_prefix("# ").unwrap_or(code);
            let is_code = code.starts_with("use ") || code.contains("::");
            for krate in FOREIGN {
                let named = code
                    .match_indices(krate)
                    .any(|(i, _)| i == 0 || !code[..i].ends_with("meshworm_driver::"));
                if is_code && named && !code.contains('`') {
                    offending.push(format!("{}:{}: {}", path.display(), n + 1, line.trim()));
                }
            }
        }
    }
    assert!(doc_lines > 100, "read the docs ({doc_lines} doc lines)");
    assert!(
        offending.is_empty(),
        "doc examples naming crates an app does not depend on:\n{}",
        offending.join("\n")
    );
}
