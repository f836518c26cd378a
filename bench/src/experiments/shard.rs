//! Many model runs split over a batch engine: `--shard i/n` (or the index from
//! `SLURM_ARRAY_TASK_ID`, `JOB_COMPLETION_INDEX` or `PARALLEL_SEQ` with `--shards n`) runs the
//! items `i, i + n, i + 2n, …` and writes one result file per shard; `merge` checks that the
//! files are one complete set and combines them into exactly what the unsharded run gives.
//!
//! A shard's file is a pure function of its inputs (recordings, scene, options, seed), written
//! atomically (temporary file, then rename): a rerun of a shard reproduces it byte for byte.
//!
//! Exit codes tell a batch engine what to retry (3 is the bench's exit for coil damage):
//! [`EXIT_MODEL`] for a failed model run (the
//! emulator's physics, or a parameter value the scene rejects: retrying will not help),
//! [`EXIT_INFRASTRUCTURE`] for a failed infrastructure step (a file that cannot be read or
//! written, a missing or foreign shard: retry once it is fixed).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::fit::StartResult;

/// Exit code of a failed model run.
pub const EXIT_MODEL: u8 = 4;
/// Exit code of a failed infrastructure step.
pub const EXIT_INFRASTRUCTURE: u8 = 5;

/// A model run failed (exit [`EXIT_MODEL`]).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ModelRunFailed(pub String);

/// An infrastructure step failed (exit [`EXIT_INFRASTRUCTURE`]).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InfrastructureFailed(pub String);

/// A `--shard`/`--shards` setting that does not name a shard (a usage error).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ShardSpecError(pub String);

/// One shard of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Index, from 0.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

/// Environment variables that carry a batch engine's task index, and whether it counts from 1.
pub const INDEX_VARIABLES: [(&str, bool); 3] = [
    ("SLURM_ARRAY_TASK_ID", false),
    ("JOB_COMPLETION_INDEX", false),
    ("PARALLEL_SEQ", true),
];

/// The shard from `--shard i/n`, else from `--shards n` and the batch engine's index variable
/// (`lookup` reads the environment), else none.
///
/// # Errors
/// A malformed `--shard`, an index out of range, `--shards` without an index variable.
pub fn resolve(
    flag: Option<&str>,
    shards: Option<usize>,
    lookup: impl Fn(&str) -> Option<String>,
) -> Result<Option<Shard>, ShardSpecError> {
    let bad = |m: String| ShardSpecError(m);
    if let Some(text) = flag {
        let (i, n) = text
            .split_once('/')
            .ok_or_else(|| bad(format!("--shard {text}: expected i/n, e.g. 0/4")))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| bad(format!("--shard {text}: `{i}` is not an index")))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| bad(format!("--shard {text}: `{n}` is not a count")))?;
        if count == 0 || index >= count {
            return Err(bad(format!("--shard {text}: needs 0 ≤ i < n")));
        }
        return Ok(Some(Shard { index, count }));
    }
    let Some(count) = shards else { return Ok(None) };
    if count == 0 {
        return Err(bad("--shards must be ≥ 1".into()));
    }
    for (name, from_one) in INDEX_VARIABLES {
        let Some(value) = lookup(name) else { continue };
        let raw: usize = value
            .trim()
            .parse()
            .map_err(|_| bad(format!("{name}={value} is not an index")))?;
        let offset = match (name, lookup("SLURM_ARRAY_TASK_MIN")) {
            ("SLURM_ARRAY_TASK_ID", Some(min)) => min.trim().parse().unwrap_or(0),
            _ => usize::from(from_one),
        };
        let index = raw
            .checked_sub(offset)
            .filter(|&i| i < count)
            .ok_or_else(|| bad(format!("{name}={value} is outside 0..{count} shards")))?;
        return Ok(Some(Shard { index, count }));
    }
    Err(bad(format!(
        "--shards {count} needs --shard i/n or one of {}",
        INDEX_VARIABLES.map(|v| v.0).join(", ")
    )))
}

/// The items of `total` that `shard` runs (all without a shard).
pub fn items(total: usize, shard: Option<Shard>) -> Vec<usize> {
    match shard {
        None => (0..total).collect(),
        Some(s) => (s.index..total).step_by(s.count).collect(),
    }
}

