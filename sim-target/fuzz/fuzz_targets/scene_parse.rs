//! Arbitrary text into the scene loader (see `../harness.rs`): a typed error naming the file,
//! or a board that builds and runs; never a panic.
//!
//! Seed the corpus with the built-in scenes first:
//! `mkdir -p corpus/scene_parse && cp ../scenes/*.toml corpus/scene_parse/`.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "../harness.rs"]
mod harness;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Err(violation) = harness::run(&text) {
        panic!("{violation}");
    }
});
