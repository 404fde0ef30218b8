//! One run: the world, the channel, ARK and N robots running qs-core, for `duration_s`
//! simulated seconds, observed once per second.
//!
//! # Order of one physics step (of 1 / `steps_per_second` s, the control step)
//! 1. Each robot's controller runs every kilo-tick that falls in the step (31 per second).
//! 2. The bodies move under the motor commands; contacts and walls are resolved.
//! 3. ARK sends the messages that are due.
//! 4. Every robot is polled once for a frame ([`Behaviour::poll_transmit`]; the authors'
//!    `talk()` prepares one there). Those with a frame whose kilolib transmit clock allows
//!    ([`crate::kilolib`]) contend for the channel; delivered frames reach the receivers'
//!    controllers; senders that lost contention retry at the next step.
//! 5. At the end of every simulated second, every robot's bank is observed.
//!
//! Everything is in index order and every random draw comes from a named stream
//! ([`crate::seeds`]), so a run is a pure function of (experiment, scenario, run index).

use qs_core::behaviour::Behaviour;
use qs_core::params::{Arena, MotorCalibration, RobotParams, TxTiming, WalkParams};
use qs_core::{QuorumRule, RobotRng, Threshold, TICKS_PER_SECOND};
use rand_core::Rng;

use crate::ark::{fix_period_us, ArkModel, ArkSchedule, ArkStartup};
use crate::bank::{g_index_of_rank, Bank, SenderMarks};
use crate::channel::{Channel, Delivery};
use crate::experiment::Model;
use crate::experiment::{Experiment, Scenario};
use crate::kilolib::TxClock;
use crate::metrics::{RunAccumulator, RunResult};
use crate::seeds::{name_hash, stream_seed, Purpose, RunSeeds};
use crate::trace::TraceRecorder;
use crate::world::{Drive, World};
use qs_core::trace::{TraceHeader, TraceInput};

/// Why a run could not be simulated.
#[derive(Debug)]
pub enum SimError {
    /// The robots do not fit the arena.
    Placement(crate::world::PlacementError),
    /// The protocol configurations were refused by qs-core.
    Protocols(qs_core::ConfigError),
    /// The robot parameters were refused by qs-core.
    Params(qs_core::ParamError),
    /// The scenario's first tau (the robot's own LED threshold) is not a percentage.
    Threshold(u8),
    /// The scenario has no tau to show.
    NoThreshold,
    /// B_M is not one of the compiled capacities.
    Capacity(u16),
}

impl core::fmt::Display for SimError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SimError::Placement(e) => write!(f, "placement: {e}"),
            SimError::Protocols(e) => write!(f, "protocol configurations: {e}"),
            SimError::Params(e) => write!(f, "robot parameters: {e}"),
            SimError::Threshold(t) => write!(f, "tau = {t} % is not in 0..=100"),
            SimError::NoThreshold => write!(f, "the scenario lists no tau"),
            SimError::Capacity(c) => write!(f, "buffer capacity B_M = {c} is not compiled in"),
        }
    }
}

impl std::error::Error for SimError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SimError::Placement(e) => Some(e),
            SimError::Protocols(e) => Some(e),
            SimError::Params(e) => Some(e),
            _ => None,
        }
    }
}

/// Counters of one run, for benchmarks and sanity checks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunStats {
    /// Frames that went on the air.
    pub frames_sent: u64,
    /// Frames delivered to a receiver.
    pub receptions: u64,
    /// Transmit attempts that lost contention.
    pub busy: u64,
    /// ARK fixes delivered.
    pub fixes: u64,
    /// Distance driven straight by all robots, millimetres.
    pub driven_mm: u64,
    /// Overlapping pairs pushed apart (push contacts) or touching contacts summed over
    /// sub-steps (dynamics contacts).
    pub pushes: u64,
    /// Robot frames received from [`CALIBRATION_FROM_S`] on (the authors' calibration window).
    pub late_receptions: u64,
    /// Successful sends from [`CALIBRATION_FROM_S`] on.
    pub late_frames_sent: u64,
    /// Robot-seconds from [`CALIBRATION_FROM_S`] on.
    pub late_robot_s: u64,
    /// The contact solver's workload (dynamics contacts; zero otherwise).
    pub solver: crate::dynamics::SolverWork,
}

/// Start of the window the calibration rates are measured in (the authors measured
/// t >= 100 s).
pub const CALIBRATION_FROM_S: u64 = 100;

/// A random permutation of 0..n (Fisher-Yates).
fn permutation(n: usize, rng: &mut RobotRng) -> Vec<u16> {
    let mut v: Vec<u16> = (0..n as u16).collect();
    for i in (1..n).rev() {
        let j = (((rng.next_u64() >> 32) * (i as u64 + 1)) >> 32) as usize;
        v.swap(i, j);
    }
    v
}

