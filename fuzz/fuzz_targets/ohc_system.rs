//! The firmware's overhead-controller system-message parser (its own source file, compiled
//! for the host here) on any type byte and payload.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[allow(dead_code)]
#[path = "../../firmware-kilobot/src/ohc.rs"]
mod ohc;

fuzz_target!(|data: &[u8]| {
    let mut b = [0u8; 10];
    for (x, &d) in b.iter_mut().zip(data) {
        *x = d;
    }
    let mut payload = [0u8; 9];
    payload.copy_from_slice(&b[1..]);
    let system = ohc::System::parse(b[0] | 0x80, &payload);
    let _ = system.stops_motors();
});
