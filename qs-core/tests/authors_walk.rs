//! The authors' walk (`WalkStyle::Authors`) and transmit timing (`TxTiming::Authors`), driven
//! through the whole behaviour with individual ARK fixes.

use qs_core::ark::IndividualFix;
use qs_core::waypoint::{Motion, WalkEvent, WalkState};
use qs_core::*;

const CAP: usize = 24;
type Robot = Behaviour<SingleSensor<u8, CAP>, ()>;
const UID: u16 = 7;

fn params() -> RobotParams {
    RobotParams {
        uid: UID,
        committed: false,
        arena: Arena {
            width_mm: 600,
            height_mm: 600,
        },
        protocol: ProtocolConfig {
            protocol: Protocol::An,
            time_base: TimeBase { bits: 7, shift: 0 },
        },
        buffer_capacity: CAP as u8,
        threshold: Threshold::from_percent(60).unwrap(),
        rule: QuorumRule::PAPER,
        motors: MotorCalibration::TYPICAL,
        walk: WalkParams::AUTHORS,
        tx_period_ticks: 16,
        tx_timing: TxTiming::Authors,
    }
}

fn robot(seed: u64) -> Robot {
    let p = params();
    Behaviour::new(p, SingleSensor::for_params(&p, seed).unwrap(), seed).unwrap()
}

/// A fix at (x, y) mm, heading sector `s`, delivered at tick `now`.
fn fix(r: &mut Robot, x: u16, y: u16, s: u8, now: u32) -> FrameOutcome {
    let f = IndividualFix {
        id: UID,
        x_cell: x / 20,
        y_cell: y / 20,
        sector: s,
    };
    r.on_frame(f.frame().unwrap().bytes(), 0, (), now)
}

fn walk_event(o: FrameOutcome) -> WalkEvent {
    match o {
        FrameOutcome::Ark { walk, .. } => walk,
        other => panic!("not an ARK fix: {other:?}"),
    }
}

#[test]
fn give_up_time_is_4_03_s_per_whole_cm() {
    let r = robot(1);
    let w = r.walk();
    for cm in [1u16, 7, 30, 45] {
        let t = w.give_up_time(cm * 10);
        // trunc(d_cm) * 1.3 * 31 control steps of 0.1 s = 4.03 s = 124.93 kilo-ticks per cm.
        let want = cm as f64 * 4.03 * 31.0;
        assert!(
            (t as f64 - want).abs() <= 0.5,
            "{cm} cm: {t} ticks, want {want}"
        );
        // The distance is truncated to whole cm first.
        assert_eq!(w.give_up_time(cm * 10 + 9), t);
    }
}

#[test]
fn silent_and_still_until_the_first_fix_then_talks_at_once() {
    let mut r = robot(2);
    for now in 0..200 {
        r.on_tick(now);
        assert!(!r.poll_transmit(now), "prepared a frame before any fix");
        assert_eq!(r.motors().motion, Motion::Stop);
    }
    fix(&mut r, 300, 300, 0, 200);
    assert!(
        r.poll_transmit(200),
        "the first poll after the fix prepares"
    );
    assert_ne!(r.walk_state(), WalkState::AwaitingFix);
}

#[test]
fn waypoints_stay_in_the_authors_goal_area() {
    for seed in 0..200 {
        let mut r = robot(seed);
        fix(&mut r, 300, 300, 0, 1);
        let (x, y) = r.waypoint().unwrap();
        assert!(
            (50..=500).contains(&x) && (50..=500).contains(&y),
            "({x}, {y})"
        );
    }
}

/// A robot whose distance to the goal rises by a whole cm starts an arc (or, for "straight",
/// nothing); the arc alternates turn and straight every 3 ticks and ends at the first fix
/// whose whole-cm distance is below the previous one.
#[test]
fn escape_arc_alternates_and_ends_on_a_closer_fix() {
    let (mut arcs, mut straight) = (0, 0);
    for seed in 0..60 {
        let mut r = robot(seed);
        let mut now = 10;
        fix(&mut r, 300, 300, 0, now);
        let (gx, gy) = r.waypoint().unwrap();
        // Step away from the goal along x by 40 mm (2 cells): the distance rises by >= 1 cm
        // unless the goal is nearly straight above or below.
        let away_x = if gx >= 300 { 260 } else { 340 };
        let d = |x: u16| {
            (((gx as f64 - x as f64).powi(2) + (gy as f64 - 300.0).powi(2)).sqrt() / 10.0) as u32
        };
        if d(away_x) <= d(300) {
            continue;
        }
        now += 31;
        let ev = walk_event(fix(&mut r, away_x, 300, 0, now));
        match ev {
            WalkEvent::Pushed => {
                arcs += 1;
                let turn = r.motors().motion;
                assert!(matches!(turn, Motion::Left | Motion::Right));
                // Turn, straight, turn, ... switching every 3 ticks.
                let mut seen = Vec::new();
                for t in now + 1..=now + 18 {
                    r.on_tick(t);
                    if (t - now) % 3 == 0 {
                        seen.push(r.motors().motion);
                    }
                }
                let want: Vec<Motion> = (0..6)
                    .map(|i| if i % 2 == 0 { Motion::Straight } else { turn })
                    .collect();
                assert_eq!(seen, want, "seed {seed}");
                // A fix no closer keeps the arc; one closer by a whole cm ends it.
                now += 31;
                assert_eq!(
                    walk_event(fix(&mut r, away_x, 300, 0, now)),
                    WalkEvent::None
                );
                assert_eq!(r.walk_state(), WalkState::Escaping);
                now += 31;
                assert_eq!(
                    walk_event(fix(&mut r, 300, 300, 0, now)),
                    WalkEvent::EscapeEnded
                );
                assert_eq!(r.walk_state(), WalkState::ToWaypoint);
            }
            WalkEvent::None => {
                straight += 1;
                assert_eq!(
                    r.walk_state(),
                    WalkState::ToWaypoint,
                    "straight is no manoeuvre"
                );
            }
            other => panic!("seed {seed}: {other:?}"),
        }
    }
    assert!(
        arcs > 10 && straight > 3,
        "{arcs} arcs, {straight} straight draws"
    );
}
