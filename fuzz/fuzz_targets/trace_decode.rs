//! The trace decoder on any bytes, and every decoded input replayed into a robot (B_M = 24)
//! built from the decoded header. Inputs that do not start with the trace magic get a fixed
//! valid header in front, so the fuzzer spends its time on input records and the behaviour.
#![no_main]

use libfuzzer_sys::fuzz_target;
use qs_core::behaviour::{Behaviour, SingleSensor};
use qs_core::params::{Arena, MotorCalibration, RobotParams, TxTiming, WalkParams};
use qs_core::protocol::{Protocol, ProtocolConfig};
use qs_core::quorum::{QuorumRule, Threshold};
use qs_core::timeout::{TimeBase, TimeoutMean};
use qs_core::trace::{apply, TraceHeader, TraceOutput, TraceReader};

/// Inputs replayed at most per case, so one case stays fast.
const MAX_INPUTS: usize = 4096;

fn fixed_header() -> TraceHeader {
    let time_base = TimeBase { bits: 15, shift: 3 };
    let mean = TimeoutMean::from_seconds(60, time_base).unwrap();
    let params = RobotParams {
        uid: 7,
        committed: false,
        arena: Arena::SMALL,
        protocol: ProtocolConfig {
            protocol: Protocol::AnTk {
                mean,
                k: 3,
                mask_when_above_k: false,
            },
            time_base,
        },
        buffer_capacity: 24,
        threshold: Threshold::from_percent(60).unwrap(),
        rule: QuorumRule::PAPER,
        motors: MotorCalibration::TYPICAL,
        walk: WalkParams::AUTHORS,
        tx_period_ticks: 16,
        tx_timing: TxTiming::Authors,
    };
    TraceHeader {
        params,
        seed: 0x5eed,
        start: 0xFFFF_F000,
    }
}

fuzz_target!(|data: &[u8]| {
    let _ = TraceOutput::decode(data);
    let owned;
    let file = if data.starts_with(b"QST1") {
        data
    } else {
        owned = [&fixed_header().encode()[..], data].concat();
        &owned[..]
    };
    let Ok((mut header, reader)) = TraceReader::open(file) else {
        return;
    };
    // The fuzzer picks any header; the robot here is compiled for B_M = 24.
    header.params.buffer_capacity = 24;
    let Ok(params) = header.params.validate() else {
        return;
    };
    let Ok(mut robot) =
        Behaviour::<SingleSensor<u16, 24>, ()>::new_single(params, header.seed, header.start)
    else {
        return;
    };
    for input in reader.take(MAX_INPUTS) {
        let Ok(input) = input else { break };
        let out = apply(&mut robot, &input, ());
        assert_eq!(TraceOutput::decode(&out.encode()), Ok(out));
    }
});
