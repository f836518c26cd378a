//! Arbitrary bytes into both streaming decoders (Request and Uplink): no panic, and every
//! frame they accept re-encodes to a frame that decodes to the same message.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let _ = common::feed_both(data);
});
