//! Shards of a batch and what makes two shards parts of the same batch.
//!
//! A batch of `N` runs is the runs `0..N`; run `k` flies seed `base + k` ([`seed_of`]),
//! whether the batch runs whole or in shards. `--shard I/C` (**0-based**: `I` in
//! `[0, C)`, as Slurm's `--array=0-(C-1)` and Kubernetes' `JOB_COMPLETION_INDEX` count)
//! runs the contiguous block [`Shard::runs`] of them.
//!
//! Every batch directory holds `batch.json`, its [`Manifest`]: the batch's
//! identity (a fingerprint of the configuration, the mission and the run options, plus
//! the readable fields a mismatch is reported by), which runs it holds and which failed.
//! [`check_merge`] decides whether a set of shards makes one whole batch: the same
//! batch, every run exactly once.
//!
//! Pure: the file I/O is in [`crate::batch::run`].

use std::fmt::Write as _;
use std::ops::Range;

use serde::{Deserialize, Serialize};

/// The version of `batch.json`; a merge refuses a manifest of another.
pub const MANIFEST_FORMAT: u32 = 1;

/// The seed of run `k` of a batch whose first seed is `base`.
pub fn seed_of(base: u64, k: usize) -> u64 {
    base.wrapping_add(k as u64)
}

/// One share of a batch: `index` of `count`, 0-based.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

/// A batch or merge that cannot be done, with the reason in words.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct BatchError(pub String);

impl Shard {
    /// Parses `--shard I/C` for a batch of `runs` runs: `C` in `[1, runs]`, `I` in `[0, C)`.
    pub fn parse(spec: &str, runs: usize) -> Result<Self, BatchError> {
        let bad = |why: String| BatchError(format!("--shard {spec}: {why}"));
        let (i, c) = spec
            .split_once('/')
            .ok_or_else(|| bad("expected I/C, e.g. 0/4 (0-based index I of C shards)".into()))?;
        let count: usize = c.trim().parse().map_err(|_| {
            bad(format!(
                "the shard count `{c}` is not a whole number; allowed [1, {runs}] (the --batch size)"
            ))
        })?;
        if count == 0 || count > runs {
            return Err(bad(format!(
                "the shard count {count} is out of range: allowed [1, {runs}] (the --batch size)"
            )));
        }
        let index: usize = i.trim().parse().map_err(|_| {
            bad(format!(
                "the shard index `{i}` is not a whole number; allowed [0, {}] (0-based)",
                count - 1
            ))
        })?;
        if index >= count {
            return Err(bad(format!(
                "the shard index {index} is out of range: allowed [0, {}] (0-based)",
                count - 1
            )));
        }
        Ok(Self { index, count })
    }

    /// The runs of this shard in a batch of `total`: the `index`-th of `count` contiguous
    /// blocks whose sizes differ by at most one.
    pub fn runs(&self, total: usize) -> Range<usize> {
        (self.index * total / self.count)..((self.index + 1) * total / self.count)
    }
}

/// A run that did not fly (the autopilot refused the mission), kept so that a merge can
/// tell it from a missing run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailedRun {
    pub run: usize,
    pub error: String,
}

/// `batch.json`: what batch a directory holds a part of, and which part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: u32,
    /// The mission's name (its file stem).
    pub mission: String,
    /// Fingerprint (FNV-1a, 64 bit, hex) of the configuration, the weather data, the
    /// mission items and the run options ([`identity`]).
    pub identity: String,
    /// The first seed: run `k` flies `seed + k`.
    pub seed: u64,
    /// Runs in the whole batch.
    pub runs: usize,
    pub controller: String,
    pub max_time_s: f64,
    /// The autopilot's working ceiling at rest for the nominal vehicle, Pa.
    pub working_ceiling_pa: f64,
    /// The envelope's design dp limit, Pa.
    pub dp_limit_pa: f64,
    /// The dp at which the simulated envelope bursts, Pa.
    pub burst_dp_pa: f64,
    /// This directory's share; `None` for a whole (or merged) batch.
    pub shard: Option<Shard>,
    /// The runs this directory covers (flown or failed): `first_run..end_run`.
    pub first_run: usize,
    pub end_run: usize,
    pub failed: Vec<FailedRun>,
}

