//! `libm::sincos` four headings at a time: the same operations as libm 0.2's scalar code
//! (fdlibm's `__sin`, `__cos` and the short argument reductions of `__rem_pio2`) in AVX2
//! lanes, so every result has libm's bits (a test checks millions of inputs, and every class
//! boundary, against `libm::sincos`).
//!
//! The lanes cover what the solver's sub-steps meet: |x| from 2^-27 sqrt 2 up to about 9 pi / 4,
//! where libm reduces by one to four quarter turns with its two-constant subtraction. The rest
//! (tiny, larger, and the few bit patterns libm sends to its medium reduction) goes to
//! `libm::sincos` itself, lane by lane.

/// libm's constants, by their bits (only the AVX2 lanes use them).
#[cfg(target_arch = "x86_64")]
mod fdlibm {
    /// pi / 2's leading 33 bits and the rest, as libm's `rem_pio2` splits it.
    pub(super) const PIO2_1: f64 = f64::from_bits(0x3ff9_21fb_5440_0000);
    pub(super) const PIO2_1T: f64 = f64::from_bits(0x3dd0_b461_1a62_6331);
    /// `k * PIO2_1` and `k * PIO2_1T` for the k quarter turns libm subtracts (rounded as libm's
    /// products are).
    pub(super) const TURNS: [(f64, f64); 5] = [
        (0.0, 0.0),
        (PIO2_1, PIO2_1T),
        (2.0 * PIO2_1, 2.0 * PIO2_1T),
        (3.0 * PIO2_1, 3.0 * PIO2_1T),
        (4.0 * PIO2_1, 4.0 * PIO2_1T),
    ];

    /// fdlibm's `__sin` and `__cos` polynomial coefficients.
    pub(super) const S1: f64 = f64::from_bits(0xbfc5_5555_5555_5549);
    pub(super) const S2: f64 = f64::from_bits(0x3f81_1111_1110_f8a6);
    pub(super) const S3: f64 = f64::from_bits(0xbf2a_01a0_19c1_61d5);
    pub(super) const S4: f64 = f64::from_bits(0x3ec7_1de3_57b1_fe7d);
    pub(super) const S5: f64 = f64::from_bits(0xbe5a_e5e6_8a2b_9ceb);
    pub(super) const S6: f64 = f64::from_bits(0x3de5_d93a_5acf_d57c);
    pub(super) const C1: f64 = f64::from_bits(0x3fa5_5555_5555_554c);
    pub(super) const C2: f64 = f64::from_bits(0xbf56_c16c_16c1_5177);
    pub(super) const C3: f64 = f64::from_bits(0x3efa_01a0_19cb_1590);
    pub(super) const C4: f64 = f64::from_bits(0xbe92_7e4f_809c_52ad);
    pub(super) const C5: f64 = f64::from_bits(0x3e21_ee9e_bdb4_b1c4);
    pub(super) const C6: f64 = f64::from_bits(0xbda8_fae9_be88_38d4);
}
#[cfg(target_arch = "x86_64")]
use fdlibm::*;

/// How libm's `sincos` treats `x`: `Some((k, quadrant))` when it subtracts k (0..=4) quarter
/// turns with the short reduction (k = 0: none) and the result's quadrant is `quadrant`; `None`
/// for every other path (tiny, large, non-finite, medium reduction). The scalar statement of
/// what [`sincos4`] decides in its lanes, which the tests hold it to.
#[cfg(test)]
fn short_path(x: f64) -> Option<(usize, u32)> {
    let ix = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
    // Below: libm returns (x, 1.0); above: libm reduces by five or more quarter turns.
    if !(0x3e46_a09e..=0x401c_463b).contains(&ix) {
        return None;
    }
    // The bit patterns near pi / 2, pi, 3 pi / 2 and 2 pi that libm sends to `medium`.
    if matches!(ix, 0x3ff9_21fb | 0x4009_21fb | 0x4012_d97c | 0x4019_21fb) {
        return None;
    }
    let k = usize::from(ix > 0x3fe9_21fb)
        + usize::from(ix > 0x4002_d97c)
        + usize::from(ix > 0x400f_6a7a)
        + usize::from(ix > 0x4015_fdbc);
    // libm's n is k for x > 0 and -k below; the quadrant is n & 3.
    let n = if x.is_sign_negative() {
        (k as u32).wrapping_neg()
    } else {
        k as u32
    };
    Some((k, n & 3))
}

