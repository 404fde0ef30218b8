//! Records what kilolib's receiver decodes from this project's firmware (used by
//! tests/data/kilolib/make-captures.sh).
//!
//!   capture-kilolib-rx RX.elf TX.elf COUNT OUT.csv
//!
//! RX.elf is kilolib's `kl_rx.c` (it logs every message its receiver passes on in the SRAM
//! arrays `rx_log` / `rx_count`), TX.elf our firmware's `send-messages` build, which broadcasts
//! COUNT messages once running. Both boot 300 ms and get RUN on their comparator; then TX's IR
//! LED (PB0) drives RX's comparator until TX has sent COUNT messages, one transmit slot (about
//! 0.52 s) each. Writes `message,bytes` (the 12 bytes kilolib decoded, hex) per logged message,
//! in order.

use simavr_kilobot::waveform::ohc;
use simavr_kilobot::{run_linked, EepromImage, Kilobot, TICK_CYCLES};
use std::fmt::Write as _;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 5 {
        eprintln!("usage: capture-kilolib-rx RX.elf TX.elf COUNT OUT.csv");
        std::process::exit(2);
    }
    let count: u64 = args[3].parse().expect("COUNT");
    let mut rx =
        Kilobot::load(Path::new(&args[1]), &EepromImage::calibrated(2)).expect("load RX.elf");
    let mut tx =
        Kilobot::load(Path::new(&args[2]), &EepromImage::calibrated(1)).expect("load TX.elf");
    for kb in [&mut rx, &mut tx] {
        kb.run_ms(300);
        let end = kb.inject_frame_now(&ohc(0x88, [0; 9]));
        kb.run_until(end + 300_000);
    }
    let end = rx.cycle().max(tx.cycle()) + (count + 2) * 16 * TICK_CYCLES;
    run_linked(&mut tx, &mut rx, 0b0000_0001, end);
    let received = rx.read_symbol("rx_count").expect("rx_count")[0];
    let log = rx.read_symbol("rx_log").expect("rx_log");
    let mut out = String::from("message,bytes\n");
    for (i, entry) in log.chunks(12).take(usize::from(received)).enumerate() {
        let hex: Vec<String> = entry.iter().map(|b| format!("{b:02x}")).collect();
        let _ = writeln!(out, "{i},{}", hex.join(" "));
    }
    std::fs::write(&args[4], out).expect("write OUT.csv");
    println!("kilolib received {received} messages");
}
