//! Where `Runtime::on_frame`'s cycles go: runs the ELF in simavr, injects 200 quorum frames
//! and attributes every instruction's cycles inside each `on_frame` run to the function whose
//! symbol holds its address (the mem routines to their caller, other unnamed assembly as
//! `?address`); prints the mean per frame and the worst frame's cycles.
//! A development aid behind the README's breakdown, not a test.
//!
//!     cargo run --release -p memory-budget --example profile_reception -- ELF
use std::collections::BTreeMap;
use std::path::Path;

use simavr_kilobot::waveform::{self, ohc};
use simavr_kilobot::{EepromImage, Kilobot};

fn main() {
    let elf = std::env::args().nth(1).unwrap();
    let nm = std::process::Command::new("avr-nm")
        .args(["-S", "-C", "--size-sort", &elf])
        .output()
        .unwrap();
    let mut syms: Vec<(u32, u32, String)> = Vec::new();
    for line in String::from_utf8_lossy(&nm.stdout).lines() {
        let mut it = line.splitn(4, ' ');
        let (a, s, t, n) = (
            it.next().unwrap(),
            it.next().unwrap(),
            it.next().unwrap(),
            it.next().unwrap_or(""),
        );
        if t.eq_ignore_ascii_case("t") {
            syms.push((
                u32::from_str_radix(a, 16).unwrap(),
                u32::from_str_radix(s, 16).unwrap(),
                n.to_string(),
            ));
        }
    }
    let name_of = |pc: u32| -> String {
        for (a, s, n) in &syms {
            if pc >= *a && pc < a + s {
                return n.chars().take(90).collect();
            }
        }
        format!("?{pc:#x}")
    };
    let mut kb = Kilobot::load(Path::new(&elf), &EepromImage::calibrated(7)).unwrap();
    let (entry, size) = kb.function_containing("Runtime8on_frame").unwrap();
    kb.run_ms(200);
    let end = kb.inject_frame_now(&ohc(0x88, [0; 9]));
    kb.run_until(end + 300_000);
    let mut per: BTreeMap<String, u64> = BTreeMap::new();
    let mut x = 99u64;
    let frames = 200;
    let mut worst = 0;
    let mut worst_frame = BTreeMap::new();
    let mut mem_caller = String::new();
    let sym = |n: &str| kb.symbol(n).map(|(a, _)| u32::from(a)).ok();
    let (memmove, memcpy, memset) = (sym("memmove"), sym("memcpy"), sym("memset"));
    for _ in 0..frames {
        let frame = memory_budget::next_quorum_frame(&mut x);
        let end = kb.inject_frame_now(&frame);
        let stop = end + 2 * waveform::FRAME_CYCLES;
        // wait for entry
        while kb.cycle() < stop && kb.pc() != entry {
            kb.step();
        }
        if kb.pc() != entry {
            continue;
        }
        let start = kb.cycle();
        let mut this: BTreeMap<String, u64> = BTreeMap::new();
        let sp0 = kb.stack_pointer();
        loop {
            let pc = kb.pc();
            let c = kb.cycle();
            kb.step();
            let mut name = name_of(pc);
            if name.starts_with('?') {
                // Unnamed assembly (the mem routines): charge it to the caller whose call
                // brought us here, read from the return address on the stack at entry.
                if [memmove, memcpy, memset].contains(&Some(pc)) {
                    let ret = kb.read_data(kb.stack_pointer() + 1, 2);
                    let ret = ((u32::from(ret[0]) << 8) | u32::from(ret[1])) * 2;
                    let len = u16::from_le_bytes([kb.data_byte(20), kb.data_byte(21)]);
                    let which = if Some(pc) == memmove {
                        "memmove"
                    } else if Some(pc) == memcpy {
                        "memcpy"
                    } else {
                        "memset"
                    };
                    mem_caller = format!("{which} from {ret:#x} ({len} B) in {}", name_of(ret - 4));
                }
                name = mem_caller.clone();
            }
            *this.entry(name).or_default() += kb.cycle() - c;
            // returned from on_frame: SP above the entry SP and pc outside
            if kb.stack_pointer() > sp0
                && !(pc >= entry && pc < entry + size as u32)
                && (kb.pc() < entry || kb.pc() >= entry + size as u32)
                && !name_of(kb.pc()).contains("on_frame")
            {
                break;
            }
        }
        if kb.cycle() - start > worst {
            worst = kb.cycle() - start;
            worst_frame = this.clone();
        }
        for (n, c) in this {
            *per.entry(n).or_default() += c;
        }
        kb.run_until(stop);
    }
    let mut v: Vec<_> = per.into_iter().collect();
    v.sort_by_key(|e| std::cmp::Reverse(e.1));
    let total: u64 = v.iter().map(|e| e.1).sum();
    println!("total per frame {} worst {}", total / frames, worst);
    for (n, c) in v.iter().take(25) {
        println!("{:8} {}", c / frames, n);
    }
    let mut v: Vec<_> = worst_frame.into_iter().collect();
    v.sort_by_key(|e| std::cmp::Reverse(e.1));
    println!("the worst frame:");
    for (n, c) in v.iter().take(12) {
        println!("{c:8} {n}");
    }
}
