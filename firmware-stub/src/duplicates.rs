//! The duplicate filter: how a retried request is answered without being executed twice.
//!
//! A host that gets no reply in time resends the **same frame** (same `seq`, same bytes). The
//! board remembers the last [`DUPLICATE_FILTER_LEN`] distinct requests it carried out in this
//! session, each by `(seq, CRC-16 of the frame's raw bytes)`, with how it answered:
//!
//! | first answer | a retry is answered with |
//! |---|---|
//! | `Ack` | `Ack` again (nothing is executed) |
//! | `Nack(code)` / `Refused{…}` | the very same refusal, values included |
//! | a data reply (`Sensors`, `Counters`, `Limits`, `Provisioning`, `BootInfo`, `HelloReply`) | a **fresh** reply built from the state now (nothing is executed: a retried `SetLimits` or `Hello` does not run again, it reports the limits or board info in force) |
//!
//! Fresh rather than cached: reads are idempotent, so answering with the state now is as
//! correct as the first answer, and caching up to 39-byte replies per entry would cost the
//! ATmega88PA a third of its SRAM. A retried `ReadSensors` therefore returns a new reading
//! with its own `timestamp_ms`, and a retried `GetCounters` already counts itself in
//! `duplicates`.
//!
//! Entries are replaced oldest first. A new request under a `seq` already in the filter (a
//! different CRC) replaces that entry. `Hello` empties the filter (a new session) and is then
//! recorded itself; nothing is recorded outside a session.
//!
//! **The bound.** A request is executed once as long as every frame carrying it arrives
//! before [`DUPLICATE_FILTER_LEN`] other requests have been recorded after it. A host with at
//! most `F` requests in flight that only sends a new one once its oldest is settled, resending
//! each at most `R` times over an order-preserving link (a UART, a USB-serial adapter, a PTY),
//! can make at most `2F − 2` other requests arrive for the first time between the first and the
//! last frame of one request, so `F · (R + 1) ≤ DUPLICATE_FILTER_LEN` (with `R ≥ 1`) is a
//! sufficient condition ([`meshworm_protocol::DUPLICATE_WINDOW`]). The Meshworm driver keeps
//! `F = 1` and refuses `R > DUPLICATE_FILTER_LEN − 1`.
//!
//! Each entry takes 14 bytes (8 entries: 114 bytes of the board's SRAM with the index).

use meshworm_protocol::{DUPLICATE_WINDOW, ErrorCode, LimitKind, Refusal, Seq, Uplink};

/// Entries of the duplicate filter ([`meshworm_protocol::DUPLICATE_WINDOW`]).
pub const DUPLICATE_FILTER_LEN: usize = DUPLICATE_WINDOW;

/// How a request was first answered, as the filter replays it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Outcome {
    /// `Ack`.
    Ack,
    /// A data reply: regenerated from the current state on a retry.
    Fresh,
    /// `Nack(code)`.
    Nack(ErrorCode),
    /// `Refused(refusal)`.
    Refused(Refusal),
}

impl Outcome {
    /// The outcome of a first answer.
    pub(crate) const fn of(reply: &Uplink) -> Outcome {
        match reply {
            Uplink::Ack => Outcome::Ack,
            Uplink::Nack(code) => Outcome::Nack(*code),
            Uplink::Refused(refusal) => Outcome::Refused(*refusal),
            _ => Outcome::Fresh,
        }
    }

    /// The reply to repeat, `None` for [`Outcome::Fresh`] (the caller builds it from the state).
    pub(crate) const fn reply(self) -> Option<Uplink> {
        match self {
            Outcome::Ack => Some(Uplink::Ack),
            Outcome::Nack(code) => Some(Uplink::Nack(code)),
            Outcome::Refused(refusal) => Some(Uplink::Refused(refusal)),
            Outcome::Fresh => None,
        }
    }

    /// Whether the request was refused (counted in `nacks`, not `executed`).
    pub(crate) const fn is_refusal(self) -> bool {
        matches!(self, Outcome::Nack(_) | Outcome::Refused(_))
    }
}

/// The kind of an entry (the values of a `Refused` are kept beside it, 2-byte aligned).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Ack,
    Fresh,
    Nack(ErrorCode),
    Refused(ErrorCode, LimitKind),
}

/// One remembered request: 14 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Entry {
    seq: Seq,
    crc: u16,
    kind: Kind,
    /// `Refusal::limit_value` as two halves, low first.
    value: [u16; 2],
    /// `Refusal::allowed` as two halves, low first.
    allowed: [u16; 2],
}

const fn split(word: u32) -> [u16; 2] {
    [(word & 0xFFFF) as u16, (word >> 16) as u16]
}

const fn join(halves: [u16; 2]) -> u32 {
    halves[0] as u32 | (halves[1] as u32) << 16
}

impl Entry {
    const fn new(seq: Seq, crc: u16, outcome: Outcome) -> Entry {
        let (kind, value, allowed) = match outcome {
            Outcome::Ack => (Kind::Ack, 0, 0),
            Outcome::Fresh => (Kind::Fresh, 0, 0),
            Outcome::Nack(code) => (Kind::Nack(code), 0, 0),
            Outcome::Refused(r) => (
                Kind::Refused(r.code, r.limit),
                r.limit_value.cast_unsigned(),
                r.allowed,
            ),
        };
        Entry {
            seq,
            crc,
            kind,
            value: split(value),
            allowed: split(allowed),
        }
    }

