//! `paper` writes one self-contained `report.html` (table, figures as base64 PNG, provenance);
//! a real headless browser (Debian's `chromium`) loads it, and every image must have rendered
//! (naturalWidth > 0) with no error of any kind (script errors, failed resources, console
//! errors or warnings).
//!
//! Without chromium the tests print a loud SKIPPED line and pass — unless
//! `MESHWORM_REQUIRE_BROWSER` is set (CI sets it: `.ci/run` installs chromium), then they fail.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The browser to use: `MESHWORM_CHROMIUM`, else the first of the usual names on PATH.
fn browser() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("MESHWORM_CHROMIUM") {
        return Some(PathBuf::from(path));
    }
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome", "chrome"] {
            let candidate = dir.join(name);
            if candidate.is_file() {
                return Some(candidate);
            }
        }
    }
    None
}

/// The browser, or `None` after a loud skip line (a failure when the browser is required).
fn browser_or_skip(test: &str) -> Option<PathBuf> {
    match browser() {
        Some(b) => Some(b),
        None if std::env::var_os("MESHWORM_REQUIRE_BROWSER").is_some() => panic!(
            "MESHWORM_REQUIRE_BROWSER is set but no chromium was found on PATH \
             (apt-get install chromium, or set MESHWORM_CHROMIUM)"
        ),
        None => {
            eprintln!(
                "\n*** SKIPPED {test}: no chromium on PATH — the report was NOT checked in a \
                 browser (apt-get install chromium; CI sets MESHWORM_REQUIRE_BROWSER=1) ***\n"
            );
            None
        }
    }
}

/// Installed first in <head>: records every error, failed resource and console error or
/// warning; at `load`, writes the images' state and the errors into the DOM.
const PROBE: &str = r#"<script>
(function () {
  var errors = [];
  window.addEventListener('error', function (e) {
    var t = e.target;
    if (t && t.tagName) {
      errors.push('resource failed: ' + t.tagName + ' ' + String(t.currentSrc || t.src || '').slice(0, 60));
    } else {
      errors.push('error: ' + e.message);
    }
  }, true);
  window.addEventListener('unhandledrejection', function (e) { errors.push('rejection: ' + e.reason); });
  ['error', 'warn'].forEach(function (k) {
    var original = console[k];
    console[k] = function () {
      errors.push('console.' + k + ': ' + Array.prototype.join.call(arguments, ' '));
      original.apply(console, arguments);
    };
  });
  window.addEventListener('load', function () {
    var images = Array.prototype.slice.call(document.images);
    var result = {
      images: images.length,
      rendered: images.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length,
      widths: images.map(function (i) { return i.naturalWidth; }),
      tables: document.querySelectorAll('table').length,
      errors: errors
    };
    var pre = document.createElement('pre');
    pre.id = 'meshworm-probe';
    pre.textContent = 'MESHWORM-PROBE ' + JSON.stringify(result) + ' END-PROBE';
    document.body.appendChild(pre);
  });
})();
</script>"#;

/// What the browser saw.
#[derive(Debug)]
struct Seen {
    probe: serde_json::Value,
    console_lines: Vec<String>,
}

/// Loads `page` in headless chromium and returns the probe's findings.
fn load_in_browser(browser: &Path, page: &Path) -> Seen {
    let html = std::fs::read_to_string(page).unwrap();
    let head = html.find("<head>").expect("the page has a <head>") + "<head>".len();
    let probed = format!("{}\n{PROBE}\n{}", &html[..head], &html[head..]);
    let dir = tempfile::tempdir().unwrap();
    let probe_page = dir.path().join("probed.html");
    std::fs::write(&probe_page, probed).unwrap();
    let profile = dir.path().join("profile");
    let url = format!("file://{}", probe_page.display());
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=10000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(&url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", browser.display()));
    // read both pipes while waiting, with a deadline
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).ok();
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stderr, &mut s).ok();
        s
    });
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium did not finish loading the report within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let dom = out.join().unwrap();
    let log = err.join().unwrap();
    let console_lines: Vec<String> = log
        .lines()
        .filter(|l| l.contains("CONSOLE"))
        .map(str::to_string)
        .collect();
    // the probe's output element (the script's own text names the markers too)
    let marker = "<pre id=\"meshworm-probe\">MESHWORM-PROBE ";
    let start = dom.find(marker).unwrap_or_else(|| {
        panic!(
            "the probe did not run; DOM: {}…\nlog: {log}",
            &dom[..dom.len().min(500)]
        )
    });
    let end = dom[start..].find(" END-PROBE").unwrap() + start;
    let text = dom[start + marker.len()..end]
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&");
    Seen {
        probe: serde_json::from_str(&text).unwrap_or_else(|e| panic!("probe JSON ({e}): {text}")),
        console_lines,
    }
}

