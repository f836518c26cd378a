//! Fuzzes the firmware's byte input and checks the interlocks after every step.
//!
//! The input is a sequence of operations, each `(time delta, kind, payload)`:
//! * kinds 0‥3: the payload (`seq ‖ message` bytes, as the fuzzer mutates them) is wrapped into a
//!   valid frame — CRC fixed up, COBS-encoded, delimited — so mutations reach the dispatcher;
//! * kind 4: the payload is sent as raw bytes (framing errors, resynchronisation);
//! * kind 5: a valid `Hello` (a fuzzer cannot guess the 64-bit schema hash);
//! * kind 6: set the hall readings / toggle an ADC fault;
//! * kinds 7‥12: a well-formed request (pulse, gait, closed loop, limits, subscription,
//!   stop/off/heartbeat) whose fields come from the next six bytes;
//! * otherwise: time passes only.
//!
//! Between operations the board is polled exactly at its `next_deadline`, as the emulator does.
//! After every step: never more channels on than allowed, no pulse past its max on-time, no
//! restart inside the cool-down, no heat account past its cap, and every coil's thermal bounds
//! (`Firmware::thermal_bounds_c`, the provisioned model) within the provisioned wire and mesh
//! limits less the margin (the board powers on cold, so they hold at every instant).
//!
//! Work per input is bounded so that the fuzzer spends its time on new inputs rather than on
//! simulating hours (unbounded, a 200-byte input covered minutes of 1 ms polls and took a
//! second): an input stops after [`MAX_VIRTUAL_MS`] of virtual time or [`MAX_POLLS`]
//! deadline polls, whichever comes first, and always at a step boundary (never skipping a
//! deadline). Two minutes is far beyond every time constant of the firmware (the 1 s wire and
//! heat-account constants, the 3 s mesh constant, the watchdog, cool-downs, a gait cycle); the
//! poll budget only shortens inputs that poll very often (a 1 ms telemetry subscription polls
//! every millisecond: 0.3 s of it; pulses and gaits poll a few times each).
#![no_main]

use std::cell::RefCell;
use std::rc::Rc;

use libfuzzer_sys::fuzz_target;
use meshworm_firmware::thermal::MARGIN_K;
use meshworm_firmware::{Config, Firmware, HallAdc, Millis};
use meshworm_protocol::{
    CRC16, ChannelSelect, ClosedLoopPulse, Direction, Duty, Gait, Hello, Limits, PROTOCOL_VERSION,
    Pulse, REQUEST_FRAME_MAX, Request, ResetCause, SCHEMA_HASH, SensorWindow, Subscription,
    encode_frame,
};

const N: usize = 8;

/// Virtual time one input may cover (2 minutes: 120 wire and 40 mesh time constants).
const MAX_VIRTUAL_MS: u32 = 120_000;

/// Deadline polls (each followed by the full interlock check) one input may cause.
const MAX_POLLS: u32 = 300;

#[derive(Default)]
struct Hw {
    now: u32,
    duty: [u16; N],
    /// (tick, channel, on)
    changes: Vec<(u32, usize, bool)>,
    adc: [u16; N],
    fail_adc: bool,
}

type Shared = Rc<RefCell<Hw>>;

struct Gate(Shared, usize);
#[derive(Debug)]
struct GateError;
impl embedded_hal::pwm::Error for GateError {
    fn kind(&self) -> embedded_hal::pwm::ErrorKind {
        embedded_hal::pwm::ErrorKind::Other
    }
}
impl embedded_hal::pwm::ErrorType for Gate {
    type Error = GateError;
}
impl embedded_hal::pwm::SetDutyCycle for Gate {
    fn max_duty_cycle(&self) -> u16 {
        1000
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), GateError> {
        let mut hw = self.0.borrow_mut();
        assert!(duty <= 1000);
        let was_on = hw.duty[self.1] != 0;
        hw.duty[self.1] = duty;
        if was_on != (duty != 0) {
            let now = hw.now;
            hw.changes.push((now, self.1, duty != 0));
        }
        Ok(())
    }
}

