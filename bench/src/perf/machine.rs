//! The machine a figure came from: CPU model, cores, load average.

use serde::{Deserialize, Serialize};

/// Where and under what load the figures were taken.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Machine {
    /// CPU model name from `/proc/cpuinfo`.
    pub cpu: String,
    /// Logical cores available to this process.
    pub cores: usize,
    /// 1-, 5- and 15-minute load averages from `/proc/loadavg`.
    pub load: [f64; 3],
}

impl Machine {
    /// Reads the machine description now (unknown fields are empty or zero).
    pub fn now() -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|text| {
                text.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_default();
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        Machine {
            cpu,
            cores,
            load: load(),
        }
    }
}

/// The load averages now.
pub fn load() -> [f64; 3] {
    let mut out = [0.0; 3];
    if let Ok(text) = std::fs::read_to_string("/proc/loadavg") {
        for (slot, value) in out.iter_mut().zip(text.split_whitespace()) {
            *slot = value.parse().unwrap_or(0.0);
        }
    }
    out
}
