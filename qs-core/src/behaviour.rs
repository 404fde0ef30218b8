//! The robot's whole behaviour as one event-driven state machine, shared by the Kilobot firmware
//! and the host simulator.
//!
//! [`Behaviour`] has no hardware and no clock: the runtime feeds it kilo-ticks
//! ([`Behaviour::on_tick`]), received frames ([`Behaviour::on_frame`]) and channel outcomes
//! ([`Behaviour::on_transmitted`], [`Behaviour::on_channel_busy`]), and reads back the motors,
//! the LED, the frame to broadcast and the quorum estimate. The same calls in the same order
//! give the same outputs bit for bit on the AVR and on the host.
//!
//! # Randomness
//! Three independent streams, so that none can shift another:
//! - motion (waypoints, escape choices): `RobotRng::seed_from_u64(seed)`;
//! - channel (initial transmit phase, busy back-off): `RobotRng::seed_from_u64(seed ^ TX_SEED_SALT)`;
//! - protocol timeouts: owned by the [`QuorumSink`]; [`SingleSensor`] seeds its stream from
//!   `seed ^ SINK_SEED_SALT`, so the firmware may hand the same seed to the sink and to
//!   [`Behaviour::new`] without the two streams coinciding.
//!
//! So the trajectory of a robot does not depend on its protocol, its commitment or on how
//! often its channel was busy (only on where the world put it).
//!
//! # Transmission
//! The behaviour owns the [`TransmitSchedule`]: the runtime asks [`Behaviour::transmit_due`]
//! each tick, sends [`Behaviour::message`], and reports [`Behaviour::on_transmitted`] or
//! [`Behaviour::on_channel_busy`]. The first attempt comes after a random 1..=period ticks, so
//! robots started together do not all collide on their first broadcast.
//!
//! # Motors (the spin-up rule)
//! [`Behaviour::motors`] gives kilolib `set_motors(left, right)` duties and a `spin_up` flag.
//! The runtime keeps the last [`MotorOutput`] it applied; whenever `motors()` differs from it:
//! if `spin_up`, it first applies [`MotorOutput::spin_up_duties`] (255 on every motor that the
//! new command runs) for [`SPIN_UP_MS`] = 15 ms, then the duties, and remembers the new output.
//! `spin_up` is set when a motor goes from 0 to a running duty (starting from standstill), at
//! most once per [`SPIN_UP_MIN_GAP_TICKS`] (so at most 3 x 15 ms = 45 ms at 255 in any 2 s,
//! within the Kilobot's 50 ms); a start inside that gap goes without the kick.
//!
//! # LED
//! `RGB(r, g, b)` with 2 bits a channel: red 2 when uncommitted or blue 2 when committed, plus
//! green 3 while the quorum bit is set. Uncommitted: red / yellow (quorum); committed:
//! blue / cyan (quorum).
//!
//! # Interface notes (for the runtimes)
//! - [`Behaviour::new_at`] starts the robot at any tick (the firmware's count at RUN);
//!   [`Behaviour::new`] is `new_at(.., 0)`.
//! - ARK commands applied: position fixes (to the walk), `SetCommitment` (b_c and the broadcast
//!   bit), `SetThreshold` (tau for the quorum bit and the LED); see [`crate::ark`].
//! - [`Behaviour::on_tick`] and [`FrameOutcome::Ark`] report the [`WalkEvent`] they caused, for
//!   traces; runtimes may ignore it.
//! - [`Behaviour::on_frame`] checks the CRC itself, so the raw 12 bytes can be handed over as
//!   received. System messages (type >= 0x80) come back as [`FrameOutcome::System`] untouched:
//!   the runtime handles the overhead controller.
//! - Nothing is ever stored from a frame that is dropped, and no random draw is spent on it:
//!   a corrupted frame or an ARK message for another robot leaves every later output as it
//!   would have been.
//! - The state is small: on the ATmega328P (avr-none, measured with `size_of`) a
//!   `Behaviour<SingleSensor<u8, 99>, ()>` takes 312 bytes, of which the sink 134 (99 the
//!   buffer); with `u16` words (B_t up to 15) 411 bytes.

use core::marker::PhantomData;

