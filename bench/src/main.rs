//! `meshworm-bench`: hardware-in-the-loop experiments against the Meshworm board or its
//! emulator, and the reproduction of the paper's results (`meshworm-bench paper`).
//!
//! Every command runs against the built-in emulator when no `--port` is given, and unchanged
//! against a board with `--port PATH`. Errors print one line on stderr and exit non-zero with
//! every channel switched off (2 for a bad argument, 1 for a failed run); Ctrl-C stops the
//! running experiment the same way (130). Every run leaves `run.json` (provenance) in its
//! output directory.

mod args;
mod cli;
mod commands;
mod experiments;
mod hall;
mod interrupt;
mod output;
mod perf;
mod record;
mod stats;
mod target;
mod usage;

use std::process::ExitCode;

/// The error and its causes on one line ("what: why: root cause"), skipping a cause whose text
/// the line already carries (some errors print their source in their own message).
fn one_line(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string().replace('\n', " ");
        if line.contains(text.trim()) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(text.trim());
    }
    line
}

/// Exit code of a bad command line (clap's, and [`usage::UsageError`]s found later).
const EXIT_USAGE: u8 = 2;

/// Exit code of a run during which an emulated coil or its mesh passed its limit.
const EXIT_DAMAGE: u8 = 3;

fn main() -> ExitCode {
    let (cli, invocation) = match args::parse(std::env::args_os()) {
        Ok(parsed) => parsed,
        Err(error) => {
            use clap::error::ErrorKind;
            return match error.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                    let _ = error.print();
                    ExitCode::SUCCESS
                }
                ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
                    let _ = error.print();
                    ExitCode::from(EXIT_USAGE)
                }
                _ => {
                    eprintln!("meshworm-bench: error: {}", args::one_line(&error));
                    ExitCode::from(EXIT_USAGE)
                }
            };
        }
    };
    if cli.global.test_unprotected_board {
        target::disable_thermal_protection_for_tests();
    }
    interrupt::install();
    let result = commands::run(cli, invocation);
    // damage is never silent: one line per damaged coil, and a non-zero exit
    let damage = target::take_damage();
    for line in &damage {
        eprintln!("meshworm-bench: error: damage: {line}");
    }
    match result {
        Ok(()) if damage.is_empty() => ExitCode::SUCCESS,
        Ok(()) => ExitCode::from(EXIT_DAMAGE),
        Err(error) => {
            if error.downcast_ref::<interrupt::Interrupted>().is_some() || interrupt::requested() {
                eprintln!("meshworm-bench: {}", interrupt::Interrupted);
                ExitCode::from(130)
            } else {
                let mut line = one_line(&error);
                if let Some(note) = target::link_loss_note(&error) {
                    line.push_str(" — ");
                    line.push_str(&note);
                }
                eprintln!("meshworm-bench: error: {line}");
                // damage first; then a batch engine retries an infrastructure failure, not a
                // failed model run
                use experiments::shard::{
                    EXIT_INFRASTRUCTURE, EXIT_MODEL, InfrastructureFailed, ModelRunFailed,
                };
                if !damage.is_empty() {
                    ExitCode::from(EXIT_DAMAGE)
                } else if usage::is_usage(&error) {
                    ExitCode::from(EXIT_USAGE)
                } else if error.chain().any(|c| c.is::<ModelRunFailed>()) {
                    ExitCode::from(EXIT_MODEL)
                } else if error.chain().any(|c| c.is::<InfrastructureFailed>()) {
                    ExitCode::from(EXIT_INFRASTRUCTURE)
                } else {
                    ExitCode::FAILURE
                }
            }
        }
    }
}
