//! Small islands solved in SIMD lanes: two-robot islands ([`PairLanes`], [`LANES`] to a group)
//! and three-robot chains ([`ChainLanes`], [`CHAIN_LANES`] to a group), one island per lane,
//! each field of their robots and contacts an array across the lanes, so that one vector
//! instruction does the same step of every island's iteration.
//!
//! Each lane does the scalar solver's operations ([`Link::solve_between`] for each contact in
//! the island's order, then [`Node::drive_iteration`] of each robot) on the values of its
//! island: without AVX2 by running that very code lane by lane (`step_lanes`; the compiler
//! does not vectorize it), with AVX2 in intrinsics, four lanes to a register, and for the
//! pairs with AVX-512 eight to a register when more than four lanes are live. An IEEE add,
//! subtract, multiply, divide, square root or compare in a lane gives the bits it gives alone
//! (no FMA contraction, no reassociation: Rust allows neither). A branch of the scalar code
//! becomes a blend computing the same value (`clamp_len`'s square root and division are
//! computed in every lane and kept where the length exceeds the cap). An island whose last
//! iteration changed no impulse stops, as before: its lane keeps its values (a blend) and
//! counts no iteration, so further steps of a group change nothing in it.
//!
//! A chain's middle robot is the `a` of one contact in some chains and the `b` in others
//! (the contact's `a` is its lower robot). Its lanes keep the middle robot, the end of the
//! first contact and the end of the second, and each contact picks its `a` and `b` from them
//! by a blend on the lane's roles, which selects bits and computes nothing: every lane does
//! its own island's arithmetic. The robots' drives touch nothing but their own robot, so
//! their order within an iteration changes no bit.

use super::{Caps, Link, Motion, Node, PairIsland, SOLVER_ITERATIONS};

/// Two-robot islands per group: one AVX-512 register of f64, or two AVX2 registers with their
/// chains side by side (sixteen, four AVX2 registers, were slower: alternated timings, README).
pub(super) const LANES: usize = 8;

/// Three-robot chains per group: one AVX2 register (a quarter as many as the pairs: in HD100
/// about two per sub-step).
pub(super) const CHAIN_LANES: usize = 4;

/// One field of every lane.
type Lane<const N: usize> = [f64; N];

/// One robot of each island in the lanes: [`Node`]'s fields across lanes.
#[derive(Clone, Copy, Debug)]
struct NodeLanes<const N: usize> {
    v: [Lane<N>; 2],
    w: Lane<N>,
    j_lin: [Lane<N>; 2],
    j_ang: Lane<N>,
    vc: [Lane<N>; 2],
    wc: Lane<N>,
}

impl<const N: usize> Default for NodeLanes<N> {
    fn default() -> Self {
        NodeLanes {
            v: [[0.0; N]; 2],
            w: [0.0; N],
            j_lin: [[0.0; N]; 2],
            j_ang: [0.0; N],
            vc: [[0.0; N]; 2],
            wc: [0.0; N],
        }
    }
}

impl<const N: usize> NodeLanes<N> {
    #[inline(always)]
    fn get(&self, l: usize) -> Node {
        Node {
            motion: Motion {
                v: [self.v[0][l], self.v[1][l]],
                w: self.w[l],
                j_lin: [self.j_lin[0][l], self.j_lin[1][l]],
                j_ang: self.j_ang[l],
            },
            vc: [self.vc[0][l], self.vc[1][l]],
            wc: self.wc[l],
        }
    }

    /// Lane `l` takes `n`: all of it on loading, and after an iteration only if the lane
    /// is live (a blend: the targets never change).
    #[inline(always)]
    fn set(&mut self, l: usize, n: &Node) {
        self.vc[0][l] = n.vc[0];
        self.vc[1][l] = n.vc[1];
        self.wc[l] = n.wc;
        self.update(l, n, true);
    }

    #[inline(always)]
    fn update(&mut self, l: usize, n: &Node, live: bool) {
        let m = &n.motion;
        keep_if(&mut self.v[0][l], m.v[0], live);
        keep_if(&mut self.v[1][l], m.v[1], live);
        keep_if(&mut self.w[l], m.w, live);
        keep_if(&mut self.j_lin[0][l], m.j_lin[0], live);
        keep_if(&mut self.j_lin[1][l], m.j_lin[1], live);
        keep_if(&mut self.j_ang[l], m.j_ang, live);
    }
}

/// One contact of each island in the lanes: [`Link`]'s fields across lanes.
#[derive(Clone, Copy, Debug)]
struct LinkLanes<const N: usize> {
    jn: Lane<N>,
    jt: Lane<N>,
    n: [Lane<N>; 2],
    r1_perp: [Lane<N>; 2],
    r2_perp: [Lane<N>; 2],
    n_mass: Lane<N>,
    t_mass: Lane<N>,
    friction: Lane<N>,
}

impl<const N: usize> Default for LinkLanes<N> {
    fn default() -> Self {
        LinkLanes {
            jn: [0.0; N],
            jt: [0.0; N],
            n: [[0.0; N]; 2],
            r1_perp: [[0.0; N]; 2],
            r2_perp: [[0.0; N]; 2],
            n_mass: [0.0; N],
            t_mass: [0.0; N],
            friction: [0.0; N],
        }
    }
}

impl<const N: usize> LinkLanes<N> {
    /// Lane `l`'s contact, between nodes `a` and `b` of its island.
    #[inline(always)]
    fn get(&self, l: usize, a: u32, b: u32) -> Link {
        let mut k = Link {
            a,
            b,
            jn: self.jn[l],
            jt: self.jt[l],
            ..Link::default()
        };
        k.at.n = [self.n[0][l], self.n[1][l]];
        k.at.r1_perp = [self.r1_perp[0][l], self.r1_perp[1][l]];
        k.at.r2_perp = [self.r2_perp[0][l], self.r2_perp[1][l]];
        k.at.n_mass = self.n_mass[l];
        k.at.t_mass = self.t_mass[l];
        k.at.friction = self.friction[l];
        k
    }

    fn set(&mut self, l: usize, k: &Link) {
        self.n[0][l] = k.at.n[0];
        self.n[1][l] = k.at.n[1];
        self.r1_perp[0][l] = k.at.r1_perp[0];
        self.r1_perp[1][l] = k.at.r1_perp[1];
        self.r2_perp[0][l] = k.at.r2_perp[0];
        self.r2_perp[1][l] = k.at.r2_perp[1];
        self.n_mass[l] = k.at.n_mass;
        self.t_mass[l] = k.at.t_mass;
        self.friction[l] = k.at.friction;
        self.update(l, k, true);
    }

    #[inline(always)]
    fn update(&mut self, l: usize, k: &Link, live: bool) {
        keep_if(&mut self.jn[l], k.jn, live);
        keep_if(&mut self.jt[l], k.jt, live);
    }
}

/// `*x = new` where `live`, else `*x` unchanged: a blend, with no branch in the lane loop.
#[inline(always)]
fn keep_if(x: &mut f64, new: f64, live: bool) {
    *x = if live { new } else { *x };
}

