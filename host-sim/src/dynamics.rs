//! The contact dynamics the authors' Kilobots live in: ARGoS's dynamics2d engine (Chipmunk
//! 6.0.1) with the Kilobot model of their plugin, re-derived here as a small impulse solver.
//!
//! What it reproduces (facts from ilpincy/argos3's dynamics2d engine and velocity control, and
//! Fabio930/argos3-kilobot's `dynamics2d_kilobot_model.cpp` and `.argos` files):
//! - Each 100 ms control step is 10 physics sub-steps of 10 ms; each sub-step integrates the
//!   positions with the current velocities, finds the contacts, then runs 10 solver iterations
//!   over the contacts and the robots' drive constraints, warm-started with the impulses the
//!   previous sub-step accumulated.
//! - A Kilobot is a 10 g body whose centre of gravity is its reference point (the axle); its
//!   33 mm disk sits 9.2 mm ahead. Its moment of inertia is Chipmunk's circle moment with the
//!   diameter passed as the radius, as the plugin does.
//! - The drive: the body is tied to a kinematic "control body" moving at the commanded
//!   velocity by a velocity-only pivot joint and gear joint whose impulses are capped at
//!   0.001 N and 0.001 N m times the sub-step. So a robot pulls itself toward its command with
//!   at most 1 mN, and holds still with at most 1 mN: one robot cannot shove another, two can;
//!   a robot takes 10 sub-steps to reach 1 cm/s from rest.
//! - The command's direction is the heading at the start of the control step (ARGoS sets it
//!   once per step), so within a step a turning robot translates straight while it rotates.
//! - Contacts are inelastic with Coulomb friction: 0.7 x 0.7 between robots (the `.argos`
//!   friction), 0.7 x 0.1 against the walls (ARGoS's static boxes). Overlap is never pushed
//!   out: Chipmunk's default slop (0.1, in ARGoS's metres) exceeds any overlap, so a contact
//!   only removes the approach velocity.
//!
//! What it does not: Chipmunk's iteration order over contacts (that of its spatial index) is
//! replaced by pair order, and a contact's impulses are forgotten as soon as it separates
//! (Chipmunk keeps a separated arbiter for 3 steps). Everything is a pure function of the
//! state, in index order.

use crate::grid::Grid;

mod detect;
mod lanes;
mod trig;
use lanes::{ChainIsland, ChainLanes, LaneGroup, PairLanes, CHAIN_LANES, LANES};

/// Sub-steps per control step (ARGoS's default `iterations`).
pub const SUBSTEPS: u32 = 10;
/// Solver iterations per sub-step (Chipmunk's default).
pub const SOLVER_ITERATIONS: u32 = 10;
/// Kilobot mass, kg.
pub const MASS: f64 = 0.01;
/// Drive force and torque caps, N and N m.
pub const MAX_FORCE: f64 = 0.001;
/// See [`MAX_FORCE`].
pub const MAX_TORQUE: f64 = 0.001;
/// Friction coefficient between two robots (0.7 each, multiplied as Chipmunk does).
pub const ROBOT_FRICTION: f64 = 0.7 * 0.7;
/// Friction coefficient between a robot and a wall (0.7 x ARGoS's 0.1 for static boxes).
pub const WALL_FRICTION: f64 = 0.7 * 0.1;
/// Body pairs closer than a diameter plus this at a control step's start are solved together
/// for the whole step: no body centre moves 2.5 mm in 100 ms (1 cm/s plus 9.2 mm x 45 deg/s).
const CANDIDATE_MARGIN: f64 = 0.005;

/// General islands solved side by side (see [`Dynamics::solve_local_islands`]): eight
/// overlap better than two, three or four (alternated timings, README).
const LOCAL_TOGETHER: usize = 8;

/// Fewest three-robot chains in a sub-step for them to go to the chain lanes.
const MIN_CHAINS: usize = 2;

/// A wall, as the `j` of a contact: `WALL + side` (left, right, bottom, top).
const WALL: u32 = u32::MAX - 3;

/// What a robot's drive asks for this control step: forward speed of the reference point
/// (m/s, along the heading) and turn rate (rad/s, counter-clockwise).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Forward speed, m/s.
    pub speed: f64,
    /// Turn rate, rad/s.
    pub turn: f64,
}

/// A contact candidate for this control step, with its accumulated impulses.
#[derive(Clone, Copy, Debug)]
struct Contact {
    i: u32,
    /// The other robot, or `WALL + side`.
    j: u32,
    /// Accumulated normal and tangent impulses (warm start), N s.
    jn: f64,
    jt: f64,
    /// Whether the bodies touch this sub-step (`at` is valid only then).
    touching: bool,
    at: ContactPoint,
}

/// A touching contact's geometry and effective masses for one sub-step.
#[derive(Clone, Copy, Debug, Default)]
struct ContactPoint {
    /// Unit normal from body `i` toward the other.
    n: [f64; 2],
    /// The contact point relative to each reference point, turned a quarter turn
    /// counter-clockwise, (-r_y, r_x): a turn rate times it is the point's velocity, and its
    /// dot product with an impulse is the impulse's moment, with the same bits as the cross
    /// product (`a - b` is `a + (-b)` and `x (-y)` is `-(x y)` in IEEE arithmetic).
    r1_perp: [f64; 2],
    r2_perp: [f64; 2],
    /// Effective masses along the normal and the tangent.
    n_mass: f64,
    t_mass: f64,
    friction: f64,
}

/// A robot's velocity and drive impulses, together: the solver loads and stores them together,
/// from one cache line and with one index test.
#[derive(Clone, Copy, Debug, Default)]
struct Motion {
    /// Linear velocity of the reference point, m/s.
    v: [f64; 2],
    /// Angular velocity, rad/s.
    w: f64,
    /// Accumulated drive impulse (pivot joint), N s.
    j_lin: [f64; 2],
    /// Accumulated drive angular impulse (gear joint), N m s.
    j_ang: f64,
}

/// The velocity state and solver scratch for every robot.
#[derive(Clone, Debug, Default)]
pub struct Dynamics {
    /// Each robot's velocity and drive impulses.
    motion: Vec<Motion>,
    /// This step's candidates, sorted by (i, j).
    contacts: Vec<Contact>,
    /// The previous step's, for carrying impulses over.
    previous: Vec<Contact>,
    /// Robots in at least one candidate this step.
    active: Vec<bool>,
    active_list: Vec<u32>,
    /// Scratch: body centres at the step's start, for finding the candidates.
    centre: Vec<[f64; 2]>,
    /// Scratch: the same centres in the grid's item order, so that a row of cells reads
    /// them contiguously.
    centre_by_slot: Vec<[f64; 2]>,
    /// Scratch: one robot's neighbours within reach and above it, before they are sorted.
    near: Vec<u32>,
    /// Scratch: heading cosines and sines of active robots this sub-step.
    cs: Vec<[f64; 2]>,
    /// Scratch: whether each active robot touches something this sub-step.
    touching: Vec<bool>,
    /// Scratch: the active robots that turned this sub-step.
    turning: Vec<u32>,
    /// Scratch for the islands: union-find roots, island numbers, and the islands' robots
    /// and contact indices with their start offsets.
    root: Vec<u32>,
    island_of: Vec<u32>,
    island_robots: Vec<u32>,
    island_contacts: Vec<u32>,
    island_start: Vec<u32>,
    island_cstart: Vec<u32>,
    fill: Vec<u32>,
    /// Scratch for the islands: the touching robots, and the touching contacts as (index,
    /// robot, other robot or wall).
    touched: Vec<u32>,
    touched_contacts: Vec<[u32; 3]>,
    /// The general islands being solved side by side: their robots and contacts one island
    /// after another, and each robot's place in its island.
    nodes: Vec<Node>,
    links: Vec<Link>,
    local_of: Vec<u32>,
    /// The two-robot islands waiting to be solved in SIMD lanes: a field, not a local of
    /// `solve_islands`, so that it is not zeroed (2.6 kB) every sub-step.
    pair_lanes: PairLanes,
    /// The three-robot chains waiting to be solved in SIMD lanes (a field for the same reason).
    chain_lanes: ChainLanes,
    /// How much solving the run has needed so far.
    pub work: SolverWork,
}

