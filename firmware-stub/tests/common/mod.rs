//! Test bench: stateful fake gates and ADC over shared "hardware", a manual clock, and a host
//! side that encodes requests and decodes uplink frames.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::cell::RefCell;
use std::rc::Rc;

use meshworm_firmware::{Config, Firmware, HallAdc, Millis};
use meshworm_protocol::{
    Decoder, Envelope, Hello, Limits, PROTOCOL_VERSION, REQUEST_FRAME_MAX, Request, ResetCause,
    SCHEMA_HASH, UPLINK_FRAME_MAX, Uplink, encode_frame,
};

/// One recorded gate change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Change {
    pub tick: u32,
    pub channel: usize,
    pub duty: u16,
}

/// The emulated hardware all fakes share.
#[derive(Debug, Default)]
pub struct Hw {
    pub now: u32,
    pub duty: Vec<u16>,
    pub max_duty: u16,
    pub changes: Vec<Change>,
    pub adc: Vec<u16>,
    pub adc_reads: Vec<(u32, u8)>,
    pub fail_gate: Option<usize>,
    pub fail_adc: bool,
}

pub type SharedHw = Rc<RefCell<Hw>>;

/// A PWM gate that records every change with the tick it happened at.
#[derive(Debug)]
pub struct FakeGate {
    pub hw: SharedHw,
    pub index: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FakeError;
impl embedded_hal::pwm::Error for FakeError {
    fn kind(&self) -> embedded_hal::pwm::ErrorKind {
        embedded_hal::pwm::ErrorKind::Other
    }
}

impl embedded_hal::pwm::ErrorType for FakeGate {
    type Error = FakeError;
}

impl embedded_hal::pwm::SetDutyCycle for FakeGate {
    fn max_duty_cycle(&self) -> u16 {
        self.hw.borrow().max_duty
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), FakeError> {
        let mut hw = self.hw.borrow_mut();
        assert!(duty <= hw.max_duty, "duty {duty} above max");
        if hw.fail_gate == Some(self.index) {
            return Err(FakeError);
        }
        if hw.duty[self.index] != duty {
            let tick = hw.now;
            hw.duty[self.index] = duty;
            hw.changes.push(Change {
                tick,
                channel: self.index,
                duty,
            });
        }
        Ok(())
    }
}

#[derive(Debug)]
pub struct FakeAdc {
    pub hw: SharedHw,
}

impl HallAdc for FakeAdc {
    type Error = FakeError;
    fn read(&mut self, channel: u8) -> Result<u16, FakeError> {
        let mut hw = self.hw.borrow_mut();
        if hw.fail_adc {
            return Err(FakeError);
        }
        let now = hw.now;
        hw.adc_reads.push((now, channel));
        hw.adc.get(usize::from(channel)).copied().ok_or(FakeError)
    }
}

pub type Fw<const N: usize> = Firmware<FakeGate, FakeAdc, N>;

/// A board plus a host.
pub struct Bench<const N: usize> {
    pub hw: SharedHw,
    pub fw: Fw<N>,
    decoder: Decoder<UPLINK_FRAME_MAX>,
    /// Every uplink frame received so far, with the tick it was drained at.
    pub uplinks: Vec<(u32, Envelope<Uplink>)>,
    pub next_seq: u16,
}

pub fn hello() -> Request {
    Request::Hello(Hello {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
    })
}

pub fn frame(seq: u16, request: &Request) -> Vec<u8> {
    let mut buf = [0u8; REQUEST_FRAME_MAX];
    let n = encode_frame(seq, request, &mut buf).unwrap();
    buf[..n].to_vec()
}

impl<const N: usize> Bench<N> {
    pub fn new(config: Config) -> Self {
        Self::with_max_duty(config, 1000)
    }

    pub fn with_max_duty(config: Config, max_duty: u16) -> Self {
        let hw = Rc::new(RefCell::new(Hw {
            duty: vec![0; N],
            max_duty,
            adc: vec![500; usize::from(config.adc_channels)],
            ..Hw::default()
        }));
        let gates: [FakeGate; N] = std::array::from_fn(|index| FakeGate {
            hw: hw.clone(),
            index,
        });
        let fw = Firmware::new(
            gates,
            FakeAdc { hw: hw.clone() },
            config,
            Millis(0),
            ResetCause::PowerOn,
        );
        Bench {
            hw,
            fw,
            decoder: Decoder::new(),
            uplinks: Vec::new(),
            next_seq: 1,
        }
    }

