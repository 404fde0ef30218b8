//! What to simulate: the paper's presets and custom experiments read from TOML.
//!
//! A TOML experiment names its scenarios (robots, arena) and may override any model
//! parameter; everything left out takes the paper's value. [`ExperimentFile::resolve`] checks
//! every field and names the one that is wrong.

use serde::{Deserialize, Serialize};

use qs_core::{Protocol, ProtocolConfig, QuorumRule, TimeBase, TimeoutMean};

use crate::channel::{ChannelModel, Contention};
use crate::metrics::{paper, ConfigId, ProtocolName, ScenarioShape};
use crate::world::MotionModel;

/// Most robots a scenario may have: the scaling study's largest swarm (ARK's wide frames address
/// ids up to 65534; each robot's bank is O(B_M), the run's accumulator O(N)).
pub const MAX_ROBOTS: u16 = 10_000;

/// Buffer capacities (B_M) the simulator is compiled for; the sensors' capacity is a const
/// generic, so each needs its own instance.
pub const SUPPORTED_BUFFER_MAX: &[u16] = &[4, 9, 14, 19, 24, 29, 39, 49, 74, 99, 149, 199, 254];

/// One protocol configuration as written in TOML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolEntry {
    /// "an", "an-t" or "an-tk".
    pub protocol: String,
    /// T_m, seconds (an-t, an-tk).
    #[serde(default)]
    pub t_m_s: u32,
    /// k (an-tk).
    #[serde(default)]
    pub k: u16,
    /// The authors' on-board masking (whenever more than k are stored).
    #[serde(default)]
    pub mask_when_above_k: bool,
}

/// One scenario as written in TOML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioEntry {
    /// Name (CSV `scenario` column, output sub-directory).
    pub name: String,
    /// N.
    pub robots: u16,
    /// Arena width, metres.
    pub width_m: f64,
    /// Arena height, metres (default: square).
    pub height_m: Option<f64>,
    /// B_M (default N - 1).
    pub buffer_max: Option<u16>,
    /// Protocol configurations (default: the paper's 21 for this N).
    pub protocols: Option<Vec<ProtocolEntry>>,
}

/// Which world and robot an experiment runs (TOML `model`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Model {
    /// `"authors"`: the authors' ARGoS set-up item by item (host-sim/README.md, parity
    /// table): dynamics2d contacts with an offset body pivoting about a leg, ARK's init, state and
    /// synchronous 2 cm fixes, at most 3 robot frames per step, the simulated kilolib transmit
    /// clock, and on the robot the authors' walk and `talk()` timing.
    #[default]
    Authors,
    /// `"paper-text"`: this project's earlier model of the paper's text: pushing contacts,
    /// a centred body turning on the spot, phased three-in-one ARK fixes, kilolib's transmit
    /// schedule and the walk as the paper describes it.
    PaperText,
}

impl Model {
    /// The TOML spelling.
    pub fn name(self) -> &'static str {
        match self {
            Model::Authors => "authors",
            Model::PaperText => "paper-text",
        }
    }
}

