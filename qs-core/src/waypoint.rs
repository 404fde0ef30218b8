//! The random-waypoint walk, steered by ARK position fixes, with its give-up timer and the
//! push-back escape.
//!
//! # Frame and units
//! Positions are integer mm in the arena frame: origin at a corner, x along the width, y along
//! the height. Headings are ARK's 15 sectors of 24 degrees: sector `s` means `24 s` degrees
//! counter-clockwise from +x. "Left" is counter-clockwise. (ARK's camera image has y pointing
//! down: whoever encodes fixes maps its frame to this one, see [`crate::ark`].)
//!
//! # The walk (the paper's Section 3 and the authors' setup)
//! - A waypoint is drawn uniformly in the arena, `wall_margin_mm` away from every wall.
//! - On every fix: reached when |dx| and |dy| are both below the arrival tolerance (then a new
//!   waypoint is drawn at once); otherwise straight if the goal is within +-36 degrees of the
//!   heading, else a pivot toward it (left when the goal is counter-clockwise; left also when it
//!   is exactly behind).
//! - A leg's give-up time is the straight-line time at top speed times `give_up_percent`:
//!   `d_mm * 31 * percent / (100 * speed_mm_s)` kilo-ticks, d measured when the leg starts
//!   (paper setup: 4.12 ticks per mm). When it runs out, a new waypoint is drawn.
//! - Push-back: when the distance to the goal is `push_mm` or more above the smallest seen on
//!   this leg, the robot picks left, right or straight with probability 1/3 each and holds it
//!   until the distance is `escape_clear_mm` below its peak during the escape; it then steers
//!   for the same waypoint again, with the leg's smallest distance reset to the current one.
//!   An escape that has not ended so after `escape_limit_ticks` ends anyway (this project's
//!   bound, 0 disables it; see [`crate::params::WalkParams::escape_limit_ticks`]).
//!   The give-up timer keeps running through an escape: a robot pushed for longer than its leg
//!   allows gives up, which is the stall detection the paper describes.
//! - Motion decisions are taken on fixes only (the robot has no odometry); between fixes the
//!   last decision holds. A give-up steers at once from the last fix. Without any fix for
//!   `fix_timeout_ticks`, the robot stops until the next fix, which restarts the leg (same
//!   waypoint, fresh timer).
//!
//! # The authors' walk ([`WalkStyle::Authors`])
//! What the authors' controller does where it differs from the text above:
//! - Waypoints stop `far_wall_margin_mm` short of the far walls (their goal area is not
//!   centred in their walls).
//! - Pushed when the distance to the goal in whole cm (truncated) is above the previous fix's.
//!   The robot draws left, right or straight (1/3 each). Left or right: an *arc*, the turn and
//!   a straight step alternating every [`AUTHORS_ARC_TOGGLE_TICKS`], starting with the turn,
//!   until the first fix whose whole-cm distance is below the previous fix's. Straight: no
//!   manoeuvre at all, the robot keeps steering for the goal.
//! - A waypoint reached or given up during an arc draws a new one, and the arc goes on (their
//!   flag is not cleared there).
//! - The give-up time is computed from the distance truncated to whole cm.
//!
//! All arithmetic is integer: bearings by dot and cross products against a Q14 table of the 15
//! sector directions, distances by an integer square root.

use rand_core::Rng;

use crate::digest::{Digest, StateDigest};
use core::marker::PhantomData;

use crate::params::{AllVariants, RobotParams, Variants, WalkStyle, AUTHORS_ARC_TOGGLE_TICKS};
use crate::timeout::TICKS_PER_SECOND;
use crate::wide::{mul_hi_u32, mul_u32};

/// Heading sectors in a full turn.
pub const SECTORS: u8 = 15;
/// Degrees per heading sector.
pub const SECTOR_DEGREES: u16 = 24;

/// cos(24 s degrees) in Q14, s = 0..15. `i16`: on AVR constant tables are copied into RAM.
const COS_Q14: [i16; 15] = [
    16384, 14968, 10963, 5063, -1713, -8192, -13255, -16026, -16026, -13255, -8192, -1713, 5063,
    10963, 14968,
];
/// sin(24 s degrees) in Q14.
const SIN_Q14: [i16; 15] = [
    0, 6664, 12176, 15582, 16294, 14189, 9630, 3406, -3406, -9630, -14189, -16294, -15582, -12176,
    -6664,
];
/// tan(36 degrees) = 0.72654..., as TAN36_NUM / TAN36_DEN.
const TAN36_NUM: u32 = 72_654;
const TAN36_DEN: u32 = 100_000;

