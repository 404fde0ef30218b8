//! The arena and the robots' bodies: placement, motion from motor commands, and contacts.
//!
//! Positions are in metres with the origin at the arena's lower-left corner; headings in
//! radians, counter-clockwise from +x. A robot's position (`x`, `y`) is its *reference point*:
//! what ARK tracks and where its IR transceiver sits. Its body is a 33 mm disk whose centre is
//! `body_offset` ahead of that point. Everything runs in index order, so a step is a pure
//! function of the previous state and the streams.
//!
//! Two contact models ([`ContactModel`]):
//! - **Dynamics** (the authors' ARGoS dynamics2d, default): [`crate::dynamics`]'s impulse
//!   solver. A Kilobot pulls itself toward its commanded velocity with at most 1 mN, so a
//!   driver cannot accelerate a stopped robot it meets, only share its momentum (the pair
//!   goes on at half speed); two drivers do push; bodies slide with friction.
//! - **Push** (this project's earlier model): every robot moves, then overlapping pairs are
//!   pushed apart by half the overlap each, so a driving robot shoves a stationary one.
//!
//! Turns: with `pivot_half_axle` > 0 a one-motor turn rotates the robot about its stationary
//! leg, `pivot_half_axle` to the side of the reference point (ARGoS: the right wheel moves for
//! a left turn, so the robot pivots about its left leg); with 0 it turns on the spot.

use qs_core::RobotRng;

use crate::dynamics::{Body, Command, Dynamics, SolverWork, Walls};
use crate::grid::Grid;
use crate::seeds::unit_f64;

/// Body diameter of a Kilobot, metres.
pub const ROBOT_DIAMETER: f64 = 0.033;
/// Body radius, metres.
pub const ROBOT_RADIUS: f64 = ROBOT_DIAMETER / 2.0;

/// How bodies in contact interact (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ContactModel {
    /// ARGoS dynamics2d's impulse solver with the Kilobot's capped drive ([`crate::dynamics`]).
    #[default]
    Dynamics,
    /// Overlapping pairs pushed apart, half each.
    Push,
}

/// ARGoS Kilobot: the body disk's centre sits 9.2 mm ahead of the wheel axle.
pub const ARGOS_BODY_OFFSET: f64 = 0.0092;
/// ARGoS Kilobot: half the distance between the two legs (interpin 25 mm).
pub const ARGOS_HALF_AXLE: f64 = 0.0125;
/// The authors' walls: boxes 1 cm thick centred on the arena's edge, so 5 mm of each edge is wall.
pub const ARGOS_WALL_INSET: f64 = 0.005;

/// Motion model parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionModel {
    /// Speed with both motors on, m/s.
    pub speed: f64,
    /// Turn rate with one motor on, rad/s.
    pub turn_rate: f64,
    /// Relative actuator noise: each step the speed and turn rate are scaled by a factor
    /// uniform in [1 - noise, 1 + noise].
    pub noise: f64,
    /// Heading drift while going straight, rad/s at most (uniform in [-drift, drift]).
    pub drift: f64,
    /// Overlap-resolution passes per step (push contacts).
    pub collision_passes: u8,
    /// Contact model.
    pub contact: ContactModel,
    /// Body centre ahead of the reference point, metres.
    pub body_offset: f64,
    /// A one-motor turn pivots about a leg this far to the side; 0 = on the spot.
    pub pivot_half_axle: f64,
    /// Each wall's thickness inside the arena's edge, metres.
    pub wall_inset: f64,
}

impl MotionModel {
    /// One actuator draw, uniform in [-1, 1): the jitter of a speed or turn rate and the
    /// drift. Without noise and drift every draw would be multiplied by zero (jitter exactly 1,
    /// drift exactly +-0), and the actuator streams feed nothing else: none is made.
    #[inline]
    fn actuator_draw(&self, rng: &mut RobotRng) -> f64 {
        if self.noise == 0.0 && self.drift == 0.0 {
            0.0
        } else {
            2.0 * unit_f64(rng) - 1.0
        }
    }

