#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! The firmware's own state must fit the ATmega88PA's SRAM budget.

use meshworm_firmware::{Firmware, NoAdc, OnOff};

struct Pin;
impl embedded_hal::digital::ErrorType for Pin {
    type Error = core::convert::Infallible;
}
impl embedded_hal::digital::OutputPin for Pin {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// 704 bytes measured on a 64-bit host: 664 after the thermal model (20-byte channels, the
/// provisioning in the config), + 8 for the mesh node's contact conductance (protocol v3),
/// then + 32 for the duplicate window of 8 requests (14-byte entries,
/// `meshworm_protocol::DUPLICATE_WINDOW`, sized so a retrying host can never make a request
/// run twice). About two thirds of the ATmega88PA's 1 KiB SRAM, less on AVR (2-byte `usize`).
/// Any growth past it must be a decision, so the bound is the measured size.
const STATE_BOUND_8_CHANNELS: usize = 704;

#[test]
fn state_fits_its_budget_for_8_channels() {
    let size = Firmware::<OnOff<Pin>, NoAdc, 8>::state_size();
    println!(
        "firmware state for 8 channels: {size} bytes (host build, usize = {} bytes)",
        size_of::<usize>()
    );
    assert!(
        size <= STATE_BOUND_8_CHANNELS,
        "state is {size} bytes, budget {STATE_BOUND_8_CHANNELS}"
    );
}

#[test]
fn state_size_scales_with_channels() {
    let s8 = Firmware::<OnOff<Pin>, NoAdc, 8>::state_size();
    let s256 = Firmware::<OnOff<Pin>, NoAdc, 256>::state_size();
    println!("firmware state for 256 channels: {s256} bytes");
    assert!(s256 > s8);
    assert_eq!((s256 - s8) % 248, 0, "per-channel state is a fixed size");
    // 20 bytes a channel: thermal bounds (2 × f32), heat account, edge, on-time, bits
    assert_eq!((s256 - s8) / 248, 20);
}
