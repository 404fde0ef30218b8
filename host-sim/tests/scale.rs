//! `host-sim scale`: constant density, the bank's whole grid, each N measured in its own process.

use std::process::Command;

use host_sim::bank::Bank;
use host_sim::channel::Delivery;
use host_sim::scale::experiment;
use host_sim::sim::{simulate_observed, StepObserver};
use host_sim::trace::TraceRecorder;
use host_sim::world::World;
use qs_core::behaviour::Behaviour;

/// Which robots' poses changed since step 0, and which were heard by another.
#[derive(Default)]
struct Moved {
    start: Vec<(f64, f64, f64)>,
    moved: Vec<bool>,
    heard: Vec<bool>,
}

impl StepObserver for Moved {
    const READS_SENSORS: bool = false;
    fn on_step<const CAP: usize>(
        &mut self,
        step: u64,
        world: &World,
        _: &[Behaviour<Bank<CAP>, u16>],
        deliveries: &[Delivery],
    ) {
        let pose = |i: usize| (world.x[i], world.y[i], world.heading[i]);
        if step == 0 {
            self.start = (0..world.x.len()).map(pose).collect();
            self.moved = vec![false; world.x.len()];
            self.heard = vec![false; world.x.len()];
        }
        for d in deliveries {
            self.heard[d.from as usize] = true;
        }
        for (i, m) in self.moved.iter_mut().enumerate() {
            *m |= pose(i) != self.start[i];
        }
    }
}

/// Robots whose ids the three-in-one slots cannot carry (1023 and up) get their init and state
/// in ARK's wide frames and their fixes with 16-bit ids, and walk and talk like the others
/// (robot ids used to stop at 1022, so no such swarm could be built).
/// 1,100 robots for 12 s (first fix at 5 s): about 1 s in a release build.
#[test]
fn robots_beyond_the_slots_ids_get_their_fixes_and_walk() {
    let exp = experiment(1100, 12).unwrap().resolve().unwrap();
    let mut moved = Moved::default();
    simulate_observed(
        &exp,
        &exp.scenarios[0],
        0,
        &mut TraceRecorder::default(),
        &mut moved,
    )
    .unwrap();
    let share = |of: &[bool], ids: std::ops::Range<usize>| {
        let n = ids.len() as f64;
        ids.filter(|&i| of[i]).count() as f64 / n
    };
    for (what, of, least) in [("moved", &moved.moved, 0.9), ("heard", &moved.heard, 0.5)] {
        let (narrow, wide) = (share(of, 0..1023), share(of, 1023..1100));
        assert!(narrow > least, "{narrow} of ids < 1023 {what}");
        assert!(wide > least, "{wide} of ids >= 1023 {what}");
    }
}

#[test]
fn every_n_has_hd100_density_buffer_and_configurations() {
    let area = |n: u16| {
        let f = experiment(n, 30).unwrap();
        let s = &f.scenarios[0];
        (s.width_m * s.width_m / f64::from(n), f.resolve().unwrap())
    };
    let (a100, e100) = area(100);
    assert!((a100 - 1.1 * 1.1 / 100.0).abs() < 1e-12);
    for n in [25, 1000, 10_000] {
        let (a, e) = area(n);
        assert!(
            (a - a100).abs() < 1e-12,
            "N = {n}: {a} m^2 per robot, not {a100}"
        );
        let (s, s100) = (&e.scenarios[0], &e100.scenarios[0]);
        assert_eq!((s.buffer_max, s.shape.n), (99, n));
        assert_eq!(s.shape.configs, s100.shape.configs);
        assert_eq!(
            (
                s.shape.configs.len(),
                s.shape.g_percents.len(),
                s.shape.tau_percents.len()
            ),
            (21, 13, 51)
        );
    }
}

#[test]
fn the_command_measures_each_n_and_draws_the_figure() {
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_host-sim"))
        .args(["scale", "--robots", "25,100", "--duration", "12", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.path().join("scale.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.iter().map(|r| r[0]).collect::<Vec<_>>(), [25.0, 100.0]);
    for r in &rows {
        assert!(r[2] > 0.0 && r[3] > 0.0 && r[4] > 1.0, "{csv}");
    }
    for f in ["fig_scale.png", "fig_scale.svg"] {
        assert!(
            std::fs::metadata(out.path().join(f)).unwrap().len() > 1000,
            "{f}"
        );
    }
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("| 100 |"), "{table}");
}
