//! The workbench: the state of one working session and the one path by which it changes.
//!
//! Every change of state is an [`Action`] (a serde enum); [`Workbench::apply`] runs one and
//! returns its [`Outcome`] (a serde enum holding the figures that matter and references to
//! artifacts). The TUI, the script runner, replay and the CLI subcommands are fronts over this
//! one path, so they behave identically.
//!
//! ## Jobs
//!
//! Long actions run as jobs: [`Workbench::spawn`] runs the action on a worker thread against a
//! snapshot of the state and returns a [`JobHandle`] that yields [`Progress`] events and, at the
//! end, a [`FinishedJob`]; [`Workbench::finish`] then commits it. The workbench is never
//! borrowed while a job runs, so a TUI can keep rendering its state. The blocking path
//! ([`Workbench::apply`], [`Workbench::apply_with_progress`]) runs the very same function on the
//! caller's thread, so the Outcome is the same bits whichever path ran it. Cancellation is an
//! `Arc<AtomicBool>` the stage checks between units of work ([`JobCtx::check_cancel`]).
//!
//! ## Adding a capability
//!
//! A later stage plugs in as one [`Action`] variant, one arm of the private `execute` function
//! (with its [`Outcome`] variant) and one line of the command language ([`command`]).
//!
//! The workbench does no terminal I/O and writes no files: artifacts are byte buffers that the
//! session store ([`crate::session`]) writes ([`Workbench::take_artifacts`]).

mod actions;
pub mod command;
mod params;

pub use params::*;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;

use serde::{Deserialize, Serialize};

use crate::seed::SeedTree;
use crate::task::{LoadedTask, TaskError};

/// Errors of the workbench. Each names what was asked, the value, and what would fix it.
#[derive(Debug, thiserror::Error)]
pub enum WorkbenchError {
    /// A command line could not be parsed.
    #[error("line {line}: `{token}`: expected {expected}")]
    Parse {
        /// 1-based line number (1 for a single TUI prompt line).
        line: usize,
        /// The offending token (or the whole line).
        token: String,
        /// What would have been accepted there.
        expected: String,
    },
    /// `set NAME ...` with a name that is not a parameter.
    #[error("no parameter `{name}`; the parameters are: {known}")]
    UnknownParam {
        /// What was typed.
        name: String,
        /// The parameter names.
        known: String,
    },
    /// A parameter value of the wrong kind or out of range.
    #[error("parameter `{name}` = {value}: {reason}; allowed: {allowed} ({unit})")]
    BadParamValue {
        /// The parameter.
        name: String,
        /// The value as given.
        value: String,
        /// What is wrong with it.
        reason: String,
        /// The allowed range or choices.
        allowed: String,
        /// The parameter's unit.
        unit: String,
    },
    /// The task could not be loaded.
    #[error("{0}")]
    Task(#[from] TaskError),
    /// An action that needs a task ran before `task NAME`.
    #[error("`{action}` needs a task: load one first with `task NAME|PATH`")]
    NoTask {
        /// The action, as a command.
        action: String,
    },
    /// `assert` before any action had an outcome to assert on.
    #[error(
        "`assert {expr}`: there is no outcome to check yet; assert after an action such as `task` or `set`"
    )]
    NoOutcome {
        /// The expression.
        expr: String,
    },
    /// `assert FIELD ...` where the latest outcome has no such numeric or boolean field.
    #[error(
        "`assert {expr}`: the latest outcome ({kind}) has no numeric or boolean field `{field}`; it has: {fields}"
    )]
    NoSuchField {
        /// The expression.
        expr: String,
        /// The field asked for.
        field: String,
        /// The kind of the latest outcome.
        kind: String,
        /// The fields it has.
        fields: String,
    },
    /// `assert` comparing a boolean with a number, or a bare number as a condition.
    #[error("`assert {expr}`: field `{field}` is {actual}, which cannot be {wanted}")]
    TypeMismatch {
        /// The expression.
        expr: String,
        /// The field.
        field: String,
        /// Its value.
        actual: String,
        /// What the expression wanted of it.
        wanted: String,
    },
    /// `save NAME` with a name that is not a plain file name.
    #[error("artifact name `{name}`: use 1 to 64 letters, digits, `-` or `_`")]
    BadArtifactName {
        /// The name given.
        name: String,
    },
    /// The job was cancelled before it finished; the state is unchanged.
    #[error("`{action}` was cancelled; nothing changed")]
    Cancelled {
        /// The action, as a command.
        action: String,
    },
    /// A finished job was started from a state that has changed since (another action ran).
    #[error(
        "`{action}` finished on an outdated state (another action ran meanwhile); run it again"
    )]
    StaleJob {
        /// The action, as a command.
        action: String,
    },
    /// The worker thread of a job died without an outcome (a bug, reported rather than hidden).
    #[error("the job `{action}` failed without an outcome: {reason}")]
    JobFailed {
        /// The action, as a command.
        action: String,
        /// What is known.
        reason: String,
    },
    /// An outcome or artifact could not be serialised (a bug).
    #[error("cannot serialise {what}: {reason}")]
    Serialize {
        /// What was being serialised.
        what: String,
        /// The serialiser's message.
        reason: String,
    },
    /// A pipeline stage refused (no plan found, a start in collision, ...).
    #[error("{action}: {reason}")]
    Stage {
        /// The action, as a command.
        action: String,
        /// The stage's message (it names what to change).
        reason: String,
        /// Whether it is the input's fault (exit code 2) rather than a failure of the method.
        bad_input: bool,
    },
}

impl From<crate::scene::AssetError> for WorkbenchError {
    fn from(e: crate::scene::AssetError) -> Self {
        WorkbenchError::Stage {
            action: "task".into(),
            reason: e.to_string(),
            bad_input: true,
        }
    }
}

impl WorkbenchError {
    /// True when the error is the user's input (exit code 2); false for cancellations and bugs.
    pub fn is_bad_input(&self) -> bool {
        !matches!(
            self,
            WorkbenchError::Cancelled { .. }
                | WorkbenchError::StaleJob { .. }
                | WorkbenchError::JobFailed { .. }
                | WorkbenchError::Serialize { .. }
                | WorkbenchError::Stage {
                    bad_input: false,
                    ..
                }
        )
    }
}

/// A comparison operator of `assert FIELD OP VALUE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CmpOp {
    /// `==`
    #[serde(rename = "==")]
    Eq,
    /// `!=`
    #[serde(rename = "!=")]
    Ne,
    /// `<`
    #[serde(rename = "<")]
    Lt,
    /// `<=`
    #[serde(rename = "<=")]
    Le,
    /// `>`
    #[serde(rename = ">")]
    Gt,
    /// `>=`
    #[serde(rename = ">=")]
    Ge,
}

impl CmpOp {
    /// The operator's symbol.
    pub fn symbol(self) -> &'static str {
        match self {
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
        }
    }

    /// Every operator, two-character ones first (the order the parser tries them).
    pub const ALL: [CmpOp; 6] = [
        CmpOp::Eq,
        CmpOp::Ne,
        CmpOp::Le,
        CmpOp::Ge,
        CmpOp::Lt,
        CmpOp::Gt,
    ];
}

