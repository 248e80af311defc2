//! Experiments: one training trial from a start, and the paper's fixed-start tables.
//!
//! A **trial** is an independent training run with its own seed stream: trial `k` of a seed
//! tree draws its own estimation noise ([`TrialGeometry::sample`] at index `k`), plans against
//! that estimate with the planning streams of `tree.child(k)`, and trains with the exploration
//! streams of index `k`. Rollouts count training samples only (the noise-free evaluation after
//! each iteration is not counted, as the paper counts them).
//!
//! [`fixed_starts`] runs `trials` trials per (task, start, method) and reports Table I
//! (successes out of trials) and Table II (median rollouts to the first success) of the paper.
//! Trials of one cell run in parallel (rayon); every result is bit-identical on any number of
//! threads because every random draw comes from the trial's own streams.

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::Isometry3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::gps::{GpsConfig, TrainError, TrainIteration, Trainer};
use crate::plan::{Plan, PlanConfig, PlanError, PlanRequest, plan};
use crate::scene::{TaskAssets, TrialGeometry};
use crate::seed::SeedTree;
use crate::sim::SimConfig;
use crate::task::{LoadedTask, TaskSpec};

pub mod generalize;
pub mod shard;

pub use shard::Shard;

pub use crate::gps::Method;

/// Errors of an experiment; each names the task, start and trial it happened in.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Planning failed.
    #[error("{task} from {start}, trial {trial}: planning: {source}")]
    Plan {
        /// Task name.
        task: String,
        /// Start name.
        start: String,
        /// Trial index.
        trial: u64,
        /// The planner's error.
        source: Box<PlanError>,
    },
    /// Training or the simulation failed.
    #[error("{task} from {start}, trial {trial}: {source}")]
    Train {
        /// Task name.
        task: String,
        /// Start name.
        start: String,
        /// Trial index.
        trial: u64,
        /// The trainer's error.
        source: Box<TrainError>,
    },
    /// Bad options (a start the task does not have, zero trials, ...).
    #[error("{0}")]
    BadInput(String),
    /// The run was cancelled.
    #[error("cancelled")]
    Cancelled,
}

impl ExperimentError {
    /// Whether the error is the user's input (the CLI exits 2).
    pub fn is_bad_input(&self) -> bool {
        match self {
            ExperimentError::BadInput(_) => true,
            ExperimentError::Plan { source, .. } => source.is_bad_input(),
            _ => false,
        }
    }
}

pub use crate::gps::{MP_PD_OMEGA, mp_pd_rollout};

/// Everything one trial needs that does not change between trials.
#[derive(Clone, Copy)]
pub struct TrialContext<'a> {
    /// The task's models.
    pub assets: &'a TaskAssets,
    /// The task as trained (parameters applied).
    pub spec: &'a TaskSpec,
    /// The pose errors the planner allows for (the task file's `[noise]`, whatever errors the
    /// trials are drawn with; a placement with a goal of its own, its spec's).
    pub plan_noise: &'a crate::task::NoiseSpec,
    /// Planner settings.
    pub plan_cfg: &'a PlanConfig,
    /// Policy-search settings.
    pub gps: &'a GpsConfig,
    /// Iterations at most (each one `gps.samples` rollouts).
    pub max_iterations: u64,
    /// How each trial's final controller is executed again.
    pub repeat: crate::gps::Repeat,
}

/// What one trial gives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// The method.
    pub method: Method,
    /// The start.
    pub start: String,
    /// Trial index.
    pub trial: u64,
    /// Success of the final controller's noise-free rollout.
    pub success: bool,
    /// Its true final distance to the goal (mm).
    pub final_distance_mm: f64,
    /// Its insertion depth (mm).
    pub depth_mm: f64,
    /// Training rollouts used (to the first success and the polishing after it, or all of
    /// them).
    pub rollouts: u64,
    /// Rollouts when the noise-free rollout first succeeded (0 for a method that succeeds
    /// without learning), or `None`.
    pub rollouts_to_success: Option<u64>,
    /// The iterations (empty for `mp-pd`).
    pub iterations: Vec<TrainIteration>,
    /// The estimation error of the fixed part in this trial (mm).
    pub estimate_error_mm: f64,
    /// Why training stopped before its iteration limit without success (the policy search
    /// gave out, see [`train_until_success`]; the rollouts of that last, failed iteration are
    /// not counted), or None.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
    /// The final controller's polishing and its executions with the cell perturbed (see
    /// [`crate::sim::perturb`]).
    #[serde(flatten)]
    pub kept: crate::gps::Kept,
}

