//! The stack watermark the peak-stack figure rests on, against avr-gcc's own -fstack-usage on a
//! C program whose call chain is known.

use std::path::Path;
use std::process::Command;

use memory_budget::{Scenario, StackReport, StackWatch, RAMEND};
use simavr_kilobot::{EepromImage, Kilobot};

/// main -> mid -> leaf, each frame holding a volatile array, then an endless loop. No division:
/// libgcc's helpers are not in -fstack-usage's figures.
const CALL_CHAIN: &str = r#"
#include <stdint.h>
volatile uint8_t sink;
__attribute__((noinline)) uint8_t leaf(uint8_t x) {
    volatile uint8_t buf[40]; buf[x & 31] = x; return buf[(x + 1) & 31];
}
__attribute__((noinline)) uint8_t mid(uint8_t x) {
    volatile uint8_t buf[60]; buf[x & 31] = leaf(x); return buf[x & 31] + 1;
}
int main(void) { sink = mid(sink); for (;;) { sink++; } }
"#;

/// avr-gcc's frame sizes (which include the return address), by function name.
fn stack_usage(dir: &Path) -> Vec<(String, u64)> {
    let su = std::fs::read_to_string(dir.join("chain.su")).unwrap();
    su.lines()
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (
                f[0].rsplit(':').next().unwrap().to_string(),
                f[1].parse().unwrap(),
            )
        })
        .collect()
}

/// Compiles `source` with avr-gcc -Os -fstack-usage into `chain.elf` in a temporary directory;
/// returns the directory and the per-function frame sizes avr-gcc reports.
fn compile_with_stack_usage(source: &str) -> (tempfile::TempDir, Vec<(String, u64)>) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("chain.c"), source).unwrap();
    let out = Command::new("avr-gcc")
        .current_dir(dir.path())
        .args([
            "-mmcu=atmega328p",
            "-Os",
            "-fstack-usage",
            "-o",
            "chain.elf",
            "chain.c",
        ])
        .output()
        .expect("avr-gcc must be installed (scripts/setup.sh)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let usage = stack_usage(dir.path());
    (dir, usage)
}

#[test]
fn watermark_equals_the_call_chain_avr_gcc_reports() {
    let (dir, usage) = compile_with_stack_usage(CALL_CHAIN);
    let frame = |name: &str| usage.iter().find(|(n, _)| n == name).unwrap().1;
    let chain = frame("main") + frame("mid") + frame("leaf");
    assert!(chain > 100, "the arrays alone take 100 bytes: {usage:?}");

    let mut kb = Kilobot::load(&dir.path().join("chain.elf"), &EepromImage::default()).unwrap();
    kb.run_ms(5);
    assert!(!kb.is_stopped());
    let measured = StackReport::from_min_sp(kb.min_stack_pointer(), Scenario::worst_case(1));
    assert_eq!(
        measured.bytes, chain,
        "min SP 0x{:03X}, frames {usage:?}",
        measured.min_sp
    );
    assert_eq!(u64::from(RAMEND - measured.min_sp), chain);
}

/// A main loop with a known frame and a timer interrupt with a known frame.
const WITH_INTERRUPT: &str = r#"
#include <stdint.h>
#include <avr/io.h>
#include <avr/interrupt.h>
volatile uint8_t sink;
volatile uint16_t ticks;
__attribute__((noinline)) void deep(uint8_t x) {
    volatile uint8_t buf[50]; buf[x & 31] = x; sink = buf[(x + 3) & 31];
}
ISR(TIMER0_OVF_vect) {
    volatile uint8_t scratch[20]; scratch[ticks & 15] = sink; ticks++; sink = scratch[3];
}
int main(void) {
    TCCR0B = 1 << CS00;   /* overflow every 256 cycles */
    TIMSK0 = 1 << TOIE0;
    sei();
    for (;;) { deep(sink); }
}
"#;

#[test]
fn main_program_and_interrupt_frames_are_told_apart() {
    let (dir, usage) = compile_with_stack_usage(WITH_INTERRUPT);
    let frame = |name: &str| usage.iter().find(|(n, _)| n == name).unwrap().1;

    let elf = dir.path().join("chain.elf");
    let functions = memory_budget::elf::FunctionMap::from_image(&std::fs::read(&elf).unwrap());
    let mut kb = Kilobot::load(&elf, &EepromImage::default()).unwrap();
    let mut watch = StackWatch::new(functions);
    watch.run_until(&mut kb, 200_000);
    assert!(!kb.is_stopped());
    let ticks = kb.read_symbol("ticks").unwrap();
    assert!(
        u16::from_le_bytes([ticks[0], ticks[1]]) > 500,
        "the timer interrupt ran"
    );

    assert_eq!(
        watch.main_bytes(),
        frame("main") + frame("deep"),
        "{usage:?}"
    );
    // TIMER0_OVF is vector 16; its frame as avr-gcc counts it, return address included.
    assert_eq!(watch.handler(), (frame("__vector_16"), 16), "{usage:?}");
    // Over 780 interrupts, some landed inside deep(): the watermark is the sum.
    let peak = u64::from(RAMEND - kb.min_stack_pointer());
    assert_eq!(peak, watch.main_bytes() + watch.handler().0);
}