    /// The authors' ARGoS Kilobot: 1 cm/s, 45 deg/s about a leg, no actuator noise (their
    /// differential steering has none configured), dynamics2d contacts, offset body, 5 mm walls.
    pub fn authors() -> MotionModel {
        MotionModel {
            speed: 0.01,
            turn_rate: 45f64.to_radians(),
            noise: 0.0,
            drift: 0.0,
            collision_passes: 3,
            contact: ContactModel::Dynamics,
            body_offset: ARGOS_BODY_OFFSET,
            pivot_half_axle: ARGOS_HALF_AXLE,
            wall_inset: ARGOS_WALL_INSET,
        }
    }

    /// This project's earlier model: centred disk turning on the spot, pushing contacts,
    /// +-5 % actuator noise and 2 deg/s drift, walls at the arena's edge.
    pub fn pushing() -> MotionModel {
        MotionModel {
            speed: 0.01,
            turn_rate: 45f64.to_radians(),
            noise: 0.05,
            drift: 2f64.to_radians(),
            collision_passes: 3,
            contact: ContactModel::Push,
            body_offset: 0.0,
            pivot_half_axle: 0.0,
            wall_inset: 0.0,
        }
    }
}

impl Default for MotionModel {
    fn default() -> Self {
        MotionModel::authors()
    }
}

/// What the two vibration motors do, as the behaviour asks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Drive {
    /// Both off.
    #[default]
    Stop,
    /// Both on.
    Straight,
    /// Right motor only: pivots clockwise (kilolib's right turn is (0, turn_right)).
    TurnRight,
    /// Left motor only: pivots counter-clockwise (kilolib's left turn is (turn_left, 0)).
    TurnLeft,
}

impl Drive {
    /// From kilolib-style duty cycles (left, right).
    #[inline]
    pub fn from_motors(left: u8, right: u8) -> Drive {
        match (left > 0, right > 0) {
            (false, false) => Drive::Stop,
            (true, true) => Drive::Straight,
            (true, false) => Drive::TurnLeft,
            (false, true) => Drive::TurnRight,
        }
    }
}

/// A square or rectangular arena with walls, and the robots in it (structure of arrays).
#[derive(Clone, Debug)]
pub struct World {
    /// Arena width (x), metres.
    pub width: f64,
    /// Arena height (y), metres.
    pub height: f64,
    /// Centre x of each robot.
    pub x: Vec<f64>,
    /// Centre y of each robot.
    pub y: Vec<f64>,
    /// Heading of each robot, radians in [0, 2 pi).
    pub heading: Vec<f64>,
    motion: MotionModel,
    grid: Grid,
    /// Each robot's heading with its cosine and sine, as last computed: a heading changes
    /// only while the robot turns, so most steps need no trigonometry at all.
    trig: Vec<HeadingTrig>,
    /// The last one-motor turn angles with their cosine and sine (left and right; constant
    /// without actuator noise).
    turn_trig: [HeadingTrig; 2],
    /// Dynamics contacts: velocities, accumulated impulses, contact candidates.
    dynamics: Dynamics,
    /// Dynamics contacts: this step's commands and heading (cos, sin) per robot (scratch).
    commands: Vec<Command>,
    heading_cs: Vec<[f64; 2]>,
    /// Distance driven straight, summed over robots, metres.
    pub driven_m: f64,
    /// Contacts: overlapping pairs pushed apart (push contacts, summed over passes and steps)
    /// or touching contacts summed over sub-steps (dynamics contacts).
    pub pushes: u64,
}

/// A heading (or turn angle) with its cosine and sine, computed by `libm` once per value.
#[derive(Clone, Copy, Debug)]
struct HeadingTrig {
    angle: f64,
    cos: f64,
    sin: f64,
}

impl HeadingTrig {
    /// A cache entry no finite angle hits.
    const EMPTY: HeadingTrig = HeadingTrig {
        angle: f64::NAN,
        cos: f64::NAN,
        sin: f64::NAN,
    };

    /// `(cos a, sin a)`, recomputed only when `a` is not the cached angle (bit for bit, so the
    /// result is always exactly `libm`'s). `libm::sincos` shares one argument reduction and
    /// gives the bits of `libm::cos` and `libm::sin` (a test in dynamics/trig.rs checks it).
    #[inline]
    fn of(&mut self, a: f64) -> (f64, f64) {
        if self.angle.to_bits() != a.to_bits() {
            let (sin, cos) = libm::sincos(a);
            *self = HeadingTrig { angle: a, cos, sin };
        }
        (self.cos, self.sin)
    }
}

