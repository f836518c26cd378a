#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]
//! A narrow transaction check with embedded-hal-mock: digital gates through [`OnOff`] see
//! exactly "low at boot, high at the pulse, low at its end", and nothing else.

use embedded_hal_mock::eh1::digital::{Mock as PinMock, State, Transaction};
use meshworm_firmware::{Config, Firmware, HallAdc, Millis, OnOff};
use meshworm_protocol::{
    Duty, Hello, PROTOCOL_VERSION, Pulse, Request, ResetCause, SCHEMA_HASH, encode_frame,
};

struct FixedAdc;
impl HallAdc for FixedAdc {
    type Error = core::convert::Infallible;
    fn read(&mut self, _channel: u8) -> Result<u16, Self::Error> {
        Ok(0)
    }
}

fn send(board: &mut Firmware<OnOff<PinMock>, FixedAdc, 8>, t: u32, seq: u16, request: &Request) {
    let mut buf = [0u8; 32];
    let n = encode_frame(seq, request, &mut buf).unwrap();
    board.receive(Millis(t), &buf[..n]);
}

#[test]
fn digital_gates_see_exactly_the_pulse() {
    let boot = [Transaction::set(State::Low)];
    let pulsed = [
        Transaction::set(State::Low),
        Transaction::set(State::High),
        Transaction::set(State::Low),
    ];
    let mut pins: Vec<PinMock> = (0..8)
        .map(|c| {
            if c == 6 {
                PinMock::new(&pulsed)
            } else {
                PinMock::new(&boot)
            }
        })
        .collect();
    let gates: [OnOff<PinMock>; 8] = std::array::from_fn(|c| OnOff(pins[c].clone()));
    let mut board = Firmware::new(
        gates,
        FixedAdc,
        Config::ATMEGA88PA,
        Millis(0),
        ResetCause::PowerOn,
    );
    send(
        &mut board,
        1,
        1,
        &Request::Hello(Hello {
            protocol_version: PROTOCOL_VERSION,
            schema_hash: SCHEMA_HASH,
        }),
    );
    // 25 % drive on a digital gate: fully on
    let duty = Duty::from_permille(250).unwrap();
    send(
        &mut board,
        2,
        2,
        &Request::Pulse(Pulse {
            channel: 6,
            duration_ms: 100,
            duty,
        }),
    );
    for t in 3..=200 {
        board.poll(Millis(t));
    }
    for pin in &mut pins {
        pin.done();
    }
}
