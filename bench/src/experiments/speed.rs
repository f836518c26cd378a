//! The speed experiment: eq. 6's theoretical speed δ·N_w·l_w·f, with δ measured in the same
//! run, against the measured speed of the gait over its cycles after the settling ones.

use anyhow::Result;

use crate::experiments::gait::{GaitRun, GaitSpec, GaitSummary, run_gait};
use crate::output::Output;
use crate::target::Target;

/// A speed measurement: the gait run and its figures.
#[derive(Debug, Clone)]
pub struct SpeedResult {
    /// The run (telemetry, ground truth on the emulator).
    pub run: GaitRun,
    /// δ, measured and eq. 6 speed, energy.
    pub summary: GaitSummary,
}

impl SpeedResult {
    /// Whether the measured speed is below eq. 6's (`None` when it could not be measured).
    pub fn measured_below_theory(&self) -> Option<bool> {
        let s = &self.summary;
        s.speed_measured_mm_s
            .is_finite()
            .then_some(s.speed_measured_mm_s < s.speed_theory_mm_s)
    }
}

/// Runs `spec` on `target` and measures its speed (progress labelled with the spec's label).
pub fn measure_speed(target: &Target, spec: &GaitSpec, out: &Output) -> Result<SpeedResult> {
    let run = run_gait(target, spec, out, &spec.label)?;
    let summary = run.summary();
    Ok(SpeedResult { run, summary })
}
