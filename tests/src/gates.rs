//! Interlock checks from the emulator's gate history (ground truth, emulator only).
//!
//! [`meshworm_sim::Sim::record_gate_history`] keeps every MOSFET gate edge. From it this
//! module rebuilds the pulses ([`spans`]) and checks, independently of the firmware's own
//! bookkeeping, that no interlock was ever broken ([`check`]): longest on-time, cool-down
//! between pulses on a channel, most channels on at once, highest duty, and the I²t heat
//! account recomputed with the firmware's leak time constant.

use std::time::Duration;

use meshworm_sim::board::GateEdge;

use crate::tolerance::{HEAT_ACCOUNT_TOLERANCE, TICK};

/// One on-period of one channel, rebuilt from the gate edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// The channel.
    pub channel: usize,
    /// Switch-on instant (virtual time since power-on).
    pub on: Duration,
    /// Switch-off instant; `None` if still on at the end of the history.
    pub off: Option<Duration>,
    /// Highest duty during the span, in [0, 1].
    pub duty: f64,
}

impl Span {
    /// On-time up to `end` if the span is still open.
    pub fn length(&self, end: Duration) -> Duration {
        self.off.unwrap_or(end).saturating_sub(self.on)
    }
}

/// Rebuilds the on-periods from the edges (in time order).
///
/// ```
/// use std::time::Duration;
/// use meshworm_sim::board::GateEdge;
/// use meshworm_tests::gates::spans;
/// let ms = Duration::from_millis;
/// let edges = [
///     GateEdge { time: ms(10), channel: 0, duty: 1.0 },
///     GateEdge { time: ms(210), channel: 0, duty: 0.0 },
/// ];
/// let got = spans(&edges);
/// assert_eq!(got.len(), 1);
/// assert_eq!(got[0].length(ms(999)), ms(200));
/// ```
pub fn spans(edges: &[GateEdge]) -> Vec<Span> {
    let mut open: Vec<Option<usize>> = Vec::new();
    let mut out: Vec<Span> = Vec::new();
    for edge in edges {
        if open.len() <= edge.channel {
            open.resize(edge.channel + 1, None);
        }
        let slot = &mut open[edge.channel];
        match (*slot, edge.duty > 0.0) {
            (None, true) => {
                *slot = Some(out.len());
                out.push(Span {
                    channel: edge.channel,
                    on: edge.time,
                    off: None,
                    duty: edge.duty,
                });
            }
            (Some(index), true) => {
                if let Some(span) = out.get_mut(index) {
                    span.duty = span.duty.max(edge.duty);
                }
            }
            (Some(index), false) => {
                if let Some(span) = out.get_mut(index) {
                    span.off = Some(edge.time);
                }
                *slot = None;
            }
            (None, false) => {}
        }
    }
    out
}

/// The interlock bounds to check a history against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Longest allowed on-time.
    pub max_on: Duration,
    /// Shortest allowed off-time between two pulses on one channel.
    pub min_cooldown: Duration,
    /// Most channels allowed on at once.
    pub max_channels_on: usize,
    /// Highest allowed duty, in [0, 1].
    pub max_duty: f64,
    /// Heat budget in full-duty-equivalent milliseconds (the firmware's I²t account).
    pub heat_budget_ms: f64,
    /// Leak time constant of the heat account, milliseconds.
    pub heat_tau_ms: f64,
}

impl Bounds {
    /// Bounds from protocol limits and the heat account's time constant.
    pub fn from_limits(limits: &meshworm_protocol::Limits, heat_tau_ms: u16) -> Bounds {
        Bounds {
            max_on: Duration::from_millis(u64::from(limits.max_on_ms)),
            min_cooldown: Duration::from_millis(u64::from(limits.min_cooldown_ms)),
            max_channels_on: usize::from(limits.max_channels_on),
            max_duty: f64::from(limits.max_duty.permille()) / 1000.0,
            heat_budget_ms: f64::from(limits.heat_budget_ms),
            heat_tau_ms: f64::from(heat_tau_ms.max(1)),
        }
    }
}

/// What [`check`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// Pulses seen.
    pub pulses: usize,
    /// Longest on-time seen.
    pub longest_on: Duration,
    /// Shortest off-time between two pulses on one channel (`None` if no channel pulsed twice).
    pub shortest_cooldown: Option<Duration>,
    /// Most channels on at once.
    pub most_channels_on: usize,
    /// Highest duty seen.
    pub highest_duty: f64,
    /// Highest I²t account recomputed from the history, full-duty-equivalent ms.
    pub peak_heat_ms: f64,
    /// Every violation, described (empty = every interlock held).
    pub violations: Vec<String>,
}

