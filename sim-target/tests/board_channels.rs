//! Issue 15 defect: channel numbers are `u8` and 255 means "every channel"
//! (`SafetyTrip.channel`), so a board has at most 255 channels and `HelloReply.channels` is
//! exact. The largest board the emulator builds has 255 channels and reports 255; a scene
//! asking for 256 is refused, from a file (naming the field) and in code.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use meshworm_driver::{Meshworm, SimTransport};
use meshworm_protocol::{ALL_CHANNELS, Duty, MAX_CHANNELS};
use meshworm_sim::scene::{Scene, SceneError};
use meshworm_sim::{Sim, SimError, shared};

fn pins_only(channels: usize) -> String {
    format!(
        "name = \"pins-{channels}\"\ndescription = \"gates only\"\n\n[board]\nchannels = \
         {channels}\nadc_channels = 8\n\n[hall]\nconstant_counts = 512\n"
    )
}

#[test]
fn the_largest_board_reports_its_exact_channel_count_and_255_is_never_a_channel() {
    assert_eq!(MAX_CHANNELS, 255);
    assert_eq!(
        usize::from(ALL_CHANNELS),
        MAX_CHANNELS,
        "the first number past the last channel"
    );
    let scene = Scene::from_toml(&pins_only(255), "pins-255.toml").unwrap();
    let sim = shared(Sim::new(&scene, 1).unwrap());
    let board = Meshworm::builder()
        .transport(SimTransport::from_sim(sim.clone()))
        .open()
        .unwrap();
    assert_eq!(board.info().channels, 255, "exact, not saturated");
    // the last channel is 254, and it works
    board
        .pulse(254, Duration::from_millis(50), Duty::FULL)
        .unwrap();
    board.sleep(Duration::from_millis(10)).unwrap();
    let on = meshworm_sim::link::lock_sim(&sim).gate_duties();
    assert_eq!(on.len(), 255);
    assert!(on[254] > 0.0);
    // "channel 255" is no channel: refused, nothing switched on
    assert!(
        board
            .pulse(ALL_CHANNELS, Duration::from_millis(50), Duty::FULL)
            .is_err()
    );
    board.sleep(Duration::from_millis(100)).unwrap();
    assert!(
        meshworm_sim::link::lock_sim(&sim)
            .gate_duties()
            .iter()
            .all(|&d| d == 0.0)
    );
}

#[test]
fn a_scene_with_256_channels_is_refused() {
    match Scene::from_toml(&pins_only(256), "pins-256.toml") {
        Err(SceneError::Invalid { field, message, .. }) => {
            assert_eq!(field, "board.channels");
            assert!(message.contains("255"), "{message}");
        }
        other => panic!("a 256-channel scene file must be refused: {other:?}"),
    }
    // built in code, past the file's validation: the board refuses to be built
    let mut scene = Scene::from_toml(&pins_only(255), "pins-255.toml").unwrap();
    scene.board.channels = 256;
    assert!(matches!(
        Sim::new(&scene, 1),
        Err(SimError::TooManyChannels { channels: 256 })
    ));
}
