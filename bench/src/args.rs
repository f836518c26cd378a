//! Parsing the command line: range-checked value parsers (every numeric argument says what it
//! accepts in one line), the command tree with the global options shown once, and clap's
//! errors as one line with exit code 2.
//!
//! Global options (`--port`, `--sim`, `--seed`, `--out` …) may stand before or after the
//! subcommand (`--sim paper gait` = `gait --sim paper` = `gait --sim=paper`). They are listed
//! in `meshworm-bench --help` only; each subcommand's help ends with one line naming them.

use std::ffi::OsString;

use clap::parser::ValueSource;
use clap::{Arg, ArgMatches, Command, CommandFactory, FromArgMatches};

use crate::cli::Cli;

/// A whole number in `lo..=hi`; `what` names it ("a whole number of milliseconds").
fn whole(s: &str, lo: u64, hi: u64, what: &str) -> Result<u64, String> {
    let t = s.trim();
    let range = format!("must be {what} from {lo} to {hi}, got {t}");
    match t.parse::<i128>() {
        Ok(v) if v >= i128::from(lo) && v <= i128::from(hi) => u64::try_from(v).map_err(|_| range),
        Ok(_) => Err(range),
        Err(_) if t.parse::<f64>().is_ok() => Err(format!("{range} (no fractions)")),
        Err(_) => Err(format!(
            "must be {what} from {lo} to {hi}; `{t}` is not a number"
        )),
    }
}

fn narrow<T: TryFrom<u64>>(v: u64) -> Result<T, String> {
    T::try_from(v).map_err(|_| format!("{v} is out of range"))
}

/// A duration in ms from 1 to 65,535 (pulse widths, periods, sampling periods).
pub fn ms_u16(s: &str) -> Result<u16, String> {
    narrow(whole(
        s,
        1,
        u64::from(u16::MAX),
        "a whole number of milliseconds",
    )?)
}

/// A duration in ms from 1 to 4,294,967,295 (recording lengths).
pub fn ms_u32(s: &str) -> Result<u32, String> {
    narrow(whole(
        s,
        1,
        u64::from(u32::MAX),
        "a whole number of milliseconds",
    )?)
}

/// A count from 1 to 255 (waves, segments).
pub fn count_u8(s: &str) -> Result<u8, String> {
    narrow(whole(s, 1, u64::from(u8::MAX), "a whole number")?)
}

/// A count from 1 to 65,535 (cycles).
pub fn count_u16(s: &str) -> Result<u16, String> {
    narrow(whole(s, 1, u64::from(u16::MAX), "a whole number")?)
}

/// A count from 0 to 65,535 (cycles left out).
pub fn count0_u16(s: &str) -> Result<u16, String> {
    narrow(whole(s, 0, u64::from(u16::MAX), "a whole number")?)
}

/// Calibration iterations, from 1 to 10,000.
pub fn iterations(s: &str) -> Result<u32, String> {
    narrow(whole(s, 1, 10_000, "a number of iterations")?)
}

/// Repeats of a measurement, from 1 to 1,000.
pub fn repeats(s: &str) -> Result<u32, String> {
    narrow(whole(s, 1, 1_000, "a number of repeats")?)
}

/// A MOSFET channel number, 0 to 255 (the board's own count is checked once it answers).
pub fn channel(s: &str) -> Result<u8, String> {
    narrow(whole(s, 0, u64::from(u8::MAX), "a whole number")?)
}

/// A noise seed, 0 to 2⁶⁴ − 1.
pub fn seed(s: &str) -> Result<u64, String> {
    whole(s, 0, u64::MAX, "a whole number")
}

/// A UART baud rate, 50 to 4,000,000.
pub fn baud(s: &str) -> Result<u32, String> {
    narrow(whole(s, 50, 4_000_000, "a baud rate")?)
}

fn real(s: &str) -> Result<f64, String> {
    let t = s.trim();
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err("must be a finite number".to_string()),
        Err(_) => Err(format!("`{t}` is not a number")),
    }
}

/// A drive level as a PWM duty fraction in (0, 1] (0 would do nothing; 0.25 = a quarter).
pub fn duty(s: &str) -> Result<f64, String> {
    let v = real(s)?;
    if v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(format!(
            "a duty is a fraction of full drive in (0, 1], e.g. 0.25; got {v}"
        ))
    }
}

/// A fraction in (0, 1].
pub fn fraction(s: &str) -> Result<f64, String> {
    let v = real(s)?;
    if v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(format!("must be a fraction in (0, 1], got {v}"))
    }
}

/// A finite number > 0 (currents in mA, times in ms or s, speed factors).
pub fn positive(s: &str) -> Result<f64, String> {
    let v = real(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a number > 0, got {v}"))
    }
}

/// The scene of `--sim`: a built-in name or a TOML file (never empty).
pub fn scene(s: &str) -> Result<String, String> {
    if s.trim().is_empty() {
        return Err("needs a built-in scene name (e.g. paper) or a scene TOML file".to_string());
    }
    let builtin = meshworm_sim::scene::Scene::builtin_names().contains(&s);
    let subcommand = Cli::command().get_subcommands().any(|c| c.get_name() == s);
    if subcommand && !builtin && !std::path::Path::new(s).exists() {
        return Err(format!(
            "`{s}` is a subcommand, not a scene: --sim takes a scene (e.g. `--sim paper {s}`)"
        ));
    }
    Ok(s.to_string())
}

/// How the command line was given: for `run.json`.
#[derive(Debug, Clone)]
pub struct Invocation {
    /// The arguments as given (lossy UTF-8), program name first.
    pub argv: Vec<String>,
    /// Whether `--seed` was given (else the default).
    pub seed_given: bool,
}