/// The contact solver's workload, summed over a run: what any implementation of this model
/// has to compute, whatever its speed (`host-sim bench` divides it by robot-seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SolverWork {
    /// Control steps.
    pub steps: u64,
    /// Robots integrated sub-step by sub-step (within reach of something), summed over steps.
    pub active_robot_steps: u64,
    /// Touching contacts whose geometry was computed, summed over sub-steps.
    pub contact_substeps: u64,
    /// Islands solved, summed over sub-steps.
    pub islands: u64,
    /// Solver iterations, summed over islands.
    pub iterations: u64,
    /// Drive (pivot and gear joint) solves: robots times iterations, summed over islands.
    pub drive_solves: u64,
    /// Contact solves: touching contacts times iterations, summed over islands.
    pub contact_solves: u64,
}

impl SolverWork {
    /// One island solved in `iterations` iterations over its `robots` and `contacts`.
    #[inline(always)]
    fn count_island(&mut self, iterations: u64, robots: usize, contacts: usize) {
        self.islands += 1;
        self.iterations += iterations;
        self.drive_solves += iterations * robots as u64;
        self.contact_solves += iterations * contacts as u64;
    }
}

/// The arena's walls as the solver needs them.
#[derive(Clone, Copy, Debug)]
pub struct Walls {
    /// Inner faces: left, right, bottom, top (metres).
    pub faces: [f64; 4],
}

/// Geometry of a Kilobot body relative to its reference point.
#[derive(Clone, Copy, Debug)]
pub struct Body {
    /// Body radius, m.
    pub radius: f64,
    /// Body centre ahead of the reference point, m.
    pub offset: f64,
}

impl Body {
    /// Moment of inertia about the reference point: Chipmunk's `cpMomentForCircle(m, 0, 2 r,
    /// offset)` = m (0.5 (2r)^2 + offset^2), as ARGoS's Kilobot model calls it.
    pub fn moment(&self) -> f64 {
        let d = 2.0 * self.radius;
        MASS * (0.5 * d * d + self.offset * self.offset)
    }
}

#[inline]
fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

impl Dynamics {
    /// State for `n` robots at rest.
    pub fn new(n: usize) -> Dynamics {
        Dynamics {
            motion: vec![Motion::default(); n],
            active: vec![false; n],
            // Without overlap a body has at most 6 neighbours within reach (each pair listed
            // once) and 2 walls: the step loop grows these only for a crowd packed deeper.
            contacts: Vec::with_capacity(6 * n),
            previous: Vec::with_capacity(6 * n),
            active_list: Vec::with_capacity(n),
            centre: Vec::with_capacity(n),
            centre_by_slot: Vec::with_capacity(n),
            near: vec![0; n],
            cs: vec![[0.0; 2]; n],
            touching: vec![false; n],
            turning: Vec::with_capacity(n),
            root: vec![0; n],
            island_of: vec![0; n],
            island_robots: Vec::with_capacity(n),
            island_contacts: Vec::with_capacity(6 * n),
            island_start: Vec::with_capacity(n + 1),
            island_cstart: Vec::with_capacity(n + 1),
            fill: Vec::with_capacity(n),
            touched: Vec::with_capacity(n),
            touched_contacts: Vec::with_capacity(6 * n),
            nodes: Vec::with_capacity(n),
            links: Vec::with_capacity(6 * n),
            local_of: vec![0; n],
            ..Dynamics::default()
        }
    }

    /// Robot `i`'s velocity (m/s) and turn rate (rad/s).
    pub fn velocity(&self, i: usize) -> ([f64; 2], f64) {
        let m = &self.motion[i];
        (m.v, m.w)
    }