/// Simulates run `run` of `scenario`.
pub fn simulate(
    exp: &Experiment,
    scenario: &Scenario,
    run: u32,
) -> Result<(RunResult, RunStats), SimError> {
    let mut no_traces = TraceRecorder::default();
    simulate_traced(exp, scenario, run, &mut no_traces)
}

/// Sees a run after every step without changing it (the replay records with one, see
/// [`crate::replay`]); `()` sees nothing and compiles away.
pub trait StepObserver {
    /// Whether [`StepObserver::on_step`] reads the robots' sensors (their banks' buffers or
    /// estimates): then every bank is settled ([`Bank::settle`]) before each call, so that it
    /// reads every reception so far.
    const READS_SENSORS: bool = true;
    /// Called for step 0 (the placement, before any tick) and at the end of every step, with
    /// that step's receptions.
    fn on_step<const CAP: usize>(
        &mut self,
        step: u64,
        world: &World,
        robots: &[Behaviour<Bank<CAP>, u16>],
        deliveries: &[Delivery],
    );
}

impl StepObserver for () {
    const READS_SENSORS: bool = false;
    #[inline(always)]
    fn on_step<const CAP: usize>(
        &mut self,
        _: u64,
        _: &World,
        _: &[Behaviour<Bank<CAP>, u16>],
        _: &[Delivery],
    ) {
    }
}

/// Simulates run `run` of `scenario`, recording every behaviour input of the robots `traces`
/// was built for (see [`crate::trace`]).
pub fn simulate_traced(
    exp: &Experiment,
    scenario: &Scenario,
    run: u32,
    traces: &mut TraceRecorder,
) -> Result<(RunResult, RunStats), SimError> {
    simulate_observed(exp, scenario, run, traces, &mut ())
}

/// [`simulate_traced`] with an observer of every step; dispatches on B_M (the sensors' const
/// capacity).
pub fn simulate_observed<O: StepObserver>(
    exp: &Experiment,
    scenario: &Scenario,
    run: u32,
    traces: &mut TraceRecorder,
    observer: &mut O,
) -> Result<(RunResult, RunStats), SimError> {
    macro_rules! dispatch {
        ($($cap:literal),*) => {
            match scenario.buffer_max {
                $($cap => simulate_cap::<$cap, O>(exp, scenario, run, traces, observer),)*
                other => Err(SimError::Capacity(other)),
            }
        };
    }
    dispatch!(4, 9, 14, 19, 24, 29, 39, 49, 74, 99, 149, 199, 254)
}

/// The robots, driven only through methods that also record each behaviour input when a trace
/// is being made ([`crate::trace`]): the step loop's one place that knows about recording.
struct Robots<'a, const CAP: usize> {
    all: Vec<Behaviour<Bank<CAP>, u16>>,
    rec: &'a mut TraceRecorder,
    /// Some robot is traced (the inputs are only built then).
    tracing: bool,
}

impl<const CAP: usize> Robots<'_, CAP> {
    fn add(&mut self, robot: Behaviour<Bank<CAP>, u16>, header: TraceHeader) {
        if self.tracing {
            self.rec.header(self.all.len(), &header);
        }
        self.all.push(robot);
    }

    #[inline]
    fn tick(&mut self, i: usize, now: u32) {
        self.all[i].on_tick(now);
        if self.tracing {
            self.rec.input(i, TraceInput::Tick { now });
        }
    }

    #[inline]
    fn frame(&mut self, i: usize, bytes: &[u8; 12], distance_mm: u8, from: u16, now: u32) {
        self.all[i].on_frame(bytes, distance_mm, from, now);
        if self.tracing {
            self.rec.input(
                i,
                TraceInput::Frame {
                    now,
                    distance_mm,
                    bytes: *bytes,
                },
            );
        }
    }

    #[inline]
    fn poll(&mut self, i: usize, now: u32) -> bool {
        let ready = self.all[i].poll_transmit(now);
        if self.tracing {
            self.rec.input(i, TraceInput::Poll { now });
        }
        ready
    }

    #[inline]
    fn transmitted(&mut self, i: usize, now: u32) {
        self.all[i].on_transmitted(now);
        if self.tracing {
            self.rec.input(i, TraceInput::Transmitted { now });
        }
    }

    #[inline]
    fn busy(&mut self, i: usize, now: u32) {
        self.all[i].on_channel_busy(now);
        if self.tracing {
            self.rec.input(i, TraceInput::ChannelBusy { now });
        }
    }
}