use crate::ark::{self, ArkCommand, ArkError, PositionGrid};
use crate::buffer::TimeoutWord;
use crate::digest::{Digest, StateDigest};
use crate::frame::{message_type, Frame, QuorumMessage, DATA_LEN, FRAME_LEN};
use crate::params::{
    check_variants, tx_timing_in_force, AllVariants, ParamError, RobotParams, TxTiming, Variants,
};
use crate::protocol::{ConfigError, ProtocolConfig, QuorumSensor};
use crate::quorum::{QuorumEstimate, Threshold};
use crate::transmit::TransmitSchedule;
use crate::waypoint::{Motion, Pose, RandomWaypoint, WalkEvent, WalkState};
use crate::RobotRng;

/// Salt of [`SingleSensor`]'s timeout stream seed.
pub const SINK_SEED_SALT: u64 = 0x5153_5f53_656e_736f; // "QS_Senso"
/// Salt of the channel stream's seed.
pub const TX_SEED_SALT: u64 = 0x7458_5f43_6861_6e6e; // "tX_Chann"
/// How long the runtime drives 255 before a start from standstill.
pub const SPIN_UP_MS: u8 = 15;
/// Kilo-ticks between two spin-ups at least (21 ticks = 0.68 s: 3 per 2 s).
pub const SPIN_UP_MIN_GAP_TICKS: u32 = 21;

/// Where received quorum messages go, and where the estimate comes from.
///
/// The sink owns the random stream of its timeouts, so protocol randomness never changes the
/// motion stream. The firmware uses [`SingleSensor`]; the simulator can feed a bank of sensors
/// (one per protocol configuration) and report the one the LED shows.
pub trait QuorumSink<T> {
    /// A quorum message with commitment `committed` arrived at kilo-tick `now`.
    fn receive(&mut self, committed: bool, tag: T, now: u32);
    /// Time passed to kilo-tick `now`.
    fn advance_to(&mut self, now: u32);
    /// The estimate b_q and the LED are computed from.
    fn estimate(&self) -> QuorumEstimate;
}

/// One quorum sensor and its timeout random stream: the firmware's sink.
#[derive(Clone, Debug, Hash)]
pub struct SingleSensor<W, const CAP: usize> {
    sensor: QuorumSensor<W, (), CAP>,
    rng: RobotRng,
}

impl<W: TimeoutWord, const CAP: usize> SingleSensor<W, CAP> {
    /// A sensor for `config` with its clock at `now`, timeouts drawn from the stream of
    /// `seed ^ SINK_SEED_SALT`.
    pub const fn new(config: ProtocolConfig, now: u32, seed: u64) -> Result<Self, ConfigError> {
        match config.validate(CAP as u8, W::MAX_BITS) {
            Ok(c) => Ok(Self::from_valid(c, now, seed)),
            Err(e) => Err(e),
        }
    }

    const fn from_valid(config: ProtocolConfig, now: u32, seed: u64) -> Self {
        SingleSensor {
            sensor: QuorumSensor::from_valid(config, now),
            rng: RobotRng::seed_from_u64(seed ^ SINK_SEED_SALT),
        }
    }

    /// Starts over in place: what [`SingleSensor::new`] builds, without a second buffer on
    /// the stack. On error the sensor is left unchanged.
    pub fn restart(
        &mut self,
        config: ProtocolConfig,
        now: u32,
        seed: u64,
    ) -> Result<(), ConfigError> {
        self.sensor.restart(config, now)?;
        self.rng = RobotRng::seed_from_u64(seed ^ SINK_SEED_SALT);
        Ok(())
    }

    /// The sensor `params` describe, clock at 0; checks that B_M equals `CAP`.
    pub fn for_params(params: &RobotParams, seed: u64) -> Result<Self, ParamError> {
        let params = Self::check_params(*params)?;
        Ok(Self::from_valid(params.protocol, 0, seed))
    }

    /// Validates `params` and that their B_M is this sink's `CAP` (and B_t fits `W`).
    const fn check_params(params: RobotParams) -> Result<RobotParams, ParamError> {
        let params = match params.validate() {
            Ok(p) => p,
            Err(e) => return Err(e),
        };
        if CAP > 255 || params.buffer_capacity as usize != CAP {
            let sink = if CAP > 255 { 255 } else { CAP as u8 };
            return Err(ParamError::SinkCapacity {
                params: params.buffer_capacity,
                sink,
            });
        }
        match params.protocol.validate(CAP as u8, W::MAX_BITS) {
            Ok(_) => Ok(params),
            Err(e) => Err(ParamError::Protocol(e)),
        }
    }

