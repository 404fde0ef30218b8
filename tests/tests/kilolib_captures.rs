//! Test data recorded from kilolib itself (tests/data/kilolib, see its README): a kilolib
//! program's transmitted edges, checked against this project's model of kilolib's timing and
//! decoded by the firmware's receiver at random phases.

use integration_tests::firmware::{
    boot, build, default_elf, probe, repo_root, start_running, TICK_CYCLES,
};
use simavr_kilobot::waveform::{self, decode, frame_pulses};
use simavr_kilobot::{EepromImage, Kilobot, PinEdge};

/// The messages of the captures (data and type; the CRC is kilolib's, computed here too).
fn messages() -> Vec<[u8; 12]> {
    let text =
        std::fs::read_to_string(repo_root().join("tests/data/kilolib/messages.txt")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let b: Vec<u8> = l
                .split_whitespace()
                .map(|x| u8::from_str_radix(x, 16).unwrap())
                .collect();
            assert_eq!(b.len(), 10, "{l}");
            waveform::frame(b[..9].try_into().unwrap(), b[9])
        })
        .collect()
}

/// The captured edges, per message, cycles from its first rising edge.
fn captures() -> Vec<Vec<PinEdge>> {
    let text =
        std::fs::read_to_string(repo_root().join("tests/data/kilolib/tx-edges.csv")).unwrap();
    let mut out: Vec<Vec<PinEdge>> = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (m, cycle, pin, level): (usize, u64, &str, &str) =
            (f[0].parse().unwrap(), f[1].parse().unwrap(), f[2], f[3]);
        assert_eq!(pin, "PB0");
        if out.len() <= m {
            out.resize(m + 1, Vec::new());
        }
        out[m].push(PinEdge {
            cycle,
            port: 'B',
            pin: 0,
            high: level == "1",
        });
    }
    out
}

#[test]
fn kilolibs_transmitter_matches_this_projects_model_of_it_cycle_for_cycle() {
    let (msgs, caps) = (messages(), captures());
    assert!(msgs.len() >= 16);
    assert_eq!(caps.len(), msgs.len());
    for (i, (m, edges)) in msgs.iter().zip(&caps).enumerate() {
        let frames = decode(edges).unwrap_or_else(|e| panic!("message {i}: {e:?}"));
        assert_eq!(frames.len(), 1, "message {i}");
        assert_eq!(frames[0].bytes, *m, "message {i}");
        let rises: Vec<u64> = edges.iter().filter(|e| e.high).map(|e| e.cycle).collect();
        assert_eq!(rises, frame_pulses(m), "message {i}: rising edges");
        assert!(edges.iter().all(|e| e.high
            || edges
                .iter()
                .any(|r| r.high && r.cycle + waveform::PULSE_CYCLES == e.cycle)));
    }
}

/// A small deterministic generator (xorshift64) for the phases.
fn phases(seed: u64) -> impl FnMut() -> u64 {
    let mut x = seed;
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    }
}

#[test]
fn the_firmware_decodes_every_captured_kilolib_frame_at_50_random_phases() {
    let elf = default_elf();
    let (msgs, caps) = (messages(), captures());
    let mut next = phases(0x1234_5678_9ABC_DEF1);
    for (i, (m, edges)) in msgs.iter().zip(&caps).enumerate() {
        for phase in 0..50 {
            let mut kb = Kilobot::load(&elf, &EepromImage::calibrated(4)).unwrap();
            kb.run_ms(20);
            // Any phase against the tick clock (Timer0), idle robot.
            let start = kb.cycle() + 1_000 + next() % TICK_CYCLES;
            for e in edges {
                kb.drive_comparator(start + e.cycle, e.high);
            }
            let (slots, _) = kb.symbol("RX_SLOTS").unwrap();
            kb.watch_pc(0x7000);
            kb.watch_pc(0);
            let end = start + edges.last().unwrap().cycle;
            kb.run_until(end + 2_000);
            if m[9] == 0x80 {
                assert!(
                    kb.pc_reached(0x7000).is_some(),
                    "message {i}, phase {phase}: BOOT not taken"
                );
            } else {
                assert_eq!(
                    kb.read_data(slots, 12),
                    m.to_vec(),
                    "message {i}, phase {phase}"
                );
            }
        }
    }
}

