//! The Kilobot's 12-byte IR frame and the quorum message carried in it.
//!
//! Layout (kilolib's `message_t`): 9 data bytes, 1 type byte, CRC-16/MCRF4XX of the first 10
//! bytes, little-endian. Types below 0x80 belong to the application; 0x80 and up are the
//! overhead controller's system messages. Decoding checks the CRC first, so a corrupted frame is
//! never mistaken for a message.

use crate::crc::crc16;

/// Bytes in one frame on the air.
pub const FRAME_LEN: usize = 12;
/// Payload bytes in one frame.
pub const DATA_LEN: usize = 9;

/// Message types this project uses.
pub mod message_type {
    /// ARK "three-in-one" messages from the overhead tracking system.
    pub const ARK: u8 = 0x00;
    /// ARK individual position fix, one robot a frame (see `crate::ark::IndividualFix`).
    pub const ARK_FIX: u8 = 0x01;
    /// Robot-to-robot quorum message: one commitment bit, no identity.
    pub const QUORUM: u8 = 0x02;
    /// Lowest overhead-controller system type.
    pub const SYSTEM_FIRST: u8 = 0x80;
}

/// Why 12 bytes are not an acceptable frame or message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The CRC does not match the first 10 bytes.
    BadCrc,
    /// The type byte is not the one the decoder expects.
    WrongType(u8),
    /// Reserved bits or bytes are not zero.
    Malformed,
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            FrameError::BadCrc => write!(f, "frame CRC does not match its first 10 bytes"),
            FrameError::WrongType(t) => write!(f, "frame type {t:#04x} is not the one expected"),
            FrameError::Malformed => write!(f, "frame payload has reserved bits or bytes set"),
        }
    }
}

impl core::error::Error for FrameError {}

/// One CRC-checked frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame {
    bytes: [u8; FRAME_LEN],
}

impl Frame {
    /// A frame with the given payload and type; the CRC is computed here.
    pub const fn new(data: [u8; DATA_LEN], msg_type: u8) -> Frame {
        let mut bytes = [0u8; FRAME_LEN];
        let mut i = 0;
        while i < DATA_LEN {
            bytes[i] = data[i];
            i += 1;
        }
        bytes[DATA_LEN] = msg_type;
        let crc = crc16(&[
            bytes[0], bytes[1], bytes[2], bytes[3], bytes[4], bytes[5], bytes[6], bytes[7],
            bytes[8], bytes[9],
        ]);
        bytes[10] = crc as u8;
        bytes[11] = (crc >> 8) as u8;
        Frame { bytes }
    }

    /// Checks the CRC of 12 received bytes. Never panics.
    pub fn parse(bytes: &[u8; FRAME_LEN]) -> Result<Frame, FrameError> {
        Frame::check(bytes)?;
        Ok(Frame { bytes: *bytes })
    }

    /// Checks the CRC of 12 received bytes without copying them into a `Frame` (a reception
    /// decodes a quorum message straight from the received bytes). Never panics.
    pub fn check(bytes: &[u8; FRAME_LEN]) -> Result<(), FrameError> {
        let crc = crc16(&bytes[..10]);
        if bytes[10] != crc as u8 || bytes[11] != (crc >> 8) as u8 {
            return Err(FrameError::BadCrc);
        }
        Ok(())
    }

    /// The frame of 12 bytes whose CRC [`Frame::check`] accepted.
    pub(crate) fn from_checked(bytes: &[u8; FRAME_LEN]) -> Frame {
        Frame { bytes: *bytes }
    }

    /// The 12 bytes as sent.
    pub const fn bytes(&self) -> &[u8; FRAME_LEN] {
        &self.bytes
    }

    /// The 9 payload bytes.
    pub fn data(&self) -> [u8; DATA_LEN] {
        let mut d = [0u8; DATA_LEN];
        d.copy_from_slice(&self.bytes[..DATA_LEN]);
        d
    }

    /// The type byte.
    pub const fn msg_type(&self) -> u8 {
        self.bytes[DATA_LEN]
    }

