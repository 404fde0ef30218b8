//! One core, identical behaviour: the firmware ELF (its `trace-replay` build, in simavr) and
//! the host build of qs-core are fed the same trace and must give the same `TraceOutput`
//! bytes after every event. Every protocol (AN, AN_t, AN_t^k with k = N / 5), N = 25
//! (B_M = 24) and N = 100 (B_M = 99), 10 simulated minutes each, the buffer full.
//!
//! The firmware builds take QS_BUFFER = B_M and QS_TIMEOUT_BITS = 15 (u16 entries); the
//! protocol, T_m, k, tau, arena, uid, seed and start come from the trace header at run time
//! (`ROBOT.restart`). A `trace-fault` build (the seed through a `usize`, 16 bits on the AVR)
//! must be reported diverging at the event the host predicts.

use std::time::Instant;

use integration_tests::firmware::{build, default_elf};
use integration_tests::trace::{
    first_divergence, generate, replay_firmware, replay_host, GenConfig, GenStats, Trace,
};
use qs_core::params::{Arena, MotorCalibration, RobotParams, WalkParams};
use qs_core::protocol::{Protocol, ProtocolConfig};
use qs_core::quorum::{QuorumRule, Threshold};
use qs_core::timeout::{TimeBase, TimeoutMean};
use qs_core::trace::{TraceHeader, TraceInput, TraceOutput};

/// 10 simulated minutes.
const TEN_MINUTES_TICKS: u32 = 10 * 60 * 31;

/// The `trace-replay` firmware for buffer capacity `b_m` (`fault`: the `trace-fault` build).
fn replay_elf(b_m: u8, fault: bool) -> std::path::PathBuf {
    let name = format!(
        "{}-b{b_m}",
        if fault { "trace-fault" } else { "trace-replay" }
    );
    let b = b_m.to_string();
    let features = if fault { "trace-fault" } else { "trace-replay" };
    build(
        &name,
        &[
            ("FIRMWARE_FEATURES", features),
            ("QS_BUFFER", &b),
            ("QS_TIMEOUT_BITS", "15"),
        ],
    )
}

/// The robot of a swarm of `n` (25: the small arena, 100: the large one) running `protocol`.
fn header(n: u16, protocol: &str) -> TraceHeader {
    let time_base = TimeBase { bits: 15, shift: 3 };
    let mean = |s| TimeoutMean::from_seconds(s, time_base).unwrap();
    let protocol = match protocol {
        "an" => Protocol::An,
        "ant" => Protocol::AnT { mean: mean(120) },
        "antk" => Protocol::AnTk {
            mean: mean(300),
            k: (n / 5) as u8,
            mask_when_above_k: false,
        },
        p => panic!("protocol {p}"),
    };
    let uid = if n == 25 { 7 } else { 42 };
    let params = RobotParams {
        uid,
        committed: n == 100,
        arena: if n == 25 { Arena::SMALL } else { Arena::LARGE },
        protocol: ProtocolConfig {
            protocol,
            time_base,
        },
        buffer_capacity: (n - 1) as u8,
        threshold: Threshold::from_percent(60).unwrap(),
        rule: QuorumRule::PAPER,
        motors: MotorCalibration::TYPICAL,
        walk: WalkParams::PAPER,
        tx_period_ticks: 16,
        tx_timing: qs_core::TxTiming::Kilolib,
    }
    .validate()
    .unwrap();
    // N = 25 crosses the u16 boundary of the tick count, N = 100 the u32 wrap, 5 minutes in.
    let start = if n == 25 {
        65_536 - TEN_MINUTES_TICKS / 2
    } else {
        0u32.wrapping_sub(TEN_MINUTES_TICKS / 2)
    };
    TraceHeader {
        params,
        seed: qs_core::abi::robot_seed(uid),
        start,
    }
}

fn generated(n: u16, protocol: &str, ticks: u32) -> (Trace, GenStats) {
    let salt = protocol
        .bytes()
        .fold(u64::from(n), |a, b| a << 8 | u64::from(b));
    let cfg = GenConfig {
        header: header(n, protocol),
        ticks,
        neighbours: 5,
        seed: 0x5eed_0000 ^ salt,
    };
    generate(&cfg).unwrap()
}