/// A whole experiment as written in TOML (every field but `scenarios` optional).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentFile {
    /// `"authors"` (default) or `"paper-text"`, see [`Model`].
    pub model: String,
    /// Master seed.
    pub seed: u64,
    /// Runs per scenario.
    pub runs: u32,
    /// Simulated seconds per run.
    pub duration_s: u32,
    /// Physics steps per simulated second.
    pub steps_per_second: u32,
    /// Ground truths, integer percents, ascending.
    pub g_percents: Vec<u8>,
    /// Thresholds, integer percents, ascending.
    pub tau_percents: Vec<u8>,
    /// B_m.
    pub min_messages: u8,
    /// Count the robot's own state as one more message (the authors' code's variant).
    pub count_own_state: bool,
    /// B_t.
    pub timeout_bits: u8,
    /// Timeout unit = 2^shift kilo-ticks. Default 3 (8 ticks, 0.26 s): with B_t = 15 a
    /// timeout then saturates at 2.3 h, so no draw of Exp(600 s) is cut. With 1-tick units
    /// (shift 0) the cap is 17.6 min: 17 % of the T_m = 600 s draws would saturate, tie at
    /// the cap and be evicted oldest first, turning AN_t into a short FIFO of those.
    pub timeout_shift: u8,
    /// Kilo-ticks between broadcasts.
    pub tx_period_ticks: u8,
    /// Communication range, metres.
    pub range_m: f64,
    /// "argos" or "csma".
    pub contention: String,
    /// CSMA frame air time, milliseconds.
    pub frame_ms: f64,
    /// Reception drop probability.
    pub drop_probability: f64,
    /// Distance noise standard deviation, mm.
    pub distance_noise_mm: f64,
    /// Robot frames a receiver takes per step at most (0 = unlimited).
    pub max_receptions_per_step: u8,
    /// Straight speed, m/s.
    pub speed_m_s: f64,
    /// Pivot rate, degrees/s.
    pub turn_deg_s: f64,
    /// Relative actuator noise.
    pub actuator_noise: f64,
    /// Heading drift going straight, degrees/s.
    pub drift_deg_s: f64,
    /// Shortest ARK fix period, seconds.
    pub ark_min_period_s: f64,
    /// ARK time per robot slot, seconds (the OHC: 50 ms a packet of 3 slots).
    pub ark_slot_s: f64,
    /// Placement keeps reference points this far from the arena's edges beyond the body
    /// radius, metres.
    pub placement_margin_m: f64,
    /// The scenarios.
    pub scenarios: Vec<ScenarioEntry>,
}

impl Default for ExperimentFile {
    fn default() -> Self {
        ExperimentFile {
            model: Model::Authors.name().into(),
            seed: 1,
            runs: paper::RUNS,
            duration_s: paper::DURATION_S,
            steps_per_second: 10,
            g_percents: paper::G_PERCENTS.to_vec(),
            tau_percents: paper::tau_percents(),
            min_messages: paper::MIN_MESSAGES,
            count_own_state: false,
            timeout_bits: 15,
            timeout_shift: 3,
            tx_period_ticks: qs_core::transmit::KILOLIB_PERIOD_TICKS,
            range_m: 0.10,
            contention: "argos".into(),
            frame_ms: 4.4,
            drop_probability: 0.0,
            distance_noise_mm: 0.0,
            // ARGoS delivers 4 a step, one of them always the loop function's ARK message.
            max_receptions_per_step: 3,
            speed_m_s: 0.01,
            turn_deg_s: 45.0,
            actuator_noise: 0.0,
            drift_deg_s: 0.0,
            ark_min_period_s: 1.0,
            ark_slot_s: 0.05 / 3.0,
            // Reference points in the central square 50 mm inside the walls.
            placement_margin_m: 0.05 - crate::world::ROBOT_RADIUS,
            scenarios: Vec::new(),
        }
    }
}

/// A checked scenario, ready to simulate.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// What the metrics need to know.
    pub shape: ScenarioShape,
    /// Arena, metres.
    pub width_m: f64,
    /// Arena, metres.
    pub height_m: f64,
    /// B_M.
    pub buffer_max: u16,
    /// Protocol configurations, in `shape.configs` order.
    pub protocols: Vec<ProtocolConfig>,
}

/// A checked experiment.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// The world and robot model.
    pub model: Model,
    /// The file it came from (defaults filled in), kept for the run directory's manifest.
    pub file: ExperimentFile,
    /// Scenarios.
    pub scenarios: Vec<Scenario>,
    /// Motion model.
    pub motion: MotionModel,
    /// Channel model.
    pub channel: ChannelModel,
    /// Quorum rule.
    pub rule: QuorumRule,
}

/// A field with a bad value.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigFieldError {
    /// Path of the field, e.g. `scenarios[1].robots`.
    pub field: String,
    /// What is wrong.
    pub problem: String,
}

impl core::fmt::Display for ConfigFieldError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.field, self.problem)
    }
}

impl std::error::Error for ConfigFieldError {}

fn bad<T>(field: impl Into<String>, problem: impl Into<String>) -> Result<T, ConfigFieldError> {
    Err(ConfigFieldError {
        field: field.into(),
        problem: problem.into(),
    })
}

fn check_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigFieldError> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        return bad(field, format!("{v} is outside {lo}..={hi}"));
    }
    Ok(())
}

