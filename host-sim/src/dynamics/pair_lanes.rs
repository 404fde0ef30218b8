//! Two-robot islands solved in SIMD lanes: [`LANES`] islands, one per lane, each field of
//! their robots and contact an array across the lanes, so that one vector instruction does
//! the same step of every island's iteration.
//!
//! Each lane does the scalar solver's operations ([`Link::solve_between`], then
//! [`Node::drive_iteration`] of its two robots) on the values of its island, in their order:
//! without AVX2 by running that very code lane by lane ([`PairLanes::step_lanes`]; the
//! compiler does not vectorize it), with AVX2 in intrinsics, four lanes to a register. An
//! IEEE add, subtract, multiply, divide, square root or compare in a lane gives the bits it
//! gives alone (no FMA contraction, no reassociation: Rust allows neither). A branch of the
//! scalar code becomes a blend computing the same value (`clamp_len`'s square root and
//! division are computed in every lane and kept where the length exceeds the cap). An island whose last iteration changed no
//! impulse stops, as before: its lane keeps its values (a blend) and counts no iteration,
//! so further steps of a group change nothing in it.

use super::{Caps, Link, Node, PairIsland, SOLVER_ITERATIONS};

/// Islands per group: two AVX2 registers of f64, their chains side by side (sixteen, four
/// registers, were slower: alternated timings, README).
pub(super) const LANES: usize = 8;

/// One field of every lane.
type Lane = [f64; LANES];

/// The robots `a` (or `b`) of the islands in the lanes: [`Node`]'s fields across lanes.
#[derive(Clone, Copy, Debug, Default)]
struct NodeLanes {
    v: [Lane; 2],
    w: Lane,
    j_lin: [Lane; 2],
    j_ang: Lane,
    vc: [Lane; 2],
    wc: Lane,
}

impl NodeLanes {
    #[inline(always)]
    fn get(&self, l: usize) -> Node {
        Node {
            v: [self.v[0][l], self.v[1][l]],
            w: self.w[l],
            j_lin: [self.j_lin[0][l], self.j_lin[1][l]],
            j_ang: self.j_ang[l],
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
        keep_if(&mut self.v[0][l], n.v[0], live);
        keep_if(&mut self.v[1][l], n.v[1], live);
        keep_if(&mut self.w[l], n.w, live);
        keep_if(&mut self.j_lin[0][l], n.j_lin[0], live);
        keep_if(&mut self.j_lin[1][l], n.j_lin[1], live);
        keep_if(&mut self.j_ang[l], n.j_ang, live);
    }
}

/// The contacts of the islands in the lanes: [`Link`]'s fields across lanes.
#[derive(Clone, Copy, Debug, Default)]
struct LinkLanes {
    jn: Lane,
    jt: Lane,
    n: [Lane; 2],
    r1_perp: [Lane; 2],
    r2_perp: [Lane; 2],
    n_mass: Lane,
    t_mass: Lane,
    friction: Lane,
}

impl LinkLanes {
    #[inline(always)]
    fn get(&self, l: usize) -> Link {
        let mut k = Link {
            a: 0,
            b: 1,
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

/// Up to [`LANES`] warm-started two-robot islands, one per lane; a lane with no island is
/// not live and is never read back.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct PairLanes {
    a: NodeLanes,
    b: NodeLanes,
    link: LinkLanes,
    /// Whether the lane's last iteration changed an impulse (false: done, or empty).
    live: [bool; LANES],
    iterations: [u64; LANES],
    /// Each lane's robots and contact in the global arrays.
    place: [(usize, usize, usize); LANES],
}

impl PairLanes {
    /// Lane `l` takes island `p` (warm-started, no iteration yet).
    pub(super) fn put(&mut self, l: usize, p: &PairIsland) {
        self.a.set(l, &p.a);
        self.b.set(l, &p.b);
        self.link.set(l, &p.l);
        self.live[l] = true;
        self.iterations[l] = 0;
        self.place[l] = (p.i, p.j, p.k);
    }

    /// Lane `l`'s island as solved.
    pub(super) fn take(&self, l: usize) -> PairIsland {
        let (i, j, k) = self.place[l];
        PairIsland {
            i,
            j,
            k,
            a: self.a.get(l),
            b: self.b.get(l),
            l: self.link.get(l),
            iterations: self.iterations[l],
        }
    }

    /// Marks lanes `from..` empty (after a group smaller than [`LANES`] was put).
    pub(super) fn clear_from(&mut self, from: usize) {
        self.live[from..].iter_mut().for_each(|x| *x = false);
    }

    /// The islands' iterations, to the last one that changes an impulse in any lane.
    pub(super) fn solve(&mut self, caps: Caps) {
        for _ in 0..SOLVER_ITERATIONS {
            if !self.step(caps) {
                break;
            }
        }
    }

    /// One iteration of every live lane, in AVX2 registers where the processor has them, else
    /// lane by lane (the same bits: see the module's doc); returns whether a lane is still
    /// live. [`Dynamics::solve_local_islands`](super::Dynamics) calls it between its own
    /// iterations, so that the processor overlaps both chains.
    pub(super) fn step(&mut self, caps: Caps) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2, the only feature `step_avx2` enables.
            return unsafe { self.step_avx2(caps) };
        }
        self.step_lanes(caps);
        self.live.iter().any(|&x| x)
    }