/// A literal on the right of an `assert` comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Literal {
    /// `true` or `false`.
    Bool(bool),
    /// A number.
    Number(f64),
}

impl std::fmt::Display for Literal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Literal::Bool(b) => write!(f, "{b}"),
            Literal::Number(x) => write!(f, "{x}"),
        }
    }
}

/// `assert FIELD` (a boolean field that must be true) or `assert FIELD OP VALUE`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AssertExpr {
    /// Dotted path of a field of the latest outcome (`final_distance_mm`, `params.kp`).
    pub field: String,
    /// The comparison; `None` means the field is a boolean that must be true.
    pub cmp: Option<(CmpOp, Literal)>,
}

impl std::fmt::Display for AssertExpr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.cmp {
            None => f.write_str(&self.field),
            Some((op, v)) => write!(f, "{} {} {}", self.field, op.symbol(), v),
        }
    }
}

/// What `experiment fixed-starts` runs: the paper's Tables I and II.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixedStartsJob {
    /// Tasks (built-in names or paths).
    pub tasks: Vec<String>,
    /// Methods.
    pub methods: Vec<params::Method>,
    /// Trials per cell.
    pub trials: u64,
    /// Iterations at most per trial.
    pub iterations: u64,
    /// Only this share of the trials, for a cluster (`shard=I/N`); absent: all of them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<crate::experiment::Shard>,
}

/// What `generalize` runs: the paper's Table III on the current task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralizeJob {
    /// Training placements.
    pub train: u64,
    /// Test placements.
    pub test: u64,
    /// `attention`, `mlp` or `both`.
    pub policy: String,
    /// Where the operator cancelled it: the training placements (indices) whose teachers
    /// had finished and were kept, so that a replay trains exactly those; absent for a run
    /// that went to its end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kept_teachers: Option<Vec<u64>>,
    /// Only this share of the teachers, for a cluster (`shard=I/N`); no network.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<crate::experiment::Shard>,
    /// The directory of the run's shard files (`teachers=DIR`): clone from their teachers
    /// instead of training any (what `fitbench merge` runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teachers: Option<String>,
}

impl GeneralizeJob {
    /// The whole run of `train` and `test` placements with `policy`.
    pub fn new(train: u64, test: u64, policy: String) -> GeneralizeJob {
        GeneralizeJob {
            train,
            test,
            policy,
            kept_teachers: None,
            shard: None,
            teachers: None,
        }
    }
}

/// Every change of workbench state, and every query whose answer belongs in the session log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "snake_case")]
pub enum Action {
    /// `task NAME|PATH`: load and validate a task (built-in name or path to a task.toml).
    /// Resets the start, and sets kp, kd, t_traj, t_final and the noise from the task file.
    LoadTask {
        /// Built-in name or path.
        task: String,
    },
    /// `start NAME`: choose one of the task's named starts.
    SetStart {
        /// The start's name.
        start: String,
    },
    /// `set PARAM VALUE`: change a parameter.
    SetParam {
        /// Parameter name (see [`PARAMS`]).
        name: String,
        /// The new value.
        value: ParamValue,
    },
    /// `assert EXPR`: check a field of the latest outcome.
    Assert {
        /// The expression.
        expr: AssertExpr,
    },
    /// `save [NAME]`: write the current parameters and task as an artifact.
    SaveArtifact {
        /// Artifact name without extension (default `save-NNN`).
        name: Option<String>,
    },
    /// `plan`: plan from the chosen start (easy if none) to the goal against an estimate of
    /// the fixed part drawn for trial 0 of the seed, and make the reference the controllers track.
    Plan,
    /// `ilqg N`: run N iterations of iLQG policy search from the current plan (the method,
    /// samples per iteration, KL step and alpha from the parameters); continues the same
    /// training until the task, start, a parameter or the plan changes.
    Ilqg {
        /// Iterations to run.
        n: u64,
        /// Where the operator cancelled it (the job's stop point, counted from 0), so that a
        /// replay keeps exactly the iterations it finished; absent for a job that ran to its end.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cancelled_at: Option<u64>,
    },
    /// `train [METHOD] [N]`: train from scratch on the current plan (planning first when
    /// there is none) until the noise-free rollout succeeds or N iterations ran; `mp-pd` runs
    /// the 1 kHz PD baseline once. The training can be continued with `ilqg N`.
    Train {
        /// The method (default: the `method` parameter).
        #[serde(default)]
        method: Option<params::Method>,
        /// Iterations at most (default: the `max_iterations` parameter).
        #[serde(default)]
        iterations: Option<u64>,
        /// Where the operator cancelled it, as for `ilqg`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cancelled_at: Option<u64>,
    },
    /// `eval`: the noise-free rollout of the current controller (the method's first
    /// controller when nothing was trained yet).
    Eval,
    /// `experiment fixed-starts ...`: the paper's Tables I and II.
    FixedStarts(FixedStartsJob),
    /// `generalize train=N test=N policy=P`: the paper's Table III on the current task.
    Generalize(GeneralizeJob),
    /// `help`: the commands and parameters.
    Help,
}

impl std::fmt::Display for Action {
    /// The action as a line of the command language.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Action::LoadTask { task } => write!(f, "task {task}"),
            Action::SetStart { start } => write!(f, "start {start}"),
            Action::SetParam { name, value } => write!(f, "set {name} {value}"),
            Action::Assert { expr } => write!(f, "assert {expr}"),
            Action::SaveArtifact { name: None } => f.write_str("save"),
            Action::SaveArtifact { name: Some(n) } => write!(f, "save {n}"),
            Action::Plan => f.write_str("plan"),
            Action::Ilqg { n, cancelled_at } => {
                write!(f, "ilqg {n}")?;
                cancelled_note(f, *cancelled_at)
            }
            Action::Train {
                method,
                iterations,
                cancelled_at,
            } => {
                f.write_str("train")?;
                if let Some(m) = method {
                    write!(f, " {m}")?;
                }
                if let Some(n) = iterations {
                    write!(f, " {n}")?;
                }
                cancelled_note(f, *cancelled_at)
            }
            Action::Eval => f.write_str("eval"),
            Action::FixedStarts(FixedStartsJob {
                tasks,
                methods,
                trials,
                iterations,
                shard,
            }) => {
                write!(
                    f,
                    "experiment fixed-starts tasks={} methods={} trials={trials} iterations={iterations}",
                    tasks.join(","),
                    methods
                        .iter()
                        .map(|m| m.name())
                        .collect::<Vec<_>>()
                        .join(",")
                )?;
                match shard {
                    Some(s) => write!(f, " shard={s}"),
                    None => Ok(()),
                }
            }
            Action::Generalize(GeneralizeJob {
                train,
                test,
                policy,
                kept_teachers,
                shard,
                teachers,
            }) => {
                write!(f, "generalize train={train} test={test} policy={policy}")?;
                if let Some(s) = shard {
                    write!(f, " shard={s}")?;
                }
                if let Some(d) = teachers {
                    write!(f, " teachers={d}")?;
                }
                match kept_teachers {
                    Some(_) => f.write_str(" (cancelled)"),
                    None => Ok(()),
                }
            }
            Action::Help => f.write_str("help"),
        }
    }
}