/// The sector nearest to a binary angle (65536 = one turn, counter-clockwise from +x).
pub const fn sector_from_binary_angle(angle: u16) -> u8 {
    let s = ((angle as u32 * SECTORS as u32 + 32_768) >> 16) as u8;
    if s >= SECTORS {
        0
    } else {
        s
    }
}

/// The binary angle of a sector's centre (65536 = one turn); sectors above 14 wrap.
pub const fn sector_binary_angle(sector: u8) -> u16 {
    let s = (sector % SECTORS) as u32;
    ((s * 65_536 + (SECTORS as u32 / 2)) / SECTORS as u32) as u16
}

/// Where the robot is, as the last fix said.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Pose {
    /// x, mm.
    pub x_mm: u16,
    /// y, mm.
    pub y_mm: u16,
    /// Heading sector, 0..=14.
    pub sector: u8,
}

/// What the motors should do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Motion {
    /// Both motors off.
    #[default]
    Stop,
    /// Both motors at their straight duty.
    Straight,
    /// Pivot counter-clockwise (kilolib: left motor only).
    Left,
    /// Pivot clockwise (kilolib: right motor only).
    Right,
}

/// Which part of the walk the robot is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WalkState {
    /// No (recent) position fix: motors stopped.
    AwaitingFix,
    /// Steering for the waypoint.
    ToWaypoint,
    /// Pushed back: holding a random motion until the distance falls.
    Escaping,
}

/// What a fix or a tick changed, for traces and tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WalkEvent {
    /// Nothing beyond steering.
    None,
    /// A leg started after the first fix or after fixes resumed.
    LegStarted,
    /// The waypoint was reached; a new one is drawn.
    Arrived,
    /// The give-up time ran out; a new waypoint is drawn.
    GaveUp,
    /// Pushed back: an escape started.
    Pushed,
    /// The escape ended (the distance fell); heading for the same waypoint again.
    EscapeEnded,
    /// The escape reached `escape_limit_ticks` without the distance falling; heading for the
    /// same waypoint again.
    EscapeTimedOut,
    /// No fix for too long: stopped.
    FixLost,
}

/// `(dx, dy)` goal relative to the robot, and how to steer toward it from `sector`.
pub fn steer(dx: i32, dy: i32, sector: u8) -> Motion {
    let s = (sector % SECTORS) as usize;
    let (c, sn) = (COS_Q14[s] as i32, SIN_Q14[s] as i32);
    // |dx|, |dy| <= 32000 (Arena::MAX_SIDE_MM) and |c|, |s| <= 2^14: both fit i32.
    let dot = dx * c + dy * sn;
    let cross = c * dy - sn * dx;
    if dot > 0 && mul_u32(cross.unsigned_abs(), TAN36_DEN) <= mul_u32(TAN36_NUM, dot as u32) {
        Motion::Straight
    } else if cross >= 0 {
        Motion::Left
    } else {
        Motion::Right
    }
}

/// floor(sqrt(n)), bit by bit (no division).
pub const fn isqrt(n: u32) -> u32 {
    let mut rem = n;
    let mut root = 0u32;
    let mut bit = 1u32 << 30;
    while bit > n {
        bit >>= 2;
    }
    while bit != 0 {
        if rem >= root + bit {
            rem -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    root
}

/// Euclidean distance in mm, rounded to nearest (inputs within +-32000 mm: the squares' sum
/// fits u32).
pub const fn distance_mm(dx: i32, dy: i32) -> u16 {
    let ax = dx.unsigned_abs();
    let ay = dy.unsigned_abs();
    let n = ax * ax + ay * ay;
    let mut r = isqrt(n);
    // sqrt(n) >= r + 1/2 exactly when n > r^2 + r (n and r are integers).
    if n - r * r > r {
        r += 1;
    }
    if r > u16::MAX as u32 {
        u16::MAX
    } else {
        r as u16
    }
}

/// A draw uniform in `lo..=hi` from one random word (multiply-shift; bias below 2^-20).
fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: u16, hi: u16) -> u16 {
    let span = (hi - lo) as u32 + 1;
    lo + mul_hi_u32(rng.next_u32(), span) as u16
}

/// The walk's constants, derived once from [`RobotParams`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct WalkConstants {
    style: WalkStyle,
    x_lo: u16,
    x_hi: u16,
    y_lo: u16,
    y_hi: u16,
    arrival_mm: u16,
    push_mm: u16,
    clear_mm: u16,
    fix_timeout: u16,
    escape_limit: u16,
    /// Give-up kilo-ticks per mm of leg, Q16.
    give_up_q16: u32,
}

