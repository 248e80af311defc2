//! Shards: one share of an experiment's independent work units, for a cluster's job array.
//!
//! Shard `I` of `N` (from 1) takes the units whose position in the unsharded order is `I - 1`
//! modulo `N`, so every shard gets units of every cell and the shards take about as long.
//! Each shard writes its results to a file of its own ([`ShardFile`], named by
//! [`ShardFile::name`]) in one directory; [`merge_fixed_starts`] reads them all back and
//! assembles the report the unsharded run gives, after checking that no shard is missing,
//! doubled or run with other settings. A unit's result depends only on its own seed streams,
//! so the merged report is the unsharded one bit for bit. A generalization run's units are its
//! teachers; [`merge_generalize`] gathers them for the run that clones from them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::generalize::TeacherRecord;
use super::{FixedStartsCell, FixedStartsReport, TrialResult};

/// Shard `index` of `count` (from 1): `--shard I/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which share, from 1.
    pub index: u64,
    /// How many shares.
    pub count: u64,
}

impl Shard {
    /// `I/N` with 1 <= I <= N.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = || format!("'{s}': give I/N with 1 <= I <= N, e.g. 2/8 for the second of 8");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether unit `unit` (its position in the unsharded order, from 0) is this shard's.
    pub fn takes(self, unit: u64) -> bool {
        unit % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The document format a shard file declares.
pub const SHARD_FORMAT: &str = "fitbench-shard/2";

/// One shard's results, as `--shard I/N --out DIR` writes them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// [`SHARD_FORMAT`].
    pub format: String,
    /// Which shard.
    pub shard: Shard,
    /// What every shard of one run must share (the fitbench version, the actions run, the
    /// tasks' content hashes), compared field by field by the merge.
    pub settings: BTreeMap<String, serde_json::Value>,
    /// The root seed.
    pub seed: u64,
    /// The session the shard was recorded as.
    pub session: String,
    /// Its wall-clock time (s).
    pub wall_s: f64,
    /// What it did.
    pub work: ShardWork,
}

/// A shard's share of its experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShardWork {
    /// Of `experiment fixed-starts`.
    FixedStarts {
        /// Trials per cell of the whole run.
        trials: u64,
        /// Its cells, each with the shard's trials only.
        report: FixedStartsReport,
    },
    /// Of `experiment generalize`.
    Generalize {
        /// The whole run's units (training placements, then auxiliary ones).
        units: u64,
        /// The shard's teachers.
        teachers: Vec<TeacherRecord>,
    },
}

impl ShardWork {
    /// The experiment's name, as the command and the file name have it.
    pub fn experiment(&self) -> &'static str {
        match self {
            ShardWork::FixedStarts { .. } => "fixed-starts",
            ShardWork::Generalize { .. } => "generalize",
        }
    }

    /// The whole run's units in all, when they are not counted per cell (`generalize`), or
    /// trials per cell.
    fn size(&self) -> u64 {
        match self {
            ShardWork::FixedStarts { trials, .. } => *trials,
            ShardWork::Generalize { units, .. } => *units,
        }
    }
}

/// Why shards cannot be written or merged; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// A missing, doubled, mismatched or unreadable shard: the input is wrong (exit 2).
    #[error("{0}")]
    BadInput(String),
    /// The directory could not be written.
    #[error("{0}")]
    Io(String),
}

impl ShardFile {
    /// The file name of shard `shard` of `experiment`: `fixed-starts-shard-2-of-8.json`.
    pub fn name(experiment: &str, shard: Shard) -> String {
        format!("{experiment}-shard-{}-of-{}.json", shard.index, shard.count)
    }

    /// Write this shard into `dir` (created if missing) under [`ShardFile::name`]; returns
    /// the path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, ShardError> {
        let io = |e: &dyn std::fmt::Display| ShardError::Io(format!("{}: {e}", dir.display()));
        std::fs::create_dir_all(dir).map_err(|e| io(&e))?;
        let path = dir.join(ShardFile::name(self.work.experiment(), self.shard));
        let bytes = serde_json::to_vec(self).map_err(|e| io(&e))?;
        std::fs::write(&path, bytes)
            .map_err(|e| ShardError::Io(format!("{}: {e}", path.display())))?;
        Ok(path)
    }

    /// Every shard file in `dir` (the `*-shard-*.json` files), in name order.
    pub fn read_dir(dir: &Path) -> Result<Vec<(PathBuf, ShardFile)>, ShardError> {
        let bad =
            |e: &dyn std::fmt::Display| ShardError::BadInput(format!("{}: {e}", dir.display()));
        let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| {
                bad(&format_args!(
                    "cannot read the shard directory ({e}); give the `--out DIR` the shards were \
                     written to"
                ))
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.contains("-shard-") && n.ends_with(".json"))
            })
            .collect();
        paths.sort();
        paths
            .into_iter()
            .map(|p| {
                let text = std::fs::read_to_string(&p)
                    .map_err(|e| ShardError::BadInput(format!("{}: {e}", p.display())))?;
                let f: ShardFile = serde_json::from_str(&text).map_err(|e| {
                    ShardError::BadInput(format!(
                        "{}: not a shard file ({e}); shards are written by `--shard I/N --out DIR`",
                        p.display()
                    ))
                })?;
                if f.format != SHARD_FORMAT {
                    return Err(ShardError::BadInput(format!(
                        "{}: format '{}', this fitbench reads '{SHARD_FORMAT}'",
                        p.display(),
                        f.format
                    )));
                }
                Ok((p, f))
            })
            .collect()
    }
}