/// What a replayed trace exercised.
struct Coverage {
    quorum_changes: usize,
    waypoint_changes: usize,
    /// Events per walk state: awaiting fix, to waypoint, escaping.
    walk: [usize; 3],
}

/// Replays `trace` into both builds and fails on the first difference; requires 10 minutes
/// with the buffer full for at least 90 % of the events.
fn assert_equivalent(label: &str, trace: &Trace, b_m: u8) -> Coverage {
    let t0 = Instant::now();
    let host = replay_host(trace).unwrap();
    let host_time = t0.elapsed();
    let t1 = Instant::now();
    let fw =
        replay_firmware(&replay_elf(b_m, false), trace).unwrap_or_else(|e| panic!("{label}: {e}"));
    let sim_time = t1.elapsed();
    if let Some((_, report)) = first_divergence(&trace.inputs, &fw.outputs, &host) {
        panic!("{label}: the firmware and the host build differ\n{report}");
    }
    let full = host.iter().filter(|o| o.estimate.0 == b_m).count();
    let quorum_changes = host
        .windows(2)
        .filter(|w| (w[0].flags ^ w[1].flags) & 0x20 != 0)
        .count();
    let waypoints = host
        .windows(2)
        .filter(|w| w[0].waypoint != w[1].waypoint)
        .count();
    let mut walk = [0usize; 3];
    let mut motion = [0usize; 4];
    for o in &host {
        walk[(((o.flags >> 3) & 3) as usize).min(2)] += 1;
        motion[((o.flags >> 1) & 3) as usize] += 1;
    }
    let span = trace
        .inputs
        .last()
        .unwrap()
        .now()
        .wrapping_sub(trace.header.start);
    println!(
        "{label}: {} events over {span} ticks ({:.1} simulated min) identical; buffer full (stored = {b_m}) after {full} \
         events ({:.1} %); quorum bit changed {quorum_changes} times; simavr {} cycles ({:.1} s simulated AVR time) \
         in {:.1} s wall, host {:.3} s; {waypoints} waypoint changes, events per walk state (awaiting fix, \
         to waypoint, escaping) {:?}, per motion (stop, straight, left, right) {motion:?}",
        trace.inputs.len(),
        span as f64 / 31.0 / 60.0,
        100.0 * full as f64 / host.len() as f64,
        fw.cycles,
        fw.cycles as f64 / 8e6,
        sim_time.as_secs_f64(),
        host_time.as_secs_f64(),
        walk
    );
    assert!(
        span >= TEN_MINUTES_TICKS,
        "{label}: {span} ticks < 10 minutes"
    );
    assert!(
        full * 10 >= host.len() * 9,
        "{label}: buffer full after only {full} of {} events",
        host.len()
    );
    Coverage {
        quorum_changes,
        waypoint_changes: waypoints,
        walk,
    }
}

fn generated_case(n: u16, protocol: &str) {
    let (trace, stats) = generated(n, protocol, TEN_MINUTES_TICKS + 31);
    println!("{protocol} N={n} generated: {stats:?}");
    assert!(
        stats.quorum_frames > 20 * u32::from(n),
        "too few receptions to fill B_M many times"
    );
    assert!(stats.corrupted > 0 && stats.busy > 0 && stats.malformed > 0 && stats.ark_commands > 0);
    let label = format!("{protocol} N={n} (generated)");
    let c = assert_equivalent(&label, &trace, (n - 1) as u8);
    assert!(c.quorum_changes >= 2, "{label}: the quorum bit never moved");
    assert!(
        c.waypoint_changes >= 5 && c.walk[1] > 0 && c.walk[2] > 0,
        "{label}: the walk hardly moved"
    );
}

#[test]
fn an_n25_generated() {
    generated_case(25, "an");
}

#[test]
fn ant_n25_generated() {
    generated_case(25, "ant");
}

