//! Arbitrary byte streams into the driver's frame reader, with the client making calls
//! meanwhile (see `../harness.rs`): no panic, no hang, typed errors, consistent counters.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "../harness.rs"]
mod harness;

fuzz_target!(|data: &[u8]| {
    if let Err(violation) = harness::run(data) {
        panic!("{violation}");
    }
});
