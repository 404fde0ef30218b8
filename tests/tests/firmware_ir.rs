//! IR between two simulated ATmega328Ps: robot A's IR LED waveform drives robot B's
//! comparator; B's behaviour gets the same message with a sane distance. Plus carrier sense.

use integration_tests::firmware::{
    boot, default_elf, probe, probe_frames_elf, start_running, TICK_CYCLES,
};
use qs_core::frame::QuorumMessage;
use simavr_kilobot::eeprom::TYPICAL_HIGH_GAIN;
use simavr_kilobot::waveform::decode;
use simavr_kilobot::{run_linked, EepromImage};

/// kilolib's estimate_distance for a high-gain reading below 700 (high-gain table only),
/// in floating point as kilolib computes it.
#[allow(clippy::needless_range_loop)] // kilolib's C loop, index for index
fn kilolib_distance_high_only(high: u16, table: &[u16; 14]) -> f64 {
    let mut index = 13;
    if high > table[0] {
        return 33.0;
    }
    for i in 1..14 {
        if high > table[i] {
            index = i;
            break;
        }
    }
    let slope = (table[index] as f64 - table[index - 1] as f64) / 0.5;
    let b = table[index] as f64 - slope * (index as f64 * 0.5);
    let d = ((high as f64 - b) * 10.0) as i32 / slope as i32;
    33.0 + d as f64
}

#[test]
fn loopback_a_frame_sent_by_one_robot_reaches_the_others_behaviour() {
    let elf = probe_frames_elf();
    let mut a = boot(&elf, &EepromImage::calibrated(1));
    let mut b = boot(&elf, &EepromImage::calibrated(2));
    // B's receiver sees A at this amplitude (ADC0 high gain, ADC1 low gain, mV = reading).
    let high = 400;
    b.set_adc_mv(0, high);
    b.set_adc_mv(1, 250);
    assert!(start_running(&mut a));
    assert!(start_running(&mut b));
    let until = a.cycle().max(b.cycle()) + 40 * TICK_CYCLES;
    let forwarded = run_linked(&mut a, &mut b, 0x01, until);
    assert!(forwarded > 0);

    let sent = decode(&a.pin_edges('B', 0)).expect("A's frames have the documented timing");
    assert!(sent.len() >= 2, "A sent {} frames", sent.len());
    let pa = probe(&a);
    let pb = probe(&b);
    // Every frame A finished was received by B (B's own sends happen with interrupts off, so
    // a frame of A overlapping one of B's is lost, as on a real robot).
    let expected = *QuorumMessage { committed: false }.encode().bytes();
    assert_eq!(sent[0].bytes, expected);
    assert!(pb.received >= 1, "B received nothing: {pb:?}");
    assert!(pb.received as usize <= sent.len());
    assert_eq!(pb.last_frame, expected, "B's behaviour got another message");
    assert_eq!(pb.dropped, 0);
    assert_eq!(
        pb.last_high_gain,
        u16::try_from(high).unwrap(),
        "ADC capture of the high gain"
    );
    let want = kilolib_distance_high_only(high as u16, &TYPICAL_HIGH_GAIN);
    assert_eq!(f64::from(pb.last_distance), want, "distance");
    assert!(
        (60..=80).contains(&pb.last_distance),
        "3.7 cm between sensors + 33 mm body"
    );
    assert_eq!(pa.sent as usize, sent.len());
}