    /// Whether this is an overhead-controller system message (type >= 0x80).
    pub const fn is_system(&self) -> bool {
        self.msg_type() >= message_type::SYSTEM_FIRST
    }
}

/// The quorum message: the sender's commitment bit and nothing else (anonymous).
///
/// Encoding: type [`message_type::QUORUM`], data byte 0 = commitment (0 or 1), bytes 1..9 zero.
/// Any other value in the reserved bits is rejected as [`FrameError::Malformed`], so a frame of
/// another application that happens to share the type is dropped rather than misread.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QuorumMessage {
    /// The sender's commitment state b_c.
    pub committed: bool,
}

impl QuorumMessage {
    /// Encodes into a frame ready to transmit.
    pub const fn encode(self) -> Frame {
        let mut data = [0u8; DATA_LEN];
        data[0] = self.committed as u8;
        Frame::new(data, message_type::QUORUM)
    }

    /// Decodes a CRC-checked frame.
    pub fn decode(frame: &Frame) -> Result<QuorumMessage, FrameError> {
        Self::decode_checked(frame.bytes())
    }

    /// Decodes 12 bytes whose CRC [`Frame::check`] accepted.
    pub fn decode_checked(b: &[u8; FRAME_LEN]) -> Result<QuorumMessage, FrameError> {
        let msg_type = b[DATA_LEN];
        if msg_type != message_type::QUORUM {
            return Err(FrameError::WrongType(msg_type));
        }
        // The reserved bytes 1..9 ORed together (on the robot 16 cycles, the `iter().any`
        // loop took 85).
        let reserved = b[1] | b[2] | b[3] | b[4] | b[5] | b[6] | b[7] | b[8];
        if b[0] > 1 || reserved != 0 {
            return Err(FrameError::Malformed);
        }
        Ok(QuorumMessage {
            committed: b[0] == 1,
        })
    }

    /// Checks and decodes 12 raw bytes in one step.
    pub fn from_bytes(bytes: &[u8; FRAME_LEN]) -> Result<QuorumMessage, FrameError> {
        Frame::check(bytes)?;
        Self::decode_checked(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn round_trip() {
        for committed in [false, true] {
            let f = QuorumMessage { committed }.encode();
            assert_eq!(
                QuorumMessage::from_bytes(f.bytes()),
                Ok(QuorumMessage { committed })
            );
        }
    }

    #[test]
    fn kilolib_crc_layout() {
        let f = Frame::new([1, 2, 3, 4, 5, 6, 7, 8, 9], 0);
        assert_eq!(&f.bytes()[10..], &[0x18, 0xA7]);
    }

    #[test]
    fn every_single_bit_flip_is_rejected() {
        let good = *QuorumMessage { committed: true }.encode().bytes();
        for byte in 0..FRAME_LEN {
            for bit in 0..8 {
                let mut bad = good;
                bad[byte] ^= 1 << bit;
                assert!(
                    QuorumMessage::from_bytes(&bad).is_err(),
                    "flip {byte}:{bit}"
                );
            }
        }
    }

    #[test]
    fn other_types_and_reserved_bits() {
        let f = Frame::new([1, 0, 0, 0, 0, 0, 0, 0, 0], 0x05);
        assert_eq!(QuorumMessage::decode(&f), Err(FrameError::WrongType(5)));
        let f = Frame::new([3, 0, 0, 0, 0, 0, 0, 0, 0], message_type::QUORUM);
        assert_eq!(QuorumMessage::decode(&f), Err(FrameError::Malformed));
        let f = Frame::new([1, 0, 0, 0, 0, 0, 0, 0, 9], message_type::QUORUM);
        assert_eq!(QuorumMessage::decode(&f), Err(FrameError::Malformed));
    }

    proptest! {
        #[test]
        fn decoding_any_bytes_never_panics(bytes in proptest::array::uniform12(any::<u8>())) {
            let r = QuorumMessage::from_bytes(&bytes);
            if let Ok(m) = r {
                // Only a frame identical to a valid encoding is accepted.
                prop_assert_eq!(*m.encode().bytes(), bytes);
            }
        }
    }
}
