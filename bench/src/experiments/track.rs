//! Marker-track CSV import: a camera's marker positions into a recording, aligned in time.
//!
//! The format (docs/recording.md; `meshworm-sim serve --camera` writes it):
//!
//! ```text
//! # meshworm marker track v1        ← optional comment lines `# key: value`
//! # clock: board                    ← `board` (s since the board powered on) or `recording`
//! # sigma_mm: 0.0722                ← σ of one coordinate (optional)
//! t_s,m0_mm,m1_mm,…                 ← header: time, then one column per marker
//! 0.066667,0.0000,-40.0000,…
//! ```
//!
//! Times in the **board clock** are placed in the recording through the session's
//! [`ClockMap`] (fitted to the recorded telemetry); times in the **recording clock** are taken
//! as they are. `offset_s` shifts either (a camera that started late, a known sync offset).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use serde_json::json;

use super::replay::ClockMap;
use crate::record::mcap_file::McapFile;
use crate::record::reader::Session;

/// Why a track could not be read or imported.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not of the format.
    #[error("{path}:{line}: {what}")]
    Format {
        /// The path.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        what: String,
    },
}

/// Which clock a track's times are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackClock {
    /// Seconds since the board powered on (the board's timestamps).
    Board,
    /// The recording's clock (the session's `t_s`).
    Recording,
}

/// A marker track read from CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// `# key: value` comments.
    pub meta: BTreeMap<String, String>,
    /// The clock of `times_s`.
    pub clock: TrackClock,
    /// Frame times (s).
    pub times_s: Vec<f64>,
    /// Marker positions per frame (m).
    pub markers_m: Vec<Vec<f64>>,
    /// σ of one coordinate (m), if stated.
    pub sigma_m: Option<f64>,
}

/// Reads a track CSV.
///
/// # Errors
/// [`TrackError`] naming the file and line.
pub fn read(path: &Path) -> Result<Track, TrackError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| TrackError::Io {
        path: p.clone(),
        source,
    })?;
    parse(&text, &p)
}

/// Parses a track CSV (`origin` names it in errors).
///
/// # Errors
/// [`TrackError::Format`].
pub fn parse(text: &str, origin: &str) -> Result<Track, TrackError> {
    let bad = |line: usize, what: String| TrackError::Format {
        path: origin.to_string(),
        line,
        what,
    };
    let mut meta = BTreeMap::new();
    let mut columns: Option<usize> = None;
    let mut times_s = Vec::new();
    let mut markers_m = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.trim();
        if line.is_empty() {
            continue;
        }
        if let Some(comment) = line.strip_prefix('#') {
            if let Some((k, v)) = comment.split_once(':') {
                meta.insert(k.trim().to_string(), v.trim().to_string());
            }
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some(n) = columns else {
            if fields.first() != Some(&"t_s") || fields.len() < 2 {
                return Err(bad(
                    line_no,
                    "the header must be `t_s,m0_mm,m1_mm,…` (time, then one column per marker)"
                        .into(),
                ));
            }
            columns = Some(fields.len());
            continue;
        };
        if fields.len() != n {
            return Err(bad(
                line_no,
                format!("{} fields, the header has {n}", fields.len()),
            ));
        }
        let numbers: Vec<f64> = fields
            .iter()
            .map(|f| {
                f.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| bad(line_no, format!("`{f}` is not a finite number")))
            })
            .collect::<Result<_, _>>()?;
        if let Some(&last) = times_s.last()
            && numbers[0] < last
        {
            return Err(bad(line_no, format!("time {} goes back", numbers[0])));
        }
        times_s.push(numbers[0]);
        markers_m.push(numbers[1..].iter().map(|mm| mm / 1000.0).collect());
    }
    if columns.is_none() {
        return Err(bad(0, "no header line `t_s,m0_mm,…`".into()));
    }
    let clock = match meta.get("clock").map(String::as_str) {
        None | Some("board") => TrackClock::Board,
        Some("recording") => TrackClock::Recording,
        Some(other) => {
            return Err(bad(
                0,
                format!("clock `{other}`: expected `board` or `recording`"),
            ));
        }
    };
    let sigma_m = meta
        .get("sigma_mm")
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .map(|s| s / 1000.0);
    Ok(Track {
        meta,
        clock,
        times_s,
        markers_m,
        sigma_m,
    })
}

