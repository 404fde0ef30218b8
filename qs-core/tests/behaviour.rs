//! Scripted event sequences for the robot behaviour.
//!
//! A tiny kinematic model lives here (not in qs-core: the real world model is host-sim's): it
//! applies the motor duties to a pose each kilo-tick (both motors: 10 mm/s straight; one motor:
//! pivot in place at 45 deg/s) and sends a quantised ARK fix once a second.

use std::f64::consts::TAU;

use qs_core::ark::{ArkCommand, ArkMessage, PositionFix, PositionGrid};
use qs_core::behaviour::{DropReason, FrameOutcome, SPIN_UP_MIN_GAP_TICKS};
use qs_core::frame::{Frame, QuorumMessage};
use qs_core::*;

const CAP: usize = 24;
type Robot = Behaviour<SingleSensor<u8, CAP>, ()>;

const UID: u16 = 42;
const FIX_PERIOD: u32 = 31;
const DT: f64 = 1.0 / 31.0;

fn params(arena: Arena) -> RobotParams {
    RobotParams {
        uid: UID,
        committed: true,
        arena,
        protocol: ProtocolConfig {
            protocol: Protocol::An,
            time_base: TimeBase { bits: 7, shift: 0 },
        },
        buffer_capacity: CAP as u8,
        threshold: Threshold::from_percent(60).unwrap(),
        rule: QuorumRule::PAPER,
        motors: MotorCalibration {
            turn_left: 61,
            turn_right: 62,
            straight_left: 63,
            straight_right: 64,
        },
        walk: WalkParams::PAPER,
        tx_period_ticks: 16,
        tx_timing: qs_core::TxTiming::Kilolib,
    }
}

fn robot(p: RobotParams, seed: u64) -> Robot {
    let sink = SingleSensor::for_params(&p, seed ^ 0xABCD).unwrap();
    Behaviour::new(p, sink, seed).unwrap()
}

fn binary_angle(theta: f64) -> u16 {
    ((theta.rem_euclid(TAU) / TAU * 65536.0).round() as u32 & 0xFFFF) as u16
}

fn fix_frame(grid: &PositionGrid, id: u16, x: f64, y: f64, theta: f64) -> Frame {
    let fix = PositionFix::quantise(
        grid,
        x.round().max(0.0) as u16,
        y.round().max(0.0) as u16,
        binary_angle(theta),
    );
    let mut m = ArkMessage::new();
    m.push(id, ArkCommand::Position(fix)).unwrap();
    m.frame()
}