impl TrialResult {
    /// Trial `trial` of `method` from `start` as a method that learns nothing reports it: its
    /// final rollout `e` (a success counts at 0 rollouts), executed again as `rep` says.
    fn unlearnt(
        (method, start, trial): (Method, &str, u64),
        e: &crate::sim::Rollout,
        estimate_error_mm: f64,
        rep: &crate::gps::Repeats,
    ) -> TrialResult {
        TrialResult {
            method,
            start: start.to_string(),
            trial,
            success: e.success,
            final_distance_mm: e.final_distance_mm,
            depth_mm: e.depth_mm,
            rollouts: 0,
            rollouts_to_success: e.success.then_some(0),
            iterations: Vec::new(),
            estimate_error_mm,
            stopped: None,
            kept: crate::gps::Kept::new(None, rep),
        }
    }
}

/// The trial's geometry and plan: trial `k`'s estimation noise, planned against the estimate
/// from `start_pose` with the planning streams of `plan_tree`.
pub fn plan_trial(
    ctx: &TrialContext<'_>,
    start_name: &str,
    start_pose: &Isometry3<f64>,
    trial_tree: &SeedTree,
    plan_tree: SeedTree,
    trial: u64,
) -> Result<(TrialGeometry, Plan), PlanError> {
    let geometry = TrialGeometry::sample(ctx.spec, &ctx.assets.robot, trial_tree, trial);
    let world = ctx
        .assets
        .world(
            ctx.spec,
            &geometry.fixed_est,
            &geometry.grasp_nominal,
            &ctx.plan_cfg.world,
        )
        .map_err(|e| PlanError::Asset(e.to_string()))?;
    let h = &ctx.spec.horizon;
    let req = PlanRequest {
        start_name: start_name.to_string(),
        start_pose: *start_pose,
        trial: geometry,
        t_traj: h.t_traj,
        t_final: h.t_final,
        dt: h.dt,
        noise: ctx.plan_noise.clone(),
    };
    let p = plan(ctx.assets, ctx.spec, &world, &req, ctx.plan_cfg, plan_tree)?;
    Ok((req.trial, p))
}

/// Train `trainer` until its noise-free rollout succeeds or `max_iterations` iterations ran;
/// `on_iteration` sees the trainer after every iteration and the iteration's row, and returns
/// false to stop early (cancellation).
/// Returns the rollouts at the first success, and why training stopped early when the policy
/// search itself gave out: an eta search that found no positive-definite Q_uu below its limit
/// ([`crate::gps::GpsError::EtaDiverged`]) or a singular dynamics fit
/// ([`crate::gps::GpsError::FitSingular`]) ends that trial as a failure at its last
/// controller, so that one ill-conditioned trial does not abort a whole experiment. Every other
/// error (the simulation refusing, bad settings) is returned.
pub fn train_until_success(
    trainer: &mut Trainer,
    max_iterations: u64,
    on_iteration: &mut dyn FnMut(&Trainer, &TrainIteration) -> bool,
) -> Result<(Option<u64>, Option<String>), TrainError> {
    use crate::gps::GpsError;
    if trainer.last_eval.as_ref().is_some_and(|e| e.success) {
        return Ok((Some(trainer.rollouts()), None));
    }
    for _ in 0..max_iterations {
        let row = match trainer.iterate() {
            Ok(row) => row,
            Err(TrainError::Gps(
                e @ (GpsError::EtaDiverged { .. } | GpsError::FitSingular { .. }),
            )) => {
                let it = trainer.iterations.len();
                return Ok((None, Some(format!("iteration {it}: {e}"))));
            }
            Err(e) => return Err(e),
        };
        let go_on = on_iteration(trainer, &row);
        if row.success {
            return Ok((Some(row.rollouts), None));
        }
        if !go_on {
            break;
        }
    }
    Ok((None, None))
}

