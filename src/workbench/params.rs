//! The workbench's tunable parameters, declared once (`params!`): the struct ([`Params`]) and
//! the table ([`PARAMS`]) of name, unit, range, default and meaning that `help`, validation,
//! completion and the TUI share.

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
    /// Random goals in free space above the task's fixed part, no insertion (the paper's
    /// auxiliary data as section V-B describes it; `--protocol paper`).
    Free,
    /// The task's goal: insertions into the task's fixed part from random starts (more
    /// training placements in all but name).
    Task,
    /// The fixed part moved on the table with its goal: insertions at random goals, never the
    /// evaluated one. The default, and what a session without the parameter reads as
    /// (`docs/decisions.md`, "The generalization run's defaults, measured").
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

/// A real parameter in `[min, max]` (its row in [`PARAMS`]).
const fn real(min: f64, max: f64, default: f64) -> ParamKind {
    ParamKind::Real { min, max, default }
}

/// A whole-number parameter in `min..=max`.
const fn integer(min: u64, max: u64, default: u64) -> ParamKind {
    ParamKind::Integer { min, max, default }
}

/// A parameter that is one of `choices`.
const fn choice(choices: &'static [&'static str], default: &'static str) -> ParamKind {
    ParamKind::Choice { choices, default }
}

/// A type a parameter holds: how it reads as a [`ParamValue`] and back.
trait ParamField: Sized {
    fn to_value(&self) -> ParamValue;
    /// `v` as this type, `None` when it is the wrong kind (the range is checked before).
    fn from_value(v: &ParamValue) -> Option<Self>;
}

impl ParamField for f64 {
    fn to_value(&self) -> ParamValue {
        ParamValue::Real(*self)
    }
    fn from_value(v: &ParamValue) -> Option<f64> {
        match v {
            ParamValue::Real(x) => Some(*x),
            // JSON writes 50.0 as 50 sometimes.
            ParamValue::Integer(i) => Some(*i as f64),
            ParamValue::Choice(_) => None,
        }
    }
}

impl ParamField for u64 {
    fn to_value(&self) -> ParamValue {
        ParamValue::Integer(*self)
    }
    fn from_value(v: &ParamValue) -> Option<u64> {
        match v {
            ParamValue::Integer(i) => Some(*i),
            _ => None,
        }
    }
}

/// [`ParamField`] for enums of named choices, each with `name(self)` and `parse(&str)`.
macro_rules! choice_field {
    ($($t:ty),*) => {$(
        impl ParamField for $t {
            fn to_value(&self) -> ParamValue {
                ParamValue::Choice(self.name().to_string())
            }
            fn from_value(v: &ParamValue) -> Option<$t> {
                match v {
                    ParamValue::Choice(s) => <$t>::parse(s),
                    _ => None,
                }
            }
        }
    )*};
}

choice_field!(Method, PretrainGoals);

/// The table's default of parameter `name` as its field's type.
fn table_default<T: ParamField + Default>(name: &str) -> T {
    PARAMS
        .iter()
        .find(|p| p.name == name)
        .and_then(|p| T::from_value(&p.default_value()))
        .unwrap_or_default()
}