/// `h` wrapped into [0, 2 pi): `rem_euclid`'s value, without its `fmod` when `h` is already
/// in range (`rem_euclid` is the identity there, -0.0 included).
#[inline]
fn wrap_heading(h: f64) -> f64 {
    if (0.0..core::f64::consts::TAU).contains(&h) {
        h
    } else {
        h.rem_euclid(core::f64::consts::TAU)
    }
}

/// Placement failed: the robots do not fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacementError {
    /// Robots asked for.
    pub robots: usize,
    /// Robots placed before giving up.
    pub placed: usize,
}

impl core::fmt::Display for PlacementError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "could place only {} of {} robots without overlap",
            self.placed, self.robots
        )
    }
}

impl std::error::Error for PlacementError {}

impl World {
    /// `n` robots placed uniformly at random without overlapping bodies, headings uniform.
    /// `margin` keeps reference points that far from the arena's edges in addition to the body
    /// radius (the authors: reference points in the central 0.5 m or 1.0 m square of 0.6 m or
    /// 1.1 m walls, i.e. 50 mm = radius + 33.5 mm).
    pub fn place(
        n: usize,
        width: f64,
        height: f64,
        margin: f64,
        motion: MotionModel,
        rng: &mut RobotRng,
    ) -> Result<World, PlacementError> {
        let lo = ROBOT_RADIUS + margin;
        let (wx, wy) = (width - 2.0 * lo, height - 2.0 * lo);
        let mut world = World {
            width,
            height,
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            heading: Vec::with_capacity(n),
            motion,
            grid: Grid::new(width, height, 0.1, n),
            trig: vec![HeadingTrig::EMPTY; n],
            turn_trig: [HeadingTrig::EMPTY; 2],
            dynamics: Dynamics::new(n),
            commands: Vec::with_capacity(n),
            heading_cs: Vec::with_capacity(n),
            driven_m: 0.0,
            pushes: 0,
        };
        if wx < 0.0 || wy < 0.0 {
            return Err(PlacementError {
                robots: n,
                placed: 0,
            });
        }
        let mut attempts = 0u32;
        while world.x.len() < n {
            attempts += 1;
            if attempts > 1_000_000 {
                return Err(PlacementError {
                    robots: n,
                    placed: world.x.len(),
                });
            }
            let px = lo + unit_f64(rng) * wx;
            let py = lo + unit_f64(rng) * wy;
            let ph = unit_f64(rng) * core::f64::consts::TAU;
            let (bx, by) = world.body_at(px, py, ph);
            let free = (0..world.x.len()).all(|j| {
                let (ox, oy) = world.body(j);
                let (dx, dy) = (bx - ox, by - oy);
                dx * dx + dy * dy >= ROBOT_DIAMETER * ROBOT_DIAMETER
            });
            if free {
                world.x.push(px);
                world.y.push(py);
                world.heading.push(ph);
            }
        }
        Ok(world)
    }