/// What the pair and the chain lanes share: a group's iterations, in AVX2 registers where the
/// processor has them, else lane by lane (the same bits: see the module's doc).
pub(super) trait LaneGroup {
    /// Each lane's flag: whether its last iteration changed an impulse (false: done, or empty).
    fn live_mut(&mut self) -> &mut [bool];

    /// Every live lane's iteration, lane by lane.
    fn step_lanes(&mut self, caps: Caps);

    /// [`LaneGroup::step_lanes`] in AVX2 registers; returns whether a lane is still live.
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[cfg(target_arch = "x86_64")]
    unsafe fn step_avx2(&mut self, caps: Caps) -> bool;

    /// Marks lanes `from..` empty (after a group smaller than the lanes was put).
    fn clear_from(&mut self, from: usize) {
        self.live_mut()[from..].iter_mut().for_each(|x| *x = false);
    }

    /// The islands' iterations, to the last one that changes an impulse in any lane.
    fn solve(&mut self, caps: Caps) {
        for _ in 0..SOLVER_ITERATIONS {
            if !self.step(caps) {
                break;
            }
        }
    }

    /// One iteration of every live lane; returns whether a lane is still live.
    /// [`Dynamics::solve_local_islands`](super::Dynamics) calls it between its own
    /// iterations, so that the processor overlaps the chains of both.
    fn step(&mut self, caps: Caps) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, `step_avx2`'s only requirement.
            return unsafe { self.step_avx2(caps) };
        }
        self.step_lanes(caps);
        self.live_mut().iter().any(|&x| x)
    }
}

/// Up to [`LANES`] warm-started two-robot islands, one per lane; a lane with no island is
/// not live and is never read back.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct PairLanes {
    a: NodeLanes<LANES>,
    b: NodeLanes<LANES>,
    link: LinkLanes<LANES>,
    /// Whether the lane's last iteration changed an impulse (false: done, or empty).
    live: [bool; LANES],
    iterations: [u64; LANES],
    /// Each lane's robots and contact in the global arrays.
    place: [(usize, usize, usize); LANES],
}

impl PairLanes {
    /// Lane `l` takes island `p` (warm-started, no iteration yet).
    #[inline]
    pub(super) fn put(&mut self, l: usize, p: &PairIsland) {
        self.a.set(l, &p.a);
        self.b.set(l, &p.b);
        self.link.set(l, &p.l);
        self.live[l] = true;
        self.iterations[l] = 0;
        self.place[l] = (p.i, p.j, p.k);
    }

    /// Lane `l`'s island as solved.
    #[inline]
    pub(super) fn take(&self, l: usize) -> PairIsland {
        let (i, j, k) = self.place[l];
        PairIsland {
            i,
            j,
            k,
            a: self.a.get(l),
            b: self.b.get(l),
            l: self.link.get(l, 0, 1),
            iterations: self.iterations[l],
        }
    }

    /// One iteration of lanes `H..H + 4`; returns their live flags as bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn iterate_avx2_lanes<const H: usize>(&mut self, caps: Caps) -> i32 {
        use avx2::*;
        let h = H;
        let live_in = mask_of(&self.live[h..h + 4]);
        let k = Consts::new(caps);
        let (a, b) = (load_node(&self.a, h), load_node(&self.b, h));
        let (a, b, jn, jt, mut changed) = contact(&k, &self.link, h, a, b);
        let (a_new, a_changed) = drive(&k, &self.a, h, a);
        let (b_new, b_changed) = drive(&k, &self.b, h, b);
        changed = _mm256_or_pd(changed, _mm256_or_pd(a_changed, b_changed));
        // The live lanes take the iteration's values.
        store_node(&mut self.a, h, a_new, live_in);
        store_node(&mut self.b, h, b_new, live_in);
        store(&mut self.link.jn, h, jn, live_in);
        store(&mut self.link.jt, h, jt, live_in);
        let live_out = _mm256_movemask_pd(_mm256_and_pd(live_in, changed));
        for l in 0..4 {
            self.iterations[h + l] += self.live[h + l] as u64;
            self.live[h + l] = live_out & (1 << l) != 0;
        }
        live_out
    }
}

impl PairLanes {
    /// [`PairLanes::step_lanes`] with each field of all eight lanes in one AVX-512 register:
    /// half the instructions of two AVX2 registers, for the same operations in each lane. The
    /// lanes that are not live keep their values (blended back before each store) and count
    /// no iteration.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq")]
    fn step_avx512(&mut self, caps: Caps) -> bool {
        use avx512::*;
        const _: () = assert!(LANES == 8);
        let live_in = self
            .live
            .iter()
            .enumerate()
            .fold(0u8, |m, (l, &x)| m | (u8::from(x) << l));
        let k = Consts::new(caps);
        let (a, b) = (load_node(&self.a), load_node(&self.b));
        let (a, b, jn, jt, contact_changed) = contact(&k, &self.link, a, b);
        let (a_new, a_changed) = drive(&k, &self.a, a);
        let (b_new, b_changed) = drive(&k, &self.b, b);
        store_node(&mut self.a, a_new, live_in);
        store_node(&mut self.b, b_new, live_in);
        store(&mut self.link.jn, jn, live_in);
        store(&mut self.link.jt, jt, live_in);
        let live_out = live_in & (contact_changed | a_changed | b_changed);
        for l in 0..LANES {
            self.iterations[l] += self.live[l] as u64;
            self.live[l] = live_out & (1 << l) != 0;
        }
        live_out != 0
    }
}

impl LaneGroup for PairLanes {
    fn live_mut(&mut self) -> &mut [bool] {
        &mut self.live
    }

    /// Every live lane's iteration: the contact, then robot `a`'s drive, then `b`'s, as
    /// [`Dynamics::solve_pairs`](super::Dynamics) did for each island.
    #[inline(always)]
    fn step_lanes(&mut self, caps: Caps) {
        for l in 0..LANES {
            let (mut a, mut b, mut k) = (self.a.get(l), self.b.get(l), self.link.get(l, 0, 1));
            let mut changed = k.solve_between(&mut a, Some(&mut b), caps);
            changed |= a.drive_iteration(caps);
            changed |= b.drive_iteration(caps);
            let live = self.live[l];
            self.a.update(l, &a, live);
            self.b.update(l, &b, live);
            self.link.update(l, &k, live);
            self.iterations[l] += live as u64;
            self.live[l] = live & changed;
        }
    }

    /// [`PairLanes::step_lanes`] four lanes to an AVX2 register, or all eight in AVX-512
    /// registers ([`PairLanes::step_avx512`]) where the processor has them and the upper four
    /// lanes hold a live island. With only the lower four live, one register of either width
    /// does the work, and the AVX2 one was as fast or faster (hd25, ld25; host-sim/README.md).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2(&mut self, caps: Caps) -> bool {
        let upper = self.live[4..].iter().any(|&x| x);
        if upper
            && std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512dq")
        {
            // SAFETY: the processor has AVX-512F and AVX-512DQ, all `step_avx512` enables.
            return unsafe { self.step_avx512(caps) };
        }
        self.step_avx2_halves(caps, upper)
    }
}

