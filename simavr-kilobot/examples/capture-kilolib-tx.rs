//! Records a kilolib transmitter's IR edges in simavr (used by tests/data/kilolib/make-captures.sh).
//!
//!   capture-kilolib-tx TX.elf MESSAGES.txt OUT.csv
//!
//! Boots TX.elf (a kilolib program that sends the messages of MESSAGES.txt in order once
//! running), sends it RUN, runs until it has sent them all, and writes PB0's edges as CSV:
//! `message,cycle,pin,level`, the cycle counted from that message's first rising edge.

use simavr_kilobot::waveform::{ohc, FRAME_CYCLES};
use simavr_kilobot::{EepromImage, Kilobot};
use std::fmt::Write as _;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: capture-kilolib-tx TX.elf MESSAGES.txt OUT.csv");
        std::process::exit(2);
    }
    let count = std::fs::read_to_string(&args[2])
        .expect("read MESSAGES.txt")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .count();
    let mut kb =
        Kilobot::load(Path::new(&args[1]), &EepromImage::calibrated(1)).expect("load TX.elf");
    kb.run_ms(300);
    let end = kb.inject_frame_now(&ohc(0x88, [0; 9]));
    kb.run_until(end + 1_000);
    // Frames: groups of PB0 edges split by gaps over 10,000 cycles.
    let deadline = kb.cycle() + 60 * 8_000_000;
    let frames = loop {
        kb.run_ms(100);
        let edges = kb.pin_edges('B', 0);
        let mut frames: Vec<Vec<_>> = Vec::new();
        for e in edges {
            match frames.last_mut() {
                Some(f)
                    if e.cycle
                        - f.last()
                            .map(|x: &simavr_kilobot::PinEdge| x.cycle)
                            .unwrap_or(0)
                        <= 10_000 =>
                {
                    f.push(e)
                }
                _ => frames.push(vec![e]),
            }
        }
        // Aborted attempts (a single pulse) are not messages.
        frames.retain(|f| f.len() > 4);
        let done = frames.len() >= count && kb.cycle() > frames[count - 1][0].cycle + FRAME_CYCLES;
        if done || kb.cycle() > deadline {
            break frames;
        }
    };
    assert!(
        frames.len() >= count,
        "only {} of {count} messages sent",
        frames.len()
    );
    let mut out = String::from("message,cycle,pin,level\n");
    for (i, f) in frames.iter().take(count).enumerate() {
        let first = f.iter().find(|e| e.high).expect("a rising edge").cycle;
        for e in f {
            let _ = writeln!(
                out,
                "{i},{},PB{},{}",
                e.cycle - first,
                e.pin,
                u8::from(e.high)
            );
        }
    }
    std::fs::write(&args[3], out).expect("write OUT.csv");
}
