//! ns per reception and per quorum evaluation, for each protocol, B_M = 24 and 99.
//!
//! `cargo bench -p qs-core --bench protocols`

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use qs_core::protocol::{Protocol, ProtocolConfig, QuorumSensor};
use qs_core::timeout::{TimeBase, TimeoutMean};
use qs_core::{QuorumRule, RobotRng, Threshold};
use rand_core::Rng;

fn configs(n: u8) -> [(&'static str, ProtocolConfig); 3] {
    let base = TimeBase { bits: 15, shift: 0 };
    let mean = TimeoutMean::from_seconds(300, base).unwrap();
    [
        (
            "an",
            ProtocolConfig {
                protocol: Protocol::An,
                time_base: base,
            },
        ),
        (
            "an-t",
            ProtocolConfig {
                protocol: Protocol::AnT { mean },
                time_base: base,
            },
        ),
        (
            "an-tk",
            ProtocolConfig {
                protocol: Protocol::AnTk {
                    mean,
                    k: n / 5,
                    mask_when_above_k: false,
                },
                time_base: base,
            },
        ),
    ]
}

fn bench_cap<const CAP: usize>(c: &mut Criterion) {
    let mut group = c.benchmark_group(format!("B_M={CAP}"));
    for (name, cfg) in configs(CAP as u8 + 1) {
        let mut sensor: QuorumSensor<u16, (), CAP> = QuorumSensor::new(cfg, 0).unwrap();
        let mut rng = RobotRng::seed_from_u64(1);
        let mut bits = RobotRng::seed_from_u64(2);
        let mut now = 0u32;
        // Fill first: the steady state is a full buffer.
        for _ in 0..4 * CAP {
            now += 8;
            sensor.receive(bits.next_u32() & 1 == 1, (), now, &mut rng, &mut ());
        }
        group.bench_function(BenchmarkId::new("reception", name), |b| {
            b.iter(|| {
                now = now.wrapping_add(8);
                sensor.receive(
                    bits.next_u32() & 1 == 1,
                    (),
                    black_box(now),
                    &mut rng,
                    &mut (),
                );
            })
        });
        let tau = Threshold::from_percent(73).unwrap();
        group.bench_function(BenchmarkId::new("quorum", name), |b| {
            b.iter(|| {
                black_box(&sensor)
                    .estimate()
                    .quorum(QuorumRule::PAPER, black_box(tau), false)
            })
        });
    }
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_cap::<24>(c);
    bench_cap::<99>(c);
}

criterion_group!(protocol_benches, benches);
criterion_main!(protocol_benches);