    /// One control step of `dt` seconds. `heading_cs` holds each robot's (cos, sin) of its
    /// heading at the step's start; `grid` is bucketed at the step's start positions.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        x: &mut [f64],
        y: &mut [f64],
        heading: &mut [f64],
        heading_cs: &[[f64; 2]],
        commands: &[Command],
        grid: &Grid,
        body: Body,
        walls: Walls,
        dt: f64,
    ) {
        let n = x.len();
        if self.motion.len() != n {
            *self = Dynamics::new(n);
        }
        let h = dt / SUBSTEPS as f64;
        let moment = body.moment();
        let caps = Caps {
            lin: MAX_FORCE * h,
            ang: MAX_TORQUE * h,
            inv_m: 1.0 / MASS,
            moment,
            inv_i: 1.0 / moment,
        };

        // Candidates: body pairs and body-wall pairs that could touch within the step.
        core::mem::swap(&mut self.contacts, &mut self.previous);
        self.contacts.clear();
        self.active.iter_mut().for_each(|a| *a = false);
        self.active_list.clear();
        self.list_candidates(x, y, heading_cs, grid, body, walls);
        // Carry impulses of contacts that were touching at the end of the previous step.
        {
            let mut p = 0;
            for c in self.contacts.iter_mut() {
                while p < self.previous.len()
                    && (self.previous[p].i, self.previous[p].j) < (c.i, c.j)
                {
                    p += 1;
                }
                if p < self.previous.len()
                    && (self.previous[p].i, self.previous[p].j) == (c.i, c.j)
                    && self.previous[p].touching
                {
                    c.jn = self.previous[p].jn;
                    c.jt = self.previous[p].jt;
                    c.touching = true;
                }
            }
        }
        for c in &self.contacts {
            for k in [c.i, c.j] {
                if k < WALL && !self.active[k as usize] {
                    self.active[k as usize] = true;
                    self.active_list.push(k);
                }
            }
        }
        self.active_list.sort_unstable();
        self.work.steps += 1;
        self.work.active_robot_steps += self.active_list.len() as u64;

        // The control bodies' velocities for this step.
        let target = |i: usize| -> ([f64; 2], f64) {
            let cmd = commands[i];
            (
                [cmd.speed * heading_cs[i][0], cmd.speed * heading_cs[i][1]],
                cmd.turn,
            )
        };

        // Free robots: nothing within reach all step, so every sub-step is the closed form.
        {
            let (xs, ys, headings) = (&mut x[..n], &mut y[..n], &mut heading[..n]);
            let (motion, active) = (&mut self.motion[..n], &self.active[..n]);
            for i in 0..n {
                if active[i] {
                    continue;
                }
                let (vc, wc) = target(i);
                let (mut xi, mut yi, mut a) = (xs[i], ys[i], headings[i]);
                let m = &mut motion[i];
                let (mut v, mut w) = (m.v, m.w);
                let mut j = (m.j_lin, m.j_ang);
                for _ in 0..SUBSTEPS {
                    xi += v[0] * h;
                    yi += v[1] * h;
                    a += w * h;
                    j = drive_alone(&mut v, &mut w, vc, wc, caps);
                }
                (xs[i], ys[i], headings[i]) = (xi, yi, a);
                (m.v, m.w) = (v, w);
                (m.j_lin, m.j_ang) = j;
            }
        }
        if self.active_list.is_empty() {
            return;
        }

        // Robots that may touch something: sub-step by sub-step.
        for &k in &self.active_list {
            self.cs[k as usize] = heading_cs[k as usize];
        }
        // The islands depend only on which contacts touch: built again when that changes (and
        // for the step's new candidate list), not every sub-step.
        let mut islands_stale = true;
        for _ in 0..SUBSTEPS {
            self.turning.clear();
            {
                // All n long, so that one test of each index stands for the five.
                let (x, y, heading) = (&mut x[..n], &mut y[..n], &mut heading[..n]);
                let (motion, touching) = (&self.motion[..n], &mut self.touching[..n]);
                for &k in &self.active_list {
                    let i = k as usize;
                    let (v, w) = (motion[i].v, motion[i].w);
                    x[i] += v[0] * h;
                    y[i] += v[1] * h;
                    if w != 0.0 {
                        heading[i] += w * h;
                        self.turning.push(k);
                    }
                    touching[i] = false;
                }
            }
            // The turned headings' cosines and sines, several at a time (libm's bits).
            trig::cos_sin_of(&self.turning, heading, &mut self.cs);
            // Contacts at the new positions.
            let mut any = false;
            let (touching, work) = (&mut self.touching, &mut self.work);
            detect::detect_all(
                &mut self.contacts,
                x,
                y,
                &self.cs,
                body,
                walls,
                caps,
                |c, was, now| {
                    islands_stale |= now != was;
                    if now {
                        touching[c.i as usize] = true;
                        if c.j < WALL {
                            touching[c.j as usize] = true;
                        }
                        any = true;
                        work.contact_substeps += 1;
                    }
                },
            );
            // Robots touching nothing now: the closed form, as free robots.
            {
                let (motion, touching) = (&mut self.motion[..n], &self.touching[..n]);
                for &k in &self.active_list {
                    let i = k as usize;
                    if !touching[i] {
                        let (vc, wc) = target(i);
                        let m = &mut motion[i];
                        (m.j_lin, m.j_ang) = drive_alone(&mut m.v, &mut m.w, vc, wc, caps);
                    }
                }
            }
            if !any {
                continue;
            }
            if islands_stale {
                self.build_islands();
                islands_stale = false;
            }
            self.solve_islands(&target, caps);
        }
    }

    /// This step's candidates into `contacts` (empty before), sorted by (i, j) with no
    /// impulses: each pair of bodies whose centres are closer than a diameter plus
    /// [`CANDIDATE_MARGIN`], and each body within its radius plus the margin of a wall.
    /// `grid` must be built from `x` and `y`, with cells wider than that reach plus twice the
    /// body's offset.
    fn list_candidates(
        &mut self,
        x: &[f64],
        y: &[f64],
        heading_cs: &[[f64; 2]],
        grid: &Grid,
        body: Body,
        walls: Walls,
    ) {
        let n = x.len();
        let reach = 2.0 * body.radius + CANDIDATE_MARGIN;
        self.centre.clear();
        self.centre.extend((0..n).map(|i| {
            [
                x[i] + body.offset * heading_cs[i][0],
                y[i] + body.offset * heading_cs[i][1],
            ]
        }));
        let blank = |i: usize, j: u32| Contact {
            i: i as u32,
            j,
            jn: 0.0,
            jt: 0.0,
            touching: false,
            at: ContactPoint::default(),
        };
        let items = grid.items();
        self.centre_by_slot.clear();
        self.centre_by_slot
            .extend(items.iter().map(|&j| self.centre[j as usize]));
        self.near.resize(n, 0);
        let (centre, centre_by_slot) = (&self.centre[..n], &self.centre_by_slot[..n]);
        let near_buf = &mut self.near[..n];
        // Bodies within reach have reference points closer than the reach plus twice the
        // offset along each axis: the cells that close to robot i's reference point, about
        // half of its 3 x 3 block.
        let around = reach + 2.0 * body.offset.abs();
        for (i, &c) in centre.iter().enumerate() {
            // Every robot's index is written and kept only when it is within reach and above
            // i, so there is no branch on either test (they go either way in no order a
            // predictor learns; README, session 18). The cells hold at most the n robots.
            let mut found = 0;
            for (start, end) in grid.row_spans_around(x[i], y[i], around) {
                for (&j, o) in items[start..end].iter().zip(&centre_by_slot[start..end]) {
                    let (dx, dy) = (o[0] - c[0], o[1] - c[1]);
                    let near = (dx * dx + dy * dy < reach * reach) & (j as usize > i);
                    near_buf[found] = j;
                    found += usize::from(near);
                }
            }
            // Grid order within a robot's block is not index order: its own entries sorted
            // (the walls below come after every robot, as `WALL + side` is above them all).
            let near = &mut near_buf[..found];
            near.sort_unstable();
            self.contacts.extend(near.iter().map(|&j| blank(i, j)));
            let near_wall = [
                c[0] - walls.faces[0],
                walls.faces[1] - c[0],
                c[1] - walls.faces[2],
                walls.faces[3] - c[1],
            ];
            for (side, gap) in near_wall.iter().enumerate() {
                if *gap < body.radius + CANDIDATE_MARGIN {
                    self.contacts.push(blank(i, WALL + side as u32));
                }
            }
        }
    }

    /// Groups the touching robots into islands (robots linked by touching contacts; walls
    /// link nothing), numbered in order of their lowest robot, each with its robots and
    /// contacts in the global order. Two thirds of hd100's solving sub-steps rebuild them, so
    /// the touching robots and contacts are first listed without a branch on each (six
    /// candidates in ten touch, in no order a predictor can learn), and the contacts' 104 bytes
    /// are read once, not three times.
    fn build_islands(&mut self) {
        fn find(root: &mut [u32], mut i: u32) -> u32 {
            while root[i as usize] != i {
                let up = root[root[i as usize] as usize];
                root[i as usize] = up;
                i = up;
            }
            i
        }
        // The touching robots in the active list's (ascending) order, each its own root.
        let mut robots = core::mem::take(&mut self.touched);
        robots.resize(self.active_list.len(), 0);
        let mut count = 0;
        for &k in &self.active_list {
            self.root[k as usize] = k;
            robots[count] = k;
            count += usize::from(self.touching[k as usize]);
        }
        robots.truncate(count);
        // The touching contacts in the global order: index, robot, other robot or wall.
        let mut contacts = core::mem::take(&mut self.touched_contacts);
        contacts.resize(self.contacts.len(), [0; 3]);
        let mut count = 0;
        for (idx, c) in self.contacts.iter().enumerate() {
            contacts[count] = [idx as u32, c.i, c.j];
            count += usize::from(c.touching);
        }
        contacts.truncate(count);
        // Union-find over the robot-robot contacts.
        for &[_, i, j] in &contacts {
            if j < WALL {
                let (a, b) = (find(&mut self.root, i), find(&mut self.root, j));
                if a != b {
                    // The lower index roots the island (any fixed rule will do).
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    self.root[hi as usize] = lo;
                }
            }
        }
        // Number the islands in order of their lowest robot, which is their root (a union
        // keeps the lower root) and comes first in the ascending list; count robots and
        // contacts.
        self.island_start.clear();
        self.island_start.resize(robots.len() + 1, 0);
        let mut islands = 0u32;
        for &i in &robots {
            // Every link points to a lower robot, so robot i's points to one already done
            // here, whose own link now names its root: one look-up instead of a walk.
            let r = self.root[self.root[i as usize] as usize];
            self.root[i as usize] = r;
            let new = r == i;
            let k = if new {
                islands
            } else {
                self.island_of[r as usize]
            };
            islands += u32::from(new);
            self.island_of[i as usize] = k;
            self.island_start[k as usize + 1] += 1;
        }
        self.island_start.truncate(islands as usize + 1);
        self.island_cstart.clear();
        self.island_cstart.resize(islands as usize + 1, 0);
        for &[_, i, _] in &contacts {
            self.island_cstart[self.island_of[i as usize] as usize + 1] += 1;
        }
        for k in 0..islands as usize {
            self.island_start[k + 1] += self.island_start[k];
            self.island_cstart[k + 1] += self.island_cstart[k];
        }
        self.island_robots.clear();
        self.island_robots.resize(robots.len(), 0);
        self.island_contacts.clear();
        self.island_contacts.resize(contacts.len(), 0);
        // Scatter, keeping the global order inside each island.
        self.fill.clear();
        self.fill
            .extend_from_slice(&self.island_start[..islands as usize]);
        for &i in &robots {
            let k = self.island_of[i as usize] as usize;
            self.island_robots[self.fill[k] as usize] = i;
            self.fill[k] += 1;
        }
        self.fill.clear();
        self.fill
            .extend_from_slice(&self.island_cstart[..islands as usize]);
        for &[idx, i, _] in &contacts {
            let k = self.island_of[i as usize] as usize;
            self.island_contacts[self.fill[k] as usize] = idx;
            self.fill[k] += 1;
        }
        (self.touched, self.touched_contacts) = (robots, contacts);
    }

    /// The touching robots, island by island: warm start with the previous sub-step's
    /// impulses, then the iterations over the island's contacts and drives. Islands share no
    /// body, so solving them one after another, each in the global order, is the same as
    /// solving them together; and an iteration that changes no impulse leaves the velocities
    /// as it found them (up to the sign of a zero), so an island stops there.
    fn solve_islands(&mut self, target: &impl Fn(usize) -> ([f64; 2], f64), caps: Caps) {
        // Two-robot islands and three-robot chains wait to be solved in SIMD lanes, larger
        // ones eight together.
        let mut waiting = 0;
        let mut chains_waiting = 0;
        let mut local: [LocalIsland; LOCAL_TOGETHER] = Default::default();
        let mut local_waiting = 0;
        let islands = self.island_start.len() - 1;
        let is_chain = |k: usize| {
            self.island_start[k + 1] - self.island_start[k] == 3
                && self.island_cstart[k + 1] - self.island_cstart[k] == 2
        };
        // A lone chain costs more in a register of four lanes than beside the general islands.
        let chains_in_lanes = (0..islands)
            .filter(|&k| is_chain(k))
            .nth(MIN_CHAINS - 1)
            .is_some();
        for k in 0..islands {
            let robots = self.island_start[k] as usize..self.island_start[k + 1] as usize;
            let contacts = self.island_cstart[k] as usize..self.island_cstart[k + 1] as usize;
            if robots.len() == 2 && contacts.len() == 1 {
                let p = self.load_pair(
                    robots.start,
                    self.island_contacts[contacts.start] as usize,
                    target,
                    caps,
                );
                self.pair_lanes.put(waiting, &p);
                waiting += 1;
                if waiting == LANES {
                    self.solve_pairs(waiting, caps);
                    waiting = 0;
                }
            } else if chains_in_lanes && robots.len() == 3 && contacts.len() == 2 {
                // Walls link nothing, so both contacts are between robots: a chain.
                let c = self.load_chain(robots.start, contacts.start, target, caps);
                self.chain_lanes.put(chains_waiting, &c);
                chains_waiting += 1;
                if chains_waiting == CHAIN_LANES {
                    self.solve_chains(chains_waiting, caps);
                    chains_waiting = 0;
                }
            } else {
                self.load_island(&mut local[local_waiting], robots, contacts, target, caps);
                local_waiting += 1;
                if local_waiting == LOCAL_TOGETHER {
                    self.solve_local_islands(&mut local, caps);
                    local_waiting = 0;
                }
            }
        }
        // The last groups: when there are several kinds, iterated in turn, so that the
        // processor overlaps their dependency chains.
        let kinds = Waiting {
            pairs: waiting > 0,
            chains: chains_waiting > 0,
        };
        match (kinds.pairs, kinds.chains, local_waiting > 0) {
            (false, false, false) => {}
            (true, false, false) => self.solve_pairs(waiting, caps),
            (false, true, false) => self.solve_chains(chains_waiting, caps),
            (false, false, true) => self.solve_local_islands(&mut local[..local_waiting], caps),
            _ => {
                self.pair_lanes.clear_from(waiting);
                self.chain_lanes.clear_from(chains_waiting);
                self.solve_local_islands_and_lanes(&mut local[..local_waiting], kinds, caps);
                self.store_pairs(waiting);
                self.store_chains(chains_waiting);
            }
        }
    }

    /// Robot `i` as a solver node: its velocity and drive impulses, with its drive target.
    #[inline(always)]
    fn node_of(&self, i: usize, target: &impl Fn(usize) -> ([f64; 2], f64)) -> Node {
        let (vc, wc) = target(i);
        Node {
            motion: self.motion[i],
            vc,
            wc,
        }
    }

    /// Copies an island's robots and contacts into `s` and warm-starts it with the previous
    /// sub-step's contact impulses, then the drives'.
    fn load_island(
        &mut self,
        s: &mut LocalIsland,
        robots: core::ops::Range<usize>,
        contacts: core::ops::Range<usize>,
        target: &impl Fn(usize) -> ([f64; 2], f64),
        caps: Caps,
    ) {
        let first_node = self.nodes.len();
        for q in robots.clone() {
            let i = self.island_robots[q] as usize;
            self.local_of[i] = (self.nodes.len() - first_node) as u32;
            let node = self.node_of(i, target);
            self.nodes.push(node);
        }
        let first_link = self.links.len();
        for q in contacts.clone() {
            let c = &self.contacts[self.island_contacts[q] as usize];
            self.links.push(Link {
                a: self.local_of[c.i as usize],
                b: if c.j < WALL {
                    self.local_of[c.j as usize]
                } else {
                    NO_NODE
                },
                jn: c.jn,
                jt: c.jt,
                at: c.at,
            });
        }
        let nodes = &mut self.nodes[first_node..];
        for l in self.links[first_link..].iter() {
            l.apply(nodes, l.warm_impulse(), caps);
        }
        for b in nodes.iter_mut() {
            b.warm_start(caps);
        }
        (s.robots, s.contacts) = (robots, contacts);
        (s.nodes, s.links) = (first_node..self.nodes.len(), first_link..self.links.len());
        (s.iterations, s.live) = (0, true);
    }

    /// General islands iterated side by side, as [`Dynamics::solve_pairs`] does.
    fn solve_local_islands(&mut self, islands: &mut [LocalIsland], caps: Caps) {
        self.solve_local_islands_and_lanes(islands, Waiting::default(), caps);
    }

    /// [`Dynamics::solve_local_islands`], and the lanes' groups that `lanes` names alongside,
    /// an iteration of each in turn (they share no robot: the bits of each solved alone).
    fn solve_local_islands_and_lanes(
        &mut self,
        islands: &mut [LocalIsland],
        lanes: Waiting,
        caps: Caps,
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, the only feature the function enables.
            return unsafe { self.solve_local_islands_and_lanes_avx2(islands, lanes, caps) };
        }
        self.iterate_local_islands_and_lanes(islands, lanes, caps);
    }

    /// [`Dynamics::iterate_local_islands_and_lanes`] compiled for AVX2: the same operations in
    /// the same order, but in VEX's three-operand forms, without the two-operand code's register
    /// copies (11 % fewer instructions in hd25, host-sim/README.md). No multiply and add is
    /// fused (Rust never contracts them, and FMA is not enabled), so the bits are the
    /// baseline's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn solve_local_islands_and_lanes_avx2(
        &mut self,
        islands: &mut [LocalIsland],
        lanes: Waiting,
        caps: Caps,
    ) {
        self.iterate_local_islands_and_lanes(islands, lanes, caps);
    }

    /// [`Dynamics::solve_local_islands_and_lanes`]'s work, inlined into each build of it.
    #[inline(always)]
    fn iterate_local_islands_and_lanes(
        &mut self,
        islands: &mut [LocalIsland],
        lanes: Waiting,
        caps: Caps,
    ) {
        let (mut pairs_live, mut chains_live) = (lanes.pairs, lanes.chains);
        // Each island's own slices of the shared arrays (they lie one after another).
        let mut nodes: [&mut [Node]; LOCAL_TOGETHER] = Default::default();
        let mut links: [&mut [Link]; LOCAL_TOGETHER] = Default::default();
        let (mut node_rest, mut link_rest) = (&mut self.nodes[..], &mut self.links[..]);
        for (k, s) in islands.iter().enumerate() {
            let (mine, rest) = core::mem::take(&mut node_rest).split_at_mut(s.nodes.len());
            (nodes[k], node_rest) = (mine, rest);
            let (mine, rest) = core::mem::take(&mut link_rest).split_at_mut(s.links.len());
            (links[k], link_rest) = (mine, rest);
        }
        for _ in 0..SOLVER_ITERATIONS {
            if pairs_live {
                pairs_live = self.pair_lanes.step(caps);
            }
            if chains_live {
                chains_live = self.chain_lanes.step(caps);
            }
            let Some(longest) = islands
                .iter()
                .filter(|s| s.live)
                .map(|s| s.links.len())
                .max()
            else {
                if pairs_live || chains_live {
                    continue;
                }
                break;
            };
            // Contact q of every island in turn, then the drives: each island's iteration in
            // its order, the islands' chains of contacts close together.
            let mut changed = [false; LOCAL_TOGETHER];
            if let ([island], [links], [nodes]) = (&*islands, &mut links[..1], &mut nodes[..1]) {
                // One island (most of hd25's groups): its contacts in order, without the
                // interleaving's bookkeeping.
                if island.live {
                    let mut c = false;
                    for l in links.iter_mut() {
                        c |= l.solve(nodes, caps);
                    }
                    changed[0] = c;
                }
            } else {
                for q in 0..longest {
                    for k in 0..islands.len() {
                        if islands[k].live && q < links[k].len() {
                            changed[k] |= links[k][q].solve(nodes[k], caps);
                        }
                    }
                }
            }
            for (k, s) in islands.iter_mut().enumerate() {
                if s.live {
                    let mut c = changed[k];
                    for n in nodes[k].iter_mut() {
                        c |= n.drive_iteration(caps);
                    }
                    s.iterations += 1;
                    s.live = c;
                }
            }
        }
        for s in islands.iter() {
            self.store_island(s);
        }
        self.nodes.clear();
        self.links.clear();
    }

    /// A solved island's velocities and impulses back in place, its work counted.
    fn store_island(&mut self, s: &LocalIsland) {
        self.work
            .count_island(s.iterations, s.nodes.len(), s.links.len());
        for (q, n) in s.robots.clone().zip(s.nodes.clone()) {
            let (i, node) = (self.island_robots[q] as usize, self.nodes[n]);
            self.store_robot(i, &node);
        }
        for (q, l) in s.contacts.clone().zip(s.links.clone()) {
            let (k, link) = (self.island_contacts[q] as usize, self.links[l]);
            self.store_contact(k, &link);
        }
    }

    /// A solved robot's velocities and drive impulses back in place.
    #[inline(always)]
    fn store_robot(&mut self, i: usize, n: &Node) {
        self.motion[i] = n.motion;
    }

    /// A solved contact's impulses back in place.
    #[inline(always)]
    fn store_contact(&mut self, k: usize, l: &Link) {
        let c = &mut self.contacts[k];
        c.jn = l.jn;
        c.jt = l.jt;
    }

    /// An island of two robots and the one contact between them (two thirds of all islands),
    /// loaded into a [`PairIsland`] and warm-started. `q` is the island's first robot in
    /// `island_robots`, `k` its contact in `contacts`.
    fn load_pair(
        &self,
        q: usize,
        k: usize,
        target: &impl Fn(usize) -> ([f64; 2], f64),
        caps: Caps,
    ) -> PairIsland {
        let (i, j) = (
            self.island_robots[q] as usize,
            self.island_robots[q + 1] as usize,
        );
        let (mut a, mut b) = (self.node_of(i, target), self.node_of(j, target));
        let c = &self.contacts[k];
        // The contact's `i` is the island's lower robot: its `a`.
        debug_assert!(c.i as usize == i && c.j as usize == j);
        let l = Link {
            a: 0,
            b: 1,
            jn: c.jn,
            jt: c.jt,
            at: c.at,
        };
        l.apply_between(&mut a, Some(&mut b), l.warm_impulse(), caps);
        a.warm_start(caps);
        b.warm_start(caps);
        PairIsland {
            i,
            j,
            k,
            a,
            b,
            l,
            iterations: 0,
        }
    }

    /// The first `count` lanes' two-robot islands (in `pair_lanes`) solved side by side, one per SIMD lane:
    /// they share no body, so each gets the arithmetic it would get alone, and the
    /// processor's vector units do several islands' dependency chains at once (each
    /// iteration's contact waits on the previous drives, whose square root and division wait
    /// on the contact).
    fn solve_pairs(&mut self, count: usize, caps: Caps) {
        self.pair_lanes.clear_from(count);
        self.pair_lanes.solve(caps);
        self.store_pairs(count);
    }

    /// The first `count` lanes' solved two-robot islands back in place.
    fn store_pairs(&mut self, count: usize) {
        for l in 0..count {
            let p = self.pair_lanes.take(l);
            self.store_pair(&p);
        }
    }

    /// A solved two-robot island's velocities and impulses back in place, its work counted.
    fn store_pair(&mut self, p: &PairIsland) {
        self.work.count_island(p.iterations, 2, 1);
        self.store_robot(p.i, &p.a);
        self.store_robot(p.j, &p.b);
        self.store_contact(p.k, &p.l);
    }

    /// An island of three robots and two contacts (a chain), loaded into a [`ChainIsland`]
    /// and warm-started as [`Dynamics::load_island`] does. `q` is its first robot in
    /// `island_robots`, `kq` its first contact in `island_contacts`.
    fn load_chain(
        &self,
        q: usize,
        kq: usize,
        target: &impl Fn(usize) -> ([f64; 2], f64),
        caps: Caps,
    ) -> ChainIsland {
        // Arrays written out rather than `map`ped: `map` goes through `try_map`, which the
        // compiler inlines in some builds and not in others (about 0.8 % of the bank's hd100
        // instructions once, after an unrelated change).
        let robot = |r: usize| self.island_robots[q + r] as usize;
        let robots = [robot(0), robot(1), robot(2)];
        let mut nodes = [
            self.node_of(robots[0], target),
            self.node_of(robots[1], target),
            self.node_of(robots[2], target),
        ];
        let contacts = [
            self.island_contacts[kq] as usize,
            self.island_contacts[kq + 1] as usize,
        ];
        // A robot's place in the island (robots in the global order, so a contact's `a` is
        // below its `b`).
        let local = |i: u32| robots.iter().position(|&r| r == i as usize).unwrap_or(0) as u32;
        let link = |k: usize| {
            let c = &self.contacts[k];
            Link {
                a: local(c.i),
                b: local(c.j),
                jn: c.jn,
                jt: c.jt,
                at: c.at,
            }
        };
        let links = [link(contacts[0]), link(contacts[1])];
        for l in &links {
            l.apply(&mut nodes, l.warm_impulse(), caps);
        }
        for n in nodes.iter_mut() {
            n.warm_start(caps);
        }
        ChainIsland::new(robots, contacts, nodes, links)
    }

    /// The first `count` lanes' three-robot chains solved side by side, as the pairs are.
    fn solve_chains(&mut self, count: usize, caps: Caps) {
        self.chain_lanes.clear_from(count);
        self.chain_lanes.solve(caps);
        self.store_chains(count);
    }

    /// The first `count` lanes' solved chains back in place, their work counted.
    fn store_chains(&mut self, count: usize) {
        for l in 0..count {
            let c = self.chain_lanes.take(l);
            self.work.count_island(c.iterations, 3, 2);
            for (&i, n) in c.robots.iter().zip(&c.nodes) {
                self.store_robot(i, n);
            }
            for (&k, l) in c.contacts.iter().zip(&c.links) {
                self.store_contact(k, l);
            }
        }
    }
}

