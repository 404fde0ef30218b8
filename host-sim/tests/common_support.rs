// Shared helpers of the integration tests (included with `mod`, not a test target itself).
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;

use host_sim::experiment::{ExperimentFile, ProtocolEntry, ScenarioEntry};

/// A small but complete experiment: 2 scenarios, 3 protocol configurations, the paper's G and
/// tau grids, short runs.
pub fn small_experiment(runs: u32, duration_s: u32) -> ExperimentFile {
    let protocols = vec![
        ProtocolEntry {
            protocol: "an".into(),
            t_m_s: 0,
            k: 0,
            mask_when_above_k: false,
        },
        ProtocolEntry {
            protocol: "an-t".into(),
            t_m_s: 60,
            k: 0,
            mask_when_above_k: false,
        },
        ProtocolEntry {
            protocol: "an-tk".into(),
            t_m_s: 60,
            k: 5,
            mask_when_above_k: false,
        },
    ];
    let mut f = ExperimentFile {
        runs,
        duration_s,
        seed: 42,
        ..Default::default()
    };
    f.scenarios.push(ScenarioEntry {
        name: "small25".into(),
        robots: 25,
        width_m: 0.5,
        height_m: None,
        buffer_max: None,
        protocols: Some(protocols.clone()),
    });
    f.scenarios.push(ScenarioEntry {
        name: "tiny10".into(),
        robots: 10,
        width_m: 0.3,
        height_m: None,
        buffer_max: None,
        protocols: Some(protocols[..2].to_vec()),
    });
    f
}

/// Every file under `dir` (relative path -> bytes), but `manifest.json`, which records the
/// wall time.
pub fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().is_some_and(|n| n == "manifest.json") {
                continue;
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Asserts two output trees are byte-identical, naming the first difference.
pub fn assert_same_tree(a: &Path, b: &Path) {
    let (ta, tb) = (tree(a), tree(b));
    let ka: Vec<&String> = ta.keys().collect();
    let kb: Vec<&String> = tb.keys().collect();
    assert_eq!(ka, kb, "different file sets");
    for (k, v) in &ta {
        assert!(v == &tb[k], "{k} differs");
    }
}