    /// The sensor, for inspection.
    pub fn sensor(&self) -> &QuorumSensor<W, (), CAP> {
        &self.sensor
    }
}

impl<W: TimeoutWord, const CAP: usize> QuorumSink<()> for SingleSensor<W, CAP> {
    fn receive(&mut self, committed: bool, _tag: (), now: u32) {
        self.sensor
            .receive(committed, (), now, &mut self.rng, &mut ());
    }
    fn advance_to(&mut self, now: u32) {
        self.sensor.advance_to(now);
    }
    fn estimate(&self) -> QuorumEstimate {
        self.sensor.estimate()
    }
}

/// The motor command: kilolib `set_motors(left, right)` duties and the spin-up flag.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct MotorOutput {
    /// The motion these duties make.
    pub motion: Motion,
    /// Left-motor duty.
    pub left: u8,
    /// Right-motor duty.
    pub right: u8,
    /// Kilo-tick at which this command began (distinguishes successive commands).
    pub since: u32,
    /// Drive [`MotorOutput::spin_up_duties`] for [`SPIN_UP_MS`] before the duties.
    pub spin_up: bool,
}

impl MotorOutput {
    /// Both motors off, since `now`.
    pub const fn stopped(now: u32) -> MotorOutput {
        MotorOutput {
            motion: Motion::Stop,
            left: 0,
            right: 0,
            since: now,
            spin_up: false,
        }
    }

    /// 255 on every motor this command runs, 0 on the others.
    pub const fn spin_up_duties(&self) -> (u8, u8) {
        (
            if self.left > 0 { 255 } else { 0 },
            if self.right > 0 { 255 } else { 0 },
        )
    }
}

/// The LED colour, kilolib `RGB(r, g, b)`, each channel 0..=3.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct LedColour {
    /// Red, 0..=3.
    pub r: u8,
    /// Green, 0..=3.
    pub g: u8,
    /// Blue, 0..=3.
    pub b: u8,
}

/// Why a received frame changed nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// CRC mismatch.
    BadCrc,
    /// Quorum type with bad payload.
    MalformedQuorum,
    /// The ARK slot for this robot is not a valid command.
    MalformedArk(ArkError),
    /// A user type this behaviour does not use.
    UnknownType(u8),
}

/// What a received frame did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FrameOutcome {
    /// A quorum message went into the sink.
    Quorum {
        /// Its commitment bit.
        committed: bool,
    },
    /// An ARK command for this robot was applied.
    Ark {
        /// The command.
        command: ArkCommand,
        /// What a position fix did to the walk ([`WalkEvent::None`] for other commands).
        walk: WalkEvent,
    },
    /// An ARK message with no slot for this robot.
    ArkNotForMe,
    /// An overhead-controller system message (type >= 0x80): the runtime's business.
    System(u8),
    /// Dropped.
    Dropped(DropReason),
}

/// Counts of received frames by outcome (saturating).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct FrameCounters {
    /// Quorum messages stored.
    pub quorum: u16,
    /// ARK commands applied.
    pub ark_applied: u16,
    /// ARK messages without a slot for this robot.
    pub ark_not_for_me: u16,
    /// System messages seen.
    pub system: u16,
    /// Dropped: bad CRC.
    pub bad_crc: u16,
    /// Dropped: malformed quorum payload.
    pub malformed_quorum: u16,
    /// Dropped: malformed ARK slot for this robot.
    pub malformed_ark: u16,
    /// Dropped: unknown type.
    pub unknown_type: u16,
}

impl FrameCounters {
    /// Nothing counted yet.
    pub const ZERO: FrameCounters = FrameCounters {
        quorum: 0,
        ark_applied: 0,
        ark_not_for_me: 0,
        system: 0,
        bad_crc: 0,
        malformed_quorum: 0,
        malformed_ark: 0,
        unknown_type: 0,
    };

    /// Every dropped frame.
    pub const fn dropped(&self) -> u32 {
        self.bad_crc as u32
            + self.malformed_quorum as u32
            + self.malformed_ark as u32
            + self.unknown_type as u32
    }
}

fn bump(c: &mut u16) {
    *c = c.saturating_add(1);
}