/// The long names of the global options, `--port`, `--sim` ….
fn global_names(cmd: &Command) -> Vec<String> {
    cmd.get_arguments()
        .filter(|a| a.is_global_set())
        .filter_map(Arg::get_long)
        .map(|l| format!("--{l}"))
        .collect()
}

/// The command tree: clap's, with every global option hidden from the subcommands' help (one
/// line there names them instead) and negative numbers read as values (so `--ms -5` gets a
/// range message rather than "unexpected argument").
pub fn command() -> Command {
    let mut cmd = Cli::command();
    let globals: Vec<Arg> = cmd
        .get_arguments()
        .filter(|a| a.is_global_set())
        .cloned()
        .collect();
    let note = format!(
        "Global options ({}) go before or after the subcommand: see `meshworm-bench --help`.",
        global_names(&cmd).join(", ")
    );
    let names: Vec<String> = cmd
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .collect();
    for name in names {
        let globals = globals.clone();
        let note = note.clone();
        cmd = cmd.mut_subcommand(name, move |mut sub| {
            for g in globals {
                // clap propagates a global to a subcommand only where it is missing: this
                // hidden copy takes its place, values still reach the top-level matches.
                sub = sub.arg(g.hide(true));
            }
            sub.after_help(note)
        });
    }
    negative_numbers(cmd)
}

fn negative_numbers(cmd: Command) -> Command {
    let cmd = cmd.mut_args(|a| {
        if a.get_action().takes_values() {
            a.allow_negative_numbers(true)
        } else {
            a
        }
    });
    let names: Vec<String> = cmd
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .collect();
    names
        .into_iter()
        .fold(cmd, |cmd, name| cmd.mut_subcommand(name, negative_numbers))
}

/// Parses `args` (program name first).
///
/// # Errors
/// clap's error (usage, help, version) for the caller to print.
pub fn parse(args: impl IntoIterator<Item = OsString>) -> Result<(Cli, Invocation), clap::Error> {
    let args: Vec<OsString> = args.into_iter().collect();
    let matches: ArgMatches = command().try_get_matches_from(&args)?;
    let cli = Cli::from_arg_matches(&matches)?;
    let seed_given = matches.value_source("seed") == Some(ValueSource::CommandLine)
        || matches.subcommand().is_some_and(|(_, sub)| {
            sub.try_get_raw("seed").is_ok_and(|v| v.is_some())
                && sub.value_source("seed") == Some(ValueSource::CommandLine)
        });
    let invocation = Invocation {
        argv: args
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect(),
        seed_given,
    };
    Ok((cli, invocation))
}

/// clap's error message as one line (`invalid value '0' for '--iterations <N>': must be …`):
/// its first paragraph joined, without the usage and tips.
pub fn one_line(error: &clap::Error) -> String {
    let text = error.render().to_string();
    let paragraph: Vec<&str> = text
        .lines()
        .map(str::trim)
        .skip_while(|l| l.is_empty())
        .take_while(|l| !l.is_empty())
        .collect();
    let joined = paragraph.join(" ");
    let first = joined.strip_prefix("error: ").unwrap_or(&joined);
    let first = if first.is_empty() {
        "bad command line"
    } else {
        first
    };
    format!("{first} (see --help)")
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn whole_numbers_say_their_range() {
        assert_eq!(ms_u16("200"), Ok(200));
        assert!(ms_u16("0").unwrap_err().contains("from 1 to 65535"));
        assert!(ms_u16("-5").unwrap_err().contains("got -5"));
        assert!(ms_u16("1.5").unwrap_err().contains("no fractions"));
        assert!(ms_u16("abc").unwrap_err().contains("not a number"));
        assert!(ms_u32("0").is_err());
        assert!(iterations("0").is_err());
        assert!(repeats("0").is_err());
        assert!(baud("0").is_err());
        assert_eq!(seed("18446744073709551615"), Ok(u64::MAX));
        assert!(seed("-1").is_err());
        assert_eq!(count0_u16("0"), Ok(0));
    }

    #[test]
    fn reals_say_their_range() {
        assert_eq!(duty("0.25"), Ok(0.25));
        assert!(duty("0").is_err());
        assert!(duty("250").unwrap_err().contains("fraction"));
        assert!(positive("-5").is_err());
        assert!(positive("nan").is_err());
        assert!(fraction("1.5").is_err());
    }

    #[test]
    fn the_command_tree_is_valid() {
        command().debug_assert();
    }

    #[test]
    fn sim_takes_a_value_before_or_after_the_subcommand() {
        let argv = |a: &[&str]| {
            std::iter::once("meshworm-bench")
                .chain(a.iter().copied())
                .map(OsString::from)
                .collect::<Vec<_>>()
        };
        for args in [
            &["--sim", "paper", "gait"][..],
            &["gait", "--sim", "paper"],
            &["--sim=paper", "gait"],
            &["gait", "--sim=paper"],
        ] {
            let (cli, _) = parse(argv(args)).unwrap();
            assert_eq!(cli.global.sim.as_deref(), Some("paper"), "{args:?}");
            assert_eq!(cli.command.name(), "gait", "{args:?}");
        }
        let (cli, _) = parse(argv(&["--sim", "paper", "paper"])).unwrap();
        assert_eq!(cli.command.name(), "paper");
        assert!(parse(argv(&["gait", "--sim"])).is_err());
        let (_, inv) = parse(argv(&["gait", "--seed", "7"])).unwrap();
        assert!(inv.seed_given);
        let (cli, inv) = parse(argv(&["gait"])).unwrap();
        assert!(!inv.seed_given);
        assert_eq!(cli.global.seed, 1);
    }
}