/// The random-waypoint walk of one robot: all its state, nothing of the hardware. `V` fixes the
/// walk at build time when it names one.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RandomWaypoint<V = AllVariants> {
    k: WalkConstants,
    pose: Option<Pose>,
    last_fix: u32,
    waypoint: Option<(u16, u16)>,
    leg_start: u32,
    give_up_ticks: u32,
    /// Paper: the smallest distance on this leg; authors: the previous fix's distance.
    best_mm: u16,
    peak_mm: u16,
    escape_start: u32,
    /// The authors' arc: its turn, and the tick of its last switch.
    arc_turn: Motion,
    arc_switched: u32,
    state: WalkState,
    motion: Motion,
    _variants: PhantomData<V>,
}

impl<V: Variants> RandomWaypoint<V> {
    /// A walk waiting for its first fix. `params` must be validated, and with a fixed `V` their
    /// walk must be `V`'s (both are, via [`crate::Behaviour::new`]); `arrival_floor_mm` raises the
    /// arrival tolerance to what the position grid can resolve.
    pub const fn new(params: &RobotParams, arrival_floor_mm: u16) -> Self {
        const fn min(a: u16, b: u16) -> u16 {
            if a < b {
                a
            } else {
                b
            }
        }
        const fn max(a: u16, b: u16) -> u16 {
            if a > b {
                a
            } else {
                b
            }
        }
        let w = params.walk;
        let a = params.arena;
        let give_up_q16 = (TICKS_PER_SECOND * w.give_up_percent as u32 * 65_536)
            / (100
                * if w.straight_speed_mm_s == 0 {
                    1
                } else {
                    w.straight_speed_mm_s as u32
                });
        let margin = w.wall_margin_mm;
        let far = w.far_wall_margin_mm;
        let k = WalkConstants {
            style: w.style,
            x_lo: min(margin, a.width_mm),
            x_hi: max(a.width_mm.saturating_sub(far), min(margin, a.width_mm)),
            y_lo: min(margin, a.height_mm),
            y_hi: max(a.height_mm.saturating_sub(far), min(margin, a.height_mm)),
            arrival_mm: max(w.arrival_mm, arrival_floor_mm),
            push_mm: w.push_mm,
            clear_mm: w.escape_clear_mm,
            fix_timeout: w.fix_timeout_ticks,
            escape_limit: w.escape_limit_ticks,
            give_up_q16,
        };
        RandomWaypoint {
            k,
            pose: None,
            last_fix: 0,
            waypoint: None,
            leg_start: 0,
            give_up_ticks: 0,
            best_mm: 0,
            peak_mm: 0,
            escape_start: 0,
            arc_turn: Motion::Stop,
            arc_switched: 0,
            state: WalkState::AwaitingFix,
            motion: Motion::Stop,
            _variants: PhantomData,
        }
    }

    /// The walk style: `V`'s when it fixes one (a constant the optimiser folds).
    const fn style(&self) -> WalkStyle {
        match V::WALK {
            Some(w) => w.style,
            None => self.k.style,
        }
    }

    /// Kilo-ticks without a fix before the motors stop (0: never), folded like [`Self::style`].
    const fn fix_timeout(&self) -> u16 {
        match V::WALK {
            Some(w) => w.fix_timeout_ticks,
            None => self.k.fix_timeout,
        }
    }

    /// The escape's bound in kilo-ticks (0: none), folded like [`Self::style`].
    const fn escape_limit(&self) -> u16 {
        match V::WALK {
            Some(w) => w.escape_limit_ticks,
            None => self.k.escape_limit,
        }
    }

    /// The current motion decision.
    pub fn motion(&self) -> Motion {
        self.motion
    }

    /// The walk state.
    pub fn state(&self) -> WalkState {
        self.state
    }

    /// The current waypoint (x, y) in mm, once the first fix came.
    pub fn waypoint(&self) -> Option<(u16, u16)> {
        self.waypoint
    }