/// One robot: walk, commitment, broadcast schedule and quorum sink. `V` says which walk and
/// transmit timing the code handles ([`Variants`]; the default follows the parameters).
#[derive(Clone, Debug, Hash)]
pub struct Behaviour<S, T, V = AllVariants> {
    params: RobotParams,
    grid: PositionGrid,
    sink: S,
    walk: RandomWaypoint<V>,
    rng: RobotRng,
    tx_rng: RobotRng,
    tx: TransmitSchedule<V>,
    committed: bool,
    motor: MotorOutput,
    last_spin_up: Option<u32>,
    counters: FrameCounters,
    _tag: PhantomData<fn(T)>,
}

impl<S, T, V: Variants> Behaviour<S, T, V> {
    /// The robot around `sink`, from validated `params` (`const`: no trait calls, no drops).
    const fn assemble(params: RobotParams, sink: S, seed: u64, now: u32) -> Self {
        let grid = PositionGrid::new(params.arena);
        let mut tx_rng = RobotRng::seed_from_u64(seed ^ TX_SEED_SALT);
        Behaviour {
            walk: RandomWaypoint::new(&params, grid.min_arrival_mm()),
            grid,
            sink,
            rng: RobotRng::seed_from_u64(seed),
            tx: schedule(&params, &mut tx_rng, now),
            tx_rng,
            committed: params.committed,
            motor: MotorOutput::stopped(now),
            last_spin_up: None,
            counters: FrameCounters::ZERO,
            params,
            _tag: PhantomData,
        }
    }
}

/// Ticks before the first attempt: 1..=period (0 for a zero period), from the channel stream.
const fn first_phase(tx_rng: &mut RobotRng, period: u8) -> u32 {
    crate::wide::mul_hi_u32(tx_rng.next_word(), period as u32)
}

/// The transmit schedule of `params` started at `now`. kilolib's: a random first phase (one
/// channel draw). The authors': no phase (all robots start at their first fix), no draw.
const fn schedule<V: Variants>(
    params: &RobotParams,
    tx_rng: &mut RobotRng,
    now: u32,
) -> TransmitSchedule<V> {
    let period = params.tx_period_ticks;
    match tx_timing_in_force::<V>(params.tx_timing) {
        TxTiming::Kilolib => {
            TransmitSchedule::new(period, now.wrapping_sub(first_phase(tx_rng, period)))
        }
        TxTiming::Authors => TransmitSchedule::with_timing(TxTiming::Authors, period, now),
    }
}

/// The firmware's robot: one [`SingleSensor`]. Buildable at compile time ([`Behaviour::new_single`])
/// and restartable in place ([`Behaviour::restart`]), so that neither ever puts a second copy of
/// the robot on the ATmega328P's stack.
impl<W: TimeoutWord, const CAP: usize, V: Variants> Behaviour<SingleSensor<W, CAP>, (), V> {
    /// The robot with its own sensor, as `new_at(params, SingleSensor::new(.., now, seed), seed, now)`
    /// builds it; `const`.
    pub const fn new_single(params: RobotParams, seed: u64, now: u32) -> Result<Self, ParamError> {
        match Self::check_params(params) {
            Ok(p) => Ok(Self::assemble(
                p,
                SingleSensor::from_valid(p.protocol, now, seed),
                seed,
                now,
            )),
            Err(e) => Err(e),
        }
    }

    /// The sink's checks of `params`, and that this build links their walk and timing.
    const fn check_params(params: RobotParams) -> Result<RobotParams, ParamError> {
        match SingleSensor::<W, CAP>::check_params(params) {
            Ok(p) => match check_variants::<V>(&p) {
                Ok(()) => Ok(p),
                Err(e) => Err(e),
            },
            Err(e) => Err(e),
        }
    }

    /// Starts over in place, equal to `new_single(params, seed, now)` (a test holds it to that).
    /// On error nothing changes.
    pub fn restart(&mut self, params: RobotParams, seed: u64, now: u32) -> Result<(), ParamError> {
        let params = Self::check_params(params)?;
        self.sink.restart(params.protocol, now, seed)?;
        self.grid = PositionGrid::new(params.arena);
        self.walk = RandomWaypoint::new(&params, self.grid.min_arrival_mm());
        self.rng = RobotRng::seed_from_u64(seed);
        self.tx_rng = RobotRng::seed_from_u64(seed ^ TX_SEED_SALT);
        self.tx = schedule(&params, &mut self.tx_rng, now);
        self.committed = params.committed;
        self.motor = MotorOutput::stopped(now);
        self.last_spin_up = None;
        self.counters = FrameCounters::ZERO;
        self.params = params;
        Ok(())
    }
}

