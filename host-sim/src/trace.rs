//! Recording the traces of chosen robots (`--trace ROBOT_IDS`): every input their behaviour
//! received, in order, in qs-core's trace format, so that the same inputs can be replayed into
//! the firmware in simavr and into the host build of qs-core (see tests/tests/equivalence.rs).
//!
//! A file is `TraceHeader::encode()` followed by `TraceInput::encode()` records. The header
//! holds the robot's parameters (with the protocol of the scenario's first configuration: the
//! inputs do not depend on the protocol, since commitment and protocol never change motion or
//! messaging), its seed and its start tick.

use std::io::Write;
use std::path::{Path, PathBuf};

use qs_core::trace::{TraceHeader, TraceInput};

/// The traces of one run being recorded.
#[derive(Debug, Default)]
pub struct TraceRecorder {
    /// Per robot index: the position of its trace in `traces`, if traced.
    slot: Vec<Option<usize>>,
    traces: Vec<(u16, Vec<u8>)>,
}

impl TraceRecorder {
    /// Records robots `ids` (out-of-range ids are ignored) of a run of `n` robots.
    pub fn new(n: usize, ids: &[u16]) -> TraceRecorder {
        let mut slot = vec![None; n];
        let mut traces = Vec::new();
        for &id in ids {
            if let Some(s) = slot.get_mut(id as usize) {
                if s.is_none() {
                    *s = Some(traces.len());
                    traces.push((id, Vec::new()));
                }
            }
        }
        TraceRecorder { slot, traces }
    }

    /// Whether nothing is recorded.
    pub fn is_empty(&self) -> bool {
        self.traces.is_empty()
    }

    /// Starts robot `i`'s trace with its header.
    pub fn header(&mut self, i: usize, header: &TraceHeader) {
        if let Some(Some(s)) = self.slot.get(i) {
            let t = &mut self.traces[*s].1;
            t.clear();
            t.extend_from_slice(&header.encode());
        }
    }

    /// Robot `i` received `input`.
    #[inline]
    pub fn input(&mut self, i: usize, input: TraceInput) {
        if let Some(Some(s)) = self.slot.get(i) {
            let mut buf = [0u8; TraceInput::MAX_LEN];
            let len = input.encode(&mut buf);
            self.traces[*s].1.extend_from_slice(&buf[..len]);
        }
    }

    /// The recorded traces: (robot index, file bytes).
    pub fn traces(&self) -> &[(u16, Vec<u8>)] {
        &self.traces
    }

    /// Writes `dir/robot-<i>.qst` for every traced robot (each written to a temporary name and
    /// renamed, so a file is either whole or absent). Returns the paths.
    pub fn write(&self, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
        std::fs::create_dir_all(dir)?;
        let mut paths = Vec::new();
        for (id, bytes) in &self.traces {
            let path = dir.join(format!("robot-{id}.qst"));
            let tmp = dir.join(format!(".robot-{id}.qst.tmp"));
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()?;
            std::fs::rename(&tmp, &path)?;
            paths.push(path);
        }
        Ok(paths)
    }
}

/// Parses `ROBOT_IDS` as given on the command line: comma-separated indices, e.g. `0,3,17`.
pub fn parse_ids(s: &str) -> Result<Vec<u16>, String> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            p.trim()
                .parse::<u16>()
                .map_err(|_| format!("--trace: `{p}` is not a robot index (0..65535)"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids() {
        assert_eq!(parse_ids("0, 3,17"), Ok(vec![0, 3, 17]));
        assert!(parse_ids("1,x").is_err());
        assert_eq!(parse_ids(""), Ok(vec![]));
    }

    #[test]
    fn records_only_chosen_robots() {
        let mut r = TraceRecorder::new(4, &[2, 9, 2]);
        assert_eq!(r.traces().len(), 1);
        r.input(1, TraceInput::Tick { now: 5 });
        r.input(2, TraceInput::Tick { now: 6 });
        assert_eq!(r.traces()[0].1, vec![1, 6, 0, 0, 0]);
    }
}
