//! The sensitivity study of `paper`: its JSON, its note and its CSV and plot.

use anyhow::Result;
use serde_json::json;

use super::super::gait::finite;
use crate::output::Output;

/// `sensitivity` of `paper --json`: figure → parameter → `[low, high]` (the figure with the
/// parameter at −20 % and +20 %), with the nominal, the elasticities and the no-knife-edge
/// verdict.
pub(super) fn sensitivity_json(s: &meshworm_sim::sensitivity::Sensitivity) -> serde_json::Value {
    let mut bands = serde_json::Map::new();
    let mut elasticities = serde_json::Map::new();
    for (fig, by_param) in &s.bands {
        let mut b = serde_json::Map::new();
        let mut e = serde_json::Map::new();
        for (key, band) in by_param {
            b.insert(
                (*key).to_string(),
                json!([band.low.map(finite), band.high.map(finite)]),
            );
            e.insert((*key).to_string(), json!(band.elasticity.map(finite)));
        }
        bands.insert((*fig).to_string(), serde_json::Value::Object(b));
        elasticities.insert((*fig).to_string(), serde_json::Value::Object(e));
    }
    let mut out = serde_json::Value::Object(bands);
    out["nominal"] = json!(
        s.nominal
            .iter()
            .map(|(k, v)| ((*k).to_string(), json!(finite(*v))))
            .collect::<serde_json::Map<_, _>>()
    );
    out["elasticities"] = serde_json::Value::Object(elasticities);
    out["step"] = json!(meshworm_sim::sensitivity::STEP);
    out["parameters"] = json!(
        meshworm_sim::sensitivity::UNCERTAIN
            .iter()
            .map(|p| json!({"key": p.key, "source": p.source}))
            .collect::<Vec<_>>()
    );
    out["knife_edges"] = json!(
        s.knife_edges()
            .iter()
            .map(|k| json!({"key": k.key, "speeds_mm_s": [k.speeds.0, k.speeds.1], "nominal_mm_s": k.nominal}))
            .collect::<Vec<_>>()
    );
    out["interlock_trips"] = json!(
        s.trips
            .iter()
            .map(|(k, end, n)| json!({"key": k, "end": end, "trips": n}))
            .collect::<Vec<_>>()
    );
    out
}

/// One line on the sensitivity study: the widest band of the short-wave speed and the knife
/// edges, if any.
pub(super) fn sensitivity_note(s: &meshworm_sim::sensitivity::Sensitivity) -> String {
    let nominal = s
        .nominal
        .get("speed_measured_mm_s")
        .copied()
        .unwrap_or(f64::NAN);
    let (mut lo, mut hi) = (nominal, nominal);
    let mut widest = ("", 0.0_f64);
    if let Some(bands) = s.bands.get("speed_measured_mm_s") {
        for (key, b) in bands {
            for v in [b.low, b.high].into_iter().flatten() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
            if let Some(e) = b.elasticity
                && e.abs() > widest.1.abs()
            {
                widest = (key, e);
            }
        }
    }
    let edges = s.knife_edges();
    let bands: Vec<String> = meshworm_sim::sensitivity::FIGURES
        .iter()
        .filter_map(|fig| {
            let n = *s.nominal.get(fig)?;
            let (mut lo, mut hi) = (n, n);
            for b in s.bands.get(fig)?.values() {
                for v in [b.low, b.high].into_iter().flatten() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            Some(format!("{fig} {lo:.3}–{hi:.3} (nominal {n:.3})"))
        })
        .collect();
    format!(
        "Sensitivity (each of {} uncertain parameters ±{:.0} % on its own): short-wave speed \
         {:.2}–{:.2} mm/s around {:.2}; largest elasticity {} = {:.2}; {}. Bands: {}.",
        meshworm_sim::sensitivity::UNCERTAIN.len(),
        meshworm_sim::sensitivity::STEP * 100.0,
        lo,
        hi,
        nominal,
        widest.0,
        widest.1,
        if edges.is_empty() {
            "no knife edge (none stops the worm or moves its speed by more than 2×)".to_string()
        } else {
            format!(
                "KNIFE EDGE: {}",
                edges.iter().map(|k| k.key).collect::<Vec<_>>().join(", ")
            )
        },
        bands.join("; ")
    )
}

/// The sensitivity as a CSV (figure, parameter, low, nominal, high, elasticity) and a plot of
/// the short-wave speed's elasticities.
pub(super) fn write_sensitivity(
    s: &meshworm_sim::sensitivity::Sensitivity,
    out: &Output,
) -> Result<()> {
    let mut csv = crate::output::Csv::new(&[
        "figure",
        "parameter",
        "low_minus_20pct",
        "nominal",
        "high_plus_20pct",
        "elasticity",
    ]);
    let text = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for (fig, bands) in &s.bands {
        for (key, b) in bands {
            csv.push_text(&[
                (*fig).to_string(),
                (*key).to_string(),
                text(b.low),
                text(s.nominal.get(fig).copied()),
                text(b.high),
                text(b.elasticity),
            ]);
        }
    }
    out.csv("sensitivity", &csv)?;
    let keys: Vec<&str> = meshworm_sim::sensitivity::UNCERTAIN
        .iter()
        .map(|p| p.key)
        .collect();
    let mut chart = crate::output::plot::Chart::new(
        "Sensitivity: elasticity d ln(figure) / d ln(parameter), each parameter ±20 % alone",
        "uncertain parameter (index in the labels)",
        "elasticity (1)",
    );
    for fig in ["speed_measured_mm_s", "speed_long_wave_mm_s", "recovery_s"] {
        let Some(bands) = s.bands.get(fig) else {
            continue;
        };
        let (points, labels): (Vec<(f64, f64)>, Vec<String>) = keys
            .iter()
            .enumerate()
            .filter_map(|(i, k)| {
                let e = bands.get(k)?.elasticity?;
                Some((((i + 1) as f64, e), format!("{}", i + 1)))
            })
            .unzip();
        chart = chart.with(crate::output::plot::Series::marked(fig, points).labelled(labels));
    }
    out.plot("sensitivity", &[chart])?;
    Ok(())
}