/// Any sink, every variant ([`AllVariants`]): the simulator's robots.
impl<S: QuorumSink<T>, T> Behaviour<S, T> {
    /// A robot at kilo-tick 0, stopped, waiting for its first position fix.
    pub fn new(params: RobotParams, sink: S, seed: u64) -> Result<Self, ParamError> {
        Self::new_at(params, sink, seed, 0)
    }

    /// A robot started at kilo-tick `now` (the firmware's tick count at RUN): its first
    /// broadcast is due 1..=period ticks after `now`.
    pub fn new_at(params: RobotParams, sink: S, seed: u64, now: u32) -> Result<Self, ParamError> {
        let params = params.validate()?;
        Ok(Self::assemble(params, sink, seed, now))
    }
}

impl<S: QuorumSink<T>, T, V: Variants> Behaviour<S, T, V> {
    /// Time passed to kilo-tick `now` (wrapping): timeouts, give-up timer, fix watchdog.
    pub fn on_tick(&mut self, now: u32) -> WalkEvent {
        self.sink.advance_to(now);
        let event = self.walk.on_tick(now, &mut self.rng);
        self.follow_walk(now);
        event
    }

    /// A frame was received at kilo-tick `now` with distance estimate `distance_mm`.
    ///
    /// The distance is not used by the paper's protocols (every message heard counts); it is
    /// accepted so that the runtime's interface matches kilolib's receive callback.
    pub fn on_frame(
        &mut self,
        bytes: &[u8; FRAME_LEN],
        distance_mm: u8,
        tag: T,
        now: u32,
    ) -> FrameOutcome {
        let _ = distance_mm;
        if Frame::check(bytes).is_err() {
            bump(&mut self.counters.bad_crc);
            return FrameOutcome::Dropped(DropReason::BadCrc);
        }
        // A quorum message is decoded from `bytes` in place; only the ARK paths copy them.
        let frame = || Frame::from_checked(bytes);
        match bytes[DATA_LEN] {
            message_type::QUORUM => match QuorumMessage::decode_checked(bytes) {
                Ok(m) => {
                    self.sink.receive(m.committed, tag, now);
                    bump(&mut self.counters.quorum);
                    FrameOutcome::Quorum {
                        committed: m.committed,
                    }
                }
                Err(_) => {
                    bump(&mut self.counters.malformed_quorum);
                    FrameOutcome::Dropped(DropReason::MalformedQuorum)
                }
            },
            message_type::ARK_FIX => {
                match ark::IndividualFix::read(&frame(), self.params.uid, V::WIDE_ARK) {
                    Ok(None) => {
                        bump(&mut self.counters.ark_not_for_me);
                        FrameOutcome::ArkNotForMe
                    }
                    Ok(Some(fix)) => self.apply_ark(ArkCommand::Individual(fix), now),
                    Err(e) => self.drop_ark(e),
                }
            }
            message_type::ARK => match ark::read(&frame(), self.params.uid, V::WIDE_ARK) {
                Ok(None) => {
                    bump(&mut self.counters.ark_not_for_me);
                    FrameOutcome::ArkNotForMe
                }
                Ok(Some(command)) => self.apply_ark(command, now),
                Err(e) => self.drop_ark(e),
            },
            t if t >= message_type::SYSTEM_FIRST => {
                bump(&mut self.counters.system);
                FrameOutcome::System(t)
            }
            t => {
                bump(&mut self.counters.unknown_type);
                FrameOutcome::Dropped(DropReason::UnknownType(t))
            }
        }
    }

    fn drop_ark(&mut self, e: ArkError) -> FrameOutcome {
        bump(&mut self.counters.malformed_ark);
        FrameOutcome::Dropped(DropReason::MalformedArk(e))
    }