impl Manifest {
    /// `I/C`, or `whole` for an unsharded batch.
    pub fn shard_name(&self) -> String {
        self.shard
            .map_or("whole".to_string(), |s| format!("{}/{}", s.index, s.count))
    }
}

/// FNV-1a over whatever is written into it: a fingerprint that is the same on every
/// machine and Rust version (std's hasher promises neither).
struct Fnv(u64);

impl std::fmt::Write for Fnv {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        for b in s.bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        Ok(())
    }
}

/// The fingerprint of a batch's inputs: the configuration (without the weather file's
/// path, which may differ between machines; its loaded data instead), the mission items
/// and the run options, each in its `Debug` form. Shards made by the same build from the
/// same inputs agree; any changed value (a config key, a mission item, `--max-time`)
/// changes it.
pub fn identity(
    cfg: &balloon_sim::config::Config,
    items: &[balloon_flight::mission::MissionItem],
    opts: &crate::in_process::RunOptions,
) -> String {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let mut c = cfg.clone();
    c.weather.file = None;
    let data = c.weather.data.take();
    // Writing into the hasher cannot fail.
    let _ = write!(h, "{c:?}|{data:?}|{items:?}|{opts:?}");
    format!("{:016x}", h.0)
}

/// Checks that `parts` (each a directory's name, manifest and the run indices of its rows)
/// make exactly one whole batch, and returns its manifest (shard `None`, all runs, the
/// failed runs of every part). Refuses: no parts; another manifest format; parts of
/// different batches (the first field that differs is named, with both values); a run
/// in two parts; runs in none.
pub fn check_merge(parts: &[(String, Manifest, Vec<usize>)]) -> Result<Manifest, BatchError> {
    let Some((first_name, first, _)) = parts.first() else {
        return Err(BatchError("merge: no batch directories given".into()));
    };
    for (name, m, _) in parts {
        if m.format != MANIFEST_FORMAT {
            return Err(BatchError(format!(
                "merge: {name}/batch.json has format {}, this build reads {MANIFEST_FORMAT}",
                m.format
            )));
        }
        let differs = [
            (
                "mission",
                m.mission != first.mission,
                format!("{} vs {}", first.mission, m.mission),
            ),
            (
                "runs (--batch)",
                m.runs != first.runs,
                format!("{} vs {}", first.runs, m.runs),
            ),
            (
                "first seed (--seed)",
                m.seed != first.seed,
                format!("{} vs {}", first.seed, m.seed),
            ),
            (
                "controller",
                m.controller != first.controller,
                format!("{} vs {}", first.controller, m.controller),
            ),
            (
                "--max-time",
                m.max_time_s != first.max_time_s,
                format!("{} vs {}", first.max_time_s, m.max_time_s),
            ),
            (
                "configuration/mission/options fingerprint",
                m.identity != first.identity,
                format!("{} vs {}", first.identity, m.identity),
            ),
        ];
        if let Some((field, _, values)) = differs.iter().find(|d| d.1) {
            return Err(BatchError(format!(
                "merge: {name} is a shard of a different batch than {first_name}: {field} {values}"
            )));
        }
    }
    let n = first.runs;
    let mut owner: Vec<Option<&str>> = vec![None; n];
    let mut failed = Vec::new();
    for (name, m, rows) in parts {
        let failed_runs = m.failed.iter().map(|f| f.run);
        for k in rows.iter().copied().chain(failed_runs) {
            if k >= n {
                return Err(BatchError(format!(
                    "merge: {name} holds run {k}, outside the batch of {n} runs"
                )));
            }
            if let Some(other) = owner[k] {
                return Err(BatchError(format!(
                    "merge: run {k} (seed {}) is in both {other} and {name} (duplicated runs: the same shard given twice, or shards of different splits)",
                    seed_of(first.seed, k)
                )));
            }
            owner[k] = Some(name);
        }
        failed.extend(m.failed.iter().cloned());
    }
    let missing: Vec<usize> = (0..n).filter(|k| owner[*k].is_none()).collect();
    if !missing.is_empty() {
        let have: Vec<String> = parts.iter().map(|p| p.1.shard_name()).collect();
        return Err(BatchError(format!(
            "merge: {} of {n} runs missing ({}); the shards given: {}",
            missing.len(),
            describe_runs(&missing),
            have.join(", ")
        )));
    }
    failed.sort_by_key(|f| f.run);
    Ok(Manifest {
        shard: None,
        first_run: 0,
        end_run: n,
        failed,
        ..first.clone()
    })
}

