//! The IR channel: range, the ARGoS 1/(n+1) contention, CSMA collisions, drops.

use host_sim::channel::{Channel, ChannelModel, Contention};
use host_sim::grid::Grid;
use qs_core::RobotRng;

fn rngs(n: usize) -> Vec<RobotRng> {
    (0..n)
        .map(|i| RobotRng::seed_from_u64(100 + i as u64))
        .collect()
}

fn grid(x: &[f64], y: &[f64]) -> Grid {
    let mut g = Grid::new(1.0, 1.0, 0.1, x.len());
    g.rebuild(x, y);
    g
}

#[test]
fn range_is_ten_centimetres() {
    // Transmitter 0; receivers at 9.9 cm, 10.1 cm and 5 cm.
    let x = [0.5, 0.599, 0.5, 0.45];
    let y = [0.5, 0.5, 0.601, 0.5];
    let g = grid(&x, &y);
    let mut ch = Channel::new(
        ChannelModel {
            max_receptions_per_step: 0,
            ..ChannelModel::default()
        },
        4,
    );
    ch.step(&g, &x, &y, &[0], 0.1, &mut rngs(4));
    let mut got: Vec<(u32, u8)> = ch
        .deliveries
        .iter()
        .map(|d| (d.to, d.distance_mm))
        .collect();
    got.sort();
    assert_eq!(got, vec![(1, 99), (3, 50)]);
}

#[test]
fn argos_contention_succeeds_with_probability_one_over_n_plus_one() {
    for others in [1usize, 3, 6] {
        let n = others + 1;
        // A cluster: everyone within range of everyone.
        let x: Vec<f64> = (0..n).map(|i| 0.5 + 0.01 * i as f64).collect();
        let y = vec![0.5; n];
        let g = grid(&x, &y);
        let pending: Vec<u32> = (0..n as u32).collect();
        let mut ch = Channel::new(ChannelModel::default(), n);
        let mut r = rngs(n);
        let trials = 40_000;
        let mut wins = vec![0u32; n];
        for _ in 0..trials {
            ch.step(&g, &x, &y, &pending, 0.1, &mut r);
            for &s in &ch.sent {
                wins[s as usize] += 1;
            }
        }
        let p = 1.0 / n as f64;
        let sigma = (p * (1.0 - p) / trials as f64).sqrt();
        for (i, &w) in wins.iter().enumerate() {
            let f = w as f64 / trials as f64;
            assert!(
                (f - p).abs() < 5.0 * sigma,
                "n = {n}, robot {i}: {f} vs {p}"
            );
        }
    }
}

#[test]
fn a_lone_transmitter_always_succeeds_and_out_of_range_ones_do_not_contend() {
    let x = [0.2, 0.8];
    let y = [0.5, 0.5];
    let g = grid(&x, &y);
    let mut ch = Channel::new(ChannelModel::default(), 2);
    let mut r = rngs(2);
    for _ in 0..1000 {
        ch.step(&g, &x, &y, &[0, 1], 0.1, &mut r);
        assert_eq!(ch.sent, vec![0, 1]);
    }
}

#[test]
fn csma_hidden_terminals_collide_at_the_receiver() {
    // 0 and 2 cannot hear each other (16 cm); 1 sits between them. With a frame as long as the
    // step, both frames always overlap in time: 1 hears neither, 0 and 2 both go on the air.
    let x = [0.42, 0.50, 0.58];
    let y = [0.5; 3];
    let g = grid(&x, &y);
    let model = ChannelModel {
        contention: Contention::Csma { frame_s: 0.1 },
        ..ChannelModel::default()
    };
    let mut ch = Channel::new(model, 3);
    let mut r = rngs(3);
    for _ in 0..200 {
        ch.step(&g, &x, &y, &[0, 2], 0.1, &mut r);
        assert_eq!(ch.sent, vec![0, 2]);
        assert!(ch.deliveries.is_empty(), "{:?}", ch.deliveries);
    }
    // Alone, 0 reaches 1.
    ch.step(&g, &x, &y, &[0], 0.1, &mut r);
    assert_eq!(ch.deliveries.len(), 1);
    // Within range of each other, carrier sense keeps one of two off the air.
    let x = [0.45, 0.50];
    let y = [0.5; 2];
    let g = grid(&x, &y);
    let mut ch = Channel::new(model, 2);
    for _ in 0..200 {
        ch.step(&g, &x, &y, &[0, 1], 0.1, &mut r);
        assert_eq!(ch.sent.len(), 1);
    }
}

#[test]
fn csma_short_frames_rarely_collide() {
    // 4.4 ms frames at random instants of a 100 ms step: two in-range senders overlap with
    // probability 2 x 4.4 / 100 - (4.4 / 100)^2 ~ 8.6 %.
    let x = [0.45, 0.50];
    let y = [0.5; 2];
    let g = grid(&x, &y);
    let model = ChannelModel {
        contention: Contention::Csma { frame_s: 0.0044 },
        ..ChannelModel::default()
    };
    let mut ch = Channel::new(model, 2);
    let mut r = rngs(2);
    let trials = 20_000;
    let mut both = 0;
    for _ in 0..trials {
        ch.step(&g, &x, &y, &[0, 1], 0.1, &mut r);
        both += (ch.sent.len() == 2) as u32;
    }
    let busy = 1.0 - both as f64 / trials as f64;
    // Sensing when the other started less than a frame earlier: 4.4 / 100 * (2 - 0.044) / 2 ... ~ 8.6 %.
    assert!((busy - 0.086).abs() < 0.01, "busy fraction {busy}");
}

