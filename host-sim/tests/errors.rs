//! Errors a user sees: they say what is wrong in words (Display), carry their cause
//! (`source`), and a scenario the robots cannot run is refused, not filled in with defaults.

use std::error::Error as _;

use host_sim::experiment::ExperimentFile;
use host_sim::sim::{simulate, SimError};

fn small() -> host_sim::experiment::Experiment {
    let mut file = ExperimentFile::paper(&["hd25".to_string()]).unwrap();
    file.runs = 1;
    file.duration_s = 1;
    file.resolve().unwrap()
}

#[test]
fn a_scenario_without_a_usable_tau_is_refused() {
    let exp = small();
    let mut sc = exp.scenarios[0].clone();
    sc.shape.tau_percents = vec![];
    let e = simulate(&exp, &sc, 0).unwrap_err();
    assert!(matches!(e, SimError::NoThreshold), "{e:?}");
    sc.shape.tau_percents = vec![130];
    let e = simulate(&exp, &sc, 0).unwrap_err();
    assert!(matches!(e, SimError::Threshold(130)), "{e:?}");
    assert_eq!(e.to_string(), "tau = 130 % is not in 0..=100");
}

#[test]
fn refused_parameters_carry_qs_cores_error() {
    let exp = small();
    let mut sc = exp.scenarios[0].clone();
    // A mask k at B_M: qs-core's ConfigError, kept as the source.
    let base = sc.protocols[0].time_base;
    sc.protocols[0] = qs_core::ProtocolConfig {
        protocol: qs_core::Protocol::AnTk {
            mean: qs_core::TimeoutMean::ZERO,
            k: sc.buffer_max as u8,
            mask_when_above_k: false,
        },
        time_base: base,
    };
    let e = simulate(&exp, &sc, 0).unwrap_err();
    let source = e.source().expect("the qs-core error as source");
    assert!(
        source
            .to_string()
            .contains("must be below the buffer capacity"),
        "{source}"
    );
    assert!(
        e.to_string().starts_with("protocol configurations: "),
        "{e}"
    );
}

#[test]
fn experiment_errors_name_the_field_in_words() {
    let e = ExperimentFile::from_toml(
        "runs = 0\n[[scenarios]]\nname = \"x\"\nrobots = 25\nwidth_m = 0.5\n",
    )
    .unwrap()
    .resolve()
    .unwrap_err();
    assert_eq!(e.to_string(), "runs: must be at least 1");
}
