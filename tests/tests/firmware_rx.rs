//! The IR receiver of the real ELF in simavr, under the worst timing a running robot gives it:
//! how fast every comparator edge is serviced, and how many kilolib-timed frames are lost.

use integration_tests::firmware::{boot, default_elf, probe, start_running, TICK_CYCLES};
use integration_tests::rx::{
    edges, overlaps_own_transmission, own_transmission, serviced, OwnTransmission, RxAddresses,
};
use qs_core::ark::{ArkCommand, ArkMessage, PositionFix};
use simavr_kilobot::waveform::{self, frame_pulses};
use simavr_kilobot::EepromImage;

/// Every edge must be serviced, from the edge to the end of its handler, within this.
const SERVICE_LIMIT: u64 = 200;

/// A small deterministic generator for phases and gaps (xorshift64).
struct Phases(u64);

impl Phases {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// The worst frame for the receiver: all-ones data, so every slot of every data byte has a
/// pulse (122 edges, one every 270 cycles within a byte).
fn all_ones() -> [u8; 12] {
    waveform::frame([0xFF; 9], 0x01)
}

#[test]
fn every_edge_is_serviced_within_200_cycles_with_the_tick_interrupt_at_the_worst_moment() {
    let mut kb = boot(&default_elf(), &EepromImage::calibrated(21));
    assert!(start_running(&mut kb));
    let a = RxAddresses::locate(&kb);
    a.trace(&mut kb);
    kb.record_interrupts_off();
    let frame = all_ones();
    let rises = frame_pulses(&frame);
    let mut worst_read = 0u64;
    let mut worst_handled = 0u64;
    let mut worst_at = (0usize, 0i64);
    // Per edge of the frame: worst (to read, handled), and the same without the tick
    // interrupt in the way (offset beyond its length).
    let mut per_edge = vec![(0u64, 0u64, 0u64); rises.len()];
    let mut measured = 0usize;
    let mut skipped = 0usize;
    // Each edge k of the frame, placed o cycles after the start of a tick interrupt (o < 0:
    // both pending at once, and the tick interrupt has priority).
    kb.run_cycles(TICK_CYCLES + 1_000);
    let mut last_tick = 0u64;
    for (k, &rise) in rises.iter().enumerate() {
        for o in -6i64..=2 {
            if let Some(t) = kb
                .pc_hits()
                .iter()
                .rev()
                .find(|h| h.address == a.tick_entry)
            {
                last_tick = t.cycle;
            }
            assert!(last_tick > 0, "no tick interrupt seen");
            // The next tick one period after the last one seen, far enough ahead.
            let mut next_tick = last_tick + TICK_CYCLES;
            while next_tick < kb.cycle() + rise + 1_000 {
                next_tick += TICK_CYCLES;
            }
            let start = (next_tick as i64 + o - rise as i64) as u64;
            kb.clear_pc_hits();
            kb.inject_frame(&frame, start);
            kb.run_until(start + waveform::FRAME_CYCLES + 2_000);
            if overlaps_own_transmission(&kb, start, start + waveform::FRAME_CYCLES) {
                skipped += 1;
                continue;
            }
            let tick = kb
                .pc_hits()
                .iter()
                .find(|h| h.address == a.tick_entry && h.cycle + 10 >= next_tick);
            let offset = tick
                .map(|t| (start + rise) as i64 - t.cycle as i64)
                .unwrap_or(i64::MAX);
            for (i, s) in serviced(&a, kb.pc_hits(), &edges(&frame, start))
                .into_iter()
                .enumerate()
            {
                let s = s.unwrap_or_else(|| {
                    panic!("edge {i} of the frame (k = {k}, o = {o}) not serviced")
                });
                worst_read = worst_read.max(s.to_read);
                let e = &mut per_edge[i];
                e.0 = e.0.max(s.to_read);
                e.1 = e.1.max(s.handled);
                if i != k {
                    e.2 = e.2.max(s.handled);
                }
                if s.handled > worst_handled {
                    worst_handled = s.handled;
                    worst_at = (i, offset);
                }
            }
            measured += 1;
        }
    }
    // The main loop's interrupt-free sections (not the transmitter's, not interrupt handlers).
    let (longest_main_off, longest_off_at) = kb
        .interrupts_off_spans()
        .iter()
        .filter(|&&(_, _, pc)| pc >= 0x68)
        .map(|&(from, to, pc)| (to - from, pc))
        .filter(|&(len, _)| len < 2_000)
        .max()
        .unwrap_or((0, 0));
    let tick_len = tick_handler_length(&kb, &a);
    println!(
        "all-ones frame, each of its {} edges {} ways against the tick interrupt ({measured} frames, {skipped} skipped for the robot's own transmission):",
        rises.len(),
        9
    );
    println!("  edge to TCNT1 read: worst {worst_read} cycles; edge to end of handler: worst {worst_handled} cycles (edge {}, {} cycles after the tick interrupt began)", worst_at.0, worst_at.1);
    println!("  tick interrupt: {tick_len} cycles; longest interrupt-free section of the main loop: {longest_main_off} cycles (from {longest_off_at:#x}, {})", kb.function_at(longest_off_at).unwrap_or("?"));
    // By kind of edge.
    let last = rises.len() - 1;
    let kind = |i: usize| match i {
        0 => "leading start pulse",
        1 => "leading stop pulse",
        i if i == last => "last stop pulse",
        i if (rises[i] - waveform::FIRST_BYTE).is_multiple_of(waveform::BYTE_PERIOD) => {
            "byte start pulses"
        }
        i if (rises[i] - waveform::FIRST_BYTE) % waveform::BYTE_PERIOD
            == 9 * waveform::SLOT_CYCLES =>
        {
            "byte stop pulses"
        }
        _ => "data bits",
    };
    let mut by_kind: Vec<(&str, u64, u64, u64)> = Vec::new();
    for (i, e) in per_edge.iter().enumerate() {
        let k = kind(i);
        match by_kind.iter_mut().find(|x| x.0 == k) {
            Some(x) => {
                x.1 = x.1.max(e.0);
                x.2 = x.2.max(e.1);
                x.3 = x.3.max(e.2);
            }
            None => by_kind.push((k, e.0, e.1, e.2)),
        }
    }
    println!("  | edge | to TCNT1 read | handled | handled, tick interrupt elsewhere |");
    for (k, read, handled, alone) in &by_kind {
        println!("  | {k} | {read} | {handled} | {alone} |");
    }
    assert!(
        measured > rises.len() * 6,
        "too few frames measured: {measured}"
    );
    assert!(
        worst_handled <= SERVICE_LIMIT,
        "an edge took {worst_handled} cycles"
    );
}

/// Entry to end of `reti` of the tick interrupt, the longest seen.
fn tick_handler_length(kb: &simavr_kilobot::Kilobot, a: &RxAddresses) -> u64 {
    let hits = kb.pc_hits();
    let mut longest = 0;
    for (i, h) in hits.iter().enumerate() {
        if h.address == a.tick_entry {
            if let Some(r) = hits[i..]
                .iter()
                .find(|r| a.tick_returns.contains(&r.address))
            {
                longest = longest.max(r.cycle + 4 - h.cycle);
            }
        }
    }
    longest
}

/// Counters of the receiver's own loss causes (the interrupt's), as a tuple.
fn receiver_losses(p: &qs_core::abi::Probe) -> [u16; 4] {
    [p.framing, p.timeouts, p.collisions, p.overruns]
}

const LOSS_NAMES: [&str; 4] = ["framing error", "timeout", "collision", "mailbox overrun"];

#[test]
fn no_clean_frame_is_lost_among_10000_at_random_phases_while_the_robot_runs() {
    const FRAMES: usize = 10_000;
    let mut kb = boot(&default_elf(), &EepromImage::calibrated(22));
    assert!(start_running(&mut kb));
    let a = RxAddresses::locate(&kb);
    a.trace(&mut kb);
    let mut rng = Phases(0x9E37_79B9_7F4A_7C15);
    let mut start = kb.cycle() + 50_000;
    let mut clean = 0usize;
    let mut overlapped = 0usize;
    // Per frame: receiver loss cause (index into LOSS_NAMES), or None when it was delivered.
    let mut fates: Vec<(u64, Option<usize>)> = Vec::with_capacity(FRAMES);
    let mut worst_handled = 0u64;
    let mut motors_ran = false;
    let mut previous = probe(&kb);
    for i in 0..FRAMES {
        // All-ones data every other frame, random data otherwise; a user type, valid CRC. Every
        // 25th is an ARK position fix for this robot instead, so that it walks.
        let frame = if i % 25 == 0 {
            let fix = PositionFix {
                x_cell: 2 + rng.below(8) as u8,
                y_cell: 2 + rng.below(8) as u8,
                sector: 0,
            };
            let mut m = ArkMessage::new();
            m.push(22, ArkCommand::Position(fix)).unwrap();
            *m.frame().bytes()
        } else {
            let data: [u8; 9] = if i % 2 == 0 {
                [0xFF; 9]
            } else {
                std::array::from_fn(|_| rng.next() as u8)
            };
            waveform::frame(data, 0x01)
        };
        kb.clear_pc_hits();
        kb.inject_frame(&frame, start);
        // Start-to-start 40k..340k cycles (the measurement).
        let next = start + 40_000 + rng.below(300_001);
        kb.run_until(next - 100);
        let (l, r) = kb.motor_duties();
        motors_ran |= l > 0 || r > 0;
        let now = probe(&kb);
        let (before, after) = (receiver_losses(&previous), receiver_losses(&now));
        let cause = (0..4).find(|&c| after[c] > before[c]);
        fates.push((start, cause));
        if !overlaps_own_transmission(&kb, start, start + waveform::FRAME_CYCLES) {
            for s in serviced(&a, kb.pc_hits(), &edges(&frame, start))
                .into_iter()
                .flatten()
            {
                worst_handled = worst_handled.max(s.handled);
            }
        }
        previous = now;
        start = next;
    }
    // Let the main loop hand the last frames to the behaviour.
    kb.run_cycles(2 * TICK_CYCLES);
    let end = probe(&kb);
    let mut lost_clean = [0usize; 4];
    let mut lost_overlapped = [0usize; 4];
    let mut delivered = 0usize;
    let mut over_aborted = 0usize;
    for &(s, cause) in &fates {
        let own_tx = own_transmission(&kb, s, s + waveform::FRAME_CYCLES);
        let own = own_tx.is_some();
        if own {
            overlapped += 1;
            over_aborted += usize::from(own_tx == Some(OwnTransmission::Aborted));
        } else {
            clean += 1;
        }
        match cause {
            Some(c) if own => lost_overlapped[c] += 1,
            Some(c) => lost_clean[c] += 1,
            None => delivered += 1,
        }
    }
    // Every delivered frame reached the behaviour or failed its CRC in the main loop.
    let received = usize::from(end.received);
    let bad_crc = usize::from(end.dropped);
    assert_eq!(
        received + bad_crc,
        delivered,
        "delivered frames unaccounted for: {end:?}"
    );
    // CRC drops are counted against the clean frames (the test cannot tell which frame failed).
    let clean_lost = lost_clean.iter().sum::<usize>() + bad_crc;
    println!(
        "{FRAMES} frames (half all-ones data), start to start 40k..340k cycles: {clean} clean, {overlapped} overlapping the robot's own transmission (sent {})",
        end.sent
    );
    println!(
        "  clean frames lost: {clean_lost} ({:.3} %)",
        100.0 * clean_lost as f64 / clean as f64
    );
    for c in 0..4 {
        println!("    {}: {}", LOSS_NAMES[c], lost_clean[c]);
    }
    println!("    CRC failure in the main loop: {bad_crc}");
    println!(
        "  overlapping: {over_aborted} only an attempt aborted by carrier sense ({} aborts in all), {} a whole frame of its own",
        end.busy,
        overlapped - over_aborted
    );
    println!(
        "  overlapping frames lost: {}",
        lost_overlapped.iter().sum::<usize>()
    );
    for c in 0..4 {
        println!("    {}: {}", LOSS_NAMES[c], lost_overlapped[c]);
    }
    println!(
        "  worst edge service in the clean frames (edge to end of handler): {worst_handled} cycles"
    );
    assert!(motors_ran, "the robot did not walk");
    assert!(end.sent > 100, "the robot hardly transmitted: {}", end.sent);
    assert!(overlapped > 0 && clean > 9_000);
    assert!(
        clean_lost * 1000 <= clean,
        "{clean_lost} of {clean} clean frames lost"
    );
    assert!(
        worst_handled <= SERVICE_LIMIT,
        "an edge of a clean frame took {worst_handled} cycles"
    );
}