impl PairLanes {
    /// [`PairLanes::step_lanes`] four lanes to an AVX2 register, the upper four only if
    /// `upper` (some of them are live).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn step_avx2_halves(&mut self, caps: Caps, upper: bool) -> bool {
        // Four stopped or empty lanes would only blend their values back. The register's
        // first lane is a constant, so that no lane's index needs checking.
        const _: () = assert!(LANES == 8);
        let mut live = 0;
        if self.live[..4].iter().any(|&x| x) {
            // SAFETY: AVX2 is enabled here, all `iterate_avx2_lanes` needs.
            live |= unsafe { self.iterate_avx2_lanes::<0>(caps) };
        }
        if upper {
            // SAFETY: as above.
            live |= unsafe { self.iterate_avx2_lanes::<4>(caps) };
        }
        // From the registers: a read of the flags just stored byte by byte would have to wait
        // for those stores (one wide load cannot be forwarded from several narrow stores).
        live != 0
    }
}

/// An island of three robots and two contacts (a chain: the middle robot touches both ends),
/// its middle robot and ends apart: `nodes` are the middle, the end of `links[0]` and the end
/// of `links[1]`, with their places in the global arrays.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ChainIsland {
    /// The robots of `nodes`, and the contacts of `links`.
    pub(super) robots: [usize; 3],
    pub(super) contacts: [usize; 2],
    pub(super) nodes: [Node; 3],
    /// The contacts. Their `a` and `b` name places in `nodes` only in a chain from
    /// [`ChainLanes::take`]; one from [`ChainIsland::new`] keeps the island's numbering. The
    /// chain code reads `middle_is_a`, never them.
    pub(super) links: [Link; 2],
    /// Whether the middle robot is contact q's `a` (its lower robot).
    pub(super) middle_is_a: [bool; 2],
    /// Iterations it took.
    pub(super) iterations: u64,
}

impl ChainIsland {
    /// The chain of robots `robots` (global indices, ascending) warm-started as `nodes`, with
    /// the contacts `contacts` as `links` (between those nodes, in the island's order). The
    /// links keep their ends as given; renumbering them to the result's `nodes` here cost
    /// 0.5 % of hd100's instructions, for fields the lanes never read.
    pub(super) fn new(
        robots: [usize; 3],
        contacts: [usize; 2],
        nodes: [Node; 3],
        links: [Link; 2],
    ) -> ChainIsland {
        // The middle robot is in both contacts.
        let [l0, l1] = &links;
        let middle = if l0.a == l1.a || l0.a == l1.b {
            l0.a
        } else {
            l0.b
        };
        let end_of = |l: &Link| if l.a == middle { l.b } else { l.a };
        // Written out, not `map`ped (see `Dynamics::load_chain`).
        let order = [
            middle as usize % 3,
            end_of(l0) as usize % 3,
            end_of(l1) as usize % 3,
        ];
        ChainIsland {
            robots: [robots[order[0]], robots[order[1]], robots[order[2]]],
            contacts,
            nodes: [nodes[order[0]], nodes[order[1]], nodes[order[2]]],
            links,
            middle_is_a: [l0.a == middle, l1.a == middle],
            iterations: 0,
        }
    }

    /// One solver iteration, as the general islands do it: contact 0, contact 1 (each on its
    /// `a` and `b`), then the drives. Returns whether an impulse changed.
    #[inline(always)]
    pub(super) fn iterate(&mut self, caps: Caps) -> bool {
        let [m, x, y] = &mut self.nodes;
        let mut changed = false;
        for (link, (end, middle_is_a)) in self
            .links
            .iter_mut()
            .zip([x, y].into_iter().zip(self.middle_is_a))
        {
            changed |= if middle_is_a {
                link.solve_between(m, Some(end), caps)
            } else {
                link.solve_between(end, Some(m), caps)
            };
        }
        for n in &mut self.nodes {
            changed |= n.drive_iteration(caps);
        }
        changed
    }
}

/// Contact `q`'s `a` and `b` among a chain's nodes [middle, end 0, end 1].
#[inline]
fn chain_ends(q: usize, middle_is_a: bool) -> (u32, u32) {
    let end = 1 + q as u32;
    if middle_is_a {
        (0, end)
    } else {
        (end, 0)
    }
}

/// Up to [`CHAIN_LANES`] warm-started three-robot chains, one per lane (see the module's doc).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ChainLanes {
    /// The middle robots, the first contacts' ends, the second contacts' ends.
    nodes: [NodeLanes<CHAIN_LANES>; 3],
    links: [LinkLanes<CHAIN_LANES>; 2],
    middle_is_a: [[bool; CHAIN_LANES]; 2],
    live: [bool; CHAIN_LANES],
    iterations: [u64; CHAIN_LANES],
    place: [([usize; 3], [usize; 2]); CHAIN_LANES],
}

impl ChainLanes {
    /// Lane `l` takes chain `c` (warm-started, no iteration yet).
    #[inline]
    pub(super) fn put(&mut self, l: usize, c: &ChainIsland) {
        for (lanes, n) in self.nodes.iter_mut().zip(&c.nodes) {
            lanes.set(l, n);
        }
        for (lanes, k) in self.links.iter_mut().zip(&c.links) {
            lanes.set(l, k);
        }
        self.middle_is_a[0][l] = c.middle_is_a[0];
        self.middle_is_a[1][l] = c.middle_is_a[1];
        self.live[l] = true;
        self.iterations[l] = 0;
        self.place[l] = (c.robots, c.contacts);
    }

    /// Lane `l`'s chain as solved.
    #[inline]
    pub(super) fn take(&self, l: usize) -> ChainIsland {
        let (robots, contacts) = self.place[l];
        let middle_is_a = [self.middle_is_a[0][l], self.middle_is_a[1][l]];
        ChainIsland {
            robots,
            contacts,
            nodes: [
                self.nodes[0].get(l),
                self.nodes[1].get(l),
                self.nodes[2].get(l),
            ],
            links: {
                let link = |q: usize| {
                    let (a, b) = chain_ends(q, middle_is_a[q]);
                    self.links[q].get(l, a, b)
                };
                [link(0), link(1)]
            },
            middle_is_a,
            iterations: self.iterations[l],
        }
    }
}

impl LaneGroup for ChainLanes {
    fn live_mut(&mut self) -> &mut [bool] {
        &mut self.live
    }

    /// Every live lane's iteration, [`ChainIsland::iterate`] lane by lane.
    #[inline(always)]
    fn step_lanes(&mut self, caps: Caps) {
        for l in 0..CHAIN_LANES {
            let mut c = self.take(l);
            let changed = c.iterate(caps);
            let live = self.live[l];
            for (lanes, n) in self.nodes.iter_mut().zip(&c.nodes) {
                lanes.update(l, n, live);
            }
            for (lanes, k) in self.links.iter_mut().zip(&c.links) {
                lanes.update(l, k, live);
            }
            self.iterations[l] += live as u64;
            self.live[l] = live & changed;
        }
    }

