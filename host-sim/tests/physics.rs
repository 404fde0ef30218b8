//! Bodies: collisions push, walls hold, bodies never stay overlapped.

use host_sim::world::{Drive, MotionModel, World, ROBOT_DIAMETER};
use qs_core::RobotRng;

fn rngs(n: usize) -> Vec<RobotRng> {
    (0..n).map(|i| RobotRng::seed_from_u64(i as u64 + 1)).collect()
}

#[test]
fn a_driving_robot_pushes_a_stopped_one() {
    let mut w = World::from_poses(1.0, 1.0, &[(0.30, 0.5, 0.0), (0.34, 0.5, 1.0)], MotionModel::default());
    let mut r = rngs(2);
    for _ in 0..200 {
        w.step(&[Drive::Straight, Drive::Stop], 0.1, &mut r);
        let d = ((w.x[0] - w.x[1]).powi(2) + (w.y[0] - w.y[1]).powi(2)).sqrt();
        assert!(d >= ROBOT_DIAMETER - 1e-3, "bodies overlap by {} mm", (ROBOT_DIAMETER - d) * 1000.0);
    }
    // 20 s at ~1 cm/s, the overlap shared equally: both advance ~0.5 cm/s (~10 cm), the
    // pushed robot ahead of the driver.
    assert!(w.x[0] > 0.38, "driver at {}", w.x[0]);
    assert!(w.x[1] > 0.40 && w.x[1] > w.x[0] + 0.03, "pushed robot at {} (driver {})", w.x[1], w.x[0]);
    assert!(w.pushes > 0);
}

#[test]
fn head_on_robots_stop_each_other() {
    let mut w = World::from_poses(1.0, 1.0, &[(0.40, 0.5, 0.0), (0.60, 0.5, std::f64::consts::PI)], MotionModel { drift: 0.0, ..MotionModel::default() });
    let mut r = rngs(2);
    for _ in 0..300 {
        w.step(&[Drive::Straight, Drive::Straight], 0.1, &mut r);
    }
    // They met near the middle and neither passed through the other.
    assert!(w.x[0] < w.x[1], "passed through: {} {}", w.x[0], w.x[1]);
    let d = ((w.x[0] - w.x[1]).powi(2) + (w.y[0] - w.y[1]).powi(2)).sqrt();
    assert!((ROBOT_DIAMETER - 1e-3..ROBOT_DIAMETER + 0.01).contains(&d), "gap {d}");
    assert!((w.x[0] + w.x[1]) / 2.0 - 0.5 < 0.03);
    assert!(w.pushes > 0);
}

#[test]
fn a_crowd_stays_inside_and_apart() {
    let mut seed = RobotRng::seed_from_u64(9);
    let mut w = World::place(100, 0.5, 0.5, 0.0, MotionModel::default(), &mut seed).unwrap();
    let mut r = rngs(100);
    let drives: Vec<Drive> = (0..100).map(|i| [Drive::Straight, Drive::TurnLeft, Drive::Straight, Drive::TurnRight][i % 4]).collect();
    for _ in 0..600 {
        w.step(&drives, 0.1, &mut r);
    }
    for i in 0..100 {
        assert!(w.x[i] >= ROBOT_DIAMETER / 2.0 - 1e-12 && w.x[i] <= 0.5 - ROBOT_DIAMETER / 2.0 + 1e-12);
        assert!(w.y[i] >= ROBOT_DIAMETER / 2.0 - 1e-12 && w.y[i] <= 0.5 - ROBOT_DIAMETER / 2.0 + 1e-12);
    }
    let mut worst: f64 = 0.0;
    for i in 0..100 {
        for j in i + 1..100 {
            let d = ((w.x[i] - w.x[j]).powi(2) + (w.y[i] - w.y[j]).powi(2)).sqrt();
            worst = worst.max(ROBOT_DIAMETER - d);
        }
    }
    // Residual overlap after 3 passes in a dense crowd stays small.
    assert!(worst < 0.005, "worst overlap {} mm", worst * 1000.0);
}

#[test]
fn placement_refuses_an_impossible_crowd() {
    let mut seed = RobotRng::seed_from_u64(1);
    assert!(World::place(500, 0.3, 0.3, 0.0, MotionModel::default(), &mut seed).is_err());
}