    /// The last fix.
    pub fn pose(&self) -> Option<Pose> {
        self.pose
    }

    /// Kilo-tick at which the current leg started.
    pub fn leg_start(&self) -> u32 {
        self.leg_start
    }

    /// The current leg's give-up time, kilo-ticks.
    pub fn give_up_ticks(&self) -> u32 {
        self.give_up_ticks
    }

    /// The smallest distance to the waypoint seen on this leg (since the last escape), mm.
    pub fn best_mm(&self) -> u16 {
        self.best_mm
    }

    /// The arrival tolerance in use, mm.
    pub fn arrival_mm(&self) -> u16 {
        self.k.arrival_mm
    }

    /// Give-up time for a leg of `d_mm`, kilo-ticks (rounded to nearest); the authors' walk
    /// truncates the distance to whole cm first.
    pub fn give_up_time(&self, d_mm: u16) -> u32 {
        let d_mm = match self.style() {
            WalkStyle::Paper => d_mm,
            WalkStyle::Authors => d_mm / 10 * 10,
        };
        // d_mm < 2^16 and the factor < 2^32: the rounded product >> 16 is below 2^32.
        ((mul_u32(d_mm as u32, self.k.give_up_q16) + 0x8000) >> 16) as u32
    }

    fn goal_vector(&self, pose: Pose) -> (i32, i32) {
        let (wx, wy) = self.waypoint.unwrap_or((pose.x_mm, pose.y_mm));
        (wx as i32 - pose.x_mm as i32, wy as i32 - pose.y_mm as i32)
    }

    fn draw_waypoint<R: Rng + ?Sized>(&mut self, rng: &mut R) {
        let x = uniform(rng, self.k.x_lo, self.k.x_hi);
        let y = uniform(rng, self.k.y_lo, self.k.y_hi);
        self.waypoint = Some((x, y));
    }

    /// Starts a leg toward the current waypoint from `pose` and steers.
    fn start_leg(&mut self, pose: Pose, now: u32) {
        let (dx, dy) = self.goal_vector(pose);
        let d = distance_mm(dx, dy);
        self.leg_start = now;
        self.give_up_ticks = self.give_up_time(d);
        self.best_mm = d;
        self.state = WalkState::ToWaypoint;
        self.motion = steer(dx, dy, pose.sector);
    }

    fn arrived(&self, dx: i32, dy: i32) -> bool {
        let tol = self.k.arrival_mm as u32;
        dx.unsigned_abs() < tol && dy.unsigned_abs() < tol
    }

    /// A position fix arrived at kilo-tick `now`.
    pub fn on_fix<R: Rng + ?Sized>(&mut self, pose: Pose, now: u32, rng: &mut R) -> WalkEvent {
        self.pose = Some(pose);
        self.last_fix = now;
        if self.waypoint.is_none() {
            self.draw_waypoint(rng);
        }
        if self.state == WalkState::AwaitingFix {
            self.start_leg(pose, now);
            return WalkEvent::LegStarted;
        }
        let (dx, dy) = self.goal_vector(pose);
        if self.arrived(dx, dy) {
            self.draw_waypoint(rng);
            self.new_leg_keeping_arc(pose, now);
            return WalkEvent::Arrived;
        }
        let d = distance_mm(dx, dy);
        if let WalkStyle::Authors = self.style() {
            return self.authors_fix(pose, d, now, rng);
        }
        match self.state {
            WalkState::Escaping => {
                self.peak_mm = self.peak_mm.max(d);
                if d as u32 + self.k.clear_mm as u32 <= self.peak_mm as u32 {
                    self.state = WalkState::ToWaypoint;
                    self.best_mm = d;
                    self.motion = steer(dx, dy, pose.sector);
                    WalkEvent::EscapeEnded
                } else {
                    WalkEvent::None
                }
            }
            _ => {
                if d as u32 >= self.best_mm as u32 + self.k.push_mm as u32 {
                    self.state = WalkState::Escaping;
                    self.peak_mm = d;
                    self.escape_start = now;
                    self.motion = match mul_hi_u32(rng.next_u32(), 3) {
                        0 => Motion::Left,
                        1 => Motion::Right,
                        _ => Motion::Straight,
                    };
                    WalkEvent::Pushed
                } else {
                    self.best_mm = self.best_mm.min(d);
                    self.motion = steer(dx, dy, pose.sector);
                    WalkEvent::None
                }
            }
        }
    }