/// The paper's three scenarios, in the authors' walls: 0.6 m for HD25 (the paper's 0.25 m^2
/// goal area is their 0.05-0.50 m), 1.1 m for LD25 and HD100 (goal area 0.05-1.00 m). For
/// [`Model::PaperText`] the side is the paper's 0.5 m or 1.0 m.
pub fn paper_scenario_for(name: &str, model: Model) -> Option<ScenarioEntry> {
    let (robots, walls, paper) = match name {
        "hd25" => (25, 0.6, 0.5),
        "ld25" => (25, 1.1, 1.0),
        "hd100" => (100, 1.1, 1.0),
        _ => return None,
    };
    let side = match model {
        Model::Authors => walls,
        Model::PaperText => paper,
    };
    Some(ScenarioEntry {
        name: name.into(),
        robots,
        width_m: side,
        height_m: None,
        buffer_max: None,
        protocols: None,
    })
}

/// The paper's scenario `name` in the default model's walls.
pub fn paper_scenario(name: &str) -> Option<ScenarioEntry> {
    paper_scenario_for(name, Model::Authors)
}

/// Names of the paper's scenarios, in the paper's order.
pub const PAPER_SCENARIOS: [&str; 3] = ["hd25", "ld25", "hd100"];

/// The paper's 21 protocol configurations for N robots.
pub fn paper_protocols(n: u16) -> Vec<ProtocolEntry> {
    let mut v = vec![ProtocolEntry {
        protocol: "an".into(),
        t_m_s: 0,
        k: 0,
        mask_when_above_k: false,
    }];
    for &t in &paper::T_M_S {
        v.push(ProtocolEntry {
            protocol: "an-t".into(),
            t_m_s: t,
            k: 0,
            mask_when_above_k: false,
        });
    }
    for k in paper::ks(n) {
        for &t in &paper::T_M_S {
            v.push(ProtocolEntry {
                protocol: "an-tk".into(),
                t_m_s: t,
                k,
                mask_when_above_k: false,
            });
        }
    }
    v
}

impl ExperimentFile {
    /// The paper's grid for the named scenarios (all three if none).
    pub fn paper(scenarios: &[String]) -> Result<ExperimentFile, ConfigFieldError> {
        let names: Vec<String> = if scenarios.is_empty() {
            PAPER_SCENARIOS.iter().map(|s| s.to_string()).collect()
        } else {
            scenarios.to_vec()
        };
        let mut file = ExperimentFile::default();
        for n in names {
            match paper_scenario(&n) {
                Some(s) => file.scenarios.push(s),
                None => {
                    return bad(
                        "--scenario",
                        format!("unknown scenario {n:?} (known: hd25, ld25, hd100)"),
                    )
                }
            }
        }
        Ok(file)
    }

