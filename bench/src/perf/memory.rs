//! Memory: peak resident set of `meshworm-bench paper` (run as a child process, its `VmHWM`
//! polled from `/proc/<pid>/status` until it exits) and the firmware's state size.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};
use meshworm_firmware::Firmware;
use meshworm_sim::board::{Adc, Gate};
use serde::{Deserialize, Serialize};

/// How often the child's status is read.
const POLL: Duration = Duration::from_millis(1);

/// Peak memory of one child run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PeakRss {
    /// The command line run.
    pub command: String,
    /// Highest `VmHWM` seen (KiB); the last read is at most [`POLL`] before the exit.
    pub peak_kib: u64,
    /// Wall time of the child (s).
    pub wall_s: f64,
    /// Whether the child exited successfully.
    pub success: bool,
}

/// Firmware state sizes (bytes, on this host build: `usize` is 8 bytes here, 2 on AVR).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FirmwareState {
    /// The 8-channel board build (the ATmega88PA board).
    pub channels_8: usize,
    /// The 32-channel build.
    pub channels_32: usize,
    /// The 128-channel build (worm-100 runs on it).
    pub channels_128: usize,
    /// The 256-channel build.
    pub channels_256: usize,
}

/// The firmware's own state size per channel-count build.
pub fn firmware_state() -> FirmwareState {
    FirmwareState {
        channels_8: Firmware::<Gate, Adc, 8>::state_size(),
        channels_32: Firmware::<Gate, Adc, 32>::state_size(),
        channels_128: Firmware::<Gate, Adc, 128>::state_size(),
        channels_256: Firmware::<Gate, Adc, 256>::state_size(),
    }
}

/// `VmHWM` of process `pid` in KiB, if readable.
pub fn vm_hwm_kib(pid: u32) -> Option<u64> {
    status_kib(&format!("/proc/{pid}/status"))
}

/// `VmHWM` of this process in KiB, if readable.
pub fn own_vm_hwm_kib() -> Option<u64> {
    status_kib("/proc/self/status")
}

fn status_kib(path: &str) -> Option<u64> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Runs `exe args…` (output discarded) and tracks its peak RSS until it exits or `limit`
/// passes (then it is killed).
///
/// # Errors
/// The child could not be started, or its status was never readable.
pub fn peak_rss_of(exe: &Path, args: &[&str], limit: Duration) -> Result<PeakRss> {
    let command = format!("{} {}", exe.display(), args.join(" "));
    let start = Instant::now();
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start `{command}`"))?;
    let pid = child.id();
    let mut peak = None::<u64>;
    let status = loop {
        if let Some(kib) = vm_hwm_kib(pid) {
            peak = Some(peak.map_or(kib, |p| p.max(kib)));
        }
        if let Some(status) = child.try_wait().context("cannot wait for the child")? {
            break Some(status);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(POLL);
    };
    let Some(peak_kib) = peak else {
        bail!("the status of `{command}` was never readable");
    };
    Ok(PeakRss {
        command,
        peak_kib,
        wall_s: start.elapsed().as_secs_f64(),
        success: status.is_some_and(|s| s.success()),
    })
}
