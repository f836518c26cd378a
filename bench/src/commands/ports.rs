//! `ports`: list serial ports.
//!
//! `serialport` is built without libudev, so on Linux it scans `/sys/class/tty`; where that
//! folder is missing (some containers) the bench scans `/dev` for the usual serial names.

use std::path::Path;

use anyhow::Result;
use serde_json::json;
use serialport::SerialPortType;

use super::Context;
use crate::output::Table;

/// One port found.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Port {
    path: String,
    kind: String,
}

fn describe(kind: &SerialPortType) -> String {
    match kind {
        SerialPortType::UsbPort(usb) => {
            let mut s = format!("USB {:04x}:{:04x}", usb.vid, usb.pid);
            if let Some(p) = &usb.product {
                s.push(' ');
                s.push_str(p);
            }
            if let Some(m) = &usb.manufacturer {
                s.push_str(&format!(" ({m})"));
            }
            s
        }
        SerialPortType::PciPort => "PCI".to_string(),
        SerialPortType::BluetoothPort => "Bluetooth".to_string(),
        SerialPortType::Unknown => "unknown".to_string(),
    }
}

/// Names under /dev that are serial ports on Linux and macOS.
fn looks_serial(name: &str) -> bool {
    [
        "ttyUSB", "ttyACM", "ttyS", "ttyAMA", "rfcomm", "cu.", "tty.usb",
    ]
    .iter()
    .any(|p| name.starts_with(p))
}

fn scan_dev() -> Vec<Port> {
    let mut ports: Vec<Port> = std::fs::read_dir("/dev")
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|name| looks_serial(name))
                .map(|name| Port {
                    path: format!("/dev/{name}"),
                    kind: "device node".to_string(),
                })
                .collect()
        })
        .unwrap_or_default();
    ports.sort_by(|a, b| a.path.cmp(&b.path));
    ports
}

fn list() -> Vec<Port> {
    // serialport's sysfs scan expects /sys/class/tty to exist (it panics otherwise).
    if cfg!(target_os = "linux") && !Path::new("/sys/class/tty").is_dir() {
        return scan_dev();
    }
    match serialport::available_ports() {
        Ok(found) if !found.is_empty() => found
            .into_iter()
            .map(|p| Port {
                kind: describe(&p.port_type),
                path: p.port_name,
            })
            .collect(),
        _ => scan_dev(),
    }
}

/// Runs `ports`.
pub fn run(ctx: &Context) -> Result<()> {
    let ports = list();
    if ctx.out.is_json() {
        let rows: Vec<_> = ports
            .iter()
            .map(|p| json!({ "path": p.path, "kind": p.kind }))
            .collect();
        return ctx.out.json(&json!({ "ports": rows }));
    }
    if ports.is_empty() {
        ctx.out
            .say("no serial ports found (use --sim to run on the emulator, or `serve` for a PTY)");
        return Ok(());
    }
    let mut table = Table::new(&["port", "kind"]).aligned(&[crate::output::table::Align::Left; 2]);
    for p in &ports {
        table.row(&[p.path.as_str(), p.kind.as_str()]);
    }
    ctx.out.say(table);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serial_names() {
        assert!(looks_serial("ttyUSB0"));
        assert!(looks_serial("ttyACM3"));
        assert!(!looks_serial("tty0"));
        assert!(!looks_serial("null"));
    }
}