    /// Every live lane's iteration: the contact, then robot `a`'s drive, then `b`'s, as
    /// [`Dynamics::solve_pairs`](super::Dynamics) did for each island.
    #[inline(always)]
    fn step_lanes(&mut self, caps: Caps) {
        for l in 0..LANES {
            let (mut a, mut b, mut k) = (self.a.get(l), self.b.get(l), self.link.get(l));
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

    /// [`PairLanes::step_lanes`] four lanes to an AVX2 register, the same operations in the
    /// same order in each lane (`_mm256_max_pd(a, b)` is `if a > b { a } else { b }`, which
    /// is `clamp_within`'s and `f64::max(x, 0.0)`'s select; comparisons are ordered, `!=`
    /// unordered, as Rust's).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2(&mut self, caps: Caps) -> bool {
        let mut live = 0;
        for h in (0..LANES).step_by(4) {
            // Four stopped or empty lanes would only blend their values back.
            if self.live[h..h + 4].iter().any(|&x| x) {
                live |= self.iterate_avx2_lanes(h, caps);
            }
        }
        // From the registers: a read of the flags just stored byte by byte would have to wait
        // for those stores (one wide load cannot be forwarded from several narrow stores).
        live != 0
    }

    /// One iteration of lanes `h..h + 4`; returns their live flags as bits.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn iterate_avx2_lanes(&mut self, h: usize, caps: Caps) -> i32 {
        use core::arch::x86_64::*;
        let live_in = _mm256_castsi256_pd(_mm256_set_epi64x(
            -(self.live[h + 3] as i64),
            -(self.live[h + 2] as i64),
            -(self.live[h + 1] as i64),
            -(self.live[h] as i64),
        ));
        let sign = _mm256_set1_pd(-0.0);
        let zero = _mm256_setzero_pd();
        let one = _mm256_set1_pd(1.0);
        let inv_m = _mm256_set1_pd(caps.inv_m);
        let inv_i = _mm256_set1_pd(caps.inv_i);
        let lane = |x: &Lane| {
            // SAFETY: `h + 4 <= LANES` (`live_in` indexed `live[h + 3]`, checked), so the
            // four f64 read are within `x`.
            unsafe { _mm256_loadu_pd(x.as_ptr().add(h)) }
        };
        let (a, b, k) = (&self.a, &self.b, &self.link);
        let (mut av0, mut av1, mut aw) = (lane(&a.v[0]), lane(&a.v[1]), lane(&a.w));
        let (mut bv0, mut bv1, mut bw) = (lane(&b.v[0]), lane(&b.v[1]), lane(&b.w));
        let (n0, n1) = (lane(&k.n[0]), lane(&k.n[1]));
        let (p10, p11) = (lane(&k.r1_perp[0]), lane(&k.r1_perp[1]));
        let (p20, p21) = (lane(&k.r2_perp[0]), lane(&k.r2_perp[1]));
        let (jn_old, jt_old) = (lane(&k.jn), lane(&k.jt));

        // Link::solve_between.
        let mut vr0 = _mm256_xor_pd(_mm256_add_pd(av0, _mm256_mul_pd(aw, p10)), sign);
        let mut vr1 = _mm256_xor_pd(_mm256_add_pd(av1, _mm256_mul_pd(aw, p11)), sign);
        vr0 = _mm256_add_pd(vr0, _mm256_add_pd(bv0, _mm256_mul_pd(bw, p20)));
        vr1 = _mm256_add_pd(vr1, _mm256_add_pd(bv1, _mm256_mul_pd(bw, p21)));
        let (t0, t1) = (_mm256_xor_pd(n1, sign), n0);
        let vrn = _mm256_add_pd(_mm256_mul_pd(vr0, n0), _mm256_mul_pd(vr1, n1));
        let vrt = _mm256_add_pd(_mm256_mul_pd(vr0, t0), _mm256_mul_pd(vr1, t1));
        let jn = _mm256_max_pd(
            _mm256_sub_pd(jn_old, _mm256_mul_pd(vrn, lane(&k.n_mass))),
            zero,
        );
        let jt_max = _mm256_mul_pd(lane(&k.friction), jn);
        let jt = _mm256_sub_pd(jt_old, _mm256_mul_pd(vrt, lane(&k.t_mass)));
        let jt = _mm256_min_pd(jt_max, _mm256_max_pd(_mm256_xor_pd(jt_max, sign), jt));
        let (djn, djt) = (_mm256_sub_pd(jn, jn_old), _mm256_sub_pd(jt, jt_old));
        let jv0 = _mm256_add_pd(_mm256_mul_pd(n0, djn), _mm256_mul_pd(t0, djt));
        let jv1 = _mm256_add_pd(_mm256_mul_pd(n1, djn), _mm256_mul_pd(t1, djt));
        // Link::apply_between.
        av0 = _mm256_sub_pd(av0, _mm256_mul_pd(jv0, inv_m));
        av1 = _mm256_sub_pd(av1, _mm256_mul_pd(jv1, inv_m));
        let moment_a = _mm256_add_pd(_mm256_mul_pd(p11, jv1), _mm256_mul_pd(p10, jv0));
        aw = _mm256_sub_pd(aw, _mm256_mul_pd(moment_a, inv_i));
        bv0 = _mm256_add_pd(bv0, _mm256_mul_pd(jv0, inv_m));
        bv1 = _mm256_add_pd(bv1, _mm256_mul_pd(jv1, inv_m));
        let moment_b = _mm256_add_pd(_mm256_mul_pd(p21, jv1), _mm256_mul_pd(p20, jv0));
        bw = _mm256_add_pd(bw, _mm256_mul_pd(moment_b, inv_i));
        let mut changed = _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(djn, zero),
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(djt, zero),
        );

