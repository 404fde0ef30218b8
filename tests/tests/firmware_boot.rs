//! The real firmware ELF in simavr: boot, RUN, transmit timing, motors.

use integration_tests::firmware::{boot, default_elf, probe, start_running, TICK_CYCLES};
use qs_core::abi::state;
use qs_core::frame::QuorumMessage;
use simavr_kilobot::waveform::{self, decode};
use simavr_kilobot::{EepromImage, Kilobot};

const RUN: u8 = 0x88;

fn run_robot(uid: u16) -> Kilobot {
    let mut kb = boot(&default_elf(), &EepromImage::calibrated(uid));
    assert!(start_running(&mut kb), "RUN did not start the behaviour");
    kb
}

#[test]
fn boots_to_idle_and_blinks_green() {
    let mut kb = Kilobot::load(&default_elf(), &EepromImage::calibrated(7)).unwrap();
    kb.run_ms(600);
    let p = probe(&kb);
    assert_eq!(p.magic, 0x4B);
    assert_eq!(p.state, state::IDLE);
    assert_eq!(p.uid, 7);
    // ~30.5 ticks per second: 600 ms is 18 ticks.
    assert!((17..=19).contains(&p.ticks), "ticks {}", p.ticks);
    // Idle: nothing transmitted, motors released, green LED flashes (PC3 + PC2 as outputs).
    assert!(kb.pin_edges('B', 0).is_empty());
    assert_eq!(p.sent, 0);
    let green_on = kb.pin_edges('C', 3).iter().filter(|e| e.high).count();
    assert!(green_on >= 2, "green flashes: {green_on}");
    assert_eq!(kb.led().0, 0);
}

#[test]
fn run_message_starts_the_behaviour_which_transmits_its_frame_with_exact_timing() {
    let mut kb = run_robot(3);
    assert_eq!(probe(&kb).state, state::RUNNING);
    assert_eq!(probe(&kb).last_system, RUN);
    // First broadcast within one period (16 ticks), then every 16 ticks.
    kb.run_cycles(40 * TICK_CYCLES);
    let edges = kb.pin_edges('B', 0);
    let frames = decode(&edges).expect("frames with the documented timing");
    assert!(frames.len() >= 2, "frames sent: {}", frames.len());
    // Uncommitted by default (QS_COMMITTED=0): the quorum message with bit 0.
    let expected = *QuorumMessage { committed: false }.encode().bytes();
    for f in &frames {
        assert_eq!(f.bytes, expected);
    }
    let gap = frames[1].start - frames[0].start;
    let ticks = (gap + TICK_CYCLES / 2) / TICK_CYCLES;
    assert_eq!(ticks, 16, "broadcast period {gap} cycles");
    // Whole frame: first rising to last falling edge.
    let first = edges.iter().find(|e| e.high).unwrap().cycle;
    let last = edges
        .iter()
        .rfind(|e| !e.high && e.cycle < first + 100_000)
        .unwrap()
        .cycle;
    assert_eq!(last - first, waveform::FRAME_CYCLES);
    assert_eq!(waveform::FRAME_CYCLES, 34_977);
    assert_eq!(probe(&kb).sent as usize, frames.len());
}

#[test]
fn tx_mask_from_eeprom_selects_the_pins() {
    let eeprom = EepromImage::calibrated(4).tx_mask(0b0100_0110); // PB1, PB2, PB6
    let mut kb = boot(&default_elf(), &eeprom);
    let end = kb.inject_frame_now(&waveform::ohc(RUN, [0; 9]));
    kb.run_until(end + 20 * TICK_CYCLES);
    let b1 = kb.pin_edges('B', 1);
    assert!(!b1.is_empty());
    for pin in [2u8, 6] {
        let e = kb.pin_edges('B', pin);
        assert_eq!(
            e.iter().map(|x| (x.cycle, x.high)).collect::<Vec<_>>(),
            b1.iter().map(|x| (x.cycle, x.high)).collect::<Vec<_>>()
        );
    }
    assert!(kb.pin_edges('B', 0).is_empty());
    assert_eq!(decode(&b1).unwrap().len(), 1);
}