#[test]
fn carrier_sense_aborts_the_send_when_the_channel_is_busy() {
    let elf = default_elf();
    let mut kb = boot(&elf, &EepromImage::calibrated(9));
    assert!(start_running(&mut kb));
    // Wait for the first frame to learn the phase of the schedule.
    let t0 = kb.cycle();
    while kb.pin_edges('B', 0).is_empty() && kb.cycle() < t0 + 20 * TICK_CYCLES {
        kb.run_cycles(10_000);
    }
    let first = kb.pin_edges('B', 0)[0].cycle;
    kb.run_until(first + 100_000);
    assert_eq!(decode(&kb.pin_edges('B', 0)).unwrap().len(), 1);
    // Hold the comparator high from just before the next attempt (16 ticks later) for 1 ms.
    let next = first + 16 * TICK_CYCLES;
    kb.drive_comparator(next - 40_000, true);
    kb.drive_comparator(next + 8_000, false);
    kb.run_until(next + 20_000);
    let p = probe(&kb);
    assert!(p.busy >= 1, "no busy channel seen: {p:?}");
    // The aborted attempt left just its leading pulse: one 9-cycle pulse, then nothing.
    let after: Vec<_> = kb
        .pin_edges('B', 0)
        .into_iter()
        .filter(|e| e.cycle > first + 100_000)
        .collect();
    assert!(!after.is_empty(), "the attempt did not start");
    assert!(
        after.len() <= 2 * p.busy as usize,
        "more than leading pulses: {after:?}"
    );
    assert_eq!(after[1].cycle - after[0].cycle, 9);
    // The retry comes within the next tick and goes out whole.
    kb.run_until(next + 3 * TICK_CYCLES);
    let frames = decode(
        &kb.pin_edges('B', 0)
            .into_iter()
            .filter(|e| e.cycle > next + 8_000)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    assert_eq!(frames.len(), 1, "retry after back-off");
    assert!(frames[0].start < next + 2 * TICK_CYCLES + 8_000);
    assert_eq!(probe(&kb).sent, 2);
}

/// Cycle of the first rising edge of robot `uid`'s first broadcast (the run is deterministic).
fn first_send(uid: u16) -> u64 {
    let mut kb = boot(&default_elf(), &EepromImage::calibrated(uid));
    assert!(start_running(&mut kb));
    let t0 = kb.cycle();
    while kb.pin_edges('B', 0).is_empty() && kb.cycle() < t0 + 20 * TICK_CYCLES {
        kb.run_cycles(5_000);
    }
    kb.pin_edges('B', 0)[0].cycle
}

#[test]
fn carrier_sense_window_is_533_to_2405_cycles_after_the_first_pulse() {
    let uid = 11;
    let t = first_send(uid);
    // The same run again, with the comparator high for 12 cycles at `offset` after the first
    // pulse: busy only inside the polling window (ACO follows AIN0 one cycle later).
    for (offset, busy) in [
        (480u64, false),
        (530, true),
        (1500, true),
        (2390, true),
        (2440, false),
    ] {
        let mut kb = boot(&default_elf(), &EepromImage::calibrated(uid));
        assert!(start_running(&mut kb));
        kb.drive_comparator(t + offset, true);
        kb.drive_comparator(t + offset + 12, false);
        kb.run_until(t + 40_000);
        assert_eq!(
            kb.pin_edges('B', 0)[0].cycle,
            t,
            "the run is not deterministic"
        );
        let p = probe(&kb);
        assert_eq!(p.busy == 1, busy, "pulse at +{offset}: {p:?}");
        assert_eq!(p.sent == 1, !busy, "pulse at +{offset}: {p:?}");
    }
}

/// kilolib's estimate_distance, in double precision as kilolib runs it.
#[allow(clippy::needless_range_loop)] // kilolib's C loop, index for index
fn kilolib_estimate(high: i32, low: i32, th: &[u16; 14], tl: &[u16; 14]) -> i32 {
    let one = |amp: i32, t: &[u16; 14], index_default: usize, beyond: Option<i32>| -> i32 {
        if amp > t[0] as i32 {
            return 0;
        }
        let mut index = index_default;
        for i in 1..14 {
            if amp > t[i] as i32 {
                index = i;
                break;
            }
        }
        if index == 255 {
            return beyond.unwrap();
        }
        let slope = (t[index] as f64 - t[index - 1] as f64) / 0.5;
        let b = t[index] as f64 - slope * (index as f64 * 0.5);
        let b = (amp as f64 - b) * 10.0;
        (b as i32 / slope as i32).clamp(0, 255)
    };
    let dist_high = if high < 900 {
        one(high, th, 13, None)
    } else {
        255
    };
    let dist_low = if high > 700 {
        one(low, tl, 255, Some(90))
    } else {
        255
    };
    if dist_low != 255 {
        if dist_high != 255 {
            33 + ((dist_high as f64 * (900.0 - high as f64)
                + dist_low as f64 * (high as f64 - 700.0))
                / 200.0) as i32
        } else {
            33 + dist_low
        }
    } else {
        33 + dist_high
    }
}

#[test]
fn distance_estimates_match_kilolib_over_both_gains() {
    use simavr_kilobot::eeprom::TYPICAL_LOW_GAIN;
    let mut kb = boot(&probe_frames_elf(), &EepromImage::calibrated(12));
    assert!(start_running(&mut kb));
    let frame = *QuorumMessage { committed: true }.encode().bytes();
    // High gain only (< 700), blended (700..900), low gain only (>= 900), beyond the low table.
    let cases = [
        (1010, 300),
        (850, 300),
        (555, 100),
        (181, 50),
        (690, 200),
        (720, 640),
        (800, 500),
        (899, 455),
        (900, 455),
        (1000, 600),
        (1010, 100),
    ];
    for (high, low) in cases {
        kb.set_adc_mv(0, high);
        kb.set_adc_mv(1, low);
        let before = probe(&kb).received;
        for _ in 0..4 {
            let end = kb.inject_frame_now(&frame);
            kb.run_until(end + 30_000);
            if probe(&kb).received > before {
                break;
            }
        }
        let p = probe(&kb);
        assert_eq!(
            p.received,
            before + 1,
            "frame at ({high}, {low}) not received"
        );
        assert_eq!(
            (p.last_high_gain, p.last_low_gain),
            (high as u16, low as u16)
        );
        let want = kilolib_estimate(
            high as i32,
            low as i32,
            &TYPICAL_HIGH_GAIN,
            &TYPICAL_LOW_GAIN,
        );
        assert_eq!(
            i32::from(p.last_distance),
            want,
            "distance at ({high}, {low})"
        );
    }
}