/// `cs[i] = [cos, sin]` of `heading[i]` for every `i` in `robots`, with `libm::sincos`'s bits.
pub(super) fn cos_sin_of(robots: &[u32], heading: &[f64], cs: &mut [[f64; 2]]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, the only feature the function enables.
        unsafe { cos_sin_avx2(robots, heading, cs) };
        return;
    }
    for &i in robots {
        cs[i as usize] = libm_cos_sin(heading[i as usize]);
    }
}

#[inline]
fn libm_cos_sin(x: f64) -> [f64; 2] {
    let (sin, cos) = libm::sincos(x);
    [cos, sin]
}

/// [`cos_sin_of`] four robots to an AVX2 register, the rest one by one.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn cos_sin_avx2(robots: &[u32], heading: &[f64], cs: &mut [[f64; 2]]) {
    use core::arch::x86_64::*;
    let mut quads = robots.chunks_exact(4);
    for quad in &mut quads {
        let i = [quad[0], quad[1], quad[2], quad[3]].map(|i| i as usize);
        let x = _mm256_set_pd(heading[i[3]], heading[i[2]], heading[i[1]], heading[i[0]]);
        let (sin, cos, off) = sincos4(x);
        let (mut s, mut c) = ([0.0f64; 4], [0.0f64; 4]);
        // SAFETY: each store writes a local array of four f64 (32 bytes), unaligned stores
        // being allowed.
        unsafe {
            _mm256_storeu_pd(s.as_mut_ptr(), sin);
            _mm256_storeu_pd(c.as_mut_ptr(), cos);
        }
        for l in 0..4 {
            cs[i[l]] = [c[l], s[l]];
        }
        // Lanes off the short path (rare): libm itself.
        let mut off = off;
        while off != 0 {
            let l = off.trailing_zeros() as usize;
            off &= off - 1;
            cs[i[l]] = libm_cos_sin(heading[i[l]]);
        }
    }
    for &i in quads.remainder() {
        cs[i as usize] = libm_cos_sin(heading[i as usize]);
    }
}