    pub fn board() -> Self {
        Self::new(Config::ATMEGA88PA)
    }

    /// A board with an open session at t = 0 (Booted and HelloReply drained).
    pub fn session(config: Config) -> Self {
        let mut bench = Self::new(config);
        let reply = bench.request(0, &hello());
        assert!(matches!(reply, Uplink::HelloReply(_)), "{reply:?}");
        bench.uplinks.clear();
        bench
    }

    pub fn set_now(&self, t: u32) {
        self.hw.borrow_mut().now = t;
    }

    pub fn receive(&mut self, t: u32, bytes: &[u8]) {
        self.set_now(t);
        self.fw.receive(Millis(t), bytes);
        self.drain(t);
    }

    pub fn poll(&mut self, t: u32) {
        self.set_now(t);
        self.fw.poll(Millis(t));
        self.drain(t);
    }

    /// Moves every queued uplink byte to the host.
    pub fn drain(&mut self, t: u32) {
        let mut out = [0u8; 512];
        loop {
            let n = self.fw.transmit(&mut out);
            if n == 0 {
                break;
            }
            for &byte in &out[..n] {
                if let Some(result) = self.decoder.push::<Uplink>(byte) {
                    self.uplinks
                        .push((t, result.expect("board sent a bad frame")));
                }
            }
        }
    }

    /// Sends one request with a fresh seq at `t` and returns its reply.
    pub fn request(&mut self, t: u32, request: &Request) -> Uplink {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1);
        self.request_seq(t, seq, request)
    }

    pub fn request_seq(&mut self, t: u32, seq: u16, request: &Request) -> Uplink {
        let start = self.uplinks.len();
        self.receive(t, &frame(seq, request));
        let replies: Vec<_> = self.uplinks[start..]
            .iter()
            .filter(|(_, e)| e.body.is_reply())
            .map(|(_, e)| e.clone())
            .collect();
        assert_eq!(
            replies.len(),
            1,
            "expected exactly one reply to {request:?}, got {replies:?}"
        );
        assert_eq!(replies[0].seq, seq);
        replies[0].body.clone()
    }

    /// Polls every millisecond from `from` to `to` inclusive.
    pub fn run_every_ms(&mut self, from: u32, to: u32) {
        for t in from..=to {
            self.poll(t);
        }
    }

    /// Polls only at the firmware's deadlines until `to` (inclusive), then once at `to`.
    pub fn run_deadlines(&mut self, to: u32) {
        while let Some(deadline) = self.fw.next_deadline() {
            if deadline.0 > to {
                break;
            }
            self.poll(deadline.0);
        }
        self.poll(to);
    }

    /// Events (non-replies) received so far.
    pub fn events(&self) -> Vec<Uplink> {
        self.uplinks
            .iter()
            .filter(|(_, e)| !e.body.is_reply())
            .map(|(_, e)| e.body.clone())
            .collect()
    }

    pub fn take_events(&mut self) -> Vec<Uplink> {
        let events = self.events();
        self.uplinks.clear();
        events
    }

    pub fn duty(&self, channel: usize) -> u16 {
        self.hw.borrow().duty[channel]
    }

    pub fn on(&self, channel: usize) -> bool {
        self.duty(channel) != 0
    }

    pub fn changes(&self) -> Vec<Change> {
        self.hw.borrow().changes.clone()
    }

    /// (tick, on) edges of one channel.
    pub fn edges(&self, channel: usize) -> Vec<(u32, bool)> {
        self.changes()
            .iter()
            .filter(|c| c.channel == channel)
            .map(|c| (c.tick, c.duty != 0))
            .collect()
    }

    pub fn set_adc(&self, channel: usize, value: u16) {
        self.hw.borrow_mut().adc[channel] = value;
    }

    pub fn limits(&self) -> Limits {
        self.fw.limits()
    }
}

/// Limits with one field changed.
pub fn limits_with(base: Limits, f: impl FnOnce(&mut Limits)) -> Limits {
    let mut limits = base;
    f(&mut limits);
    limits
}