/// Which lanes' groups wait to be solved beside the last general islands.
#[derive(Clone, Copy, Debug, Default)]
struct Waiting {
    pairs: bool,
    chains: bool,
}

/// A general island being solved: its robots (`island_robots[robots]`) and contacts
/// (`contacts[island_contacts[contacts]]`) copied into compact arrays, so that the hot
/// loop touches two short arrays instead of five indexed by robot; the arithmetic and its
/// order are those of the global arrays.
#[derive(Clone, Debug, Default)]
struct LocalIsland {
    robots: core::ops::Range<usize>,
    contacts: core::ops::Range<usize>,
    /// Its robots' and contacts' places in [`Dynamics`]'s `nodes` and `links`.
    nodes: core::ops::Range<usize>,
    links: core::ops::Range<usize>,
    /// Iterations so far, and whether the last one changed an impulse.
    iterations: u64,
    live: bool,
}

/// An island of two robots `i` and `j` and their contact `k`, on locals the optimiser keeps
/// in registers, with no index to check: [`LocalIsland`]'s arithmetic in the same
/// order.
#[derive(Clone, Copy, Debug, Default)]
struct PairIsland {
    i: usize,
    j: usize,
    k: usize,
    a: Node,
    b: Node,
    l: Link,
    /// Iterations it took.
    iterations: u64,
}

