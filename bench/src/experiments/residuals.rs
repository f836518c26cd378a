//! Residual statistics of a replay: per hall channel RMS and max in ADC counts and in mm of
//! radius through the hall law, per camera marker in mm; replies and trips that agree.

use meshworm_sim::scene::Scene;
use serde::{Deserialize, Serialize};

use super::replay::{HallSample, MarkerSample, SessionReplay};

/// What a hall reading is set against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Against {
    /// The replayed board's own (noisy) reading.
    Replayed,
    /// The model's noise-free expectation.
    Expected,
}

/// The radius (m) a reading stands for, through the inverse-cube hall law calibrated on the
/// scene's rest geometry: `separation = k·V^(−1/3)`, `r = (separation + offset)/2`, `k` from
/// the rest separation and the field at rest. NaN at or below the quiescent output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HallToRadius {
    quiescent_v: f64,
    volts_per_count: f64,
    k: f64,
    offset_m: f64,
}

impl HallToRadius {
    /// The law of `scene`'s sensors, if it has mechanical hall sensors.
    pub fn of(scene: &Scene) -> Option<HallToRadius> {
        let (hall, mesh) = (scene.hall.as_ref()?, scene.mesh.as_ref()?);
        if hall.constant_counts.is_some() {
            return None;
        }
        let rest_separation = 2.0 * mesh.rest_radius_m - hall.mount_offset_m;
        let rest_v = hall.sensitivity_v_per_t * hall.field_at_rest_t;
        (rest_v > 0.0 && rest_separation > 0.0).then(|| HallToRadius {
            quiescent_v: 0.5 * hall.supply_v,
            volts_per_count: hall.adc_reference_v / 1024.0,
            k: rest_separation * rest_v.cbrt(),
            offset_m: hall.mount_offset_m,
        })
    }

    /// Radius (m) of a reading in counts (taken at the middle of its count).
    pub fn radius_m(&self, counts: f64) -> f64 {
        let v = (counts + 0.5) * self.volts_per_count - self.quiescent_v;
        if v > 0.0 {
            (self.k / v.cbrt() + self.offset_m) / 2.0
        } else {
            f64::NAN
        }
    }
}

/// Residual statistics of one channel (or of all, `channel: None`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelResidual {
    /// Hall channel or marker index; `None` for every channel together.
    pub channel: Option<usize>,
    /// Samples compared.
    pub samples: usize,
    /// RMS of recorded − model (counts, or mm for markers).
    #[serde(with = "super::num::real")]
    pub rms: f64,
    /// Largest |recorded − model|.
    #[serde(with = "super::num::real")]
    pub max: f64,
    /// RMS in mm of radius through the hall law (hall channels; NaN without the law).
    #[serde(with = "super::num::real")]
    pub rms_mm: f64,
    /// Largest |Δ| in mm of radius.
    #[serde(with = "super::num::real")]
    pub max_mm: f64,
    /// Recorded readings with no model value to set against (no replayed reading, or outside
    /// the hall law).
    pub unmatched: usize,
}

fn stats(channel: Option<usize>, d: &[f64], d_mm: &[f64], unmatched: usize) -> ChannelResidual {
    let rms = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
        }
    };
    let max = |v: &[f64]| v.iter().map(|x| x.abs()).fold(f64::NAN, f64::max);
    ChannelResidual {
        channel,
        samples: d.len(),
        rms: rms(d),
        max: max(d),
        rms_mm: rms(d_mm),
        max_mm: max(d_mm),
        unmatched,
    }
}

/// Hall residuals per channel and over all channels (last), recorded − model.
pub fn hall_residuals(
    samples: &[&HallSample],
    against: Against,
    law: Option<&HallToRadius>,
) -> Vec<ChannelResidual> {
    let mut channels: Vec<u8> = samples.iter().map(|s| s.channel).collect();
    channels.sort_unstable();
    channels.dedup();
    let one = |filter: &dyn Fn(&HallSample) -> bool, channel| {
        let mut d = Vec::new();
        let mut d_mm = Vec::new();
        let mut unmatched = 0;
        for s in samples.iter().filter(|s| filter(s)) {
            let model = match against {
                Against::Replayed => s.replayed.map(f64::from),
                Against::Expected => Some(s.expected).filter(|e| e.is_finite()),
            };
            let Some(model) = model else {
                unmatched += 1;
                continue;
            };
            let rec = f64::from(s.recorded);
            d.push(rec - model);
            if let Some(law) = law {
                let mm = (law.radius_m(rec) - law.radius_m(model)) * 1000.0;
                if mm.is_finite() {
                    d_mm.push(mm);
                }
            }
        }
        stats(channel, &d, &d_mm, unmatched)
    };
    let mut out: Vec<ChannelResidual> = channels
        .iter()
        .map(|&c| one(&|s: &HallSample| s.channel == c, Some(usize::from(c))))
        .collect();
    out.push(one(&|_| true, None));
    out
}