/// `3..5, 9` for runs 3, 4, 5, 9 (sorted), at most 8 ranges.
fn describe_runs(runs: &[usize]) -> String {
    let mut ranges: Vec<(usize, usize)> = Vec::new();
    for &k in runs {
        match ranges.last_mut() {
            Some((_, end)) if *end + 1 == k => *end = k,
            _ => ranges.push((k, k)),
        }
    }
    let shown: Vec<String> = ranges
        .iter()
        .take(8)
        .map(|(a, b)| {
            if a == b {
                format!("run {a}")
            } else {
                format!("runs {a}..={b}")
            }
        })
        .collect();
    let more = if ranges.len() > 8 { ", ..." } else { "" };
    format!("{}{more}", shown.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(shard: Option<Shard>, runs: Range<usize>) -> Manifest {
        Manifest {
            format: MANIFEST_FORMAT,
            mission: "profile_event".into(),
            identity: "0123456789abcdef".into(),
            seed: 7001,
            runs: 8,
            controller: "cascade".into(),
            max_time_s: 40_000.0,
            working_ceiling_pa: 492.0,
            dp_limit_pa: 500.0,
            burst_dp_pa: 600.0,
            shard,
            first_run: runs.start,
            end_run: runs.end,
            failed: vec![],
        }
    }

    fn parts(count: usize) -> Vec<(String, Manifest, Vec<usize>)> {
        (0..count)
            .map(|index| {
                let s = Shard { index, count };
                let r = s.runs(8);
                (
                    format!("s{index}"),
                    manifest(Some(s), r.clone()),
                    r.collect(),
                )
            })
            .collect()
    }

    #[test]
    fn shards_partition_the_runs_in_order() {
        for total in [1, 7, 20, 1000] {
            for count in 1..=total.min(13) {
                let all: Vec<usize> = (0..count)
                    .flat_map(|index| Shard { index, count }.runs(total))
                    .collect();
                assert_eq!(all, (0..total).collect::<Vec<_>>(), "{total} in {count}");
                for index in 0..count {
                    let len = Shard { index, count }.runs(total).len();
                    assert!(len == total / count || len == total / count + 1);
                }
            }
        }
    }

    #[test]
    fn the_seed_of_a_run_does_not_depend_on_the_shard() {
        let whole: Vec<u64> = (0..10).map(|k| seed_of(7001, k)).collect();
        let sharded: Vec<u64> = (0..3)
            .flat_map(|index| Shard { index, count: 3 }.runs(10))
            .map(|k| seed_of(7001, k))
            .collect();
        assert_eq!(whole, sharded);
        assert_eq!(seed_of(u64::MAX, 1), 0);
    }

    #[test]
    fn shard_specs_out_of_range_name_the_allowed_range() {
        assert_eq!(
            Shard::parse("2/4", 100).unwrap(),
            Shard { index: 2, count: 4 }
        );
        assert_eq!(
            Shard::parse(" 0 / 1 ", 1).unwrap(),
            Shard { index: 0, count: 1 }
        );
        for (spec, needle) in [
            ("4/4", "allowed [0, 3] (0-based)"),
            ("-1/4", "allowed [0, 3]"),
            ("0/0", "allowed [1, 100]"),
            ("0/101", "allowed [1, 100]"),
            ("1", "expected I/C"),
            ("a/4", "not a whole number"),
            ("1/x", "not a whole number"),
        ] {
            let e = Shard::parse(spec, 100).unwrap_err().to_string();
            assert!(e.contains(needle), "{spec}: {e}");
            assert!(e.starts_with(&format!("--shard {spec}")), "{e}");
        }
    }

    #[test]
    fn whole_shard_sets_merge_into_the_whole_batch() {
        let m = check_merge(&parts(4)).unwrap();
        assert_eq!(m, manifest(None, 0..8));
        let one = vec![("w".to_string(), manifest(None, 0..8), (0..8).collect())];
        assert_eq!(check_merge(&one).unwrap(), manifest(None, 0..8));
    }

    #[test]
    fn a_failed_run_counts_as_present_and_is_kept() {
        let mut p = parts(2);
        p[1].2.retain(|k| *k != 5);
        p[1].1.failed.push(FailedRun {
            run: 5,
            error: "refused".into(),
        });
        let m = check_merge(&p).unwrap();
        assert_eq!(m.failed.len(), 1);
        assert_eq!(m.failed[0].run, 5);
    }

    #[test]
    fn missing_and_duplicated_runs_are_refused() {
        let mut p = parts(4);
        p.remove(1);
        let e = check_merge(&p).unwrap_err().0;
        assert!(e.contains("2 of 8 runs missing (runs 2..=3)"), "{e}");
        assert!(e.contains("0/4, 2/4, 3/4"), "{e}");

        let mut p = parts(4);
        p.push(p[2].clone());
        let e = check_merge(&p).unwrap_err().0;
        assert!(e.contains("run 4 (seed 7005) is in both s2 and s2"), "{e}");

        let e = check_merge(&[]).unwrap_err().0;
        assert!(e.contains("no batch directories"), "{e}");
    }

    #[test]
    fn shards_of_different_batches_are_refused_naming_the_field() {
        type Change = fn(&mut Manifest);
        let cases: [(&str, Change); 5] = [
            ("first seed (--seed) 7001 vs 7002", |m| m.seed = 7002),
            ("runs (--batch) 8 vs 9", |m| m.runs = 9),
            ("--max-time 40000 vs 30000", |m| m.max_time_s = 30_000.0),
            ("fingerprint 0123456789abcdef vs ffff", |m| {
                m.identity = "ffff".into()
            }),
            ("mission profile_event vs profile_timed", |m| {
                m.mission = "profile_timed".into()
            }),
        ];
        for (needle, change) in cases {
            let mut p = parts(2);
            change(&mut p[1].1);
            let e = check_merge(&p).unwrap_err().0;
            assert!(
                e.contains("s1 is a shard of a different batch than s0"),
                "{e}"
            );
            assert!(e.contains(needle), "{needle}: {e}");
        }
        let mut p = parts(2);
        p[0].1.format = 99;
        assert!(check_merge(&p).unwrap_err().0.contains("format 99"));
    }

    #[test]
    fn the_identity_follows_every_input() {
        let cfg = balloon_sim::config::Config::default();
        let opts = crate::in_process::RunOptions::default();
        let items = vec![balloon_flight::mission::MissionItem::default()];
        let a = identity(&cfg, &items, &opts);
        assert_eq!(a, identity(&cfg.clone(), &items, &opts));
        let mut c2 = cfg.clone();
        c2.blower.max_flow_kgs *= 1.01;
        assert_ne!(a, identity(&c2, &items, &opts));
        let o2 = crate::in_process::RunOptions {
            max_time_s: 1.0,
            ..opts
        };
        assert_ne!(a, identity(&cfg, &items, &o2));
        assert_ne!(a, identity(&cfg, &[], &opts));
        let mut c3 = cfg.clone();
        c3.weather.file = Some("/elsewhere/sounding.txt".into());
        assert_eq!(
            a,
            identity(&c3, &items, &opts),
            "the path alone is not the data"
        );
    }
}
