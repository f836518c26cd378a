//! The emulated UART: one direction of a serial line, with optional baud pacing.
//!
//! A byte written at virtual time `t` on a paced line starts when the line is free
//! (`max(t, end of the previous byte)`) and *arrives* one byte time later, a byte time being
//! 10 bit times (start bit, 8 data bits, stop bit) at the line's baud rate, rounded up to the
//! nanosecond. On an unpaced line every byte arrives at the instant it is written.
//!
//! The board owns two lines: host → board (a complete frame is handed to the firmware at the
//! arrival of its delimiter, as the UART RX interrupt would; see [`crate::board`]) and board →
//! host (the host sees a byte once its arrival time has passed).
//!
//! ```
//! use meshworm_sim::uart::UartLine;
//! let mut line = UartLine::new(Some(9600)); // 10 bits per byte: 1.0417 ms per byte
//! line.write(0, b"ab");
//! assert_eq!(line.byte_time_ns(), Some(1_041_667));
//! assert_eq!(line.front_arrival_ns(), Some(1_041_667));
//! let mut out = [0u8; 4];
//! assert_eq!(line.read_arrived(1_041_667, &mut out), 1);
//! assert_eq!(out[0], b'a');
//! assert_eq!(line.read_arrived(2_083_334, &mut out), 1);
//! assert!(line.is_empty());
//! ```

use std::collections::VecDeque;

/// Bits on the wire per byte: start bit, 8 data bits, one stop bit (8N1).
pub const BITS_PER_BYTE: u64 = 10;

/// One direction of a serial line: bytes in flight with their arrival times (virtual ns).
#[derive(Debug, Clone)]
pub struct UartLine {
    byte_time_ns: Option<u64>,
    /// Virtual time at which the line finishes sending the last queued byte.
    free_at_ns: u64,
    in_flight: VecDeque<(u64, u8)>,
}

impl UartLine {
    /// A line paced at `baud` (bits per second, 10 bits per byte), or unpaced for `None` (or a
    /// zero baud, treated as unpaced).
    ///
    /// ```
    /// use meshworm_sim::uart::UartLine;
    /// assert_eq!(UartLine::new(None).byte_time_ns(), None);
    /// assert_eq!(UartLine::new(Some(115_200)).byte_time_ns(), Some(86_806));
    /// ```
    pub fn new(baud: Option<u32>) -> Self {
        let byte_time_ns = baud
            .filter(|&b| b > 0)
            .map(|b| (BITS_PER_BYTE * 1_000_000_000).div_ceil(u64::from(b)));
        Self {
            byte_time_ns,
            free_at_ns: 0,
            in_flight: VecDeque::with_capacity(1024),
        }
    }

    /// Nanoseconds one byte occupies the line (`None` = unpaced).
    pub fn byte_time_ns(&self) -> Option<u64> {
        self.byte_time_ns
    }

    /// Queues `bytes` written at virtual time `now_ns`; returns the arrival time of the last one
    /// (`now_ns` if `bytes` is empty or the line is unpaced).
    pub fn write(&mut self, now_ns: u64, bytes: &[u8]) -> u64 {
        let mut last = now_ns;
        for &byte in bytes {
            last = match self.byte_time_ns {
                Some(byte_ns) => {
                    let start = self.free_at_ns.max(now_ns);
                    self.free_at_ns = start.saturating_add(byte_ns);
                    self.free_at_ns
                }
                None => now_ns,
            };
            self.in_flight.push_back((last, byte));
        }
        last
    }

    /// How many more bytes the sender can hand to this line at `now_ns` so that each of them
    /// starts before `horizon_ns` (an unpaced line takes any number: `usize::MAX`).
    pub fn room_before(&self, now_ns: u64, horizon_ns: u64) -> usize {
        match self.byte_time_ns {
            None => usize::MAX,
            Some(byte_ns) => {
                let start = self.free_at_ns.max(now_ns);
                if start >= horizon_ns {
                    0
                } else {
                    usize::try_from((horizon_ns - start).div_ceil(byte_ns)).unwrap_or(usize::MAX)
                }
            }
        }
    }