    fn apply_ark(&mut self, command: ArkCommand, now: u32) -> FrameOutcome {
        let walk = match command {
            ArkCommand::Position(fix) => {
                let Some(pose) = self.grid.pose(fix) else {
                    return self.drop_ark(ArkError::OutsideArena);
                };
                let event = self.walk.on_fix(pose, now, &mut self.rng);
                self.follow_walk(now);
                event
            }
            ArkCommand::Individual(fix) => {
                let pose = if V::WIDE_ARK {
                    fix.pose(self.params.arena)
                } else {
                    fix.pose_narrow(self.params.arena)
                };
                let Some(pose) = pose else {
                    return self.drop_ark(ArkError::OutsideArena);
                };
                let event = self.walk.on_fix(pose, now, &mut self.rng);
                self.follow_walk(now);
                event
            }
            ArkCommand::SetCommitment(c) => {
                self.committed = c;
                WalkEvent::None
            }
            ArkCommand::SetThreshold(p) => {
                match Threshold::from_percent(p) {
                    Some(t) => self.params.threshold = t,
                    // The decoder never yields more than 100 %; refuse rather than trust it.
                    None => return self.drop_ark(ArkError::Malformed),
                }
                WalkEvent::None
            }
        };
        bump(&mut self.counters.ark_applied);
        FrameOutcome::Ark { command, walk }
    }

    /// Turns the walk's motion into duties, deciding the spin-up.
    fn follow_walk(&mut self, now: u32) {
        let motion = self.walk.motion();
        if motion == self.motor.motion {
            return;
        }
        let m = self.params.motors;
        let (left, right) = match motion {
            Motion::Stop => (0, 0),
            Motion::Straight => (m.straight_left, m.straight_right),
            Motion::Left => (m.turn_left, 0),
            Motion::Right => (0, m.turn_right),
        };
        let starts = (left > 0 && self.motor.left == 0) || (right > 0 && self.motor.right == 0);
        let allowed = match self.last_spin_up {
            None => true,
            Some(t) => now.wrapping_sub(t) >= SPIN_UP_MIN_GAP_TICKS,
        };
        let spin_up = starts && allowed;
        if spin_up {
            self.last_spin_up = Some(now);
        }
        self.motor = MotorOutput {
            motion,
            left,
            right,
            since: now,
            spin_up,
        };
    }

    /// Whether a broadcast attempt is due at kilo-tick `now` (a query: it prepares nothing;
    /// see [`Behaviour::poll_transmit`]). With [`TxTiming::Authors`], never before the first
    /// position fix.
    pub fn transmit_due(&self, now: u32) -> bool {
        self.may_transmit() && self.tx.due(now)
    }

    /// The runtime asks at kilo-tick `now` whether a frame is ready to send, and sends
    /// [`Behaviour::message`] if so. kilolib's timing: the same as [`Behaviour::transmit_due`].
    /// The authors' timing prepares a message here (their `talk()`), so how often the runtime
    /// polls is part of the timing: the firmware polls on every main-loop pass, host-sim once
    /// per control step.
    pub fn poll_transmit(&mut self, now: u32) -> bool {
        self.may_transmit() && self.tx.poll(now)
    }

    fn may_transmit(&self) -> bool {
        match tx_timing_in_force::<V>(self.params.tx_timing) {
            TxTiming::Kilolib => true,
            TxTiming::Authors => self.walk.pose().is_some(),
        }
    }

    /// [`Behaviour::message`] went out at `now`.
    pub fn on_transmitted(&mut self, now: u32) {
        self.tx.sent(now);
    }

    /// The channel was busy at `now`: retry next tick. Returns kilolib's random sub-tick delay
    /// in timer counts (0..=255).
    pub fn on_channel_busy(&mut self, now: u32) -> u8 {
        self.tx.busy(now, &mut self.tx_rng)
    }

    /// The motor command.
    pub fn motors(&self) -> MotorOutput {
        self.motor
    }

    /// The LED colour (see the module docs).
    pub fn led(&self) -> LedColour {
        let q = self.quorum_bit();
        LedColour {
            r: if self.committed { 0 } else { 2 },
            g: if q { 3 } else { 0 },
            b: if self.committed { 2 } else { 0 },
        }
    }

    /// The frame to broadcast: this robot's commitment bit, nothing else.
    pub fn message(&self) -> Frame {
        QuorumMessage {
            committed: self.committed,
        }
        .encode()
    }

    /// The sink's current estimate.
    pub fn estimate(&self) -> QuorumEstimate {
        self.sink.estimate()
    }

