//! Bodies. The authors' rigid contacts: a driver cannot push, bodies never stay overlapped,
//! walls hold, turns pivot about a leg. The earlier pushing model: collisions push.

use host_sim::world::{
    Drive, MotionModel, World, ARGOS_BODY_OFFSET, ARGOS_HALF_AXLE, ROBOT_DIAMETER,
};
use qs_core::RobotRng;

fn rngs(n: usize) -> Vec<RobotRng> {
    (0..n)
        .map(|i| RobotRng::seed_from_u64(i as u64 + 1))
        .collect()
}

fn body_gap(w: &World, i: usize, j: usize) -> f64 {
    let (a, b) = (w.body(i), w.body(j));
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

#[test]
fn a_driving_robot_does_not_push_a_stationary_one() {
    // Body centres 40 mm apart on a line, the driver behind, heading straight at the other.
    let poses = [
        (0.30 - ARGOS_BODY_OFFSET, 0.5, 0.0),
        (0.34 - ARGOS_BODY_OFFSET, 0.5, 0.0),
    ];
    let mut w = World::from_poses(1.0, 1.0, &poses, MotionModel::authors());
    let (x1, y1) = (w.x[1], w.y[1]);
    let mut r = rngs(2);
    for _ in 0..200 {
        w.step(&[Drive::Straight, Drive::Stop], 0.1, &mut r);
        assert!(
            body_gap(&w, 0, 1) >= ROBOT_DIAMETER - 1e-9,
            "bodies overlap"
        );
    }
    assert_eq!((w.x[1], w.y[1]), (x1, y1), "the stationary robot moved");
    // The driver closed the 7 mm gap and stopped against it: jammed, not through.
    assert!(
        (body_gap(&w, 0, 1) - ROBOT_DIAMETER).abs() < 1e-9,
        "not in contact"
    );
    assert!(
        (w.y[0] - 0.5).abs() < 1e-12,
        "a head-on driver does not slide"
    );
    assert!(w.pushes > 0);
}

#[test]
fn an_oblique_driver_slides_along() {
    // Hitting the other body off-centre: the driver slides round it, the other stays put.
    let poses = [(0.30, 0.5 - 0.02, 0.0), (0.36, 0.5, 0.0)];
    let mut w = World::from_poses(1.0, 1.0, &poses, MotionModel::authors());
    let mut r = rngs(2);
    for _ in 0..200 {
        w.step(&[Drive::Straight, Drive::Stop], 0.1, &mut r);
    }
    assert!(w.x[0] > 0.40, "the driver got past: {}", w.x[0]);
    assert_eq!((w.x[1], w.y[1]), (0.36, 0.5));
}

#[test]
fn a_one_motor_turn_pivots_about_a_leg() {
    let mut w = World::from_poses(1.0, 1.0, &[(0.5, 0.5, 0.0)], MotionModel::authors());
    let mut r = rngs(1);
    // 8 s at 45 deg/s: a full turn about the left leg, back to the start.
    for s in 0..80 {
        w.step(&[Drive::TurnLeft], 0.1, &mut r);
        if s == 39 {
            // Half a turn: the reference point is mirrored through the leg at (0.5, 0.5125).
            assert!(
                (w.x[0] - 0.5).abs() < 1e-9
                    && (w.y[0] - (0.5 + 2.0 * ARGOS_HALF_AXLE)).abs() < 1e-9,
                "({}, {})",
                w.x[0],
                w.y[0]
            );
        }
    }
    assert!((w.x[0] - 0.5).abs() < 1e-9 && (w.y[0] - 0.5).abs() < 1e-9);
    // A right turn pivots about the right leg, below.
    for _ in 0..40 {
        w.step(&[Drive::TurnRight], 0.1, &mut r);
    }
    assert!((w.y[0] - (0.5 - 2.0 * ARGOS_HALF_AXLE)).abs() < 1e-9);
}

#[test]
fn a_rigid_crowd_stays_inside_and_apart() {
    let mut seed = RobotRng::seed_from_u64(9);
    let m = MotionModel::authors();
    let mut w = World::place(100, 0.6, 0.6, 0.0, m, &mut seed).unwrap();
    let mut r = rngs(100);
    let drives: Vec<Drive> = (0..100)
        .map(|i| {
            [
                Drive::Straight,
                Drive::TurnLeft,
                Drive::Straight,
                Drive::TurnRight,
            ][i % 4]
        })
        .collect();
    for _ in 0..600 {
        w.step(&drives, 0.1, &mut r);
    }
    let lo = m.wall_inset + ROBOT_DIAMETER / 2.0 - 1e-9;
    for i in 0..100 {
        let (bx, by) = w.body(i);
        assert!(
            bx >= lo && bx <= 0.6 - lo && by >= lo && by <= 0.6 - lo,
            "robot {i} in the wall"
        );
    }
    let mut worst: f64 = 0.0;
    for i in 0..100 {
        for j in i + 1..100 {
            worst = worst.max(ROBOT_DIAMETER - body_gap(&w, i, j));
        }
    }
    assert!(worst < 0.002, "worst overlap {} mm", worst * 1000.0);
}

#[test]
fn pushing_model_a_driving_robot_pushes_a_stopped_one() {
    let mut w = World::from_poses(
        1.0,
        1.0,
        &[(0.30, 0.5, 0.0), (0.34, 0.5, 1.0)],
        MotionModel::pushing(),
    );
    let mut r = rngs(2);
    for _ in 0..200 {
        w.step(&[Drive::Straight, Drive::Stop], 0.1, &mut r);
        let d = ((w.x[0] - w.x[1]).powi(2) + (w.y[0] - w.y[1]).powi(2)).sqrt();
        assert!(
            d >= ROBOT_DIAMETER - 1e-3,
            "bodies overlap by {} mm",
            (ROBOT_DIAMETER - d) * 1000.0
        );
    }
    // 20 s at ~1 cm/s, the overlap shared equally: both advance ~0.5 cm/s (~10 cm), the
    // pushed robot ahead of the driver.
    assert!(w.x[0] > 0.38, "driver at {}", w.x[0]);
    assert!(
        w.x[1] > 0.40 && w.x[1] > w.x[0] + 0.03,
        "pushed robot at {} (driver {})",
        w.x[1],
        w.x[0]
    );
    assert!(w.pushes > 0);
}

#[test]
fn pushing_model_head_on_robots_stop_each_other() {
    let mut w = World::from_poses(
        1.0,
        1.0,
        &[(0.40, 0.5, 0.0), (0.60, 0.5, std::f64::consts::PI)],
        MotionModel {
            drift: 0.0,
            ..MotionModel::pushing()
        },
    );
    let mut r = rngs(2);
    for _ in 0..300 {
        w.step(&[Drive::Straight, Drive::Straight], 0.1, &mut r);
    }
    assert!(w.x[0] < w.x[1], "passed through: {} {}", w.x[0], w.x[1]);
    let d = ((w.x[0] - w.x[1]).powi(2) + (w.y[0] - w.y[1]).powi(2)).sqrt();
    assert!(
        (ROBOT_DIAMETER - 1e-3..ROBOT_DIAMETER + 0.01).contains(&d),
        "gap {d}"
    );
    assert!((w.x[0] + w.x[1]) / 2.0 - 0.5 < 0.03);
    assert!(w.pushes > 0);
}

#[test]
fn placement_refuses_an_impossible_crowd() {
    let mut seed = RobotRng::seed_from_u64(1);
    assert!(World::place(500, 0.3, 0.3, 0.0, MotionModel::default(), &mut seed).is_err());
}

/// The authors' escape, a turn and a straight step alternating every control step, is a small
/// arc that moves the robot (a pivot about a leg moves it too, unlike a turn on the spot).
#[test]
fn the_escape_arc_moves_the_robot() {
    let mut w = World::from_poses(1.0, 1.0, &[(0.5, 0.5, 0.0)], MotionModel::authors());
    let mut r = rngs(1);
    for s in 0..40 {
        let d = if s % 2 == 0 {
            Drive::TurnLeft
        } else {
            Drive::Straight
        };
        w.step(&[d], 0.1, &mut r);
    }
    // 20 turn steps of 4.5 degrees (90 degrees) and 20 mm straight along the way.
    let moved = ((w.x[0] - 0.5).powi(2) + (w.y[0] - 0.5).powi(2)).sqrt();
    assert!(moved > 0.02, "moved only {} mm", moved * 1000.0);
    assert!((w.heading[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
}
