//! The world side's hot parts in an HD100-like crowd (100 robots, 1.1 m walls, the authors'
//! motion model with dynamics2d contacts, 10 cm range): one 0.1 s physics step (drives and the
//! contact solver), the neighbour-grid rebuild, and one step of the IR channel's ARGoS
//! contention with every robot pending. The robots first walk for 300 simulated seconds, so
//! the step is timed where the solver's islands have formed (along the walls), not in the
//! free first seconds.
//! `cargo bench -p host-sim --bench world -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion};
use host_sim::channel::{Channel, ChannelModel};
use host_sim::seeds::unit_f64;
use host_sim::world::{Drive, MotionModel, World};
use qs_core::RobotRng;

const ROBOTS: usize = 100;
const SIDE_M: f64 = 1.1;
const DT_S: f64 = 0.1;

/// A walk the robots could take without a controller: mostly straight, now and then a turn of
/// a few steps, each robot on its own phase, so crowds form and break up as in a run.
fn drives(step: u32) -> Vec<Drive> {
    (0..ROBOTS as u32)
        .map(|i| match (step + 13 * i) % 60 {
            0..=44 => Drive::Straight,
            45..=52 if i % 2 == 0 => Drive::TurnLeft,
            45..=52 => Drive::TurnRight,
            _ => Drive::Stop,
        })
        .collect()
}

/// The crowd after `seconds` of that walk, with its step counter.
fn crowd(seconds: u32) -> (World, u32) {
    let mut rng = RobotRng::seed_from_u64(0x5eed_0100);
    let mut world = World::place(
        ROBOTS,
        SIDE_M,
        SIDE_M,
        0.0335,
        MotionModel::authors(),
        &mut rng,
    )
    .expect("100 robots fit in 1.1 m");
    let mut actuators: Vec<RobotRng> = (0..ROBOTS as u64).map(RobotRng::seed_from_u64).collect();
    let steps = seconds * 10;
    for s in 0..steps {
        world.step(&drives(s), DT_S, &mut actuators);
    }
    (world, steps)
}

fn world_step(c: &mut Criterion) {
    let (start, first) = crowd(300);
    let walk: Vec<Vec<Drive>> = (0..600).map(|k| drives(first + k)).collect();
    let mut actuators: Vec<RobotRng> = (0..ROBOTS as u64).map(RobotRng::seed_from_u64).collect();
    let mut world = start.clone();
    let mut k = 0usize;
    c.bench_function("world step 0.1 s, 100 robots in 1.1 m", |b| {
        b.iter(|| {
            // Back to the crowd every minute, so the timed steps stay crowded alike.
            if k == walk.len() {
                world = start.clone();
                k = 0;
            }
            world.step(&walk[k], DT_S, &mut actuators);
            k += 1;
        })
    });
}

fn grid_rebuild(c: &mut Criterion) {
    let (mut world, _) = crowd(300);
    c.bench_function("grid rebuild, 100 robots", |b| {
        b.iter(|| world.rebuild_grid())
    });
}

fn channel_step(c: &mut Criterion) {
    let (mut world, _) = crowd(300);
    world.rebuild_grid();
    let pending: Vec<u32> = (0..ROBOTS as u32).collect();
    let mut rngs: Vec<RobotRng> = (0..ROBOTS as u64)
        .map(|i| RobotRng::seed_from_u64(0xc4a2 + i))
        .collect();
    let mut channel = Channel::new(ChannelModel::default(), ROBOTS);
    // One robot in four a little off its place each step (as after a step of walking), so
    // that the step is not the same pairs, bit for bit, every time.
    let mut jitter = RobotRng::seed_from_u64(7);
    let (x0, y0) = (world.x.clone(), world.y.clone());
    c.bench_function(
        "channel step and its grid rebuild, 100 robots all pending",
        |b| {
            b.iter(|| {
                for i in (0..ROBOTS).step_by(4) {
                    world.x[i] = x0[i] + 0.002 * (unit_f64(&mut jitter) - 0.5);
                    world.y[i] = y0[i] + 0.002 * (unit_f64(&mut jitter) - 0.5);
                }
                world.rebuild_grid();
                channel.step(world.grid(), &world.x, &world.y, &pending, DT_S, &mut rngs);
                channel.deliveries.len()
            })
        },
    );
}

criterion_group!(benches, world_step, grid_rebuild, channel_step);
criterion_main!(benches);
