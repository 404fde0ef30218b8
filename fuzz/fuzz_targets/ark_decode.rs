//! The ARK decoder: any ARK frame read by any uid, any slot, any (kind, data) pair, and a
//! position fix turned into a pose on any arena.
#![no_main]

use libfuzzer_sys::fuzz_target;
use qs_core::ark::{read_for, ArkCommand, PositionGrid, Slot};
use qs_core::frame::{message_type, Frame, DATA_LEN};
use qs_core::params::Arena;

fuzz_target!(|data: &[u8]| {
    let mut b = [0u8; 6 + DATA_LEN];
    for (x, &d) in b.iter_mut().zip(data) {
        *x = d;
    }
    let uid = u16::from_le_bytes([b[0], b[1]]);
    let arena = Arena {
        width_mm: u16::from_le_bytes([b[2], b[3]]),
        height_mm: u16::from_le_bytes([b[4], b[5]]),
    };
    let mut payload = [0u8; DATA_LEN];
    payload.copy_from_slice(&b[6..]);
    let grid = PositionGrid::new(arena);
    let _ = grid.min_arrival_mm();
    let frame = Frame::new(payload, message_type::ARK);
    if let Ok(Some(command)) = read_for(&frame, uid) {
        if let ArkCommand::Position(fix) = command {
            let _ = grid.pose(fix);
        }
        let (kind, value) = command.to_kind_data().expect("a decoded command encodes");
        assert_eq!(ArkCommand::from_kind_data(kind, value), Ok(command));
    }
    // The frame under another type is refused, not read.
    assert!(read_for(&Frame::new(payload, message_type::QUORUM), uid).is_err());
    for chunk in payload.chunks_exact(3) {
        let slot = Slot::decode([chunk[0], chunk[1], chunk[2]]);
        let _ = ArkCommand::from_kind_data(slot.kind, slot.data);
    }
});