fn simulate_cap<const CAP: usize, O: StepObserver>(
    exp: &Experiment,
    sc: &Scenario,
    run: u32,
    rec: &mut TraceRecorder,
    observer: &mut O,
) -> Result<(RunResult, RunStats), SimError> {
    let f = &exp.file;
    let n = sc.shape.n as usize;
    let seeds = RunSeeds {
        master: f.seed,
        scenario: name_hash(&sc.shape.scenario),
        run,
    };
    let sps = f.steps_per_second as u64;
    let dt = 1.0 / sps as f64;

    let mut world = World::place(
        n,
        sc.width_m,
        sc.height_m,
        f.placement_margin_m,
        exp.motion,
        &mut seeds.rng(0, Purpose::Placement as u64),
    )
    .map_err(SimError::Placement)?;
    let ranks = permutation(n, &mut seeds.rng(0, Purpose::Ranks as u64));
    let g_percents = &sc.shape.g_percents;
    // One table for the run, shared by every robot's bank.
    let g_index_of: std::sync::Arc<[u8]> = ranks
        .iter()
        .map(|&r| g_index_of_rank(r, n as u16, g_percents))
        .collect();
    // The commitment bit on the air (and the robot's own LED) follows the first G; the
    // observations use the ranks for every G (see crate::bank).
    let reference_committed = |i: usize| g_index_of[i] == 0;

    let arena = Arena {
        width_mm: (sc.width_m * 1000.0).round() as u16,
        height_mm: (sc.height_m * 1000.0).round() as u16,
    };
    // The robots' own threshold (their LED's quorum bit): the first tau, never a default.
    let threshold = match sc.shape.tau_percents.first() {
        Some(&t) => Threshold::from_percent(t).ok_or(SimError::Threshold(t))?,
        None => return Err(SimError::NoThreshold),
    };
    let (walk, tx_timing) = match exp.model {
        Model::Authors => (WalkParams::AUTHORS, TxTiming::Authors),
        Model::PaperText => (WalkParams::PAPER, TxTiming::Kilolib),
    };
    let mut robots = Robots {
        all: Vec::with_capacity(n),
        tracing: !rec.is_empty(),
        rec,
    };
    for i in 0..n {
        let rng_for = |family: usize| seeds.rng(i as u32, Purpose::Protocol as u64 + family as u64);
        let bank = Bank::<CAP>::new(&sc.protocols, rng_for, &g_index_of, i, 0)
            .map_err(SimError::Protocols)?;
        let params = RobotParams {
            uid: i as u16,
            committed: reference_committed(i),
            arena,
            protocol: sc.protocols[0],
            buffer_capacity: CAP as u8,
            threshold,
            rule: exp.rule,
            motors: MotorCalibration::TYPICAL,
            walk: WalkParams {
                straight_speed_mm_s: (f.speed_m_s * 1000.0).round().clamp(1.0, 255.0) as u8,
                turn_speed_deg_s: f.turn_deg_s.round().clamp(1.0, 255.0) as u8,
                ..walk
            },
            tx_period_ticks: f.tx_period_ticks,
            tx_timing,
        };
        let params = params.validate().map_err(SimError::Params)?;
        let seed = stream_seed(
            seeds.master,
            seeds.scenario,
            run,
            i as u32,
            Purpose::Behaviour as u64,
        );
        let robot: Behaviour<Bank<CAP>, u16> =
            Behaviour::new(params, bank, seed).map_err(SimError::Params)?;
        let header = TraceHeader {
            params,
            seed,
            start: 0,
        };
        robots.add(robot, header);
    }
    let mut actuator_rngs: Vec<RobotRng> = (0..n)
        .map(|i| seeds.rng(i as u32, Purpose::Actuators as u64))
        .collect();
    let mut channel_rngs: Vec<RobotRng> = (0..n)
        .map(|i| seeds.rng(i as u32, Purpose::Channel as u64))
        .collect();
    let schedule = match exp.model {
        Model::Authors => ArkSchedule::Authors,
        Model::PaperText => ArkSchedule::Phased,
    };
    let startup = ArkStartup {
        tau_percent: sc.shape.tau_percents[0],
    };
    let period = fix_period_us(n, f.ark_min_period_s, f.ark_slot_s);
    let mut ark = ArkModel::new(
        n,
        arena,
        period,
        schedule,
        startup,
        &mut seeds.rng(0, Purpose::Ark as u64),
    );
    let mut tx_clock = match exp.model {
        Model::Authors => TxClock::new(n, 1_000_000 / sps),
        Model::PaperText => TxClock::always_ready(n),
    };
    let mut committed = vec![false; n];
    let mut channel = Channel::new(exp.channel, n);

    let mut acc = RunAccumulator::new(&sc.shape, run);
    let mut stats = RunStats::default();
    let mut drives = vec![Drive::Stop; n];
    let mut pending: Vec<u32> = Vec::with_capacity(n);
    let mut frames: Vec<[u8; 12]> = vec![[0; 12]; n];
    let n_g = g_percents.len();
    let mut max_percent = vec![None; n_g];
    let mut diversity = vec![0u64; sc.protocols.len()];
    // The banks' scratch of senders seen in one buffer (see Bank::observe_changed).
    let mut sender_marks = SenderMarks::new(&g_index_of);
    let rule: QuorumRule = exp.rule;
    let ticks_at = |step: u64| (step * TICKS_PER_SECOND as u64 / sps) as u32;
    observer.on_step(0, &world, &robots.all, &[]);

    for step in 1..=(f.duration_s as u64 * sps) {
        let (from, now) = (ticks_at(step - 1), ticks_at(step));
        tx_clock.step();
        for (i, drive) in drives.iter_mut().enumerate() {
            for t in from + 1..=now {
                robots.tick(i, t);
            }
            // The 15 ms spin-up kick at 255 is below the step's resolution and not modelled.
            let m = robots.all[i].motors();
            *drive = Drive::from_motors(m.left, m.right);
        }
        world.step(&drives, dt, &mut actuator_rngs);

        let now_us = step * 1_000_000 / sps;
        if ark.any_due(now_us) {
            for (c, r) in committed.iter_mut().zip(&robots.all) {
                *c = r.committed();
            }
        }
        ark.fixes_due(now_us, &world.x, &world.y, &world.heading, &committed);
        for (frame, ids, len) in &ark.frames {
            for &id in &ids[..*len as usize] {
                robots.frame(id as usize, frame.bytes(), 0, u16::MAX, now);
                stats.fixes += 1;
            }
        }

        pending.clear();
        for i in 0..n {
            let ready = robots.poll(i, now);
            if ready && tx_clock.ready(i) {
                pending.push(i as u32);
            }
        }
        if !pending.is_empty() {
            world.rebuild_grid();
            channel.step(
                world.grid(),
                &world.x,
                &world.y,
                &pending,
                dt,
                &mut channel_rngs,
            );
            for &s in &channel.sent {
                frames[s as usize] = *robots.all[s as usize].message().bytes();
            }
            for d in &channel.deliveries {
                let bytes = &frames[d.from as usize];
                robots.frame(d.to as usize, bytes, d.distance_mm, d.from as u16, now);
            }
            stats.frames_sent += channel.sent.len() as u64;
            stats.receptions += channel.deliveries.len() as u64;
            if step > CALIBRATION_FROM_S * sps {
                stats.late_frames_sent += channel.sent.len() as u64;
                stats.late_receptions += channel.deliveries.len() as u64;
            }
            let mut k = 0;
            for &i in &pending {
                if channel.sent.get(k) == Some(&i) {
                    robots.transmitted(i as usize, now);
                    tx_clock.sent(i as usize);
                    k += 1;
                } else {
                    robots.busy(i as usize, now);
                    tx_clock.busy(i as usize);
                    stats.busy += 1;
                }
            }
        }

        if step % sps == 0 {
            let t = (step / sps) as u32;
            // Only the configurations whose buffer took a message in this second are evaluated;
            // the accumulator keeps every other (robot, configuration) at its last state.
            acc.begin_second(t);
            diversity.iter_mut().for_each(|d| *d = 0);
            for (i, robot) in robots.all.iter_mut().enumerate() {
                robot.sink_mut().observe_changed(
                    rule,
                    &mut max_percent,
                    &mut diversity,
                    &mut sender_marks,
                    |c, mp, stored| {
                        acc.observe_robot(t, i as u16, c, mp, stored >= rule.min_messages)
                    },
                );
            }
            for (c, &d) in diversity.iter().enumerate() {
                acc.observe_diversity(t, c, d);
            }
        }
        if O::READS_SENSORS {
            robots.all.iter_mut().for_each(|r| r.sink_mut().settle());
        }
        // `channel.deliveries` holds this step's receptions only if someone transmitted.
        observer.on_step(
            step,
            &world,
            &robots.all,
            if pending.is_empty() {
                &[]
            } else {
                &channel.deliveries
            },
        );
    }
    stats.late_robot_s = n as u64 * (f.duration_s as u64).saturating_sub(CALIBRATION_FROM_S);
    stats.driven_mm = (world.driven_m * 1000.0) as u64;
    stats.pushes = world.pushes;
    stats.solver = world.solver_work();
    Ok((acc.finish(), stats))
}