/// ` (cancelled)` after an action the operator cancelled (not part of the command language:
/// such an action comes only from a session's log).
fn cancelled_note(f: &mut std::fmt::Formatter<'_>, at: Option<u64>) -> std::fmt::Result {
    match at {
        Some(_) => f.write_str(" (cancelled)"),
        None => Ok(()),
    }
}

impl Action {
    /// `ilqg N`.
    pub fn ilqg(n: u64) -> Action {
        Action::Ilqg {
            n,
            cancelled_at: None,
        }
    }

    /// `train [METHOD] [N]`.
    pub fn train(method: Option<params::Method>, iterations: Option<u64>) -> Action {
        Action::Train {
            method,
            iterations,
            cancelled_at: None,
        }
    }

    /// `generalize train=N test=N policy=P`.
    pub fn generalize(train: u64, test: u64, policy: String) -> Action {
        Action::Generalize(GeneralizeJob::new(train, test, policy))
    }

    /// This action as cancelled at the job's stop point `at` (`ilqg` and `train`, the actions
    /// that keep what they finished at a stop point; any other is returned as it is).
    fn cancelled_at(self, at: u64) -> Action {
        match self {
            Action::Ilqg { n, .. } => Action::Ilqg {
                n,
                cancelled_at: Some(at),
            },
            Action::Train {
                method, iterations, ..
            } => Action::Train {
                method,
                iterations,
                cancelled_at: Some(at),
            },
            other => other,
        }
    }
}

/// What `task` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskLoaded {
    /// The task's name (from the file).
    pub name: String,
    /// Where it came from (`tasks/peg/task.toml (built in)` or the path).
    pub origin: String,
    /// Content hash of the task file and every file it names (16 hex digits).
    pub content_hash: String,
    /// The task's named starts.
    pub starts: Vec<String>,
    /// Horizon T = t_traj + t_final (control steps).
    pub horizon: u64,
    /// Control period (s).
    pub dt: f64,
    /// Success threshold (mm).
    pub success_mm: f64,
    /// The parameters after loading (kp, kd, horizon and noise come from the task).
    pub params: Params,
}

/// What `plan` reports (no timings: they are not reproducible, and outcomes replay bit for bit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Planned {
    /// The start planned from.
    pub start: String,
    /// Joint-space length of the planned path (rad).
    pub path_length_rad: f64,
    /// Waypoints of the path.
    pub waypoints: u64,
    /// RRT-Connect iterations (0 when the direct edge was free).
    pub rrt_iterations: u64,
    /// Shortcuts taken.
    pub shortcuts: u64,
    /// Length of the straight disassembly stretch (mm).
    pub disassembly_mm: f64,
    /// Its direction in the world (unit).
    pub disassembly_direction: [f64; 3],
    /// Where the direction came from.
    pub disassembly_source: String,
    /// Reference points along the path.
    pub t_traj: u64,
    /// Reference points on the goal.
    pub t_final: u64,
    /// First reference index on the insertion stretch.
    pub insertion_start: u64,
    /// Smallest clearance over the free-space reference points (mm).
    pub min_clearance_mm: f64,
    /// Fixed-part estimation error of this trial (mm).
    pub estimate_error_mm: f64,
    /// Distance between the planned goal and the taught goal at the end-effector points (mm):
    /// the offset the plan absorbed.
    pub taught_offset_mm: f64,
    /// The artifact holding the reference (`plan-NNN.json`).
    pub artifact: String,
}

/// What `ilqg N` reports (no timings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trained {
    /// The method.
    pub method: String,
    /// The iterations this action ran.
    pub iterations: Vec<crate::gps::TrainIteration>,
    /// Iterations of this training so far.
    pub total_iterations: u64,
    /// Training rollouts so far.
    pub rollouts: u64,
    /// Success of the latest controller's noise-free rollout.
    pub success: bool,
    /// Its true distance to the goal at t = T (mm).
    pub final_distance_mm: f64,
    /// Its insertion depth (mm).
    pub depth_mm: f64,
    /// Rollouts when the noise-free rollout first succeeded in this training (`train`; 0
    /// for a method that succeeds without learning), if it did.
    #[serde(default)]
    pub rollouts_to_success: Option<u64>,
    /// The latest iteration's curves over time (cost and distance per step), so a replay
    /// plots them without recomputing; absent when nothing was learnt (`mp-pd`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curves: Option<TrainCurves>,
    /// The final controller's polishing and its executions again on a perturbed cell
    /// (`repeats`, `perturb`; `train` only: empty for `ilqg N`).
    #[serde(flatten)]
    pub kept: crate::gps::Kept,
    /// True when the operator cancelled the job: the iterations it finished are kept (and can
    /// be continued with `ilqg N`), what it had not reached (polishing, executions again) is not.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cancelled: bool,
    /// Why `train` ended before a success and its iteration limit when the policy search gave
    /// out (no positive-definite Q_uu below the eta limit, a singular dynamics fit): the
    /// training failed at its last controller, as a trial of the experiments does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
}

/// What `eval` reports: the noise-free rollout of the current controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluated {
    /// The method whose controller it is.
    pub method: String,
    /// Iterations the controller has been trained for.
    pub iterations: u64,
    /// Success (within the task's success distance of the true goal at t = T).
    pub success: bool,
    /// True distance to the goal at t = T (mm).
    pub final_distance_mm: f64,
    /// Insertion depth at t = T (mm).
    pub depth_mm: f64,
    /// True distance to the goal at every step (mm).
    pub distance_mm: Vec<f64>,
    /// Most contact points on the grasped part during the rollout.
    pub max_contacts: u64,
}

/// What `start` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartSet {
    /// The start's name.
    pub name: String,
    /// Its description.
    pub description: String,
    /// Grasped part position at t = 0 (m).
    pub xyz: [f64; 3],
    /// Grasped part roll, pitch, yaw at t = 0 (rad).
    pub rpy: [f64; 3],
}

/// What `set` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamSet {
    /// The parameter.
    pub name: String,
    /// Its unit.
    pub unit: String,
    /// The value before.
    pub old: ParamValue,
    /// The value now.
    pub new: ParamValue,
}

/// What `assert` reports (a failed assertion is an outcome, not an error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AssertionOutcome {
    /// The expression as a command.
    pub expr: String,
    /// The kind of outcome it looked at.
    pub of: String,
    /// The field's value.
    pub actual: serde_json::Value,
    /// Whether it held.
    pub passed: bool,
}

/// What `save` reports: a reference to the artifact the session store writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Saved {
    /// File name under the session's `artifacts/`.
    pub artifact: String,
    /// Its size (bytes).
    pub bytes: u64,
    /// FNV-1a 64 hash of its bytes (16 hex digits).
    pub hash: String,
}

/// One command of the language, for `help`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandHelp {
    /// `set PARAM VALUE`.
    pub usage: String,
    /// What it does.
    pub doc: String,
}