/// Declares the parameters once: each row gives the field's doc and serde attributes, its
/// name and type, unit, kind (range and default) and the one-line meaning `help` prints. From
/// it come [`PARAMS`], [`Params`], its `Default` and [`Params::get`] / [`Params::set`].
macro_rules! params {
    ($(
        $(#[$attr:meta])*
        $name:ident: $ty:ty, $unit:literal, $kind:expr,
            $doc:literal;
    )*) => {
        /// The parameter table, in the order `help` and the TUI list it.
        pub const PARAMS: &[ParamInfo] = &[$(
            ParamInfo { name: stringify!($name), unit: $unit, kind: $kind, doc: $doc },
        )*];

        /// Every parameter of a working session, in SI units except where the name says
        /// otherwise. A session that lacks a parameter reads it as its default.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct Params {
            $( $(#[$attr])* pub $name: $ty, )*
        }

        impl Default for Params {
            /// The table's defaults.
            fn default() -> Self {
                Params { $( $name: table_default(stringify!($name)), )* }
            }
        }

        impl Params {
            /// The current value of parameter `name` (a name from [`PARAMS`]).
            pub fn get(&self, name: &str) -> Result<ParamValue, WorkbenchError> {
                let info = param_info(name)?;
                $( if info.name == stringify!($name) {
                    return Ok(self.$name.to_value());
                } )*
                Err(unknown_param(name))
            }

            /// Set parameter `name` to `value` after checking it against the table; returns
            /// the value it had before. On error nothing changes.
            pub fn set(
                &mut self,
                name: &str,
                value: &ParamValue,
            ) -> Result<ParamValue, WorkbenchError> {
                let info = param_info(name)?;
                info.check(value)?;
                let old = self.get(info.name)?;
                $( if info.name == stringify!($name) {
                    self.$name = ParamField::from_value(value)
                        .ok_or_else(|| info.bad(&value.to_string(), "it is the wrong kind of value"))?;
                } )*
                Ok(old)
            }
        }
    };
}

params! {
    /// Proportional gain of the PD warm start (1/s^2).
    kp: f64, "1/s^2", real(0.0, 10000.0, 50.0),
        "proportional gain Kp of the 20 Hz PD warm start u = G[Kp(q*-q) + Kd(qd*-qd)], the warm start when servo_omega is 0; with the servo it sets the exploration: the variance is scaled by (servo_omega^2 / kp)^2; a task load sets it from controller.kp";
    /// Derivative gain of the PD warm start (1/s).
    kd: f64, "1/s", real(0.0, 1000.0, 9.0),
        "derivative gain Kd of the 20 Hz PD warm start (when servo_omega is 0); a task load sets it from controller.kd";
    /// Natural frequency of the joint servo the PD warm start runs as (rad/s; 0 = none).
    servo_omega: f64, "rad/s", real(0.0, crate::gps::MAX_SERVO_OMEGA, crate::gps::DEFAULT_SERVO_OMEGA),
        "natural frequency omega of the 1 kHz joint servo the PD warm start of mp-ilqg and pd-warm runs as (Kp = omega^2 G, Kd = 2 omega G on the plan), the learned 20 Hz controller adding torque corrections on top; default 25, the mp-pd baseline's servo, so learning starts from the baseline; 0 = no servo, the warm start is the 20 Hz PD of kp and kd; a task load sets it from gps.init.servo_omega";
    /// Reference points along the plan (steps).
    t_traj: u64, "steps", integer(1, 2000, 80),
        "reference points along the motion plan (T = t_traj + t_final); a task load sets it from horizon.t_traj";
    /// Reference points on the goal after the plan (steps).
    t_final: u64, "steps", integer(0, 2000, 20),
        "reference points on the goal after the plan; a task load sets it from horizon.t_final";
    /// Rollouts per iLQG iteration.
    samples: u64, "rollouts", integer(1, 100, 5),
        "rollouts per iLQG iteration (N)";
    /// Iterations `train` runs at most.
    max_iterations: u64, "iterations", integer(1, 1000, 20),
        "iterations `train` runs at most before it gives up (each one `samples` rollouts)";
    /// Executions again of a trained controller (`train`, `experiment fixed-starts`).
    repeats: u64, "executions", integer(0, 1000, 20),
        "times `train` and `experiment fixed-starts` execute the final controller again, without exploration noise, on a cell perturbed as `perturb` says; each execution counts toward repeat successes (0 = none)";
    /// Scale of their perturbations.
    perturb: f64, "1", real(0.0, 100.0, 1.0),
        "scale of the repeated executions' perturbations: friction within 20%, the grasp slipping a quarter of the task's grasp noise, 1% torque error at the servo rate, 14-bit encoders (1 = those, 0 = an exact repeat)";
    /// KL step per time step (nats).
    kl_step: f64, "nats/step", real(0.001, 10.0, 0.5),
        "KL step of the trajectory optimisation per time step (times T); default 0.5, not the reference's 0.2: a part jammed at the rim needs a larger change of the mean trajectory per iteration than 0.2 allows (docs/decisions.md)";
    /// Cost alpha (m^2).
    alpha: f64, "m^2", real(1e-12, 1.0, 1e-5),
        "alpha of the cost l(d) = |d|^2 + log(alpha + |d|^2)";
    /// Weight of the log term of the ramped tracking term.
    w_track_log: f64, "-", real(0.0, 1000.0, 0.1),
        "weight of log(alpha + |d|^2) in the tracking term (ramped linearly over time; d = points - reference, or - goal for the standard cost)";
    /// Weight of the squared term of the ramped tracking term (1/m^2).
    w_track_l2: f64, "1/m^2", real(0.0, 1e6, 1e-4),
        "weight of |d|^2 in the tracking term (ramped linearly over time)";
    /// Weight of the log term at the last step.
    w_final_log: f64, "-", real(0.0, 1000.0, 1.0),
        "weight of log(alpha + |d|^2) at the last step only (the goal term)";
    /// Multiplier of the last-step term.
    final_mult: f64, "-", real(0.0, 10000.0, 10.0),
        "multiplier of the goal term at the last step";
    /// Scale of the per-joint torque weights.
    w_torque: f64, "-", real(0.0, 10000.0, 1.0),
        "scale of the torque cost 0.5 u^T diag(wu) u (wu = 5e-3 / the PR2 per-joint scale, as the reference)";
    /// Weight of the end-effector point velocities at the last step (s^2/m^2).
    w_final_vel: f64, "s^2/m^2", real(0.0, 1e6, 0.0),
        "weight of 0.5 |p_dot|^2 of the end-effector point velocities at the last step (the reference: 0)";
    /// Fixed-part position estimate std. dev. (mm).
    fixed_pos_mm: f64, "mm", real(0.0, 50.0, 2.0),
        "std. dev. of the fixed part's estimated position, per axis; a task load sets it from noise.fixed_pos_mm";
    /// Fixed-part orientation estimate std. dev. (deg).
    fixed_rot_deg: f64, "deg", real(0.0, 30.0, 1.0),
        "std. dev. of the fixed part's estimated orientation, per axis; a task load sets it from noise.fixed_rot_deg";
    /// Grasp position std. dev. (mm).
    grasp_pos_mm: f64, "mm", real(0.0, 50.0, 0.5),
        "std. dev. of the true grasp position against nominal, per axis; a task load sets it from noise.grasp_pos_mm";
    /// Grasp orientation std. dev. (deg).
    grasp_rot_deg: f64, "deg", real(0.0, 30.0, 1.0),
        "std. dev. of the true grasp orientation against nominal, per axis; a task load sets it from noise.grasp_rot_deg";
    /// Auxiliary pre-training placements of `generalize`.
    pretrain: u64, "placements", integer(0, 100, crate::experiment::generalize::DEFAULT_PRETRAIN as u64),
        "auxiliary placements of `generalize` to pre-train on: an iLQG teacher each, from a random start to a random goal (see pretrain_goals; the paper's auxiliary data; 0 = no pre-training)";
    /// Where the auxiliary references of `generalize` end.
    pretrain_goals: PretrainGoals, "-", choice(PretrainGoals::NAMES, "moved"),
        "where the auxiliary references of `generalize` end: moved (the fixed part moved on the table, up to 6 cm and 30 deg, and inserted into: random starts and goals that end in a fit), free (random goals in free space above the fixed part, no insertion), task (the task's goal from random starts: extra insertions at the evaluated goal, training placements in all but name)";
    /// DAgger rounds of `generalize` (a session without the field reads it as 0: none).
    #[serde(default)]
    dagger: u64, "rounds", integer(0, 20, 2),
        "DAgger rounds of `generalize` after cloning: the network drives from every training and auxiliary placement, that placement's teacher relabels the states it visits near its own trajectory, and the network is fine-tuned on all of it (0 = the paper's single supervised step)";
    /// Guided-policy-search rounds of `generalize` after cloning.
    gps_rounds: u64, "rounds", integer(0, 20, 0),
        "guided-policy-search rounds of `generalize` after cloning: each teacher takes an iLQG step whose cost adds gps_weight times its squared distance to the network's action (in the teacher's exploration metric), then the network is fine-tuned on the new teachers (0 = the paper's single supervised step)";
    /// Weight of the network term in the teachers' cost in guided-policy-search rounds.
    gps_weight: f64, "1", real(0.0, 100.0, 0.01),
        "weight of the network term in the teachers' cost in `gps_rounds` (the reference BADMM's initial pol_wt, 0.01)";
    /// Root seed of the seed tree.
    seed: u64, "-", integer(0, u64::MAX, 0),
        "root of every random stream of the later stages (the seed tree)";
    /// Policy-search method.
    method: Method, "-", choice(Method::NAMES, "mp-ilqg"),
        "method: mp-ilqg (plan cost + PD warm start, the paper's), ilqg (goal cost, default init), mp-pd (1 kHz PD on the plan, no learning), mp-cost and pd-warm (the ablations)";
}

/// The row of parameter `name` (case-insensitive), or an error listing the names there are.
pub fn param_info(name: &str) -> Result<&'static ParamInfo, WorkbenchError> {
    let lower = name.to_ascii_lowercase();
    PARAMS
        .iter()
        .find(|p| p.name == lower)
        .ok_or_else(|| unknown_param(name))
}

/// The error for a parameter name there is not, listing the names there are.
fn unknown_param(name: &str) -> WorkbenchError {
    WorkbenchError::UnknownParam {
        name: name.to_string(),
        known: PARAMS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
    }
}
