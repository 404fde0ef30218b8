//! Overhead-controller system messages on the real ELF, and frames that must be dropped.

use integration_tests::firmware::{
    boot, default_elf, probe, probe_frames_elf, start_running, TICK_CYCLES,
};
use qs_core::abi::state;
use simavr_kilobot::waveform::{self, ohc};
use simavr_kilobot::EepromImage;

const BOOT: u8 = 0x80;
const RESET: u8 = 0x83;
const SLEEP: u8 = 0x84;
const WAKEUP: u8 = 0x85;
const VOLTAGE: u8 = 0x87;
const RUN: u8 = 0x88;
const CALIB: u8 = 0x8A;

#[test]
fn boot_jumps_to_the_bootloader() {
    let mut kb = boot(&default_elf(), &EepromImage::calibrated(1));
    assert!(start_running(&mut kb));
    kb.watch_pc(0x7000);
    // A running robot may be sending when a frame comes (interrupts off): the OHC repeats.
    let mut tries = 0;
    while kb.pc_reached(0x7000).is_none() && tries < 5 {
        let end = kb.inject_frame_now(&ohc(BOOT, [0; 9]));
        kb.run_until(end + 50_000);
        if let Some(at) = kb.pc_reached(0x7000) {
            assert!(
                at > end - waveform::FRAME_CYCLES / 10 && at < end + 50_000,
                "jumped at {at}, frame ended {end}"
            );
        }
        tries += 1;
    }
    assert!(kb.pc_reached(0x7000).is_some(), "no jump to 0x7000");
    // Interrupts off (the bootloader sets up its own), Timer0 interrupt off, motors released.
    assert!(!kb.interrupts_enabled(), "I flag");
    assert_eq!(kb.data_byte(0x6E), 0, "TIMSK0");
    assert_eq!(kb.motor_pwm(), (None, None));
}

#[test]
fn reset_restarts_the_firmware() {
    let mut kb = boot(&default_elf(), &EepromImage::calibrated(2));
    assert!(start_running(&mut kb));
    kb.run_cycles(20 * TICK_CYCLES);
    assert!(probe(&kb).sent >= 1);
    kb.watch_pc(0);
    for _ in 0..5 {
        if kb.pc_reached(0).is_some() {
            break;
        }
        let end = kb.inject_frame_now(&ohc(RESET, [0; 9]));
        kb.run_until(end + 50_000);
    }
    assert!(kb.pc_reached(0).is_some(), "no jump to 0");
    // Back from the start: fresh state, idle, nothing sent any more.
    let reset_at = kb.cycle();
    kb.run_cycles(40 * TICK_CYCLES);
    let p = probe(&kb);
    assert_eq!(p.state, state::IDLE);
    assert_eq!(p.sent, 0, "counters restarted");
    assert!(p.ticks <= 41, "tick clock restarted: {}", p.ticks);
    assert!(kb.pin_edges('B', 0).iter().all(|e| e.cycle < reset_at));
    // And it still takes a RUN.
    assert!(start_running(&mut kb));
}

#[test]
fn corrupted_frames_are_dropped() {
    let mut kb = boot(&probe_frames_elf(), &EepromImage::calibrated(3));
    // RUN with one data bit flipped: CRC mismatch, dropped, the robot stays idle.
    let mut bad = ohc(RUN, [0; 9]);
    bad[4] ^= 0x10;
    let end = kb.inject_frame_now(&bad);
    kb.run_until(end + 100_000);
    let p = probe(&kb);
    assert_eq!(p.state, state::IDLE);
    assert_eq!(p.dropped, 1);
    assert_eq!(p.last_system, 0);
    // A collision (a pulse between the two leading pulses) is not even decoded.
    let start = kb.cycle() + 100;
    kb.inject_frame(&ohc(RUN, [0; 9]), start);
    kb.drive_comparator(start + 1200, true);
    kb.drive_comparator(start + 1209, false);
    kb.run_until(start + waveform::FRAME_CYCLES + 100_000);
    let p = probe(&kb);
    assert_eq!(p.state, state::IDLE);
    assert_eq!(p.dropped, 1);
    // A user frame with a bad CRC while running never reaches the behaviour.
    assert!(start_running(&mut kb));
    let mut user = waveform::frame([1, 0, 0, 0, 0, 0, 0, 0, 0], 0x02);
    user[11] ^= 0x01;
    let end = kb.inject_frame_now(&user);
    kb.run_until(end + 50_000);
    let p = probe(&kb);
    assert_eq!(p.received, 0);
    assert_eq!(p.dropped, 2);
    // The intact frame does.
    user[11] ^= 0x01;
    let end = kb.inject_frame_now(&user);
    kb.run_until(end + 50_000);
    let p = probe(&kb);
    assert_eq!(p.received, 1);
    assert_eq!(p.last_frame, user);
}

