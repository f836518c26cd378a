//! Usage errors: a bad argument that only shows once the target is known (a channel the board
//! lacks, a recording longer than memory holds …). They exit with 2, like clap's own errors,
//! so a script can tell "you asked for something impossible" (2) from "the run failed" (1).

use std::fmt;

/// A bad argument, found after parsing. Wrap with [`usage`] or return with [`bail_usage!`](crate::bail_usage).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UsageError(pub String);

impl fmt::Display for UsageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A usage error as an [`anyhow::Error`].
pub fn usage(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UsageError(message.into()))
}

/// Whether `error` (or one of its causes) is a [`UsageError`].
pub fn is_usage(error: &anyhow::Error) -> bool {
    error
        .chain()
        .any(|cause| cause.downcast_ref::<UsageError>().is_some())
}

/// Returns early with a [`UsageError`] built like `format!`.
#[macro_export]
macro_rules! bail_usage {
    ($($arg:tt)*) => {
        return Err($crate::usage::usage(format!($($arg)*)))
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_errors_are_found_through_context() {
        let e = usage("--channel 3: the board has channels 0..1").context("sweep");
        assert!(is_usage(&e));
        assert!(!is_usage(&anyhow::anyhow!("board vanished")));
    }
}
