//! `info`: handshake, board info, limits and caps (and, on the emulator, the scene).

use anyhow::{Context as _, Result};
use meshworm_protocol::Limits;
use serde_json::json;

use super::Context;
use crate::output::Table;
use crate::output::table::Align;
use crate::target::Target;

fn limits_json(l: &Limits) -> serde_json::Value {
    json!({
        "max_on_ms": l.max_on_ms,
        "heat_budget_ms": l.heat_budget_ms,
        "min_cooldown_ms": l.min_cooldown_ms,
        "max_channels_on": l.max_channels_on,
        "watchdog_ms": l.watchdog_ms,
        "max_duty": l.max_duty.fraction(),
    })
}

/// Runs `info`.
pub fn run(ctx: &Context) -> Result<()> {
    let target = Target::open(&ctx.global, "paper")?;
    let info = target.info();
    let limits = target
        .board
        .get_limits()
        .context("cannot read the limits")?;
    let counters = target
        .board
        .counters()
        .context("cannot read the counters")?;
    let fw = info.firmware_version;
    let scene = target.scene();
    if ctx.out.is_json() {
        return ctx.out.json(&json!({
            "target": target.description,
            "firmware_version": format!("{}.{}.{}", fw.major, fw.minor, fw.patch),
            "protocol_version": info.protocol_version,
            "schema_hash": format!("{:#018x}", info.schema_hash),
            "channels": info.channels,
            "adc_channels": info.adc_channels,
            "adc_bits": info.adc_bits,
            "limits": limits_json(&limits),
            "caps": limits_json(&info.caps),
            "frames_ok": counters.frames_ok,
            "scene": scene.map(|s| json!({
                "name": s.name, "description": s.description, "segments": s.segments(),
                "models": s.active_models(),
            })),
        }));
    }
    let mut t = Table::new(&["", "value"]).aligned(&[Align::Left, Align::Left]);
    t.row(&["target".to_string(), target.description.clone()]);
    t.row(&[
        "firmware".to_string(),
        format!("{}.{}.{}", fw.major, fw.minor, fw.patch),
    ]);
    t.row(&[
        "protocol".to_string(),
        format!(
            "version {}, schema {:#018x}",
            info.protocol_version, info.schema_hash
        ),
    ]);
    t.row(&[
        "channels".to_string(),
        format!(
            "{} MOSFET, {} hall ({}-bit ADC)",
            info.channels, info.adc_channels, info.adc_bits
        ),
    ]);
    if let Some(s) = scene {
        t.row(&[
            "scene".to_string(),
            format!("{}: {}", s.name, s.description),
        ]);
        t.row(&["models".to_string(), s.active_models().join(", ")]);
    }
    ctx.out.say(t);
    let mut l = Table::new(&["limit", "in force", "hard cap"]);
    let rows: [(&str, String, String); 6] = [
        (
            "max on-time (ms)",
            limits.max_on_ms.to_string(),
            info.caps.max_on_ms.to_string(),
        ),
        (
            "heat budget (full-duty ms)",
            limits.heat_budget_ms.to_string(),
            info.caps.heat_budget_ms.to_string(),
        ),
        (
            "cool-down (ms)",
            limits.min_cooldown_ms.to_string(),
            info.caps.min_cooldown_ms.to_string(),
        ),
        (
            "channels on at once",
            limits.max_channels_on.to_string(),
            info.caps.max_channels_on.to_string(),
        ),
        (
            "watchdog (ms)",
            limits.watchdog_ms.to_string(),
            info.caps.watchdog_ms.to_string(),
        ),
        (
            "max duty",
            limits.max_duty.to_string(),
            info.caps.max_duty.to_string(),
        ),
    ];
    for (name, now, cap) in rows {
        l.row(&[name.to_string(), now, cap]);
    }
    ctx.out.say(l);
    Ok(())
}
