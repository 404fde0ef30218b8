//! Bodies. The authors' dynamics2d contacts: capped drives (acceleration, shared momentum,
//! caps adding up), sliding, walls, turns about a leg. The earlier pushing model: collisions push.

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

fn max_overlap(w: &World) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..w.len() {
        for j in i + 1..w.len() {
            worst = worst.max(ROBOT_DIAMETER - body_gap(w, i, j));
        }
    }
    worst
}

/// dynamics2d's drive: at most 1 mN on 10 g, 10 sub-steps of 10 ms. From rest the robot gains
/// 1 mm/s per sub-step, and each sub-step moves it with the velocity it had before: 0.45 mm
/// in the first control step, then the full 1 mm.
#[test]
fn a_robot_accelerates_at_the_drive_cap() {
    let mut w = World::from_poses(1.0, 1.0, &[(0.5, 0.5, 0.0)], MotionModel::authors());
    let mut r = rngs(1);
    w.step(&[Drive::Straight], 0.1, &mut r);
    assert!((w.x[0] - 0.5 - 0.00045).abs() < 1e-12, "{}", w.x[0] - 0.5);
    assert!((w.velocity(0).0[0] - 0.01).abs() < 1e-12);
    w.step(&[Drive::Straight], 0.1, &mut r);
    assert!((w.x[0] - 0.5 - 0.00145).abs() < 1e-12, "{}", w.x[0] - 0.5);
    // Stopping takes as long: 0.45 mm more, then at rest.
    w.step(&[Drive::Stop], 0.1, &mut r);
    w.step(&[Drive::Stop], 0.1, &mut r);
    assert!((w.x[0] - 0.5 - 0.0020).abs() < 1e-12, "{}", w.x[0] - 0.5);
    assert_eq!(w.velocity(0), ([0.0, 0.0], 0.0));
    assert_eq!(w.y[0], 0.5);
}

/// A driver meeting a stopped robot head-on cannot accelerate it (its 1 mN against the other's
/// 1 mN hold), but the inelastic contact shares its momentum and the two caps then cancel: the
/// pair goes on at half speed, bodies touching, nobody sliding sideways.
#[test]
fn one_driver_shares_its_momentum_with_a_stopped_robot() {
    // Body centres 40 mm apart on a line, the driver behind, heading straight at the other.
    let poses = [
        (0.30 - ARGOS_BODY_OFFSET, 0.5, 0.0),
        (0.34 - ARGOS_BODY_OFFSET, 0.5, 0.0),
    ];
    let mut w = World::from_poses(1.0, 1.0, &poses, MotionModel::authors());
    let x1 = w.x[1];
    let mut r = rngs(2);
    for _ in 0..200 {
        w.step(&[Drive::Straight, Drive::Stop], 0.1, &mut r);
        assert!(max_overlap(&w) < 2e-4, "bodies overlap");
    }
    let (v0, v1) = (w.velocity(0).0, w.velocity(1).0);
    assert!((v0[0] - 0.005).abs() < 1e-6 && (v1[0] - 0.005).abs() < 1e-6);
    // 7 mm to close at 1 cm/s, then 19.3 s at 5 mm/s.
    let moved = w.x[1] - x1;
    assert!((0.090..0.100).contains(&moved), "pushed {moved} m");
    assert_eq!(
        (w.y[0], w.y[1]),
        (0.5, 0.5),
        "a head-on pair does not slide"
    );
    assert!(w.pushes > 0);
    // The driver stops: both holds brake the pair within a control step.
    w.step(&[Drive::Stop, Drive::Stop], 0.1, &mut r);
    let x = w.x[1];
    w.step(&[Drive::Stop, Drive::Stop], 0.1, &mut r);
    assert_eq!(w.x[1], x);
}

/// Two drivers side by side push a stopped robot ahead of them: their caps add up.
#[test]
fn two_drivers_push_a_stopped_robot() {
    let poses = [(0.30, 0.483, 0.0), (0.30, 0.517, 0.0), (0.34, 0.5, 0.0)];
    let mut w = World::from_poses(1.0, 1.0, &poses, MotionModel::authors());
    let mut r = rngs(3);
    for _ in 0..200 {
        w.step(
            &[Drive::Straight, Drive::Straight, Drive::Stop],
            0.1,
            &mut r,
        );
    }
    assert!(w.x[2] - 0.34 > 0.15, "pushed only {} m", w.x[2] - 0.34);
    assert!(
        max_overlap(&w) < 5e-4,
        "overlap {} mm",
        max_overlap(&w) * 1000.0
    );
}

/// Two drivers meeting head-on: equal and opposite momenta, equal caps: they stop each other.
#[test]
fn head_on_drivers_stop_each_other() {
    let poses = [
        (0.40 - ARGOS_BODY_OFFSET, 0.5, 0.0),
        (0.50 + ARGOS_BODY_OFFSET, 0.5, std::f64::consts::PI),
    ];
    let mut w = World::from_poses(1.0, 1.0, &poses, MotionModel::authors());
    let mut r = rngs(2);
    for _ in 0..200 {
        w.step(&[Drive::Straight, Drive::Straight], 0.1, &mut r);
    }
    let x = (w.x[0], w.x[1]);
    w.step(&[Drive::Straight, Drive::Straight], 0.1, &mut r);
    assert!(
        (w.x[0] - x.0).abs() < 1e-9 && (w.x[1] - x.1).abs() < 1e-9,
        "still moving"
    );
    assert!(w.x[0] < w.x[1] && max_overlap(&w) < 2e-4);
    assert!(
        ((w.x[0] + w.x[1]) / 2.0 - 0.45).abs() < 1e-6,
        "not symmetric"
    );
}