    /// [`ChainLanes::step_lanes`] in one AVX2 register: each contact takes its `a` and `b`
    /// from the middle and its end by a blend on the lanes' roles, and gives them back the
    /// same way.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2(&mut self, caps: Caps) -> bool {
        use avx2::*;
        let live_in = mask_of(&self.live);
        let k = Consts::new(caps);
        let mut middle = load_node(&self.nodes[0], 0);
        let mut ends = [load_node(&self.nodes[1], 0), load_node(&self.nodes[2], 0)];
        let mut changed = _mm256_setzero_pd();
        let mut impulses = [(_mm256_setzero_pd(), _mm256_setzero_pd()); 2];
        for q in 0..2 {
            let middle_is_a = mask_of(&self.middle_is_a[q]);
            let end = ends[q];
            let a = pick(middle_is_a, middle, end);
            let b = pick(middle_is_a, end, middle);
            let (a, b, jn, jt, c) = contact(&k, &self.links[q], 0, a, b);
            middle = pick(middle_is_a, a, b);
            ends[q] = pick(middle_is_a, b, a);
            impulses[q] = (jn, jt);
            changed = _mm256_or_pd(changed, c);
        }
        let [end0, end1] = ends;
        for (lanes, v) in self.nodes.iter_mut().zip([middle, end0, end1]) {
            let (new, c) = drive(&k, lanes, 0, v);
            store_node(lanes, 0, new, live_in);
            changed = _mm256_or_pd(changed, c);
        }
        for (lanes, (jn, jt)) in self.links.iter_mut().zip(impulses) {
            store(&mut lanes.jn, 0, jn, live_in);
            store(&mut lanes.jt, 0, jt, live_in);
        }
        let live_out = _mm256_movemask_pd(_mm256_and_pd(live_in, changed));
        for l in 0..CHAIN_LANES {
            self.iterations[l] += self.live[l] as u64;
            self.live[l] = live_out & (1 << l) != 0;
        }
        live_out != 0
    }
}

