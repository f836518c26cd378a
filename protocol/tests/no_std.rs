//! The library is `#![no_std]` and never links `alloc`.
//!
//! The build itself is checked by `cargo build -p meshworm-protocol --no-default-features`
//! (and for a bare-metal target with `--target thumbv7em-none-eabihf`, see
//! docs/wire-format.md); this test guards the source so that nobody slips `alloc` in.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

const SOURCES: [(&str, &str); 4] = [
    ("lib.rs", include_str!("../src/lib.rs")),
    ("message.rs", include_str!("../src/message.rs")),
    ("frame.rs", include_str!("../src/frame.rs")),
    ("version.rs", include_str!("../src/version.rs")),
];

const MANIFEST: &str = include_str!("../Cargo.toml");

#[test]
fn the_crate_is_no_std() {
    assert!(SOURCES[0].1.lines().any(|line| line.trim() == "#![no_std]"));
    // `std` only behind the optional feature
    for line in SOURCES[0]
        .1
        .lines()
        .filter(|line| line.contains("extern crate std"))
    {
        assert_eq!(line.trim(), "extern crate std;");
    }
    assert!(
        SOURCES[0]
            .1
            .contains("#[cfg(feature = \"std\")]\nextern crate std;")
    );
}

#[test]
fn no_source_file_uses_alloc() {
    for (file, text) in SOURCES {
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            assert!(
                !code.contains("alloc::") && !code.contains("extern crate alloc"),
                "src/{file}:{}: uses alloc: {line}",
                n + 1
            );
            assert!(
                !code.contains("std::") || file == "lib.rs",
                "src/{file}:{}: {line}",
                n + 1
            );
        }
    }
}

#[test]
fn no_dependency_enables_std_or_alloc() {
    let deps = MANIFEST
        .split("[dependencies]")
        .nth(1)
        .and_then(|rest| rest.split("\n[").next())
        .unwrap();
    for line in deps.lines().filter(|l| !l.trim().is_empty()) {
        assert!(
            line.contains("workspace = true")
                && !line.contains("\"std\"")
                && !line.contains("alloc"),
            "dependency line must take the workspace's no_std settings: {line}"
        );
    }
}