/// What merging a run's shards gives: the report, the shards' sessions (in shard order) and
/// their wall-clock time in all (s).
#[derive(Debug, Clone, PartialEq)]
pub struct Merged {
    /// The report the unsharded run gives.
    pub report: FixedStartsReport,
    /// The root seed.
    pub seed: u64,
    /// The shards' sessions, shard 1 first.
    pub sessions: Vec<String>,
    /// The shards' wall-clock times added up (s).
    pub wall_s: f64,
}

/// The shards of one run in `files` (of one directory, `dir`), shard 1 first: refused when
/// there are none, when one was run with other settings or another shard count, or when a
/// shard is there twice or missing.
fn complete<'a>(
    dir: &Path,
    files: &'a [(PathBuf, ShardFile)],
    experiment: &str,
) -> Result<Vec<&'a ShardFile>, ShardError> {
    let bad = ShardError::BadInput;
    let Some((first_path, first)) = files.first() else {
        return Err(bad(format!(
            "{} holds no shard files (such as {}): write them with `fitbench experiment {experiment} ... --shard I/N --out {}`",
            dir.display(),
            ShardFile::name(experiment, Shard { index: 1, count: 1 }),
            dir.display()
        )));
    };
    let count = first.shard.count;
    for (path, f) in files {
        if f.shard.index == 0 || f.shard.index > f.shard.count || f.work.size() == 0 {
            return Err(bad(format!(
                "{}: shard {} of {} units is not one a run writes (I from 1 to N, at least one unit); run it again",
                path.display(),
                f.shard,
                f.work.size()
            )));
        }
    }
    let mut by_index: Vec<Option<(&PathBuf, &ShardFile)>> = vec![None; count as usize];
    for (path, f) in files {
        same_run(first_path, first, path, f)?;
        let slot = &mut by_index[(f.shard.index - 1) as usize];
        if let Some((other, _)) = slot {
            return Err(bad(format!(
                "shard {} is there twice: {} and {}; remove one",
                f.shard,
                other.display(),
                path.display()
            )));
        }
        *slot = Some((path, f));
    }
    let mut shards = Vec::with_capacity(count as usize);
    for (i, slot) in by_index.into_iter().enumerate() {
        let shard = Shard {
            index: i as u64 + 1,
            count,
        };
        let Some((_, f)) = slot else {
            return Err(bad(format!(
                "shard {shard} is missing: {} not found; run it with `--shard {shard} --out {}`",
                dir.join(ShardFile::name(first.work.experiment(), shard))
                    .display(),
                dir.display()
            )));
        };
        shards.push(f);
    }
    Ok(shards)
}

/// The fixed-starts report of the shards `files` (of one directory, `dir`): refused as
/// `complete` says, and when a cell's trials are not each there once.
pub fn merge_fixed_starts(
    dir: &Path,
    files: &[(PathBuf, ShardFile)],
) -> Result<Merged, ShardError> {
    let shards = complete(dir, files, "fixed-starts")?;
    let parts: Vec<&FixedStartsReport> = shards
        .iter()
        .map(|f| match &f.work {
            ShardWork::FixedStarts { report, .. } => Ok(report),
            other => Err(not_of(dir, "fixed-starts", other)),
        })
        .collect::<Result<_, _>>()?;
    let trials = shards[0].work.size();
    let cells = parts[0]
        .cells
        .iter()
        .enumerate()
        .map(|(ci, c)| {
            let mut results: Vec<TrialResult> = parts
                .iter()
                .flat_map(|r| r.cells[ci].results.iter().cloned())
                .collect();
            if let Err(got) = sort_once_each(&mut results, |r| r.trial, trials) {
                return Err(ShardError::BadInput(format!(
                    "{}: cell {} {} {} has trials {got:?}, not 0 to {} once each",
                    dir.display(),
                    c.task,
                    c.start,
                    c.method,
                    trials - 1
                )));
            }
            Ok(FixedStartsCell::of(&c.task, &c.start, c.method, results))
        })
        .collect::<Result<_, _>>()?;
    Ok(Merged {
        report: FixedStartsReport { cells },
        seed: shards[0].seed,
        sessions: shards.iter().map(|f| f.session.clone()).collect(),
        wall_s: shards.iter().map(|f| f.wall_s).sum(),
    })
}