/// Checks a gate history against `bounds`, up to virtual time `end`. On-times and cool-downs
/// are allowed one firmware tick of slack, the heat account [`HEAT_ACCOUNT_TOLERANCE`].
pub fn check(edges: &[GateEdge], end: Duration, bounds: &Bounds) -> Report {
    let spans = spans(edges);
    let mut report = Report {
        pulses: spans.len(),
        ..Report::default()
    };
    let mut last_off: Vec<Option<Duration>> = Vec::new();
    for span in &spans {
        let length = span.length(end);
        report.longest_on = report.longest_on.max(length);
        report.highest_duty = report.highest_duty.max(span.duty);
        if length > bounds.max_on + TICK {
            report.violations.push(format!(
                "channel {} on for {length:?} from {:?} (max {:?})",
                span.channel, span.on, bounds.max_on
            ));
        }
        if span.duty > bounds.max_duty + 1e-9 {
            report.violations.push(format!(
                "channel {} at duty {} from {:?} (max {})",
                span.channel, span.duty, span.on, bounds.max_duty
            ));
        }
        if last_off.len() <= span.channel {
            last_off.resize(span.channel + 1, None);
        }
        if let Some(off) = last_off[span.channel] {
            let gap = span.on.saturating_sub(off);
            report.shortest_cooldown = Some(report.shortest_cooldown.map_or(gap, |g| g.min(gap)));
            if gap + TICK < bounds.min_cooldown {
                report.violations.push(format!(
                    "channel {} restarted {gap:?} after its last pulse at {:?} (cool-down {:?})",
                    span.channel, span.on, bounds.min_cooldown
                ));
            }
        }
        last_off[span.channel] = span.off;
    }
    // most channels on at once: sweep the edges
    let mut on: Vec<bool> = Vec::new();
    let mut count = 0usize;
    let mut index = 0;
    while index < edges.len() {
        // apply every edge of one instant before counting (a swap at one tick is not an overlap)
        let time = edges[index].time;
        while index < edges.len() && edges[index].time == time {
            let edge = &edges[index];
            if on.len() <= edge.channel {
                on.resize(edge.channel + 1, false);
            }
            let now_on = edge.duty > 0.0;
            if now_on != on[edge.channel] {
                if now_on {
                    count += 1;
                } else {
                    count -= 1;
                }
                on[edge.channel] = now_on;
            }
            index += 1;
        }
        report.most_channels_on = report.most_channels_on.max(count);
        if count > bounds.max_channels_on {
            report.violations.push(format!(
                "{count} channels on at {time:?} (max {})",
                bounds.max_channels_on
            ));
        }
    }
    report.peak_heat_ms = peak_heat(&spans, end, bounds.heat_tau_ms);
    if report.peak_heat_ms > bounds.heat_budget_ms * (1.0 + HEAT_ACCOUNT_TOLERANCE) {
        report.violations.push(format!(
            "I²t account reached {:.1} ms (budget {} ms)",
            report.peak_heat_ms, bounds.heat_budget_ms
        ));
    }
    report
}

/// Highest value of the board's heat account (the protocol's `heat` law the firmware keeps,
/// linear in duty like its default `HeatLaw::Linear`: PWM on a current-regulated supply), in
/// full-duty-equivalent ms, over all channels, from the gate edges seen.
pub fn peak_heat(spans: &[Span], end: Duration, tau_ms: f64) -> f64 {
    use meshworm_protocol::heat::{HEAT_ONE_MS, heat_after};
    // the board's own law (the protocol's `heat`), on whole device milliseconds
    let ms = |d: Duration| u32::try_from(d.as_millis()).unwrap_or(u32::MAX);
    let tau = tau_ms.round().clamp(1.0, f64::from(u16::MAX)) as u16;
    let mut heat: Vec<(u32, Duration)> = Vec::new(); // (account at instant, instant)
    let mut peak = 0u32;
    for span in spans {
        if heat.len() <= span.channel {
            heat.resize(span.channel + 1, (0, Duration::ZERO));
        }
        let (h, at) = heat[span.channel];
        let h_on = heat_after(h, 0, ms(span.on.saturating_sub(at)), tau);
        let rate = (span.duty.clamp(0.0, 1.0) * 1000.0).round() as u16;
        let h_off = heat_after(h_on, rate, ms(span.length(end)), tau);
        peak = peak.max(h_off);
        heat[span.channel] = (h_off, span.off.unwrap_or(end));
    }
    f64::from(peak) / f64::from(HEAT_ONE_MS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn edge(t: u64, channel: usize, duty: f64) -> GateEdge {
        GateEdge {
            time: ms(t),
            channel,
            duty,
        }
    }

    fn bounds() -> Bounds {
        Bounds {
            max_on: ms(2000),
            min_cooldown: ms(100),
            max_channels_on: 2,
            max_duty: 1.0,
            heat_budget_ms: 350.0,
            heat_tau_ms: 1000.0,
        }
    }

    #[test]
    fn a_clean_history_passes() {
        let edges = [
            edge(0, 0, 1.0),
            edge(200, 0, 0.0),
            edge(300, 0, 1.0),
            edge(400, 0, 0.0),
        ];
        let report = check(&edges, ms(1000), &bounds());
        assert!(report.violations.is_empty(), "{:?}", report.violations);
        assert_eq!(report.pulses, 2);
        assert_eq!(report.shortest_cooldown, Some(ms(100)));
    }

    #[test]
    fn every_violation_is_found() {
        let edges = [
            edge(0, 0, 1.0),
            edge(0, 1, 1.0),
            edge(0, 2, 1.0),
            edge(2500, 0, 0.0),
            edge(2510, 0, 1.0),
            edge(2600, 0, 0.0),
        ];
        let report = check(&edges, ms(3000), &bounds());
        let text = report.violations.join("\n");
        assert!(text.contains("on for"), "{text}");
        assert!(text.contains("restarted"), "{text}");
        assert!(text.contains("3 channels on"), "{text}");
        assert!(text.contains("I²t"), "{text}");
    }

    #[test]
    fn heat_account_matches_closed_form() {
        // 200 ms at full duty from zero: τ(1 − (1 − 1/τ)^200) ≈ 181.35 ms
        let spans = spans(&[edge(0, 0, 1.0), edge(200, 0, 0.0)]);
        let h = peak_heat(&spans, ms(1000), 1000.0);
        assert!((h - 181.35).abs() < 0.05, "{h}");
    }
}