    /// b_q: the estimate against tau under the parameters' rule.
    pub fn quorum_bit(&self) -> bool {
        self.sink
            .estimate()
            .quorum(self.params.rule, self.params.threshold, self.committed)
    }

    /// The commitment b_c.
    pub fn committed(&self) -> bool {
        self.committed
    }

    /// The walk, for traces and the simulator.
    pub fn walk(&self) -> &RandomWaypoint<V> {
        &self.walk
    }

    /// The current waypoint (x, y) in mm.
    pub fn waypoint(&self) -> Option<(u16, u16)> {
        self.walk.waypoint()
    }

    /// The walk state.
    pub fn walk_state(&self) -> WalkState {
        self.walk.state()
    }

    /// The last position fix.
    pub fn pose(&self) -> Option<Pose> {
        self.walk.pose()
    }

    /// The position grid ARK fixes are decoded with.
    pub fn grid(&self) -> &PositionGrid {
        &self.grid
    }

    /// Received-frame counters.
    pub fn counters(&self) -> &FrameCounters {
        &self.counters
    }

    /// The transmit schedule.
    pub fn transmit(&self) -> &TransmitSchedule<V> {
        &self.tx
    }

    /// The validated parameters.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// The quorum sink.
    pub fn sink(&self) -> &S {
        &self.sink
    }

    /// The quorum sink, mutably (the simulator reads and resets its statistics).
    pub fn sink_mut(&mut self) -> &mut S {
        &mut self.sink
    }
}

impl<W: TimeoutWord, const CAP: usize> StateDigest for SingleSensor<W, CAP> {
    fn digest(&self, d: &mut Digest) {
        let SingleSensor { sensor, rng } = self;
        d.put(sensor).put(rng);
    }
}

impl StateDigest for MotorOutput {
    fn digest(&self, d: &mut Digest) {
        let MotorOutput {
            motion,
            left,
            right,
            since,
            spin_up,
        } = self;
        d.put(motion).put(left).put(right).put(since).put(spin_up);
    }
}

impl StateDigest for FrameCounters {
    fn digest(&self, d: &mut Digest) {
        let FrameCounters {
            quorum,
            ark_applied,
            ark_not_for_me,
            system,
            bad_crc,
            malformed_quorum,
            malformed_ark,
            unknown_type,
        } = self;
        d.put(quorum)
            .put(ark_applied)
            .put(ark_not_for_me)
            .put(system)
            .put(bad_crc);
        d.put(malformed_quorum).put(malformed_ark).put(unknown_type);
    }
}

/// Everything the robot holds, the sink included; the frame counters last, so that
/// [`Behaviour::digest_without_counters`] encodes a prefix of the same bytes.
impl<S: StateDigest, T, V> StateDigest for Behaviour<S, T, V> {
    fn digest(&self, d: &mut Digest) {
        self.digest_without_counters(d);
        d.put(&self.counters);
    }
}