/// Camera residuals per marker and over all (last), recorded − model, in mm.
pub fn marker_residuals(samples: &[&MarkerSample]) -> Vec<ChannelResidual> {
    let mut markers: Vec<usize> = samples.iter().map(|s| s.marker).collect();
    markers.sort_unstable();
    markers.dedup();
    let one = |filter: &dyn Fn(&MarkerSample) -> bool, channel| {
        let d: Vec<f64> = samples
            .iter()
            .filter(|s| filter(s))
            .map(|s| (s.recorded_m - s.expected_m) * 1000.0)
            .filter(|x| x.is_finite())
            .collect();
        stats(channel, &d, &d, 0)
    };
    let mut out: Vec<ChannelResidual> = markers
        .iter()
        .map(|&m| one(&|s: &MarkerSample| s.marker == m, Some(m)))
        .collect();
    out.push(one(&|_| true, None));
    out
}

/// How replies and trips of a replay agree with the recording.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Agreement {
    /// Requests whose recorded reply was compared.
    pub replies: usize,
    /// Replies of the same kind (ack, the same refusal, data).
    pub replies_agree: usize,
    /// Replies of another kind, e.g. `"seq 12 Pulse: recorded Ack, replayed Nack(CoolingDown)"`.
    pub replies_differ: Vec<String>,
    /// Acks recorded / replayed.
    pub acks: (usize, usize),
    /// Refusals recorded / replayed.
    pub refusals: (usize, usize),
    /// Safety trips recorded / replayed.
    pub trips: (usize, usize),
    /// Trips (channel, reason) found in both, within 50 ms.
    pub trips_agree: usize,
    /// Telemetry frames whose channel states were compared / agree.
    pub channel_states: (usize, usize),
}

/// The agreement of replies and trips over `sessions`.
pub fn agreement(sessions: &[SessionReplay]) -> Agreement {
    let mut a = Agreement::default();
    for s in sessions {
        for r in &s.replies {
            a.replies += 1;
            let replayed = r.replayed.as_deref().unwrap_or("none");
            if r.recorded == replayed {
                a.replies_agree += 1;
            } else if a.replies_differ.len() < 20 {
                a.replies_differ.push(format!(
                    "session {} seq {} {}: recorded {}, replayed {replayed}",
                    s.session, r.seq, r.request, r.recorded
                ));
            }
            a.acks.0 += usize::from(r.recorded == "Ack");
            a.acks.1 += usize::from(replayed == "Ack");
            let refusal = |k: &str| k.starts_with("Nack") || k.starts_with("Refused");
            a.refusals.0 += usize::from(refusal(&r.recorded));
            a.refusals.1 += usize::from(refusal(replayed));
        }
        a.channel_states.0 += s.channel_states.0;
        a.channel_states.1 += s.channel_states.1;
        a.trips.0 += s.trips_recorded.len();
        a.trips.1 += s.trips_replayed.len();
        let mut unused: Vec<bool> = vec![true; s.trips_replayed.len()];
        for (ts, ch, why) in &s.trips_recorded {
            if let Some(i) = s.trips_replayed.iter().enumerate().position(|(i, t)| {
                unused[i] && t.1 == *ch && t.2 == *why && t.0.abs_diff(*ts) <= 50
            }) {
                unused[i] = false;
                a.trips_agree += 1;
            }
        }
    }
    a
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_hall_law_gives_the_rest_radius_at_the_rest_reading() {
        let scene = Scene::builtin("paper").unwrap();
        let law = HallToRadius::of(&scene).unwrap();
        let h = scene.hall.as_ref().unwrap();
        let rest_counts = (0.5 * h.supply_v + h.sensitivity_v_per_t * h.field_at_rest_t) * 1024.0
            / h.adc_reference_v
            - 0.5;
        let r = law.radius_m(rest_counts);
        let r0 = scene.mesh.as_ref().unwrap().rest_radius_m;
        assert!((r - r0).abs() < 1e-9, "{r} vs {r0}");
        // a higher reading is a closer magnet: a smaller radius
        assert!(law.radius_m(rest_counts + 20.0) < r0);
        assert!(law.radius_m(100.0).is_nan());
    }

    #[test]
    fn residuals_are_per_channel_and_overall() {
        let s = |channel, recorded, expected| HallSample {
            board_ms: 0,
            channel,
            recorded,
            replayed: Some(recorded),
            expected,
        };
        let samples = [s(0, 600, 598.0), s(0, 600, 602.0), s(1, 700, 700.0)];
        let refs: Vec<&HallSample> = samples.iter().collect();
        let r = hall_residuals(&refs, Against::Expected, None);
        assert_eq!(r.len(), 3);
        assert_eq!(r[0].channel, Some(0));
        assert!((r[0].rms - 2.0).abs() < 1e-12);
        assert_eq!(r[1].rms, 0.0);
        assert_eq!(r[2].channel, None);
        assert_eq!(r[2].samples, 3);
        let replayed = hall_residuals(&refs, Against::Replayed, None);
        assert_eq!(replayed[2].rms, 0.0);
    }
}
