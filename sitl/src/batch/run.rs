//! Flying a batch (or one shard of it) on a pool of threads, writing a batch directory,
//! and merging shard directories into the whole batch.
//!
//! A batch directory holds `batch.json` ([`Manifest`]), `batch.csv`, `batch.parquet`,
//! `batch_report.json` / `.md` and the histograms; [`write_batch`] writes all of them
//! from the manifest and the rows, so that an unsharded run and a merge of its shards
//! ([`merge`]) write the same bytes.
//!
//! Parallelism: the runs are independent and share nothing but the read-only inputs; each
//! thread flies whole runs (rayon's work stealing hands the next run to whichever thread
//! is free), and nothing is written to disk or printed until every run is done, so the
//! threads never wait on a lock or on output. The caller's `on_done` (a progress bar) is
//! called once per finished run.

use std::path::{Path, PathBuf};

use balloon_flight::mission::MissionItem;
use balloon_sim::config::Config;
use rayon::prelude::*;

use super::report::{BatchReport, batch_report};
use super::shard::{self, BatchError, FailedRun, MANIFEST_FORMAT, Manifest, Shard};
use super::{BatchRow, run_one, table, working_ceiling_pa};
use crate::in_process::RunOptions;
use crate::report::ReportError;

/// Largest `--batch` (and the largest `--jobs`).
pub const MAX_RUNS: usize = 10_000;
pub const MAX_JOBS: usize = 1024;

/// A batch to fly: the inputs every run shares, the batch size, the first seed and the
/// share of it to fly.
#[derive(Debug, Clone, Copy)]
pub struct BatchSpec<'a> {
    pub base: &'a Config,
    pub items: &'a [MissionItem],
    pub name: &'a str,
    pub opts: &'a RunOptions,
    pub runs: usize,
    pub seed: u64,
    pub shard: Option<Shard>,
}

impl BatchSpec<'_> {
    /// The runs this spec flies.
    pub fn run_range(&self) -> std::ops::Range<usize> {
        self.shard.map_or(0..self.runs, |s| s.runs(self.runs))
    }

    /// The manifest of what this spec flies, before it flies (no failures yet).
    pub fn manifest(&self) -> Manifest {
        let r = self.run_range();
        Manifest {
            format: MANIFEST_FORMAT,
            mission: self.name.to_string(),
            identity: shard::identity(self.base, self.items, self.opts),
            seed: self.seed,
            runs: self.runs,
            controller: self.opts.controller.name().to_string(),
            max_time_s: self.opts.max_time_s,
            working_ceiling_pa: working_ceiling_pa(&self.base.vehicle()),
            dp_limit_pa: self.base.envelope.design_dp_limit_pa,
            burst_dp_pa: self.base.envelope.burst_dp_pa,
            shard: self.shard,
            first_run: r.start,
            end_run: r.end,
            failed: Vec::new(),
        }
    }
}

/// `--jobs`: a thread count in [1, [`MAX_JOBS`]].
pub fn check_jobs(jobs: usize) -> Result<usize, BatchError> {
    if (1..=MAX_JOBS).contains(&jobs) {
        Ok(jobs)
    } else {
        Err(BatchError(format!(
            "--jobs {jobs} is out of range: allowed [1, {MAX_JOBS}]"
        )))
    }
}

/// The CPU time the calling thread has used, s (NaN where the clock is not available).
fn thread_cpu_s() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec into the valid pointer it is given.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    f64::NAN
}

/// How the threads of [`fly`] spent their time (for the printed summary and
/// `docs/performance.md`; never written into the batch files, which stay reproducible).
#[derive(Debug, Clone, PartialEq)]
pub struct FlyTimes {
    /// CPU time each run took on its thread, s, by run (`run_range` order).
    pub run_cpu_s: Vec<f64>,
    /// CPU time spent in runs by each thread of the pool, s.
    pub thread_cpu_s: Vec<f64>,
}

impl FlyTimes {
    /// The parallel efficiency the threads would reach on cores of their own: the work
    /// over `threads x` the busiest thread's work (1 = perfectly balanced). Wall time on a
    /// shared machine also holds the time the threads waited for a core; this does not.
    pub fn balance(&self) -> f64 {
        let total: f64 = self.thread_cpu_s.iter().sum();
        let busiest = self.thread_cpu_s.iter().copied().fold(0.0, f64::max);
        total / (self.thread_cpu_s.len() as f64 * busiest)
    }
}

