//! `libm::exp` of many products `rho * l` at once, four to an AVX2 register where the processor
//! has it: the same operations as libm 0.2's scalar code (FreeBSD's `e_exp.c`: the reduction by
//! k ln 2 in two parts, the degree-5 rational approximation, and the final scaling by 2^k), so
//! every result has libm's bits. The Weibull fits evaluate their score about 60 times per fit,
//! each time over every distinct episode length, and those exponentials were most of the
//! merge's arithmetic.
//!
//! The lanes cover 2^-28 < |x| < 708.39..., where libm reduces and scales by a single multiply
//! by 2^k (k from -1022 to 1022). The rest (tiny, huge, the underflow to subnormals and zero,
//! non-finite) goes to `libm::exp` itself, lane by lane.

/// `out[i] = libm::exp(rho * ls[i])` for every `i`; `out` takes `ls`'s length, whatever it held.
pub(crate) fn exp_of_products(rho: f64, ls: &[f64], out: &mut Vec<f64>) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // Every element is written below: a buffer of the right length (the fits' bisection
        // calls this ~60 times on the same `ls`) is not cleared and zeroed again first.
        out.resize(ls.len(), 0.0);
        // SAFETY: the processor has AVX2, the only feature the function enables.
        unsafe { exp_of_products_avx2(rho, ls, out) };
        return;
    }
    out.clear();
    out.extend(ls.iter().map(|&l| libm::exp(rho * l)));
}

/// libm's constants (FreeBSD's `e_exp.c`), by their bits.
#[cfg(target_arch = "x86_64")]
mod fdlibm {
    pub(super) const LN2HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    pub(super) const LN2LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    pub(super) const INVLN2: f64 = f64::from_bits(0x3ff7_1547_652b_82fe);
    pub(super) const P1: f64 = f64::from_bits(0x3fc5_5555_5555_553e);
    pub(super) const P2: f64 = f64::from_bits(0xbf66_c16c_16be_bd93);
    pub(super) const P3: f64 = f64::from_bits(0x3f11_566a_af25_de2c);
    pub(super) const P4: f64 = f64::from_bits(0xbebb_bd41_c5d2_6bf1);
    pub(super) const P5: f64 = f64::from_bits(0x3e66_3769_72be_a4d0);
    /// High words of |x| where libm's paths change: above `TINY` it reduces, above `HALF_LN2`
    /// k is +-1, from `THREE_HALVES_LN2` on k is rounded from x / ln 2, and from `HUGE` on
    /// (|x| >= 708.39...) it overflows, underflows or may scale into the subnormals.
    pub(super) const TINY: i64 = 0x3e30_0000;
    pub(super) const HALF_LN2: i64 = 0x3fd6_2e42;
    pub(super) const THREE_HALVES_LN2: i64 = 0x3ff0_a2b2;
    pub(super) const HUGE: i64 = 0x4086_232b;
}

/// [`exp_of_products`] four at a time; `out` has `ls.len()` elements.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn exp_of_products_avx2(rho: f64, ls: &[f64], out: &mut [f64]) {
    use core::arch::x86_64::*;
    let mut quads = ls.chunks_exact(4);
    let mut outs = out.chunks_exact_mut(4);
    let rho4 = _mm256_set1_pd(rho);
    for (l, o) in (&mut quads).zip(&mut outs) {
        // SAFETY: `l` holds the four f64 (32 bytes) loaded, unaligned loads being allowed.
        let x = _mm256_mul_pd(rho4, unsafe { _mm256_loadu_pd(l.as_ptr()) });
        let (y, off) = exp4(x);
        // SAFETY: `o` holds the four f64 stored.
        unsafe { _mm256_storeu_pd(o.as_mut_ptr(), y) };
        // Lanes off the vector's range (rare but for the fits' long tails): libm itself.
        let mut off = off;
        while off != 0 {
            let k = off.trailing_zeros() as usize;
            off &= off - 1;
            o[k] = libm::exp(rho * l[k]);
        }
    }
    for (o, &l) in outs.into_remainder().iter_mut().zip(quads.remainder()) {
        *o = libm::exp(rho * l);
    }
}

