//! Ctrl-C: the handler only sets a flag; the running experiment notices it at its next step,
//! stops, switches every channel off through the driver and the binary exits non-zero.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// The experiment was interrupted by Ctrl-C.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interrupted;

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("interrupted (Ctrl-C): every channel switched off")
    }
}

impl std::error::Error for Interrupted {}

/// Installs the Ctrl-C handler (once per process; later calls are no-ops).
pub fn install() {
    // A second installation fails with MultipleHandlers; the first one is what we want.
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
}

/// Whether Ctrl-C was pressed.
pub fn requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// `Err(Interrupted)` once Ctrl-C was pressed.
pub fn check() -> Result<(), Interrupted> {
    if requested() {
        Err(Interrupted)
    } else {
        Ok(())
    }
}

/// The flag itself, for loops that take an `&AtomicBool` (e.g. the PTY server).
pub fn flag() -> &'static AtomicBool {
    &STOP
}
