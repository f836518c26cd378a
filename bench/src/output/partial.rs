//! Data recorded before a run failed: a run that loses its board (or is interrupted) midway
//! keeps what it recorded up to then in `NAME_partial.csv`, and its error line says so.
//!
//! A measuring loop wraps its failure with [`PartialData::wrap`]; [`crate::commands::run`]
//! finds it in the error's causes, writes the table and names the file in the error line.

use std::error::Error;
use std::fmt;

use super::Csv;

/// The table a run had recorded when it failed, carried by its error.
#[derive(Debug)]
pub struct PartialData {
    /// File stem, without `_partial.csv`.
    pub name: String,
    /// What was recorded up to the failure.
    pub csv: Csv,
    /// Samples in `csv`.
    pub samples: usize,
    /// Time of the last sample (s), when there is one.
    pub until_s: Option<f64>,
    source: anyhow::Error,
}

impl PartialData {
    /// `error`, carrying the `samples` rows of `csv` (last at `until_s`) to be kept as
    /// `name_partial.csv`.
    pub fn wrap(
        error: anyhow::Error,
        name: impl Into<String>,
        csv: Csv,
        samples: usize,
        until_s: Option<f64>,
    ) -> anyhow::Error {
        anyhow::Error::new(PartialData {
            name: name.into(),
            csv,
            samples,
            until_s,
            source: error,
        })
    }

    /// The file stem the table is written under.
    pub fn file_stem(&self) -> String {
        format!("{}_partial", self.name)
    }

    /// Finds the partial data among `error`'s causes.
    pub fn find(error: &anyhow::Error) -> Option<&PartialData> {
        error
            .chain()
            .find_map(|cause| cause.downcast_ref::<PartialData>())
    }
}

impl fmt::Display for PartialData {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the run stopped early")
    }
}

impl Error for PartialData {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        Some(self.source.as_ref())
    }
}

/// Runs `result` through: an error comes back carrying `table()`'s partial data (computed only
/// on failure).
pub fn keep_on_error<T>(
    result: anyhow::Result<T>,
    name: &str,
    table: impl FnOnce() -> (Csv, usize, Option<f64>),
) -> anyhow::Result<T> {
    result.map_err(|error| {
        let (csv, samples, until_s) = table();
        PartialData::wrap(error, name, csv, samples, until_s)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_partial_data_is_found_and_the_cause_kept() {
        let mut csv = Csv::new(&["t_s"]);
        csv.push(&[0.5]);
        let error = keep_on_error::<()>(Err(anyhow::anyhow!("board lost")), "gait", || {
            (csv, 1, Some(0.5))
        })
        .unwrap_err()
        .context("the gait failed");
        let partial = PartialData::find(&error).unwrap();
        assert_eq!(partial.file_stem(), "gait_partial");
        assert_eq!(partial.samples, 1);
        assert!(error.chain().any(|c| c.to_string() == "board lost"));
    }
}
