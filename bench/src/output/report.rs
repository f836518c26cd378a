//! `report.html`: one self-contained page of a run — the results table, every figure
//! (embedded as base64 PNG, so the page needs no other file), the figures' notes and the
//! provenance (the same object as `run.json`). No script, no external resource: it opens in
//! any browser, offline, and can be attached to a paper's supplement as is.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use base64::Engine as _;
use serde_json::Value;

use super::Output;
use super::table::Table;

/// HTML-escapes `text`.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// What goes into a report.
#[derive(Debug)]
pub struct Report<'a> {
    /// Page title.
    pub title: String,
    /// One line under the title (what ran).
    pub subtitle: String,
    /// The results table.
    pub table: &'a Table,
    /// Paragraphs after the table.
    pub notes: Vec<String>,
}

fn figure_caption(facts: &Value) -> String {
    let titles: Vec<String> = facts["panels"]
        .as_array()
        .map(|panels| {
            panels
                .iter()
                .filter_map(|p| p["title"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    let mut caption = titles.first().cloned().unwrap_or_default();
    if titles.len() > 1 {
        caption = format!("{caption} … ({} panels)", titles.len());
    }
    caption
}

impl Report<'_> {
    /// The page, with the figures of `out` read from its directory.
    fn html(&self, out: &Output) -> Result<String> {
        let mut html = String::new();
        let _ = write!(
            html,
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>{}</title>\n<style>\n\
             body {{ font-family: 'DejaVu Sans', Helvetica, Arial, sans-serif; margin: 2em auto; \
             max-width: 1300px; color: #222; }}\n\
             table {{ border-collapse: collapse; margin: 1em 0; }}\n\
             th, td {{ border: 1px solid #ccc; padding: 0.3em 0.6em; vertical-align: top; }}\n\
             th {{ background: #f0f0f0; text-align: left; }}\n\
             td.num {{ text-align: right; font-variant-numeric: tabular-nums; }}\n\
             figure {{ margin: 2em 0; }} figure img {{ max-width: 100%; height: auto; \
             border: 1px solid #ddd; }}\n\
             figcaption {{ font-size: 0.9em; color: #555; }}\n\
             pre {{ background: #f7f7f7; padding: 1em; overflow-x: auto; font-size: 0.85em; }}\n\
             </style>\n</head>\n<body>\n",
            escape(&self.title)
        );
        let _ = writeln!(html, "<h1>{}</h1>", escape(&self.title));
        let _ = writeln!(html, "<p>{}</p>", escape(&self.subtitle));
        html.push_str("<h2>Results</h2>\n<table id=\"results\">\n<thead><tr>");
        for h in self.table.headers() {
            let _ = write!(html, "<th>{}</th>", escape(h));
        }
        html.push_str("</tr></thead>\n<tbody>\n");
        for row in self.table.rows() {
            html.push_str("<tr>");
            for (i, cell) in row.iter().enumerate() {
                let class = if i == 0 { "" } else { " class=\"num\"" };
                let _ = write!(html, "<td{class}>{}</td>", escape(cell));
            }
            html.push_str("</tr>\n");
        }
        html.push_str("</tbody>\n</table>\n");
        for note in &self.notes {
            let _ = writeln!(html, "<p>{}</p>", escape(note));
        }
        html.push_str("<h2>Figures</h2>\n");
        for facts in out.figures() {
            let Some(stem) = facts["stem"].as_str() else {
                continue;
            };
            let png = out.dir().join(format!("{stem}.png"));
            let bytes =
                std::fs::read(&png).with_context(|| format!("cannot read {}", png.display()))?;
            let data = base64::engine::general_purpose::STANDARD.encode(bytes);
            let (w, h) = (
                facts["size_px"][0].as_u64().unwrap_or(0),
                facts["size_px"][1].as_u64().unwrap_or(0),
            );
            let caption = figure_caption(&facts);
            let _ = writeln!(
                html,
                "<figure id=\"{stem}\">\n<img src=\"data:image/png;base64,{data}\" width=\"{w}\" \
                 height=\"{h}\" alt=\"{}\">\n<figcaption><b>{}</b>: {} (also {stem}.svg and the \
                 CSV files beside this report)</figcaption>\n</figure>",
                escape(&caption),
                escape(stem),
                escape(&caption)
            );
        }
        let provenance = out.provenance();
        html.push_str("<h2>Provenance</h2>\n<table id=\"provenance\">\n");
        for key in [
            "command_line",
            "bench_version",
            "git_commit",
            "seed",
            "seed_source",
            "started_at",
        ] {
            let value = match &provenance[key] {
                Value::String(s) => s.clone(),
                Value::Array(a) => a
                    .iter()
                    .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string))
                    .collect::<Vec<_>>()
                    .join(" "),
                other => other.to_string(),
            };
            let _ = writeln!(
                html,
                "<tr><th>{}</th><td>{}</td></tr>",
                escape(key),
                escape(&value)
            );
        }
        html.push_str("</table>\n<p>Targets and the whole record (also in run.json):</p>\n");
        let text = serde_json::to_string_pretty(&provenance).context("cannot encode provenance")?;
        let _ = writeln!(html, "<pre id=\"run-json\">{}</pre>", escape(&text));
        html.push_str("</body>\n</html>\n");
        Ok(html)
    }

    /// Writes `report.html` into the output directory of `out`.
    ///
    /// # Errors
    /// A figure that cannot be read or a file that cannot be written.
    pub fn write(&self, out: &Output) -> Result<PathBuf> {
        let html = self.html(out)?;
        let path: PathBuf = Path::new(out.dir()).join("report.html");
        std::fs::write(&path, html).with_context(|| format!("cannot write {}", path.display()))?;
        out.add_file(path.clone());
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup() {
        assert_eq!(escape("<a & 'b'>"), "&lt;a &amp; &#39;b&#39;&gt;");
    }
}
