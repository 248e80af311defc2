//! The workbench's tunable parameters: one struct ([`Params`]) and one table ([`PARAMS`]) of
//! name, unit, range, default and meaning that `help`, validation, completion and the TUI share.

use serde::{Deserialize, Serialize};

use super::WorkbenchError;

/// The method the later stages run (`set method mp-ilqg`): see [`crate::experiment::Method`].
pub use crate::experiment::Method;

/// Where the auxiliary (pre-training) references of `generalize` end (`set pretrain_goals
/// free`), see [`crate::experiment::generalize::GoalBox`] and
/// [`crate::experiment::generalize::FixedBox`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PretrainGoals {
    /// Random goals in free space above the task's fixed part, no insertion (the earlier
    /// reading of the paper's auxiliary data, and what generalization sessions recorded
    /// before this parameter existed ran; those do not replay: they also lack later report
    /// fields).
    Free,
    /// The task's goal: insertions into the task's fixed part from random starts (more
    /// training placements in all but name).
    Task,
    /// The fixed part moved on the table with its goal: insertions at random goals, never the
    /// evaluated one. The default (a session without the parameter reads as it, so that
    /// older sessions' recorded parameters still compare equal).
    #[default]
    Moved,
}

impl PretrainGoals {
    /// The names `set pretrain_goals` takes.
    pub const NAMES: &'static [&'static str] = &["free", "task", "moved"];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            PretrainGoals::Free => "free",
            PretrainGoals::Task => "task",
            PretrainGoals::Moved => "moved",
        }
    }

    /// The auxiliary placements' goals it stands for: (the free-space goal box, the
    /// fixed part's box), as [`crate::experiment::generalize::GeneralizeOptions`] takes them.
    pub fn boxes(
        self,
    ) -> (
        Option<crate::experiment::generalize::GoalBox>,
        Option<crate::experiment::generalize::FixedBox>,
    ) {
        use crate::experiment::generalize::{DEFAULT_FIXED_BOX, DEFAULT_GOAL_BOX};
        match self {
            PretrainGoals::Free => (Some(DEFAULT_GOAL_BOX), None),
            PretrainGoals::Task => (None, None),
            PretrainGoals::Moved => (None, Some(DEFAULT_FIXED_BOX)),
        }
    }

    /// The value named `s`.
    pub fn parse(s: &str) -> Option<PretrainGoals> {
        match s {
            "free" => Some(PretrainGoals::Free),
            "task" => Some(PretrainGoals::Task),
            "moved" => Some(PretrainGoals::Moved),
            _ => None,
        }
    }
}

/// A parameter's value as the command language and the session log carry it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParamValue {
    /// A whole number (step counts, sample counts, the seed).
    Integer(u64),
    /// A real number.
    Real(f64),
    /// One of a fixed set of names (the method).
    Choice(String),
}

impl std::fmt::Display for ParamValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamValue::Integer(v) => write!(f, "{v}"),
            ParamValue::Real(v) => write!(f, "{v}"),
            ParamValue::Choice(s) => f.write_str(s),
        }
    }
}

/// What kind of value a parameter takes, its range and its default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamKind {
    /// A real number in `[min, max]`.
    Real {
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
        /// The default.
        default: f64,
    },
    /// A whole number in `[min, max]`.
    Integer {
        /// Smallest allowed value.
        min: u64,
        /// Largest allowed value.
        max: u64,
        /// The default.
        default: u64,
    },
    /// One of `choices`.
    Choice {
        /// The allowed names.
        choices: &'static [&'static str],
        /// The default.
        default: &'static str,
    },
}

/// One row of the parameter table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamInfo {
    /// The name in the command language (`kp`).
    pub name: &'static str,
    /// The unit (`1/s^2`, `steps`, `mm`, or `-` for none).
    pub unit: &'static str,
    /// Kind, range and default.
    pub kind: ParamKind,
    /// What it means, in one line.
    pub doc: &'static str,
}

impl ParamInfo {
    /// The default value.
    pub fn default_value(&self) -> ParamValue {
        match self.kind {
            ParamKind::Real { default, .. } => ParamValue::Real(default),
            ParamKind::Integer { default, .. } => ParamValue::Integer(default),
            ParamKind::Choice { default, .. } => ParamValue::Choice(default.to_string()),
        }
    }

