//! # meshworm-tests
//!
//! One conformance suite for every Meshworm target. Each test case is written **once**, as a
//! function of a [`Target`], and the [`suite!`] macro turns it into one `#[test]` per target:
//!
//! * `<case>::sim` — the emulator in-process (`SimTransport`), in virtual time;
//! * `<case>::pty` — the emulator behind a pseudo-terminal, through `serialport`, in wall time;
//! * `<case>::board` — a real board on `MESHWORM_PORT`; without one it prints
//!   `skipped: real board (set MESHWORM_PORT=/dev/ttyUSB0) — <case>` and returns.
//!
//! Cases that only make sense on the emulator (ground truth, fault injection, brown-out,
//! soak) list only the `sim` target and end in `_emulator_only`.
//!
//! The library holds the target abstraction ([`target`]), raw frame helpers ([`wire`]),
//! interlock checks from the emulator's gate history ([`gates`]) and every timing tolerance
//! ([`tolerance`]). The suite itself is in `tests/tests/*.rs`; see `tests/README.md`.
//!
//! ```
//! use meshworm_tests::{Target, TargetKind, TargetOptions};
//! let target = Target::open(TargetKind::Sim, &TargetOptions::scene("pins-only"))?
//!     .expect("the emulator is always there");
//! assert!(target.board().info().channels >= 1);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod gates;
pub mod ledger;
pub mod target;
pub mod tolerance;
pub mod wire;

use std::io::Write;

pub use target::{
    Board, Link, RawExchange, Target, TargetError, TargetKind, TargetOptions, board_port,
    board_skip_line, seed_or,
};

/// Serialises the board cases of one test process (there is one board).
static BOARD: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// What a case returns: `Err` fails the test with the error's message.
pub type CaseResult = Result<(), Box<dyn std::error::Error>>;

/// Writes a line straight to the process's stderr, past the test harness's output capture
/// (which only intercepts the `print!` family), so skip lines show in a plain `cargo test`
/// run, with `--nocapture`, and under nextest (which shows a passing test's output with
/// `success-output = "immediate"`, set for the board cases in `.config/nextest.toml`).
pub fn announce(line: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{line}");
}

/// Runs one case on one target: opens it with `options`, runs `body`, fails the test on an
/// error. For a board without `MESHWORM_PORT` it prints the skip line and returns.
///
/// # Panics
/// When the target cannot be opened or the case fails (that is how a test fails).
#[allow(clippy::panic)]
pub fn run_case(
    kind: TargetKind,
    case: &str,
    options: &TargetOptions,
    body: impl FnOnce(&mut Target) -> CaseResult,
) {
    // One board, one case at a time, even under a parallel `cargo test`.
    let _board = (kind == TargetKind::Board && board_port().is_some()).then(|| {
        BOARD
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    });
    match Target::open(kind, options) {
        Ok(Some(mut target)) => {
            if kind == TargetKind::Board {
                std::thread::sleep(tolerance::BOARD_SETTLE);
            }
            if let Err(error) = body(&mut target) {
                panic!("{case} on the {kind} (seed {}): {error}", target.seed());
            }
        }
        Ok(None) => {
            announce(&board_skip_line(case));
        }
        Err(error) => panic!("{case}: cannot open the {kind}: {error}"),
    }
}

/// Prints the skip line of every board case listed, when no board is attached (the summary
/// test the [`suite!`] macro generates per file).
pub fn summarise_board_cases(cases: &[(&str, &str)]) {
    if board_port().is_some() {
        return;
    }
    for (case, targets) in cases {
        if targets.split(',').any(|t| t.trim() == "board") {
            announce(&board_skip_line(case));
        }
    }
}

/// Generates one `#[test]` per target per case, plus a `board_targets_skipped` summary.
///
/// Each case is `case <name>(<target binding>) [<targets>] with <TargetOptions> => { body }`;
/// targets are any of `sim`, `pty`, `board`; the body returns a [`CaseResult`]. The tests are
/// named `<name>::sim`, `<name>::pty`, `<name>::board`.
///
/// ```no_run
/// use meshworm_tests::{suite, TargetOptions};
///
/// suite! {
///     /// The handshake reports at least one channel.
///     case handshake(t) [sim, pty, board] with TargetOptions::default() => {
///         assert!(t.board().info().channels >= 1);
///         Ok(())
///     }
/// }
/// # fn main() {}
/// ```
#[macro_export]
macro_rules! suite {
    (@kind sim) => { $crate::TargetKind::Sim };
    (@kind pty) => { $crate::TargetKind::Pty };
    (@kind board) => { $crate::TargetKind::Board };
    ($( $(#[$meta:meta])* case $name:ident ($t:ident) [$($kind:ident),+] with $options:expr => $body:block )+) => {
        $(
            $(#[$meta])*
            mod $name {
                #[allow(unused_imports)]
                use super::*;

                #[allow(clippy::unnecessary_wraps)]
                fn case($t: &mut $crate::Target) -> $crate::CaseResult $body

                fn options() -> $crate::TargetOptions { $options }

                $(
                    #[test]
                    fn $kind() {
                        $crate::run_case($crate::suite!(@kind $kind), stringify!($name), &options(), case);
                    }
                )+
            }
        )+

        /// Lists every board case of this file that was skipped (no `MESHWORM_PORT`).
        #[test]
        fn board_targets_skipped() {
            $crate::summarise_board_cases(&[$( (stringify!($name), stringify!($($kind),+)) ),+]);
        }
    };
}
