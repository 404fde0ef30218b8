//! The arena and the robots' bodies: placement, motion from motor commands, and collisions.
//!
//! Positions are in metres with the origin at the arena's lower-left corner; headings in
//! radians, counter-clockwise from +x. Robots are disks of 33 mm. Each step moves every robot
//! by its motor command, then pushes overlapping robots apart and keeps them inside the walls,
//! always in index order, so a step is a pure function of the previous state and the streams.

use qs_core::RobotRng;

use crate::grid::Grid;
use crate::seeds::unit_f64;

/// Body diameter of a Kilobot, metres.
pub const ROBOT_DIAMETER: f64 = 0.033;
/// Body radius, metres.
pub const ROBOT_RADIUS: f64 = ROBOT_DIAMETER / 2.0;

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
    /// Overlap-resolution passes per step.
    pub collision_passes: u8,
}

impl Default for MotionModel {
    fn default() -> Self {
        MotionModel {
            speed: 0.01,
            turn_rate: 45f64.to_radians(),
            noise: 0.05,
            drift: 2f64.to_radians(),
            collision_passes: 3,
        }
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
    /// Distance driven straight, summed over robots, metres.
    pub driven_m: f64,
    /// Overlapping pairs pushed apart, summed over passes and steps.
    pub pushes: u64,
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
        write!(f, "could place only {} of {} robots without overlap", self.placed, self.robots)
    }
}

impl std::error::Error for PlacementError {}

impl World {
    /// `n` robots placed uniformly at random without overlap, headings uniform.
    /// `margin` keeps centres that far from the walls in addition to the body radius.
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
            driven_m: 0.0,
            pushes: 0,
        };
        if wx < 0.0 || wy < 0.0 {
            return Err(PlacementError { robots: n, placed: 0 });
        }
        let mut attempts = 0u32;
        while world.x.len() < n {
            attempts += 1;
            if attempts > 1_000_000 {
                return Err(PlacementError { robots: n, placed: world.x.len() });
            }
            let px = lo + unit_f64(rng) * wx;
            let py = lo + unit_f64(rng) * wy;
            let free = world.x.iter().zip(&world.y).all(|(&ox, &oy)| {
                let (dx, dy) = (px - ox, py - oy);
                dx * dx + dy * dy >= ROBOT_DIAMETER * ROBOT_DIAMETER
            });
            if free {
                world.x.push(px);
                world.y.push(py);
                world.heading.push(unit_f64(rng) * core::f64::consts::TAU);
            }
        }
        Ok(world)
    }

    /// A world with robots at given poses (tests, custom set-ups).
    pub fn from_poses(width: f64, height: f64, poses: &[(f64, f64, f64)], motion: MotionModel) -> World {
        World {
            width,
            height,
            x: poses.iter().map(|p| p.0).collect(),
            y: poses.iter().map(|p| p.1).collect(),
            heading: poses.iter().map(|p| p.2.rem_euclid(core::f64::consts::TAU)).collect(),
            motion,
            grid: Grid::new(width, height, 0.1, poses.len()),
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

    /// Moves robot `i` for `dt` seconds under `drive`, with its actuator noise stream.
    #[inline]
    fn drive_one(&mut self, i: usize, drive: Drive, dt: f64, rng: &mut RobotRng) {
        let m = self.motion;
        let jitter = |rng: &mut RobotRng| 1.0 + m.noise * (2.0 * unit_f64(rng) - 1.0);
        match drive {
            Drive::Stop => {}
            Drive::Straight => {
                let v = m.speed * jitter(rng) * dt;
                self.driven_m += v;
                let h = self.heading[i];
                self.x[i] += v * libm::cos(h);
                self.y[i] += v * libm::sin(h);
                let d = m.drift * (2.0 * unit_f64(rng) - 1.0) * dt;
                self.heading[i] = (h + d).rem_euclid(core::f64::consts::TAU);
            }
            Drive::TurnLeft | Drive::TurnRight => {
                let sign = if drive == Drive::TurnLeft { 1.0 } else { -1.0 };
                let w = sign * m.turn_rate * jitter(rng) * dt;
                self.heading[i] = (self.heading[i] + w).rem_euclid(core::f64::consts::TAU);
            }
        }
    }

    /// One physics step: every robot moves under its drive, then collisions are resolved.
    pub fn step(&mut self, drives: &[Drive], dt: f64, actuator_rngs: &mut [RobotRng]) {
        for i in 0..self.len() {
            self.drive_one(i, drives[i], dt, &mut actuator_rngs[i]);
        }
        self.resolve_collisions();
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
                    let (ux, uy) = if d > 1e-12 { (dx / d, dy / d) } else { (1.0, 0.0) };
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
        let (lo, hx, hy) = (ROBOT_RADIUS, self.width - ROBOT_RADIUS, self.height - ROBOT_RADIUS);
        for i in 0..self.len() {
            self.x[i] = self.x[i].clamp(lo, hx);
            self.y[i] = self.y[i].clamp(lo, hy);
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
        let mut w = World::from_poses(0.1, 0.1, &[(0.09, 0.05, 0.0)], MotionModel::default());
        let mut rngs = vec![RobotRng::seed_from_u64(1)];
        for _ in 0..1000 {
            w.step(&[Drive::Straight], 0.1, &mut rngs);
        }
        assert!(w.x[0] <= 0.1 - ROBOT_RADIUS + 1e-12);
    }
}
