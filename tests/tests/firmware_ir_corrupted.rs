//! Corrupted IR into the firmware (simavr): 10,000 quorum frames with random bit flips,
//! truncations, extra pulses and missing pulses reach the comparator of a running robot. None
//! may reach the behaviour, every one must be dropped and counted (after 12 bytes by the CRC
//! check, before them by the receive interrupt's loss counters: framing, timeout, collision), and
//! the robot (the whole `ROBOT` static: buffer, generators, walk, schedule, counters) must end
//! byte for byte as in a clean run of the same length that received nothing.
//!
//! The frames go in the middle of kilo-ticks, away from the robot's own sends at the start of
//! a tick, so carrier sense never sees them and both runs keep the same transmit schedule
//! (checked: the same sends, no busy channel).

use std::time::Instant;

use integration_tests::firmware::{boot, default_elf, probe, start_running, TICK_CYCLES};
use qs_core::frame::QuorumMessage;
use simavr_kilobot::waveform::{frame_pulses, FIRST_BYTE, FRAME_CYCLES, PULSE_CYCLES, SLOT_CYCLES};
use simavr_kilobot::{EepromImage, Kilobot};

const FRAMES: usize = 10_000;
/// Frames per kilo-tick, each in its own window of `WINDOW` cycles from `FIRST_OFFSET` after
/// the tick: 4 x 45,000 cycles end at 230,000 of the tick's 262,144, and the robot's own sends
/// (checked) fall outside. The gaps (> 11 bit periods) keep a truncated frame from merging
/// with the next.
const PER_TICK: usize = 4;
const FIRST_OFFSET: u64 = 50_000;
const WINDOW: u64 = 45_000;

/// xorshift64*, so the corruptions are the same on every run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// How a frame is damaged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Damage {
    /// 1 to 3 data bits inverted (a data pulse added or removed): 12 bytes still arrive.
    BitFlips,
    /// The frame stops after some pulse.
    Truncated,
    /// 1 or 2 pulses added in the 12 bytes where the frame has none (data bits set).
    ExtraPulses,
    /// 1 or 2 pulses removed, framing pulses included.
    MissingPulses,
}

/// The rising-edge offsets of a damaged copy of `bytes`.
fn damaged(bytes: &[u8; 12], damage: Damage, rng: &mut Rng) -> Vec<u64> {
    let mut rises = frame_pulses(bytes);
    match damage {
        Damage::BitFlips => {
            let mut b = *bytes;
            let flips = 1 + rng.below(3);
            let mut done = Vec::new();
            while (done.len() as u64) < flips {
                let bit = rng.below(96);
                if !done.contains(&bit) {
                    done.push(bit);
                    b[(bit / 8) as usize] ^= 1 << (bit % 8);
                }
            }
            rises = frame_pulses(&b);
        }
        Damage::Truncated => {
            let keep = 1 + rng.below(rises.len() as u64 - 1) as usize;
            rises.truncate(keep);
        }
        Damage::ExtraPulses => {
            // Each extra pulse in the 12 bytes, at least 300 cycles from every other pulse: so
            // it lands in a bit window of the receiver (269 cycles) that had no pulse and
            // changes what is decoded. Closer pulses need not be damage: a second pulse in a
            // window that has one sets no new bit, and one 227 cycles after another was seen
            // to go unnoticed (the frame then arrives as sent, CRC valid). Not in the leading
            // byte either: the receiver is blind there while it measures the amplitude
            // (kilolib's design), so a pulse there may change nothing at all.
            let extra = 1 + rng.below(2);
            let mut added = 0;
            while added < extra {
                let at = FIRST_BYTE + rng.below(FRAME_CYCLES - PULSE_CYCLES - FIRST_BYTE);
                if rises.iter().all(|&r| r.abs_diff(at) >= 300) {
                    rises.push(at);
                    added += 1;
                }
            }
            rises.sort_unstable();
        }
        Damage::MissingPulses => {
            for _ in 0..1 + rng.below(2) {
                let i = rng.below(rises.len() as u64) as usize;
                rises.remove(i);
            }
        }
    }
    rises
}

