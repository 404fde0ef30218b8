//! # qs-core
//!
//! The anonymous quorum-sensing protocols of Oddi, Reina and Trianni (AN, AN_t, AN_t^k), their
//! Kilobot message codecs, and the robot's behaviour, written once for both the ATmega328P
//! firmware and the host simulator.
//!
//! `#![no_std]`, no allocation, no floating point, explicit integer widths (usize is 16 bits
//! on AVR). Nothing here can panic on any input: indices are checked, arithmetic saturates or
//! wraps where the protocol says so.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod abi;
pub mod ark;
pub mod behaviour;
pub mod buffer;
pub mod crc;
pub mod digest;
pub mod frame;
pub mod params;
pub mod protocol;
pub mod quorum;
pub mod rng;
pub mod timeout;
pub mod trace;
pub mod transmit;
pub mod waypoint;
pub mod wide;

pub use buffer::{Entry, Mask, MessageBuffer, Tally, TimeoutWord};
pub use frame::{Frame, FrameError, QuorumMessage};
pub use protocol::{ConfigError, Protocol, ProtocolConfig, QuorumSensor};
pub use quorum::{QuorumEstimate, QuorumRule, Threshold};
pub use timeout::{TimeBase, TimeoutMean, TICKS_PER_SECOND};

pub use ark::{ArkCommand, ArkError, ArkMessage, PositionFix, PositionGrid};
pub use behaviour::{
    Behaviour, DropReason, FrameCounters, FrameOutcome, LedColour, MotorOutput, QuorumSink,
    SingleSensor,
};
pub use params::{
    check_variants, AllVariants, Arena, MotorCalibration, ParamError, RobotParams, TxTiming,
    Variants, WalkParams, WalkStyle,
};
pub use transmit::TransmitSchedule;
pub use waypoint::{Motion, Pose, RandomWaypoint, WalkEvent, WalkState};

/// The random generator every robot uses, on the Kilobot and in the simulator alike.
pub use rng::RobotRng;