/// One parameter, for `help`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamHelp {
    /// Name.
    pub name: String,
    /// Unit.
    pub unit: String,
    /// Allowed range or choices.
    pub range: String,
    /// Default.
    pub default: ParamValue,
    /// Current value.
    pub value: ParamValue,
    /// Meaning.
    pub doc: String,
}

/// What `help` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HelpOutcome {
    /// The commands.
    pub commands: Vec<CommandHelp>,
    /// The parameters with their current values.
    pub params: Vec<ParamHelp>,
}

impl HelpOutcome {
    /// The help as plain text lines (commands with their arguments, then the parameter table),
    /// for the script runner and the TUI.
    pub fn render(&self) -> String {
        let mut out = String::from("commands:\n");
        let w = self
            .commands
            .iter()
            .map(|c| c.usage.len())
            .max()
            .unwrap_or(0);
        for c in &self.commands {
            out += &format!("  {:w$}  {}\n", c.usage, c.doc);
        }
        out += "parameters (set NAME VALUE):\n";
        let nw = self.params.iter().map(|p| p.name.len()).max().unwrap_or(0);
        for p in &self.params {
            out += &format!(
                "  {:nw$}  = {:<10} {:<9} range {}, default {}: {}\n",
                p.name,
                p.value.to_string(),
                p.unit,
                p.range,
                p.default,
                p.doc
            );
        }
        out
    }
}

/// The result of an action: the figures that matter and references to artifacts. No
/// wall-clock figures live here (timings are recorded next to it), so outcomes of a replay
/// compare bit for bit; the exception is [`Outcome::Generalized`]'s `timings`, which the
/// replay leaves out of the comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Outcome {
    /// `task`.
    TaskLoaded(TaskLoaded),
    /// `start`.
    StartSet(StartSet),
    /// `set`.
    ParamSet(ParamSet),
    /// `assert`.
    Assertion(AssertionOutcome),
    /// `save`.
    Saved(Saved),
    /// `plan`.
    Planned(Planned),
    /// `ilqg N`, `train`.
    Trained(Trained),
    /// `eval`.
    Evaluated(Evaluated),
    /// `experiment fixed-starts`.
    FixedStarts(crate::experiment::FixedStartsReport),
    /// `generalize`.
    Generalized(crate::experiment::generalize::GeneralizeReport),
    /// `help`.
    Help(HelpOutcome),
}

impl Outcome {
    /// The kind's name as it appears in JSON (`task_loaded`).
    pub fn kind(&self) -> &'static str {
        match self {
            Outcome::TaskLoaded(_) => "task_loaded",
            Outcome::StartSet(_) => "start_set",
            Outcome::ParamSet(_) => "param_set",
            Outcome::Assertion(_) => "assertion",
            Outcome::Saved(_) => "saved",
            Outcome::Planned(_) => "planned",
            Outcome::Trained(_) => "trained",
            Outcome::Evaluated(_) => "evaluated",
            Outcome::FixedStarts(_) => "fixed_starts",
            Outcome::Generalized(_) => "generalized",
            Outcome::Help(_) => "help",
        }
    }

    /// True for outcomes later `assert`s look at (everything except `assert` and `help`).
    pub fn is_subject(&self) -> bool {
        !matches!(self, Outcome::Assertion(_) | Outcome::Help(_))
    }

    /// A failed assertion?
    pub fn is_failed_assertion(&self) -> bool {
        matches!(self, Outcome::Assertion(a) if !a.passed)
    }

    /// The numeric and boolean fields by dotted path (`params.kp`, `starts[0]` is skipped as
    /// a string), in order; what `assert` can check.
    pub fn scalar_fields(&self) -> Vec<(String, serde_json::Value)> {
        let mut out = Vec::new();
        if let Ok(v) = serde_json::to_value(self) {
            collect_scalars("", &v, &mut out);
        }
        out
    }

    /// One line for reports (`kp: 50 -> 60`).
    pub fn summary(&self) -> String {
        match self {
            Outcome::TaskLoaded(t) => format!(
                "task {} ({}), hash {}, starts {}, T = {} steps",
                t.name,
                t.origin,
                t.content_hash,
                t.starts.join("/"),
                t.horizon
            ),
            Outcome::StartSet(s) => format!(
                "start {} at [{:.4}, {:.4}, {:.4}] m",
                s.name, s.xyz[0], s.xyz[1], s.xyz[2]
            ),
            Outcome::ParamSet(p) => format!("{}: {} -> {} {}", p.name, p.old, p.new, p.unit),
            Outcome::Assertion(a) => format!(
                "{} ({} = {})",
                if a.passed { "passed" } else { "FAILED" },
                a.expr,
                a.actual
            ),
            Outcome::Saved(s) => format!("saved artifacts/{} ({} bytes)", s.artifact, s.bytes),
            Outcome::Planned(p) => format!(
                "plan from {}: {:.3} rad, {} waypoints, {} RRT iterations; disassembly {:.1} mm along {}; reference T = {} + {}",
                p.start,
                p.path_length_rad,
                p.waypoints,
                p.rrt_iterations,
                p.disassembly_mm,
                p.disassembly_source,
                p.t_traj,
                p.t_final
            ),
            Outcome::Trained(t) => {
                let mut s = format!(
                    "{}{} iteration{} of {} ({} in all, {} rollouts): cost {:.4}, final distance {:.2} mm, depth {:.1} mm, {}",
                    if t.cancelled { "cancelled after " } else { "" },
                    t.iterations.len(),
                    if t.iterations.len() == 1 { "" } else { "s" },
                    t.method,
                    t.total_iterations,
                    t.rollouts,
                    t.iterations.last().map_or(f64::NAN, |i| i.cost),
                    t.final_distance_mm,
                    t.depth_mm,
                    if t.success { "SUCCESS" } else { "not yet" }
                );
                if let Some(p) = &t.kept.polish {
                    s += &format!(
                        "; polished {} iterations on, kept the controller after {} iterations (rehearsed {}/{})",
                        p.iterations, p.kept_iterations, p.rehearsal_successes, p.rehearsals
                    );
                }
                if t.kept.repeats > 0 {
                    let k = &t.kept;
                    s += &format!("; executed again {}/{}", k.repeat_successes, k.repeats);
                }
                if t.cancelled {
                    s += "; kept (`ilqg N` continues it)";
                }
                if let Some(why) = &t.stopped {
                    s += &format!("; stopped at {why}");
                }
                s
            }
            Outcome::Evaluated(e) => format!(
                "{} after {} iteration{}: final distance {:.2} mm, depth {:.1} mm, {}",
                e.method,
                e.iterations,
                if e.iterations == 1 { "" } else { "s" },
                e.final_distance_mm,
                e.depth_mm,
                if e.success { "SUCCESS" } else { "no success" }
            ),
            Outcome::FixedStarts(r) => {
                let ok: u64 = r.cells.iter().map(|c| c.successes).sum();
                let n: u64 = r.cells.iter().map(|c| c.trials).sum();
                format!("{} cells, {ok}/{n} trials succeeded", r.cells.len())
            }
            Outcome::Generalized(r) if r.cancelled.is_some() => format!(
                "cancelled after {} training teacher{} ({} succeeded, their noisy rollouts {}/{}); no network trained",
                r.teacher.total,
                if r.teacher.total == 1 { "" } else { "s" },
                r.teacher.successes,
                r.teacher_rollouts.successes,
                r.teacher_rollouts.total
            ),
            Outcome::Generalized(r) => r
                .results
                .iter()
                .map(|p| {
                    format!(
                        "{}: train {}/{}, test {}/{}",
                        p.policy, p.train.successes, p.train.total, p.test.successes, p.test.total
                    )
                })
                .collect::<Vec<_>>()
                .join("; "),
            Outcome::Help(h) => format!(
                "{} commands, {} parameters",
                h.commands.len(),
                h.params.len()
            ),
        }
    }
}