    /// The allowed range or choices, for messages and `help` (`[0, 10000]`, `mp-ilqg|ilqg|mp-pd`).
    pub fn range(&self) -> String {
        match self.kind {
            ParamKind::Real { min, max, .. } => format!("[{}, {}]", short(min), short(max)),
            ParamKind::Integer { min, max, .. } => format!("{min}..={max} (whole number)"),
            ParamKind::Choice { choices, .. } => choices.join("|"),
        }
    }

    /// Parse the text of a value (`set NAME TEXT`) and check its range.
    pub fn parse_value(&self, text: &str) -> Result<ParamValue, WorkbenchError> {
        let v = match self.kind {
            ParamKind::Real { .. } => match text.parse::<f64>() {
                Ok(v) => ParamValue::Real(v),
                Err(_) => return Err(self.bad(text, "it is not a number")),
            },
            ParamKind::Integer { .. } => match text.parse::<u64>() {
                Ok(v) => ParamValue::Integer(v),
                Err(_) => return Err(self.bad(text, "it is not a whole number")),
            },
            ParamKind::Choice { .. } => ParamValue::Choice(text.to_string()),
        };
        self.check(&v)?;
        Ok(v)
    }

    /// Check a value's kind and range (values from JSON or replay come through here too).
    pub fn check(&self, v: &ParamValue) -> Result<(), WorkbenchError> {
        match (self.kind, v) {
            (ParamKind::Real { min, max, .. }, ParamValue::Real(x)) => {
                if x.is_finite() && *x >= min && *x <= max {
                    Ok(())
                } else {
                    Err(self.bad(&x.to_string(), "it is out of range"))
                }
            }
            // A whole number where a real is expected is fine (JSON writes 50.0 as 50 sometimes).
            (ParamKind::Real { min, max, .. }, ParamValue::Integer(i)) => {
                let x = *i as f64;
                if x >= min && x <= max {
                    Ok(())
                } else {
                    Err(self.bad(&i.to_string(), "it is out of range"))
                }
            }
            (ParamKind::Integer { min, max, .. }, ParamValue::Integer(i)) => {
                if *i >= min && *i <= max {
                    Ok(())
                } else {
                    Err(self.bad(&i.to_string(), "it is out of range"))
                }
            }
            (ParamKind::Choice { choices, .. }, ParamValue::Choice(s)) => {
                if choices.contains(&s.as_str()) {
                    Ok(())
                } else {
                    Err(self.bad(s, "it is not one of the choices"))
                }
            }
            (_, other) => Err(self.bad(&other.to_string(), "it is the wrong kind of value")),
        }
    }

    fn bad(&self, value: &str, why: &str) -> WorkbenchError {
        WorkbenchError::BadParamValue {
            name: self.name.to_string(),
            value: value.to_string(),
            reason: why.to_string(),
            allowed: self.range(),
            unit: self.unit.to_string(),
        }
    }
}