    /// A new leg from `pose`; in the authors' walk an arc in progress goes on.
    fn new_leg_keeping_arc(&mut self, pose: Pose, now: u32) {
        let arc = self.style() == WalkStyle::Authors && self.state == WalkState::Escaping;
        let motion = self.motion;
        self.start_leg(pose, now);
        if arc {
            self.state = WalkState::Escaping;
            self.motion = motion;
        }
    }

    /// The authors' push detection and arc end, on a fix at distance `d` (not arrived).
    fn authors_fix<R: Rng + ?Sized>(
        &mut self,
        pose: Pose,
        d: u16,
        now: u32,
        rng: &mut R,
    ) -> WalkEvent {
        let (d_cm, prev_cm) = (d / 10, self.best_mm / 10);
        self.best_mm = d;
        let (dx, dy) = self.goal_vector(pose);
        if self.state == WalkState::Escaping {
            if d_cm < prev_cm {
                self.state = WalkState::ToWaypoint;
                self.motion = steer(dx, dy, pose.sector);
                return WalkEvent::EscapeEnded;
            }
            return WalkEvent::None;
        }
        if d_cm > prev_cm {
            let turn = match mul_hi_u32(rng.next_u32(), 3) {
                0 => Motion::Left,
                1 => Motion::Right,
                _ => Motion::Straight,
            };
            if turn != Motion::Straight {
                self.state = WalkState::Escaping;
                self.escape_start = now;
                self.arc_turn = turn;
                self.arc_switched = now;
                self.motion = turn;
                return WalkEvent::Pushed;
            }
        }
        self.motion = steer(dx, dy, pose.sector);
        WalkEvent::None
    }

    /// Time passed to kilo-tick `now`: the give-up timer and the fix watchdog.
    pub fn on_tick<R: Rng + ?Sized>(&mut self, now: u32, rng: &mut R) -> WalkEvent {
        if self.state == WalkState::AwaitingFix {
            return WalkEvent::None;
        }
        if self.fix_timeout() != 0 && now.wrapping_sub(self.last_fix) >= self.fix_timeout() as u32 {
            self.state = WalkState::AwaitingFix;
            self.motion = Motion::Stop;
            return WalkEvent::FixLost;
        }
        let Some(pose) = self.pose else {
            return WalkEvent::None;
        };
        if now.wrapping_sub(self.leg_start) >= self.give_up_ticks {
            self.draw_waypoint(rng);
            self.new_leg_keeping_arc(pose, now);
            return WalkEvent::GaveUp;
        }
        if self.state == WalkState::Escaping
            && self.style() == WalkStyle::Authors
            && now.wrapping_sub(self.arc_switched) >= AUTHORS_ARC_TOGGLE_TICKS as u32
        {
            self.arc_switched = now;
            self.motion = if self.motion == Motion::Straight {
                self.arc_turn
            } else {
                Motion::Straight
            };
        }
        if self.state == WalkState::Escaping
            && self.escape_limit() != 0
            && now.wrapping_sub(self.escape_start) >= self.escape_limit() as u32
        {
            let (dx, dy) = self.goal_vector(pose);
            self.state = WalkState::ToWaypoint;
            self.best_mm = distance_mm(dx, dy);
            self.motion = steer(dx, dy, pose.sector);
            return WalkEvent::EscapeTimedOut;
        }
        WalkEvent::None
    }
}

impl StateDigest for Pose {
    fn digest(&self, d: &mut Digest) {
        let Pose { x_mm, y_mm, sector } = self;
        d.put(x_mm).put(y_mm).put(sector);
    }
}

/// Variant index: Stop 0, Straight 1, Left 2, Right 3.
impl StateDigest for Motion {
    fn digest(&self, d: &mut Digest) {
        d.variant(match self {
            Motion::Stop => 0,
            Motion::Straight => 1,
            Motion::Left => 2,
            Motion::Right => 3,
        });
    }
}

/// Variant index: AwaitingFix 0, ToWaypoint 1, Escaping 2.
impl StateDigest for WalkState {
    fn digest(&self, d: &mut Digest) {
        d.variant(match self {
            WalkState::AwaitingFix => 0,
            WalkState::ToWaypoint => 1,
            WalkState::Escaping => 2,
        });
    }
}

