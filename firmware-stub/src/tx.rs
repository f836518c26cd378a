//! The transmit side: a ring of reply/event frames and a one-frame telemetry slot.
//!
//! Replies and events go into the ring; telemetry goes into its own slot, which is only
//! started on the wire when the ring is empty (between frames). A reply is therefore never
//! queued behind telemetry: at worst it waits for the rest of one telemetry frame already on
//! the wire. A telemetry frame due while the slot is still occupied is dropped and counted.

use meshworm_protocol::Telemetry;
use meshworm_protocol::frame::frame_max;

/// Bytes of the reply/event ring.
pub const TX_RING: usize = 128;

/// Largest telemetry frame on the wire (one byte more than a bare `Telemetry` frame for the
/// `Uplink` variant tag).
pub const TELEMETRY_FRAME_MAX: usize = frame_max::<Telemetry>() + 1;

#[derive(Debug, Clone)]
pub(crate) struct TxQueue {
    ring: [u8; TX_RING],
    head: u16,
    len: u16,
    tele: [u8; TELEMETRY_FRAME_MAX],
    tele_len: u8,
    tele_pos: u8,
}

impl TxQueue {
    pub(crate) const fn new() -> Self {
        TxQueue {
            ring: [0; TX_RING],
            head: 0,
            len: 0,
            tele: [0; TELEMETRY_FRAME_MAX],
            tele_len: 0,
            tele_pos: 0,
        }
    }

    /// Free bytes in the ring.
    pub(crate) fn ring_free(&self) -> usize {
        TX_RING.saturating_sub(usize::from(self.len))
    }

    /// Bytes waiting (ring and telemetry).
    pub(crate) fn pending(&self) -> usize {
        usize::from(self.len) + usize::from(self.tele_len.saturating_sub(self.tele_pos))
    }

    /// Queues a whole frame; `false` (nothing queued) if it does not fit.
    pub(crate) fn push(&mut self, frame: &[u8]) -> bool {
        if frame.len() > self.ring_free() {
            return false;
        }
        for &byte in frame {
            let tail = (usize::from(self.head) + usize::from(self.len)) % TX_RING;
            if let Some(slot) = self.ring.get_mut(tail) {
                *slot = byte;
            }
            self.len = self.len.saturating_add(1);
        }
        true
    }

    /// Whether the telemetry slot still holds a frame not fully sent.
    pub(crate) fn telemetry_busy(&self) -> bool {
        self.tele_len != 0
    }

    /// Places a telemetry frame in the slot; `false` if the slot is busy or the frame too big.
    pub(crate) fn push_telemetry(&mut self, frame: &[u8]) -> bool {
        if self.telemetry_busy() || frame.len() > TELEMETRY_FRAME_MAX {
            return false;
        }
        let Some(dst) = self.tele.get_mut(..frame.len()) else {
            return false;
        };
        dst.copy_from_slice(frame);
        self.tele_len = u8::try_from(frame.len()).unwrap_or(0);
        self.tele_pos = 0;
        true
    }

    /// Moves queued bytes into `out`; returns how many.
    pub(crate) fn pop(&mut self, out: &mut [u8]) -> usize {
        let mut written = 0;
        for slot in out.iter_mut() {
            let mid_telemetry = self.tele_pos > 0 && self.tele_pos < self.tele_len;
            let byte = if mid_telemetry || (self.len == 0 && self.tele_len > 0) {
                let byte = self
                    .tele
                    .get(usize::from(self.tele_pos))
                    .copied()
                    .unwrap_or(0);
                self.tele_pos = self.tele_pos.saturating_add(1);
                if self.tele_pos >= self.tele_len {
                    self.tele_len = 0;
                    self.tele_pos = 0;
                }
                byte
            } else if self.len > 0 {
                let byte = self.ring.get(usize::from(self.head)).copied().unwrap_or(0);
                self.head = u16::try_from((usize::from(self.head) + 1) % TX_RING).unwrap_or(0);
                self.len -= 1;
                byte
            } else {
                break;
            };
            *slot = byte;
            written += 1;
        }
        written
    }
}