#[test]
fn antk_n25_generated() {
    generated_case(25, "antk");
}

#[test]
fn an_n100_generated() {
    generated_case(100, "an");
}

#[test]
fn ant_n100_generated() {
    generated_case(100, "ant");
}

#[test]
fn antk_n100_generated() {
    generated_case(100, "antk");
}

/// The tick wrap at every timeout-unit shift 0..=5: a 2-minute AN_t trace whose u32 tick
/// counter wraps 41 s in. The host build must give the outputs of the same trace started
/// at tick 0 (apart from the tick itself and the state CRC, which holds absolute ticks), and the
/// firmware must match the host byte for byte.
#[test]
fn tick_wrap_at_every_shift() {
    for shift in 0..=5u8 {
        let mut header = header(25, "ant");
        let time_base = TimeBase { bits: 15, shift };
        header.params.protocol = ProtocolConfig {
            protocol: Protocol::AnT {
                mean: TimeoutMean::from_seconds(60, time_base).unwrap(),
            },
            time_base,
        };
        header.start = 0;
        let cfg = GenConfig {
            header,
            ticks: 2 * 60 * 31,
            neighbours: 5,
            seed: 0x5eed_0a00 ^ u64::from(shift),
        };
        let (plain, _) = generate(&cfg).unwrap();
        // 1,280 ticks (41 s) before the wrap: a whole number of units at every shift.
        let offset = 0u32.wrapping_sub(1280);
        let moved = |now: u32| now.wrapping_add(offset);
        let mut wrapped = Trace {
            header: plain.header,
            inputs: plain.inputs.clone(),
        };
        wrapped.header.start = moved(0);
        for input in &mut wrapped.inputs {
            match input {
                TraceInput::Tick { now }
                | TraceInput::Frame { now, .. }
                | TraceInput::Transmitted { now }
                | TraceInput::ChannelBusy { now }
                | TraceInput::Poll { now } => *now = moved(*now),
            }
        }
        let (host_plain, host_wrapped) =
            (replay_host(&plain).unwrap(), replay_host(&wrapped).unwrap());
        let last = wrapped.inputs.last().unwrap().now();
        assert!(
            last < 10_000,
            "shift {shift}: the trace does not cross the wrap"
        );
        let stored = host_plain.iter().map(|o| o.estimate.0).max().unwrap();
        assert_eq!(stored, 24, "shift {shift}: the buffer never filled");
        for (i, (a, b)) in host_plain.iter().zip(&host_wrapped).enumerate() {
            let strip = |o: &TraceOutput, now| TraceOutput {
                now,
                state_crc: 0,
                ..*o
            };
            assert_eq!(
                strip(a, 0),
                strip(b, 0),
                "shift {shift}: event {i} differs across the wrap"
            );
        }
        let fw = replay_firmware(&replay_elf(24, false), &wrapped).unwrap();
        if let Some((_, report)) = first_divergence(&wrapped.inputs, &fw.outputs, &host_wrapped) {
            panic!(
                "shift {shift}: the firmware and the host build differ across the wrap\n{report}"
            );
        }
        println!("shift {shift}: {} events across the tick wrap, host unchanged by the wrap, firmware identical", wrapped.inputs.len());
    }
}

/// The comparison can fail: the `trace-fault` build passes the seed through a `usize` (16 bits
/// on the AVR). The host predicts where that shows (the same trace with the seed cut to 16
/// bits); the firmware must diverge from the correct host build exactly there, and agree with
/// the predicted faulty outputs on every event.
#[test]
fn injected_integer_width_fault_is_caught() {
    let (trace, _) = generated(25, "antk", 31 * 60);
    let host = replay_host(&trace).unwrap();
    let mut cut = Trace {
        header: trace.header,
        inputs: trace.inputs.clone(),
    };
    cut.header.seed &= 0xFFFF;
    let predicted = replay_host(&cut).unwrap();
    let (expected_at, _) = first_divergence(&trace.inputs, &predicted, &host)
        .expect("a 16-bit seed changes the robot within a minute");
    let fw = replay_firmware(&replay_elf(24, true), &trace).unwrap();
    let (at, report) = first_divergence(&trace.inputs, &fw.outputs, &host)
        .expect("the fault build was not caught");
    println!("trace-fault build (seed as usize):\n{report}");
    assert_eq!(at, expected_at, "diverged at another event than predicted");
    assert!(
        first_divergence(&trace.inputs, &fw.outputs, &predicted).is_none(),
        "the fault is not the 16-bit seed"
    );
}