fn collect_scalars(
    prefix: &str,
    v: &serde_json::Value,
    out: &mut Vec<(String, serde_json::Value)>,
) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                if prefix.is_empty() && k == "kind" {
                    continue;
                }
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                collect_scalars(&p, x, out);
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                collect_scalars(&format!("{prefix}[{i}]"), x, out);
            }
        }
        serde_json::Value::Number(_) | serde_json::Value::Bool(_) => {
            out.push((prefix.to_string(), v.clone()))
        }
        _ => {}
    }
}

/// A progress event of a running action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// What is being done (`load`, `hash`, `plan`, `ilqg`, `train`, `dagger`, ...).
    pub phase: String,
    /// Units done.
    pub done: u64,
    /// Units in all.
    pub total: u64,
    /// A line for people.
    pub message: String,
    /// The training so far, after each iteration of `ilqg` and `train` (so a front can draw
    /// it while the job runs; the state has it only once the job is over).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train: Option<Box<TrainSnapshot>>,
    /// The placements of a `generalize` run so far, when they changed (drawn, teachers
    /// trained), so a front can draw the map while the run goes on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<Box<crate::experiment::generalize::GeneralizeMap>>,
}

/// The curves over time of a training's latest iteration, one value per time step: what a
/// front plots next to the cost per iteration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrainCurves {
    /// The cost of each step averaged over the latest iteration's noisy samples (the cost the
    /// iteration optimised; its sum is the iteration's `cost`).
    #[serde(default)]
    pub cost_per_step: Vec<f64>,
    /// The cost of each step of the latest noise-free rollout (the new controller's).
    #[serde(default)]
    pub eval_cost_per_step: Vec<f64>,
    /// True distance to the goal (mm) at every step of the latest noise-free rollout.
    #[serde(default)]
    pub eval_distance_mm: Vec<f64>,
    /// The same for each noisy sample of the latest iteration.
    #[serde(default)]
    pub samples_distance_mm: Vec<Vec<f64>>,
}

impl TrainCurves {
    /// The curves of `t`'s latest iteration (empty before the first one).
    pub fn of(t: &crate::gps::Trainer) -> TrainCurves {
        TrainCurves {
            cost_per_step: t.last_samples_cost.clone(),
            eval_cost_per_step: t
                .last_eval
                .as_ref()
                .map(|e| t.step_costs(e))
                .unwrap_or_default(),
            eval_distance_mm: t
                .last_eval
                .as_ref()
                .map(|e| e.distance_mm.clone())
                .unwrap_or_default(),
            samples_distance_mm: t.last_samples_distance_mm.clone(),
        }
    }
}

/// A training job's progress as a front draws it: a copy of the trainer's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSnapshot {
    /// Every iteration of the training so far.
    pub iterations: Vec<crate::gps::TrainIteration>,
    /// The latest iteration's curves over time.
    #[serde(flatten)]
    pub curves: TrainCurves,
}

impl TrainSnapshot {
    /// The figures of `t`.
    pub fn of(t: &crate::gps::Trainer) -> TrainSnapshot {
        TrainSnapshot {
            iterations: t.iterations.clone(),
            curves: TrainCurves::of(t),
        }
    }
}

/// What a stage gets from the job running it: a progress sink and the cancellation token.
pub struct JobCtx<'a> {
    progress: &'a mut dyn FnMut(&Progress),
    cancel: &'a AtomicBool,
    action: String,
    /// The stop point a recorded cancellation names (replay stops there too).
    stop_at: Option<u64>,
    /// Stop points passed so far.
    points: u64,
    /// The stop point where the job stopped, once it has.
    stopped_at: Option<u64>,
}

impl<'a> JobCtx<'a> {
    /// A context from its parts. Public for the tests in tests/it only (jobs build theirs
    /// themselves).
    #[doc(hidden)]
    pub fn new(
        progress: &'a mut dyn FnMut(&Progress),
        cancel: &'a AtomicBool,
        action: String,
    ) -> JobCtx<'a> {
        JobCtx {
            progress,
            cancel,
            action,
            stop_at: None,
            points: 0,
            stopped_at: None,
        }
    }

    /// Report progress.
    pub fn report(&mut self, phase: &str, done: u64, total: u64, message: impl Into<String>) {
        let p = Progress {
            phase: phase.to_string(),
            done,
            total,
            message: message.into(),
            train: None,
            map: None,
        };
        (self.progress)(&p);
    }

    /// Report progress with a snapshot of the training `t`.
    pub fn report_train(&mut self, phase: &str, done: u64, total: u64, t: &crate::gps::Trainer) {
        let p = Progress {
            phase: phase.to_string(),
            done,
            total,
            message: format!("{done} of {total} iterations done"),
            train: Some(Box::new(TrainSnapshot::of(t))),
            map: None,
        };
        (self.progress)(&p);
    }

    /// A stop point between two units of work a job keeps when cancelled (iterations, the
    /// executions again): true once the job is to stop here, because cancellation was asked for
    /// or the action was recorded as cancelled at this point. The points are counted, so a
    /// replay of the same action stops at the same one.
    fn stop_here(&mut self) -> bool {
        let here = self.points;
        self.points += 1;
        if self.stopped_at.is_none()
            && (self.stop_at == Some(here) || self.cancel.load(Ordering::Relaxed))
        {
            self.stopped_at = Some(here);
        }
        self.stopped_at.is_some()
    }

    /// `Err(Cancelled)` once cancellation was asked for; stages call it between units of work.
    pub fn check_cancel(&self) -> Result<(), WorkbenchError> {
        if self.cancel.load(Ordering::Relaxed) {
            Err(WorkbenchError::Cancelled {
                action: self.action.clone(),
            })
        } else {
            Ok(())
        }
    }
}

