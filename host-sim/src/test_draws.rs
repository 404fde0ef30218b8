//! Reproducible pseudo-random draws for the unit tests (xorshift64, Marsaglia's 13/7/17), one
//! generator for the tests that compare a fast path with the plain one over random inputs.

/// The xorshift64 stream from `seed` (not 0).
pub(crate) fn xorshift64(seed: u64) -> impl FnMut() -> u64 {
    let mut s = seed;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    }
}

/// [`xorshift64`]'s draws as uniform f64 in [0, 1) (the top 53 bits).
pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut next = xorshift64(seed);
    move || (next() >> 11) as f64 / (1u64 << 53) as f64
}
