//! The board's clock of a recorded session, and when each recorded frame reached the board
//! (see [`super::replay`], "Time").

use std::time::Duration;

use meshworm_protocol::Uplink;

use crate::record::reader::{ReceivedFrame, Session};

/// Board time = `offset_s + rate · recording time` (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockMap {
    /// Board time at recording time 0 (s).
    pub offset_s: f64,
    /// Board seconds per recording second.
    pub rate: f64,
    /// Whether the recording clock is the board's (an emulator session).
    pub identity: bool,
}

impl ClockMap {
    /// The identity (an emulator session).
    pub const IDENTITY: ClockMap = ClockMap {
        offset_s: 0.0,
        rate: 1.0,
        identity: true,
    };

    /// Board time (s) of recording time `at`.
    pub fn board_s(&self, at: Duration) -> f64 {
        self.offset_s + self.rate * at.as_secs_f64()
    }

    /// The map of `session`: the identity for a virtual clock, else fitted to the board
    /// timestamps of its telemetry (see the module docs).
    pub fn of(session: &Session) -> ClockMap {
        if session.virtual_clock {
            return ClockMap::IDENTITY;
        }
        let points: Vec<(f64, f64)> = session
            .received
            .iter()
            .filter_map(|f| match &f.message {
                Some((_, Uplink::Telemetry(t))) => {
                    Some((f.at.as_secs_f64(), f64::from(t.timestamp_ms) / 1000.0))
                }
                _ => None,
            })
            .collect();
        let rate = match (points.first(), points.last()) {
            (Some(a), Some(b)) if points.len() >= 10 && b.0 - a.0 > 1.0 => {
                let n = points.len() as f64;
                let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
                let my = points.iter().map(|p| p.1).sum::<f64>() / n;
                let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
                let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
                let r = sxy / sxx;
                if r.is_finite() && (0.5..2.0).contains(&r) {
                    r
                } else {
                    1.0
                }
            }
            _ => 1.0,
        };
        let offset_s = points
            .iter()
            .map(|(at, ts)| ts - rate * at)
            .fold(f64::NEG_INFINITY, f64::max);
        ClockMap {
            offset_s: if offset_s.is_finite() { offset_s } else { 0.0 },
            rate,
            identity: false,
        }
    }
}

/// Board arrival instant (ns) of every sent frame, in send order (non-decreasing).
pub fn send_instants(session: &Session, clock: &ClockMap) -> Vec<u64> {
    if clock.identity {
        return session
            .sent
            .iter()
            .map(|f| u64::try_from(f.at.as_nanos()).unwrap_or(u64::MAX))
            .collect();
    }
    // first reply arrival per sequence number, after its request went out
    let replies: Vec<&ReceivedFrame> = session
        .received
        .iter()
        .filter(|f| matches!(&f.message, Some((_, m)) if m.is_reply()))
        .collect();
    let reply_for = |seq: u16, after: Duration| {
        replies
            .iter()
            .find(|f| f.at >= after && matches!(f.message, Some((s, _)) if s == seq))
            .map(|f| f.at)
    };
    let mut mapped: Vec<Option<f64>> = Vec::with_capacity(session.sent.len());
    let mut round_trips = Vec::new();
    for f in &session.sent {
        let reply = match (f.seq, f.resend) {
            (Some(seq), false) => reply_for(seq, f.at),
            _ => None,
        };
        if let Some(r) = reply {
            round_trips.push(clock.rate * (r - f.at).as_secs_f64());
            mapped.push(Some(clock.board_s(r)));
        } else {
            mapped.push(None);
        }
    }
    round_trips.sort_by(f64::total_cmp);
    let rtt = round_trips
        .get(round_trips.len() / 2)
        .copied()
        .unwrap_or(0.0);
    let mut last = 0u64;
    session
        .sent
        .iter()
        .zip(mapped)
        .map(|(f, m)| {
            let s = m.unwrap_or_else(|| clock.board_s(f.at) + rtt);
            let ns = ((s.max(0.0)) * 1e9) as u64;
            last = last.max(ns);
            last
        })
        .collect()
}

/// Request kinds that change what the board does (their arrival time shapes the response).
pub const ACTING: [&str; 6] = [
    "Pulse",
    "StartGait",
    "StopGait",
    "ChannelOff",
    "ClosedLoopPulse",
    "EmergencyStop",
];

/// Standard deviation (s) of the board arrival time of every sent frame: 0 in a virtual clock;
/// for a board, a request reached the board after it was sent and before its reply left, so
/// its arrival is taken as uniform over that bracket (`width/√12`); a frame without a reply
/// gets the median of the others.
pub fn arrival_sigma_s(session: &Session, clock: &ClockMap) -> Vec<f64> {
    if clock.identity {
        return vec![0.0; session.sent.len()];
    }
    let brackets: Vec<Option<f64>> = session
        .sent
        .iter()
        .map(|f| {
            let seq = f.seq.filter(|_| !f.resend)?;
            let reply = session.received.iter().find(|r| {
                r.at >= f.at && matches!(&r.message, Some((s, m)) if *s == seq && m.is_reply())
            })?;
            Some(clock.rate * (reply.at - f.at).as_secs_f64() / 12f64.sqrt())
        })
        .collect();
    let mut known: Vec<f64> = brackets.iter().flatten().copied().collect();
    known.sort_by(f64::total_cmp);
    let median = known.get(known.len() / 2).copied().unwrap_or(0.0);
    brackets.into_iter().map(|b| b.unwrap_or(median)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::reader::{SentFrame, SessionTarget};

    fn board_session() -> Session {
        Session {
            id: 0,
            target: SessionTarget::Board {
                port: "/dev/x".into(),
                baud: Some(115_200),
            },
            virtual_clock: false,
            meta: serde_json::Value::Null,
            sent: Vec::new(),
            received: Vec::new(),
            track: Vec::new(),
        }
    }

    #[test]
    fn a_board_clock_is_mapped_from_the_telemetry_with_least_latency() {
        let mut s = board_session();
        // board time = recording time + 7.0 s, 1–3 ms of latency
        for k in 0..200u32 {
            let ts = 7000 + 10 * k;
            let latency = 1.0 + f64::from(k % 3);
            let at = Duration::from_secs_f64((f64::from(ts) - 7000.0 + latency) / 1000.0);
            let t = meshworm_protocol::Telemetry {
                timestamp_ms: ts,
                channels_first: 0,
                channels_on: 0,
                sensors_first: 0,
                counts: meshworm_protocol::AdcCounts::from_slice(&[600]).unwrap_or_default(),
                gait: None,
                dropped: 0,
            };
            s.received.push(ReceivedFrame {
                at,
                len: 20,
                message: Some((k as u16, Uplink::Telemetry(t))),
            });
        }
        let map = ClockMap::of(&s);
        assert!((map.rate - 1.0).abs() < 1e-3, "{map:?}");
        assert!((map.offset_s - 6.999).abs() < 2e-4, "{map:?}");
        // a request with a reply is placed at the reply's board time
        s.sent.push(SentFrame {
            at: Duration::from_millis(100),
            bytes: vec![1, 0],
            seq: Some(9),
            kind: "Pulse".into(),
            purpose: String::new(),
            resend: false,
        });
        s.received.push(ReceivedFrame {
            at: Duration::from_millis(104),
            len: 5,
            message: Some((9, Uplink::Ack)),
        });
        let t = send_instants(&s, &map);
        assert!((t[0] as f64 / 1e9 - (6.999 + 0.104)).abs() < 1e-3, "{t:?}");
    }
}