/// A number as a person reads it: `1e-12` rather than `0.000000000001`.
fn short(x: f64) -> String {
    if x != 0.0 && x.abs() < 1e-3 {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// The parameter table, in the order `help` and the TUI list it.
pub const PARAMS: &[ParamInfo] = &[
    ParamInfo {
        name: "kp",
        unit: "1/s^2",
        kind: ParamKind::Real {
            min: 0.0,
            max: 10000.0,
            default: 50.0,
        },
        doc: "proportional gain Kp of the PD warm start u = G[Kp(q*-q) + Kd(qd*-qd)]; a task load sets it from controller.kp",
    },
    ParamInfo {
        name: "kd",
        unit: "1/s",
        kind: ParamKind::Real {
            min: 0.0,
            max: 1000.0,
            default: 9.0,
        },
        doc: "derivative gain Kd of the PD warm start; a task load sets it from controller.kd",
    },
    ParamInfo {
        name: "t_traj",
        unit: "steps",
        kind: ParamKind::Integer {
            min: 1,
            max: 2000,
            default: 80,
        },
        doc: "reference points along the motion plan (T = t_traj + t_final); a task load sets it from horizon.t_traj",
    },
    ParamInfo {
        name: "t_final",
        unit: "steps",
        kind: ParamKind::Integer {
            min: 0,
            max: 2000,
            default: 20,
        },
        doc: "reference points on the goal after the plan; a task load sets it from horizon.t_final",
    },
    ParamInfo {
        name: "samples",
        unit: "rollouts",
        kind: ParamKind::Integer {
            min: 1,
            max: 100,
            default: 5,
        },
        doc: "rollouts per iLQG iteration (N)",
    },
    ParamInfo {
        name: "max_iterations",
        unit: "iterations",
        kind: ParamKind::Integer {
            min: 1,
            max: 1000,
            default: 20,
        },
        doc: "iterations `train` runs at most before it gives up (each one `samples` rollouts)",
    },
    ParamInfo {
        name: "repeats",
        unit: "executions",
        kind: ParamKind::Integer {
            min: 0,
            max: 1000,
            default: 20,
        },
        doc: "times `train` and `experiment fixed-starts` execute the final controller again, without exploration noise, on a cell perturbed as `perturb` says; each execution counts toward repeat successes (0 = none)",
    },
    ParamInfo {
        name: "perturb",
        unit: "1",
        kind: ParamKind::Real {
            min: 0.0,
            max: 100.0,
            default: 1.0,
        },
        doc: "scale of the repeated executions' perturbations: friction within 20%, the grasp slipping a quarter of the task's grasp noise, 1% torque error at the servo rate, 14-bit encoders (1 = those, 0 = an exact repeat)",
    },
    ParamInfo {
        name: "kl_step",
        unit: "nats/step",
        kind: ParamKind::Real {
            min: 0.001,
            max: 10.0,
            default: 0.5,
        },
        doc: "KL step of the trajectory optimisation per time step (times T); default 0.5, not the reference's 0.2: a part jammed at the rim needs a larger change of the mean trajectory per iteration than 0.2 allows (docs/decisions.md)",
    },
    ParamInfo {
        name: "alpha",
        unit: "m^2",
        kind: ParamKind::Real {
            min: 1e-12,
            max: 1.0,
            default: 1e-5,
        },
        doc: "alpha of the cost l(d) = |d|^2 + log(alpha + |d|^2)",
    },
    ParamInfo {
        name: "w_track_log",
        unit: "-",
        kind: ParamKind::Real {
            min: 0.0,
            max: 1000.0,
            default: 0.1,
        },
        doc: "weight of log(alpha + |d|^2) in the tracking term (ramped linearly over time; d = points - reference, or - goal for the standard cost)",
    },
    ParamInfo {
        name: "w_track_l2",
        unit: "1/m^2",
        kind: ParamKind::Real {
            min: 0.0,
            max: 1e6,
            default: 1e-4,
        },
        doc: "weight of |d|^2 in the tracking term (ramped linearly over time)",
    },
    ParamInfo {
        name: "w_final_log",
        unit: "-",
        kind: ParamKind::Real {
            min: 0.0,
            max: 1000.0,
            default: 1.0,
        },
        doc: "weight of log(alpha + |d|^2) at the last step only (the goal term)",
    },
    ParamInfo {
        name: "final_mult",
        unit: "-",
        kind: ParamKind::Real {
            min: 0.0,
            max: 10000.0,
            default: 10.0,
        },
        doc: "multiplier of the goal term at the last step",
    },
    ParamInfo {
        name: "w_torque",
        unit: "-",
        kind: ParamKind::Real {
            min: 0.0,
            max: 10000.0,
            default: 1.0,
        },
        doc: "scale of the torque cost 0.5 u^T diag(wu) u (wu = 5e-3 / the PR2 per-joint scale, as the reference)",
    },
    ParamInfo {
        name: "w_final_vel",
        unit: "s^2/m^2",
        kind: ParamKind::Real {
            min: 0.0,
            max: 1e6,
            default: 0.0,
        },
        doc: "weight of 0.5 |p_dot|^2 of the end-effector point velocities at the last step (the reference: 0)",
    },
    ParamInfo {
        name: "fixed_pos_mm",
        unit: "mm",
        kind: ParamKind::Real {
            min: 0.0,
            max: 50.0,
            default: 2.0,
        },
        doc: "std. dev. of the fixed part's estimated position, per axis; a task load sets it from noise.fixed_pos_mm",
    },
    ParamInfo {
        name: "fixed_rot_deg",
        unit: "deg",
        kind: ParamKind::Real {
            min: 0.0,
            max: 30.0,
            default: 1.0,
        },
        doc: "std. dev. of the fixed part's estimated orientation, per axis; a task load sets it from noise.fixed_rot_deg",
    },
    ParamInfo {
        name: "grasp_pos_mm",
        unit: "mm",
        kind: ParamKind::Real {
            min: 0.0,
            max: 50.0,
            default: 0.5,
        },
        doc: "std. dev. of the true grasp position against nominal, per axis; a task load sets it from noise.grasp_pos_mm",
    },
    ParamInfo {
        name: "grasp_rot_deg",
        unit: "deg",
        kind: ParamKind::Real {
            min: 0.0,
            max: 30.0,
            default: 1.0,
        },
        doc: "std. dev. of the true grasp orientation against nominal, per axis; a task load sets it from noise.grasp_rot_deg",
    },
    ParamInfo {
        name: "pretrain",
        unit: "placements",
        kind: ParamKind::Integer {
            min: 0,
            max: 100,
            default: crate::experiment::generalize::DEFAULT_PRETRAIN as u64,
        },
        doc: "auxiliary placements of `generalize` to pre-train on: an iLQG teacher each, from a random start to a random goal (see pretrain_goals; the paper's auxiliary data; 0 = no pre-training)",
    },
    ParamInfo {
        name: "pretrain_goals",
        unit: "-",
        kind: ParamKind::Choice {
            choices: PretrainGoals::NAMES,
            default: "moved",
        },
        doc: "where the auxiliary references of `generalize` end: moved (the fixed part moved on the table, up to 6 cm and 30 deg, and inserted into: random starts and goals that end in a fit), free (random goals in free space above the fixed part, no insertion), task (the task's goal from random starts: extra insertions at the evaluated goal, training placements in all but name)",
    },
    ParamInfo {
        name: "dagger",
        unit: "rounds",
        kind: ParamKind::Integer {
            min: 0,
            max: 20,
            default: 2,
        },
        doc: "DAgger rounds of `generalize` after cloning: the network drives from every training and auxiliary placement, that placement's teacher relabels the states it visits near its own trajectory, and the network is fine-tuned on all of it (0 = the paper's single supervised step)",
    },
    ParamInfo {
        name: "gps_rounds",
        unit: "rounds",
        kind: ParamKind::Integer {
            min: 0,
            max: 20,
            default: 0,
        },
        doc: "guided-policy-search rounds of `generalize` after cloning: each teacher takes an iLQG step whose cost adds gps_weight times its squared distance to the network's action (in the teacher's exploration metric), then the network is fine-tuned on the new teachers (0 = the paper's single supervised step)",
    },
    ParamInfo {
        name: "gps_weight",
        unit: "1",
        kind: ParamKind::Real {
            min: 0.0,
            max: 100.0,
            default: 0.01,
        },
        doc: "weight of the network term in the teachers' cost in `gps_rounds` (the reference BADMM's initial pol_wt, 0.01)",
    },
    ParamInfo {
        name: "seed",
        unit: "-",
        kind: ParamKind::Integer {
            min: 0,
            max: u64::MAX,
            default: 0,
        },
        doc: "root of every random stream of the later stages (the seed tree)",
    },
    ParamInfo {
        name: "method",
        unit: "-",
        kind: ParamKind::Choice {
            choices: Method::NAMES,
            default: "mp-ilqg",
        },
        doc: "method: mp-ilqg (plan cost + PD warm start, the paper's), ilqg (goal cost, default init), mp-pd (1 kHz PD on the plan, no learning), mp-cost and pd-warm (the ablations)",
    },
];

/// The row of parameter `name` (case-insensitive), or an error listing the names there are.
pub fn param_info(name: &str) -> Result<&'static ParamInfo, WorkbenchError> {
    let lower = name.to_ascii_lowercase();
    PARAMS
        .iter()
        .find(|p| p.name == lower)
        .ok_or_else(|| WorkbenchError::UnknownParam {
            name: name.to_string(),
            known: PARAMS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
        })
}

/// Every parameter of a working session, in SI units except where the name says otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Proportional gain of the PD warm start (1/s^2).
    pub kp: f64,
    /// Derivative gain of the PD warm start (1/s).
    pub kd: f64,
    /// Reference points along the plan (steps).
    pub t_traj: u64,
    /// Reference points on the goal after the plan (steps).
    pub t_final: u64,
    /// Rollouts per iLQG iteration.
    pub samples: u64,
    /// Iterations `train` runs at most.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u64,
    /// Executions again of a trained controller (`train`, `experiment fixed-starts`).
    #[serde(default = "default_repeats")]
    pub repeats: u64,
    /// Scale of their perturbations.
    #[serde(default = "default_perturb")]
    pub perturb: f64,
    /// KL step per time step (nats).
    pub kl_step: f64,
    /// Cost alpha (m^2).
    pub alpha: f64,
    /// Weight of the log term of the ramped tracking term.
    #[serde(default = "default_w_track_log")]
    pub w_track_log: f64,
    /// Weight of the squared term of the ramped tracking term (1/m^2).
    #[serde(default = "default_w_track_l2")]
    pub w_track_l2: f64,
    /// Weight of the log term at the last step.
    #[serde(default = "default_w_final_log")]
    pub w_final_log: f64,
    /// Multiplier of the last-step term.
    #[serde(default = "default_final_mult")]
    pub final_mult: f64,
    /// Scale of the per-joint torque weights.
    #[serde(default = "default_w_torque")]
    pub w_torque: f64,
    /// Weight of the end-effector point velocities at the last step (s^2/m^2).
    #[serde(default)]
    pub w_final_vel: f64,
    /// Fixed-part position estimate std. dev. (mm).
    pub fixed_pos_mm: f64,
    /// Fixed-part orientation estimate std. dev. (deg).
    pub fixed_rot_deg: f64,
    /// Grasp position std. dev. (mm).
    pub grasp_pos_mm: f64,
    /// Grasp orientation std. dev. (deg).
    pub grasp_rot_deg: f64,
    /// Auxiliary pre-training placements of `generalize`.
    #[serde(default = "default_pretrain")]
    pub pretrain: u64,
    /// Where the auxiliary references of `generalize` end.
    #[serde(default)]
    pub pretrain_goals: PretrainGoals,
    /// DAgger rounds of `generalize` (a session recorded without the field ran none).
    #[serde(default)]
    pub dagger: u64,
    /// Guided-policy-search rounds of `generalize` after cloning.
    #[serde(default)]
    pub gps_rounds: u64,
    /// Weight of the network term in the teachers' cost in guided-policy-search rounds.
    #[serde(default = "default_gps_weight")]
    pub gps_weight: f64,
    /// Root seed of the seed tree.
    pub seed: u64,
    /// Policy-search method.
    pub method: Method,
}