/// The solver's contact and drive steps on four lanes in AVX2 registers, the same operations
/// in the same order in each lane as [`Link::solve_between`] and [`Node::drive_iteration`]
/// (`_mm256_max_pd(a, b)` is `if a > b { a } else { b }`, which is `clamp_within`'s and
/// `f64::max(x, 0.0)`'s select; comparisons are ordered, `!=` unordered, as Rust's).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    pub(super) use core::arch::x86_64::*;

    use super::{Caps, Lane, LinkLanes, NodeLanes};

    /// A robot's velocity on four lanes: `v[0]`, `v[1]`, `w`.
    pub(super) type Velocity = [__m256d; 3];

    /// The sub-step's constants, broadcast.
    pub(super) struct Consts {
        sign: __m256d,
        zero: __m256d,
        one: __m256d,
        inv_m: __m256d,
        inv_i: __m256d,
        lin: __m256d,
        lin_sq: __m256d,
        ang: __m256d,
        moment: __m256d,
        mass: __m256d,
    }

    impl Consts {
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(super) fn new(caps: Caps) -> Consts {
            Consts {
                sign: _mm256_set1_pd(-0.0),
                zero: _mm256_setzero_pd(),
                one: _mm256_set1_pd(1.0),
                inv_m: _mm256_set1_pd(caps.inv_m),
                inv_i: _mm256_set1_pd(caps.inv_i),
                lin: _mm256_set1_pd(caps.lin),
                lin_sq: _mm256_set1_pd(caps.lin * caps.lin),
                ang: _mm256_set1_pd(caps.ang),
                moment: _mm256_set1_pd(caps.moment),
                mass: _mm256_set1_pd(super::super::MASS),
            }
        }
    }

    /// Lanes `h..h + 4` of `x`.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn lane<const N: usize>(x: &Lane<N>, h: usize) -> __m256d {
        let four = &x[h..h + 4];
        // SAFETY: `four` holds the four f64 read.
        unsafe { _mm256_loadu_pd(four.as_ptr()) }
    }

    /// All ones in the lanes whose flag is set (four flags).
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn mask_of(flags: &[bool]) -> __m256d {
        let f = |l: usize| -(flags[l] as i64);
        _mm256_castsi256_pd(_mm256_set_epi64x(f(3), f(2), f(1), f(0)))
    }

    /// `if mask { yes } else { no }` lane by lane, for each of a velocity's registers.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn pick(mask: __m256d, yes: Velocity, no: Velocity) -> Velocity {
        [
            _mm256_blendv_pd(no[0], yes[0], mask),
            _mm256_blendv_pd(no[1], yes[1], mask),
            _mm256_blendv_pd(no[2], yes[2], mask),
        ]
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn load_node<const N: usize>(n: &NodeLanes<N>, h: usize) -> Velocity {
        [lane(&n.v[0], h), lane(&n.v[1], h), lane(&n.w, h)]
    }

    /// Lanes `h..h + 4` of `x` take `new` where `live`.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn store<const N: usize>(x: &mut Lane<N>, h: usize, new: __m256d, live: __m256d) {
        let four = &mut x[h..h + 4];
        // SAFETY: `four` holds the four f64 read and written.
        unsafe {
            let at = four.as_mut_ptr();
            _mm256_storeu_pd(at, _mm256_blendv_pd(opaque(_mm256_loadu_pd(at)), new, live));
        }
    }

    /// A robot's iteration results ([`drive`]'s) stored where `live`.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn store_node<const N: usize>(
        n: &mut NodeLanes<N>,
        h: usize,
        new: [__m256d; 6],
        live: __m256d,
    ) {
        let [v0, v1, w, j0, j1, ja] = new;
        store(&mut n.v[0], h, v0, live);
        store(&mut n.v[1], h, v1, live);
        store(&mut n.w, h, w, live);
        store(&mut n.j_lin[0], h, j0, live);
        store(&mut n.j_lin[1], h, j1, live);
        store(&mut n.j_ang, h, ja, live);
    }

    /// [`Link::solve_between`](super::Link) of lanes `h..h + 4` of `k` between robots `a`
    /// and `b`: their new velocities, the new impulses and whether either changed.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn contact<const N: usize>(
        c: &Consts,
        k: &LinkLanes<N>,
        h: usize,
        a: Velocity,
        b: Velocity,
    ) -> (Velocity, Velocity, __m256d, __m256d, __m256d) {
        let [mut av0, mut av1, mut aw] = a;
        let [mut bv0, mut bv1, mut bw] = b;
        let (sign, zero) = (c.sign, c.zero);
        let (n0, n1) = (lane(&k.n[0], h), lane(&k.n[1], h));
        let (p10, p11) = (lane(&k.r1_perp[0], h), lane(&k.r1_perp[1], h));
        let (p20, p21) = (lane(&k.r2_perp[0], h), lane(&k.r2_perp[1], h));
        let (jn_old, jt_old) = (lane(&k.jn, h), lane(&k.jt, h));

        let mut vr0 = _mm256_xor_pd(_mm256_add_pd(av0, _mm256_mul_pd(aw, p10)), sign);
        let mut vr1 = _mm256_xor_pd(_mm256_add_pd(av1, _mm256_mul_pd(aw, p11)), sign);
        vr0 = _mm256_add_pd(vr0, _mm256_add_pd(bv0, _mm256_mul_pd(bw, p20)));
        vr1 = _mm256_add_pd(vr1, _mm256_add_pd(bv1, _mm256_mul_pd(bw, p21)));
        let (t0, t1) = (_mm256_xor_pd(n1, sign), n0);
        let vrn = _mm256_add_pd(_mm256_mul_pd(vr0, n0), _mm256_mul_pd(vr1, n1));
        let vrt = _mm256_add_pd(_mm256_mul_pd(vr0, t0), _mm256_mul_pd(vr1, t1));
        let jn = _mm256_max_pd(
            _mm256_sub_pd(jn_old, _mm256_mul_pd(vrn, lane(&k.n_mass, h))),
            zero,
        );
        let jt_max = _mm256_mul_pd(lane(&k.friction, h), jn);
        let jt = _mm256_sub_pd(jt_old, _mm256_mul_pd(vrt, lane(&k.t_mass, h)));
        let jt = _mm256_min_pd(jt_max, _mm256_max_pd(_mm256_xor_pd(jt_max, sign), jt));
        let (djn, djt) = (_mm256_sub_pd(jn, jn_old), _mm256_sub_pd(jt, jt_old));
        let jv0 = _mm256_add_pd(_mm256_mul_pd(n0, djn), _mm256_mul_pd(t0, djt));
        let jv1 = _mm256_add_pd(_mm256_mul_pd(n1, djn), _mm256_mul_pd(t1, djt));
        // Link::apply_between.
        av0 = _mm256_sub_pd(av0, _mm256_mul_pd(jv0, c.inv_m));
        av1 = _mm256_sub_pd(av1, _mm256_mul_pd(jv1, c.inv_m));
        let moment_a = _mm256_add_pd(_mm256_mul_pd(p11, jv1), _mm256_mul_pd(p10, jv0));
        aw = _mm256_sub_pd(aw, _mm256_mul_pd(moment_a, c.inv_i));
        bv0 = _mm256_add_pd(bv0, _mm256_mul_pd(jv0, c.inv_m));
        bv1 = _mm256_add_pd(bv1, _mm256_mul_pd(jv1, c.inv_m));
        let moment_b = _mm256_add_pd(_mm256_mul_pd(p21, jv1), _mm256_mul_pd(p20, jv0));
        bw = _mm256_add_pd(bw, _mm256_mul_pd(moment_b, c.inv_i));
        let changed = _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(djn, zero),
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(djt, zero),
        );
        ([av0, av1, aw], [bv0, bv1, bw], jn, jt, changed)
    }

    /// [`Node::drive_iteration`](super::Node) of lanes `h..h + 4` of robot `n` at velocity
    /// `v`: its new velocity and drive impulses (`v[0]`, `v[1]`, `w`, `j_lin[0]`, `j_lin[1]`, `j_ang`) and
    /// whether an impulse changed.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn drive<const N: usize>(
        c: &Consts,
        n: &NodeLanes<N>,
        h: usize,
        v: Velocity,
    ) -> ([__m256d; 6], __m256d) {
        let [v0, v1, w] = v;
        let (j0, j1, ja) = (
            lane(&n.j_lin[0], h),
            lane(&n.j_lin[1], h),
            lane(&n.j_ang, h),
        );
        let want0 = _mm256_add_pd(
            j0,
            _mm256_mul_pd(c.mass, _mm256_sub_pd(v0, lane(&n.vc[0], h))),
        );
        let want1 = _mm256_add_pd(
            j1,
            _mm256_mul_pd(c.mass, _mm256_sub_pd(v1, lane(&n.vc[1], h))),
        );
        // clamp_len.
        let l2 = _mm256_add_pd(_mm256_mul_pd(want0, want0), _mm256_mul_pd(want1, want1));
        let s = _mm256_blendv_pd(
            c.one,
            _mm256_div_pd(c.lin, _mm256_sqrt_pd(l2)),
            _mm256_cmp_pd::<_CMP_GT_OQ>(l2, c.lin_sq),
        );
        let (acc0, acc1) = (_mm256_mul_pd(want0, s), _mm256_mul_pd(want1, s));
        let v0 = _mm256_sub_pd(v0, _mm256_mul_pd(_mm256_sub_pd(acc0, j0), c.inv_m));
        let v1 = _mm256_sub_pd(v1, _mm256_mul_pd(_mm256_sub_pd(acc1, j1), c.inv_m));
        let want_a = _mm256_add_pd(
            ja,
            _mm256_mul_pd(c.moment, _mm256_sub_pd(w, lane(&n.wc, h))),
        );
        let acc_a = _mm256_min_pd(c.ang, _mm256_max_pd(_mm256_xor_pd(c.ang, c.sign), want_a));
        let w = _mm256_sub_pd(w, _mm256_mul_pd(_mm256_sub_pd(acc_a, ja), c.inv_i));
        let changed = _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(acc_a, ja),
            _mm256_or_pd(
                _mm256_cmp_pd::<_CMP_NEQ_UQ>(acc0, j0),
                _mm256_cmp_pd::<_CMP_NEQ_UQ>(acc1, j1),
            ),
        );
        ([v0, v1, w, acc0, acc1, acc_a], changed)
    }

    /// `x`, with the optimiser no longer knowing where it came from. A store of a blend of the
    /// value loaded from the same address would otherwise become a masked store (`vmaskmovpd`),
    /// which on AMD's Zen 3 takes about seven cycles where a plain store takes one
    /// (host-sim/README.md, session 8): fourteen of them per iteration of four lanes.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn opaque(mut x: __m256d) -> __m256d {
        // SAFETY: the instruction string is empty (a comment naming the register): nothing is
        // executed, read or written; the register keeps its value.
        unsafe {
            core::arch::asm!("/* {0} */", inout(ymm_reg) x, options(pure, nomem, nostack, preserves_flags));
        }
        x
    }
}