/// The test-only path is not in the robots' firmware.
#[test]
fn normal_build_has_no_trace_mailbox() {
    let names = simavr_kilobot::symbol_names(&default_elf()).unwrap();
    assert!(!names.iter().any(|n| n.contains("TRACE_MAILBOX")));
    let replay = simavr_kilobot::symbol_names(&replay_elf(24, false)).unwrap();
    assert!(replay.iter().any(|n| n == "TRACE_MAILBOX"));
}

/// A header this build cannot run (B_M 99 into the B_M 24 build) is refused, not run.
#[test]
fn mismatched_buffer_capacity_is_refused() {
    let (trace, _) = generated(100, "an", 31);
    let err = match replay_firmware(&replay_elf(24, false), &trace) {
        Ok(_) => panic!("a B_M = 99 trace ran on the B_M = 24 build"),
        Err(e) => e,
    };
    assert!(err.contains("rejected") && err.contains("Some(3)"), "{err}");
}

/// Traces host-sim records (its library, as `host-sim --trace 0,1` does): robots 0 and 1 of
/// run 0 of the paper's scenario `scenario`, 10 minutes. Each is replayed once per protocol:
/// the inputs do not depend on the protocol (host-sim records the first configuration's
/// header), so the header's protocol is set to AN, AN_t (T_m = 300 s) and AN_t^k (k = N / 5,
/// T_m = 300 s) in turn.
fn host_sim_case(scenario: &str, n: u16) {
    use host_sim::experiment::ExperimentFile;
    let mut file = ExperimentFile::paper(&[scenario.to_string()]).unwrap();
    file.runs = 1;
    file.duration_s = TEN_MINUTES_TICKS.div_ceil(31) + 1;
    let exp = file.resolve().unwrap();
    let sc = &exp.scenarios[0];
    assert_eq!(sc.shape.n, n);
    let mut rec = host_sim::trace::TraceRecorder::new(n as usize, &[0, 1]);
    let t0 = Instant::now();
    host_sim::sim::simulate_traced(&exp, sc, 0, &mut rec).unwrap();
    println!(
        "{scenario}: host-sim run with 2 traced robots in {:.2} s",
        t0.elapsed().as_secs_f64()
    );
    // Through the files `host-sim --trace` writes.
    let dir = tempfile::tempdir().unwrap();
    let paths = rec.write(dir.path()).unwrap();
    assert_eq!(paths.len(), 2);
    for path in paths {
        let recorded = Trace::parse(&std::fs::read(&path).unwrap()).unwrap();
        let id = path.file_name().unwrap().to_string_lossy().into_owned();
        let time_base = recorded.header.params.protocol.time_base;
        let mean = TimeoutMean::from_seconds(300, time_base).unwrap();
        for protocol in [
            Protocol::An,
            Protocol::AnT { mean },
            Protocol::AnTk {
                mean,
                k: (n / 5) as u8,
                mask_when_above_k: false,
            },
        ] {
            let mut trace = Trace {
                header: recorded.header,
                inputs: recorded.inputs.clone(),
            };
            trace.header.params.protocol.protocol = protocol;
            trace.header.params = trace.header.params.validate().unwrap();
            let label = format!("{scenario} {id} {protocol:?} (host-sim trace)");
            assert_equivalent(&label, &trace, (n - 1) as u8);
        }
    }
}

#[test]
fn hd25_host_sim_traces() {
    host_sim_case("hd25", 25);
}

#[test]
fn hd100_host_sim_traces() {
    host_sim_case("hd100", 100);
}