    /// A world with robots at given poses (tests, custom set-ups).
    pub fn from_poses(
        width: f64,
        height: f64,
        poses: &[(f64, f64, f64)],
        motion: MotionModel,
    ) -> World {
        World {
            width,
            height,
            x: poses.iter().map(|p| p.0).collect(),
            y: poses.iter().map(|p| p.1).collect(),
            heading: poses
                .iter()
                .map(|p| p.2.rem_euclid(core::f64::consts::TAU))
                .collect(),
            motion,
            grid: Grid::new(width, height, 0.1, poses.len()),
            trig: vec![HeadingTrig::EMPTY; poses.len()],
            turn_trig: [HeadingTrig::EMPTY; 2],
            dynamics: Dynamics::new(poses.len()),
            commands: Vec::with_capacity(poses.len()),
            heading_cs: Vec::with_capacity(poses.len()),
            driven_m: 0.0,
            pushes: 0,
        }
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether there are no robots.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// The body centre of a robot at (x, y) heading `h`.
    #[inline]
    fn body_at(&self, x: f64, y: f64, h: f64) -> (f64, f64) {
        let off = self.motion.body_offset;
        if off == 0.0 {
            (x, y)
        } else {
            let (sin, cos) = libm::sincos(h);
            (x + off * cos, y + off * sin)
        }
    }

    /// Robot `i`'s body centre.
    #[inline]
    pub fn body(&self, i: usize) -> (f64, f64) {
        self.body_at(self.x[i], self.y[i], self.heading[i])
    }

    /// `(cos, sin)` of robot `i`'s heading.
    #[inline]
    fn heading_trig(&mut self, i: usize) -> (f64, f64) {
        if self.trig.len() != self.heading.len() {
            self.trig.resize(self.heading.len(), HeadingTrig::EMPTY);
        }
        self.trig[i].of(self.heading[i])
    }

    /// Moves robot `i` for `dt` seconds under `drive`, with its actuator noise stream.
    #[inline]
    fn drive_one(&mut self, i: usize, drive: Drive, dt: f64, rng: &mut RobotRng) {
        let m = self.motion;
        let draw = |rng: &mut RobotRng| m.actuator_draw(rng);
        match drive {
            Drive::Stop => {}
            Drive::Straight => {
                let v = m.speed * (1.0 + m.noise * draw(rng)) * dt;
                self.driven_m += v;
                let h = self.heading[i];
                let (c, s) = self.heading_trig(i);
                self.x[i] += v * c;
                self.y[i] += v * s;
                let d = m.drift * draw(rng) * dt;
                self.heading[i] = wrap_heading(h + d);
            }
            Drive::TurnLeft | Drive::TurnRight => {
                let (sign, side) = if drive == Drive::TurnLeft {
                    (1.0, 0)
                } else {
                    (-1.0, 1)
                };
                let w = sign * m.turn_rate * (1.0 + m.noise * draw(rng)) * dt;
                let h = self.heading[i];
                if m.pivot_half_axle > 0.0 {
                    // The stationary leg: to the left of the reference point for a left turn.
                    let a = sign * m.pivot_half_axle;
                    let (ch, sh) = self.heading_trig(i);
                    let (px, py) = (self.x[i] - a * sh, self.y[i] + a * ch);
                    let (rx, ry) = (self.x[i] - px, self.y[i] - py);
                    let (c, s) = self.turn_trig[side].of(w);
                    self.x[i] = px + c * rx - s * ry;
                    self.y[i] = py + s * rx + c * ry;
                }
                self.heading[i] = wrap_heading(h + w);
            }
        }
    }

    /// One physics step: every robot moves under its drive, and contacts are resolved by the
    /// contact model.
    pub fn step(&mut self, drives: &[Drive], dt: f64, actuator_rngs: &mut [RobotRng]) {
        match self.motion.contact {
            ContactModel::Push => {
                for i in 0..self.len() {
                    self.drive_one(i, drives[i], dt, &mut actuator_rngs[i]);
                }
                self.resolve_collisions();
            }
            ContactModel::Dynamics => self.step_dynamics(drives, dt, actuator_rngs),
        }
    }

    /// Dynamics contacts: the drives as velocity commands, then dynamics2d's sub-steps.
    fn step_dynamics(&mut self, drives: &[Drive], dt: f64, actuator_rngs: &mut [RobotRng]) {
        let m = self.motion;
        let n = self.len();
        self.grid.rebuild(&self.x, &self.y);
        self.commands.clear();
        self.heading_cs.clear();
        for i in 0..n {
            let mut draw = || m.actuator_draw(&mut actuator_rngs[i]);
            let cmd = match drives[i] {
                Drive::Stop => Command::default(),
                Drive::Straight => {
                    let speed = m.speed * (1.0 + m.noise * draw());
                    self.driven_m += speed * dt;
                    Command {
                        speed,
                        turn: m.drift * draw(),
                    }
                }
                Drive::TurnLeft | Drive::TurnRight => {
                    let sign = if drives[i] == Drive::TurnLeft {
                        1.0
                    } else {
                        -1.0
                    };
                    let rate = m.turn_rate * (1.0 + m.noise * draw());
                    // Pivoting about the stationary leg: the reference point moves forward at
                    // the turn rate times the half axle (ARGoS: v = (vl + vr) / 2).
                    Command {
                        speed: rate * m.pivot_half_axle,
                        turn: sign * rate,
                    }
                }
            };
            self.commands.push(cmd);
            let (c, s) = self.heading_trig(i);
            self.heading_cs.push([c, s]);
        }
        let inset = m.wall_inset;
        self.dynamics.step(
            &mut self.x,
            &mut self.y,
            &mut self.heading,
            &self.heading_cs,
            &self.commands,
            &self.grid,
            Body {
                radius: ROBOT_RADIUS,
                offset: m.body_offset,
            },
            Walls {
                faces: [inset, self.width - inset, inset, self.height - inset],
            },
            dt,
        );
        for h in self.heading.iter_mut() {
            *h = wrap_heading(*h);
        }
        self.pushes = self.dynamics.work.contact_substeps;
    }

    /// The contact solver's workload so far (zero under the kinematic contact models).
    pub fn solver_work(&self) -> SolverWork {
        self.dynamics.work
    }

    /// Robot `i`'s velocity (m/s) and turn rate (rad/s) under dynamics contacts.
    pub fn velocity(&self, i: usize) -> ([f64; 2], f64) {
        self.dynamics.velocity(i)
    }

    /// Pushes overlapping robots apart (each by half the overlap, along the line of centres)
    /// and keeps every body inside the walls. Pairs are visited in index order.
    pub fn resolve_collisions(&mut self) {
        let d2min = ROBOT_DIAMETER * ROBOT_DIAMETER;
        for _ in 0..self.motion.collision_passes {
            self.grid.rebuild(&self.x, &self.y);
            let mut moved = false;
            for i in 0..self.len() {
                let (cx, cy) = self.grid.cell_of(self.x[i], self.y[i]);
                for j in self.grid.neighbours(cx, cy) {
                    let j = j as usize;
                    if j <= i {
                        continue;
                    }
                    let (dx, dy) = (self.x[j] - self.x[i], self.y[j] - self.y[i]);
                    let d2 = dx * dx + dy * dy;
                    if d2 >= d2min {
                        continue;
                    }
                    let d = d2.sqrt();
                    // Coincident centres: separate along x, lower index to the left.
                    let (ux, uy) = if d > 1e-12 {
                        (dx / d, dy / d)
                    } else {
                        (1.0, 0.0)
                    };
                    let push = 0.5 * (ROBOT_DIAMETER - d);
                    self.x[i] -= ux * push;
                    self.y[i] -= uy * push;
                    self.x[j] += ux * push;
                    self.y[j] += uy * push;
                    moved = true;
                    self.pushes += 1;
                }
            }
            self.clamp_to_walls();
            if !moved {
                break;
            }
        }
    }

    fn clamp_to_walls(&mut self) {
        let inset = self.motion.wall_inset + ROBOT_RADIUS;
        for i in 0..self.len() {
            let (bx, by) = self.body(i);
            self.x[i] += bx.clamp(inset, self.width - inset) - bx;
            self.y[i] += by.clamp(inset, self.height - inset) - by;
        }
    }

    /// Rebuckets the neighbour grid for the current positions.
    pub fn rebuild_grid(&mut self) {
        self.grid.rebuild(&self.x, &self.y);
    }

    /// The neighbour grid as last rebuilt.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drive_mapping() {
        assert_eq!(Drive::from_motors(0, 0), Drive::Stop);
        assert_eq!(Drive::from_motors(70, 70), Drive::Straight);
        assert_eq!(Drive::from_motors(70, 0), Drive::TurnLeft);
        assert_eq!(Drive::from_motors(0, 70), Drive::TurnRight);
    }

    #[test]
    fn walls_hold() {
        let mut w = World::from_poses(0.1, 0.1, &[(0.09, 0.05, 0.0)], MotionModel::pushing());
        let mut rngs = vec![RobotRng::seed_from_u64(1)];
        for _ in 0..1000 {
            w.step(&[Drive::Straight], 0.1, &mut rngs);
        }
        assert!(w.x[0] <= 0.1 - ROBOT_RADIUS + 1e-12);
    }
}
