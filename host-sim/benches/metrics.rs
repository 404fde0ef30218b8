//! The metrics side's hot parts at the paper's grid (21 configurations x 13 G x 51 tau): one
//! simulated second of observations (`observe_second` for every robot, configuration and G,
//! then the flush the next second triggers) at N = 25 and 100, and a run's `finish`.
//! `cargo bench -p host-sim --bench metrics -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use host_sim::metrics::{RunAccumulator, ScenarioShape};

/// Inputs that drift as buffers do: each (robot, config, G) moves a few percent now and then.
fn inputs(n: usize, cells: usize, seconds: usize) -> Vec<Option<u8>> {
    let mut x: u32 = 0x2545_f491;
    let mut v = vec![Some(60u8); n * cells];
    let mut out = Vec::with_capacity(v.len() * seconds);
    for _ in 0..seconds {
        for m in v.iter_mut() {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            if x.is_multiple_of(3) {
                let p = m.unwrap_or(60) as i32 + (x >> 8) as i32 % 7 - 3;
                *m = (!x.is_multiple_of(50)).then_some(p.clamp(0, 100) as u8);
            }
        }
        out.extend_from_slice(&v);
    }
    out
}

fn observe_second(c: &mut Criterion) {
    let mut group = c.benchmark_group("observe one second");
    for n in [25u16, 100] {
        let shape = ScenarioShape::paper("bench", n, 900);
        let (n_cfg, n_g) = (shape.configs.len(), shape.g_percents.len());
        let seconds = 64;
        let data = inputs(usize::from(n), n_cfg * n_g, seconds);
        let mut acc = RunAccumulator::new(&shape, 0);
        let mut t = 0u32;
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| {
                t = t % 900 + 1;
                if t == 1 {
                    acc = RunAccumulator::new(&shape, 0);
                }
                let second = &data[(t as usize % seconds) * usize::from(n) * n_cfg * n_g..];
                for c in 0..n_cfg {
                    for g in 0..n_g {
                        let row = &second[(c * n_g + g) * usize::from(n)..][..usize::from(n)];
                        for (i, &mp) in row.iter().enumerate() {
                            acc.observe_second(t, i as u16, c, g, mp, mp.is_some());
                        }
                    }
                }
            })
        });
    }
    group.finish();
}

fn finish(c: &mut Criterion) {
    let shape = ScenarioShape::paper("bench", 100, 900);
    c.bench_function("finish a 900 s run, N = 100", |b| {
        b.iter_batched(
            || {
                let mut acc = RunAccumulator::new(&shape, 0);
                acc.observe_second(900, 0, 0, 0, Some(70), true);
                acc
            },
            |acc| acc.finish(),
            criterion::BatchSize::LargeInput,
        )
    });
}

criterion_group!(benches, observe_second, finish);
criterion_main!(benches);