struct Adc(Shared);
impl HallAdc for Adc {
    type Error = ();
    fn read(&mut self, channel: u8) -> Result<u16, ()> {
        let hw = self.0.borrow();
        if hw.fail_adc {
            return Err(());
        }
        hw.adc.get(usize::from(channel)).copied().ok_or(())
    }
}

/// Interlock bookkeeping from the pin history.
struct Checker {
    seen: usize,
    on_since: [Option<u32>; N],
    last_off: [Option<u32>; N],
    /// Channels whose heat and thermal bounds are checked at every step: those on, or off for
    /// less than [`SETTLED_MS`]. A channel never switched on is as the board powered on (cold,
    /// heat account empty), and one off for 30 s (10 mesh and 30 wire time constants) has
    /// cooled past every peak of its bounds, which only fall from then on: they are checked at
    /// power-on and again at the end of the input instead (they are most of the harness's
    /// cost).
    ever_on: [bool; N],
    /// Check every channel (at power-on and at the end of an input).
    final_check: bool,
    /// The limits of the last check (the end-of-input check repeats it with them).
    last_limits: Option<Limits>,
}

/// Off this long, a channel's thermal bounds are past their peaks (see [`Checker::ever_on`]).
const SETTLED_MS: u32 = 30_000;

fn loosest(a: Limits, b: Limits) -> Limits {
    Limits {
        max_on_ms: a.max_on_ms.max(b.max_on_ms),
        heat_budget_ms: a.heat_budget_ms.max(b.heat_budget_ms),
        min_cooldown_ms: a.min_cooldown_ms.min(b.min_cooldown_ms),
        max_channels_on: a.max_channels_on.max(b.max_channels_on),
        watchdog_ms: a.watchdog_ms.max(b.watchdog_ms),
        max_duty: a.max_duty.max(b.max_duty),
    }
}

impl Checker {
    /// `limits`: the loosest limits in force during the step just taken.
    fn check(&mut self, fw: &Firmware<Gate, Adc, N>, hw: &Shared, limits: Limits, caps: Limits) {
        self.last_limits = Some(limits);
        let hw = hw.borrow();
        for &(tick, channel, on) in &hw.changes[self.seen..] {
            if on {
                if let Some(off) = self.last_off[channel] {
                    assert!(
                        tick - off >= u32::from(limits.min_cooldown_ms),
                        "channel {channel} restarted {} ms after off",
                        tick - off
                    );
                }
                self.on_since[channel] = Some(tick);
                self.ever_on[channel] = true;
            } else {
                let start = self.on_since[channel].take().expect("off edge without on");
                assert!(
                    tick - start <= u32::from(limits.max_on_ms),
                    "channel {channel} on {} ms",
                    tick - start
                );
                self.last_off[channel] = Some(tick);
            }
        }
        self.seen = hw.changes.len();
        let now = hw.now;
        for (channel, since) in self.on_since.iter().enumerate() {
            if let Some(since) = since {
                assert!(
                    now - since <= u32::from(limits.max_on_ms),
                    "channel {channel} still on after max_on"
                );
            }
            let settled = self.on_since[channel].is_none()
                && self.last_off[channel].is_none_or(|off| now - off >= SETTLED_MS);
            if !self.ever_on[channel] || (settled && !self.final_check) {
                continue;
            }
            let heat = fw
                .heat_account_ms(channel as u8, Millis(now))
                .unwrap_or(0.0);
            assert!(
                heat <= f32::from(caps.heat_budget_ms) + 0.01,
                "channel {channel} heat {heat}"
            );
            let p = fw.config().provisioning;
            let (wire_c, mesh_c) = fw
                .thermal_bounds_c(channel as u8, Millis(now))
                .expect("a provisioned board");
            let wire_max = (f64::from(p.wire_limit_dc) / 10.0 - MARGIN_K)
                .max(f64::from(p.austenite_finish_dc) / 10.0);
            let mesh_max = f64::from(p.mesh_limit_dc) / 10.0 - MARGIN_K;
            assert!(
                wire_c <= wire_max + 1e-4,
                "channel {channel}: wire bound {wire_c} °C"
            );
            assert!(
                mesh_c <= mesh_max + 1e-4,
                "channel {channel}: mesh bound {mesh_c} °C"
            );
        }
        let on = hw.duty.iter().filter(|&&d| d != 0).count();
        assert!(
            on <= usize::from(limits.max_channels_on),
            "{on} channels on"
        );
        assert_eq!(on, fw.channels_on());
    }
}