/// A shard's result file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// `meshworm fit shard v1`.
    pub format: String,
    /// Identity of the fit (a hash of its inputs); shards of one fit share it.
    pub fit_id: String,
    /// What the fit is (recordings, parameters, scene, options), for the merged result.
    pub spec: serde_json::Value,
    /// This shard.
    pub shard: Shard,
    /// Items in all.
    pub total: usize,
    /// The results of this shard's items.
    pub results: Vec<StartResult>,
}

/// The format tag of shard files.
pub const SHARD_FORMAT: &str = "meshworm fit shard v1";

/// Writes `bytes` to `path` atomically (a temporary file beside it, then a rename).
///
/// # Errors
/// [`InfrastructureFailed`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), InfrastructureFailed> {
    let fail =
        |e: std::io::Error| InfrastructureFailed(format!("cannot write {}: {e}", path.display()));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(fail)?;
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(fail)
}

/// Checks that `files` are one complete set of shards of one fit; returns every item's
/// result in item order, with the fit's spec and id.
///
/// # Errors
/// [`InfrastructureFailed`]: no files, another format, shards of different fits, a missing or
/// repeated shard, an item missing.
pub fn merge(
    files: &[ShardFile],
) -> Result<(String, serde_json::Value, Vec<StartResult>), InfrastructureFailed> {
    let bad = |m: String| InfrastructureFailed(m);
    let first = files
        .first()
        .ok_or_else(|| bad("no shard files to merge".into()))?;
    let count = first.shard.count;
    let mut seen = vec![false; count];
    let mut results: Vec<Option<StartResult>> = vec![None; first.total];
    for f in files {
        if f.format != SHARD_FORMAT {
            return Err(bad(format!("not a fit shard file (format `{}`)", f.format)));
        }
        if f.fit_id != first.fit_id || f.total != first.total || f.shard.count != count {
            return Err(bad(format!(
                "shard {}/{} belongs to another fit ({}) than shard {}/{} ({})",
                f.shard.index, f.shard.count, f.fit_id, first.shard.index, count, first.fit_id
            )));
        }
        let slot = seen
            .get_mut(f.shard.index)
            .ok_or_else(|| bad(format!("shard index {} ≥ {count}", f.shard.index)))?;
        if *slot {
            return Err(bad(format!("shard {}/{count} given twice", f.shard.index)));
        }
        *slot = true;
        for r in &f.results {
            let cell = results
                .get_mut(r.index)
                .ok_or_else(|| bad(format!("item {} ≥ {}", r.index, first.total)))?;
            *cell = Some(r.clone());
        }
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| !**s)
        .map(|(i, _)| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(bad(format!("missing shard(s) {}", missing.join(", "))));
    }
    let results = results
        .into_iter()
        .enumerate()
        .map(|(i, r)| r.ok_or_else(|| bad(format!("item {i} is in no shard"))))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((first.fit_id.clone(), first.spec.clone(), results))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_shard_comes_from_the_flag_or_the_batch_engine() {
        let none = |_: &str| None;
        assert_eq!(resolve(None, None, none).unwrap(), None);
        assert_eq!(
            resolve(Some("1/4"), None, none).unwrap(),
            Some(Shard { index: 1, count: 4 })
        );
        assert!(resolve(Some("4/4"), None, none).is_err());
        assert!(resolve(Some("x"), None, none).is_err());
        let parallel = |k: &str| (k == "PARALLEL_SEQ").then(|| "3".to_string());
        assert_eq!(
            resolve(None, Some(4), parallel).unwrap(),
            Some(Shard { index: 2, count: 4 })
        );
        let slurm = |k: &str| match k {
            "SLURM_ARRAY_TASK_ID" => Some("5".to_string()),
            "SLURM_ARRAY_TASK_MIN" => Some("2".to_string()),
            _ => None,
        };
        assert_eq!(resolve(None, Some(4), slurm).unwrap().unwrap().index, 3);
        assert!(resolve(None, Some(4), none).is_err());
        assert_eq!(items(10, Some(Shard { index: 1, count: 4 })), [1, 5, 9]);
        assert_eq!(items(3, None), [0, 1, 2]);
    }
}