/// The repeated executions of a trial's final controller or baseline, as `ctx.repeat` asks;
/// nothing when it asks for none.
fn repeat_trial(
    ctx: &TrialContext<'_>,
    setup: &crate::gps::TrialSetup<'_>,
    what: crate::gps::Executed<'_>,
) -> Result<crate::gps::Repeats, TrainError> {
    if ctx.repeat.executions == 0 {
        return Ok(crate::gps::Repeats {
            repeats: 0,
            successes: 0,
            final_distance_mm: Vec::new(),
        });
    }
    crate::gps::repeat_executions(setup, what, ctx.repeat)
}

/// A trial whose plan failed on its estimate of the cell: a failure, the part left at its
/// start (its distance to the true goal over the end-effector points, as a rollout measures
/// it), with the planner's reason in `stopped`.
fn unplanned_trial(
    ctx: &TrialContext<'_>,
    method: Method,
    start: &str,
    start_pose: &Isometry3<f64>,
    tree: &SeedTree,
    trial: u64,
    e: &PlanError,
) -> TrialResult {
    let geometry = TrialGeometry::sample(ctx.spec, &ctx.assets.robot, tree, trial);
    let goal = geometry.goal_true(ctx.spec);
    let final_distance_mm = ctx
        .spec
        .grasped
        .ee_points
        .iter()
        .map(|p| {
            let p = nalgebra::Point3::new(p[0], p[1], p[2]);
            ((start_pose * p) - (goal * p)).norm()
        })
        .fold(0.0, f64::max)
        * 1e3;
    TrialResult {
        method,
        start: start.to_string(),
        trial,
        success: false,
        final_distance_mm,
        depth_mm: 0.0,
        rollouts: 0,
        rollouts_to_success: None,
        iterations: Vec::new(),
        estimate_error_mm: geometry.fixed_error().0,
        stopped: Some(format!("no plan: {e}")),
        kept: crate::gps::Kept::default(),
    }
}