/// Flies the runs of `spec` on `jobs` threads; returns the manifest (with the runs the
/// autopilot refused), the rows of the flown runs, ordered by run, and the CPU times.
pub fn fly(
    spec: &BatchSpec<'_>,
    jobs: usize,
    on_done: &(dyn Fn() + Sync),
) -> Result<(Manifest, Vec<BatchRow>, FlyTimes), BatchError> {
    if spec.runs == 0 || spec.runs > MAX_RUNS {
        return Err(BatchError(format!(
            "--batch {} is out of range: allowed [1, {MAX_RUNS}]",
            spec.runs
        )));
    }
    let jobs = check_jobs(jobs)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .thread_name(|i| format!("batch-{i}"))
        .build()
        .map_err(|e| BatchError(format!("cannot start {jobs} threads: {e}")))?;
    let results: Vec<(usize, Result<BatchRow, String>, f64, usize)> = pool.install(|| {
        spec.run_range()
            .into_par_iter()
            // One run per task: a run is seconds of work, so splitting finer costs nothing
            // and lets an idle thread take the next run at once.
            .with_max_len(1)
            .map(|k| {
                let seed = shard::seed_of(spec.seed, k);
                let cpu0 = thread_cpu_s();
                let row = run_one(spec.base, spec.items, spec.name, spec.opts, k, seed)
                    .map_err(|e| e.to_string());
                let cpu_s = thread_cpu_s() - cpu0;
                on_done();
                (k, row, cpu_s, rayon::current_thread_index().unwrap_or(0))
            })
            .collect()
    });
    let mut manifest = spec.manifest();
    let mut rows = Vec::with_capacity(results.len());
    let mut times = FlyTimes {
        run_cpu_s: Vec::with_capacity(results.len()),
        thread_cpu_s: vec![0.0; jobs],
    };
    for (run, r, cpu_s, thread) in results {
        times.run_cpu_s.push(cpu_s);
        if let Some(t) = times.thread_cpu_s.get_mut(thread) {
            *t += cpu_s;
        }
        match r {
            Ok(row) => rows.push(row),
            Err(error) => manifest.failed.push(FailedRun { run, error }),
        }
    }
    Ok((manifest, rows, times))
}

/// What [`write_batch`] wrote.
#[derive(Debug, Clone)]
pub struct BatchFiles {
    pub csv: PathBuf,
    pub parquet: PathBuf,
    pub manifest: PathBuf,
    pub report_json: PathBuf,
    pub report_md: PathBuf,
    pub histograms: Vec<PathBuf>,
    pub report: BatchReport,
}

fn write_text(path: PathBuf, text: &str) -> Result<PathBuf, ReportError> {
    std::fs::write(&path, text).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    Ok(path)
}

/// Writes a batch directory: `batch.json`, `batch.csv`, `batch.parquet`,
/// `batch_report.json` / `.md` and (with `plots`) the histograms. `rows` ordered by run.
pub fn write_batch(
    dir: &Path,
    manifest: &Manifest,
    rows: &[BatchRow],
    plots: bool,
) -> Result<BatchFiles, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let report = batch_report(manifest, rows);
    Ok(BatchFiles {
        manifest: write_text(dir.join("batch.json"), &pretty(manifest))?,
        csv: super::write_csv(dir, rows)?,
        parquet: table::write_parquet(dir, rows)?,
        report_json: write_text(dir.join("batch_report.json"), &pretty(&report))?,
        report_md: write_text(dir.join("batch_report.md"), &report.markdown())?,
        histograms: if plots {
            super::write_histograms(dir, rows)?
        } else {
            Vec::new()
        },
        report,
    })
}

/// Pretty JSON with a final newline. The manifest and the report are plain data
/// (strings, numbers, options, vectors), which always serialise.
fn pretty<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default() + "\n"
}

/// Reads shard directories (`batch.json` and `batch.parquet` each) and joins them into
/// the whole batch: its manifest and all rows ordered by run. Refuses shards of different
/// batches and duplicated or missing runs ([`shard::check_merge`]).
pub fn merge(dirs: &[PathBuf]) -> Result<(Manifest, Vec<BatchRow>), BatchError> {
    let mut parts = Vec::with_capacity(dirs.len());
    let mut all_rows = Vec::new();
    for dir in dirs {
        let name = dir.display().to_string();
        let path = dir.join("batch.json");
        let text = std::fs::read_to_string(&path).map_err(|e| {
            BatchError(format!(
                "merge: cannot read {}: {e} (is {name} a batch directory?)",
                path.display()
            ))
        })?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| {
            BatchError(format!(
                "merge: {} is not a batch manifest: {e}",
                path.display()
            ))
        })?;
        let rows = table::read_parquet(dir).map_err(|e| BatchError(format!("merge: {e}")))?;
        let runs: Vec<usize> = rows.iter().map(|r| r.run).collect();
        for r in &rows {
            if r.seed != shard::seed_of(m.seed, r.run) {
                return Err(BatchError(format!(
                    "merge: {name}: run {} has seed {}, expected {} (first seed {})",
                    r.run,
                    r.seed,
                    shard::seed_of(m.seed, r.run),
                    m.seed
                )));
            }
        }
        parts.push((name, m, runs));
        all_rows.extend(rows);
    }
    let manifest = shard::check_merge(&parts)?;
    all_rows.sort_by_key(|r| r.run);
    Ok((manifest, all_rows))
}