/// A robot touching nothing: its drive's sub-step solve in closed form, on its velocity `v`
/// and turn rate `w`; returns the drive impulses (pivot, gear). Warm start and iterations add
/// up to one clamped impulse toward the target; within the cap it reaches the target exactly
/// (v - m (v - vc) / m, as the algebra says).
#[inline]
fn drive_alone(
    v: &mut [f64; 2],
    w: &mut f64,
    vc: [f64; 2],
    wc: f64,
    caps: Caps,
) -> ([f64; 2], f64) {
    let d = [v[0] - vc[0], v[1] - vc[1]];
    let dw = *w - wc;
    // At the target already (the common case after the first sub-step): every impulse below is
    // m x +0 = +0, within the caps, so the robot takes the target's bits.
    if (d[0].to_bits() | d[1].to_bits() | dw.to_bits()) == 0 {
        *v = vc;
        *w = wc;
        return ([0.0, 0.0], 0.0);
    }
    let want = [MASS * d[0], MASS * d[1]];
    let jl = clamp_len(want, caps.lin);
    *v = if jl == want {
        vc
    } else {
        [v[0] - jl[0] * caps.inv_m, v[1] - jl[1] * caps.inv_m]
    };
    let want = caps.moment * dw;
    let ja = clamp_within(want, caps.ang);
    *w = if ja == want { wc } else { *w - ja * caps.inv_i };
    (jl, ja)
}

