//! The firmware's own `memcpy` and `memmove` (assembly in firmware-kilobot/src/mem.rs, which
//! every buffer shift and frame copy goes through) against the bytes they must leave: a test
//! build (feature `mem-selftest`) copies at every length 0..=40, four alignments and
//! overlaps of 1, 2 and 5 bytes both ways, checks each byte in and around the destination, and
//! reports in `MEM_SELFTEST`.

use integration_tests::firmware::build;
use simavr_kilobot::{EepromImage, Kilobot};

#[test]
fn memcpy_and_memmove_copy_every_length_alignment_and_overlap() {
    let elf = build("mem-selftest", &[("FIRMWARE_FEATURES", "mem-selftest")]);
    let mut kb = Kilobot::load(&elf, &EepromImage::calibrated(1)).expect("load firmware");
    let (address, size) = kb.symbol("MEM_SELFTEST").expect("MEM_SELFTEST symbol");
    assert_eq!(size, 4);
    // 7 cases x 41 lengths x 4 alignments, each a fill and a check of 96 bytes: ~15M cycles.
    let done = kb.run_until_byte(address, 100_000_000, |b| b == 1);
    assert_eq!(done, Some(1), "the self-test did not finish");
    let r = kb.read_data(address, 4);
    assert_eq!(
        r[1], 0,
        "{} failed copies; the first at length {}, case {} (0 memcpy, 1-3 memmove down by \
         1, 2, 5, 4-6 up by 1, 2, 5)",
        r[1], r[2], r[3]
    );
}