#[test]
fn sleep_wakeup_voltage_and_run_states() {
    let mut kb = boot(&default_elf(), &EepromImage::calibrated(4));
    kb.set_adc_mv(6, 700); // battery reading above 682: green
    let end = kb.inject_frame_now(&ohc(VOLTAGE, [0; 9]));
    kb.run_until(end + 2 * TICK_CYCLES); // one reading a tick
    assert_eq!(probe(&kb).state, state::BATTERY);
    assert_eq!(kb.led(), (0, 3, 0));
    kb.set_adc_mv(6, 600); // below 614: red
    kb.run_cycles(2 * TICK_CYCLES);
    assert_eq!(kb.led(), (3, 0, 0));
    // RUN from BATTERY starts the behaviour; SLEEP stops everything (repeated as the OHC
    // does: a running robot misses frames while it sends).
    assert!(start_running(&mut kb));
    for _ in 0..5 {
        if probe(&kb).state == state::SLEEPING {
            break;
        }
        let end = kb.inject_frame_now(&ohc(SLEEP, [0; 9]));
        kb.run_until(end + 50_000);
    }
    assert_eq!(probe(&kb).state, state::SLEEPING);
    assert_eq!(kb.motor_pwm(), (None, None));
    assert_eq!(kb.led(), (0, 0, 0));
    // The OHC then sends WAKEUP continuously. Asleep (power-down, comparator off) the robot
    // hears nothing until the watchdog wakes it after 8 s; then it listens and wakes up.
    let slept_at = kb.cycle();
    let mut t = slept_at + 1_000;
    while t < slept_at + 9 * 8_000_000 {
        kb.inject_frame(&ohc(WAKEUP, [0; 9]), t);
        t += 48_000;
    }
    kb.run_until(slept_at + 7 * 8_000_000);
    assert_eq!(
        probe(&kb).state,
        state::SLEEPING,
        "woke before the watchdog"
    );
    kb.run_until(slept_at + 9 * 8_000_000);
    assert_eq!(
        probe(&kb).state,
        state::IDLE,
        "WAKEUP not heard after the watchdog wake"
    );
}

#[test]
fn calib_messages_drive_the_motors_and_save_to_eeprom() {
    let mut kb = boot(
        &default_elf(),
        &EepromImage::calibrated(5).motors(70, 70, 70, 70),
    );
    // CALIB_UID (mode 1) = 0x0123, then CALIB_STRAIGHT (mode 4) 90 / 95, then CALIB_SAVE.
    let end = kb.inject_frame_now(&ohc(CALIB, [1, 0x23, 0x01, 0, 0, 0, 0, 0, 0]));
    kb.run_until(end + 30_000);
    assert_eq!(probe(&kb).state, state::MOVING);
    let end = kb.inject_frame_now(&ohc(CALIB, [4, 0, 0, 0, 0, 90, 95, 0, 0]));
    kb.run_until(end + 8_000);
    assert_eq!(kb.motor_pwm(), (Some(255), Some(255)), "spin-up");
    kb.run_cycles(200_000);
    assert_eq!(kb.motor_pwm(), (Some(90), Some(95)));
    let end = kb.inject_frame_now(&ohc(CALIB, [0; 9]));
    kb.run_until(end + 30 * 8_000 * 4); // EEPROM writes take 3.4 ms each
    assert_eq!(probe(&kb).state, state::IDLE);
    let ee = kb.eeprom();
    assert_eq!((ee[0xB0], ee[0xB1]), (0x23, 0x01), "uid");
    assert_eq!((ee[0x0C], ee[0x14]), (90, 95), "straight duties");
    assert_eq!((ee[0x05], ee[0x09]), (70, 70), "turn duties unchanged");
}

#[test]
fn boot_reaches_the_bootloader_from_the_receive_interrupt_when_the_main_loop_hangs() {
    // This build's main loop spins forever once RUN has started the behaviour.
    let elf = integration_tests::firmware::build(
        "stuck-after-run",
        &[("FIRMWARE_FEATURES", "stuck-after-run")],
    );
    let mut kb = boot(&elf, &EepromImage::calibrated(6));
    let end = kb.inject_frame_now(&ohc(RUN, [0; 9]));
    kb.run_until(end + 10 * TICK_CYCLES);
    // Stuck: the loop no longer updates the probe (still idle) and never transmits.
    assert_eq!(probe(&kb).state, state::IDLE);
    assert!(kb.pin_edges('B', 0).is_empty());
    assert!(kb.interrupts_enabled());
    kb.watch_pc(0x7000);
    // A BOOT with a broken CRC is not taken.
    let mut bad = ohc(BOOT, [0; 9]);
    bad[11] ^= 0x40;
    let end = kb.inject_frame_now(&bad);
    kb.run_until(end + 2 * TICK_CYCLES);
    assert!(
        kb.pc_reached(0x7000).is_none(),
        "jumped on a BOOT with a bad CRC"
    );
    // The intact one is, at the end of its frame.
    let end = kb.inject_frame_now(&ohc(BOOT, [0; 9]));
    kb.run_until(end + 2 * TICK_CYCLES);
    let at = kb
        .pc_reached(0x7000)
        .expect("no jump to 0x7000 with the main loop stuck");
    assert!(
        at >= end - 100 && at < end + 2_000,
        "jumped at {at}, frame ended {end}"
    );
    assert!(!kb.interrupts_enabled());
    assert_eq!(kb.data_byte(0x6E), 0, "TIMSK0");
}