        // Node::drive_iteration of robot a, then of robot b.
        let lin = _mm256_set1_pd(caps.lin);
        let lin_sq = _mm256_set1_pd(caps.lin * caps.lin);
        let ang = _mm256_set1_pd(caps.ang);
        let moment = _mm256_set1_pd(caps.moment);
        let mass = _mm256_set1_pd(super::MASS);
        let drive = |n: &NodeLanes, v0: __m256d, v1: __m256d, w: __m256d| {
            let (j0, j1, ja) = (lane(&n.j_lin[0]), lane(&n.j_lin[1]), lane(&n.j_ang));
            let want0 = _mm256_add_pd(j0, _mm256_mul_pd(mass, _mm256_sub_pd(v0, lane(&n.vc[0]))));
            let want1 = _mm256_add_pd(j1, _mm256_mul_pd(mass, _mm256_sub_pd(v1, lane(&n.vc[1]))));
            // clamp_len.
            let l2 = _mm256_add_pd(_mm256_mul_pd(want0, want0), _mm256_mul_pd(want1, want1));
            let s = _mm256_blendv_pd(
                one,
                _mm256_div_pd(lin, _mm256_sqrt_pd(l2)),
                _mm256_cmp_pd::<_CMP_GT_OQ>(l2, lin_sq),
            );
            let (acc0, acc1) = (_mm256_mul_pd(want0, s), _mm256_mul_pd(want1, s));
            let v0 = _mm256_sub_pd(v0, _mm256_mul_pd(_mm256_sub_pd(acc0, j0), inv_m));
            let v1 = _mm256_sub_pd(v1, _mm256_mul_pd(_mm256_sub_pd(acc1, j1), inv_m));
            let want_a = _mm256_add_pd(ja, _mm256_mul_pd(moment, _mm256_sub_pd(w, lane(&n.wc))));
            let acc_a = _mm256_min_pd(ang, _mm256_max_pd(_mm256_xor_pd(ang, sign), want_a));
            let w = _mm256_sub_pd(w, _mm256_mul_pd(_mm256_sub_pd(acc_a, ja), inv_i));
            let changed = _mm256_or_pd(
                _mm256_cmp_pd::<_CMP_NEQ_UQ>(acc_a, ja),
                _mm256_or_pd(
                    _mm256_cmp_pd::<_CMP_NEQ_UQ>(acc0, j0),
                    _mm256_cmp_pd::<_CMP_NEQ_UQ>(acc1, j1),
                ),
            );
            ([v0, v1, w, acc0, acc1, acc_a], changed)
        };
        let (a_new, a_changed) = drive(a, av0, av1, aw);
        let (b_new, b_changed) = drive(b, bv0, bv1, bw);
        changed = _mm256_or_pd(changed, _mm256_or_pd(a_changed, b_changed));