/// The robot's `ROBOT` static (its name is mangled).
fn robot_bytes(kb: &Kilobot, name: &str) -> Vec<u8> {
    kb.read_symbol(name).expect("ROBOT symbol")
}

/// A running robot and the cycle of a kilo-tick boundary after it started.
fn running_robot(elf: &std::path::Path) -> (Kilobot, u64) {
    let mut kb = boot(elf, &EepromImage::calibrated(5));
    assert!(start_running(&mut kb));
    let ticks = probe(&kb).ticks;
    while probe(&kb).ticks == ticks {
        kb.run_cycles(200);
    }
    let boundary = kb.cycle();
    (kb, boundary)
}

#[test]
fn corrupted_frames_are_dropped_and_change_nothing() {
    let elf = default_elf();
    let names = simavr_kilobot::symbol_names(&elf).unwrap();
    let robot_symbol = names
        .iter()
        .find(|n| n.contains("5ROBOT"))
        .expect("a ROBOT static")
        .clone();
    let t0 = Instant::now();

    let (mut hit, start) = running_robot(&elf);
    let before = probe(&hit);
    let robot_before = robot_bytes(&hit, &robot_symbol);
    let mut rng = Rng(0x1c0d_e5ee_d000_0016);
    let frame = *QuorumMessage { committed: true }.encode().bytes();
    let kinds = [
        Damage::BitFlips,
        Damage::Truncated,
        Damage::ExtraPulses,
        Damage::MissingPulses,
    ];
    // Per damage: frames sent, frames dropped after 12 bytes (CRC), frames the receive
    // interrupt discarded before 12 bytes.
    let mut tally = [(0u32, 0u32, 0u32); 4];
    let (mut last_counts, mut last_damage, mut last_rises) =
        ((before.dropped, before.received), None, Vec::new());
    let mut prev_probe = before;
    for i in 0..FRAMES {
        let damage_index = rng.below(4) as usize;
        let damage = kinds[damage_index];
        let tick = 1 + (i / PER_TICK) as u64;
        let at = start + tick * TICK_CYCLES + FIRST_OFFSET + (i % PER_TICK) as u64 * WINDOW;
        // The robot is before this frame's window: nothing of it is on the comparator yet.
        hit.run_until(at - 10);
        let now_probe = probe(&hit);
        let (dropped, received) = (now_probe.dropped, now_probe.received);
        assert_eq!(
            (dropped, received),
            last_counts,
            "frame {} ({:?}) was handed on late; pulses {:?}",
            i.wrapping_sub(1),
            last_damage,
            last_rises
        );
        let rises = damaged(&frame, damage, &mut rng);
        for &rise in &rises {
            hit.drive_comparator(at + rise, true);
            hit.drive_comparator(at + rise + PULSE_CYCLES, false);
        }
        // The frame and the receiver's timeout (11 bit periods), then the main loop.
        hit.run_until(at + FRAME_CYCLES + 12 * SLOT_CYCLES + 4_000);
        let p = probe(&hit);
        assert_eq!(
            p.received, received,
            "frame {i} ({damage:?}) reached the behaviour as {:02x?}; pulses {rises:?}",
            p.last_frame
        );
        let counted = p.dropped - dropped;
        assert!(
            counted <= 1,
            "frame {i} ({damage:?}) counted {counted} times"
        );
        if damage == Damage::BitFlips {
            assert_eq!(
                counted, 1,
                "frame {i}: 12 bytes with a bad CRC were not counted as dropped"
            );
        }
        // A frame the receive interrupt discards before 12 bytes is counted there: a framing
        // error, a timeout or a collision.
        let receiver_losses = |q: &qs_core::abi::Probe| {
            u32::from(q.framing) + u32::from(q.timeouts) + u32::from(q.collisions)
        };
        let lost_in_receiver = receiver_losses(&p) - receiver_losses(&prev_probe);
        assert!(
            counted == 1 || lost_in_receiver >= 1,
            "frame {i} ({damage:?}) vanished uncounted; pulses {rises:?}"
        );
        prev_probe = p;
        last_counts = (p.dropped, p.received);
        last_damage = Some(damage);
        last_rises = rises;
        let t = &mut tally[damage_index];
        t.0 += 1;
        t.1 += u32::from(counted);
        t.2 += 1 - u32::from(counted);
    }
    let ticks = (FRAMES / PER_TICK) as u64 + 2;
    let end = start + ticks * TICK_CYCLES + TICK_CYCLES / 2;
    hit.run_until(end);
    let after = probe(&hit);

    let (mut clean, clean_start) = running_robot(&elf);
    assert_eq!(clean_start, start, "the two runs do not start alike");
    assert_eq!(robot_bytes(&clean, &robot_symbol), robot_before);
    clean.run_until(end);
    let reference = probe(&clean);

    println!(
        "{FRAMES} corrupted frames over {ticks} kilo-ticks ({:.1} s robot time) in {:.1} s wall",
        (end - start) as f64 / 8e6,
        t0.elapsed().as_secs_f64()
    );
    for (kind, (sent, crc, discarded)) in kinds.iter().zip(tally) {
        println!("  {kind:?}: {sent} sent, {crc} dropped and counted after 12 bytes (bad CRC), {discarded} discarded and counted by the receive interrupt before 12 bytes");
    }
    println!(
        "  robot: {} sends, {} busy; clean run: {} sends, {} busy",
        after.sent, after.busy, reference.sent, reference.busy
    );
    assert_eq!(
        after.dropped - before.dropped,
        tally.iter().map(|t| t.1).sum::<u32>() as u16
    );
    assert!(
        tally.iter().all(|t| t.0 > 2_000),
        "every kind of damage is tried often"
    );
    assert_eq!((after.received, after.overruns), (before.received, 0));
    assert_eq!(
        after.last_frame, before.last_frame,
        "a corrupted frame was handed on"
    );
    assert_eq!(
        (after.ticks, after.state),
        (reference.ticks, reference.state)
    );
    assert_eq!(
        (after.sent, after.busy),
        (reference.sent, reference.busy),
        "the frames disturbed the transmit schedule"
    );
    // One send per 16 ticks, each outside the windows of the injected frames.
    assert!(
        u64::from(after.sent) * 16 + 32 >= ticks,
        "{} sends in {ticks} ticks",
        after.sent
    );
    let windows = FIRST_OFFSET - 1_000..FIRST_OFFSET + PER_TICK as u64 * WINDOW;
    for e in hit.pin_edges('B', 0) {
        let in_tick = (e.cycle - start) % TICK_CYCLES;
        assert!(
            !windows.contains(&in_tick),
            "the robot sent at {in_tick} cycles into a tick, inside the injection windows"
        );
    }
    let (a, b) = (
        robot_bytes(&hit, &robot_symbol),
        robot_bytes(&clean, &robot_symbol),
    );
    let differing: Vec<usize> = (0..a.len()).filter(|&i| a[i] != b[i]).collect();
    // Apart from its counters: the one field allowed to differ is the behaviour's bad-CRC count
    // (the frames of a robot type that reached it; the runtime drops the others itself). It is
    // a u16 that is 0 in the clean run and at most the probe's drop count here.
    let dropped_total = u32::from(after.dropped - before.dropped);
    // Every differing byte lies in one u16 (starting at `at`), 0 in the clean run and a count
    // the probe's drops cover here.
    let is_counter = |at: usize| {
        let v = |x: &[u8]| u32::from(u16::from_le_bytes([x[at], x[at + 1]]));
        differing.iter().all(|&i| i == at || i == at + 1)
            && v(&b) == 0
            && v(&a) > 0
            && v(&a) <= dropped_total
    };
    let counter_only = match differing.first() {
        None => true,
        Some(&first) => {
            (first.saturating_sub(1)..=first).any(|at| at + 1 < a.len() && is_counter(at))
        }
    };
    assert!(counter_only, "the robot's state differs from the clean run's beyond its bad-CRC counter, at bytes {differing:?} of {}", a.len());

    // The comparison has power: one intact frame, and the robot is no longer the clean one.
    let done = hit.inject_frame_now(&frame) + 60_000;
    hit.run_until(done);
    clean.run_until(done);
    assert_eq!(probe(&hit).received, after.received + 1);
    assert_ne!(
        robot_bytes(&hit, &robot_symbol),
        robot_bytes(&clean, &robot_symbol)
    );
}
