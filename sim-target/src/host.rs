//! The paper's gaits for the emulated board's scenes ([`gait_for`]), sent by the bench's
//! experiments, the benchmarks and the board's tests.
//!
//! The request/reply loop that sends them lives in one place, the driver
//! (`meshworm_driver::Meshworm` on a `SimTransport`); the emulator never talks the protocol
//! to itself.

use meshworm_protocol::{Direction, Duty, Gait};

/// A gait of the paper's Fig. 9.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GaitKind {
    /// Short wave: N_w = 1, l_w = 1.
    Short,
    /// Long wave: N_w = 1, l_w = 2.
    Long,
}

/// The gait for `kind` on `scene`: one wave over all segments (at most 255),
/// full duty, 200 ms pulses, a 2.5 s period (the paper's drive) for up to 8 segments. On a
/// longer body the period is lengthened so that no more channels are on at once than the
/// scene's supply budget allows (one slot per pulse, times the wave length).
///
/// ```
/// use meshworm_sim::host::{gait_for, GaitKind};
/// let scene = meshworm_sim::scene::Scene::builtin("paper")?;
/// let gait = gait_for(&scene, GaitKind::Long, Some(3));
/// assert_eq!((gait.waves, gait.wave_length, gait.period_ms, gait.pulse_ms), (1, 2, 2500, 200));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn gait_for(scene: &crate::scene::Scene, kind: GaitKind, cycles: Option<u16>) -> Gait {
    let segments = u8::try_from(scene.segments().clamp(1, 255)).unwrap_or(u8::MAX);
    let wave_length: u8 = match kind {
        GaitKind::Short => 1,
        GaitKind::Long => 2,
    };
    let pulse_ms: u16 = 200;
    let mut period_ms: u32 = 2500;
    if segments > 8 {
        // channels on at once ≈ ceil(pulse / slot) · wave_length ≤ budget
        let budget = u32::from(scene.board.max_channels_on.unwrap_or(3).max(1));
        let slots_per_pulse = (budget / u32::from(wave_length)).max(1);
        let slot_ms = u32::from(pulse_ms).div_ceil(slots_per_pulse) + 1;
        period_ms = period_ms.max(slot_ms * u32::from(segments));
    }
    Gait {
        waves: 1,
        wave_length: wave_length.min(segments),
        segments,
        period_ms: u16::try_from(period_ms).unwrap_or(u16::MAX),
        pulse_ms,
        duty: Duty::FULL,
        direction: Direction::Forward,
        cycles,
    }
}
