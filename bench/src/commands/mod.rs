//! One module per subcommand; [`run`] dispatches.

pub mod accuracy;
pub mod calibrate;
pub mod fit;
pub mod gait;
pub mod import_track;
pub mod info;
pub mod paper;
pub mod perf;
pub mod ports;
pub mod pulse;
pub mod replay;
pub mod serve;
pub mod speed;
pub mod sweep;

use std::path::PathBuf;

use anyhow::Result;

use crate::args::Invocation;
use crate::cli::{Cli, Command, GlobalArgs};
use crate::output::Output;
use crate::output::partial::PartialData;
use crate::output::provenance::{Run, Status};
use crate::usage::usage;

/// What every command gets: the global options and the output.
#[derive(Debug)]
pub struct Context {
    /// Global options.
    pub global: GlobalArgs,
    /// Where results go.
    pub out: Output,
}

impl Command {
    /// The subcommand's name (for the default output directory).
    pub fn name(&self) -> &'static str {
        match self {
            Command::Ports => "ports",
            Command::Info => "info",
            Command::Pulse(_) => "pulse",
            Command::Gait(_) => "gait",
            Command::Sweep(_) => "sweep",
            Command::Calibrate(_) => "calibrate",
            Command::Speed(_) => "speed",
            Command::Paper(_) => "paper",
            Command::Accuracy(_) => "accuracy",
            Command::Serve(_) => "serve",
            Command::Perf(_) => "perf",
            Command::Replay(_) => "replay",
            Command::Fit(_) => "fit",
            Command::Merge(_) => "fit",
            Command::ImportTrack(_) => "import-track",
        }
    }
}

/// Runs the parsed command line: checks the output directory (by writing `run.json` with
/// status "running") before anything runs, dispatches, and records the outcome in `run.json`.
pub fn run(cli: Cli, invocation: Invocation) -> Result<()> {
    let dir = cli
        .global
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(cli.command.name()));
    let record = Run::start(
        invocation.argv,
        cli.command.name(),
        cli.global.seed,
        invocation.seed_given,
    );
    let out = Output::new(dir, cli.global.json, cli.global.quiet, record);
    out.write_run_json(Status::Running, None).map_err(|e| {
        usage(format!(
            "--out {}: the output directory is not writable: {}",
            out.dir().display(),
            crate::one_line(&e)
        ))
    })?;
    let ctx = Context {
        global: cli.global,
        out,
    };
    if let Some(path) = &ctx.global.record {
        let command: Vec<String> = std::env::args().collect();
        crate::record::start(path, &command)?;
    }
    let result = dispatch(&ctx, &cli.command);
    // The recording is closed whatever happened, so a failed run still leaves its file.
    let result = match crate::record::active() {
        Some(recorder) => {
            let closed = recorder.finish();
            ctx.out.note(format!(
                "recorded {} session(s) to {}",
                recorder.sessions(),
                recorder.path()
            ));
            match (result, closed) {
                (Ok(()), Err(e)) => Err(e),
                (result, _) => result,
            }
        }
        None => result,
    };
    // A run that stopped early keeps what it had recorded, and says where.
    let result = result.map_err(|error| keep_partial(&ctx.out, error));
    let (status, error) = match &result {
        Ok(()) => (Status::Ok, None),
        Err(e)
            if e.downcast_ref::<crate::interrupt::Interrupted>().is_some()
                || crate::interrupt::requested() =>
        {
            (Status::Interrupted, Some(crate::one_line(e)))
        }
        Err(e) => (Status::Failed, Some(crate::one_line(e))),
    };
    let written = ctx.out.write_run_json(status, error.as_deref());
    result?;
    written.map(|_| ())
}

/// Writes the partial data `error` carries (if any) and names the file in the error.
fn keep_partial(out: &Output, error: anyhow::Error) -> anyhow::Error {
    let Some(partial) = PartialData::find(&error) else {
        return error;
    };
    let until = partial
        .until_s
        .map(|t| format!(" up to t = {t:.3} s"))
        .unwrap_or_default();
    let line = match out.csv(&partial.file_stem(), &partial.csv) {
        Ok(path) => format!(
            "the {} samples recorded{until} are kept in {}",
            partial.samples,
            path.display()
        ),
        Err(e) => format!(
            "the {} samples recorded{until} could not be kept: {}",
            partial.samples,
            crate::one_line(&e)
        ),
    };
    error.context(line)
}

fn dispatch(ctx: &Context, command: &Command) -> Result<()> {
    match command {
        Command::Ports => ports::run(ctx),
        Command::Info => info::run(ctx),
        Command::Pulse(args) => pulse::run(ctx, args),
        Command::Gait(args) => gait::run(ctx, args),
        Command::Sweep(args) => sweep::run(ctx, args),
        Command::Calibrate(args) => calibrate::run(ctx, args),
        Command::Speed(args) => speed::run(ctx, args),
        Command::Paper(args) => paper::run(ctx, args),
        Command::Accuracy(args) => accuracy::run(ctx, args),
        Command::Serve(args) => serve::run(ctx, args),
        Command::Perf(args) => perf::run(ctx, args),
        Command::Replay(args) => replay::run(ctx, args),
        Command::Fit(args) => fit::run(ctx, args),
        Command::Merge(args) => fit::merge(ctx, args),
        Command::ImportTrack(args) => import_track::run(ctx, args),
    }
}