/// libm's `exp` of each lane, and the mask of the lanes it does not cover (their results are
/// to be replaced).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn exp4(x: core::arch::x86_64::__m256d) -> (core::arch::x86_64::__m256d, u32) {
    use core::arch::x86_64::*;
    use fdlibm::*;
    let c = |v: f64| _mm256_set1_pd(v);
    // libm's `hx`: the high word of |x|, and the sign.
    let bits = _mm256_castpd_si256(x);
    let hx = _mm256_and_si256(
        _mm256_srli_epi64::<32>(bits),
        _mm256_set1_epi64x(0x7fff_ffff),
    );
    let above = |w: i64| _mm256_castsi256_pd(_mm256_cmpgt_epi64(hx, _mm256_set1_epi64x(w)));
    let negative = _mm256_cmp_pd::<_CMP_LT_OQ>(x, c(0.0));
    let off = above(HUGE - 1);
    // k: rounded from x / ln 2 (libm adds +-0.5 by the sign and truncates), or +-1, or 0.
    let half = _mm256_blendv_pd(c(0.5), c(-0.5), negative);
    let rounded = _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(_mm256_add_pd(
        _mm256_mul_pd(c(INVLN2), x),
        half,
    ));
    let one = _mm256_blendv_pd(c(1.0), c(-1.0), negative);
    let k = _mm256_blendv_pd(
        _mm256_and_pd(one, above(HALF_LN2)),
        rounded,
        above(THREE_HALVES_LN2 - 1),
    );
    // Below libm's k = 0 threshold the reduction subtracts k ln 2 = 0: hi = x, lo = 0, r = x.
    let hi = _mm256_sub_pd(x, _mm256_mul_pd(k, c(LN2HI)));
    let lo = _mm256_mul_pd(k, c(LN2LO));
    let r = _mm256_sub_pd(hi, lo);
    let xx = _mm256_mul_pd(r, r);
    let poly = _mm256_add_pd(
        c(P1),
        _mm256_mul_pd(
            xx,
            _mm256_add_pd(
                c(P2),
                _mm256_mul_pd(
                    xx,
                    _mm256_add_pd(
                        c(P3),
                        _mm256_mul_pd(xx, _mm256_add_pd(c(P4), _mm256_mul_pd(xx, c(P5)))),
                    ),
                ),
            ),
        ),
    );
    let cc = _mm256_sub_pd(r, _mm256_mul_pd(xx, poly));
    let y = _mm256_add_pd(
        c(1.0),
        _mm256_add_pd(
            _mm256_sub_pd(
                _mm256_div_pd(_mm256_mul_pd(r, cc), _mm256_sub_pd(c(2.0), cc)),
                lo,
            ),
            hi,
        ),
    );
    // 2^k by its bits (k is -1022..=1022 in range, and a garbage value only where `off`), and
    // libm's `scalbn(y, k)` for such k is the one multiply (k = 0: y * 1.0 = y).
    let k32 = _mm256_cvtpd_epi32(k);
    let exponent = _mm256_slli_epi64::<52>(_mm256_add_epi64(
        _mm256_cvtepi32_epi64(k32),
        _mm256_set1_epi64x(1023),
    ));
    let scaled = _mm256_mul_pd(y, _mm256_castsi256_pd(exponent));
    // Tiny |x|: libm returns 1 + x.
    let y = _mm256_blendv_pd(_mm256_add_pd(c(1.0), x), scaled, above(TINY));
    (y, _mm256_movemask_pd(off) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_draws::xorshift64;

    /// Every path's boundary, both signs, and a step of a few ulps either side.
    fn boundaries() -> Vec<f64> {
        let mut xs = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            709.782_712_893_384,
            -708.396_418_532_264_1,
            -745.133_219_101_941_1,
            0.5 * core::f64::consts::LN_2,
            1.5 * core::f64::consts::LN_2,
        ];
        for hw in [0x3e30_0000u64, 0x3fd6_2e42, 0x3ff0_a2b2, 0x4086_232b] {
            for low in [0u64, 1, 0xffff_ffff] {
                let b = (hw << 32) | low;
                for d in -3i64..=3 {
                    let m = f64::from_bits(b.wrapping_add(d as u64));
                    xs.extend([m, -m]);
                }
            }
        }
        // Where k = +-1022 meets the scaling into the subnormals.
        for x in [-708.0, -707.5, -707.0, 707.0, 708.0] {
            xs.extend([x, f64::from_bits(f64::to_bits(x) + 1)]);
        }
        xs
    }

    fn check(rho: f64, ls: &[f64]) {
        // A reused buffer, longer or shorter than `ls`, full of a value no lane gives.
        let mut got = vec![-12_345.678; 9];
        exp_of_products(rho, ls, &mut got);
        assert_eq!(got.len(), ls.len());
        for (i, (&l, &g)) in ls.iter().zip(&got).enumerate() {
            let want = libm::exp(rho * l);
            assert!(
                g.to_bits() == want.to_bits() || (g.is_nan() && want.is_nan()),
                "exp({rho} * {l}) = {g:e} (lane {i}), libm {want:e}"
            );
        }
    }

    /// Every lane and the remainder give libm's bits: uniform over the exponents (every path,
    /// both signs), the fits' own arguments (rho from 1e-4 to 1e4 times logs of a time ratio),
    /// and the paths' boundaries in every lane.
    #[test]
    fn four_at_a_time_is_libm_bit_for_bit() {
        let mut next = xorshift64(0x2545_f491_4f6c_dd1d);
        for _ in 0..20_000 {
            // Random bit patterns with exponents from 2^-40 to 2^11 (and some beyond).
            let ls: Vec<f64> = (0..(next() % 13) as usize)
                .map(|_| {
                    let e = 983 + next() % 60;
                    f64::from_bits((next() & 0x800f_ffff_ffff_ffff) | (e << 52))
                })
                .collect();
            check(1.0, &ls);
        }
        for _ in 0..20_000 {
            let rho = libm::exp(-9.2 + 18.4 * (next() >> 11) as f64 / (1u64 << 53) as f64);
            let t_max = 1 + next() % 900;
            let ls: Vec<f64> = (0..(next() % 11) as usize)
                .map(|_| libm::log((1 + next() % t_max) as f64 / t_max as f64))
                .collect();
            check(rho, &ls);
        }
        let xs = boundaries();
        for shift in 0..4 {
            let mut ls = vec![0.25; shift];
            ls.extend(&xs);
            check(1.0, &ls);
        }
    }
}