/// A robot of the island being solved: its velocity and drive impulses, and its drive's
/// target (the control body's velocity and turn rate).
#[derive(Clone, Copy, Debug, Default)]
struct Node {
    motion: Motion,
    vc: [f64; 2],
    wc: f64,
}

/// A contact of the island being solved, between nodes `a` and `b` (or a wall: [`NO_NODE`]).
#[derive(Clone, Copy, Debug, Default)]
struct Link {
    a: u32,
    b: u32,
    jn: f64,
    jt: f64,
    at: ContactPoint,
}

/// A link's `b` when the contact is with a wall.
const NO_NODE: u32 = u32::MAX;

impl Node {
    /// The warm start of the robot's drive: the previous sub-step's impulses, applied again.
    #[inline]
    fn warm_start(&mut self, caps: Caps) {
        let m = &mut self.motion;
        m.v[0] -= m.j_lin[0] * caps.inv_m;
        m.v[1] -= m.j_lin[1] * caps.inv_m;
        m.w -= m.j_ang * caps.inv_i;
    }

    /// One solver iteration of the robot's pivot and gear joints (Chipmunk's accumulated,
    /// clamped impulses). Returns whether either impulse changed.
    #[inline(always)]
    fn drive_iteration(&mut self, caps: Caps) -> bool {
        let (vc, wc) = (self.vc, self.wc);
        let m = &mut self.motion;
        let v = m.v;
        let old = m.j_lin;
        let acc = clamp_len(
            [
                old[0] + MASS * (v[0] - vc[0]),
                old[1] + MASS * (v[1] - vc[1]),
            ],
            caps.lin,
        );
        m.v[0] -= (acc[0] - old[0]) * caps.inv_m;
        m.v[1] -= (acc[1] - old[1]) * caps.inv_m;
        m.j_lin = acc;
        let old_ang = m.j_ang;
        let acc_ang = clamp_within(old_ang + caps.moment * (m.w - wc), caps.ang);
        m.w -= (acc_ang - old_ang) * caps.inv_i;
        m.j_ang = acc_ang;
        acc_ang != old_ang || acc != old
    }
}

impl Link {
    /// The accumulated impulses as a vector: the warm start's impulse.
    #[inline]
    fn warm_impulse(&self) -> [f64; 2] {
        let n = self.at.n;
        let t = [-n[1], n[0]];
        [
            n[0] * self.jn + t[0] * self.jt,
            n[1] * self.jn + t[1] * self.jt,
        ]
    }

    /// [`Link::solve_between`] on the island's nodes `a` and `b`.
    #[inline(always)]
    fn solve(&mut self, nodes: &mut [Node], caps: Caps) -> bool {
        if self.b == NO_NODE {
            self.solve_between(&mut nodes[self.a as usize], None, caps)
        } else {
            let (a, b) = two_nodes(nodes, self.a, self.b);
            self.solve_between(a, Some(b), caps)
        }
    }

    /// [`Link::apply_between`] on the island's nodes `a` and `b`.
    #[inline]
    fn apply(&self, nodes: &mut [Node], jv: [f64; 2], caps: Caps) {
        if self.b == NO_NODE {
            self.apply_between(&mut nodes[self.a as usize], None, jv, caps);
        } else {
            let (a, b) = two_nodes(nodes, self.a, self.b);
            self.apply_between(a, Some(b), jv, caps);
        }
    }

    /// One solver iteration of this contact between robot `a` and robot `b` (`None`: a
    /// wall): inelastic normal impulse, then Coulomb friction bounded by the accumulated
    /// normal impulse, both from the same relative velocity (Chipmunk 6's order). Returns
    /// whether either impulse changed.
    #[inline(always)]
    fn solve_between(&mut self, a: &mut Node, b: Option<&mut Node>, caps: Caps) -> bool {
        let (vi, wi) = (a.motion.v, a.motion.w);
        let (p1, p2) = (self.at.r1_perp, self.at.r2_perp);
        let mut vr = [-(vi[0] + wi * p1[0]), -(vi[1] + wi * p1[1])];
        if let Some(o) = &b {
            let o = &o.motion;
            vr[0] += o.v[0] + o.w * p2[0];
            vr[1] += o.v[1] + o.w * p2[1];
        }
        let n = self.at.n;
        let t = [-n[1], n[0]];
        let vrn = vr[0] * n[0] + vr[1] * n[1];
        let vrt = vr[0] * t[0] + vr[1] * t[1];
        let jn_old = self.jn;
        self.jn = (jn_old - vrn * self.at.n_mass).max(0.0);
        let jt_max = self.at.friction * self.jn;
        let jt_old = self.jt;
        self.jt = clamp_within(jt_old - vrt * self.at.t_mass, jt_max);
        let (djn, djt) = (self.jn - jn_old, self.jt - jt_old);
        let jv = [n[0] * djn + t[0] * djt, n[1] * djn + t[1] * djt];
        self.apply_between(a, b, jv, caps);
        djn != 0.0 || djt != 0.0
    }

    /// Applies impulse `jv`: -jv to robot `a`, +jv to robot `b` (`None`: walls are fixed).
    #[inline(always)]
    fn apply_between(&self, a: &mut Node, b: Option<&mut Node>, jv: [f64; 2], caps: Caps) {
        let a = &mut a.motion;
        a.v[0] -= jv[0] * caps.inv_m;
        a.v[1] -= jv[1] * caps.inv_m;
        let p1 = self.at.r1_perp;
        a.w -= (p1[1] * jv[1] + p1[0] * jv[0]) * caps.inv_i;
        if let Some(b) = b {
            let b = &mut b.motion;
            b.v[0] += jv[0] * caps.inv_m;
            b.v[1] += jv[1] * caps.inv_m;
            let p2 = self.at.r2_perp;
            b.w += (p2[1] * jv[1] + p2[0] * jv[0]) * caps.inv_i;
        }
    }
}

/// Nodes `a` and `b` of an island, both mutable: a link's `a` is always below its `b` (the
/// contact's `i` below its `j`, and the island's robots keep the global order).
#[inline(always)]
fn two_nodes(nodes: &mut [Node], a: u32, b: u32) -> (&mut Node, &mut Node) {
    let (low, high) = nodes.split_at_mut(b as usize);
    (&mut low[a as usize], &mut high[0])
}

/// A sub-step's constants.
#[derive(Clone, Copy, Debug)]
struct Caps {
    /// Drive impulse caps per sub-step, N s and N m s.
    lin: f64,
    ang: f64,
    inv_m: f64,
    moment: f64,
    inv_i: f64,
}