/// A file an action produced, for the session store to write under `artifacts/`.
#[derive(Debug, Clone, PartialEq)]
pub struct Artifact {
    /// File name (no directories).
    pub name: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// A loaded task and its content hash, shared by every snapshot of the state.
#[derive(Debug)]
pub struct TaskState {
    /// The task.
    pub task: LoadedTask,
    /// Its content hash.
    pub content_hash: String,
    /// Its robot and parts, loaded once.
    pub assets: Arc<crate::scene::TaskAssets>,
}

/// The state of a working session. Cheap to clone (heavy parts are behind `Arc`), so a job
/// can run on a snapshot while the front keeps showing the current state.
#[derive(Debug, Clone)]
pub struct State {
    /// The loaded task, if any.
    pub task: Option<Arc<TaskState>>,
    /// The chosen start, if any.
    pub start: Option<String>,
    /// The parameters.
    pub params: Params,
    /// The latest outcome an `assert` looks at (not an assertion or help).
    pub latest: Option<Outcome>,
    /// How many `save`s have run (names the default artifact).
    pub saves: u64,
    /// The latest plan (cleared when the task changes; stale, see [`State::plan_stale`], when
    /// the start or a parameter it was made from changes).
    pub plan: Option<Arc<crate::plan::Plan>>,
    /// What the latest plan was made from.
    pub plan_inputs: Option<PlanInputs>,
    /// How many plans have been made (names their artifacts).
    pub plans: u64,
    /// The training in progress on the latest plan (cleared when the task, the start, a
    /// parameter or the plan changes).
    pub trainer: Option<Arc<crate::gps::Trainer>>,
}

/// What a plan is made from besides the task: the start, the horizon, the pose estimate's
/// noise and the seed. A plan made from other inputs than the current ones is stale.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanInputs {
    start: String,
    t_traj: u64,
    t_final: u64,
    fixed_pos_mm: f64,
    fixed_rot_deg: f64,
    grasp_pos_mm: f64,
    grasp_rot_deg: f64,
    seed: u64,
}

impl PlanInputs {
    /// The inputs a plan made now would have.
    fn of(state: &State) -> PlanInputs {
        let p = &state.params;
        PlanInputs {
            start: state.start.clone().unwrap_or_else(|| "easy".to_string()),
            t_traj: p.t_traj,
            t_final: p.t_final,
            fixed_pos_mm: p.fixed_pos_mm,
            fixed_rot_deg: p.fixed_rot_deg,
            grasp_pos_mm: p.grasp_pos_mm,
            grasp_rot_deg: p.grasp_rot_deg,
            seed: p.seed,
        }
    }