/// One robot in an empty arena, pushed around by the test when it wants.
struct World {
    robot: Robot,
    grid: PositionGrid,
    x: f64,
    y: f64,
    theta: f64,
    now: u32,
    /// Extra displacement per tick (a push), mm.
    push: (f64, f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Event {
    now: u32,
    walk: WalkEvent,
    x: f64,
    y: f64,
}

impl World {
    fn new(p: RobotParams, seed: u64, x: f64, y: f64, theta: f64) -> World {
        let grid = PositionGrid::new(p.arena);
        World {
            robot: robot(p, seed),
            grid,
            x,
            y,
            theta,
            now: 0,
            push: (0.0, 0.0),
        }
    }

    fn send_fix(&mut self) -> FrameOutcome {
        let f = fix_frame(&self.grid, UID, self.x, self.y, self.theta);
        self.robot.on_frame(f.bytes(), 40, (), self.now)
    }

    /// One kilo-tick: move by the motors, tick, send a fix every second. Returns walk events.
    fn step(&mut self) -> Vec<Event> {
        let m = self.robot.motors();
        match (m.left > 0, m.right > 0) {
            (true, true) => {
                self.x += 10.0 * DT * self.theta.cos();
                self.y += 10.0 * DT * self.theta.sin();
            }
            (true, false) => self.theta += 45f64.to_radians() * DT,
            (false, true) => self.theta -= 45f64.to_radians() * DT,
            (false, false) => {}
        }
        self.x += self.push.0;
        self.y += self.push.1;
        let w = self.robot.params().arena;
        self.x = self.x.clamp(0.0, w.width_mm as f64);
        self.y = self.y.clamp(0.0, w.height_mm as f64);
        self.now = self.now.wrapping_add(1);
        let mut events = Vec::new();
        let e = self.robot.on_tick(self.now);
        if e != WalkEvent::None {
            events.push(Event {
                now: self.now,
                walk: e,
                x: self.x,
                y: self.y,
            });
        }
        if self.now.is_multiple_of(FIX_PERIOD) {
            match self.send_fix() {
                FrameOutcome::Ark { walk, .. } => {
                    if walk != WalkEvent::None {
                        events.push(Event {
                            now: self.now,
                            walk,
                            x: self.x,
                            y: self.y,
                        });
                    }
                }
                other => panic!("fix not applied: {other:?}"),
            }
        }
        events
    }

    fn distance_to_waypoint(&self) -> f64 {
        let (wx, wy) = self.robot.waypoint().unwrap();
        ((wx as f64 - self.x).powi(2) + (wy as f64 - self.y).powi(2)).sqrt()
    }
}

#[test]
fn fed_fixes_it_drives_to_its_waypoint_and_draws_the_next() {
    // The paper's two arenas and a 2 m x 1.2 m one (63 x 38 mm cells, arrival raised to 32 mm).
    let rect = Arena {
        width_mm: 2000,
        height_mm: 1200,
    };
    for (arena, minutes, min_arrivals) in [
        (Arena::SMALL, 15u32, 25u32),
        (Arena::LARGE, 30, 20),
        (rect, 60, 25),
    ] {
        for seed in [1u64, 2, 3] {
            let (w_mm, h_mm) = (arena.width_mm, arena.height_mm);
            let mut w = World::new(
                params(arena),
                seed,
                w_mm as f64 / 2.0,
                h_mm as f64 / 2.0,
                1.0,
            );
            assert_eq!(w.robot.walk_state(), WalkState::AwaitingFix);
            assert_eq!(w.robot.motors().motion, Motion::Stop);
            let tol = w.robot.walk().arrival_mm() as f64;
            let grid = *w.robot.grid();
            let (slack_x, slack_y) = (
                grid.cell_x_mm() as f64 / 2.0 + 0.5,
                grid.cell_y_mm() as f64 / 2.0 + 0.5,
            );
            let mut arrivals = 0;
            let mut give_ups = 0;
            let mut waypoint = None;
            for _ in 0..31 * 60 * minutes {
                let before = w.robot.waypoint();
                for e in w.step() {
                    match e.walk {
                        WalkEvent::LegStarted => waypoint = w.robot.waypoint(),
                        WalkEvent::Arrived => {
                            let (wx, wy) = before.unwrap();
                            // The fix said within the tolerance; the fix is within half a cell.
                            assert!(
                                (e.x - wx as f64).abs() < tol + slack_x,
                                "{e:?} vs {before:?}"
                            );
                            assert!(
                                (e.y - wy as f64).abs() < tol + slack_y,
                                "{e:?} vs {before:?}"
                            );
                            let next = w.robot.waypoint().unwrap();
                            assert_ne!(Some(next), before);
                            assert!(
                                (50..=w_mm - 50).contains(&next.0)
                                    && (50..=h_mm - 50).contains(&next.1),
                                "{next:?}"
                            );
                            arrivals += 1;
                            waypoint = Some(next);
                        }
                        WalkEvent::GaveUp => {
                            give_ups += 1;
                            waypoint = w.robot.waypoint();
                        }
                        other => {
                            // Nothing pushes in an empty arena, but a quantised fix can move the
                            // measured distance up by a cell: rare spurious escapes are the model's.
                            assert!(
                                matches!(
                                    other,
                                    WalkEvent::Pushed
                                        | WalkEvent::EscapeEnded
                                        | WalkEvent::EscapeTimedOut
                                ),
                                "{other:?}"
                            );
                        }
                    }
                    assert_eq!(w.robot.waypoint(), waypoint);
                }
            }
            // Legs average ~0.52 of the free side at 1 cm/s plus turning (1 m: ~47 s, ~30 legs
            // in 30 min). The give-up time counts no turning and the path zig-zags within +-36
            // degrees, so some legs give up even here (1 m, seed 1: 27 arrivals, 7 give-ups);
            // most must arrive.
            let what =
                format!("{w_mm}x{h_mm} seed {seed}: {arrivals} arrivals, {give_ups} give-ups");
            println!("{what}");
            assert!(arrivals >= min_arrivals, "{what}");
            assert!(give_ups * 3 <= arrivals, "{what}");
        }
    }
}

#[test]
fn give_up_fires_at_133_percent_of_the_straight_line_time() {
    let p = params(Arena::LARGE);
    let grid = PositionGrid::new(p.arena);
    let mut total_d = 0.0;
    for seed in 10..15u64 {
        let mut r = robot(p, seed);
        // A robot stuck at (60, 60) facing a wall: the same fix every second, so the
        // distance never grows (no escape) and the leg can only end by giving up.
        let frame = fix_frame(&grid, UID, 60.0, 60.0, 3.5);
        let mut now = 100u32;
        r.on_frame(frame.bytes(), 30, (), now);
        let mut legs = 0;
        let mut leg_start = now;
        while legs < 4 {
            let pose = r.pose().unwrap();
            let (wx, wy) = r.waypoint().unwrap();
            let d = ((wx as f64 - pose.x_mm as f64).powi(2)
                + (wy as f64 - pose.y_mm as f64).powi(2))
            .sqrt();
            let expected = d / 10.0 * 1.33 * 31.0;
            loop {
                now += 1;
                let e = r.on_tick(now);
                if now.is_multiple_of(FIX_PERIOD) {
                    r.on_frame(frame.bytes(), 30, (), now);
                }
                if e == WalkEvent::GaveUp {
                    break;
                }
                assert!(
                    ((now - leg_start) as f64) < expected + 3.0,
                    "seed {seed}: no give-up by {expected}"
                );
            }
            let fired = (now - leg_start) as f64;
            assert!(
                (fired - expected).abs() <= 3.0,
                "seed {seed}: fired {fired}, expected {expected} (d {d})"
            );
            total_d += d;
            assert_ne!(r.waypoint(), Some((wx, wy)), "a new waypoint is drawn");
            assert_eq!(r.walk().leg_start(), now);
            leg_start = now;
            legs += 1;
        }
    }
    // 1.30 (the authors' code) fires 0.093 ticks per mm earlier, beyond the 3-tick tolerance
    // on every leg longer than 32 mm; the legs here are long.
    assert!(total_d > 20.0 * 300.0, "{total_d}");
}

#[test]
fn pushed_back_it_escapes_then_resumes_the_same_waypoint() {
    let mut escapes = [0u32; 3];
    for seed in 20..32u64 {
        let mut w = World::new(params(Arena::LARGE), seed, 500.0, 500.0, 0.0);
        // Drive until a long leg is under way, straight at the goal.
        let mut steady = 0;
        for _ in 0..31 * 600 {
            w.step();
            let straight = w.robot.walk_state() == WalkState::ToWaypoint
                && w.robot.motors().motion == Motion::Straight
                && w.distance_to_waypoint() > 250.0;
            steady = if straight { steady + 1 } else { 0 };
            if steady > 3 * 31 {
                break;
            }
        }
        assert!(steady > 3 * 31, "seed {seed}: never steady");
        let goal = w.robot.waypoint().unwrap();
        // Push straight back from the goal at 25 mm/s (net 15 mm/s backwards).
        let (dx, dy) = (goal.0 as f64 - w.x, goal.1 as f64 - w.y);
        let n = (dx * dx + dy * dy).sqrt();
        w.push = (-25.0 * DT * dx / n, -25.0 * DT * dy / n);
        let t0 = w.now;
        let pushed = loop {
            let ev = w.step();
            assert!(w.now - t0 < 6 * 31, "seed {seed}: push not detected in 6 s");
            assert!(!ev
                .iter()
                .any(|e| e.walk == WalkEvent::GaveUp || e.walk == WalkEvent::Arrived));
            if ev.iter().any(|e| e.walk == WalkEvent::Pushed) {
                break w.robot.motors().motion;
            }
        };
        assert_eq!(w.robot.walk_state(), WalkState::Escaping);
        assert_eq!(w.robot.waypoint(), Some(goal), "escape keeps the waypoint");
        escapes[match pushed {
            Motion::Left => 0,
            Motion::Right => 1,
            Motion::Straight => 2,
            Motion::Stop => panic!("escape must move"),
        }] += 1;
        w.push = (0.0, 0.0);
        // The motion is held until the escape ends.
        let t1 = w.now;
        let end = loop {
            let ev = w.step();
            if let Some(e) = ev.iter().find(|e| e.walk != WalkEvent::None) {
                break e.walk;
            }
            assert_eq!(
                w.robot.motors().motion,
                pushed,
                "seed {seed}: escape motion held"
            );
            assert!(w.now - t1 < 10 * 31, "seed {seed}: escape never ended");
        };
        match pushed {
            // Facing the goal, straight brings the distance down: the escape ends on the fall.
            Motion::Straight => assert_eq!(end, WalkEvent::EscapeEnded, "seed {seed}"),
            // A pivot in place never changes the distance: the 8 s bound ends it.
            _ => {
                assert_eq!(end, WalkEvent::EscapeTimedOut, "seed {seed}");
                assert_eq!(w.now - t1, 8 * 31, "seed {seed}: ends at the bound");
            }
        }
        assert_eq!(w.robot.walk_state(), WalkState::ToWaypoint);
        assert_eq!(
            w.robot.waypoint(),
            Some(goal),
            "seed {seed}: heads for the same waypoint"
        );
        // ... and gets closer to it.
        let d_end = w.distance_to_waypoint();
        for _ in 0..31 * 12 {
            let ev = w.step();
            // Nothing pushes any more: the leg's smallest distance restarted from the escape's
            // end, so no new escape follows.
            assert!(
                !ev.iter().any(|e| e.walk == WalkEvent::Pushed),
                "seed {seed}: pushed again {ev:?}"
            );
            if w.robot.waypoint() != Some(goal) {
                break;
            }
        }
        assert!(
            w.robot.waypoint() != Some(goal) || w.distance_to_waypoint() < d_end - 50.0,
            "seed {seed}: did not resume toward the waypoint"
        );
    }
    assert!(
        escapes.iter().all(|&c| c > 0),
        "all three escape motions occur: {escapes:?}"
    );
}

#[test]
fn escape_motion_is_left_right_straight_one_third_each() {
    // Scripted fixes, facing +x: the robot stands 8 cells from its waypoint along x, is pushed
    // 2 cells (64 mm, above the 1 cm threshold) farther, then comes back (a 64 mm fall ends the
    // escape), 3000 times. No ticks are fed, so the leg never gives up.
    let mut r = robot(params(Arena::LARGE), 77);
    let fix = |r: &mut Robot, now: u32, cx: u8, cy: u8| {
        let mut m = ArkMessage::new();
        m.push(
            UID,
            ArkCommand::Position(PositionFix {
                x_cell: cx,
                y_cell: cy,
                sector: 0,
            }),
        )
        .unwrap();
        match r.on_frame(m.frame().bytes(), 0, (), now) {
            FrameOutcome::Ark { walk, .. } => walk,
            o => panic!("{o:?}"),
        }
    };
    assert_eq!(fix(&mut r, 0, 15, 15), WalkEvent::LegStarted);
    let (wx, wy) = r.waypoint().unwrap();
    // Restart the leg at the near position (5 s without fixes stops the robot; the next fix
    // resumes the same waypoint from there).
    assert_eq!(r.on_tick(155), WalkEvent::FixLost);
    let (near, far) = if wx > 500 {
        let c = (wx / 32) as u8 - 8;
        (c, c - 2)
    } else {
        let c = (wx / 32) as u8 + 8;
        (c, c + 2)
    };
    let cy = (wy / 32) as u8;
    let mut now = 156u32;
    assert_eq!(fix(&mut r, now, near, cy), WalkEvent::LegStarted);
    let mut counts = [0u32; 3];
    for _ in 0..3000 {
        now += 1;
        assert_eq!(fix(&mut r, now, near, cy), WalkEvent::None);
        now += 1;
        assert_eq!(fix(&mut r, now, far, cy), WalkEvent::Pushed);
        counts[match r.motors().motion {
            Motion::Left => 0,
            Motion::Right => 1,
            Motion::Straight => 2,
            Motion::Stop => panic!("escape must move"),
        }] += 1;
        now += 1;
        assert_eq!(fix(&mut r, now, near, cy), WalkEvent::EscapeEnded);
    }
    assert_eq!(r.waypoint(), Some((wx, wy)));
    // 1000 expected each, sd 25.8: 4 sd either way.
    for c in counts {
        assert!((897..=1103).contains(&c), "{counts:?}");
    }
}

#[test]
fn it_broadcasts_its_bit_about_twice_a_second() {
    let mut r = robot(params(Arena::LARGE), 5);
    let mut sent = Vec::new();
    for now in 1..=31 * 60u32 {
        r.on_tick(now);
        if r.transmit_due(now) {
            let m = QuorumMessage::from_bytes(r.message().bytes()).unwrap();
            assert!(m.committed);
            r.on_transmitted(now);
            sent.push(now);
        }
    }
    assert!((1..=16).contains(&sent[0]));
    assert!(sent.windows(2).all(|w| w[1] - w[0] == 16));
    // 60 s at 31 ticks/s: 116 or 117 broadcasts, 1.94 per second.
    assert!((116..=117).contains(&sent.len()), "{}", sent.len());

    // Started late (RUN at tick 5000), robots still spread their first broadcasts over one
    // period instead of all sending at once.
    let firsts: Vec<u32> = (0..64u64)
        .map(|seed| {
            let mut r = robot(params(Arena::LARGE), seed);
            r = Behaviour::new_at(
                *r.params(),
                SingleSensor::for_params(r.params(), seed).unwrap(),
                seed,
                5000,
            )
            .unwrap();
            (5001..).find(|&t| r.transmit_due(t)).unwrap() - 5000
        })
        .collect();
    assert!(firsts.iter().all(|t| (1..=16).contains(t)), "{firsts:?}");
    assert!(
        (1..=16).filter(|t| firsts.contains(t)).count() >= 12,
        "{firsts:?}"
    );

    // With the channel busy a third of the time, attempts retry at the next tick and the
    // rate drops only a little.
    let mut r = robot(params(Arena::LARGE), 6);
    let mut sent = 0;
    let mut busy = 0;
    let mut last_sent = 0u32;
    for now in 1..=31 * 60u32 {
        if r.transmit_due(now) {
            if now % 3 == 0 {
                let delay = r.on_channel_busy(now);
                let _ = delay; // 0..=255 timer counts by type
                busy += 1;
                assert!(!r.transmit_due(now) && r.transmit_due(now + 1));
            } else {
                if sent > 0 {
                    assert!(
                        (16..=18).contains(&(now - last_sent)),
                        "{}",
                        now - last_sent
                    );
                }
                r.on_transmitted(now);
                last_sent = now;
                sent += 1;
            }
        }
    }
    assert!(
        busy > 20 && (100..=117).contains(&sent),
        "{sent} sent, {busy} busy"
    );

    // ARK reassigns the commitment: the broadcast bit follows.
    let mut m = ArkMessage::new();
    m.push(UID, ArkCommand::SetCommitment(false)).unwrap();
    r.on_frame(m.frame().bytes(), 0, (), 5000);
    assert!(!r.committed());
    assert_eq!(
        QuorumMessage::from_bytes(r.message().bytes()),
        Ok(QuorumMessage { committed: false })
    );
}

/// Everything observable about a robot.
fn observe(r: &Robot) -> impl PartialEq + std::fmt::Debug {
    (
        r.motors(),
        r.led(),
        *r.message().bytes(),
        r.estimate(),
        r.quorum_bit(),
        r.waypoint(),
        r.walk_state(),
        r.pose(),
        r.committed(),
        r.walk().leg_start(),
        r.walk().best_mm(),
    )
}

#[test]
fn corrupted_frames_and_ark_messages_for_others_change_nothing() {
    let p = params(Arena::LARGE);
    let grid = PositionGrid::new(p.arena);
    let mut r = robot(p, 9);
    let mut now = 0;
    // A robot in mid-walk with some messages stored.
    for i in 0..40u32 {
        now += 31;
        r.on_tick(now);
        let f = fix_frame(&grid, UID, 300.0 + 8.0 * i as f64, 400.0, 0.3);
        r.on_frame(f.bytes(), 0, (), now);
        let q = QuorumMessage {
            committed: i % 3 == 0,
        }
        .encode();
        r.on_frame(q.bytes(), 50, (), now);
    }
    now += 1;
    let reference = r.clone();
    let counters = *r.counters();

    let mut bad: Vec<[u8; 12]> = Vec::new();
    // Every single-bit error of a fix for this robot and of a quorum message.
    let good_fix = fix_frame(&grid, UID, 700.0, 100.0, 2.0);
    let good_q = QuorumMessage { committed: true }.encode();
    for good in [good_fix, good_q] {
        for byte in 0..12 {
            for bit in 0..8 {
                let mut b = *good.bytes();
                b[byte] ^= 1 << bit;
                bad.push(b);
            }
        }
    }
    let n_crc = bad.len();
    // Well-formed ARK messages, and malformed slots, for other robots only.
    let mut m = ArkMessage::new();
    m.push(
        UID + 1,
        ArkCommand::Position(PositionFix {
            x_cell: 3,
            y_cell: 4,
            sector: 5,
        }),
    )
    .unwrap();
    m.push(UID - 1, ArkCommand::SetCommitment(false)).unwrap();
    m.push(0, ArkCommand::SetCommitment(false)).unwrap();
    bad.push(*m.frame().bytes());
    let mut data = [0xFFu8; 9];
    // Slot 0 for robot 43 with the reserved control op 3; slots 1, 2 empty.
    data[0] = (43 >> 2) as u8;
    data[1] = ((43 & 3) << 6) as u8 | (15 << 2) | 3;
    data[2] = 0x55;
    bad.push(*Frame::new(data, 0).bytes());
    let n_other = 2;
    // Malformed slots for this robot: control op 3 (reserved), op 0 with reserved bits set.
    for (kind, d) in [(15u8, 0x300u16), (15, 0x0F0)] {
        let mut data = [0xFFu8; 9];
        data[0] = (UID >> 2) as u8;
        data[1] = ((UID & 3) << 6) as u8 | (kind << 2) | (d >> 8) as u8;
        data[2] = d as u8;
        bad.push(*Frame::new(data, 0).bytes());
    }
    // Quorum frames with reserved bits, and an unknown user type.
    bad.push(*Frame::new([2, 0, 0, 0, 0, 0, 0, 0, 0], 2).bytes());
    bad.push(*Frame::new([1, 0, 0, 0, 0, 0, 0, 0, 1], 2).bytes());
    bad.push(*Frame::new([1, 0, 0, 0, 0, 0, 0, 0, 0], 7).bytes());

    for b in &bad {
        let out = r.on_frame(b, 30, (), now);
        assert!(
            matches!(out, FrameOutcome::Dropped(_) | FrameOutcome::ArkNotForMe),
            "{b:02x?} gave {out:?}"
        );
        assert_eq!(
            observe(&r),
            observe(&reference),
            "{b:02x?} changed the robot"
        );
    }
    let c = *r.counters();
    assert_eq!(c.bad_crc - counters.bad_crc, n_crc as u16);
    assert_eq!(c.ark_not_for_me - counters.ark_not_for_me, n_other);
    assert_eq!(c.malformed_ark - counters.malformed_ark, 2);
    assert_eq!(c.malformed_quorum - counters.malformed_quorum, 2);
    assert_eq!(c.unknown_type - counters.unknown_type, 1);
    assert_eq!(c.quorum, counters.quorum);
    assert_eq!(c.ark_applied, counters.ark_applied);

    // No random draw was spent either: the two robots stay identical from here on.
    let mut reference = reference;
    for i in 0..31 * 120u32 {
        let t = now + i;
        for x in [&mut r, &mut reference] {
            x.on_tick(t);
            if t % 31 == 0 {
                let f = fix_frame(
                    &grid,
                    UID,
                    100.0 + (i % 700) as f64,
                    800.0,
                    1.0 + i as f64 * 0.01,
                );
                x.on_frame(f.bytes(), 0, (), t);
            }
            if x.transmit_due(t) {
                if t % 2 == 0 {
                    x.on_channel_busy(t);
                } else {
                    x.on_transmitted(t);
                }
            }
        }
        assert_eq!(observe(&r), observe(&reference));
    }

    // A fix for this robot, but in a cell outside its arena: dropped and counted.
    let mut small = robot(params(Arena::SMALL), 3);
    let mut m = ArkMessage::new();
    m.push(
        UID,
        ArkCommand::Position(PositionFix {
            x_cell: 30,
            y_cell: 2,
            sector: 0,
        }),
    )
    .unwrap();
    let before = observe(&small);
    assert!(matches!(
        small.on_frame(m.frame().bytes(), 0, (), 1),
        FrameOutcome::Dropped(DropReason::MalformedArk(_))
    ));
    assert_eq!(observe(&small), before);
    assert_eq!(small.counters().malformed_ark, 1);
}

#[test]
fn the_led_follows_the_quorum_bit() {
    // AN with B_M = 24 is a FIFO: the test keeps its own copy and computes b_q from it.
    let mut r = robot(params(Arena::LARGE), 4);
    let mut fifo: std::collections::VecDeque<bool> = Default::default();
    let mut seen = [false; 2];
    let mut rng = 12345u32;
    for i in 0..400u32 {
        rng = rng.wrapping_mul(1_103_515_245).wrapping_add(12345);
        // Drift the committed share up and down so b_q toggles.
        let share = if (i / 60) % 2 == 0 { 80 } else { 30 };
        let c = (rng >> 16) % 100 < share;
        let out = r.on_frame(QuorumMessage { committed: c }.encode().bytes(), 20, (), i);
        assert_eq!(out, FrameOutcome::Quorum { committed: c });
        fifo.push_back(c);
        if fifo.len() > CAP {
            fifo.pop_front();
        }
        let yes = fifo.iter().filter(|&&b| b).count();
        let want = fifo.len() >= 5 && yes * 100 >= 60 * fifo.len();
        assert_eq!(r.quorum_bit(), want, "message {i}");
        let led = r.led();
        assert_eq!(led.g, if want { 3 } else { 0 }, "message {i}");
        assert_eq!((led.r, led.b), (0, 2), "committed robot shows blue");
        seen[want as usize] = true;
    }
    assert!(seen[0] && seen[1]);
    // Fewer than B_m = 5 messages: never a quorum, even all committed.
    let mut r = robot(params(Arena::LARGE), 4);
    for i in 0..4 {
        r.on_frame(
            QuorumMessage { committed: true }.encode().bytes(),
            20,
            (),
            i,
        );
        assert_eq!(r.led().g, 0);
    }
    r.on_frame(
        QuorumMessage { committed: true }.encode().bytes(),
        20,
        (),
        4,
    );
    assert_eq!(r.led().g, 3);
    // ARK moves tau: 5 of 5 committed is a quorum at any tau; add 5 uncommitted (50 %).
    for i in 5..10 {
        r.on_frame(
            QuorumMessage { committed: false }.encode().bytes(),
            20,
            (),
            i,
        );
    }
    assert_eq!(r.led().g, 0, "50 % is below tau = 60 %");
    let mut m = ArkMessage::new();
    m.push(UID, ArkCommand::SetThreshold(50)).unwrap();
    assert!(matches!(
        r.on_frame(m.frame().bytes(), 0, (), 10),
        FrameOutcome::Ark { .. }
    ));
    assert!(r.quorum_bit());
    assert_eq!(r.led().g, 3, "50 % reaches tau = 50 %");
    let mut m = ArkMessage::new();
    m.push(UID, ArkCommand::SetThreshold(51)).unwrap();
    r.on_frame(m.frame().bytes(), 0, (), 11);
    assert_eq!(r.led().g, 0, "50 % is below tau = 51 %");
    m = ArkMessage::new();
    m.push(UID, ArkCommand::SetThreshold(50)).unwrap();
    r.on_frame(m.frame().bytes(), 0, (), 12);
    // Uncommitted: red instead of blue.
    let mut m = ArkMessage::new();
    m.push(UID, ArkCommand::SetCommitment(false)).unwrap();
    r.on_frame(m.frame().bytes(), 0, (), 5);
    assert_eq!(r.led(), LedColour { r: 2, g: 3, b: 0 });
}

#[test]
fn motor_duties_follow_the_calibration_and_spin_up_only_from_standstill() {
    let p = params(Arena::LARGE);
    let mut r = robot(p, 8);
    // A fix at the centre; pick headings that make the robot go straight, left, right.
    let mut now = 1000u32;
    let fix = |r: &mut Robot, now: u32, sector: u8| {
        let mut m = ArkMessage::new();
        m.push(
            UID,
            ArkCommand::Position(PositionFix {
                x_cell: 15,
                y_cell: 15,
                sector,
            }),
        )
        .unwrap();
        r.on_frame(m.frame().bytes(), 0, (), now);
    };
    fix(&mut r, now, 0);
    let pose = r.pose().unwrap();
    let (wx, wy) = r.waypoint().unwrap();
    let bearing = (wy as f64 - pose.y_mm as f64)
        .atan2(wx as f64 - pose.x_mm as f64)
        .to_degrees()
        .rem_euclid(360.0);
    let toward = ((bearing / 24.0).round() as u8) % 15;
    let left_of_goal = (toward + 4) % 15; // goal 96 degrees clockwise: turn right
    let right_of_goal = (toward + 11) % 15; // goal 96 degrees counter-clockwise: turn left

    now += 31;
    fix(&mut r, now, toward);
    let m = r.motors();
    assert_eq!((m.motion, m.left, m.right), (Motion::Straight, 63, 64));
    now += 31;
    fix(&mut r, now, left_of_goal);
    let m = r.motors();
    assert_eq!((m.motion, m.left, m.right), (Motion::Right, 0, 62));
    assert!(!m.spin_up, "the right motor was already running");
    now += 31;
    fix(&mut r, now, right_of_goal);
    let m = r.motors();
    assert_eq!((m.motion, m.left, m.right), (Motion::Left, 61, 0));
    assert!(m.spin_up, "the left motor starts from standstill");
    assert_eq!(m.spin_up_duties(), (255, 0));
    // A start inside the spin-up gap goes without the kick.
    now += 5;
    fix(&mut r, now, left_of_goal);
    let m = r.motors();
    assert_eq!(m.motion, Motion::Right);
    assert_eq!(m.since, now);
    assert!(!m.spin_up && SPIN_UP_MIN_GAP_TICKS > 5);
    now += SPIN_UP_MIN_GAP_TICKS;
    fix(&mut r, now, toward);
    assert!(r.motors().spin_up);
    assert_eq!(r.motors().spin_up_duties(), (255, 255));
}

#[test]
fn without_fixes_it_stops_and_resumes_the_same_waypoint() {
    let mut w = World::new(params(Arena::LARGE), 12, 300.0, 300.0, 0.0);
    for _ in 0..31 * 20 {
        w.step();
    }
    assert_ne!(w.robot.motors().motion, Motion::Stop);
    let goal = w.robot.waypoint();
    let t0 = w.now;
    let last_fix = t0 - t0 % FIX_PERIOD;
    let mut stopped_at = None;
    for now in t0 + 1..t0 + 300 {
        if w.robot.on_tick(now) == WalkEvent::FixLost {
            stopped_at = Some(now);
            break;
        }
    }
    assert_eq!(stopped_at, Some(last_fix + 155), "5 s without a fix");
    assert_eq!(w.robot.motors().motion, Motion::Stop);
    assert_eq!(w.robot.walk_state(), WalkState::AwaitingFix);
    w.now = stopped_at.unwrap() + 100;
    assert!(matches!(
        w.send_fix(),
        FrameOutcome::Ark {
            walk: WalkEvent::LegStarted,
            ..
        }
    ));
    assert_eq!(w.robot.waypoint(), goal);
    assert_eq!(w.robot.walk().leg_start(), w.now);
}

#[test]
fn a_seed_fixes_the_trajectory() {
    let run = |seed| {
        let mut w = World::new(params(Arena::SMALL), seed, 250.0, 250.0, 0.0);
        let mut trace = Vec::new();
        for _ in 0..31 * 300 {
            w.step();
            trace.push((
                w.robot.motors(),
                w.robot.waypoint(),
                (w.x * 1e6) as i64,
                (w.y * 1e6) as i64,
            ));
        }
        trace
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
}

#[test]
fn nonsense_parameters_are_clear_errors() {
    let mut p = params(Arena::LARGE);
    p.walk.straight_speed_mm_s = 0;
    let sink = SingleSensor::<u8, CAP>::new(p.protocol, 0, 1).unwrap();
    let e = Behaviour::<_, ()>::new(p, sink, 1).err().unwrap();
    assert!(
        e.to_string().contains("`walk.straight_speed_mm_s` = 0"),
        "{e}"
    );

    let mut p = params(Arena::LARGE);
    p.motors.turn_left = 255;
    assert!(Behaviour::<_, ()>::new(
        p,
        SingleSensor::<u8, CAP>::new(p.protocol, 0, 1).unwrap(),
        1
    )
    .err()
    .unwrap()
    .to_string()
    .contains("`motors.turn_left` = 255"));

    let p = params(Arena::LARGE);
    let e = SingleSensor::<u8, 99>::for_params(&p, 1).unwrap_err();
    assert_eq!(
        e,
        ParamError::SinkCapacity {
            params: 24,
            sink: 99
        }
    );
    assert!(e.to_string().contains("buffer_capacity"));

    let mut p = params(Arena::LARGE);
    p.protocol.time_base.bits = 9; // too wide for a u8 word
    assert!(SingleSensor::<u8, CAP>::for_params(&p, 1).is_err());
}

#[test]
fn it_runs_across_the_tick_counter_wrap() {
    // Same seed, same scripted world, once from tick 0 and once from 2^32 - 930: the walk and
    // the broadcasts must be the same sequence shifted in time.
    let run = |start: u32| {
        let p = params(Arena::LARGE);
        let mut w = World::new(p, 21, 400.0, 600.0, 2.0);
        w.robot =
            Behaviour::new_at(p, SingleSensor::for_params(&p, 21).unwrap(), 21, start).unwrap();
        w.now = start;
        let mut trace = Vec::new();
        for i in 1..=31 * 120u32 {
            let now = start.wrapping_add(i);
            w.now = now.wrapping_sub(1);
            // Fixes on the same relative ticks in both runs.
            let m = w.robot.motors();
            match (m.left > 0, m.right > 0) {
                (true, true) => {
                    w.x += 10.0 * DT * w.theta.cos();
                    w.y += 10.0 * DT * w.theta.sin();
                }
                (true, false) => w.theta += 45f64.to_radians() * DT,
                (false, true) => w.theta -= 45f64.to_radians() * DT,
                (false, false) => {}
            }
            w.now = now;
            let e = w.robot.on_tick(now);
            if i % FIX_PERIOD == 0 {
                w.send_fix();
            }
            let sent = w.robot.transmit_due(now);
            if sent {
                w.robot.on_transmitted(now);
            }
            let m = w.robot.motors();
            trace.push((
                e,
                sent,
                m.motion,
                m.spin_up,
                m.since.wrapping_sub(start),
                w.robot.waypoint(),
            ));
        }
        trace
    };
    let a = run(0);
    let b = run(u32::MAX - 930);
    if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
        panic!("tick {}: {:?} vs {:?}", i + 1, a[i], b[i]);
    }
    assert!(a.iter().filter(|t| t.1).count() >= 230);
    assert!(!a.iter().any(|t| t.0 == WalkEvent::FixLost));
}

#[derive(Clone, Debug)]
enum Input {
    Ticks(u32),
    Raw([u8; 12]),
    /// An ARK slot with any kind and data, for this robot or another, in slot 0..3.
    Ark {
        mine: bool,
        slot: usize,
        kind: u8,
        data: u16,
    },
    Quorum(bool),
    Busy,
    Sent,
}

fn input() -> impl proptest::strategy::Strategy<Value = Input> {
    use proptest::prelude::*;
    prop_oneof![
        prop_oneof![1u32..40, 1u32..2000, any::<u32>()].prop_map(Input::Ticks),
        proptest::array::uniform12(any::<u8>()).prop_map(Input::Raw),
        (any::<bool>(), 0usize..3, 0u8..16, 0u16..1024).prop_map(|(mine, slot, kind, data)| {
            Input::Ark {
                mine,
                slot,
                kind,
                data,
            }
        }),
        any::<bool>().prop_map(Input::Quorum),
        Just(Input::Busy),
        Just(Input::Sent),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
    /// Any sequence of inputs: no panic, and the outputs stay consistent with each other.
    #[test]
    fn any_input_sequence_keeps_the_robot_consistent(
        inputs in proptest::collection::vec(input(), 1..300),
        seed: u64,
        small: bool,
    ) {
        let arena = if small { Arena::SMALL } else { Arena { width_mm: 1500, height_mm: 700 } };
        let p = params(arena);
        let mut r = robot(p, seed);
        let mut now = 0u32;
        let mut frames = 0u32;
        for i in inputs {
            match i {
                Input::Ticks(n) => {
                    now = now.wrapping_add(n);
                    r.on_tick(now);
                }
                Input::Raw(b) => {
                    r.on_frame(&b, 0, (), now);
                    frames += 1;
                }
                Input::Ark { mine, slot, kind, data } => {
                    let mut d = [0xFFu8; 9];
                    let id = if mine { UID } else { UID + 1 };
                    d[3 * slot] = (id >> 2) as u8;
                    d[3 * slot + 1] = ((id & 3) << 6) as u8 | (kind << 2) | (data >> 8) as u8;
                    d[3 * slot + 2] = data as u8;
                    r.on_frame(Frame::new(d, 0).bytes(), 0, (), now);
                    frames += 1;
                }
                Input::Quorum(c) => {
                    r.on_frame(QuorumMessage { committed: c }.encode().bytes(), 0, (), now);
                    frames += 1;
                }
                Input::Busy => {
                    if r.transmit_due(now) {
                        let _ = r.on_channel_busy(now);
                    }
                }
                Input::Sent => {
                    if r.transmit_due(now) {
                        r.on_transmitted(now);
                    }
                }
            }
            let m = r.motors();
            let c = p.motors;
            let duties = match m.motion {
                Motion::Stop => (0, 0),
                Motion::Straight => (c.straight_left, c.straight_right),
                Motion::Left => (c.turn_left, 0),
                Motion::Right => (0, c.turn_right),
            };
            proptest::prop_assert_eq!((m.left, m.right), duties);
            let led = r.led();
            proptest::prop_assert!(led.r <= 3 && led.g <= 3 && led.b <= 3);
            proptest::prop_assert_eq!(led.g == 3, r.quorum_bit());
            proptest::prop_assert_eq!(QuorumMessage::from_bytes(r.message().bytes()).unwrap().committed, r.committed());
            if let Some((x, y)) = r.waypoint() {
                proptest::prop_assert!((50..=arena.width_mm - 50).contains(&x) && (50..=arena.height_mm - 50).contains(&y));
            }
            if let Some(pose) = r.pose() {
                proptest::prop_assert!(pose.x_mm <= arena.width_mm && pose.y_mm <= arena.height_mm && pose.sector < 15);
            }
            proptest::prop_assert!(r.estimate().stored as usize <= CAP);
            let k = r.counters();
            let total = k.quorum as u32 + k.ark_applied as u32 + k.ark_not_for_me as u32 + k.system as u32 + k.dropped();
            proptest::prop_assert_eq!(total, frames);
        }
    }
}