/// `(sin, cos)` of four arguments with libm's bits, and a bit set for each lane off the
/// short path (whose results are to be ignored): everything in registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn sincos4(
    x: core::arch::x86_64::__m256d,
) -> (
    core::arch::x86_64::__m256d,
    core::arch::x86_64::__m256d,
    u32,
) {
    use core::arch::x86_64::*;
    let f = _mm256_set1_pd;
    let i = _mm256_set1_epi64x;
    let bits = _mm256_castpd_si256(x);
    // libm's ix: the high word without the sign, here one per 64-bit lane.
    let ix = _mm256_and_si256(_mm256_srli_epi64::<32>(bits), i(0x7fff_ffff));
    let above = |t: i64| _mm256_cmpgt_epi64(ix, i(t));
    let mut off = _mm256_or_si256(_mm256_cmpgt_epi64(i(0x3e46_a09e), ix), above(0x401c_463b));
    for special in [0x3ff9_21fb, 0x4009_21fb, 0x4012_d97c, 0x4019_21fb] {
        off = _mm256_or_si256(off, _mm256_cmpeq_epi64(ix, i(special)));
    }
    // k: how many of the reduction's thresholds ix is above (each mask is -1 where it is).
    let m = [
        above(0x3fe9_21fb),
        above(0x4002_d97c),
        above(0x400f_6a7a),
        above(0x4015_fdbc),
    ];
    let (mut kp, mut kpt) = (f(0.0), f(0.0));
    for (k, &mk) in m.iter().enumerate() {
        let (p, pt) = TURNS[k + 1];
        kp = _mm256_blendv_pd(kp, f(p), _mm256_castsi256_pd(mk));
        kpt = _mm256_blendv_pd(kpt, f(pt), _mm256_castsi256_pd(mk));
    }
    // Signed as x: x - (-c) is x + c exactly, libm's form for negative x.
    let sign = _mm256_and_pd(x, f(-0.0));
    let (kp, kpt) = (_mm256_xor_pd(kp, sign), _mm256_xor_pd(kpt, sign));
    let k = _mm256_sub_epi64(
        _mm256_setzero_si256(),
        _mm256_add_epi64(_mm256_add_epi64(m[0], m[1]), _mm256_add_epi64(m[2], m[3])),
    );
    // libm's n: k, or -k below zero; the quadrant is n & 3.
    let n = _mm256_castpd_si256(_mm256_blendv_pd(
        _mm256_castsi256_pd(k),
        _mm256_castsi256_pd(_mm256_sub_epi64(_mm256_setzero_si256(), k)),
        x,
    ));
    let q = _mm256_and_si256(n, i(3));
    let swap = _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(q, i(1)), i(1)));
    let neg_sin = _mm256_castsi256_pd(_mm256_slli_epi64::<62>(_mm256_and_si256(q, i(2))));
    let neg_cos = _mm256_castsi256_pd(_mm256_slli_epi64::<63>(_mm256_and_si256(
        _mm256_xor_si256(q, _mm256_srli_epi64::<1>(q)),
        i(1),
    )));

    // rem_pio2's short reduction: z = x - k p1; y0 = z - k p1t; y1 = (z - y0) - k p1t. With
    // k = 0 it gives y0 = x and y1 = +0.0, the arguments sincos passes unreduced.
    let z = _mm256_sub_pd(x, kp);
    let y0 = _mm256_sub_pd(z, kpt);
    let y1 = _mm256_sub_pd(_mm256_sub_pd(z, y0), kpt);
    // k_sin(y0, y1, iy) and k_cos(y0, y1), term by term in libm's order.
    let (add, sub, mul) = (_mm256_add_pd, _mm256_sub_pd, _mm256_mul_pd);
    let zz = mul(y0, y0);
    let ww = mul(zz, zz);
    let r = add(
        add(f(S2), mul(zz, add(f(S3), mul(zz, f(S4))))),
        mul(mul(zz, ww), add(f(S5), mul(zz, f(S6)))),
    );
    let v = mul(zz, y0);
    // iy = 0 (unreduced): x + v (S1 + z r); iy = 1: x - ((z (0.5 y - v r) - y) - v S1).
    let sin_plain = add(y0, mul(v, add(f(S1), mul(zz, r))));
    let sin_reduced = sub(
        y0,
        sub(
            sub(mul(zz, sub(mul(f(0.5), y1), mul(v, r))), y1),
            mul(v, f(S1)),
        ),
    );
    let s = _mm256_blendv_pd(sin_plain, sin_reduced, _mm256_castsi256_pd(m[0]));
    let rc = add(
        mul(zz, add(f(C1), mul(zz, add(f(C2), mul(zz, f(C3)))))),
        mul(mul(ww, ww), add(f(C4), mul(zz, add(f(C5), mul(zz, f(C6)))))),
    );
    let hz = mul(f(0.5), zz);
    let wc = sub(f(1.0), hz);
    let c = add(
        wc,
        add(sub(sub(f(1.0), wc), hz), sub(mul(zz, rc), mul(y0, y1))),
    );
    // The quadrant: (s, c), (c, -s), (-s, -c), (-c, s).
    let a = _mm256_blendv_pd(s, c, swap);
    let b = _mm256_blendv_pd(c, s, swap);
    (
        _mm256_xor_pd(a, neg_sin),
        _mm256_xor_pd(b, neg_cos),
        _mm256_movemask_pd(_mm256_castsi256_pd(off)) as u32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `count` xorshift draws u in [0, 1), each as `u * width - shift`.
    fn uniform(seed: u64, count: usize, width: f64, shift: f64) -> Vec<f64> {
        let mut r = seed;
        (0..count)
            .map(|_| {
                r ^= r << 13;
                r ^= r >> 7;
                r ^= r << 17;
                (r >> 11) as f64 / (1u64 << 53) as f64 * width - shift
            })
            .collect()
    }

    /// `libm::sincos` gives exactly `libm::sin` and `libm::cos`, which the model is defined by:
    /// on a sweep of headings, around every quadrant boundary, and through the tiny-angle
    /// ranges where the three functions take their shortcuts.
    #[test]
    fn sincos_is_sin_and_cos_bit_for_bit() {
        use core::f64::consts::PI;
        let mut xs = uniform(0x9E37_79B9_7F4A_7C15, 2_000_000, 8.0 * PI, 4.0 * PI);
        for k in -8..=8 {
            let b = k as f64 * core::f64::consts::FRAC_PI_4;
            let mut x = b;
            for _ in 0..200 {
                xs.push(x);
                x = f64::from_bits(x.to_bits() + 1);
            }
        }
        for e in -60..-20 {
            let x = 2f64.powi(e);
            for m in [1.0, 1.1, 1.3, 1.41, 1.5, 1.7, 1.9] {
                xs.push(x * m);
                xs.push(-x * m);
            }
        }
        xs.extend([0.0, -0.0]);
        for x in xs {
            let (s, c) = libm::sincos(x);
            assert_eq!(s.to_bits(), libm::sin(x).to_bits(), "sin {x:e}");
            assert_eq!(c.to_bits(), libm::cos(x).to_bits(), "cos {x:e}");
        }
    }

    /// Inputs around every class boundary of libm's `sincos` and `rem_pio2`, random ones over
    /// several turns, tiny ones and signed zeros.
    fn inputs() -> Vec<f64> {
        let mut xs = uniform(0x2545_F491_4F6C_DD1D, 3_000_000, 16.0, 8.0);
        let edges: [u32; 11] = [
            0x3e46_a09e,
            0x3fe9_21fb,
            0x3ff9_21fb,
            0x4002_d97c,
            0x4009_21fb,
            0x400f_6a7a,
            0x4012_d97c,
            0x4015_fdbc,
            0x4019_21fb,
            0x401c_463b,
            0x0010_0000,
        ];
        for hi in edges {
            for h in [hi - 1, hi, hi + 1] {
                for lo in [0u32, 1, 0x5444_2d18, 0x7fff_ffff, 0xffff_fffe, 0xffff_ffff] {
                    let bits = (u64::from(h) << 32) | u64::from(lo);
                    xs.push(f64::from_bits(bits));
                    xs.push(-f64::from_bits(bits));
                }
            }
        }
        for k in -9..=9 {
            let b = k as f64 * core::f64::consts::FRAC_PI_4;
            let mut x = b;
            for _ in 0..300 {
                xs.push(x);
                xs.push(-x);
                x = f64::from_bits(x.to_bits() + 1);
            }
        }
        xs.extend([0.0, -0.0, 1e-300, -1e-300, f64::NAN, f64::INFINITY, 1e10]);
        xs
    }

    #[test]
    fn four_at_a_time_is_libm_bit_for_bit() {
        let xs = inputs();
        let robots: Vec<u32> = (0..xs.len() as u32).collect();
        let mut cs = vec![[0.0; 2]; xs.len()];
        // Every offset, so each input passes through every lane and the scalar remainder.
        for skip in 0..4 {
            cos_sin_of(&robots[skip..], &xs, &mut cs);
            for &i in &robots[skip..] {
                let x = xs[i as usize];
                let (sin, cos) = libm::sincos(x);
                let [c, s] = cs[i as usize];
                assert_eq!(s.to_bits(), sin.to_bits(), "sin {x:e} ({:#x})", x.to_bits());
                assert_eq!(c.to_bits(), cos.to_bits(), "cos {x:e} ({:#x})", x.to_bits());
            }
        }
    }

    /// The lanes' own verdict, lane off the short path or not, is the scalar statement's, so
    /// the fallback is taken exactly where the lanes' formulas are not libm's.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn lanes_leave_the_short_path_where_libm_does() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        for q in inputs().chunks_exact(4) {
            // SAFETY: the processor has AVX2.
            let off = unsafe {
                let x = core::arch::x86_64::_mm256_set_pd(q[3], q[2], q[1], q[0]);
                sincos4(x).2
            };
            for (l, &x) in q.iter().enumerate() {
                assert_eq!(off >> l & 1 == 1, short_path(x).is_none(), "{x:e}");
            }
        }
    }

    #[test]
    fn the_short_path_is_where_libm_takes_it() {
        // Quarter turns k subtracted, and the quadrant, at a few known points.
        assert_eq!(short_path(0.5), Some((0, 0)));
        assert_eq!(short_path(1.0), Some((1, 1)));
        assert_eq!(short_path(-1.0), Some((1, 3)));
        assert_eq!(short_path(3.0), Some((2, 2)));
        assert_eq!(short_path(-3.0), Some((2, 2)));
        assert_eq!(short_path(5.0), Some((3, 3)));
        assert_eq!(short_path(6.0), Some((4, 0)));
        assert_eq!(short_path(core::f64::consts::PI), None);
        assert_eq!(short_path(1e-9), None);
        assert_eq!(short_path(8.0), None);
    }
}