        // The live lanes take the iteration's values.
        let store = |x: &mut Lane, new: __m256d| {
            // SAFETY: as `lane`'s read; AVX2 is enabled in this function.
            unsafe {
                let at = x.as_mut_ptr().add(h);
                _mm256_storeu_pd(
                    at,
                    _mm256_blendv_pd(opaque(_mm256_loadu_pd(at)), new, live_in),
                );
            }
        };
        for (n, new) in [(&mut self.a, a_new), (&mut self.b, b_new)] {
            let [v0, v1, w, j0, j1, ja] = new;
            store(&mut n.v[0], v0);
            store(&mut n.v[1], v1);
            store(&mut n.w, w);
            store(&mut n.j_lin[0], j0);
            store(&mut n.j_lin[1], j1);
            store(&mut n.j_ang, ja);
        }
        store(&mut self.link.jn, jn);
        store(&mut self.link.jt, jt);
        let live_out = _mm256_movemask_pd(_mm256_and_pd(live_in, changed));
        for l in 0..4 {
            self.iterations[h + l] += self.live[h + l] as u64;
            self.live[h + l] = live_out & (1 << l) != 0;
        }
        live_out
    }
}

/// `x`, with the optimiser no longer knowing where it came from. A store of a blend of the
/// value loaded from the same address would otherwise become a masked store (`vmaskmovpd`),
/// which on AMD's Zen 3 takes about seven cycles where a plain store takes one (host-sim/README.md,
/// session 8): fourteen of them per iteration of four lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn opaque(mut x: core::arch::x86_64::__m256d) -> core::arch::x86_64::__m256d {
    // SAFETY: the instruction string is empty (a comment naming the register): nothing is
    // executed, read or written; the register keeps its value.
    unsafe {
        core::arch::asm!("/* {0} */", inout(ymm_reg) x, options(pure, nomem, nostack, preserves_flags));
    }
    x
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

    fn island(r: &mut u64, caps: Caps) -> PairIsland {
        let node = |r: &mut u64| Node {
            v: [value(r, 0.02), value(r, 0.02)],
            w: value(r, 1.0),
            j_lin: [value(r, 2.0 * caps.lin), value(r, 2.0 * caps.lin)],
            j_ang: value(r, 2.0 * caps.ang),
            vc: [value(r, 0.01), value(r, 0.01)],
            wc: value(r, 0.8),
        };
        let (mut a, mut b) = (node(r), node(r));
        if value(r, 1.0) > 0.5 {
            // At rest on a zero target: zero relative velocity, zero caps, signed zeros.
            for n in [&mut a, &mut b] {
                (n.v, n.w, n.vc, n.wc) = ([0.0; 2], 0.0, [0.0; 2], 0.0);
            }
        }
        let angle = value(r, 4.0);
        let at = ContactPoint {
            n: [angle.cos(), angle.sin()],
            r1_perp: [value(r, 0.03), value(r, 0.03)],
            r2_perp: [value(r, 0.03), value(r, 0.03)],
            n_mass: 0.004 + value(r, 0.001),
            t_mass: 0.003 + value(r, 0.001),
            friction: ROBOT_FRICTION,
        };
        let l = Link {
            a: 0,
            b: 1,
            jn: if value(r, 1.0) > 0.0 {
                value(r, 1e-4).abs()
            } else {
                0.0
            },
            jt: value(r, 5e-5),
            at,
        };
        PairIsland {
            a,
            b,
            l,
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

    fn bits(p: &PairIsland) -> Vec<u64> {
        let mut out = vec![p.iterations, p.l.jn.to_bits(), p.l.jt.to_bits()];
        for n in [p.a, p.b] {
            out.extend([n.v[0], n.v[1], n.w, n.j_lin[0], n.j_lin[1], n.j_ang].map(f64::to_bits));
        }
        out
    }

    /// Every lane, on the scalar path and on AVX2 where the processor has it, ends with the
    /// bits and iteration count of its island solved alone, groups full or not.
    #[test]
    fn lanes_solve_each_island_as_alone() {
        let moment = Body {
            radius: 0.0165,
            offset: 0.0092,
        }
        .moment();
        let caps = Caps {
            lin: MAX_FORCE * 0.01,
            ang: MAX_TORQUE * 0.01,
            inv_m: 1.0 / MASS,
            moment,
            inv_i: 1.0 / moment,
        };
        let mut r = 0x2545_F491_4F6C_DD1D;
        let mut iterations_seen = [false; SOLVER_ITERATIONS as usize + 1];
        for group in 0..4000 {
            let count = 1 + group % LANES;
            let islands: Vec<PairIsland> = (0..count).map(|_| island(&mut r, caps)).collect();
            let mut lanes = PairLanes::default();
            for (l, p) in islands.iter().enumerate() {
                lanes.put(l, p);
            }
            lanes.clear_from(count);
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
            for (l, p) in islands.iter().enumerate() {
                let mut alone = *p;
                solve_alone(&mut alone, caps);
                iterations_seen[alone.iterations as usize] = true;
                assert_eq!(
                    bits(&scalar.take(l)),
                    bits(&alone),
                    "group {group} lane {l}"
                );
                #[cfg(target_arch = "x86_64")]
                if let Some(v) = &avx2 {
                    assert_eq!(
                        bits(&v.take(l)),
                        bits(&alone),
                        "AVX2 group {group} lane {l}"
                    );
                }
            }
        }
        // The inputs stop islands early and late, not all after the same iteration.
        assert!(iterations_seen[1..].iter().filter(|&&x| x).count() >= 5);
    }
}
