//! The replay's recording: the run it re-simulates is the sweep's run byte for byte, and what
//! the page shows per second (b_q count, diversity) is what the sweep observed.

use host_sim::bank::Bank;
use host_sim::channel::Delivery;
use host_sim::experiment::ExperimentFile;
use host_sim::replay::record::{LED_COMMITTED, LED_QUORUM};
use host_sim::replay::{record_run, replay_page, ReplayChoice};
use host_sim::runfile;
use host_sim::sim::{simulate, simulate_observed, StepObserver};
use host_sim::trace::TraceRecorder;
use host_sim::world::World;
use qs_core::behaviour::Behaviour;

/// hd25 for `duration_s`, with the paper's configurations.
fn hd25(duration_s: u32) -> host_sim::experiment::Experiment {
    let mut f = ExperimentFile::paper(&["hd25".into()]).unwrap();
    f.duration_s = duration_s;
    f.resolve().unwrap()
}

/// Checks a recording against the sweep's result of the same run, for one choice.
fn check_against_sweep(exp: &host_sim::experiment::Experiment, run: u32, choice: &ReplayChoice) {
    let sc = &exp.scenarios[0];
    let (sweep_run, _) = simulate(exp, sc, run).unwrap();
    let fp = runfile::ModelFingerprint::current("");
    let (replayed, rec) = record_run(exp, &sc.shape.scenario, run, choice).unwrap();
    assert_eq!(
        runfile::encode(&sweep_run, &fp),
        runfile::encode(&replayed, &fp),
        "the replay's run differs from the sweep's"
    );

    let (n_g, n_tau, duration) = (
        sweep_run.n_g as usize,
        sweep_run.n_tau as usize,
        sweep_run.duration_s as usize,
    );
    let tau = sc
        .shape
        .tau_percents
        .iter()
        .position(|&t| t == rec.tau_percent)
        .unwrap();
    let base = ((rec.config * n_g + rec.g_index) * n_tau + tau) * duration;
    let mut some_quorum = false;
    let sweep_counts = sweep_run.quorum_levels.counts();
    for t in 1..=duration {
        assert_eq!(
            rec.quorum_count[t],
            sweep_counts[base + t - 1],
            "b_q count at t = {t}"
        );
        assert_eq!(
            rec.diversity_sum[t] as u64,
            sweep_run.diversity_sum[rec.config * duration + t - 1],
            "diversity at t = {t}"
        );
        // The LED bits of the frame at that second say the same.
        let step = t * rec.steps_per_second as usize;
        let from_leds = (0..rec.n)
            .filter(|&i| rec.led[i * rec.steps + step] & LED_QUORUM != 0)
            .count();
        assert_eq!(from_leds, rec.quorum_count[t] as usize, "LEDs at t = {t}");
        some_quorum |= from_leds > 0;
    }
    assert!(
        some_quorum,
        "no robot ever reached b_q = 1: the check above proved little"
    );
    let committed = rec.committed.iter().filter(|&&c| c).count();
    let g = sc.shape.g_percents[rec.g_index] as usize;
    assert_eq!(
        committed,
        (g * rec.n).div_ceil(100),
        "committed robots under G"
    );
    for i in 0..rec.n {
        assert_eq!(
            rec.led[i * rec.steps] & LED_COMMITTED != 0,
            rec.committed[i]
        );
    }
    assert_eq!(
        rec.rx_per_step.iter().map(|&c| c as usize).sum::<usize>(),
        rec.rx_from.len()
    );
    assert!(
        rec.rx_from.len() > 10 * rec.n,
        "too few receptions recorded: {}",
        rec.rx_from.len()
    );
}

#[test]
fn replay_is_the_sweeps_run_and_shows_its_observations() {
    let exp = hd25(120);
    check_against_sweep(&exp, 3, &ReplayChoice::default());
    // AN_t^k masks entries once the buffer is full; AN has no timeouts.
    check_against_sweep(
        &exp,
        3,
        &ReplayChoice {
            protocol: "an-tk".into(),
            t_m_s: Some(120),
            k: Some(5),
            g: 0.64,
            tau: 0.55,
        },
    );
    check_against_sweep(
        &exp,
        0,
        &ReplayChoice {
            protocol: "an".into(),
            g: 0.88,
            tau: 0.81,
            ..Default::default()
        },
    );
}