/// One whole trial of `method` from `start`: plan, then train to success (or run the PD
/// baseline); a trial whose plan fails on its estimate of the cell counts as a failure (see
/// [`PlanError::depends_on_trial`]). `tree` is the experiment's root; the trial uses index
/// `trial` of it.
pub fn run_trial(
    ctx: &TrialContext<'_>,
    method: Method,
    start: &str,
    tree: &SeedTree,
    trial: u64,
    cancel: &AtomicBool,
) -> Result<TrialResult, ExperimentError> {
    let spec = ctx.spec;
    let s = spec.starts.get(start).ok_or_else(|| {
        ExperimentError::BadInput(format!(
            "task '{}' has no start '{start}' (starts: {})",
            spec.name,
            spec.starts.keys().cloned().collect::<Vec<_>>().join(", ")
        ))
    })?;
    let start_pose = s.pose.to_isometry();
    let (geometry, p) = match plan_trial(ctx, start, &start_pose, tree, tree.child(trial), trial) {
        Ok(gp) => gp,
        Err(e) if e.depends_on_trial() => {
            return Ok(unplanned_trial(
                ctx,
                method,
                start,
                &start_pose,
                tree,
                trial,
                &e,
            ));
        }
        Err(source) => {
            return Err(ExperimentError::Plan {
                task: spec.name.clone(),
                start: start.to_string(),
                trial,
                source: Box::new(source),
            });
        }
    };
    let err = |source: TrainError| ExperimentError::Train {
        task: spec.name.clone(),
        start: start.to_string(),
        trial,
        source: Box::new(source),
    };
    let estimate_error_mm = geometry.fixed_error().0;
    let setup = crate::gps::TrialSetup {
        assets: ctx.assets,
        spec,
        trial: &geometry,
        start_pose: &start_pose,
        plan: &p,
        tree,
        trial_index: trial,
    };
    match method.learning() {
        None => {
            let sim_cfg =
                SimConfig::from_task(spec).map_err(|e| err(TrainError::Sim(e.to_string())))?;
            let (cell, g) = crate::gps::pd_baseline(&setup, &sim_cfg).map_err(err)?;
            let e = mp_pd_rollout(&cell, &p, &g, None)
                .map_err(|e| err(TrainError::Sim(e.to_string())))?;
            let rep = repeat_trial(ctx, &setup, crate::gps::Executed::Pd(&g)).map_err(err)?;
            Ok(TrialResult::unlearnt(
                (method, start, trial),
                &e,
                estimate_error_mm,
                &rep,
            ))
        }
        Some(m) => {
            let mut trainer = Trainer::new(&setup, m, ctx.gps.clone()).map_err(err)?;
            let (first, stopped) =
                train_until_success(&mut trainer, ctx.max_iterations, &mut |_, _| {
                    !cancel.load(Ordering::Relaxed)
                })
                .map_err(err)?;
            if first.is_none() && cancel.load(Ordering::Relaxed) {
                return Err(ExperimentError::Cancelled);
            }
            let polish = trainer
                .polish(
                    ctx.gps.polish_iterations,
                    &mut |t, k| crate::gps::rehearse(&setup, t.controller(), k),
                    &mut |_| !cancel.load(Ordering::Relaxed),
                )
                .map_err(err)?;
            if cancel.load(Ordering::Relaxed) {
                return Err(ExperimentError::Cancelled);
            }
            let e = match trainer.last_eval.clone() {
                Some(e) => e,
                None => trainer.evaluate().map_err(err)?,
            };
            let what = crate::gps::Executed::Controller(trainer.controller());
            let rep = repeat_trial(ctx, &setup, what).map_err(err)?;
            Ok(TrialResult {
                rollouts: first.unwrap_or(trainer.rollouts())
                    + polish.as_ref().map_or(0, |p| p.rollouts),
                rollouts_to_success: first,
                iterations: trainer.iterations.clone(),
                stopped,
                kept: crate::gps::Kept::new(polish, &rep),
                ..TrialResult::unlearnt((method, start, trial), &e, estimate_error_mm, &rep)
            })
        }
    }
}

/// Options of [`fixed_starts`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedStartsOptions {
    /// Starts to run from each task (default easy, hard).
    pub starts: Vec<String>,
    /// Methods (default mp-ilqg, ilqg, mp-pd: the paper's rows).
    pub methods: Vec<Method>,
    /// Trials per cell (the paper: 5).
    pub trials: u64,
    /// Iterations at most per trial (default 20, i.e. 100 rollouts at 5 samples).
    pub max_iterations: u64,
    /// How each trial's final controller is executed again (default 20 times, perturbed).
    #[serde(default)]
    pub repeat: crate::gps::Repeat,
    /// Run only this share of the trials (for a cluster; [`Shard`]), counted over every
    /// cell's trials in order; None (the default) runs them all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

impl Default for FixedStartsOptions {
    fn default() -> Self {
        FixedStartsOptions {
            starts: vec!["easy".into(), "hard".into()],
            methods: vec![Method::MpIlqg, Method::Ilqg, Method::MpPd],
            trials: 5,
            max_iterations: 20,
            repeat: crate::gps::Repeat::default(),
            shard: None,
        }
    }
}

/// One cell of the tables: a task, a start and a method over its trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedStartsCell {
    /// Task name.
    pub task: String,
    /// Start name.
    pub start: String,
    /// Method.
    pub method: Method,
    /// Trials whose final controller succeeded.
    pub successes: u64,
    /// Trials run.
    pub trials: u64,
    /// Median rollouts to the first success over the successful trials (`None` without any).
    pub median_rollouts: Option<f64>,
    /// Median rollouts over the successful trials counting polishing too (its iterations and
    /// rehearsals; `None` without any polished trial).
    #[serde(default)]
    pub median_polished_rollouts: Option<f64>,
    /// Executions again of the successful trials' controllers, perturbed.
    #[serde(default)]
    pub repeats: u64,
    /// Those that succeeded.
    #[serde(default)]
    pub repeat_successes: u64,
    /// Every trial.
    pub results: Vec<TrialResult>,
}