#[test]
fn an_oblique_driver_slides_along() {
    // Hitting the other body off-centre: the driver slides round it, nudging it aside.
    let poses = [(0.30, 0.5 - 0.02, 0.0), (0.36, 0.5, 0.0)];
    let mut w = World::from_poses(1.0, 1.0, &poses, MotionModel::authors());
    let mut r = rngs(2);
    for _ in 0..200 {
        w.step(&[Drive::Straight, Drive::Stop], 0.1, &mut r);
        assert!(max_overlap(&w) < 2e-4);
    }
    assert!(w.x[0] > 0.40, "the driver got past: {}", w.x[0]);
    let nudged = ((w.x[1] - 0.36).powi(2) + (w.y[1] - 0.5).powi(2)).sqrt();
    assert!(nudged > 0.001 && nudged < 0.03, "nudged {nudged} m");
}

/// ARGoS sets the drive's direction once per control step, so a pivoting robot's reference
/// point moves on a 36-gon, not an exact circle, about the leg; and its rotation starts a
/// sub-step late (the first sub-step integrates the velocity it had).
#[test]
fn a_one_motor_turn_pivots_about_a_leg() {
    let mut w = World::from_poses(1.0, 1.0, &[(0.5, 0.5, 0.0)], MotionModel::authors());
    let mut r = rngs(1);
    let w_h = 45f64.to_radians() * 0.01;
    for s in 0..80 {
        w.step(&[Drive::TurnLeft], 0.1, &mut r);
        // Always about 12.5 mm from the left leg at (0.5, 0.5125).
        let d = ((w.x[0] - 0.5).powi(2) + (w.y[0] - 0.5 - ARGOS_HALF_AXLE).powi(2)).sqrt();
        assert!((d - ARGOS_HALF_AXLE).abs() < 1e-3, "step {s}: {d}");
        if s == 39 {
            // Half a turn: near the mirror image of the start through the leg.
            assert!(
                (w.x[0] - 0.5).abs() < 1.5e-3
                    && (w.y[0] - (0.5 + 2.0 * ARGOS_HALF_AXLE)).abs() < 1.5e-3,
                "({}, {})",
                w.x[0],
                w.y[0]
            );
        }
    }
    let full = std::f64::consts::TAU - w_h;
    assert!((w.heading[0] - full).abs() < 1e-9, "{}", w.heading[0]);
    // A right turn pivots about the right leg, below.
    for _ in 0..40 {
        w.step(&[Drive::TurnRight], 0.1, &mut r);
    }
    assert!(w.y[0] < 0.5 - ARGOS_HALF_AXLE, "{}", w.y[0]);
}

#[test]
fn a_crowd_stays_inside_and_apart() {
    // HD100's density: 100 robots in 1.1 m walls, all driving, a quarter of them straight at
    // any moment into whatever is ahead.
    let side = 1.1;
    let mut seed = RobotRng::seed_from_u64(9);
    let m = MotionModel::authors();
    let mut w = World::place(100, side, side, 0.0, m, &mut seed).unwrap();
    let mut r = rngs(100);
    // A random walk: every 2 s each robot draws straight, left, right or stop.
    let mut pick = RobotRng::seed_from_u64(10);
    let mut drives = vec![Drive::Stop; 100];
    let mut worst: f64 = 0.0;
    for step in 0..600 {
        if step % 20 == 0 {
            for d in drives.iter_mut() {
                *d = [
                    Drive::Straight,
                    Drive::TurnLeft,
                    Drive::Straight,
                    Drive::TurnRight,
                    Drive::Stop,
                ][(pick.next_word() % 5) as usize];
            }
        }
        w.step(&drives, 0.1, &mut r);
        worst = worst.max(max_overlap(&w));
    }
    // Contacts remove approach velocity but never push an overlap out (Chipmunk's slop): what
    // a sub-step moves into a body or a wall stays. Measured here: 0.2 mm between bodies, and
    // in host-sim's own runs (bench --single, 2 runs x 3 scenarios) 0.24 mm and 0.07 mm into a
    // wall. (Robots driven into a corner for a minute by a crowd that never turns away go
    // deeper: 10 iterations do not converge there, as in Chipmunk.)
    let mut into_wall: f64 = 0.0;
    let lo = m.wall_inset + ROBOT_DIAMETER / 2.0;
    for i in 0..100 {
        let (bx, by) = w.body(i);
        for gap in [bx - lo, side - lo - bx, by - lo, side - lo - by] {
            into_wall = into_wall.max(-gap);
        }
    }
    assert!(into_wall < 5e-4, "{} mm into a wall", into_wall * 1000.0);
    assert!(worst < 5e-4, "worst overlap {} mm", worst * 1000.0);
    let work = w.solver_work();
    assert_eq!(work.steps, 600);
    assert!(work.active_robot_steps > 0 && work.contact_substeps > 0);
    // Every island runs at least one iteration and at most ten, each over its robots' drives.
    assert!(work.islands <= work.iterations && work.iterations <= 10 * work.islands);
    assert!(work.drive_solves >= work.iterations && work.contact_solves >= work.iterations);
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
