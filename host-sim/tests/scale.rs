//! `host-sim scale`: constant density, the bank's whole grid, each N measured in its own process.

use std::process::Command;

use host_sim::scale::experiment;

#[test]
fn every_n_has_hd100_density_buffer_and_configurations() {
    let area = |n: u16| {
        let f = experiment(n, 30).unwrap();
        let s = &f.scenarios[0];
        (s.width_m * s.width_m / f64::from(n), f.resolve().unwrap())
    };
    let (a100, e100) = area(100);
    assert!((a100 - 1.1 * 1.1 / 100.0).abs() < 1e-12);
    for n in [25, 1000] {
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