#[test]
fn replay_from_a_toml_experiment() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/example.toml"
    ))
    .unwrap();
    let mut f = ExperimentFile::from_toml(&text).unwrap();
    f.duration_s = 60;
    let exp = f.resolve().unwrap();
    let sc = &exp.scenarios[0];
    let has_ant = sc
        .shape
        .configs
        .iter()
        .any(|c| c.protocol == host_sim::metrics::ProtocolName::AnT);
    let choice = if has_ant {
        ReplayChoice::default()
    } else {
        ReplayChoice {
            protocol: "an".into(),
            ..Default::default()
        }
    };
    let g = sc.shape.g_percents[0] as f64 / 100.0;
    let (html, rec) =
        replay_page(&exp, &sc.shape.scenario, 0, &ReplayChoice { g, ..choice }).unwrap();
    assert_eq!(rec.n, sc.shape.n as usize);
    assert!(html.contains(&format!("\"robots\":{}", sc.shape.n)));
}

#[test]
fn bad_choices_are_named() {
    let exp = hd25(10);
    let err = |c: ReplayChoice| record_run(&exp, "hd25", 0, &c).unwrap_err().to_string();
    assert!(err(ReplayChoice {
        protocol: "fifo".into(),
        ..Default::default()
    })
    .contains("--protocol"));
    assert!(err(ReplayChoice {
        g: 0.75,
        ..Default::default()
    })
    .contains("--g"));
    assert!(err(ReplayChoice {
        tau: 0.705,
        ..Default::default()
    })
    .contains("--tau"));
    assert!(err(ReplayChoice {
        t_m_s: Some(61),
        ..Default::default()
    })
    .contains("T_m"));
    assert!(record_run(&exp, "hd26", 0, &ReplayChoice::default())
        .unwrap_err()
        .to_string()
        .contains("hd26"));
    assert!(record_run(&exp, "hd25", 100, &ReplayChoice::default())
        .unwrap_err()
        .to_string()
        .contains("--run"));
}

#[test]
fn page_is_self_contained() {
    let exp = hd25(20);
    let (html, _) = replay_page(&exp, "hd25", 1, &ReplayChoice::default()).unwrap();
    for outside in ["http://", "https://", "src=", "href=", "@import", "url("] {
        assert!(
            !html.contains(outside),
            "the page refers to something outside itself: {outside}"
        );
    }
    assert!(
        !html.contains("__META__") && !html.contains("__DATA__"),
        "a placeholder was left in"
    );
}

#[test]
fn replay_command_writes_the_page_and_names_bad_flags() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.html");
    let host_sim = || std::process::Command::new(env!("CARGO_BIN_EXE_host-sim"));
    let o = host_sim()
        .args([
            "replay",
            "--scenario",
            "hd25",
            "--run",
            "4",
            "--duration",
            "20",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (html, _) = replay_page(&hd25(20), "hd25", 4, &ReplayChoice::default()).unwrap();
    assert_eq!(
        std::fs::read_to_string(&out).unwrap(),
        html,
        "the command's page differs from the library's"
    );

    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/example.toml");
    let o = host_sim()
        .args([
            "replay",
            "--config",
            config,
            "--scenario",
            "hd50",
            "--g",
            "0.75",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--g"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// What an observer that reads the sensors is owed at every step.
#[derive(Default)]
struct SensorReader {
    /// Robot-steps at which a bank still held receptions back.
    unsettled: usize,
    /// Steps inside a second (no observation) with receptions.
    mid_second_receptions: u64,
    /// Robot-steps inside a second at which a robot's estimate moved.
    mid_second_moves: u64,
    last: Vec<qs_core::QuorumEstimate>,
}

impl StepObserver for SensorReader {
    fn on_step<const CAP: usize>(
        &mut self,
        step: u64,
        _: &World,
        robots: &[Behaviour<Bank<CAP>, u16>],
        deliveries: &[Delivery],
    ) {
        // hd25 steps 10 times a second; the observation closes each second.
        let mid_second = !step.is_multiple_of(10);
        self.mid_second_receptions += u64::from(mid_second && !deliveries.is_empty());
        self.last.resize(robots.len(), Default::default());
        for (robot, last) in robots.iter().zip(self.last.iter_mut()) {
            self.unsettled += usize::from(robot.sink().unsettled() > 0);
            let now = robot.sink().estimate_under(0, 6);
            self.mid_second_moves += u64::from(mid_second && now != *last);
            *last = now;
        }
    }
}

/// Banks hold receptions back until the second's observation, but an observer that reads the
/// sensors (the replay's LEDs, every step) sees every reception so far at every step: the run
/// settles the banks before calling it.
#[test]
fn observers_that_read_sensors_see_every_reception_so_far() {
    let exp = hd25(60);
    let mut reader = SensorReader::default();
    simulate_observed(
        &exp,
        &exp.scenarios[0],
        1,
        &mut TraceRecorder::default(),
        &mut reader,
    )
    .unwrap();
    assert_eq!(reader.unsettled, 0);
    assert!(
        reader.mid_second_receptions > 100,
        "{}",
        reader.mid_second_receptions
    );
    assert!(reader.mid_second_moves > 100, "{}", reader.mid_second_moves);
}
