#![allow(missing_docs)]
use meshworm_protocol::*;
#[test]
fn sizes() {
    println!("req max {} uplink max {} pulse {}", REQUEST_FRAME_MAX, UPLINK_FRAME_MAX, frame::frame_max::<Pulse>());
    println!("hash {:#x}", SCHEMA_HASH);
    let mut b = [0u8; 64];
    let n = encode_frame(65535, &Request::Pulse(Pulse{channel:255,duration_ms:65535,duty:Duty::FULL}), &mut b).unwrap();
    println!("pulse max actual {n}: {:02x?}", &b[..n]);
}
