//! Everything a run leaves behind: tables and text on stdout (or one JSON object with `--json`),
//! CSV files and PNG/SVG plots in the output directory, progress bars on stderr.

pub mod accuracy;
pub mod calibrate;
pub mod csv;
pub mod figures;
pub mod fit;
pub mod gait;
pub mod partial;
pub mod plot;
pub mod provenance;
pub mod pulse;
pub mod replay;
pub mod report;
pub mod speed;
pub mod sweep;
pub mod table;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub use self::csv::Csv;
pub use self::plot::{Chart, Figure, Series};
pub use self::table::Table;

/// Prints a line on stdout; a closed pipe (`| head`) is not an error worth a panic.
pub fn print_line(text: &dyn std::fmt::Display) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "{text}");
}

/// Where and how a command reports.
#[derive(Debug)]
pub struct Output {
    dir: PathBuf,
    json: bool,
    quiet: bool,
    written: Mutex<Vec<PathBuf>>,
    figures: Mutex<Vec<serde_json::Value>>,
    run: provenance::Run,
}

impl Output {
    /// Reports to stdout and files under `dir`, for `run`.
    pub fn new(dir: PathBuf, json: bool, quiet: bool, run: provenance::Run) -> Output {
        Output {
            dir,
            json,
            quiet,
            written: Mutex::new(Vec::new()),
            figures: Mutex::new(Vec::new()),
            run,
        }
    }

    /// The run's provenance.
    pub fn run(&self) -> &provenance::Run {
        &self.run
    }

    /// The provenance object as it stands (status "ok": the result is being reported).
    pub fn provenance(&self) -> serde_json::Value {
        self.run
            .to_json(provenance::Status::Ok, None, &self.written())
    }

    /// Writes `run.json` with the run's outcome.
    pub fn write_run_json(
        &self,
        status: provenance::Status,
        error: Option<&str>,
    ) -> Result<PathBuf> {
        self.run.write(&self.dir, status, error, &self.written())
    }

    /// The output directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether the result goes out as JSON.
    pub fn is_json(&self) -> bool {
        self.json
    }

    /// Whether chatter and progress are suppressed.
    pub fn is_quiet(&self) -> bool {
        self.quiet || self.json
    }

    /// Prints a result line (tables, summaries) unless the output is JSON.
    pub fn say(&self, text: impl std::fmt::Display) {
        if !self.json {
            print_line(&text);
        }
    }

    /// Prints chatter (what is being done) on stderr unless quiet or JSON.
    pub fn note(&self, text: impl std::fmt::Display) {
        if !self.is_quiet() {
            eprintln!("{text}");
        }
    }

    /// Prints the JSON result on stdout (only with `--json`), with the run's provenance under
    /// `"provenance"`.
    pub fn json(&self, value: &serde_json::Value) -> Result<()> {
        if self.json {
            let mut value = value.clone();
            if let Some(object) = value.as_object_mut() {
                // A command's own provenance entries (`paper`: each figure's kind, keyed like
                // the figures) stand beside the run's.
                let mut run = self.provenance();
                if let (Some(serde_json::Value::Object(own)), Some(run)) =
                    (object.remove("provenance"), run.as_object_mut())
                {
                    for (k, v) in own {
                        run.entry(k).or_insert(v);
                    }
                }
                object.insert("provenance".to_string(), run);
            }
            let text =
                serde_json::to_string_pretty(&value).context("cannot encode the JSON result")?;
            print_line(&text);
        }
        Ok(())
    }

    /// Writes a CSV file `name.csv` in the output directory.
    pub fn csv(&self, name: &str, csv: &Csv) -> Result<PathBuf> {
        let path = csv.save(&self.dir, name)?;
        self.files().push(path.clone());
        Ok(path)
    }

    /// Writes `stem.png` and `stem.svg` in the output directory (panels in one column).
    pub fn plot(&self, stem: &str, panels: &[Chart]) -> Result<()> {
        self.figure(stem, &Figure::column(panels.to_vec()))
    }

    /// Writes `figure` as `stem.png` and `stem.svg`, and its measurements into
    /// `figures.json` (every figure of the run: series drawn, pixels each left visible, tick
    /// labels and whether they fit).
    pub fn figure(&self, stem: &str, figure: &Figure) -> Result<()> {
        let (paths, facts) = plot::save_figure(&self.dir, stem, figure)?;
        self.files().extend(paths);
        let manifest = {
            let mut figures = self
                .figures
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            figures.retain(|f| f["stem"] != stem);
            figures.push(facts);
            serde_json::json!({ "figures": *figures })
        };
        let path = self.dir.join("figures.json");
        let text = serde_json::to_string_pretty(&manifest).context("cannot encode figures.json")?;
        std::fs::write(&path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        let mut files = self.files();
        if !files.contains(&path) {
            files.push(path);
        }
        Ok(())
    }

    /// The measurements of every figure written so far (see [`Output::figure`]).
    pub fn figures(&self) -> Vec<serde_json::Value> {
        self.figures
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    fn files(&self) -> std::sync::MutexGuard<'_, Vec<PathBuf>> {
        self.written
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Records a file written into the output directory by other means.
    pub fn add_file(&self, path: PathBuf) {
        let mut files = self.files();
        if !files.contains(&path) {
            files.push(path);
        }
    }

    /// Every file written so far.
    pub fn written(&self) -> Vec<PathBuf> {
        self.files().clone()
    }

    /// Prints where the files went (unless JSON).
    pub fn say_written(&self) {
        let files = self.written();
        if !files.is_empty() {
            self.say(format!(
                "wrote {} files to {}",
                files.len(),
                self.dir.display()
            ));
        }
    }

    /// A progress bar of `len` steps on stderr; hidden with --json/--quiet or when stdout is not
    /// a terminal.
    pub fn progress(&self, len: u64, message: &str) -> ProgressBar {
        let visible =
            !self.is_quiet() && std::io::stdout().is_terminal() && std::io::stderr().is_terminal();
        let bar = if visible {
            ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        if let Ok(style) =
            ProgressStyle::with_template("{msg:24} [{bar:32}] {pos}/{len} {elapsed_precise}")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(message.to_string());
        if visible {
            bar.enable_steady_tick(Duration::from_millis(200));
        }
        bar
    }
}
