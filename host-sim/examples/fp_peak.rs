//! This machine's best floating-point rates, for host-sim/README.md's speed floor: how fast
//! any implementation of the contact solver could at most go, given the operations the model
//! needs (`host-sim bench` prints those per robot-second).
//!
//! `cargo run --release -p host-sim --example fp_peak`
//!
//! Each kernel runs many independent chains, so it measures throughput, not latency, and the
//! compiler is free to pack the chains into vector registers. "baseline" is the build's own
//! target (x86-64: SSE2, two lanes); "avx512" is the same kernel compiled for AVX-512 (eight
//! lanes), when the CPU has it.

use std::hint::black_box;
use std::time::Instant;

/// Independent chains per kernel: enough to cover any unit's latency.
const CHAINS: usize = 64;
/// Passes over the chains per timed call.
const PASSES: usize = 200_000;

/// Two floating-point operations (a multiply and an add, never fused) per chain and pass.
#[inline(always)]
fn mul_add_kernel(a: &mut [f64; CHAINS], m: f64, c: f64) {
    for _ in 0..PASSES {
        for x in a.iter_mut() {
            *x = *x * m + c;
        }
    }
}

/// One square root and one division per chain and pass (the drive clamp's `cap / sqrt(l2)`).
#[inline(always)]
fn sqrt_div_kernel(a: &mut [f64; CHAINS], cap: f64) {
    for _ in 0..PASSES {
        for x in a.iter_mut() {
            *x = cap / x.sqrt();
        }
    }
}

fn mul_add_baseline(a: &mut [f64; CHAINS], m: f64, c: f64) {
    mul_add_kernel(a, m, c)
}

fn sqrt_div_baseline(a: &mut [f64; CHAINS], cap: f64) {
    sqrt_div_kernel(a, cap)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn mul_add_avx512(a: &mut [f64; CHAINS], m: f64, c: f64) {
    mul_add_kernel(a, m, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn sqrt_div_avx512(a: &mut [f64; CHAINS], cap: f64) {
    sqrt_div_kernel(a, cap)
}

/// Best of `tries` timings of `f`, in operations (or operation pairs) per nanosecond.
fn best_rate(ops_per_call: f64, tries: u32, mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..tries {
        let t = Instant::now();
        f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    ops_per_call / (best * 1e9)
}

fn main() {
    let calls = (CHAINS * PASSES) as f64;
    let mut a = [1.0f64; CHAINS];
    let (m, c) = (black_box(0.999_999), black_box(1e-6));
    let cap = black_box(1.0);
    println!("fp_peak: {CHAINS} independent chains x {PASSES} passes, best of 25");
    let flops = best_rate(2.0 * calls, 25, || {
        mul_add_baseline(black_box(&mut a), m, c)
    });
    let pairs = best_rate(calls, 25, || sqrt_div_baseline(black_box(&mut a), cap));
    println!("baseline: {flops:.2} multiplies or adds per ns, {pairs:.3} sqrt+div pairs per ns");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU reports AVX-512F, the only feature these functions are compiled for.
        let flops = best_rate(2.0 * calls, 25, || unsafe {
            mul_add_avx512(black_box(&mut a), m, c)
        });
        // SAFETY: as above.
        let pairs = best_rate(calls, 25, || unsafe {
            sqrt_div_avx512(black_box(&mut a), cap)
        });
        println!(
            "avx512:   {flops:.2} multiplies or adds per ns, {pairs:.3} sqrt+div pairs per ns"
        );
    }
    black_box(a);
}