    /// The inputs by name, as printed: Rust prints a float with the fewest digits that read
    /// back as the same value, so comparing the printed values is exact.
    fn fields(&self) -> [(&'static str, String); 8] {
        [
            ("start", self.start.clone()),
            ("t_traj", self.t_traj.to_string()),
            ("t_final", self.t_final.to_string()),
            ("fixed_pos_mm", self.fixed_pos_mm.to_string()),
            ("fixed_rot_deg", self.fixed_rot_deg.to_string()),
            ("grasp_pos_mm", self.grasp_pos_mm.to_string()),
            ("grasp_rot_deg", self.grasp_rot_deg.to_string()),
            ("seed", self.seed.to_string()),
        ]
    }

    /// What differs in `now`, as `name then -> now`, comma-separated (empty when nothing does).
    fn changes(&self, now: &PlanInputs) -> String {
        self.fields()
            .into_iter()
            .zip(now.fields())
            .filter(|((_, then), (_, now))| then != now)
            .map(|((name, then), (_, now))| format!("{name} {then} -> {now}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl State {
    /// Why the latest plan no longer matches the start and parameters (`t_final 20 -> 30`,
    /// ...), or None when it matches or there is none.
    pub fn plan_stale(&self) -> Option<String> {
        let made = self.plan_inputs.as_ref()?;
        let changes = made.changes(&PlanInputs::of(self));
        (!changes.is_empty()).then_some(changes)
    }
}

/// One entry of the workbench's history.
#[derive(Debug, Clone)]
pub struct HistoryEntry {
    /// The action.
    pub action: Action,
    /// Its outcome, or the error's message.
    pub result: Result<Outcome, String>,
}

/// What running an action produced, before it is committed.
#[derive(Debug)]
#[doc(hidden)]
pub struct Done {
    state: State,
    outcome: Outcome,
    artifacts: Vec<Artifact>,
    /// The stop point where the operator cancelled it, keeping what it finished.
    stopped_at: Option<u64>,
}

impl Done {
    /// What the action reported.
    pub fn outcome(&self) -> &Outcome {
        &self.outcome
    }

    /// The action as the session records it: cancelled where it stopped, if it did.
    pub fn recorded(&self, action: &Action) -> Action {
        let kept = match &self.outcome {
            Outcome::Generalized(r) => r.cancelled.as_ref().map(|c| &c.teachers),
            _ => None,
        };
        let mut recorded = action.clone();
        match (&mut recorded, self.stopped_at, kept) {
            (_, Some(at), _) => return recorded.cancelled_at(at),
            (Action::Generalize(job), None, Some(kept)) => {
                job.kept_teachers = Some(kept.clone());
            }
            _ => {}
        }
        recorded
    }
}

/// A job that has finished (successfully or not), waiting to be committed with
/// [`Workbench::finish`].
#[derive(Debug)]
pub struct FinishedJob {
    action: Action,
    generation: u64,
    result: Result<Done, WorkbenchError>,
}

impl FinishedJob {
    /// A finished job; an action cancelled after it finished some of its work becomes the
    /// action cancelled there, which is what the session records and a replay runs.
    fn of(action: Action, generation: u64, result: Result<Done, WorkbenchError>) -> FinishedJob {
        let action = match &result {
            Ok(done) => done.recorded(&action),
            _ => action,
        };
        FinishedJob {
            action,
            generation,
            result,
        }
    }

    /// The action the job ran (as cancelled, when it was).
    pub fn action(&self) -> &Action {
        &self.action
    }
}

/// An event from a running job.
#[derive(Debug)]
pub enum JobEvent {
    /// Progress.
    Progress(Progress),
    /// The job is over; commit it with [`Workbench::finish`].
    Finished(Box<FinishedJob>),
}

/// A job running on a worker thread.
pub struct JobHandle {
    rx: mpsc::Receiver<JobEvent>,
    cancel: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    action: Action,
    generation: u64,
    over: bool,
}

impl JobHandle {
    /// Ask the job to stop; it stops at the stage's next check and finishes with `Cancelled`.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// The cancellation token (for a key handler that outlives a borrow of the handle).
    pub fn cancel_token(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.cancel)
    }

    /// The action being run.
    pub fn action(&self) -> &Action {
        &self.action
    }

    /// The next event if one is waiting (never blocks; for a render loop). After the
    /// `Finished` event it returns `None`.
    pub fn try_next(&mut self) -> Option<JobEvent> {
        if self.over {
            return None;
        }
        match self.rx.try_recv() {
            Ok(e) => {
                if matches!(e, JobEvent::Finished(_)) {
                    self.over = true;
                }
                Some(e)
            }
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => {
                self.over = true;
                Some(JobEvent::Finished(Box::new(self.died())))
            }
        }
    }

    /// Block until the job is over, passing progress events to `on_progress`.
    pub fn wait(mut self, on_progress: &mut dyn FnMut(&Progress)) -> FinishedJob {
        loop {
            match self.rx.recv() {
                Ok(JobEvent::Progress(p)) => on_progress(&p),
                Ok(JobEvent::Finished(f)) => {
                    self.over = true;
                    if let Some(t) = self.thread.take() {
                        let _ = t.join();
                    }
                    return *f;
                }
                Err(_) => {
                    self.over = true;
                    return self.died();
                }
            }
        }
    }

    fn died(&mut self) -> FinishedJob {
        let reason = match self.thread.take().map(|t| t.join()) {
            Some(Err(p)) => p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "the worker thread panicked".into()),
            _ => "the worker thread ended without reporting".into(),
        };
        FinishedJob {
            action: self.action.clone(),
            generation: self.generation,
            result: Err(WorkbenchError::JobFailed {
                action: self.action.to_string(),
                reason,
            }),
        }
    }
}

/// The state of one working session and its history; see the module documentation.
#[derive(Debug)]
pub struct Workbench {
    state: State,
    history: Vec<HistoryEntry>,
    generation: u64,
    artifacts: Vec<Artifact>,
}

impl Workbench {
    /// A fresh workbench: no task, default parameters, seed `seed`.
    pub fn new(seed: u64) -> Workbench {
        Workbench {
            state: State {
                task: None,
                start: None,
                params: Params {
                    seed,
                    ..Params::default()
                },
                latest: None,
                saves: 0,
                plan: None,
                plan_inputs: None,
                plans: 0,
                trainer: None,
            },
            history: Vec::new(),
            generation: 0,
            artifacts: Vec::new(),
        }
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The current parameters.
    pub fn params(&self) -> &Params {
        &self.state.params
    }

    /// Every action applied so far with its outcome or error, oldest first.
    pub fn history(&self) -> &[HistoryEntry] {
        &self.history
    }

    /// The artifacts produced since the last call, for the session store to write.
    pub fn take_artifacts(&mut self) -> Vec<Artifact> {
        std::mem::take(&mut self.artifacts)
    }

    /// Run `action` on this thread (the path of scripts and replay).
    pub fn apply(&mut self, action: Action) -> Result<Outcome, WorkbenchError> {
        self.apply_with_progress(action, &mut |_| {})
    }

    /// Run `action` on this thread, passing progress events to `on_progress`.
    pub fn apply_with_progress(
        &mut self,
        action: Action,
        on_progress: &mut dyn FnMut(&Progress),
    ) -> Result<Outcome, WorkbenchError> {
        let cancel = AtomicBool::new(false);
        let mut ctx = JobCtx::new(on_progress, &cancel, action.to_string());
        let result = execute(self.state.clone(), &action, &mut ctx);
        self.commit(FinishedJob::of(action, self.generation, result))
    }

    /// Run `action` as a job on a worker thread, against a snapshot of the current state.
    /// Commit its [`FinishedJob`] with [`Workbench::finish`].
    pub fn spawn(&self, action: Action) -> JobHandle {
        let (tx, rx) = mpsc::channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let state = self.state.clone();
        let generation = self.generation;
        let job_action = action.clone();
        let token = Arc::clone(&cancel);
        let thread = std::thread::Builder::new()
            .name("fitbench-job".into())
            .spawn(move || {
                let progress_tx = tx.clone();
                let mut send = move |p: &Progress| {
                    let _ = progress_tx.send(JobEvent::Progress(p.clone()));
                };
                let mut ctx = JobCtx::new(&mut send, &token, job_action.to_string());
                let result = execute(state, &job_action, &mut ctx);
                let _ = tx.send(JobEvent::Finished(Box::new(FinishedJob::of(
                    job_action, generation, result,
                ))));
            });
        match thread {
            Ok(t) => JobHandle {
                rx,
                cancel,
                thread: Some(t),
                action,
                generation,
                over: false,
            },
            Err(e) => {
                // No thread: report the failure through the handle like any other end.
                let (tx, rx) = mpsc::channel();
                let _ = tx.send(JobEvent::Finished(Box::new(FinishedJob {
                    action: action.clone(),
                    generation,
                    result: Err(WorkbenchError::JobFailed {
                        action: action.to_string(),
                        reason: format!("cannot start a worker thread: {e}"),
                    }),
                })));
                JobHandle {
                    rx,
                    cancel,
                    thread: None,
                    action,
                    generation,
                    over: false,
                }
            }
        }
    }

    /// Commit a finished job: update the state with its outcome and append it to the history.
    /// A job started before another action changed the state is refused (`StaleJob`).
    pub fn finish(&mut self, job: FinishedJob) -> Result<Outcome, WorkbenchError> {
        if job.generation != self.generation {
            let e = WorkbenchError::StaleJob {
                action: job.action.to_string(),
            };
            self.history.push(HistoryEntry {
                action: job.action,
                result: Err(e.to_string()),
            });
            return Err(e);
        }
        self.commit(job)
    }

    fn commit(&mut self, job: FinishedJob) -> Result<Outcome, WorkbenchError> {
        match job.result {
            Ok(done) => {
                self.state = done.state;
                self.artifacts.extend(done.artifacts);
                self.generation += 1;
                self.history.push(HistoryEntry {
                    action: job.action,
                    result: Ok(done.outcome.clone()),
                });
                Ok(done.outcome)
            }
            Err(e) => {
                self.history.push(HistoryEntry {
                    action: job.action,
                    result: Err(e.to_string()),
                });
                Err(e)
            }
        }
    }
}

/// Run one action against a snapshot of the state. The single implementation behind both the
/// blocking path and jobs. Public for the tests in tests/it only.
#[doc(hidden)]
pub fn execute(
    mut state: State,
    action: &Action,
    ctx: &mut JobCtx<'_>,
) -> Result<Done, WorkbenchError> {
    let mut artifacts = Vec::new();
    if let Action::Ilqg { cancelled_at, .. } | Action::Train { cancelled_at, .. } = action {
        ctx.stop_at = *cancelled_at;
    }
    let outcome = actions::run(&mut state, action, ctx, &mut artifacts)?;
    if outcome.is_subject() {
        state.latest = Some(outcome.clone());
    }
    Ok(Done {
        state,
        outcome,
        artifacts,
        stopped_at: ctx.stopped_at,
    })
}

/// Evaluate `expr` against `latest`. Public for the tests in tests/it only.
#[doc(hidden)]
pub fn check_assert(
    latest: Option<&Outcome>,
    expr: &AssertExpr,
) -> Result<AssertionOutcome, WorkbenchError> {
    let text = expr.to_string();
    let Some(latest) = latest else {
        return Err(WorkbenchError::NoOutcome { expr: text });
    };
    let fields = latest.scalar_fields();
    let Some((_, actual)) = fields.iter().find(|(k, _)| *k == expr.field) else {
        return Err(WorkbenchError::NoSuchField {
            expr: text,
            field: expr.field.clone(),
            kind: latest.kind().to_string(),
            fields: if fields.is_empty() {
                "(none)".to_string()
            } else {
                fields
                    .iter()
                    .map(|(k, _)| k.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            },
        });
    };
    let mismatch = |wanted: &str| WorkbenchError::TypeMismatch {
        expr: text.clone(),
        field: expr.field.clone(),
        actual: actual.to_string(),
        wanted: wanted.to_string(),
    };
    let passed = match (&expr.cmp, actual) {
        (None, serde_json::Value::Bool(b)) => *b,
        (None, _) => return Err(mismatch("true or false (compare numbers: FIELD < VALUE)")),
        (Some((op, Literal::Bool(want))), serde_json::Value::Bool(b)) => match op {
            CmpOp::Eq => b == want,
            CmpOp::Ne => b != want,
            _ => return Err(mismatch("ordered (use == or != with true/false)")),
        },
        (Some((op, Literal::Number(want))), serde_json::Value::Number(n)) => {
            let Some(x) = n.as_f64() else {
                return Err(mismatch("read as a number"));
            };
            match op {
                CmpOp::Eq => x == *want,
                CmpOp::Ne => x != *want,
                CmpOp::Lt => x < *want,
                CmpOp::Le => x <= *want,
                CmpOp::Gt => x > *want,
                CmpOp::Ge => x >= *want,
            }
        }
        (Some((_, Literal::Bool(_))), _) => return Err(mismatch("compared with true/false")),
        (Some((_, Literal::Number(_))), _) => return Err(mismatch("compared with a number")),
    };
    Ok(AssertionOutcome {
        expr: text,
        of: latest.kind().to_string(),
        actual: actual.clone(),
        passed,
    })
}

/// The task spec with the operator's parameters applied (horizon, noise).
pub fn effective_spec(state: &State, ts: &TaskState) -> crate::task::TaskSpec {
    let mut spec = ts.task.spec.clone();
    let p = &state.params;
    spec.horizon.t_traj = p.t_traj as usize;
    spec.horizon.t_final = p.t_final as usize;
    spec.noise.fixed_pos_mm = p.fixed_pos_mm;
    spec.noise.fixed_rot_deg = p.fixed_rot_deg;
    spec.noise.grasp_pos_mm = p.grasp_pos_mm;
    spec.noise.grasp_rot_deg = p.grasp_rot_deg;
    spec.controller.kp = p.kp;
    spec.controller.kd = p.kd;
    spec
}

fn stage_err(action: &Action, e: impl std::fmt::Display) -> WorkbenchError {
    WorkbenchError::Stage {
        action: action.to_string(),
        reason: e.to_string(),
        bad_input: false,
    }
}

/// The loaded task, or the error that `action` needs one.
fn current_task(state: &State, action: &Action) -> Result<Arc<TaskState>, WorkbenchError> {
    state.task.clone().ok_or_else(|| WorkbenchError::NoTask {
        action: action.to_string(),
    })
}

/// The loaded task and the current plan, or the error saying which is missing.
fn task_and_plan(
    state: &State,
    action: &Action,
) -> Result<(Arc<TaskState>, Arc<crate::plan::Plan>), WorkbenchError> {
    let ts = current_task(state, action)?;
    let Some(plan) = state.plan.clone() else {
        return Err(WorkbenchError::Stage {
            action: action.to_string(),
            reason: "no plan yet: run `plan` first (the cost and the warm start follow it)".into(),
            bad_input: true,
        });
    };
    if let Some(changes) = state.plan_stale() {
        return Err(WorkbenchError::Stage {
            action: action.to_string(),
            reason: format!(
                "the plan is stale ({changes} since it was made): run `plan` for a new one, or set them back"
            ),
            bad_input: true,
        });
    }
    Ok((ts, plan))
}

/// The policy-search settings of `spec`: its `[gps]` table over the defaults, then the
/// parameters that mirror gps fields on top (samples, kl_step, the servo, the cost weights; a
/// task load sets those parameters from the table when it names them, so `set` after the load
/// wins).
/// Public for the tests in tests/it only.
#[doc(hidden)]
pub fn gps_config(
    p: &Params,
    spec: &crate::task::TaskSpec,
) -> Result<crate::gps::GpsConfig, crate::gps::GpsError> {
    let mut cfg = crate::gps::GpsConfig::from_task(spec)?;
    cfg.samples = p.samples as usize;
    cfg.kl_step = p.kl_step;
    cfg.init.servo_omega = p.servo_omega;
    let c = &mut cfg.cost;
    c.alpha = p.alpha;
    // CostConfig::default has the ramped tracking term first and the last-step term second.
    if let [track, last, ..] = c.point_terms.as_mut_slice() {
        track.l1 = p.w_track_log;
        track.l2 = p.w_track_l2;
        last.l1 = p.w_final_log;
        last.final_multiplier = p.final_mult;
    }
    for w in &mut c.torque_weights {
        *w *= p.w_torque;
    }
    c.final_velocity_weight = p.w_final_vel;
    cfg.validate()?;
    Ok(cfg)
}

/// Set the parameters that mirror gps fields from the task's `[gps]` table, where it names
/// them (a task without the table leaves them as they are), through [`Params::set`] so that
/// a file's value meets the same range check as a typed `set`.
fn params_from_gps_table(p: &mut Params, spec: &crate::task::TaskSpec) -> Result<(), String> {
    let Some(table) = &spec.gps else {
        return Ok(());
    };
    let cfg = crate::gps::GpsConfig::from_task(spec).map_err(|e| e.to_string())?;
    let c = &cfg.cost;
    let cost = table.get("cost").and_then(|c| c.as_table());
    let in_cost = |key: &str| cost.is_some_and(|t| t.contains_key(key));
    let mut named: Vec<(&str, ParamValue)> = Vec::new();
    if table.contains_key("samples") {
        named.push(("samples", ParamValue::Integer(cfg.samples as u64)));
    }
    if table.contains_key("iterations") {
        named.push(("max_iterations", ParamValue::Integer(cfg.iterations as u64)));
    }
    if table.contains_key("kl_step") {
        named.push(("kl_step", ParamValue::Real(cfg.kl_step)));
    }
    let init = table.get("init").and_then(|c| c.as_table());
    if init.is_some_and(|t| t.contains_key("servo_omega")) {
        named.push(("servo_omega", ParamValue::Real(cfg.init.servo_omega)));
    }
    if in_cost("alpha") {
        named.push(("alpha", ParamValue::Real(c.alpha)));
    }
    if in_cost("final_velocity_weight") {
        named.push(("w_final_vel", ParamValue::Real(c.final_velocity_weight)));
    }
    if in_cost("point_terms")
        && let [track, last, ..] = c.point_terms.as_slice()
    {
        named.push(("w_track_log", ParamValue::Real(track.l1)));
        named.push(("w_track_l2", ParamValue::Real(track.l2)));
        named.push(("w_final_log", ParamValue::Real(last.l1)));
        named.push(("final_mult", ParamValue::Real(last.final_multiplier)));
    }
    for (name, v) in named {
        p.set(name, &v)
            .map_err(|e| format!("task '{}', table [gps]: {e}", spec.name))?;
    }
    Ok(())
}

/// A stage error caused by the input (a task file's table): exit code 2.
fn input_err(action: impl std::fmt::Display, e: impl std::fmt::Display) -> WorkbenchError {
    WorkbenchError::Stage {
        action: action.to_string(),
        reason: e.to_string(),
        bad_input: true,
    }
}

/// The start's part pose (easy when none is chosen).
fn start_pose(state: &State, ts: &TaskState) -> Result<nalgebra::Isometry3<f64>, WorkbenchError> {
    let start = state.start.clone().unwrap_or_else(|| "easy".to_string());
    Ok(ts.task.start(&start)?.pose.to_isometry())
}