impl Contact {
    /// Recomputes the contact at the current positions; returns whether the bodies touch. A
    /// contact that was not touching starts from zero impulses; one that was keeps them.
    #[inline]
    fn detect(
        &mut self,
        x: &[f64],
        y: &[f64],
        cs: &[[f64; 2]],
        body: Body,
        walls: Walls,
        caps: Caps,
    ) -> bool {
        let i = self.i as usize;
        let ci = [x[i] + body.offset * cs[i][0], y[i] + body.offset * cs[i][1]];
        let was = self.touching;
        self.touching = false;
        let diameter = 2.0 * body.radius;
        if self.j < WALL {
            let j = self.j as usize;
            let cj = [x[j] + body.offset * cs[j][0], y[j] + body.offset * cs[j][1]];
            let d = [cj[0] - ci[0], cj[1] - ci[1]];
            let d2 = d[0] * d[0] + d[1] * d[1];
            if d2 >= diameter * diameter {
                self.jn = 0.0;
                self.jt = 0.0;
                return false;
            }
            let dist = d2.sqrt();
            let nrm = if dist > 1e-12 {
                [d[0] / dist, d[1] / dist]
            } else {
                [1.0, 0.0]
            };
            // Chipmunk's point for equal circles: halfway between the centres.
            let p = [ci[0] + 0.5 * d[0], ci[1] + 0.5 * d[1]];
            self.at.n = nrm;
            let r1 = [p[0] - x[i], p[1] - y[i]];
            let r2 = [p[0] - x[j], p[1] - y[j]];
            self.at.r1_perp = [-r1[1], r1[0]];
            self.at.r2_perp = [-r2[1], r2[0]];
            let t = [-nrm[1], nrm[0]];
            let kn =
                2.0 * caps.inv_m + caps.inv_i * (cross(r1, nrm).powi(2) + cross(r2, nrm).powi(2));
            let kt = 2.0 * caps.inv_m + caps.inv_i * (cross(r1, t).powi(2) + cross(r2, t).powi(2));
            self.at.n_mass = 1.0 / kn;
            self.at.t_mass = 1.0 / kt;
            self.at.friction = ROBOT_FRICTION;
        } else {
            let (nrm, gap) = match self.j - WALL {
                0 => ([-1.0, 0.0], ci[0] - walls.faces[0]),
                1 => ([1.0, 0.0], walls.faces[1] - ci[0]),
                2 => ([0.0, -1.0], ci[1] - walls.faces[2]),
                _ => ([0.0, 1.0], walls.faces[3] - ci[1]),
            };
            let sep = gap - body.radius;
            if sep >= 0.0 {
                self.jn = 0.0;
                self.jt = 0.0;
                return false;
            }
            // Halfway through the overlap, on the line through the body centre.
            let reach = body.radius + 0.5 * sep;
            let p = [ci[0] + nrm[0] * reach, ci[1] + nrm[1] * reach];
            self.at.n = nrm;
            let r1 = [p[0] - x[i], p[1] - y[i]];
            self.at.r1_perp = [-r1[1], r1[0]];
            let t = [-nrm[1], nrm[0]];
            self.at.n_mass = 1.0 / (caps.inv_m + caps.inv_i * cross(r1, nrm).powi(2));
            self.at.t_mass = 1.0 / (caps.inv_m + caps.inv_i * cross(r1, t).powi(2));
            self.at.friction = WALL_FRICTION;
        }
        if !was {
            self.jn = 0.0;
            self.jt = 0.0;
        }
        self.touching = true;
        true
    }
}

/// `v` scaled down to length `cap` if longer (Chipmunk's `cpvclamp`). Within the cap the
/// scale is 1.0, and `x * 1.0` is `x`: the same bits as returning `v`, with one select of a
/// scalar instead of two of the components.
#[inline(always)]
fn clamp_len(v: [f64; 2], cap: f64) -> [f64; 2] {
    let l2 = v[0] * v[0] + v[1] * v[1];
    let s = if l2 > cap * cap { cap / l2.sqrt() } else { 1.0 };
    [v[0] * s, v[1] * s]
}