    const fn outcome(&self) -> Outcome {
        match self.kind {
            Kind::Ack => Outcome::Ack,
            Kind::Fresh => Outcome::Fresh,
            Kind::Nack(code) => Outcome::Nack(code),
            Kind::Refused(code, limit) => Outcome::Refused(Refusal {
                code,
                limit,
                limit_value: join(self.value).cast_signed(),
                allowed: join(self.allowed),
            }),
        }
    }
}

/// The last [`DUPLICATE_FILTER_LEN`] distinct requests of the session (see the
/// [module docs](self)).
#[derive(Debug, Clone, Copy)]
pub(crate) struct DuplicateFilter {
    entries: [Option<Entry>; DUPLICATE_FILTER_LEN],
    /// The slot the next new `seq` goes to (the oldest).
    next: u8,
}

impl DuplicateFilter {
    /// An empty filter.
    pub(crate) const fn new() -> Self {
        DuplicateFilter {
            entries: [None; DUPLICATE_FILTER_LEN],
            next: 0,
        }
    }

    /// How the request `(seq, crc)` was answered, if it is remembered.
    pub(crate) fn find(&self, seq: Seq, crc: u16) -> Option<Outcome> {
        self.entries
            .iter()
            .flatten()
            .find(|e| e.seq == seq && e.crc == crc)
            .map(Entry::outcome)
    }

    /// Remembers that `(seq, crc)` was answered with `outcome`.
    pub(crate) fn record(&mut self, seq: Seq, crc: u16, outcome: Outcome) {
        let entry = Entry::new(seq, crc, outcome);
        // a new request under a known seq replaces the old entry
        if let Some(slot) = self
            .entries
            .iter_mut()
            .find(|e| e.is_some_and(|e| e.seq == seq))
        {
            *slot = Some(entry);
            return;
        }
        let index = usize::from(self.next) % DUPLICATE_FILTER_LEN;
        if let Some(slot) = self.entries.get_mut(index) {
            *slot = Some(entry);
        }
        self.next = u8::try_from((index + 1) % DUPLICATE_FILTER_LEN).unwrap_or(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refusal(limit_value: i32, allowed: u32) -> Outcome {
        Outcome::Refused(Refusal {
            code: ErrorCode::Overheat,
            limit: LimitKind::WireTemperature,
            limit_value,
            allowed,
        })
    }

    #[test]
    fn an_entry_is_fourteen_bytes() {
        assert_eq!(core::mem::size_of::<Option<Entry>>(), 14);
        assert_eq!(
            core::mem::size_of::<DuplicateFilter>(),
            14 * DUPLICATE_FILTER_LEN + 2
        );
    }

    #[test]
    fn outcomes_round_trip_with_extreme_values() {
        let mut filter = DuplicateFilter::new();
        let outcomes = [
            Outcome::Ack,
            Outcome::Fresh,
            Outcome::Nack(ErrorCode::Busy),
            refusal(i32::MIN, u32::MAX),
            refusal(-1, 0),
            refusal(i32::MAX, 0x0001_0000),
        ];
        for (seq, outcome) in (0u16..).zip(outcomes) {
            filter.record(seq, 0xBEEF ^ seq, outcome);
        }
        for (seq, outcome) in (0u16..).zip(outcomes) {
            assert_eq!(filter.find(seq, 0xBEEF ^ seq), Some(outcome));
            assert_eq!(
                filter.find(seq, 0xBEEF ^ seq ^ 1),
                None,
                "the CRC is part of the key"
            );
        }
    }

    #[test]
    fn the_oldest_entry_goes_first() {
        let mut filter = DuplicateFilter::new();
        let n = u16::try_from(DUPLICATE_FILTER_LEN).unwrap();
        for seq in 0..n {
            filter.record(seq, seq, Outcome::Ack);
        }
        assert!((0..n).all(|seq| filter.find(seq, seq).is_some()));
        filter.record(n, n, Outcome::Ack);
        assert_eq!(filter.find(0, 0), None, "the oldest was replaced");
        assert!((1..=n).all(|seq| filter.find(seq, seq).is_some()));
    }

    #[test]
    fn a_new_request_under_a_known_seq_replaces_it_in_place() {
        let mut filter = DuplicateFilter::new();
        filter.record(1, 10, Outcome::Ack);
        filter.record(2, 20, Outcome::Ack);
        filter.record(1, 11, Outcome::Nack(ErrorCode::Busy));
        assert_eq!(filter.find(1, 10), None);
        assert_eq!(filter.find(1, 11), Some(Outcome::Nack(ErrorCode::Busy)));
        // the replacement took no new slot: the window still holds LEN − 1 more
        let n = u16::try_from(DUPLICATE_FILTER_LEN).unwrap();
        for seq in 3..n + 2 {
            filter.record(seq, seq, Outcome::Ack);
        }
        assert_eq!(filter.find(1, 11), None, "1 was the oldest slot");
        assert!(filter.find(2, 20).is_some());
    }
}