impl FixedStartsCell {
    /// The cell of `results` (its trials, in trial order) of `method` from `start` of `task`:
    /// successes and trials over them, and the medians and executions again over the
    /// successful ones.
    pub fn of(task: &str, start: &str, method: Method, results: Vec<TrialResult>) -> Self {
        let firsts: Vec<u64> = results
            .iter()
            .filter_map(|r| r.rollouts_to_success)
            .collect();
        let polished: Vec<u64> = results
            .iter()
            .filter(|r| r.success && r.kept.polish.is_some())
            .map(|r| r.rollouts)
            .collect();
        let ok = || results.iter().filter(|r| r.success);
        FixedStartsCell {
            task: task.to_string(),
            start: start.to_string(),
            method,
            successes: ok().count() as u64,
            trials: results.len() as u64,
            median_rollouts: median(&firsts),
            median_polished_rollouts: median(&polished),
            repeats: ok().map(|r| r.kept.repeats).sum(),
            repeat_successes: ok().map(|r| r.kept.repeat_successes).sum(),
            results,
        }
    }
}

/// The fixed-start experiment's report: the cells in (task, start, method) order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedStartsReport {
    /// The cells.
    pub cells: Vec<FixedStartsCell>,
}

/// Progress of [`fixed_starts`]: a cell has finished.
#[derive(Debug, Clone)]
pub struct CellDone<'a> {
    /// Cells finished so far.
    pub done: u64,
    /// Cells in all.
    pub total: u64,
    /// The finished cell.
    pub cell: &'a FixedStartsCell,
}