/// `x.clamp(-cap, cap)`, the same comparisons in the same order, without `f64::clamp`'s check
/// that its bounds are ordered, which the solver's loops would repeat: every `cap` here is a
/// drive cap or a friction coefficient times a normal impulse clamped to be non-negative.
#[inline(always)]
fn clamp_within(x: f64, cap: f64) -> f64 {
    let mut x = x;
    if x < -cap {
        x = -cap;
    }
    if x > cap {
        x = cap;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn next(r: &mut u64) -> u64 {
        *r ^= *r << 13;
        *r ^= *r >> 7;
        *r ^= *r << 17;
        *r
    }

    /// General islands solved side by side, in groups of one to [`LOCAL_TOGETHER`] (one alone
    /// takes its own path), end with the bits and iterations each gets solved alone: every
    /// contact in order, then every drive, until an iteration changes nothing. Chains, stars,
    /// triangles and robots on walls, some at rest.
    #[test]
    fn general_islands_solve_as_alone_in_any_group() {
        let caps = Caps {
            lin: MAX_FORCE * 0.01,
            ang: MAX_TORQUE * 0.01,
            inv_m: 1.0 / MASS,
            moment: 1e-6,
            inv_i: 1e6,
        };
        let mut r = 0x2545_f491_4f6c_dd1du64;
        let value = |r: &mut u64, scale: f64| {
            ((next(r) >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * scale
        };
        let mut iterations_seen = [false; SOLVER_ITERATIONS as usize + 1];
        for group in 0..600 {
            let count = 1 + group % LOCAL_TOGETHER;
            // Each island: its nodes and links, robots in the global order.
            let mut alone: Vec<(Vec<Node>, Vec<Link>)> = vec![];
            for _ in 0..count {
                let robots = 1 + (next(&mut r) % 5) as usize;
                let at_rest = value(&mut r, 1.0) > 0.6;
                let nodes: Vec<Node> = (0..robots)
                    .map(|_| {
                        let mut n = Node {
                            motion: Motion {
                                v: [value(&mut r, 0.02), value(&mut r, 0.02)],
                                w: value(&mut r, 1.0),
                                j_lin: [value(&mut r, caps.lin), value(&mut r, caps.lin)],
                                j_ang: value(&mut r, caps.ang),
                            },
                            vc: [value(&mut r, 0.01), value(&mut r, 0.01)],
                            wc: value(&mut r, 0.8),
                        };
                        if at_rest {
                            (n.motion.v, n.motion.w) = ([0.0; 2], 0.0);
                            (n.vc, n.wc) = ([0.0; 2], 0.0);
                        }
                        n
                    })
                    .collect();
                // A tree linking every robot to a lower one, maybe a triangle's third side,
                // maybe a wall.
                let mut ends: Vec<(u32, u32)> = (1..robots as u32)
                    .map(|b| ((next(&mut r) % u64::from(b)) as u32, b))
                    .collect();
                if robots >= 3 && value(&mut r, 1.0) > 0.5 {
                    ends.push((1, 2));
                }
                if robots == 1 || value(&mut r, 1.0) > 0.6 {
                    ends.push((0, NO_NODE));
                }
                let links = ends
                    .iter()
                    .map(|&(a, b)| {
                        let angle = value(&mut r, 4.0);
                        Link {
                            a,
                            b,
                            jn: value(&mut r, 1e-4).abs(),
                            jt: value(&mut r, 5e-5),
                            at: ContactPoint {
                                n: [angle.cos(), angle.sin()],
                                r1_perp: [value(&mut r, 0.03), value(&mut r, 0.03)],
                                r2_perp: [value(&mut r, 0.03), value(&mut r, 0.03)],
                                n_mass: 0.004 + value(&mut r, 0.001),
                                t_mass: 0.003 + value(&mut r, 0.001),
                                friction: ROBOT_FRICTION,
                            },
                        }
                    })
                    .collect();
                alone.push((nodes, links));
            }
            // The group through the solver: robot q and contact q of the group are global
            // robot q and contact q.
            let robots: usize = alone.iter().map(|(n, _)| n.len()).sum();
            let contacts: usize = alone.iter().map(|(_, l)| l.len()).sum();
            let mut d = Dynamics::new(robots);
            d.island_robots = (0..robots as u32).collect();
            d.island_contacts = (0..contacts as u32).collect();
            d.contacts = (0..contacts).map(|k| candidate(k, 0, true)).collect();
            let mut islands: Vec<LocalIsland> = vec![];
            for (nodes, links) in &alone {
                let (n0, l0) = (d.nodes.len(), d.links.len());
                d.nodes.extend_from_slice(nodes);
                d.links.extend_from_slice(links);
                islands.push(LocalIsland {
                    robots: n0..d.nodes.len(),
                    contacts: l0..d.links.len(),
                    nodes: n0..d.nodes.len(),
                    links: l0..d.links.len(),
                    iterations: 0,
                    live: true,
                });
            }
            d.solve_local_islands(&mut islands, caps);
            let (mut q, mut k) = (0, 0);
            for (i, (mut nodes, mut links)) in alone.into_iter().enumerate() {
                let mut iterations = 0;
                for _ in 0..SOLVER_ITERATIONS {
                    let mut changed = false;
                    for l in links.iter_mut() {
                        changed |= l.solve(&mut nodes, caps);
                    }
                    for n in nodes.iter_mut() {
                        changed |= n.drive_iteration(caps);
                    }
                    iterations += 1;
                    if !changed {
                        break;
                    }
                }
                iterations_seen[iterations] = true;
                for n in &nodes {
                    let (m, n) = (d.motion[q], n.motion);
                    let got = [m.v[0], m.v[1], m.w, m.j_lin[0], m.j_lin[1]];
                    let want = [n.v[0], n.v[1], n.w, n.j_lin[0], n.j_lin[1]];
                    assert_eq!(
                        got.map(f64::to_bits),
                        want.map(f64::to_bits),
                        "group {group} island {i} robot {q}"
                    );
                    assert_eq!(m.j_ang.to_bits(), n.j_ang.to_bits());
                    q += 1;
                }
                for l in &links {
                    let c = &d.contacts[k];
                    assert_eq!(
                        [c.jn, c.jt].map(f64::to_bits),
                        [l.jn, l.jt].map(f64::to_bits),
                        "group {group} island {i} contact {k}"
                    );
                    k += 1;
                }
            }
            assert_eq!(d.work.islands, count as u64);
        }
        // The inputs stop islands early and late.
        assert!(iterations_seen[1..].iter().filter(|&&x| x).count() >= 5);
    }

    /// The candidates found through the grid are every pair of bodies within reach and every
    /// body near a wall, in (i, j) order, as a check of all pairs finds them: crowds from
    /// sparse to packed, robots in one cell and across the arena's edges, any heading.
    #[test]
    fn candidates_are_every_pair_within_reach_in_order() {
        let body = Body {
            radius: 0.0165,
            offset: 0.0092,
        };
        let reach = 2.0 * body.radius + CANDIDATE_MARGIN;
        let mut r = 0x9e37_79b9_7f4a_7c15u64;
        let unit = |r: &mut u64| (next(r) >> 11) as f64 / (1u64 << 53) as f64;
        let mut d = Dynamics::new(0);
        for case in 0..300 {
            let n = 1 + case % 60;
            let side = [0.12, 0.3, 0.5, 1.1][case % 4];
            let walls = Walls {
                faces: [0.0, side, 0.0, side],
            };
            let (mut x, mut y, mut cs) = (vec![], vec![], vec![]);
            for _ in 0..n {
                x.push(unit(&mut r) * side);
                y.push(unit(&mut r) * side);
                let a = unit(&mut r) * core::f64::consts::TAU;
                cs.push([a.cos(), a.sin()]);
            }
            let mut grid = Grid::new(side, side, 0.1, n);
            grid.rebuild(&x, &y);
            d.contacts.clear();
            d.list_candidates(&x, &y, &cs, &grid, body, walls);
            let centre: Vec<[f64; 2]> = (0..n)
                .map(|i| [x[i] + body.offset * cs[i][0], y[i] + body.offset * cs[i][1]])
                .collect();
            let mut want = vec![];
            for i in 0..n {
                let c = centre[i];
                for (j, o) in centre.iter().enumerate().skip(i + 1) {
                    let (dx, dy) = (o[0] - c[0], o[1] - c[1]);
                    if dx * dx + dy * dy < reach * reach {
                        want.push((i as u32, j as u32));
                    }
                }
                let gaps = [c[0], side - c[0], c[1], side - c[1]];
                for (side, gap) in gaps.iter().enumerate() {
                    if *gap < body.radius + CANDIDATE_MARGIN {
                        want.push((i as u32, WALL + side as u32));
                    }
                }
            }
            let got: Vec<(u32, u32)> = d.contacts.iter().map(|c| (c.i, c.j)).collect();
            assert_eq!(got, want, "case {case}: {n} robots in {side} m");
            assert!(d.contacts.iter().all(|c| !c.touching && c.jn == 0.0));
        }
    }

    /// `build_islands` gives the connected components of the touching robot-robot contacts
    /// (walls link nothing), numbered by their lowest robot, each with its robots ascending
    /// and its touching contacts (walls included) in the global order: what the solver's
    /// order, hence every bit, rests on. Checked against label propagation on random crowds.
    #[test]
    fn islands_are_the_touching_components_in_order() {
        let mut r = 0x9e37_79b9_7f4a_7c15u64;
        let mut shapes = [0usize; 4];
        for round in 0..400 {
            let n = 1 + (next(&mut r) % 40) as usize;
            let mut d = Dynamics::new(n);
            // Candidates in (i, j) order, some touching; about a fifth of the robots idle.
            let active: Vec<bool> = (0..n).map(|_| !next(&mut r).is_multiple_of(5)).collect();
            for i in 0..n {
                for j in i + 1..n {
                    if active[i] && active[j] && next(&mut r).is_multiple_of(n as u64 / 4 + 2) {
                        d.contacts
                            .push(candidate(i, j as u32, !next(&mut r).is_multiple_of(3)));
                    }
                }
                for side in 0..4 {
                    if active[i] && next(&mut r).is_multiple_of(12) {
                        d.contacts
                            .push(candidate(i, WALL + side, next(&mut r).is_multiple_of(2)));
                    }
                }
            }
            d.active_list = (0..n as u32).filter(|&i| active[i as usize]).collect();
            for c in &d.contacts {
                if c.touching {
                    d.touching[c.i as usize] = true;
                    if c.j < WALL {
                        d.touching[c.j as usize] = true;
                    }
                }
            }
            // Twice on the same Dynamics: the scratch of one build must not leak into the next.
            for _ in 0..2 {
                d.build_islands();
                let (robots, contacts) = reference_islands(&d, n);
                let got_robots: Vec<Vec<u32>> = d
                    .island_start
                    .windows(2)
                    .map(|w| d.island_robots[w[0] as usize..w[1] as usize].to_vec())
                    .collect();
                let got_contacts: Vec<Vec<u32>> = d
                    .island_cstart
                    .windows(2)
                    .map(|w| d.island_contacts[w[0] as usize..w[1] as usize].to_vec())
                    .collect();
                assert_eq!(got_robots, robots, "round {round}: robots");
                assert_eq!(got_contacts, contacts, "round {round}: contacts");
            }
            for island in reference_islands(&d, n).0 {
                shapes[island.len().min(4) - 1] += 1;
            }
        }
        // The crowds had lone robots, pairs, chains and larger islands.
        assert!(shapes.iter().all(|&s| s > 50), "{shapes:?}");
    }

    fn candidate(i: usize, j: u32, touching: bool) -> Contact {
        Contact {
            i: i as u32,
            j,
            jn: 0.0,
            jt: 0.0,
            touching,
            at: ContactPoint::default(),
        }
    }

    /// Each touching robot labelled with the lowest robot it is linked to, by relaxing the
    /// labels over the contacts until nothing changes; islands in order of their label.
    fn reference_islands(d: &Dynamics, n: usize) -> (Vec<Vec<u32>>, Vec<Vec<u32>>) {
        let mut label: Vec<u32> = (0..n as u32).collect();
        loop {
            let mut changed = false;
            for c in d.contacts.iter().filter(|c| c.touching && c.j < WALL) {
                let (a, b) = (c.i as usize, c.j as usize);
                let low = label[a].min(label[b]);
                changed |= label[a] != low || label[b] != low;
                (label[a], label[b]) = (low, low);
            }
            if !changed {
                break;
            }
        }
        let mut roots: Vec<u32> = (0..n as u32)
            .filter(|&i| d.touching[i as usize] && label[i as usize] == i)
            .collect();
        roots.sort_unstable();
        let robots = roots
            .iter()
            .map(|&root| {
                (0..n as u32)
                    .filter(|&i| d.touching[i as usize] && label[i as usize] == root)
                    .collect()
            })
            .collect();
        let contacts = roots
            .iter()
            .map(|&root| {
                (0..d.contacts.len() as u32)
                    .filter(|&k| {
                        let c = &d.contacts[k as usize];
                        c.touching && label[c.i as usize] == root
                    })
                    .collect()
            })
            .collect();
        (robots, contacts)
    }
}