    /// Parses TOML; syntax and type errors name the field, as does validation.
    pub fn from_toml(text: &str) -> Result<ExperimentFile, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// Checks every field and builds the experiment.
    pub fn resolve(&self) -> Result<Experiment, ConfigFieldError> {
        let f = self;
        let model = match f.model.as_str() {
            "authors" => Model::Authors,
            "paper-text" => Model::PaperText,
            other => {
                return bad(
                    "model",
                    format!("{other:?} is neither \"authors\" nor \"paper-text\""),
                )
            }
        };
        if f.runs == 0 {
            return bad("runs", "must be at least 1");
        }
        if f.duration_s == 0 || f.duration_s > 100_000 {
            return bad(
                "duration_s",
                format!("{} must be in 1..=100000", f.duration_s),
            );
        }
        if f.steps_per_second == 0 || f.steps_per_second > 1000 {
            return bad(
                "steps_per_second",
                format!("{} must be in 1..=1000", f.steps_per_second),
            );
        }
        let ascending = |v: &[u8]| v.windows(2).all(|w| w[0] < w[1]);
        if f.g_percents.is_empty()
            || f.g_percents.len() > crate::bank::MAX_G
            || !ascending(&f.g_percents)
            || f.g_percents.iter().any(|&g| g > 100)
        {
            return bad(
                "g_percents",
                format!(
                    "needs 1..={} strictly ascending values in 0..=100",
                    crate::bank::MAX_G
                ),
            );
        }
        if f.tau_percents.is_empty()
            || !ascending(&f.tau_percents)
            || f.tau_percents.iter().any(|&t| t > 100)
        {
            return bad("tau_percents", "needs strictly ascending values in 0..=100");
        }
        if f.min_messages == 0 {
            return bad("min_messages", "must be at least 1");
        }
        let time_base = TimeBase {
            bits: f.timeout_bits,
            shift: f.timeout_shift,
        };
        if !time_base.is_valid() {
            return bad(
                "timeout_bits",
                format!(
                    "B_t = {} must be in 1..=15 and timeout_shift = {} at most 15",
                    f.timeout_bits, f.timeout_shift
                ),
            );
        }
        if f.tx_period_ticks == 0 {
            return bad("tx_period_ticks", "must be at least 1");
        }
        check_range("range_m", f.range_m, 0.0, 10.0)?;
        let contention = match f.contention.as_str() {
            "argos" => Contention::Argos,
            "csma" => {
                check_range(
                    "frame_ms",
                    f.frame_ms,
                    0.001,
                    1000.0 / f.steps_per_second as f64,
                )?;
                Contention::Csma {
                    frame_s: f.frame_ms / 1000.0,
                }
            }
            other => {
                return bad(
                    "contention",
                    format!("{other:?} is neither \"argos\" nor \"csma\""),
                )
            }
        };
        check_range("drop_probability", f.drop_probability, 0.0, 1.0)?;
        check_range("distance_noise_mm", f.distance_noise_mm, 0.0, 1000.0)?;
        check_range("speed_m_s", f.speed_m_s, 0.0, 1.0)?;
        check_range("turn_deg_s", f.turn_deg_s, 0.0, 3600.0)?;
        check_range("actuator_noise", f.actuator_noise, 0.0, 1.0)?;
        check_range("drift_deg_s", f.drift_deg_s, 0.0, 360.0)?;
        check_range("ark_min_period_s", f.ark_min_period_s, 0.001, 3600.0)?;
        check_range("ark_slot_s", f.ark_slot_s, 0.0, 3600.0)?;
        check_range("placement_margin_m", f.placement_margin_m, 0.0, 10.0)?;
        if f.scenarios.is_empty() {
            return bad("scenarios", "at least one scenario is needed");
        }
        let mut scenarios = Vec::new();
        for (si, s) in f.scenarios.iter().enumerate() {
            let at = |field: &str| format!("scenarios[{si}].{field}");
            if s.name.is_empty()
                || !s
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return bad(
                    at("name"),
                    format!(
                        "{:?} must be non-empty ASCII letters, digits, - or _",
                        s.name
                    ),
                );
            }
            if f.scenarios[..si].iter().any(|o| o.name == s.name) {
                return bad(at("name"), format!("{:?} appears twice", s.name));
            }
            if s.robots < 2 || s.robots > MAX_ROBOTS {
                return bad(
                    at("robots"),
                    format!("{} must be in 2..={MAX_ROBOTS}", s.robots),
                );
            }
            let height = s.height_m.unwrap_or(s.width_m);
            check_range(&at("width_m"), s.width_m, 0.1, 100.0)?;
            check_range(&at("height_m"), height, 0.1, 100.0)?;
            let buffer_max = s.buffer_max.unwrap_or(s.robots - 1);
            if !SUPPORTED_BUFFER_MAX.contains(&buffer_max) {
                return bad(at("buffer_max"), format!("B_M = {buffer_max} is not one of the compiled capacities {SUPPORTED_BUFFER_MAX:?}"));
            }
            if buffer_max < f.min_messages as u16 {
                return bad(
                    at("buffer_max"),
                    format!(
                        "B_M = {buffer_max} is below min_messages = {}",
                        f.min_messages
                    ),
                );
            }
            let entries = s
                .protocols
                .clone()
                .unwrap_or_else(|| paper_protocols(s.robots));
            if entries.is_empty() {
                return bad(
                    at("protocols"),
                    "at least one protocol configuration is needed",
                );
            }
            let mut protocols = Vec::new();
            let mut configs = Vec::new();
            for (pi, p) in entries.iter().enumerate() {
                let at = |field: &str| format!("scenarios[{si}].protocols[{pi}].{field}");
                let mean = || {
                    TimeoutMean::from_seconds(p.t_m_s.min(u16::MAX as u32) as u16, time_base)
                        .filter(|_| p.t_m_s <= u16::MAX as u32)
                        .ok_or_else(|| ConfigFieldError {
                            field: at("t_m_s"),
                            problem: format!("{} s does not fit the timeout unit", p.t_m_s),
                        })
                };
                let (protocol, name) = match p.protocol.as_str() {
                    "an" => (Protocol::An, ProtocolName::An),
                    "an-t" => (Protocol::AnT { mean: mean()? }, ProtocolName::AnT),
                    "an-tk" => {
                        if p.k == 0 || p.k >= buffer_max {
                            return bad(
                                at("k"),
                                format!("{} must be in 1..B_M = {buffer_max}", p.k),
                            );
                        }
                        (
                            Protocol::AnTk {
                                mean: mean()?,
                                k: p.k as u8,
                                mask_when_above_k: p.mask_when_above_k,
                            },
                            ProtocolName::AnTk,
                        )
                    }
                    other => {
                        return bad(
                            at("protocol"),
                            format!("{other:?} is not one of \"an\", \"an-t\", \"an-tk\""),
                        )
                    }
                };
                let config = ProtocolConfig {
                    protocol,
                    time_base,
                };
                if let Err(e) = config.validate(buffer_max as u8, 15) {
                    return bad(at("protocol"), e.to_string());
                }
                let id = ConfigId {
                    protocol: name,
                    t_m_s: if name == ProtocolName::An { 0 } else { p.t_m_s },
                    k: if name == ProtocolName::AnTk { p.k } else { 0 },
                };
                if configs.contains(&id) {
                    return bad(at("protocol"), "the same configuration appears twice");
                }
                protocols.push(config);
                configs.push(id);
            }
            let shape = ScenarioShape {
                scenario: s.name.clone(),
                n: s.robots,
                min_messages: f.min_messages,
                configs,
                g_percents: f.g_percents.clone(),
                tau_percents: f.tau_percents.clone(),
                duration_s: f.duration_s,
            };
            shape.validate().map_err(|e| ConfigFieldError {
                field: at("name"),
                problem: e.to_string(),
            })?;
            scenarios.push(Scenario {
                shape,
                width_m: s.width_m,
                height_m: height,
                buffer_max,
                protocols,
            });
        }
        let base = match model {
            Model::Authors => MotionModel::authors(),
            Model::PaperText => MotionModel::pushing(),
        };
        Ok(Experiment {
            model,
            file: f.clone(),
            scenarios,
            motion: MotionModel {
                speed: f.speed_m_s,
                turn_rate: f.turn_deg_s.to_radians(),
                noise: f.actuator_noise,
                drift: f.drift_deg_s.to_radians(),
                ..base
            },
            channel: ChannelModel {
                range: f.range_m,
                contention,
                drop_probability: f.drop_probability,
                distance_noise_mm: f.distance_noise_mm,
                max_receptions_per_step: f.max_receptions_per_step,
            },
            rule: QuorumRule {
                min_messages: f.min_messages,
                count_own_state: f.count_own_state,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_grid_has_21_configs() {
        let e = ExperimentFile::paper(&[]).unwrap().resolve().unwrap();
        assert_eq!(e.scenarios.len(), 3);
        for s in &e.scenarios {
            assert_eq!(s.protocols.len(), 21);
            assert_eq!(s.shape.g_percents.len(), 13);
            assert_eq!(s.shape.tau_percents.len(), 51);
        }
        assert_eq!(e.scenarios[2].buffer_max, 99);
    }

    #[test]
    fn errors_name_the_field() {
        let text =
            "runs = 3\n[[scenarios]]\nname = \"x\"\nrobots = 25\nwidth_m = 0.5\nbuffer_max = 23\n";
        let e = ExperimentFile::from_toml(text)
            .unwrap()
            .resolve()
            .unwrap_err();
        assert_eq!(e.field, "scenarios[0].buffer_max");
        let text = "runz = 3\n";
        let e = ExperimentFile::from_toml(text).unwrap_err();
        assert!(e.contains("runz"), "{e}");
        let text = "[[scenarios]]\nname = \"x\"\nrobots = 25\nwidth_m = 0.5\n[[scenarios.protocols]]\nprotocol = \"an-tk\"\nt_m_s = 60\nk = 30\n";
        let e = ExperimentFile::from_toml(text)
            .unwrap()
            .resolve()
            .unwrap_err();
        assert_eq!(e.field, "scenarios[0].protocols[0].k");
    }
}