fn default_max_iterations() -> u64 {
    20
}

fn default_repeats() -> u64 {
    crate::gps::DEFAULT_REPEATS
}

fn default_perturb() -> f64 {
    1.0
}

// The cost weights' defaults are the reference's (gps::CostConfig::default); sessions
// recorded before they were parameters read with these.
fn default_w_track_log() -> f64 {
    0.1
}
fn default_w_track_l2() -> f64 {
    1e-4
}
fn default_w_final_log() -> f64 {
    1.0
}
fn default_final_mult() -> f64 {
    10.0
}
fn default_pretrain() -> u64 {
    crate::experiment::generalize::DEFAULT_PRETRAIN as u64
}

fn default_gps_weight() -> f64 {
    0.01
}

fn default_w_torque() -> f64 {
    1.0
}

impl Default for Params {
    /// The table's defaults.
    fn default() -> Self {
        Params {
            kp: 50.0,
            kd: 9.0,
            t_traj: 80,
            t_final: 20,
            samples: 5,
            max_iterations: default_max_iterations(),
            repeats: default_repeats(),
            perturb: default_perturb(),
            kl_step: 0.5,
            alpha: 1e-5,
            w_track_log: default_w_track_log(),
            w_track_l2: default_w_track_l2(),
            w_final_log: default_w_final_log(),
            final_mult: default_final_mult(),
            w_torque: default_w_torque(),
            w_final_vel: 0.0,
            pretrain: default_pretrain(),
            pretrain_goals: PretrainGoals::Moved,
            dagger: 2,
            gps_rounds: 0,
            gps_weight: default_gps_weight(),
            fixed_pos_mm: 2.0,
            fixed_rot_deg: 1.0,
            grasp_pos_mm: 0.5,
            grasp_rot_deg: 1.0,
            seed: 0,
            method: Method::MpIlqg,
        }
    }
}

