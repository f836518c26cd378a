//! Rendering of `fit` and `merge`: parameters with standard errors (or "not identified"), the
//! correlation matrix, residuals before and after, held-out residuals, the plot and the JSON.

use std::path::PathBuf;

use anyhow::Result;
use serde_json::{Value, json};

use super::table::num;
use super::{Chart, Series, Table};
use crate::commands::Context;
use crate::experiments::fit::StartResult;
use crate::experiments::residuals::ChannelResidual;

fn residual_rows(t: &mut Table, what: &str, before: &[ChannelResidual], after: &[ChannelResidual]) {
    for (b, a) in before.iter().zip(after) {
        t.row(&[
            what.to_string(),
            b.channel.map_or("all".into(), |c| c.to_string()),
            b.samples.to_string(),
            num(b.rms, 3),
            num(a.rms, 3),
            num(b.rms_mm, 4),
            num(a.rms_mm, 4),
        ]);
    }
}

/// The fit report.
pub fn report(
    ctx: &Context,
    best: &StartResult,
    result: &Value,
    validation: &Value,
    files: &[PathBuf],
) -> Result<()> {
    let out = &ctx.out;
    let series = |k: usize| -> Vec<(f64, f64)> {
        best.plot
            .iter()
            .filter_map(|p| Some((*p.first()?, *p.get(k + 1)?)))
            .collect()
    };
    out.plot(
        "fit_residuals",
        &[Chart::new(
            "Hall reading: recorded, start scene, fitted scene (first session, first channel)",
            "board time (s)",
            "hall reading (counts)",
        )
        .with(Series::line("recorded (measured)", series(0)))
        .with(Series::line("start scene (prediction)", series(1)))
        .with(Series::line("fitted scene (fitted)", series(2)))],
    )?;
    if out.is_json() {
        return out.json(&json!({
            "fit": result, "validation": validation,
            "files": files,
            "note": "values are fitted (± 1 standard error); not-identified parameters stay inputs",
        }));
    }
    let mut t = Table::new(&[
        "parameter",
        "start (input)",
        "fitted",
        "± std. error",
        "change",
    ]);
    for p in &best.params {
        match (p.value, p.standard_error) {
            (Some(v), Some(se)) => t.row(&[
                p.key.clone(),
                num(p.start, 5),
                num(v, 5),
                num(se, 3),
                format!("{:+.2} %", 100.0 * (v / p.start - 1.0)),
            ]),
            _ => t.row(&[
                p.key.clone(),
                num(p.start, 5),
                "not identified".into(),
                "—".into(),
                p.not_identified.clone().unwrap_or_default(),
            ]),
        }
    }
    out.say(t);
    let identified: Vec<&str> = best
        .params
        .iter()
        .filter(|p| p.value.is_some())
        .map(|p| p.key.as_str())
        .collect();
    if identified.len() > 1 {
        let mut headers = vec!["correlation".to_string()];
        headers.extend(identified.iter().map(|s| s.to_string()));
        let mut c = Table::new(&headers);
        for (i, row) in best.correlation.iter().enumerate() {
            let mut cells = vec![identified.get(i).copied().unwrap_or("?").to_string()];
            cells.extend(row.iter().map(|v| num(*v, 3)));
            c.row(&cells);
        }
        out.say(c);
    }
    if best.timing_requests > 0 {
        out.say(format!(
            "standard errors include the arrival time of {} request(s) (median σ {:.3} ms; noise-only errors in fit.json)",
            best.timing_requests, best.timing_sigma_ms
        ));
    }
    out.say(format!(
        "cost ½Σr² {} → {} over {} residuals (s² = {}), condition {:.3e}, {} model evaluations, start {} won; LM: {}",
        num(best.cost_start, 6),
        num(best.cost, 6),
        best.residuals,
        num(best.residual_variance, 4),
        best.condition,
        best.evaluations,
        best.index,
        best.termination.join(", ")
    ));
    let mut r = Table::new(&[
        "residual (recorded − model)",
        "channel",
        "samples",
        "RMS before",
        "RMS after",
        "RMS mm before",
        "RMS mm after",
    ]);
    residual_rows(&mut r, "hall (counts)", &best.hall_before, &best.hall_after);
    if best.markers_before.iter().any(|m| m.samples > 0) {
        residual_rows(
            &mut r,
            "camera (mm)",
            &best.markers_before,
            &best.markers_after,
        );
    }
    out.say(r);
    if let Some(v) = validation.as_array() {
        for f in v {
            out.say(format!(
                "held out {}: hall RMS vs replay {} → {} counts (ratio {}), vs model {} → {} (ratio {})",
                f["file"].as_str().unwrap_or("?"),
                num(f["start_scene"]["vs_replayed"]["rms"].as_f64().unwrap_or(f64::NAN), 3),
                num(f["fitted_scene"]["vs_replayed"]["rms"].as_f64().unwrap_or(f64::NAN), 3),
                num(f["rms_ratio_vs_replayed"].as_f64().unwrap_or(f64::NAN), 3),
                num(f["start_scene"]["vs_expected"]["rms"].as_f64().unwrap_or(f64::NAN), 3),
                num(f["fitted_scene"]["vs_expected"]["rms"].as_f64().unwrap_or(f64::NAN), 3),
                num(f["rms_ratio_vs_expected"].as_f64().unwrap_or(f64::NAN), 3),
            ));
        }
    }
    for f in files {
        out.say(format!("wrote {}", f.display()));
    }
    out.say_written();
    Ok(())
}