impl StateDigest for WalkConstants {
    fn digest(&self, d: &mut Digest) {
        let WalkConstants {
            style,
            x_lo,
            x_hi,
            y_lo,
            y_hi,
            arrival_mm,
            push_mm,
            clear_mm,
            fix_timeout,
            escape_limit,
            give_up_q16,
        } = self;
        d.put(style)
            .put(x_lo)
            .put(x_hi)
            .put(y_lo)
            .put(y_hi)
            .put(arrival_mm)
            .put(push_mm)
            .put(clear_mm);
        d.put(fix_timeout).put(escape_limit).put(give_up_q16);
    }
}

impl<V> StateDigest for RandomWaypoint<V> {
    fn digest(&self, d: &mut Digest) {
        let RandomWaypoint {
            k,
            pose,
            last_fix,
            waypoint,
            leg_start,
            give_up_ticks,
            best_mm,
            peak_mm,
            escape_start,
            arc_turn,
            arc_switched,
            state,
            motion,
            _variants,
        } = self;
        d.put(k)
            .put(pose)
            .put(last_fix)
            .put(waypoint)
            .put(leg_start)
            .put(give_up_ticks);
        d.put(best_mm)
            .put(peak_mm)
            .put(escape_start)
            .put(arc_turn)
            .put(arc_switched);
        d.put(state).put(motion);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;

    #[test]
    fn direction_table_matches_trigonometry() {
        for s in 0..15usize {
            let a = (s as f64 * 24.0).to_radians();
            assert!((COS_Q14[s] as f64 - 16384.0 * a.cos()).abs() <= 0.5);
            assert!((SIN_Q14[s] as f64 - 16384.0 * a.sin()).abs() <= 0.5);
        }
    }

    #[test]
    fn steering_matches_float_bearing() {
        // Every direction on a fine circle, every sector: straight exactly within +-36 degrees
        // (away from a 0.05 degree band at the boundary), otherwise the shorter way round.
        for s in 0..15u8 {
            for step in 0..3600 {
                let deg = step as f64 / 10.0;
                let (dx, dy) = (
                    (1000.0 * deg.to_radians().cos()).round(),
                    (1000.0 * deg.to_radians().sin()).round(),
                );
                let rel = ((deg - 24.0 * s as f64) % 360.0 + 540.0) % 360.0 - 180.0;
                let m = steer(dx as i32, dy as i32, s);
                if (rel.abs() - 36.0).abs() < 0.1 || (rel.abs() - 180.0).abs() < 0.1 {
                    continue;
                }
                let want = if rel.abs() <= 36.0 {
                    Motion::Straight
                } else if rel > 0.0 {
                    Motion::Left
                } else {
                    Motion::Right
                };
                assert_eq!(m, want, "sector {s}, bearing {deg}");
            }
        }
    }

    #[test]
    fn isqrt_is_exact() {
        for n in (0u32..2_000_000).chain([u32::MAX, u32::MAX - 1, 32_000_000]) {
            let r = isqrt(n) as u64;
            assert!(r * r <= n as u64 && (r + 1) * (r + 1) > n as u64, "{n}");
        }
    }

    #[test]
    fn distance_rounds_to_nearest() {
        for dx in -300i32..=300 {
            for dy in (-300i32..=300).step_by(7) {
                let exact = ((dx * dx + dy * dy) as f64).sqrt();
                assert!(
                    (distance_mm(dx, dy) as f64 - exact).abs() <= 0.5,
                    "{dx},{dy}"
                );
            }
        }
        assert_eq!(distance_mm(4000, -4000), 5657);
        assert_eq!(distance_mm(32000, -32000), 45255);
    }

    #[test]
    fn sector_angles_round_trip() {
        for s in 0..15u8 {
            assert_eq!(sector_from_binary_angle(sector_binary_angle(s)), s);
        }
        // 11.9 degrees is sector 0, 12.1 is sector 1, 354 degrees is sector 0 again.
        let ba = |deg: f64| (deg / 360.0 * 65536.0).round() as u16;
        assert_eq!(sector_from_binary_angle(ba(11.9)), 0);
        assert_eq!(sector_from_binary_angle(ba(12.1)), 1);
        assert_eq!(sector_from_binary_angle(ba(354.0)), 0);
        assert_eq!(sector_from_binary_angle(ba(347.0)), 14);
    }
}