/// Copies the recording `source` to `out`, replacing session `session`'s camera track with
/// the frames of `track` that fall within the session (aligned: see the module docs).
/// Returns the frames imported.
///
/// # Errors
/// Reading `source` or writing `out`.
pub fn import(
    source: &Path,
    session: &Session,
    track: &Track,
    offset_s: f64,
    sigma_m: Option<f64>,
    out: &Path,
    origin: &str,
) -> anyhow::Result<usize> {
    let data = std::fs::read(source)?;
    let mut file = McapFile::create(out)?;
    if let Ok(Some(summary)) = mcap::Summary::read(&data) {
        for index in &summary.metadata_indexes {
            if let Ok(m) = mcap::read::metadata(&data, index) {
                file.metadata(&m.name, m.metadata)?;
            }
        }
    }
    for message in mcap::MessageStream::new(&data)? {
        let message = message?;
        let value: serde_json::Value = serde_json::from_slice(&message.data)?;
        if message.channel.topic == crate::record::CAMERA
            && value["session"].as_u64() == Some(u64::from(session.id))
        {
            continue;
        }
        file.write(
            &message.channel.topic,
            Duration::from_nanos(message.log_time),
            &value,
        )?;
    }
    let clock = ClockMap::of(session);
    let sigma = sigma_m.or(track.sigma_m);
    let times = session
        .sent
        .iter()
        .map(|f| f.at)
        .chain(session.received.iter().map(|f| f.at));
    let (first, last) = times.fold((Duration::MAX, Duration::ZERO), |(a, b), t| {
        (a.min(t), b.max(t))
    });
    let mut imported = 0;
    for (t, markers) in track.times_s.iter().zip(&track.markers_m) {
        let t = t + offset_s;
        let (board_s, at_s) = match track.clock {
            TrackClock::Board => (t, (t - clock.offset_s) / clock.rate),
            TrackClock::Recording => (clock.board_s(Duration::from_secs_f64(t.max(0.0))), t),
        };
        let at = Duration::from_secs_f64(at_s.max(0.0));
        if at < first || at > last {
            continue;
        }
        imported += 1;
        file.write(
            crate::record::CAMERA,
            at,
            &json!({
                "session": session.id,
                "t_s": at.as_secs_f64(),
                "board_time_s": board_s,
                "markers_mm": markers.iter().map(|x| x * 1000.0).collect::<Vec<_>>(),
                "sigma_mm": sigma.map(|s| s * 1000.0),
                "source": format!("import:{origin}"),
            }),
        )?;
    }
    file.finish()?;
    Ok(imported)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_track_parses_with_its_clock_and_sigma() {
        let t = parse(
            "# clock: board\n# sigma_mm: 0.1\nt_s,m0_mm,m1_mm\n0.0,1.0,-39.0\n0.5,2.0,-38.0\n",
            "t.csv",
        )
        .unwrap();
        assert_eq!(t.clock, TrackClock::Board);
        assert_eq!(t.times_s, [0.0, 0.5]);
        assert_eq!(t.markers_m[1], [0.002, -0.038]);
        assert_eq!(t.sigma_m, Some(0.0001));
    }

    #[test]
    fn bad_tracks_name_the_line() {
        let e = parse("x,y\n", "t.csv").unwrap_err().to_string();
        assert!(e.contains("t.csv:1"), "{e}");
        let e = parse("t_s,m0_mm\n0,1\n1,nan\n", "t.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.csv:3"), "{e}");
        let e = parse("t_s,m0_mm\n1,1\n0,1\n", "t.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("goes back"), "{e}");
        let e = parse("t_s,m0_mm\n1,1,2\n", "t.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("fields"), "{e}");
    }
}