impl Params {
    /// The current value of parameter `name` (a name from [`PARAMS`]).
    pub fn get(&self, name: &str) -> Result<ParamValue, WorkbenchError> {
        let info = param_info(name)?;
        Ok(match info.name {
            "kp" => ParamValue::Real(self.kp),
            "kd" => ParamValue::Real(self.kd),
            "t_traj" => ParamValue::Integer(self.t_traj),
            "t_final" => ParamValue::Integer(self.t_final),
            "samples" => ParamValue::Integer(self.samples),
            "max_iterations" => ParamValue::Integer(self.max_iterations),
            "repeats" => ParamValue::Integer(self.repeats),
            "perturb" => ParamValue::Real(self.perturb),
            "kl_step" => ParamValue::Real(self.kl_step),
            "alpha" => ParamValue::Real(self.alpha),
            "w_track_log" => ParamValue::Real(self.w_track_log),
            "w_track_l2" => ParamValue::Real(self.w_track_l2),
            "w_final_log" => ParamValue::Real(self.w_final_log),
            "final_mult" => ParamValue::Real(self.final_mult),
            "w_torque" => ParamValue::Real(self.w_torque),
            "w_final_vel" => ParamValue::Real(self.w_final_vel),
            "fixed_pos_mm" => ParamValue::Real(self.fixed_pos_mm),
            "fixed_rot_deg" => ParamValue::Real(self.fixed_rot_deg),
            "grasp_pos_mm" => ParamValue::Real(self.grasp_pos_mm),
            "grasp_rot_deg" => ParamValue::Real(self.grasp_rot_deg),
            "pretrain" => ParamValue::Integer(self.pretrain),
            "dagger" => ParamValue::Integer(self.dagger),
            "gps_rounds" => ParamValue::Integer(self.gps_rounds),
            "gps_weight" => ParamValue::Real(self.gps_weight),
            "seed" => ParamValue::Integer(self.seed),
            "pretrain_goals" => ParamValue::Choice(self.pretrain_goals.name().to_string()),
            _ => ParamValue::Choice(self.method.name().to_string()),
        })
    }