/// What merging a generalization run's shards gives: every teacher of the run, in unit
/// order, and what the run that clones from them needs to be the run the shards were of.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedTeachers {
    /// The teachers, unit 0 first.
    pub teachers: Vec<TeacherRecord>,
    /// The settings the shards share ([`ShardFile::settings`]).
    pub settings: BTreeMap<String, serde_json::Value>,
    /// The root seed.
    pub seed: u64,
    /// The shards' sessions, shard 1 first.
    pub sessions: Vec<String>,
    /// The shards' wall-clock times added up (s).
    pub wall_s: f64,
}

/// The teachers of a generalization run's shards `files` (of one directory, `dir`): refused
/// as `complete` says, and when a unit is not there exactly once.
pub fn merge_generalize(
    dir: &Path,
    files: &[(PathBuf, ShardFile)],
) -> Result<MergedTeachers, ShardError> {
    let shards = complete(dir, files, "generalize")?;
    let units = shards[0].work.size();
    let mut teachers: Vec<TeacherRecord> = Vec::with_capacity(units as usize);
    for f in &shards {
        match &f.work {
            ShardWork::Generalize { teachers: t, .. } => teachers.extend(t.iter().cloned()),
            other => return Err(not_of(dir, "generalize", other)),
        }
    }
    if let Err(got) = sort_once_each(&mut teachers, |t| t.unit, units) {
        return Err(ShardError::BadInput(format!(
            "{}: the shards hold teachers of units {got:?}, not 0 to {} once each; run the shards again",
            dir.display(),
            units - 1
        )));
    }
    Ok(MergedTeachers {
        teachers,
        settings: shards[0].settings.clone(),
        seed: shards[0].seed,
        sessions: shards.iter().map(|f| f.session.clone()).collect(),
        wall_s: shards.iter().map(|f| f.wall_s).sum(),
    })
}

/// Sort `items` by `key` and check that the keys are 0 to `n - 1`, once each; `Err` with the
/// keys found otherwise.
fn sort_once_each<T>(items: &mut [T], key: impl Fn(&T) -> u64, n: u64) -> Result<(), Vec<u64>> {
    items.sort_by_key(&key);
    let got: Vec<u64> = items.iter().map(key).collect();
    if got == (0..n).collect::<Vec<_>>() {
        Ok(())
    } else {
        Err(got)
    }
}

/// A shard of another experiment than the one merged.
fn not_of(dir: &Path, experiment: &str, work: &ShardWork) -> ShardError {
    ShardError::BadInput(format!(
        "{} holds {} shards, not {experiment} ones",
        dir.display(),
        work.experiment()
    ))
}

/// Refuse `f` (at `path`) unless it is a shard of the same run as `first` (at `first_path`):
/// the same experiment, shard count, settings, seed, trials and cells.
fn same_run(
    first_path: &Path,
    first: &ShardFile,
    path: &Path,
    f: &ShardFile,
) -> Result<(), ShardError> {
    let differs = |what: String| {
        Err(ShardError::BadInput(format!(
            "{} is not a shard of the same run as {}: {what}",
            path.display(),
            first_path.display()
        )))
    };
    if f.work.experiment() != first.work.experiment() {
        return differs(format!(
            "experiment {} against {}",
            f.work.experiment(),
            first.work.experiment()
        ));
    }
    if f.shard.count != first.shard.count {
        return differs(format!(
            "{} shards against {}",
            f.shard.count, first.shard.count
        ));
    }
    for key in first.settings.keys().chain(f.settings.keys()) {
        let (a, b) = (first.settings.get(key), f.settings.get(key));
        if a != b {
            let show = |v: Option<&serde_json::Value>| v.map_or("absent".into(), |v| v.to_string());
            return differs(format!("{key} {} against {}", show(b), show(a)));
        }
    }
    if (f.seed, f.work.size()) != (first.seed, first.work.size()) {
        return differs(format!(
            "seed {} and {} units against seed {} and {}",
            f.seed,
            f.work.size(),
            first.seed,
            first.work.size()
        ));
    }
    let cells = |w: &ShardWork| -> Vec<(String, String, String)> {
        match w {
            ShardWork::FixedStarts { report, .. } => report
                .cells
                .iter()
                .map(|c| (c.task.clone(), c.start.clone(), c.method.name().to_string()))
                .collect(),
            ShardWork::Generalize { .. } => Vec::new(),
        }
    };
    if cells(&f.work) != cells(&first.work) {
        return differs("other cells (tasks, starts or methods)".into());
    }
    Ok(())
}