/// A well-formed request built from six fuzz bytes (so that the fuzzer reaches deep states
/// without having to discover the postcard layout first).
fn structured(kind: u8, f: [u8; 6]) -> Request {
    let u16_of = |hi: u8, lo: u8| u16::from_be_bytes([hi, lo]);
    let duty = Duty::from_permille(u16_of(f[4], f[5]) % 1001).unwrap_or(Duty::FULL);
    match kind {
        7 => Request::Pulse(Pulse {
            channel: f[1] % 10,
            duration_ms: u16_of(f[2], f[3]) % 2100,
            duty,
        }),
        8 => Request::StartGait(Gait {
            waves: f[1] % 3,
            wave_length: f[1] / 3 % 3,
            segments: f[2] % 10,
            period_ms: u16_of(f[3], f[0]) % 4000,
            pulse_ms: u16::from(f[4]) * 3,
            duty: Duty::from_permille(u16::from(f[5]) * 4 % 1001).unwrap_or(Duty::FULL),
            direction: if f[1] & 0x80 == 0 {
                Direction::Forward
            } else {
                Direction::Backward
            },
            cycles: if f[0] & 0x80 == 0 {
                None
            } else {
                Some(u16::from(f[0] & 0x07))
            },
        }),
        9 => Request::ClosedLoopPulse(ClosedLoopPulse {
            channel: f[1] % 10,
            target_counts: u16::from(f[2]),
            max_on_ms: u16_of(f[3], f[0]) % 2100,
            duty,
        }),
        10 => Request::SetLimits(Limits {
            max_on_ms: u16::from(f[0]) * 9,
            heat_budget_ms: u16::from(f[1]) * 2,
            min_cooldown_ms: u16::from(f[2]),
            max_channels_on: f[3] % 5,
            watchdog_ms: u16::from(f[4]) * 20 + 1,
            max_duty: Duty::from_permille(u16::from(f[5]) * 4 % 1001).unwrap_or(Duty::FULL),
        }),
        11 => Request::Subscribe(Subscription {
            period_ms: u16::from(f[1]),
            sensors: SensorWindow {
                first: f[2] % 9,
                count: f[3] % 9,
            },
            channels_first: f[4] % 9,
        }),
        _ => match f[1] % 4 {
            0 => Request::EmergencyStop,
            1 => Request::StopGait,
            2 => Request::ChannelOff(if f[2] & 1 == 0 {
                ChannelSelect::All
            } else {
                ChannelSelect::One(f[3] % 9)
            }),
            _ => Request::Heartbeat,
        },
    }
}

fn wrap(payload: &[u8]) -> Vec<u8> {
    let mut content = payload.to_vec();
    content.extend_from_slice(&CRC16.checksum(payload).to_le_bytes());
    let mut out = vec![0u8; cobs::max_encoding_length(content.len()) + 1];
    let n = cobs::encode(&content, &mut out);
    out.truncate(n);
    out.push(0);
    out
}