#[test]
fn drops_happen_at_the_given_rate() {
    let x = [0.5, 0.55];
    let y = [0.5; 2];
    let g = grid(&x, &y);
    let mut ch = Channel::new(
        ChannelModel {
            drop_probability: 0.25,
            ..ChannelModel::default()
        },
        2,
    );
    let mut r = rngs(2);
    let trials = 20_000;
    let mut got = 0;
    for _ in 0..trials {
        ch.step(&g, &x, &y, &[0], 0.1, &mut r);
        got += ch.deliveries.len();
    }
    let f = got as f64 / trials as f64;
    assert!((f - 0.75).abs() < 0.015, "{f}");
}

/// The authors' set-up: ARGoS hands a robot 4 messages a step, and the loop function's ARK
/// message, never cleared, always takes one: at most 3 robot frames per receiver per step.
#[test]
fn at_most_three_robot_frames_per_step_in_the_default_model() {
    let exp = host_sim::experiment::ExperimentFile::paper(&["hd25".into()])
        .unwrap()
        .resolve()
        .unwrap();
    assert_eq!(exp.channel.max_receptions_per_step, 3);
    // A receiver at the centre of a ring of 12 transmitters 9 cm out: they contend with their
    // ring neighbours only, so several succeed in most steps.
    let mut x = vec![0.5];
    let mut y = vec![0.5];
    for k in 0..12 {
        let a = k as f64 * std::f64::consts::TAU / 12.0;
        x.push(0.5 + 0.099 * a.cos());
        y.push(0.5 + 0.099 * a.sin());
    }
    let g = grid(&x, &y);
    let pending: Vec<u32> = (1..13).collect();
    let mut ch = Channel::new(exp.channel, 13);
    let mut r = rngs(13);
    let mut capped_steps = 0;
    for _ in 0..500 {
        ch.step(&g, &x, &y, &pending, 0.1, &mut r);
        let to_centre = ch.deliveries.iter().filter(|d| d.to == 0).count();
        assert!(to_centre <= 3, "{to_centre} frames in one step");
        let sent_in_range = ch.sent.len();
        if sent_in_range > 3 {
            assert_eq!(to_centre, 3);
            capped_steps += 1;
        }
    }
    assert!(
        capped_steps > 50,
        "the cap was reached in only {capped_steps} steps"
    );
}

/// Random clusters of robots in a 1 m arena, with a random half of them pending.
fn clustered_step(seed: u64, n: usize) -> (Vec<f64>, Vec<f64>, Vec<u32>) {
    let mut s = seed;
    let mut u = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let centres: Vec<(f64, f64)> = (0..8).map(|_| (u(), u())).collect();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for i in 0..n {
        let (cx, cy) = centres[i % centres.len()];
        x.push((cx + 0.15 * (u() - 0.5)).clamp(0.0, 1.0));
        y.push((cy + 0.15 * (u() - 0.5)).clamp(0.0, 1.0));
    }
    let pending = (0..n as u32).filter(|_| u() < 0.6).collect();
    (x, y, pending)
}

/// Within the grid's cell the ARGoS contention counts only the pending robots of the nearby
/// rows of cells and delivers to the 3 x 3 block; with 5 cm cells the same 10 cm range takes
/// the every-pair path. Both give the same transmitters (the same counts, so the same draws)
/// and the same receptions.
#[test]
fn argos_contention_through_the_grid_equals_every_pair() {
    let n = 120;
    let model = ChannelModel {
        max_receptions_per_step: 0,
        ..ChannelModel::default()
    };
    let mut through_grid = Channel::new(model, n);
    let mut every_pair = Channel::new(model, n);
    let (mut ra, mut rb) = (rngs(n), rngs(n));
    let mut sent_total = 0;
    for seed in 0..200 {
        let (x, y, pending) = clustered_step(seed, n);
        let mut coarse = Grid::new(1.0, 1.0, 0.1, n);
        coarse.rebuild(&x, &y);
        let mut fine = Grid::new(1.0, 1.0, 0.05, n);
        fine.rebuild(&x, &y);
        through_grid.step(&coarse, &x, &y, &pending, 0.1, &mut ra);
        every_pair.step(&fine, &x, &y, &pending, 0.1, &mut rb);
        assert_eq!(through_grid.sent, every_pair.sent, "seed {seed}");
        let key = |d: &host_sim::channel::Delivery| (d.from, d.to, d.distance_mm);
        let mut a: Vec<_> = through_grid.deliveries.iter().map(key).collect();
        let mut b: Vec<_> = every_pair.deliveries.iter().map(key).collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "seed {seed}");
        sent_total += through_grid.sent.len();
    }
    // Contention happened: far from every pending robot got through.
    assert!(
        sent_total > 0 && sent_total < 200 * n * 6 / 10 / 2,
        "{sent_total}"
    );
}

/// A range beyond the grid's cell reaches every robot within it, not only the 3 x 3 block.
#[test]
fn a_range_beyond_the_cell_reaches_far_robots() {
    let x = [0.2, 0.45, 0.7];
    let y = [0.5, 0.5, 0.5];
    let g = grid(&x, &y);
    let mut ch = Channel::new(
        ChannelModel {
            range: 0.3,
            max_receptions_per_step: 0,
            ..ChannelModel::default()
        },
        3,
    );
    ch.step(&g, &x, &y, &[0], 0.1, &mut rngs(3));
    let got: Vec<(u32, u8)> = ch
        .deliveries
        .iter()
        .map(|d| (d.to, d.distance_mm))
        .collect();
    assert_eq!(got, vec![(1, 250)]);
}
