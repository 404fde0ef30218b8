//! `Frame::parse` and the quorum-message decoder on any 12 bytes. With the first input byte
//! odd, the CRC is set right first, so the fuzzer also reaches what lies behind the CRC check.
#![no_main]

use libfuzzer_sys::fuzz_target;
use qs_core::crc::crc16;
use qs_core::frame::{Frame, QuorumMessage, FRAME_LEN};

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let mut bytes = [0u8; FRAME_LEN];
    for (b, &r) in bytes.iter_mut().zip(rest) {
        *b = r;
    }
    if mode & 1 == 1 {
        let crc = crc16(&bytes[..10]);
        bytes[10] = crc as u8;
        bytes[11] = (crc >> 8) as u8;
    }
    match Frame::parse(&bytes) {
        Ok(frame) => {
            assert_eq!(frame.bytes(), &bytes);
            assert_eq!(Frame::new(frame.data(), frame.msg_type()), frame);
            let _ = frame.is_system();
            if let Ok(m) = QuorumMessage::decode(&frame) {
                assert_eq!(
                    m.encode(),
                    frame,
                    "a decoded quorum message re-encodes to its frame"
                );
            }
        }
        Err(_) => assert!(mode & 1 == 0, "a frame with its CRC set right was refused"),
    }
    let _ = QuorumMessage::from_bytes(&bytes);
});
