//! Shards: which (scenario, run) units one process of a split-up sweep simulates.
//!
//! An experiment's units are numbered in experiment order, scenario by scenario and run by run
//! (`u = scenario position x runs + run`). Shard `I` of `N` (1-based) owns the units with
//! `u mod N = I - 1`, so the N shards partition the units, each gets a share of every scenario,
//! and no two shards ever write the same run file. A run's bytes depend only on (experiment,
//! scenario, run), so which process simulated it does not show in the output.
//!
//! Under a Slurm array job the shard comes from the environment: the task's position in the
//! array, `(SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP + 1`, of
//! `SLURM_ARRAY_TASK_COUNT` tasks, so one batch script serves every task.

use core::fmt;
use core::str::FromStr;

/// Shard `index` (1-based) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1..=count.
    pub index: u32,
    /// How many shards the units are split into, >= 1.
    pub count: u32,
}

/// A shard that cannot be used, with what is wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShardError(pub String);

impl fmt::Display for ShardError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ShardError {}

impl Shard {
    /// Shard `index` of `count`, checked.
    pub fn new(index: u32, count: u32) -> Result<Shard, ShardError> {
        if count == 0 || index == 0 || index > count {
            return Err(ShardError(format!(
                "shard {index}/{count}: need 1 <= I <= N"
            )));
        }
        Ok(Shard { index, count })
    }

    /// Whether unit `unit` (experiment order) belongs to this shard.
    pub fn owns(&self, unit: u64) -> bool {
        unit % u64::from(self.count) == u64::from(self.index - 1)
    }

    /// The shard of a Slurm array task, read through `var` (`std::env::var` in the binary);
    /// `None` outside an array job.
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, ShardError> {
        let Some(id) = var("SLURM_ARRAY_TASK_ID") else {
            return Ok(None);
        };
        let num = |name: &str| -> Result<Option<u32>, ShardError> {
            match var(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<u32>()
                    .map(Some)
                    .map_err(|_| ShardError(format!("{name}={v} is not a number"))),
            }
        };
        let need = |name: &str| {
            num(name)?
                .ok_or_else(|| ShardError(format!("SLURM_ARRAY_TASK_ID is set but {name} is not")))
        };
        let id: u32 = id
            .trim()
            .parse()
            .map_err(|_| ShardError(format!("SLURM_ARRAY_TASK_ID={id} is not a number")))?;
        let min = need("SLURM_ARRAY_TASK_MIN")?;
        let count = need("SLURM_ARRAY_TASK_COUNT")?;
        let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let env = format!("SLURM_ARRAY_TASK_ID={id}, _MIN={min}, _STEP={step}, _COUNT={count}");
        if id < min || !(id - min).is_multiple_of(step) {
            return Err(ShardError(format!(
                "{env}: the task is not on the array's range; pass --shard I/N"
            )));
        }
        if let Some(max) = num("SLURM_ARRAY_TASK_MAX")? {
            // A list such as --array=1,4,9 has no position to derive the shard from.
            if max < min || (max - min) / step + 1 != count {
                return Err(ShardError(format!(
                    "{env}, _MAX={max}: the array is not one range MIN-MAX:STEP; pass --shard I/N"
                )));
            }
        }
        Shard::new((id - min) / step + 1, count)
            .map(Some)
            .map_err(|e| ShardError(format!("{env}: {e}")))
    }
}

/// The number of unit (`scenario`-th scenario of the experiment, `run`) in experiment order.
pub fn unit(scenario: usize, runs: u32, run: u32) -> u64 {
    scenario as u64 * u64::from(runs) + u64::from(run)
}

impl FromStr for Shard {
    type Err = ShardError;

    /// `I/N`, e.g. `3/8`.
    fn from_str(s: &str) -> Result<Shard, ShardError> {
        let bad = || ShardError(format!("shard {s:?}: expected I/N, e.g. 3/8"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        Shard::new(
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        )
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shards_partition_the_units() {
        for count in 1..=7u32 {
            for unit in 0..50u64 {
                let owners = (1..=count)
                    .filter(|&i| Shard::new(i, count).unwrap().owns(unit))
                    .count();
                assert_eq!(owners, 1, "unit {unit} of {count} shards");
            }
        }
    }

    #[test]
    fn parse_and_reject() {
        assert_eq!(
            "3/8".parse::<Shard>().unwrap(),
            Shard { index: 3, count: 8 }
        );
        assert_eq!(" 1 / 1 ".parse::<Shard>().unwrap().to_string(), "1/1");
        for bad in ["0/4", "5/4", "1/0", "3", "a/4", "3/b", "", "-1/4", "1/2/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn slurm_array_positions() {
        assert_eq!(Shard::from_slurm(env(&[])).unwrap(), None);
        let a = [
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "5"),
            ("SLURM_ARRAY_TASK_MAX", "8"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(
            Shard::from_slurm(env(&a)).unwrap(),
            Some(Shard { index: 3, count: 4 })
        );
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "6"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(
            Shard::from_slurm(env(&stepped)).unwrap(),
            Some(Shard { index: 3, count: 4 })
        );
        // A list, not a range.
        let list = [
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_MAX", "9"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert!(Shard::from_slurm(env(&list))
            .unwrap_err()
            .0
            .contains("--shard"));
        let missing = [("SLURM_ARRAY_TASK_ID", "4")];
        assert!(Shard::from_slurm(env(&missing))
            .unwrap_err()
            .0
            .contains("SLURM_ARRAY_TASK_MIN"));
        let garbage = [
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert!(Shard::from_slurm(env(&garbage)).is_err());
    }
}