    /// Set parameter `name` to `value` after checking it against the table; returns the
    /// value it had before. On error nothing changes.
    pub fn set(&mut self, name: &str, value: &ParamValue) -> Result<ParamValue, WorkbenchError> {
        let info = param_info(name)?;
        info.check(value)?;
        let old = self.get(info.name)?;
        let real = match value {
            ParamValue::Real(x) => *x,
            ParamValue::Integer(i) => *i as f64,
            ParamValue::Choice(_) => f64::NAN,
        };
        let int = match value {
            ParamValue::Integer(i) => *i,
            _ => 0,
        };
        match info.name {
            "kp" => self.kp = real,
            "kd" => self.kd = real,
            "t_traj" => self.t_traj = int,
            "t_final" => self.t_final = int,
            "samples" => self.samples = int,
            "max_iterations" => self.max_iterations = int,
            "repeats" => self.repeats = int,
            "perturb" => self.perturb = real,
            "kl_step" => self.kl_step = real,
            "gps_weight" => self.gps_weight = real,
            "alpha" => self.alpha = real,
            "w_track_log" => self.w_track_log = real,
            "w_track_l2" => self.w_track_l2 = real,
            "w_final_log" => self.w_final_log = real,
            "final_mult" => self.final_mult = real,
            "w_torque" => self.w_torque = real,
            "w_final_vel" => self.w_final_vel = real,
            "fixed_pos_mm" => self.fixed_pos_mm = real,
            "fixed_rot_deg" => self.fixed_rot_deg = real,
            "grasp_pos_mm" => self.grasp_pos_mm = real,
            "grasp_rot_deg" => self.grasp_rot_deg = real,
            "pretrain" => self.pretrain = int,
            "dagger" => self.dagger = int,
            "gps_rounds" => self.gps_rounds = int,
            "seed" => self.seed = int,
            "pretrain_goals" => {
                if let ParamValue::Choice(s) = value
                    && let Some(g) = PretrainGoals::parse(s)
                {
                    self.pretrain_goals = g;
                }
            }
            _ => {
                if let ParamValue::Choice(s) = value {
                    // check() accepted it, so it is one of Method::NAMES.
                    if let Some(m) = Method::parse(s) {
                        self.method = m;
                    }
                }
            }
        }
        Ok(old)
    }
}