    /// Arrival time of the oldest byte still in flight.
    pub fn front_arrival_ns(&self) -> Option<u64> {
        self.in_flight.front().map(|&(t, _)| t)
    }

    /// Arrival time of the oldest frame delimiter (`0x00`) still in flight: the instant a
    /// complete frame is in the receiver's hands.
    ///
    /// ```
    /// use meshworm_sim::uart::UartLine;
    /// let mut line = UartLine::new(Some(10_000)); // 1 ms per byte
    /// line.write(0, &[7, 8, 0, 9]);
    /// assert_eq!(line.delimiter_arrival_ns(), Some(3_000_000));
    /// ```
    pub fn delimiter_arrival_ns(&self) -> Option<u64> {
        self.in_flight
            .iter()
            .find(|&&(_, byte)| byte == 0)
            .map(|&(t, _)| t)
    }

    /// Arrival time of the oldest byte still in flight that arrives strictly after `now_ns`
    /// (the next instant at which a reader would see new data).
    pub fn next_arrival_after(&self, now_ns: u64) -> Option<u64> {
        // in_flight is sorted by arrival time
        let idx = self.in_flight.partition_point(|&(t, _)| t <= now_ns);
        self.in_flight.get(idx).map(|&(t, _)| t)
    }

    /// Number of bytes that have arrived by `now_ns` and not yet been read.
    pub fn arrived(&self, now_ns: u64) -> usize {
        self.in_flight.partition_point(|&(t, _)| t <= now_ns)
    }

    /// Moves bytes that have arrived by `now_ns` into `out`; returns how many.
    pub fn read_arrived(&mut self, now_ns: u64, out: &mut [u8]) -> usize {
        let mut n = 0;
        for slot in out.iter_mut() {
            match self.in_flight.front() {
                Some(&(t, byte)) if t <= now_ns => {
                    *slot = byte;
                    self.in_flight.pop_front();
                    n += 1;
                }
                _ => break,
            }
        }
        n
    }

    /// Appends bytes that have arrived by `now_ns` to `out` (which is not cleared); returns how many.
    pub fn drain_arrived_into(&mut self, now_ns: u64, out: &mut Vec<u8>) -> usize {
        let mut n = 0;
        while let Some(&(t, byte)) = self.in_flight.front() {
            if t > now_ns {
                break;
            }
            out.push(byte);
            self.in_flight.pop_front();
            n += 1;
        }
        n
    }

    /// Bytes in flight (arrived or not).
    pub fn len(&self) -> usize {
        self.in_flight.len()
    }

    /// Whether no byte is in flight.
    pub fn is_empty(&self) -> bool {
        self.in_flight.is_empty()
    }

    /// Drops every byte in flight (a cut line); the line is free at once.
    pub fn clear(&mut self, now_ns: u64) {
        self.in_flight.clear();
        self.free_at_ns = self.free_at_ns.min(now_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unpaced_bytes_arrive_instantly() {
        let mut line = UartLine::new(None);
        assert_eq!(line.write(5, b"xyz"), 5);
        assert_eq!(line.arrived(5), 3);
        assert_eq!(line.arrived(4), 0);
        assert_eq!(line.room_before(5, 6), usize::MAX);
    }

    #[test]
    fn paced_bytes_queue_back_to_back() {
        let mut line = UartLine::new(Some(10_000)); // 1 ms per byte
        assert_eq!(line.byte_time_ns(), Some(1_000_000));
        line.write(0, b"ab");
        // a third byte written later, while the line is still busy, waits for it
        assert_eq!(line.write(500_000, b"c"), 3_000_000);
        // after an idle gap the next byte starts at once
        assert_eq!(line.write(10_000_000, b"d"), 11_000_000);
        assert_eq!(line.next_arrival_after(1_000_000), Some(2_000_000));
        let mut out = Vec::new();
        assert_eq!(line.drain_arrived_into(3_000_000, &mut out), 3);
        assert_eq!(out, b"abc");
        assert_eq!(line.room_before(10_000_000, 12_000_000), 1);
        assert_eq!(line.room_before(11_000_000, 12_000_000), 1);
        assert_eq!(line.room_before(11_000_000, 11_500_000), 1);
        assert_eq!(line.room_before(11_000_000, 11_000_000), 0);
    }
}