/// The median of `v` (mean of the middle two for an even count); `None` when empty.
pub fn median(v: &[u64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    let m = s.len() / 2;
    Some(if s.len() % 2 == 1 {
        s[m] as f64
    } else {
        (s[m - 1] + s[m]) as f64 / 2.0
    })
}

/// The paper's Tables I and II: `opts.trials` trials of every method from every start of
/// every task (those of `opts.shard` only, when set: every cell is reported, with the
/// shard's trials). The trials of one cell run in parallel; `on_cell` is told after each
/// cell. Trial `k` of every cell uses index `k` of `tree` (the same estimation noise for
/// every method, so the methods are compared on the same draws).
pub fn fixed_starts(
    tasks: &[(&LoadedTask, &TaskAssets)],
    plan_cfgs: &[PlanConfig],
    gps_cfgs: &[GpsConfig],
    opts: &FixedStartsOptions,
    tree: &SeedTree,
    cancel: &AtomicBool,
    on_cell: &mut dyn FnMut(CellDone<'_>),
) -> Result<FixedStartsReport, ExperimentError> {
    if opts.trials == 0 {
        return Err(ExperimentError::BadInput(
            "--trials 0: run at least one trial per cell".into(),
        ));
    }
    for (t, _) in tasks {
        for s in &opts.starts {
            if !t.spec.starts.contains_key(s) {
                return Err(ExperimentError::BadInput(format!(
                    "task '{}' has no start '{s}' (starts: {})",
                    t.spec.name,
                    t.spec.starts.keys().cloned().collect::<Vec<_>>().join(", ")
                )));
            }
        }
    }
    if let Some(s) = opts.shard
        && (s.index == 0 || s.index > s.count)
    {
        return Err(ExperimentError::BadInput(format!(
            "shard {s}: give I/N with 1 <= I <= N"
        )));
    }
    let total = (tasks.len() * opts.starts.len() * opts.methods.len()) as u64;
    let mut cells = Vec::new();
    if plan_cfgs.len() != tasks.len() || gps_cfgs.len() != tasks.len() {
        return Err(ExperimentError::BadInput(format!(
            "{} tasks need as many planner and policy-search settings (got {} and {})",
            tasks.len(),
            plan_cfgs.len(),
            gps_cfgs.len()
        )));
    }
    for (((task, assets), plan_cfg), gps) in tasks.iter().zip(plan_cfgs).zip(gps_cfgs) {
        for start in &opts.starts {
            for &method in &opts.methods {
                if cancel.load(Ordering::Relaxed) {
                    return Err(ExperimentError::Cancelled);
                }
                let ctx = TrialContext {
                    assets,
                    spec: &task.spec,
                    plan_noise: &task.spec.noise,
                    plan_cfg,
                    gps,
                    max_iterations: opts.max_iterations,
                    repeat: opts.repeat,
                };
                let first = cells.len() as u64 * opts.trials;
                let ks: Vec<u64> = (0..opts.trials)
                    .filter(|k| opts.shard.is_none_or(|s| s.takes(first + k)))
                    .collect();
                let results: Vec<TrialResult> = ks
                    .into_par_iter()
                    .map(|k| run_trial(&ctx, method, start, tree, k, cancel))
                    .collect::<Result<_, _>>()?;
                cells.push(FixedStartsCell::of(&task.spec.name, start, method, results));
                on_cell(CellDone {
                    done: cells.len() as u64,
                    total,
                    cell: cells.last().expect("just pushed"),
                });
            }
        }
    }
    Ok(FixedStartsReport { cells })
}

/// Tables I and II as text for a person: successes / trials, and the median rollouts to the
/// first success (mp-pd does not learn: "-" there), one column per task and start.
pub fn render_tables(report: &FixedStartsReport) -> String {
    let mut cols: Vec<(String, String)> = Vec::new();
    let mut methods: Vec<Method> = Vec::new();
    for c in &report.cells {
        let col = (c.task.clone(), c.start.clone());
        if !cols.contains(&col) {
            cols.push(col);
        }
        if !methods.contains(&c.method) {
            methods.push(c.method);
        }
    }
    let find = |m: Method, col: &(String, String)| {
        report
            .cells
            .iter()
            .find(|c| c.method == m && c.task == col.0 && c.start == col.1)
    };
    let header: String = cols
        .iter()
        .map(|(t, s)| format!(" {:>12}", format!("{t} {s}")))
        .collect();
    let table = |out: &mut String, title: &str, v: &dyn Fn(Method, &FixedStartsCell) -> String| {
        out.push_str(title);
        out.push_str(&format!("\n{:<10}{header}\n", "method"));
        for &m in &methods {
            out.push_str(&format!("{:<10}", m.name()));
            for col in &cols {
                let cell = find(m, col).map_or(String::new(), |c| v(m, c));
                out.push_str(&format!(" {cell:>12}"));
            }
            out.push('\n');
        }
    };
    let mut out = String::new();
    table(
        &mut out,
        "Table I: success from fixed starts (successes / trials)",
        &|_, c| format!("{}/{}", c.successes, c.trials),
    );
    if report.cells.iter().any(|c| c.repeats > 0) {
        table(
            &mut out,
            "\nRepeatability: the successful controllers executed again on a perturbed cell (successes / executions)",
            &|_, c| format!("{}/{}", c.repeat_successes, c.repeats),
        );
    }
    let rollouts = |m: Method, r: Option<f64>| match r {
        _ if m == Method::MpPd => "-".to_string(),
        Some(r) => format!("{r}"),
        None => "none".into(),
    };
    table(
        &mut out,
        "\nTable II: median rollouts to the first success (successful trials only)",
        &|m, c| rollouts(m, c.median_rollouts),
    );
    if report
        .cells
        .iter()
        .any(|c| c.median_polished_rollouts.is_some())
    {
        table(
            &mut out,
            "\nMedian rollouts with polishing: to the first success, the iterations after it and every rehearsal",
            &|m, c| rollouts(m, c.median_polished_rollouts),
        );
    }
    out
}
