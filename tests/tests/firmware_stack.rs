//! Peak stack of the real firmware through boot, RUN, position fixes, receptions and sends,
//! measured as the lowest stack pointer simavr saw; it must stay clear of the static data.

use integration_tests::firmware::{boot, default_elf, probe, start_running, TICK_CYCLES};
use qs_core::ark::{ArkCommand, ArkMessage, PositionFix};
use simavr_kilobot::{run_linked, EepromImage};

#[test]
fn peak_stack_stays_clear_of_static_data() {
    let elf = default_elf();
    let mut a = boot(&elf, &EepromImage::calibrated(1));
    let mut b = boot(&elf, &EepromImage::calibrated(2));
    b.set_adc_mv(0, 400);
    b.set_adc_mv(1, 250);
    assert!(start_running(&mut a));
    assert!(start_running(&mut b));
    for (i, sector) in [0u8, 5, 10].into_iter().enumerate() {
        let mut m = ArkMessage::new();
        m.push(
            2,
            ArkCommand::Position(PositionFix {
                x_cell: 4 + i as u8,
                y_cell: 20,
                sector,
            }),
        )
        .unwrap();
        let end = b.inject_frame_now(m.frame().bytes());
        let until = end + 12 * TICK_CYCLES;
        run_linked(&mut a, &mut b, 0x01, until);
    }
    let p = probe(&b);
    assert!(p.received >= 1 && p.sent >= 1, "{p:?}");
    let (bss_end, _) = b.symbol("__bss_end").unwrap();
    let min_sp = b.min_stack_pointer();
    let peak = 0x8FF - u32::from(min_sp);
    let statics = u32::from(bss_end) - 0x100;
    println!(
        "peak stack {peak} B (lowest SP {min_sp:#06x}), static RAM {statics} B, total {} B",
        peak + statics
    );
    assert!(min_sp > bss_end, "stack ran into .bss");
    b.reset_min_stack_pointer();
    assert_eq!(b.min_stack_pointer(), u16::MAX);
}