/// Our transmitter against kilolib's directly: the `send-messages` build broadcasts the
/// messages of `messages.txt` one per transmit slot, and the edges of each (on PB0, cycles from
/// its first rising edge) equal kilolib's captured edges of the same message cycle for cycle.
#[test]
fn the_firmwares_transmitter_equals_kilolibs_capture_cycle_for_cycle() {
    let messages = repo_root().join("tests/data/kilolib/messages.txt");
    let elf = build(
        "send-messages",
        &[
            ("FIRMWARE_FEATURES", "send-messages"),
            ("QS_TX_MESSAGES", messages.to_str().unwrap()),
        ],
    );
    let caps = captures();
    let mut kb = boot(&elf, &EepromImage::calibrated(1).tx_mask(0b0000_0001));
    assert!(start_running(&mut kb), "RUN did not start the robot");
    // One message per 16-tick slot, and room for a late first one.
    kb.run_cycles((caps.len() as u64 + 2) * 16 * TICK_CYCLES);
    assert_eq!(probe(&kb).sent as usize, caps.len(), "messages sent");
    // Frames are a slot (16 ticks) apart, a frame's edges within 35,000 cycles.
    let mut frames: Vec<Vec<PinEdge>> = Vec::new();
    for e in kb.pin_edges('B', 0) {
        match frames.last_mut() {
            Some(f) if e.cycle - f.last().unwrap().cycle < 100_000 => f.push(e),
            _ => frames.push(vec![e]),
        }
    }
    assert_eq!(frames.len(), caps.len(), "frames on PB0");
    for (i, (ours, theirs)) in frames.iter().zip(&caps).enumerate() {
        let first = ours.iter().find(|e| e.high).expect("a rising edge").cycle;
        let relative: Vec<PinEdge> = ours
            .iter()
            .map(|e| PinEdge {
                cycle: e.cycle - first,
                ..*e
            })
            .collect();
        assert_eq!(relative.len(), theirs.len(), "message {i}: edge count");
        assert_eq!(&relative, theirs, "message {i}: edges");
    }
}

/// kilolib's receiver against our transmitter: `rx-decodes.csv` records what kilolib's
/// `kl_rx.c` decoded, in simavr, from the `send-messages` build broadcasting the messages of
/// `messages.txt` that kilolib hands to a program (types below 0x80; it acts on system messages
/// itself). Every one arrived, in order, each byte and the CRC as sent. This checks the recorded
/// capture (CI has no kilolib to run); that today's transmitter still sends those frames is the
/// `the_firmwares_transmitter_equals_kilolibs_capture_cycle_for_cycle`, so the two together hold our frames to kilolib's receiver.
#[test]
fn kilolibs_receiver_decoded_every_frame_of_ours_correctly() {
    let sent: Vec<[u8; 12]> = messages().into_iter().filter(|m| m[9] < 0x80).collect();
    assert!(sent.len() >= 9);
    let text =
        std::fs::read_to_string(repo_root().join("tests/data/kilolib/rx-decodes.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("message,bytes"));
    let decoded: Vec<[u8; 12]> = lines
        .enumerate()
        .map(|(i, l)| {
            let (index, bytes) = l.split_once(',').unwrap();
            assert_eq!(index.parse::<usize>().unwrap(), i);
            let b: Vec<u8> = bytes
                .split_whitespace()
                .map(|x| u8::from_str_radix(x, 16).unwrap())
                .collect();
            b.try_into().unwrap()
        })
        .collect();
    assert_eq!(decoded, sent);
}