/// [`avx2`]'s contact and drive steps on all eight lanes of [`PairLanes`] in AVX-512
/// registers: the same operations in the same order (`_mm512_max_pd` and `_mm512_min_pd` select
/// as their AVX2 forms do, comparisons give masks of the same predicates), each a lane's IEEE
/// result.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    pub(super) use core::arch::x86_64::*;

    use super::{Caps, Lane, LinkLanes, NodeLanes, LANES};

    /// A robot's velocity on eight lanes: `v[0]`, `v[1]`, `w`.
    pub(super) type Velocity = [__m512d; 3];

    /// The sub-step's constants, broadcast.
    pub(super) struct Consts {
        sign: __m512d,
        zero: __m512d,
        one: __m512d,
        inv_m: __m512d,
        inv_i: __m512d,
        lin: __m512d,
        lin_sq: __m512d,
        ang: __m512d,
        moment: __m512d,
        mass: __m512d,
    }

    impl Consts {
        #[target_feature(enable = "avx512f")]
        #[inline]
        pub(super) fn new(caps: Caps) -> Consts {
            Consts {
                sign: _mm512_set1_pd(-0.0),
                zero: _mm512_setzero_pd(),
                one: _mm512_set1_pd(1.0),
                inv_m: _mm512_set1_pd(caps.inv_m),
                inv_i: _mm512_set1_pd(caps.inv_i),
                lin: _mm512_set1_pd(caps.lin),
                lin_sq: _mm512_set1_pd(caps.lin * caps.lin),
                ang: _mm512_set1_pd(caps.ang),
                moment: _mm512_set1_pd(caps.moment),
                mass: _mm512_set1_pd(super::super::MASS),
            }
        }
    }

    /// All eight lanes of `x`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn lane(x: &Lane<LANES>) -> __m512d {
        // SAFETY: `x` holds the eight f64 read.
        unsafe { _mm512_loadu_pd(x.as_ptr()) }
    }

    /// The lanes of `x` in `live` take `new`; the others keep their values.
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) fn store(x: &mut Lane<LANES>, new: __m512d, live: __mmask8) {
        // SAFETY: `x` holds the eight f64 read and written.
        unsafe {
            let at = x.as_mut_ptr();
            _mm512_storeu_pd(
                at,
                _mm512_mask_blend_pd(live, opaque(_mm512_loadu_pd(at)), new),
            );
        }
    }

    /// `x`, with its origin hidden from the compiler, so that [`store`]'s load, blend and
    /// plain store stay as written instead of folding into one masked store: the next
    /// iteration loads the whole field again, and a full-width load is forwarded from a plain
    /// store, as on the AVX2 path.
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn opaque(mut x: __m512d) -> __m512d {
        // SAFETY: the instruction string is empty (a comment naming the register): nothing is
        // executed, read or written; the register keeps its value.
        unsafe {
            core::arch::asm!("/* {0} */", inout(zmm_reg) x, options(pure, nomem, nostack, preserves_flags));
        }
        x
    }

    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) fn load_node(n: &NodeLanes<LANES>) -> Velocity {
        [lane(&n.v[0]), lane(&n.v[1]), lane(&n.w)]
    }

    /// A robot's iteration results ([`drive`]'s) stored where `live`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) fn store_node(n: &mut NodeLanes<LANES>, new: [__m512d; 6], live: __mmask8) {
        let [v0, v1, w, j0, j1, ja] = new;
        store(&mut n.v[0], v0, live);
        store(&mut n.v[1], v1, live);
        store(&mut n.w, w, live);
        store(&mut n.j_lin[0], j0, live);
        store(&mut n.j_lin[1], j1, live);
        store(&mut n.j_ang, ja, live);
    }

    /// [`Link::solve_between`](super::Link) of every lane of `k` between robots `a` and `b`:
    /// their new velocities, the new impulses and the lanes where either changed.
    #[target_feature(enable = "avx512f,avx512dq")]
    #[inline]
    pub(super) fn contact(
        c: &Consts,
        k: &LinkLanes<LANES>,
        a: Velocity,
        b: Velocity,
    ) -> (Velocity, Velocity, __m512d, __m512d, __mmask8) {
        let [mut av0, mut av1, mut aw] = a;
        let [mut bv0, mut bv1, mut bw] = b;
        let (sign, zero) = (c.sign, c.zero);
        let (n0, n1) = (lane(&k.n[0]), lane(&k.n[1]));
        let (p10, p11) = (lane(&k.r1_perp[0]), lane(&k.r1_perp[1]));
        let (p20, p21) = (lane(&k.r2_perp[0]), lane(&k.r2_perp[1]));
        let (jn_old, jt_old) = (lane(&k.jn), lane(&k.jt));

        let mut vr0 = _mm512_xor_pd(_mm512_add_pd(av0, _mm512_mul_pd(aw, p10)), sign);
        let mut vr1 = _mm512_xor_pd(_mm512_add_pd(av1, _mm512_mul_pd(aw, p11)), sign);
        vr0 = _mm512_add_pd(vr0, _mm512_add_pd(bv0, _mm512_mul_pd(bw, p20)));
        vr1 = _mm512_add_pd(vr1, _mm512_add_pd(bv1, _mm512_mul_pd(bw, p21)));
        let (t0, t1) = (_mm512_xor_pd(n1, sign), n0);
        let vrn = _mm512_add_pd(_mm512_mul_pd(vr0, n0), _mm512_mul_pd(vr1, n1));
        let vrt = _mm512_add_pd(_mm512_mul_pd(vr0, t0), _mm512_mul_pd(vr1, t1));
        let jn = _mm512_max_pd(
            _mm512_sub_pd(jn_old, _mm512_mul_pd(vrn, lane(&k.n_mass))),
            zero,
        );
        let jt_max = _mm512_mul_pd(lane(&k.friction), jn);
        let jt = _mm512_sub_pd(jt_old, _mm512_mul_pd(vrt, lane(&k.t_mass)));
        let jt = _mm512_min_pd(jt_max, _mm512_max_pd(_mm512_xor_pd(jt_max, sign), jt));
        let (djn, djt) = (_mm512_sub_pd(jn, jn_old), _mm512_sub_pd(jt, jt_old));
        let jv0 = _mm512_add_pd(_mm512_mul_pd(n0, djn), _mm512_mul_pd(t0, djt));
        let jv1 = _mm512_add_pd(_mm512_mul_pd(n1, djn), _mm512_mul_pd(t1, djt));
        // Link::apply_between.
        av0 = _mm512_sub_pd(av0, _mm512_mul_pd(jv0, c.inv_m));
        av1 = _mm512_sub_pd(av1, _mm512_mul_pd(jv1, c.inv_m));
        let moment_a = _mm512_add_pd(_mm512_mul_pd(p11, jv1), _mm512_mul_pd(p10, jv0));
        aw = _mm512_sub_pd(aw, _mm512_mul_pd(moment_a, c.inv_i));
        bv0 = _mm512_add_pd(bv0, _mm512_mul_pd(jv0, c.inv_m));
        bv1 = _mm512_add_pd(bv1, _mm512_mul_pd(jv1, c.inv_m));
        let moment_b = _mm512_add_pd(_mm512_mul_pd(p21, jv1), _mm512_mul_pd(p20, jv0));
        bw = _mm512_add_pd(bw, _mm512_mul_pd(moment_b, c.inv_i));
        let changed = _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(djn, zero)
            | _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(djt, zero);
        ([av0, av1, aw], [bv0, bv1, bw], jn, jt, changed)
    }

    /// [`Node::drive_iteration`](super::Node) of every lane of robot `n` at velocity `v`: its
    /// new velocity and drive impulses (`v[0]`, `v[1]`, `w`, `j_lin[0]`, `j_lin[1]`,
    /// `j_ang`) and the lanes where an impulse changed.
    #[target_feature(enable = "avx512f,avx512dq")]
    #[inline]
    pub(super) fn drive(c: &Consts, n: &NodeLanes<LANES>, v: Velocity) -> ([__m512d; 6], __mmask8) {
        let [v0, v1, w] = v;
        let (j0, j1, ja) = (lane(&n.j_lin[0]), lane(&n.j_lin[1]), lane(&n.j_ang));
        let want0 = _mm512_add_pd(j0, _mm512_mul_pd(c.mass, _mm512_sub_pd(v0, lane(&n.vc[0]))));
        let want1 = _mm512_add_pd(j1, _mm512_mul_pd(c.mass, _mm512_sub_pd(v1, lane(&n.vc[1]))));
        // clamp_len.
        let l2 = _mm512_add_pd(_mm512_mul_pd(want0, want0), _mm512_mul_pd(want1, want1));
        let s = _mm512_mask_blend_pd(
            _mm512_cmp_pd_mask::<_CMP_GT_OQ>(l2, c.lin_sq),
            c.one,
            _mm512_div_pd(c.lin, _mm512_sqrt_pd(l2)),
        );
        let (acc0, acc1) = (_mm512_mul_pd(want0, s), _mm512_mul_pd(want1, s));
        let v0 = _mm512_sub_pd(v0, _mm512_mul_pd(_mm512_sub_pd(acc0, j0), c.inv_m));
        let v1 = _mm512_sub_pd(v1, _mm512_mul_pd(_mm512_sub_pd(acc1, j1), c.inv_m));
        let want_a = _mm512_add_pd(ja, _mm512_mul_pd(c.moment, _mm512_sub_pd(w, lane(&n.wc))));
        let acc_a = _mm512_min_pd(c.ang, _mm512_max_pd(_mm512_xor_pd(c.ang, c.sign), want_a));
        let w = _mm512_sub_pd(w, _mm512_mul_pd(_mm512_sub_pd(acc_a, ja), c.inv_i));
        let changed = _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(acc_a, ja)
            | _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(acc0, j0)
            | _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(acc1, j1);
        ([v0, v1, w, acc0, acc1, acc_a], changed)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Body, ContactPoint, MASS, MAX_FORCE, MAX_TORQUE, ROBOT_FRICTION};
    use super::*;

    /// A value of the solver's scale with a random sign, sometimes exactly zero (either
    /// sign) so that islands start at rest and the clamps meet zero caps.
    fn value(r: &mut u64, scale: f64) -> f64 {
        *r ^= *r << 13;
        *r ^= *r >> 7;
        *r ^= *r << 17;
        match *r % 16 {
            0 => 0.0,
            1 => -0.0,
            _ => ((*r >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * scale,
        }
    }

    fn caps() -> Caps {
        let moment = Body {
            radius: 0.0165,
            offset: 0.0092,
        }
        .moment();
        Caps {
            lin: MAX_FORCE * 0.01,
            ang: MAX_TORQUE * 0.01,
            inv_m: 1.0 / MASS,
            moment,
            inv_i: 1.0 / moment,
        }
    }

    fn node(r: &mut u64, caps: Caps) -> Node {
        Node {
            motion: Motion {
                v: [value(r, 0.02), value(r, 0.02)],
                w: value(r, 1.0),
                j_lin: [value(r, 2.0 * caps.lin), value(r, 2.0 * caps.lin)],
                j_ang: value(r, 2.0 * caps.ang),
            },
            vc: [value(r, 0.01), value(r, 0.01)],
            wc: value(r, 0.8),
        }
    }

    /// Robots at rest on a zero target half the time: zero relative velocity, zero caps,
    /// signed zeros.
    fn maybe_at_rest(r: &mut u64, nodes: &mut [Node]) {
        if value(r, 1.0) > 0.5 {
            for n in nodes {
                (n.motion.v, n.motion.w) = ([0.0; 2], 0.0);
                (n.vc, n.wc) = ([0.0; 2], 0.0);
            }
        }
    }

    fn link(r: &mut u64, a: u32, b: u32) -> Link {
        let angle = value(r, 4.0);
        let at = ContactPoint {
            n: [angle.cos(), angle.sin()],
            r1_perp: [value(r, 0.03), value(r, 0.03)],
            r2_perp: [value(r, 0.03), value(r, 0.03)],
            n_mass: 0.004 + value(r, 0.001),
            t_mass: 0.003 + value(r, 0.001),
            friction: ROBOT_FRICTION,
        };
        Link {
            a,
            b,
            jn: if value(r, 1.0) > 0.0 {
                value(r, 1e-4).abs()
            } else {
                0.0
            },
            jt: value(r, 5e-5),
            at,
        }
    }

    fn island(r: &mut u64, caps: Caps) -> PairIsland {
        let mut nodes = [node(r, caps), node(r, caps)];
        maybe_at_rest(r, &mut nodes);
        let [a, b] = nodes;
        PairIsland {
            a,
            b,
            l: link(r, 0, 1),
            ..PairIsland::default()
        }
    }

    /// The island alone, as the solver did before the lanes.
    fn solve_alone(p: &mut PairIsland, caps: Caps) {
        for _ in 0..SOLVER_ITERATIONS {
            let mut changed = p.l.solve_between(&mut p.a, Some(&mut p.b), caps);
            changed |= p.a.drive_iteration(caps);
            changed |= p.b.drive_iteration(caps);
            p.iterations += 1;
            if !changed {
                break;
            }
        }
    }

    fn node_bits(n: &Node) -> [u64; 6] {
        let m = &n.motion;
        [m.v[0], m.v[1], m.w, m.j_lin[0], m.j_lin[1], m.j_ang].map(f64::to_bits)
    }

    fn bits(p: &PairIsland) -> Vec<u64> {
        let mut out = vec![p.iterations, p.l.jn.to_bits(), p.l.jt.to_bits()];
        for n in [p.a, p.b] {
            out.extend(node_bits(&n));
        }
        out
    }

    /// `lanes` after every iteration, lane by lane and (where the processor has it) in AVX2
    /// registers.
    fn both_paths<G: LaneGroup + Copy>(lanes: G, caps: Caps) -> (G, Option<G>) {
        let mut scalar = lanes;
        for _ in 0..SOLVER_ITERATIONS {
            scalar.step_lanes(caps);
        }
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::is_x86_feature_detected!("avx2").then(|| {
            let mut v = lanes;
            for _ in 0..SOLVER_ITERATIONS {
                // SAFETY: the processor has AVX2, as just checked.
                unsafe { v.step_avx2(caps) };
            }
            v
        });
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = None;
        (scalar, avx2)
    }

    /// Every lane, on the scalar path and on AVX2 and AVX-512 where the processor has them,
    /// ends with the bits and iteration count of its island solved alone, groups full or not.
    #[test]
    fn lanes_solve_each_island_as_alone() {
        let caps = caps();
        let mut r = 0x2545_F491_4F6C_DD1D;
        let mut iterations_seen = [false; SOLVER_ITERATIONS as usize + 1];
        let mut avx512_checked = false;
        for group in 0..4000 {
            let count = 1 + group % LANES;
            let islands: Vec<PairIsland> = (0..count).map(|_| island(&mut r, caps)).collect();
            let mut lanes = PairLanes::default();
            for (l, p) in islands.iter().enumerate() {
                lanes.put(l, p);
            }
            lanes.clear_from(count);
            let (scalar, avx2) = both_paths(lanes, caps);
            // Each width on its own (`step_avx2` picks one per iteration).
            #[cfg(target_arch = "x86_64")]
            let (avx2_halves, avx512) = (
                std::is_x86_feature_detected!("avx2").then(|| {
                    let mut v = lanes;
                    for _ in 0..SOLVER_ITERATIONS {
                        let upper = v.live[4..].iter().any(|&x| x);
                        // SAFETY: the processor has AVX2, as just checked.
                        unsafe { v.step_avx2_halves(caps, upper) };
                    }
                    v
                }),
                (std::is_x86_feature_detected!("avx512f")
                    && std::is_x86_feature_detected!("avx512dq"))
                .then(|| {
                    let mut v = lanes;
                    for _ in 0..SOLVER_ITERATIONS {
                        // SAFETY: the processor has both features, as just checked.
                        unsafe { v.step_avx512(caps) };
                    }
                    v
                }),
            );
            #[cfg(not(target_arch = "x86_64"))]
            let (avx2_halves, avx512): (Option<PairLanes>, Option<PairLanes>) = (None, None);
            avx512_checked |= avx512.is_some();
            for (l, p) in islands.iter().enumerate() {
                let mut alone = *p;
                solve_alone(&mut alone, caps);
                iterations_seen[alone.iterations as usize] = true;
                assert_eq!(
                    bits(&scalar.take(l)),
                    bits(&alone),
                    "group {group} lane {l}"
                );
                if let Some(v) = &avx2 {
                    assert_eq!(
                        bits(&v.take(l)),
                        bits(&alone),
                        "AVX2 group {group} lane {l}"
                    );
                }
                for (path, v) in [("AVX2 halves", &avx2_halves), ("AVX-512", &avx512)] {
                    if let Some(v) = v {
                        assert_eq!(
                            bits(&v.take(l)),
                            bits(&alone),
                            "{path} group {group} lane {l}"
                        );
                    }
                }
            }
        }
        // The inputs stop islands early and late, not all after the same iteration.
        assert!(iterations_seen[1..].iter().filter(|&&x| x).count() >= 5);
        eprintln!("pair lanes checked against the island alone with AVX-512: {avx512_checked}");
    }

    /// A chain as the general islands solve it: robots in the global order, contacts between
    /// them in the island's order, each iteration every contact then every drive.
    fn solve_as_general(nodes: &mut [Node; 3], links: &mut [Link; 2], caps: Caps) -> u64 {
        for it in 1..=u64::from(SOLVER_ITERATIONS) {
            let mut changed = false;
            for l in links.iter_mut() {
                changed |= l.solve(nodes, caps);
            }
            for n in nodes.iter_mut() {
                changed |= n.drive_iteration(caps);
            }
            if !changed {
                return it;
            }
        }
        u64::from(SOLVER_ITERATIONS)
    }

    /// The three ways two contacts, each from its lower robot, chain three robots in the
    /// global order: the middle robot the `a` of both, the `b` of the first and the `a` of
    /// the second, the `b` of both.
    const CHAINS: [[(u32, u32); 2]; 3] = [[(0, 1), (0, 2)], [(0, 1), (1, 2)], [(0, 2), (1, 2)]];

    /// Every lane of the chain lanes, scalar and AVX2, ends with the bits and iterations its
    /// chain gets from the general islands' solver, in all three shapes, groups full or not;
    /// and the solved chain goes back to the right robots and contacts.
    #[test]
    fn chain_lanes_solve_each_chain_as_the_general_solver() {
        let caps = caps();
        let mut r = 0x9E37_79B9_7F4A_7C15;
        let mut iterations_seen = [false; SOLVER_ITERATIONS as usize + 1];
        let mut shapes_seen = [0u32; 3];
        for group in 0..4000 {
            let count = 1 + group % CHAIN_LANES;
            let chains: Vec<_> = (0..count)
                .map(|l| {
                    // Robots with global indices 10 + 3 l + local place, contacts 7 + 2 l + order.
                    let shape = (value(&mut r, 1.0).to_bits() % 3) as usize;
                    shapes_seen[shape] += 1;
                    let mut nodes = [node(&mut r, caps), node(&mut r, caps), node(&mut r, caps)];
                    maybe_at_rest(&mut r, &mut nodes);
                    let links = CHAINS[shape].map(|(a, b)| link(&mut r, a, b));
                    let robots = [0, 1, 2].map(|k| 10 + 3 * l + k);
                    let contacts = [0, 1].map(|k| 7 + 2 * l + k);
                    (robots, contacts, nodes, links)
                })
                .collect();
            let mut lanes = ChainLanes::default();
            for (l, &(robots, contacts, nodes, links)) in chains.iter().enumerate() {
                let chain = ChainIsland::new(robots, contacts, nodes, links);
                lanes.put(l, &chain);
                // A chain comes back from its lane with each contact on the same robots.
                let back = lanes.take(l);
                for (k, taken) in back.links.iter().enumerate() {
                    let (a, b) = (back.robots[taken.a as usize], back.robots[taken.b as usize]);
                    assert_eq!(
                        (a, b),
                        (robots[links[k].a as usize], robots[links[k].b as usize]),
                        "group {group} contact {k}: the ends' robots"
                    );
                }
            }
            lanes.clear_from(count);
            let (scalar, avx2) = both_paths(lanes, caps);
            for (l, &(robots, contacts, mut nodes, mut links)) in chains.iter().enumerate() {
                let iterations = solve_as_general(&mut nodes, &mut links, caps);
                iterations_seen[iterations as usize] = true;
                let avx2_taken = avx2.as_ref().map(|v| ("AVX2", v.take(l)));
                let solved = [Some(("scalar", scalar.take(l))), avx2_taken];
                for (path, c) in solved.into_iter().flatten() {
                    assert_eq!(c.iterations, iterations, "{path} group {group} lane {l}");
                    assert_eq!(c.contacts, contacts, "{path} group {group} lane {l}");
                    for (robot, n) in c.robots.iter().zip(&c.nodes) {
                        let k = robot - robots[0];
                        assert_eq!(
                            node_bits(n),
                            node_bits(&nodes[k]),
                            "{path} group {group} lane {l} robot {k}"
                        );
                    }
                    for (q, k) in c.links.iter().enumerate() {
                        assert_eq!(
                            [k.jn, k.jt].map(f64::to_bits),
                            [links[q].jn, links[q].jt].map(f64::to_bits),
                            "{path} group {group} lane {l} contact {q}"
                        );
                    }
                }
            }
        }
        assert!(iterations_seen[1..].iter().filter(|&&x| x).count() >= 5);
        assert!(shapes_seen.iter().all(|&n| n > 1000), "{shapes_seen:?}");
    }
}