impl<S: StateDigest, T, V> Behaviour<S, T, V> {
    /// The state digest's encoding of everything but the frame counters: what a dropped frame
    /// must leave unchanged.
    pub fn digest_without_counters(&self, d: &mut Digest) {
        let Behaviour {
            params,
            grid,
            sink,
            walk,
            rng,
            tx_rng,
            tx,
            committed,
            motor,
            last_spin_up,
            counters: _,
            _tag,
        } = self;
        d.put(params)
            .put(grid)
            .put(sink)
            .put(walk)
            .put(rng)
            .put(tx_rng)
            .put(tx);
        d.put(committed).put(motor).put(last_spin_up);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Protocol;
    use crate::timeout::TimeBase;

    #[test]
    fn sink_and_motion_streams_differ_for_one_seed() {
        let config = ProtocolConfig {
            protocol: Protocol::An,
            time_base: TimeBase { bits: 7, shift: 0 },
        };
        let sink = SingleSensor::<u8, 8>::new(config, 0, 5).unwrap();
        assert_ne!(sink.rng, RobotRng::seed_from_u64(5));
        assert_ne!(sink.rng, RobotRng::seed_from_u64(5 ^ TX_SEED_SALT));
    }

    /// The firmware's fixed variants: the authors' walk, kilolib's timing.
    #[derive(Clone, Debug, Hash)]
    struct AuthorsKilolib;

    impl Variants for AuthorsKilolib {
        const WALK: Option<crate::params::WalkParams> = Some(crate::params::WalkParams::AUTHORS);
        const TX_TIMING: Option<TxTiming> = Some(TxTiming::Kilolib);
        const WIDE_ARK: bool = false;
    }

    fn params(walk: crate::params::WalkParams, tx_timing: TxTiming) -> RobotParams {
        use crate::params::{Arena, MotorCalibration};
        use crate::quorum::QuorumRule;
        let time_base = TimeBase { bits: 15, shift: 3 };
        RobotParams {
            uid: 3,
            committed: false,
            arena: Arena {
                width_mm: 600,
                height_mm: 600,
            },
            protocol: ProtocolConfig {
                protocol: Protocol::AnT {
                    mean: crate::timeout::TimeoutMean::from_seconds(60, time_base).unwrap(),
                },
                time_base,
            },
            buffer_capacity: 8,
            threshold: Threshold::from_percent(50).unwrap(),
            rule: QuorumRule::PAPER,
            motors: MotorCalibration::TYPICAL,
            walk,
            tx_period_ticks: 16,
            tx_timing,
        }
    }

    /// A build of fixed variants runs exactly as the run-time choice of the same ones (same
    /// state digest after ticks, quorum frames, position fixes that push the robot back and
    /// broadcasts), and refuses parameters naming others.
    #[test]
    fn fixed_variants_equal_the_run_time_choice() {
        use crate::ark::IndividualFix;
        use crate::params::WalkParams;
        type Fixed = Behaviour<SingleSensor<u16, 8>, (), AuthorsKilolib>;
        type Any = Behaviour<SingleSensor<u16, 8>, ()>;
        let p = params(WalkParams::AUTHORS, TxTiming::Kilolib);
        let mut fixed = Fixed::new_single(p, 11, 5).unwrap();
        let mut any = Any::new_single(p, 11, 5).unwrap();
        let digest = |d: &dyn Fn(&mut Digest)| {
            let mut g = Digest::new();
            d(&mut g);
            g.finish()
        };
        let mut x: u32 = 0x9E37_79B9;
        for now in 5..4000u32 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            fixed.on_tick(now);
            any.on_tick(now);
            if x.is_multiple_of(3) {
                let q = QuorumMessage {
                    committed: x & 8 != 0,
                }
                .encode();
                assert_eq!(
                    fixed.on_frame(q.bytes(), 0, (), now),
                    any.on_frame(q.bytes(), 0, (), now)
                );
            }
            if now.is_multiple_of(10) {
                // Fixes wandering around the arena: the walk arrives, gives up and is pushed.
                let fix = IndividualFix::quantise(
                    3,
                    (x >> 8) as u16 % 600,
                    (x >> 20) as u16 % 600,
                    x as u16,
                )
                .frame()
                .unwrap();
                assert_eq!(
                    fixed.on_frame(fix.bytes(), 0, (), now),
                    any.on_frame(fix.bytes(), 0, (), now)
                );
            }
            assert_eq!(fixed.poll_transmit(now), any.poll_transmit(now));
            if fixed.transmit_due(now) {
                fixed.on_transmitted(now);
                any.on_transmitted(now);
            }
            assert_eq!(fixed.motors(), any.motors(), "tick {now}");
            assert_eq!(fixed.walk_state(), any.walk_state(), "tick {now}");
            assert_eq!(
                digest(&|g| fixed.digest(g)),
                digest(&|g| any.digest(g)),
                "tick {now}"
            );
        }
        assert!(fixed.transmit().sent_count() > 100);
        assert!(fixed.counters().ark_applied > 100);
        let paper = params(WalkParams::PAPER, TxTiming::Kilolib);
        assert_eq!(
            Fixed::new_single(paper, 1, 0).err(),
            Some(ParamError::NotLinked { field: "walk" })
        );
        let authors_timing = params(WalkParams::AUTHORS, TxTiming::Authors);
        assert_eq!(
            fixed.restart(authors_timing, 1, 0),
            Err(ParamError::NotLinked { field: "tx_timing" })
        );
        assert!(Any::new_single(paper, 1, 0).is_ok());
        // A path naming the sink and tag only takes the default, every variant (the fuzz
        // target's spelling).
        assert!(Behaviour::<SingleSensor<u16, 8>, ()>::new_single(paper, 1, 0).is_ok());
    }
}