fn paper_report(dir: &Path) -> PathBuf {
    let out = support::bench(dir)
        .args(["paper", "--cycles", "4", "--iterations", "4"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("report.html")
}

#[test]
fn report_html_is_self_contained_and_renders_in_a_real_browser() {
    let dir = tempfile::tempdir().unwrap();
    let report = paper_report(dir.path());
    let html = std::fs::read_to_string(&report).unwrap();
    // self-contained: every image inline, nothing fetched, no script
    assert!(!html.contains("<script"), "no script in the report");
    assert!(!html.contains("<link"), "no external stylesheet");
    let images = html.matches("<img ").count();
    assert_eq!(
        images,
        html.matches("src=\"data:image/png;base64,").count(),
        "every image is an inline PNG"
    );
    // the table, every figure of the run and the provenance
    let figures: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("figures.json")).unwrap())
            .unwrap();
    let stems: Vec<&str> = figures["figures"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["stem"].as_str().unwrap())
        .collect();
    assert_eq!(images, stems.len(), "{stems:?}");
    for fig in ["fig12", "fig14", "fig15", "fig16", "fig17", "fig19"] {
        assert!(
            stems.iter().any(|s| s.starts_with(fig)),
            "{fig} in {stems:?}"
        );
    }
    assert!(html.contains("id=\"results\"") && html.contains("calibrated optimum τ"));
    assert!(html.contains("id=\"provenance\"") && html.contains("git_commit"));
    assert!(html.contains("scene_sha256"));

    let Some(browser) =
        browser_or_skip("report_html_is_self_contained_and_renders_in_a_real_browser")
    else {
        return;
    };
    let seen = load_in_browser(&browser, &report);
    let p = &seen.probe;
    assert_eq!(p["images"].as_u64().unwrap() as usize, images, "{p}");
    assert_eq!(p["rendered"], p["images"], "every image rendered: {p}");
    assert!(
        p["widths"]
            .as_array()
            .unwrap()
            .iter()
            .all(|w| w.as_u64().unwrap() > 0),
        "{p}"
    );
    assert!(p["tables"].as_u64().unwrap() >= 2, "{p}");
    assert_eq!(
        p["errors"].as_array().unwrap().len(),
        0,
        "errors in the browser: {p}"
    );
    assert!(
        seen.console_lines.is_empty(),
        "console messages: {:?}",
        seen.console_lines
    );
}

/// The check can fail: a report with a corrupt image is caught.
#[test]
fn report_html_probe_catches_a_broken_image() {
    let Some(browser) = browser_or_skip("report_html_probe_catches_a_broken_image") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let page = dir.path().join("broken.html");
    std::fs::write(
        &page,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>t</title></head><body>\
         <img src=\"data:image/png;base64,iVBORw0KGgoAAAAN\" alt=\"broken\">\
         <img src=\"data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==\" alt=\"fine\">\
         </body></html>",
    )
    .unwrap();
    let seen = load_in_browser(&browser, &page);
    let p = &seen.probe;
    assert_eq!(p["images"], 2, "{p}");
    assert_eq!(
        p["rendered"], 1,
        "the corrupt image must not count as rendered: {p}"
    );
    assert!(!p["errors"].as_array().unwrap().is_empty(), "{p}");
}