fuzz_target!(|data: &[u8]| {
    let config = Config::ATMEGA88PA;
    let hw: Shared = Rc::new(RefCell::new(Hw {
        adc: [500; N],
        ..Hw::default()
    }));
    let gates: [Gate; N] = std::array::from_fn(|i| Gate(hw.clone(), i));
    let mut fw = Firmware::new(
        gates,
        Adc(hw.clone()),
        config,
        Millis(0),
        ResetCause::PowerOn,
    );
    let mut checker = Checker {
        seen: 0,
        on_since: [None; N],
        last_off: [None; N],
        ever_on: [true; N],
        final_check: true,
        last_limits: None,
    };
    // every channel at power-on, then only those switched on since
    checker.check(&fw, &hw, fw.limits(), config.caps);
    checker.ever_on = [false; N];
    checker.final_check = false;
    let mut now = 0u32;
    let mut bytes = data.iter().copied();
    let mut sink = [0u8; 64];
    let mut polls = 0u32;
    'ops: while let (Some(dt), Some(kind)) = (bytes.next(), bytes.next()) {
        if now >= MAX_VIRTUAL_MS || polls >= MAX_POLLS {
            break;
        }
        let dt = match dt >> 6 {
            0 => 0,
            1 => u32::from(dt & 0x3F),
            2 => u32::from(dt & 0x3F) * 16,
            _ => u32::from(dt & 0x3F) * 128,
        };
        let target = now.wrapping_add(dt);
        // the emulator's stepping: exactly at each deadline
        while let Some(deadline) = fw.next_deadline() {
            if deadline.offset_from(Millis(target)) > 0 || deadline.offset_from(Millis(now)) <= 0 {
                break;
            }
            if polls >= MAX_POLLS {
                // stop here: going on would skip this deadline
                break 'ops;
            }
            polls += 1;
            let before = fw.limits();
            hw.borrow_mut().now = deadline.0;
            fw.poll(deadline);
            checker.check(&fw, &hw, loosest(before, fw.limits()), config.caps);
        }
        now = target;
        hw.borrow_mut().now = now;
        let before = fw.limits();
        match kind % 16 {
            0..=3 => {
                let len = usize::from(bytes.next().unwrap_or(0)) % REQUEST_FRAME_MAX;
                let payload: Vec<u8> = bytes.by_ref().take(len).collect();
                fw.receive(Millis(now), &wrap(&payload));
            }
            4 => {
                let len = usize::from(bytes.next().unwrap_or(0)) % 48;
                let raw: Vec<u8> = bytes.by_ref().take(len).collect();
                fw.receive(Millis(now), &raw);
            }
            7..=12 => {
                let mut field = [0u8; 6];
                for slot in &mut field {
                    *slot = bytes.next().unwrap_or(0);
                }
                let request = structured(kind % 16, field);
                let mut frame = [0u8; REQUEST_FRAME_MAX];
                if let Ok(n) = encode_frame(u16::from(field[0] & 0x0F), &request, &mut frame) {
                    fw.receive(Millis(now), &frame[..n]);
                }
            }
            5 => {
                let hello = Request::Hello(Hello {
                    protocol_version: PROTOCOL_VERSION,
                    schema_hash: SCHEMA_HASH,
                });
                let mut frame = [0u8; REQUEST_FRAME_MAX];
                if let Ok(n) = encode_frame(u16::from(kind), &hello, &mut frame) {
                    fw.receive(Millis(now), &frame[..n]);
                }
            }
            6 => {
                let value = bytes.next().unwrap_or(0);
                let mut hw = hw.borrow_mut();
                hw.fail_adc = value == 0xFF;
                for (i, reading) in hw.adc.iter_mut().enumerate() {
                    *reading = (u16::from(value) * 4 + i as u16 * 17) % 1024;
                }
                drop(hw);
                fw.poll(Millis(now));
            }
            _ => fw.poll(Millis(now)),
        }
        checker.check(&fw, &hw, loosest(before, fw.limits()), config.caps);
        // the host reads some of the output (sometimes none: a slow link)
        if kind & 0x80 == 0 {
            while fw.transmit(&mut sink) > 0 {}
        }
    }
    // every channel again at the end, at the instant of the last check
    checker.final_check = true;
    let limits = checker.last_limits.unwrap_or(config.caps);
    checker.check(&fw, &hw, limits, config.caps);
    if std::env::var_os("FIRMWARE_FUZZ_STATS").is_some() {
        let c = fw.counters();
        eprintln!(
            "stats pulses={} trips={} executed={} nacks={}",
            c.pulses, c.trips, c.executed, c.nacks
        );
    }
});
