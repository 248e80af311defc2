//! Motion planning from CAD: the geometric plan the learned controllers track.
//!
//! [`plan`] does, against the ESTIMATED fixed-part pose and the NOMINAL grasp:
//! 1. start configuration: IK of the start pose, the collision-free solution nearest to the
//!    middle of the joint ranges;
//! 2. goal configuration: IK of the estimated goal, the collision-free solution nearest to
//!    the start (resting contact of the part on the fixed part is allowed), or with
//!    [`PlanConfig::goal_seed`] `mid` the one IK finds from the middle of the joint ranges,
//!    the same arm configuration from every start;
//! 3. the narrow passage by disassembly: a straight motion of the part out of the fixed part,
//!    found in the CAD (the task's goal axis first, then the part's and the fixed part's axes,
//!    then evenly spread directions), kept when it frees the part by
//!    [`PlanConfig::retreat_margin`]; followed with the arm by IK along the line, every edge
//!    checked at [`PlanConfig::verify_resolution`] (0.05 mm). Random sampling never plans it;
//! 4. a start resting (within [`PlanConfig::retreat_margin`]) on something is first lifted
//!    straight up by [`PlanConfig::lift`] the same way (IK along the line, every edge checked);
//!    then RRT-Connect ([`Purpose::Planning`] stream) from there to the line's free end, every
//!    edge checked so that no point moves more than [`PlanConfig::resolution`] (0.25 mm)
//!    between checks wherever the clearance is smaller (conservative advancement elsewhere);
//! 5. random shortcutting of the free-space part (the disassembly stretch stays straight);
//! 6. the taught goal and its line: the taught goal is the configuration in which the part,
//!    held with the TRUE grasp, sits where the operator taught it: at its TRUE goal displaced
//!    by the trial's taught-goal error ([`TrialGeometry::taught_offset`], world frame; the
//!    part's play in the fit while it is taught plus the arm's repeatability), by IK from the
//!    planned goal configuration. The physics still measures the distance to the true goal.
//!    The insertion line is followed again from it (IK, no collision checks: it lies in the
//!    true cell, which the estimated world does not describe) with the part's taught
//!    orientation, along the axis of `fused_axis`: the estimated axis turned toward the one
//!    the taught pose implies through the nominal grasp, by the share of the two estimates'
//!    variances, so that the line is tilted by less than either error alone (its tilt times
//!    the depth is what lands a part on the fixed part's face). The difference between that
//!    line's free end and the planned one is ramped in over the free-space part with a
//!    smoothstep of the arc length (0 at the start, whose configuration is the arm's real
//!    one, 1 at the line's free end). When the arm cannot follow the new line, the planned
//!    line offset by `dq = q_taught - q_goal` is used instead. The reference ends exactly at
//!    the taught goal;
//! 7. time parametrisation ([`Trajectory`], trapezoidal within the velocity limits and
//!    [`PlanConfig::accel_limit`]) and the [`Reference`]: `T_traj` points equally spaced by
//!    joint-space arc length along the offset path (the first at the start, the last on the
//!    taught goal), then `T_final` points on the taught goal. Arc length in joint space rather
//!    than the part's Cartesian path: the controllers track joint references, and the
//!    insertion stretch (a few cm of a path of a metre or more) then gets few points, which
//!    is what the paper's reference does too. [`PlanConfig::rest_steps`] > 0 instead stops
//!    the reference at the top of the approach line for that many points (free motion from
//!    rest to rest, then the line at constant speed, or as [`PlanConfig::line_points`] and
//!    [`PlanConfig::line_ramp_steps`] shape it). Where the line's tilt can leave the part
//!    further off the hole's axis at the entry than the entry captures (a sharp edge captures
//!    only the clearance per side), the reference then sweeps a spiral pressed onto the entry,
//!    out and back in a press deeper, before it goes on down ([`PlanConfig::search_sigmas`],
//!    [`Plan::entry_search`]); its points come on top of the `T_traj`.

mod disassembly;
mod path;
mod rrt;

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector3};

pub use path::{
    Trajectory, cumulative, dist, equal_arclength_points, equal_chord_points, path_length,
};
// Internal steps of the path smoothing, public for the tests in tests/it only.
#[doc(hidden)]
pub use path::{at_arclength, simplify};

use crate::robot::{IkOptions, RobotModel};
use crate::scene::{
    AssetError, CollisionWorld, SceneError, TaskAssets, TrialGeometry, WorldConfig, WorldScratch,
    load_assets,
};
use crate::seed::{Purpose, SeedTree};
use crate::task::{LoadedTask, PoseSpec, TaskError};

/// Settings of the planner (task file `[plan]`, all optional).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanConfig {
    /// Largest motion of any point of the moving shapes between collision checks of an edge
    /// where the clearance is smaller (m). Default 0.25e-3.
    pub resolution: f64,
    /// Resolution of the checks of the disassembly stretch and of path verification (m).
    /// Default 0.05e-3.
    pub verify_resolution: f64,
    /// RRT-Connect extension step in joint space (rad, Euclidean). Default 0.3.
    pub step: f64,
    /// RRT-Connect iteration limit. Default 20000.
    pub max_iterations: usize,
    /// RRT-Connect time limit (s). Default 10.
    pub max_time_s: f64,
    /// Shortcutting attempts. Default 40.
    pub shortcut_iterations: usize,
    /// The disassembly motion must take the part this far from the fixed part (m). Default 5e-3.
    pub retreat_margin: f64,
    /// Longest disassembly motion tried (m). Default 0.3.
    pub max_retreat: f64,
    /// The approach (m): the straight disassembly line is continued this far past the point
    /// where it frees the part (when the arm can follow it there without collision), so that
    /// the reference comes down a straight line onto the fixed part. Default 0.04. A tracker
    /// lags behind a reference that turns a corner; the straight approach gives it the
    /// distance to settle back onto the line before the part reaches the rim
    /// (`docs/decisions.md`, "The approach line").
    #[serde(default = "default_approach")]
    pub approach: f64,
    /// Spacing of the IK waypoints along the disassembly line (m). Default 1e-3.
    pub line_step: f64,
    /// Largest change of a joint between two waypoints of the line (rad): more is a change of
    /// IK branch. Default 0.05.
    pub max_joint_jump: f64,
    /// Evenly spread directions tried after the axes. Default 64.
    pub sampled_directions: usize,
    /// Path acceleration of the time parametrisation (rad/s^2). Default 2.
    pub accel_limit: f64,
    /// Reference points (of 0.05 s) spent at rest at the top of the approach line, before the
    /// descent. 0 (the default) spreads the `T_traj` points in equal joint-space chords over
    /// the whole path: constant speed from the first point to the goal, turning onto the line
    /// at full speed. N > 0: the free motion is a smoothstep in arc length (it starts from
    /// rest and comes to rest at the line's top), N points hold there, then the line at
    /// constant speed; the free motion and the line share the remaining `T_traj - N` points
    /// by arc length, as equal chords would (or as `line_points` and `line_ramp_steps`
    /// say). A tracker then starts the descent settled on the line instead of swinging off it
    /// at the turn (a rest of about the PD warm start's settling time, see `approach`; why it
    /// is not the default: `docs/decisions.md`, "The built-in tasks' own settings").
    pub rest_steps: usize,
    /// With `rest_steps` > 0: reference points given to the line after the rest (0, the
    /// default: its share of the arc length, as equal chords would give it). The line is the
    /// descent onto and into the fixed part, a few cm of a path of a metre or more in joint
    /// space, so by arc length it gets few points and a descent speed that depends on the
    /// start (u_shape: 20 points for 102 mm, 0.1 m/s, from the hard start; 0.17 m/s from some
    /// placements); a fixed count gives every start the same descent, and leaves the other
    /// points to the free motion, which then goes faster.
    pub line_points: usize,
    /// With `rest_steps` > 0: the line's speed ramps up from rest over its first this many
    /// points (a smoothstep of the speed) instead of starting at full speed (0, the default).
    pub line_ramp_steps: usize,
    /// Which configuration the goal's IK starts from, and so which of the arm's goal
    /// configurations (a 7-DoF arm has a one-parameter family of them, its self-motion) the
    /// plan inserts in: `start` (the default) takes the collision-free solution nearest to
    /// the start configuration, so each start inserts in its own arm configuration; `mid`
    /// takes the one IK's descent from the middle of the joint ranges finds (then the others
    /// by their distance to it), the same for every start, so
    /// the approach line and the insertion are the same joint motion from anywhere (what a
    /// learned insertion needs to transfer between placements).
    pub goal_seed: GoalSeed,
    /// A start closer than `retreat_margin` to anything is first lifted straight up (world
    /// +z) by this much (m), like the disassembly line, so that random sampling never works
    /// in the sub-millimetre gap above the table. 0 turns it off. Default 0.01.
    pub lift: f64,
    /// The entry search: how many standard deviations of the part's offset from the hole's
    /// axis where it meets the entry the reference sweeps there, in a spiral pressed
    /// `search_press` below the entry, when that is more than the entry's capture radius
    /// measured on the CAD ([`crate::cad::capture_radius`]: the clearance per side, plus the
    /// chamfers'). The offset is the insertion line's tilt (`[noise]` fixed_rot_deg and
    /// grasp_rot_deg, fused) times the depth, with the taught goal's `taught_pos_mm`. The
    /// spiral's turns are `search_pitch` capture radii apart and it moves one capture radius
    /// per reference point, so it passes within the capture radius of every offset it covers;
    /// its points are added to the reference. 0 turns it off. Default 3 (98.9% of the offsets).
    pub search_sigmas: f64,
    /// Distance between the search spiral's turns, in capture radii: at most 2 leaves no
    /// offset between turns further than a capture radius from the spiral; less sweeps each
    /// offset with more margin, on more reference points. Default 1.6.
    pub search_pitch: f64,
    /// How far below the entry the search's spiral lies (m): what the tracker presses the
    /// part onto the entry's face with while it sweeps. Default (unset): the entry's capture
    /// radius, deep enough to hold a part that has dropped in, and light enough that the
    /// friction of the press (mu times the tracker's force) lags the part behind the spiral by
    /// a fraction of the capture radius, not by more than it.
    pub search_press: Option<f64>,
    /// Passes of the spiral, pass k at k times `search_press` below the entry, out and back in
    /// by turns: a part whose grasp has slipped along the axis by a fraction of the press
    /// meets the face too lightly or too hard in one pass, and right in another; a part that
    /// has dropped in stays in, each pass lying deeper. Default 2.
    pub search_passes: usize,
    /// Inverse kinematics settings.
    pub ik: IkOptions,
    /// Collision world settings.
    pub world: WorldConfig,
}

/// Where the goal configuration's IK starts ([`PlanConfig::goal_seed`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GoalSeed {
    /// The start configuration: the goal solution nearest to it.
    #[default]
    Start,
    /// The middle of the joint ranges: one goal configuration for every start.
    Mid,
}

fn default_approach() -> f64 {
    0.04
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            resolution: 0.25e-3,
            verify_resolution: 0.05e-3,
            step: 0.3,
            max_iterations: 20_000,
            max_time_s: 10.0,
            shortcut_iterations: 40,
            retreat_margin: 5e-3,
            max_retreat: 0.3,
            approach: default_approach(),
            line_step: 1e-3,
            max_joint_jump: 0.05,
            sampled_directions: 64,
            accel_limit: 2.0,
            rest_steps: 0,
            line_points: 0,
            line_ramp_steps: 0,
            goal_seed: GoalSeed::Start,
            lift: 0.01,
            search_sigmas: 3.0,
            search_press: None,
            search_passes: 2,
            search_pitch: 1.6,
            ik: IkOptions::default(),
            world: WorldConfig::default(),
        }
    }
}

impl PlanConfig {
    /// The task's `[plan]` table over the defaults.
    pub fn from_task(task: &LoadedTask) -> Result<PlanConfig, PlanError> {
        let cfg: PlanConfig = match &task.spec.plan {
            None => PlanConfig::default(),
            Some(t) => t
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| PlanError::Config {
                    field: "plan".into(),
                    value: String::new(),
                    reason: e.to_string(),
                })?,
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every value's range.
    pub fn validate(&self) -> Result<(), PlanError> {
        let pos = |field: &str, v: f64, max: f64| {
            if v > 0.0 && v <= max && v.is_finite() {
                Ok(())
            } else {
                Err(PlanError::Config {
                    field: format!("plan.{field}"),
                    value: v.to_string(),
                    reason: format!("must be in (0, {max}]"),
                })
            }
        };
        pos("resolution", self.resolution, 0.01)?;
        pos("verify_resolution", self.verify_resolution, self.resolution)?;
        pos("step", self.step, 3.0)?;
        pos("max_time_s", self.max_time_s, 3600.0)?;
        pos("retreat_margin", self.retreat_margin, 0.5)?;
        pos("max_retreat", self.max_retreat, 2.0)?;
        if !(self.approach.is_finite() && (0.0..=0.5).contains(&self.approach)) {
            return Err(PlanError::Config {
                field: "plan.approach".into(),
                value: self.approach.to_string(),
                reason: "must be in [0, 0.5] m (0 turns the approach off)".into(),
            });
        }
        pos("line_step", self.line_step, 0.05)?;
        pos("max_joint_jump", self.max_joint_jump, 1.0)?;
        pos("accel_limit", self.accel_limit, 100.0)?;
        let range = |field: &str, v: f64, max: f64, unit: &str, off: &str| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(PlanError::Config {
                    field: format!("plan.{field}"),
                    value: v.to_string(),
                    reason: format!("must be in [0, {max}]{unit} ({off})"),
                })
            }
        };
        range(
            "search_sigmas",
            self.search_sigmas,
            6.0,
            "",
            "0 turns the search off",
        )?;
        if !(1..=4).contains(&self.search_passes) {
            return Err(PlanError::Config {
                field: "plan.search_passes".into(),
                value: self.search_passes.to_string(),
                reason: "must be 1 to 4 (e.g. 2)".into(),
            });
        }
        if let Some(press) = self.search_press {
            range(
                "search_press",
                press,
                0.01,
                " m",
                "leave it out for the capture radius",
            )?;
        }
        if !(self.search_pitch.is_finite() && (0.25..=2.0).contains(&self.search_pitch)) {
            return Err(PlanError::Config {
                field: "plan.search_pitch".into(),
                value: self.search_pitch.to_string(),
                reason: "must be in [0.25, 2] capture radii (e.g. 1.6)".into(),
            });
        }
        Ok(())
    }
}

/// Why no plan was made. Each names the configuration, the objects or the joints concerned and
/// says what to change. The first five are bad input (the CLI exits 2).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The task's files could not be loaded (the loader's message: file and fix).
    #[error("{0}")]
    Asset(String),
    /// The collision world could not be built.
    #[error("{0}")]
    Scene(#[from] SceneError),
    /// The task file is wrong (e.g. an unknown start).
    #[error("{0}")]
    Task(String),
    /// A planner setting is out of range.
    #[error("{field} = {value}: {reason}")]
    Config {
        /// The field (`plan.step`).
        field: String,
        /// Its value.
        value: String,
        /// The range or parse error.
        reason: String,
    },
    /// No arm configuration holds the part at the start pose.
    #[error(
        "start '{start}' (part at {pose:?}) is out of reach: {reason}. Move the start closer to the arm or change its orientation"
    )]
    StartUnreachable {
        /// Start name.
        start: String,
        /// The part pose asked for.
        pose: PoseSpec,
        /// The IK failure (closest error, joints at their limits).
        reason: String,
    },
    /// Every configuration holding the part at the start collides.
    #[error(
        "start '{start}' is in collision in all {solutions} IK solutions: {}. Move the start pose away from them",
        pairs_text(pairs)
    )]
    StartInCollision {
        /// Start name.
        start: String,
        /// IK solutions tried.
        solutions: usize,
        /// Colliding object pairs in the solution nearest to the neutral configuration.
        pairs: Vec<(String, String)>,
    },
    /// No arm configuration holds the part at the (estimated) goal.
    #[error(
        "the goal (part at {pose:?}) is out of reach: {reason}. Move the fixed part closer to the arm"
    )]
    GoalUnreachable {
        /// The part pose asked for.
        pose: PoseSpec,
        /// The IK failure (closest error, joints at their limits).
        reason: String,
    },
    /// Every configuration holding the part at the goal collides.
    #[error(
        "the goal is in collision in all {solutions} IK solutions: {}. Change the grasp so the hand clears the fixed part",
        pairs_text(pairs)
    )]
    GoalInCollision {
        /// IK solutions tried.
        solutions: usize,
        /// Colliding object pairs in the solution nearest to the start.
        pairs: Vec<(String, String)>,
    },
    /// No straight motion takes the part out of the fixed part, or the arm cannot follow one.
    #[error("no straight disassembly found: the planner plans the narrow passage as a straight motion out of the fixed part and this task has none it could follow. Tried: {}", tried.join("; "))]
    NoDisassembly {
        /// What was tried and why each failed.
        tried: Vec<String>,
    },
    /// RRT-Connect found no path within its limits.
    #[error(
        "no path from start '{start}' to the free end of the disassembly motion after {iterations} iterations, {elapsed_s:.2} s, {nodes} nodes; raise plan.max_iterations / plan.max_time_s or move the start"
    )]
    NoPath {
        /// Start name.
        start: String,
        /// Iterations made.
        iterations: usize,
        /// Time spent (s).
        elapsed_s: f64,
        /// Nodes in both trees.
        nodes: usize,
    },
    /// The reference would move a joint faster than its limit.
    #[error(
        "the reference moves joint '{joint}' at {speed:.3} rad/s, above its limit {limit:.3} rad/s; raise horizon.t_traj (now {t_traj})"
    )]
    TooFast {
        /// The joint.
        joint: String,
        /// Its reference speed.
        speed: f64,
        /// Its limit.
        limit: f64,
        /// Reference points along the path.
        t_traj: usize,
    },
    /// The robot has more joints than the planner's nearest-neighbour trees hold.
    #[error("the robot has {dof} joints; the planner handles at most {max}")]
    TooManyJoints {
        /// Joints of the robot.
        dof: usize,
        /// The most supported.
        max: usize,
    },
}

impl PlanError {
    /// True when the error is bad input (unknown start, unreachable or colliding start or
    /// goal, bad settings): the CLI exits 2 for these.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, PlanError::NoPath { .. } | PlanError::TooFast { .. })
    }

    /// True when the failure comes from the trial's estimate of the cell (the goal, the
    /// disassembly line, the path or the reference's speed), not from the task's files or
    /// settings or its start, which are the same in every trial: an experiment counts such a
    /// trial as failed instead of stopping.
    pub fn depends_on_trial(&self) -> bool {
        matches!(
            self,
            PlanError::GoalUnreachable { .. }
                | PlanError::GoalInCollision { .. }
                | PlanError::NoDisassembly { .. }
                | PlanError::NoPath { .. }
                | PlanError::TooFast { .. }
        )
    }
}

fn pairs_text(p: &[(String, String)]) -> String {
    if p.is_empty() {
        return "(no pair named)".into();
    }
    p.iter()
        .map(|(a, b)| format!("{a} with {b}"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl From<AssetError> for PlanError {
    fn from(e: AssetError) -> Self {
        PlanError::Asset(e.to_string())
    }
}

impl From<TaskError> for PlanError {
    fn from(e: TaskError) -> Self {
        PlanError::Task(e.to_string())
    }
}

/// The straight disassembly motion that was used.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Disassembly {
    /// Direction the part leaves in (world frame, unit).
    pub direction: [f64; 3],
    /// Where the direction came from ("goal.axis", "fixed part +z axis", ...).
    pub source: String,
    /// Travel from the goal to the free end (m).
    pub length: f64,
    /// Candidates tried before it, with why they failed.
    pub rejected: Vec<String>,
}

/// The reference the controllers track: `T_traj` points along the plan, then `T_final`
/// points on the taught goal, in joint space and as end-effector points.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reference {
    /// Control period (s).
    pub dt: f64,
    /// Points along the path.
    pub t_traj: usize,
    /// Points on the goal.
    pub t_final: usize,
    /// q*(t) for t = 0..T (rad or m).
    pub q: Vec<Vec<f64>>,
    /// qd*(t): central differences of q* over dt (rad/s), 0 on the goal.
    pub qd: Vec<Vec<f64>>,
    /// The task's three end-effector points (world, m) at q*(t) with the nominal grasp:
    /// `[x0, y0, z0, x1, y1, z1, x2, y2, z2]`.
    pub ee: Vec<[f64; 9]>,
    /// First reference index on the disassembly (insertion) stretch.
    pub insertion_start: usize,
}

/// A motion plan.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plan {
    /// Start configuration.
    pub q_start: Vec<f64>,
    /// Goal configuration against the estimate.
    pub q_goal: Vec<f64>,
    /// The taught goal: the part, with the true grasp, at its true goal displaced by the
    /// trial's taught-goal error ([`TrialGeometry::goal_taught`]).
    pub q_taught: Vec<f64>,
    /// The planned path against the estimate (start to goal).
    pub path: Vec<Vec<f64>>,
    /// Index in `path` where the straight disassembly stretch begins (its free end).
    pub insertion_start: usize,
    /// The path with the taught-goal offset blended in (what the reference samples).
    pub offset_path: Vec<Vec<f64>>,
    /// The disassembly motion.
    pub disassembly: Disassembly,
    /// Time parametrisation of `offset_path`.
    pub trajectory: Trajectory,
    /// The reference.
    pub reference: Reference,
    /// Joint-space length of `path` (rad).
    pub path_length_rad: f64,
    /// RRT-Connect iterations (0 when the direct edge was free).
    pub rrt_iterations: usize,
    /// Shortcuts taken.
    pub shortcuts: usize,
    /// The reference's search at the entry, when it has one ([`PlanConfig::search_sigmas`]).
    #[serde(default)]
    pub entry_search: Option<EntrySearch>,
}

/// The spiral a reference sweeps at the entry ([`PlanConfig::search_sigmas`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EntrySearch {
    /// Reference index of its first point (on the insertion line, its centre).
    pub start: usize,
    /// Reference points it adds (one per control period).
    pub points: usize,
    /// How far off the insertion line it reaches (mm).
    pub radius_mm: f64,
    /// The entry's capture radius measured on the CAD (mm).
    pub capture_mm: f64,
    /// Standard deviation of the part's offset at the entry it covers (mm, per direction).
    pub sigma_mm: f64,
    /// How far below the entry its first pass lies (mm; [`PlanConfig::search_press`]); a plan
    /// document without the field reads as 1 mm.
    #[serde(default = "one")]
    pub press_mm: f64,
    /// Its passes ([`PlanConfig::search_passes`]); a plan document without the field reads
    /// as one pass.
    #[serde(default = "one_pass")]
    pub passes: usize,
}

/// 1.0, the serde default of [`EntrySearch::press_mm`].
fn one() -> f64 {
    1.0
}

/// 1, the serde default of [`EntrySearch::passes`].
fn one_pass() -> usize {
    1
}

/// What a plan starts from.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    /// Name of the start (for messages).
    pub start_name: String,
    /// The part's pose in the world at the start.
    pub start_pose: Isometry3<f64>,
    /// True and estimated geometry of the trial.
    pub trial: TrialGeometry,
    /// Points along the path.
    pub t_traj: usize,
    /// Points on the goal.
    pub t_final: usize,
    /// Control period (s).
    pub dt: f64,
    /// The pose errors the plan allows for: they weigh the fused insertion axis and size the
    /// entry search (the task's `[noise]`, not the trial's: `docs/decisions.md`, "The
    /// planner's noise is the task's, not the run's").
    pub noise: crate::task::NoiseSpec,
}

fn pose_spec(iso: &Isometry3<f64>) -> PoseSpec {
    PoseSpec::from_isometry(iso)
}

/// The end-effector points of `ee_points` (part frame) at `q` with `grasp`.
pub fn ee_points(
    robot: &RobotModel,
    q: &[f64],
    grasp: &Isometry3<f64>,
    pts: &[[f64; 3]; 3],
) -> [f64; 9] {
    let part = robot.tip_pose(q) * grasp;
    let mut out = [0.0; 9];
    for (k, p) in pts.iter().enumerate() {
        let w = part * Point3::new(p[0], p[1], p[2]);
        out[3 * k] = w.x;
        out[3 * k + 1] = w.y;
        out[3 * k + 2] = w.z;
    }
    out
}

/// Plan for `req` in `world` (built for the trial's ESTIMATED fixed pose and the NOMINAL
/// grasp), deterministically from `seed`.
pub fn plan(
    assets: &TaskAssets,
    spec: &crate::task::TaskSpec,
    world: &CollisionWorld,
    req: &PlanRequest,
    cfg: &PlanConfig,
    seed: SeedTree,
) -> Result<Plan, PlanError> {
    cfg.validate()?;
    let robot = world.robot();
    let dof = robot.dof();
    if dof > rrt::KD_DIM {
        return Err(PlanError::TooManyJoints {
            dof,
            max: rrt::KD_DIM,
        });
    }
    let mut s = world.scratch();

    // 1. Start configuration.
    let mid = robot.mid_config();
    let q_start = start_configuration(world, req, cfg, (&seed, &mid), &mut s)?;

    // 2. Goal configurations (estimated goal, nominal grasp), nearest to the start first.
    let (goal_est, free_goals) =
        goal_configurations(world, req, cfg, (spec, &seed, &mid, &q_start), &mut s)?;

    // 3. Disassembly: directions that free the part in the CAD, then the arm along the line.
    let chosen = find_disassembly(world, spec, cfg, (&seed, &goal_est, &free_goals), &mut s)?;
    let q_goal = chosen.line[0].clone();
    let q_retreat = chosen.line[chosen.line.len() - 1].clone();

    // 3b. Lift a start that sits (almost) on something straight up.
    let lift_path = lift_start(world, req, cfg, (&seed, &q_start), &mut s);
    let q_lifted = lift_path[lift_path.len() - 1].clone();

    // 4. and 5. RRT-Connect from the (lifted) start to the line's free end, shortcut.
    let (free_path, rrt_iterations, shortcuts) =
        free_space_path(world, req, cfg, (&seed, &q_lifted, &q_retreat), &mut s)?;
    let mut full = lift_path;
    full.extend(free_path.into_iter().skip(1));
    let insertion_start = full.len() - 1;
    full.extend(chosen.line.iter().rev().skip(1).cloned());

    // 6. Taught goal and offset: the true goal displaced by the taught-goal error.
    let taught = taught_path(
        assets,
        world,
        (req, spec, cfg),
        &seed,
        (&chosen, &goal_est),
        (&full, insertion_start),
        &mut s,
    )?;

    // 7. Time parametrisation and reference.
    let (trajectory, reference, search_start) = time_and_reference(world, req, spec, cfg, &taught)?;

    Ok(Plan {
        path_length_rad: path::path_length(&full),
        q_start,
        q_goal,
        q_taught: taught.q_taught,
        path: full,
        insertion_start,
        offset_path: taught.offset_path,
        disassembly: Disassembly {
            direction: [chosen.cand.dir.x, chosen.cand.dir.y, chosen.cand.dir.z],
            source: chosen.cand.source,
            length: chosen.length,
            rejected: chosen.tried,
        },
        trajectory,
        rrt_iterations,
        shortcuts,
        entry_search: taught
            .search
            .zip(search_start)
            .map(|(e, start)| EntrySearch { start, ..e.summary }),
        reference,
    })
}

/// The path toward the taught goal (phase 6 of [`plan`]): the taught goal, the path offset
/// toward it, and the entry search along its insertion line.
struct TaughtPath {
    /// The taught configuration, the path's last point.
    q_taught: Vec<f64>,
    /// The path offset toward `q_taught`.
    offset_path: Vec<Vec<f64>>,
    /// Index on `offset_path` where the insertion stretch starts.
    ins_off: usize,
    /// The entry search, when there is one.
    search: Option<EntrySearchPoints>,
    /// The entry search's place on `offset_path`: the indices of its centre and where the
    /// path resumes after it.
    search_at: Option<(usize, usize)>,
}

/// Phase 6 of [`plan`]: the taught goal reached from the `chosen` disassembly (its line from
/// the estimated goal `goal_est`), `full` offset toward it from `insertion_start`, and the
/// entry search on the taught line (stream `[6]`).
fn taught_path(
    assets: &TaskAssets,
    world: &CollisionWorld,
    (req, spec, cfg): (&PlanRequest, &crate::task::TaskSpec, &PlanConfig),
    seed: &SeedTree,
    (chosen, goal_est): (&Chosen, &Isometry3<f64>),
    (full, insertion_start): (&[Vec<f64>], usize),
    s: &mut WorldScratch,
) -> Result<TaughtPath, PlanError> {
    let mut rng = seed.rng(Purpose::Planning, &[6]);
    let taught_opts = IkOptions {
        null_space_gain: 0.0,
        ..cfg.ik.clone()
    };
    let inputs = TaughtInputs {
        req,
        spec,
        cfg,
        taught_opts: &taught_opts,
    };
    let taught = taught_goal(
        world,
        inputs,
        (&chosen.cand, chosen.length, &chosen.line, goal_est),
        &mut rng,
        s,
    )?;
    let mut offset_path =
        offset_toward_taught(full, insertion_start, taught.line.as_ref(), &taught.dq);
    let ins_off = offset_path.len() - (full.len() - insertion_start);
    let search = taught_entry_search(assets, world, inputs, &taught, chosen.length, &mut rng);
    let search_at = search.as_ref().map(|e| {
        let last = offset_path.len() - 1;
        (last - e.line_index, last - e.resume_index)
    });
    if let Some(last) = offset_path.last_mut() {
        // Exactly the taught goal (no rounding from a + (b - a)).
        last.clone_from(&taught.q_taught);
    }
    Ok(TaughtPath {
        q_taught: taught.q_taught,
        offset_path,
        ins_off,
        search,
        search_at,
    })
}

/// What the taught goal's steps read: the request, the task, the planner's settings, and the
/// IK options of the taught goal (the planner's, without null-space motion).
#[derive(Clone, Copy)]
struct TaughtInputs<'a> {
    req: &'a PlanRequest,
    spec: &'a crate::task::TaskSpec,
    cfg: &'a PlanConfig,
    taught_opts: &'a IkOptions,
}

/// The entry search along the taught goal's insertion line (of `length` m), when the arm can
/// follow that line, [`PlanConfig::search_sigmas`] asks for one and the goal has a capture
/// radius.
fn taught_entry_search(
    assets: &TaskAssets,
    world: &CollisionWorld,
    inputs: TaughtInputs<'_>,
    taught: &Taught,
    length: f64,
    rng: &mut crate::seed::Rng,
) -> Option<EntrySearchPoints> {
    match &taught.line {
        Some(l) if inputs.cfg.search_sigmas > 0.0 => {
            let capture = assets.capture_radius(&inputs.spec.goal);
            let on_line = LineFrame {
                line: l,
                part_taught: &taught.part_taught,
                axis: &taught.axis_fused,
                length,
            };
            capture.and_then(|c| {
                entry_search(
                    (world.robot(), inputs.taught_opts),
                    (&inputs.req.noise, inputs.spec.goal.depth),
                    inputs.cfg,
                    &on_line,
                    (c, world.grasp()),
                    rng,
                )
            })
        }
        _ => None,
    }
}

/// Phase 7 of [`plan`]: the offset path timed under the joints' velocity limits and
/// `cfg.accel_limit`, the reference along it with the entry search spliced in, and the index
/// of the search's first reference point.
fn time_and_reference(
    world: &CollisionWorld,
    req: &PlanRequest,
    spec: &crate::task::TaskSpec,
    cfg: &PlanConfig,
    taught: &TaughtPath,
) -> Result<(Trajectory, Reference, Option<usize>), PlanError> {
    let robot = world.robot();
    let vel: Vec<f64> = robot.joints.iter().map(|j| j.velocity).collect();
    let trajectory = Trajectory::new(&taught.offset_path, &vel, cfg.accel_limit);
    let (reference, search_start) = make_reference(
        robot,
        &taught.offset_path,
        taught.ins_off,
        &taught.q_taught,
        world.grasp(),
        &spec.grasped.ee_points,
        req,
        cfg.rest_steps,
        (cfg.line_points, cfg.line_ramp_steps),
        taught
            .search_at
            .zip(taught.search.as_ref())
            .map(|((at, resume), e)| SearchSplice {
                at,
                resume,
                q: &e.q,
            }),
    )?;
    Ok((trajectory, reference, search_start))
}

/// The taught goal's side of [`plan`] (phase 6): the taught configuration, the part's pose
/// there, the insertion axis fused from both estimates, the insertion line from the taught
/// goal along it (None when the arm cannot follow it), and the offset `dq` from the estimated
/// line's free end (from the estimated goal without a taught line).
struct Taught {
    q_taught: Vec<f64>,
    part_taught: Isometry3<f64>,
    axis_fused: nalgebra::Unit<Vector3<f64>>,
    line: Option<Vec<Vec<f64>>>,
    dq: Vec<f64>,
}

/// [`Taught`]: the true goal displaced by the taught-goal error, reached by IK from the
/// estimated goal's configuration (`line[0]`) with `taught_opts`.
fn taught_goal(
    world: &CollisionWorld,
    inputs: TaughtInputs<'_>,
    (cand, length, line, goal_est): (&crate::cad::Candidate, f64, &[Vec<f64>], &Isometry3<f64>),
    rng: &mut crate::seed::Rng,
    s: &mut WorldScratch,
) -> Result<Taught, PlanError> {
    let TaughtInputs {
        req,
        spec,
        cfg,
        taught_opts,
    } = inputs;
    let robot = world.robot();
    let grasp = *world.grasp();
    let (q_goal, q_retreat) = (&line[0], &line[line.len() - 1]);
    let goal_taught = req.trial.goal_taught(spec);
    let goal_taught_tip = goal_taught * req.trial.grasp_true.inverse();
    let taught = robot
        .ik(&goal_taught_tip, taught_opts, rng, Some(q_goal))
        .map_err(|e| PlanError::GoalUnreachable {
            pose: pose_spec(&goal_taught),
            reason: format!("(the taught goal, for the taught configuration) {e}"),
        })?;
    let q_taught = taught.q;
    // The insertion line from the taught goal along the fused axis, when the arm can follow
    // it; else the estimated line offset by the constant dq.
    let part_taught = robot.tip_pose(&q_taught) * grasp;
    let axis_fused = fused_axis(&cand.dir, goal_est, &part_taught, &req.noise);
    let taught_line = disassembly::follow_line(
        world,
        &q_taught,
        &disassembly::PartLine {
            goal: &part_taught,
            dir: &axis_fused,
            length,
        },
        &disassembly::LineSteps::of(cfg, cfg.verify_resolution),
        rng,
        s,
        disassembly::LineCheck::None,
    )
    .ok()
    .filter(|l| l.len() == line.len());
    let dq: Vec<f64> = match &taught_line {
        Some(l) => l[l.len() - 1]
            .iter()
            .zip(q_retreat)
            .map(|(a, b)| a - b)
            .collect(),
        None => q_taught.iter().zip(q_goal).map(|(a, b)| a - b).collect(),
    };
    Ok(Taught {
        q_taught,
        part_taught,
        axis_fused,
        line: taught_line,
        dq,
    })
}

/// Phases 4 and 5 of [`plan`]: RRT-Connect through free space from `q_lifted` to the
/// disassembly line's free end `q_retreat` (stream `[4]`), then shortcut and simplified
/// (stream `[5]`). Returns the path, the RRT's iterations and the shortcuts taken.
fn free_space_path(
    world: &CollisionWorld,
    req: &PlanRequest,
    cfg: &PlanConfig,
    (seed, q_lifted, q_retreat): (&SeedTree, &[f64], &[f64]),
    s: &mut WorldScratch,
) -> Result<(Vec<Vec<f64>>, usize, usize), PlanError> {
    let robot = world.robot();
    // 4. RRT-Connect from the (lifted) start to the line's free end.
    let r = rrt::Rrt {
        world,
        step: cfg.step,
        resolution: cfg.resolution,
        max_iterations: cfg.max_iterations,
        max_time_s: cfg.max_time_s,
        limits: robot.sampling_limits(),
    };
    let mut rng = seed.rng(Purpose::Planning, &[4]);
    let (mut free_path, stats) =
        r.solve(q_lifted, q_retreat, &mut rng)
            .map_err(|st| PlanError::NoPath {
                start: req.start_name.clone(),
                iterations: st.iterations,
                elapsed_s: st.elapsed_s,
                nodes: st.nodes,
            })?;

    // 5. Shortcutting (free-space part only).
    let mut rng = seed.rng(Purpose::Planning, &[5]);
    let shortcuts = path::shortcut(
        &mut free_path,
        world,
        cfg.resolution,
        cfg.shortcut_iterations,
        &mut rng,
        s,
    );
    path::simplify(&mut free_path, 1e-9);
    Ok((free_path, stats.iterations, shortcuts))
}

/// Phase 1 of [`plan`]: the start configuration, the first collision-free IK solution of the
/// start pose from the middle of the joint ranges `mid` (stream `[1]`).
fn start_configuration(
    world: &CollisionWorld,
    req: &PlanRequest,
    cfg: &PlanConfig,
    (seed, mid): (&SeedTree, &[f64]),
    s: &mut WorldScratch,
) -> Result<Vec<f64>, PlanError> {
    let robot = world.robot();
    let grasp = *world.grasp();
    let mut rng = seed.rng(Purpose::Planning, &[1]);
    let start_tip = req.start_pose * grasp.inverse();
    let sols = robot
        .ik_all(&start_tip, &cfg.ik, &mut rng, Some(mid))
        .map_err(|e| PlanError::StartUnreachable {
            start: req.start_name.clone(),
            pose: pose_spec(&req.start_pose),
            reason: e.to_string(),
        })?;
    match sols.iter().find(|sl| world.is_free(&sl.q, s)) {
        Some(sl) => Ok(sl.q.clone()),
        None => Err(PlanError::StartInCollision {
            start: req.start_name.clone(),
            solutions: sols.len(),
            pairs: world.colliding_pairs(&sols[0].q, s),
        }),
    }
}

/// Phase 2 of [`plan`]: the estimated goal (the trial's estimate, nominal grasp) and its
/// collision-free IK solutions, nearest to the IK seed `cfg.goal_seed` names first (stream
/// `[2]`).
fn goal_configurations(
    world: &CollisionWorld,
    req: &PlanRequest,
    cfg: &PlanConfig,
    (spec, seed, mid, q_start): (&crate::task::TaskSpec, &SeedTree, &[f64], &[f64]),
    s: &mut WorldScratch,
) -> Result<(Isometry3<f64>, Vec<Vec<f64>>), PlanError> {
    let robot = world.robot();
    let grasp = *world.grasp();
    let goal_est = req.trial.goal_est(spec);
    let goal_tip = goal_est * grasp.inverse();
    let mut rng = seed.rng(Purpose::Planning, &[2]);
    let unreachable = |e: crate::robot::RobotError| PlanError::GoalUnreachable {
        pose: pose_spec(&goal_est),
        reason: e.to_string(),
    };
    // `mid`: IK's descent from the middle of the joint ranges gives the goal configuration,
    // the same from every start; ik_all from it keeps it first and orders the others by their
    // distance to it.
    let goal_ik_seed = match cfg.goal_seed {
        GoalSeed::Start => q_start.to_vec(),
        GoalSeed::Mid => {
            robot
                .ik(&goal_tip, &cfg.ik, &mut rng, Some(mid))
                .map_err(unreachable)?
                .q
        }
    };
    let goal_sols = robot
        .ik_all(&goal_tip, &cfg.ik, &mut rng, Some(&goal_ik_seed))
        .map_err(unreachable)?;
    let free_goals: Vec<Vec<f64>> = goal_sols
        .iter()
        .map(|g| &g.q)
        .filter(|q| world.is_free(q, s))
        .cloned()
        .collect();
    if free_goals.is_empty() {
        return Err(PlanError::GoalInCollision {
            solutions: goal_sols.len(),
            pairs: world.colliding_pairs(&goal_sols[0].q, s),
        });
    }
    Ok((goal_est, free_goals))
}

/// The disassembly [`find_disassembly`] chose: the direction, the line's length (m), the
/// arm's configurations along it from the goal, and why the candidates before it failed.
struct Chosen {
    cand: crate::cad::Candidate,
    length: f64,
    line: Vec<Vec<f64>>,
    tried: Vec<String>,
}

/// Phase 3 of [`plan`]: the first direction that frees the part from the estimated goal in
/// the CAD (the task's axis, the parts' axes, sampled ones) along which the arm can follow
/// the line from one of `free_goals`, with the approach added where it fits (stream `[3]`).
fn find_disassembly(
    world: &CollisionWorld,
    spec: &crate::task::TaskSpec,
    cfg: &PlanConfig,
    (seed, goal_est, free_goals): (&SeedTree, &Isometry3<f64>, &[Vec<f64>]),
    s: &mut WorldScratch,
) -> Result<Chosen, PlanError> {
    let axis = Vector3::from(spec.goal.axis);
    let cands = crate::cad::candidates(
        &[(axis, "goal.axis".to_string())],
        world.fixed_pose(),
        goal_est,
        cfg.sampled_directions,
    );
    let mut tried: Vec<String> = Vec::new();
    let mut chosen = None;
    let mut rng = seed.rng(Purpose::Planning, &[3]);
    let slide_cfg = crate::cad::PullOutConfig {
        margin: cfg.retreat_margin,
        max_travel: cfg.max_retreat,
        resolution: cfg.verify_resolution,
        sampled: cfg.sampled_directions,
    };
    'outer: for c in &cands {
        let slide = crate::cad::slide(world.part_pair(), goal_est, &c.dir, &slide_cfg);
        let length = match slide {
            crate::cad::Slide::Freed(l) => l,
            crate::cad::Slide::Blocked(l) => {
                tried.push(format!(
                    "{}: blocked by the fixed part after {:.2} mm",
                    c.source,
                    l * 1e3
                ));
                continue;
            }
            crate::cad::Slide::NotFreed(l) => {
                tried.push(format!(
                    "{}: still within {:.1} mm of the fixed part after {:.0} mm",
                    c.source,
                    cfg.retreat_margin * 1e3,
                    l * 1e3
                ));
                continue;
            }
        };
        // With the approach first, then without it (an arm that cannot follow the longer
        // line, or a part that would hit something on it, still gets the shorter one).
        let mut lengths = vec![length];
        if cfg.approach > 0.0 && length + cfg.approach <= cfg.max_retreat {
            lengths.insert(0, length + cfg.approach);
        }
        for (gi, (qg, length)) in free_goals
            .iter()
            .flat_map(|q| lengths.iter().map(move |l| (q, *l)))
            .enumerate()
        {
            let gi = gi / lengths.len();
            match disassembly::follow_line(
                world,
                qg,
                &disassembly::PartLine {
                    goal: goal_est,
                    dir: &c.dir,
                    length,
                },
                &disassembly::LineSteps::of(cfg, cfg.verify_resolution),
                &mut rng,
                s,
                disassembly::LineCheck::ExceptPartFixed,
            ) {
                Ok(line) => {
                    chosen = Some((c.clone(), length, line));
                    break 'outer;
                }
                Err(f) => tried.push(format!(
                    "{} ({:.1} mm) from goal solution {gi}: {}",
                    c.source,
                    length * 1e3,
                    match f {
                        disassembly::LineFailure::Ik { at, reason } =>
                            format!("IK failed {:.1} mm out: {reason}", at * 1e3),
                        disassembly::LineFailure::Jump { at, by } =>
                            format!("IK jumped by {by:.3} rad {:.1} mm out", at * 1e3),
                        disassembly::LineFailure::Collision { at, pairs } =>
                            format!("collision {:.2} mm out: {}", at * 1e3, pairs_text(&pairs)),
                    }
                )),
            }
        }
    }
    let Some((cand, length, line)) = chosen else {
        let n = tried.len();
        if n > 12 {
            tried.truncate(12);
            tried.push(format!("{} more candidates failed the same ways", n - 12));
        }
        return Err(PlanError::NoDisassembly { tried });
    };
    Ok(Chosen {
        cand,
        length,
        line,
        tried,
    })
}

/// Phase 3b of [`plan`]: the start lifted straight up by `cfg.lift` when it sits (almost) on
/// something, as the path from `q_start` (just `q_start` otherwise; stream `[7]`).
fn lift_start(
    world: &CollisionWorld,
    req: &PlanRequest,
    cfg: &PlanConfig,
    (seed, q_start): (&SeedTree, &[f64]),
    s: &mut WorldScratch,
) -> Vec<Vec<f64>> {
    let mut lift_path: Vec<Vec<f64>> = vec![q_start.to_vec()];
    if cfg.lift > 0.0 && world.clearance_mm(q_start, s) * 1e-3 < cfg.retreat_margin {
        let up = nalgebra::Unit::new_normalize(Vector3::z());
        let mut rng = seed.rng(Purpose::Planning, &[7]);
        if let Ok(l) = disassembly::follow_line(
            world,
            q_start,
            &disassembly::PartLine {
                goal: &req.start_pose,
                dir: &up,
                length: cfg.lift,
            },
            &disassembly::LineSteps::of(cfg, cfg.resolution),
            &mut rng,
            s,
            disassembly::LineCheck::All,
        ) {
            lift_path = l;
        }
    }
    lift_path
}

/// The path offset by `dq` toward the taught goal (phase 6 of [`plan`]): the insertion stretch
/// of `full` (from `insertion_start`) replaced by `taught_line` reversed when there is one,
/// else offset by the whole `dq`; the free-space part offset by a smoothstep of its arc length,
/// its edges subdivided (8 pieces each) so that the blended path follows the smoothstep.
fn offset_toward_taught(
    full: &[Vec<f64>],
    insertion_start: usize,
    taught_line: Option<&Vec<Vec<f64>>>,
    dq: &[f64],
) -> Vec<Vec<f64>> {
    let dof = dq.len();
    let cum = path::cumulative(full);
    let s_r = cum[insertion_start];
    let mut offset_path: Vec<Vec<f64>> = full
        .iter()
        .enumerate()
        .map(|(k, q)| {
            if let (Some(l), true) = (taught_line, k >= insertion_start) {
                return l[l.len() - 1 - (k - insertion_start)].clone();
            }
            let w = if k >= insertion_start || s_r <= 0.0 {
                1.0
            } else {
                let x = cum[k] / s_r;
                x * x * (3.0 - 2.0 * x)
            };
            q.iter().zip(dq).map(|(a, d)| a + d * w).collect()
        })
        .collect();
    // The ramp is evaluated at waypoints only: subdivide long free-space edges so that the
    // blended path follows the smoothstep (8 pieces per edge).
    if dq.iter().any(|d| *d != 0.0) && insertion_start > 0 {
        let mut dense: Vec<Vec<f64>> = Vec::new();
        for k in 0..insertion_start {
            for j in 0..8 {
                let t = j as f64 / 8.0;
                let sk = cum[k] + (cum[k + 1] - cum[k]) * t;
                let x = (sk / s_r).clamp(0.0, 1.0);
                let w = x * x * (3.0 - 2.0 * x);
                dense.push(
                    (0..dof)
                        .map(|i| full[k][i] + (full[k + 1][i] - full[k][i]) * t + dq[i] * w)
                        .collect(),
                );
            }
        }
        dense.extend(offset_path.drain(insertion_start..));
        offset_path = dense;
    }
    offset_path
}

/// The insertion axis the reference follows: the estimated one (`dir`, from the fixed part's
/// estimated pose) turned toward the one the taught goal implies (the part's taught pose with
/// the nominal grasp, `part_taught`, against its estimated goal pose `goal_est`) by the share
/// of their rotation errors' variances: `w = s_f^2 / (s_f^2 + s_g^2)` of `[noise]`
/// fixed_rot_deg and grasp_rot_deg (the minimum-variance mean of two independent estimates).
fn fused_axis(
    dir: &nalgebra::Unit<Vector3<f64>>,
    goal_est: &Isometry3<f64>,
    part_taught: &Isometry3<f64>,
    noise: &crate::task::NoiseSpec,
) -> nalgebra::Unit<Vector3<f64>> {
    let (vf, vg) = (noise.fixed_rot_deg.powi(2), noise.grasp_rot_deg.powi(2));
    let w = if vf + vg > 0.0 { vf / (vf + vg) } else { 0.0 };
    let turn = part_taught.rotation * goal_est.rotation.inverse();
    let part = nalgebra::UnitQuaternion::from_scaled_axis(turn.scaled_axis() * w);
    nalgebra::Unit::new_normalize(part * dir.into_inner())
}

/// The insertion line as [`entry_search`] needs it: its configurations from the taught goal
/// out (`line[i]` is `i * length / (line.len() - 1)` m from it along `axis`), and the part's
/// taught pose.
struct LineFrame<'a> {
    line: &'a [Vec<f64>],
    part_taught: &'a Isometry3<f64>,
    axis: &'a nalgebra::Unit<Vector3<f64>>,
    length: f64,
}

/// The reference's entry search ([`PlanConfig::search_sigmas`]) and where it starts.
struct EntrySearchPoints {
    /// Index on the insertion line (from the taught goal) of the spiral's centre.
    line_index: usize,
    /// The same of its last pass's centre, where the reference goes on down the line.
    resume_index: usize,
    /// The spiral's configurations, one per reference point.
    q: Vec<Vec<f64>>,
    summary: EntrySearch,
}

/// The spiral of [`PlanConfig::search_sigmas`] around the insertion line, out to
/// `search_sigmas` standard deviations of the part's offset at the entry (`[goal] depth` from
/// the taught goal), in `search_passes` passes, pass k k times `search_press` (default
/// `capture`) below the entry; `None` when that radius is within `capture` (m) or the arm cannot
/// follow the spiral (IK with `opts` from each point to the next, without the null-space
/// pull, the part held with `grasp`).
fn entry_search(
    (robot, opts): (&RobotModel, &IkOptions),
    (noise, depth): (&crate::task::NoiseSpec, f64),
    cfg: &PlanConfig,
    on_line: &LineFrame,
    (capture, grasp): (f64, &Isometry3<f64>),
    rng: &mut crate::seed::Rng,
) -> Option<EntrySearchPoints> {
    let sigma = entry_offset_sigma(noise, depth);
    let r_max = cfg.search_sigmas * sigma;
    if r_max <= capture || capture <= 0.0 {
        return None;
    }
    let press = cfg.search_press.unwrap_or(capture);
    let spacing = on_line.length / (on_line.line.len() - 1).max(1) as f64;
    // Pass k (from 1) lies k presses below the entry: its height above the taught goal, and
    // the index of the nearest point of the line there.
    let height = |k: usize| (depth - k as f64 * press).max(0.0);
    let index = |k: usize| ((height(k) / spacing).round() as usize).min(on_line.line.len() - 1);
    let (line_index, resume_index) = (index(1), index(cfg.search_passes));
    let axis = on_line.axis.into_inner();
    let (e1, e2) = crate::cad::normal_basis(on_line.axis, &Vector3::x());
    // Archimedean spiral r = b theta with b = pitch capture / 2 pi, advanced by an arc of one
    // capture radius per point.
    let b = cfg.search_pitch * capture / std::f64::consts::TAU;
    let mut spiral = vec![Vector3::zeros()];
    let mut theta = capture / b;
    while b * theta <= r_max {
        let r = b * theta;
        spiral.push((e1.into_inner() * theta.cos() + e2.into_inner() * theta.sin()) * r);
        theta += capture / (r * r + b * b).sqrt();
    }
    // The passes out and back in by turns.
    let mut offsets = Vec::with_capacity(cfg.search_passes * spiral.len());
    for k in 1..=cfg.search_passes {
        let below = axis * height(k);
        if k % 2 == 1 {
            offsets.extend(spiral.iter().map(|o| below + o));
        } else {
            offsets.extend(spiral.iter().rev().map(|o| below + o));
        }
    }
    let mut q: Vec<Vec<f64>> = Vec::with_capacity(offsets.len());
    for off in offsets {
        let pose = nalgebra::Translation3::from(off) * on_line.part_taught;
        let from = q.last().unwrap_or(&on_line.line[line_index]);
        let sol = robot
            .ik(&(pose * grasp.inverse()), opts, rng, Some(from))
            .ok()?;
        q.push(sol.q);
    }
    Some(EntrySearchPoints {
        line_index,
        resume_index,
        summary: EntrySearch {
            start: 0,
            points: q.len(),
            radius_mm: r_max * 1e3,
            capture_mm: capture * 1e3,
            sigma_mm: sigma * 1e3,
            press_mm: press * 1e3,
            passes: cfg.search_passes,
        },
        q,
    })
}

/// Standard deviation (m, per direction across the axis) of where the part meets the entry,
/// off the hole's axis: the fused insertion line's tilt (per axis, from `[noise]`
/// fixed_rot_deg and grasp_rot_deg as [`fused_axis`] weighs them) times the depth, and the
/// taught goal's error `taught_pos_mm`.
fn entry_offset_sigma(n: &crate::task::NoiseSpec, depth: f64) -> f64 {
    let (vf, vg) = (n.fixed_rot_deg.powi(2), n.grasp_rot_deg.powi(2));
    let tilt = if vf + vg > 0.0 {
        (vf * vg / (vf + vg)).sqrt()
    } else {
        0.0
    };
    let lateral = depth * tilt.to_radians();
    (lateral.powi(2) + (n.taught_pos_mm * 1e-3).powi(2)).sqrt()
}

/// The `n` reference configurations of [`PlanConfig::rest_steps`] = `rest` > 0: a smoothstep
/// in arc length over the free part (`path[..=line]`), `rest` points on `path[line]`, then
/// constant speed down the line; the free part and the line share the other `n - rest`
/// points by arc length (at least 2 each).
fn rest_at_line_points(
    path: &[Vec<f64>],
    line: usize,
    n: usize,
    rest: usize,
    (line_points, ramp): (usize, usize),
) -> Result<Vec<Vec<f64>>, PlanError> {
    let cum = path::cumulative(path);
    let total = cum[cum.len() - 1];
    let line = line.min(path.len() - 1);
    let s_free = cum[line];
    let moving = n.saturating_sub(rest);
    if moving < 4 {
        return Err(PlanError::Config {
            field: "plan.rest_steps".into(),
            value: rest.to_string(),
            reason: format!(
                "leaves {moving} of horizon.t_traj = {n} reference points to move in; need 4: \
                 lower plan.rest_steps or raise horizon.t_traj"
            ),
        });
    }
    // Points of the free part (its last one the line's top) and of the line (after the rest).
    let n_line = if line_points > 0 {
        if line_points > moving - 2 {
            return Err(PlanError::Config {
                field: "plan.line_points".into(),
                value: line_points.to_string(),
                reason: format!(
                    "leaves {} of horizon.t_traj = {n} reference points (after {rest} at \
                     rest) to the free motion; need 2: lower plan.line_points or raise \
                     horizon.t_traj",
                    moving.saturating_sub(line_points)
                ),
            });
        }
        line_points
    } else {
        let share = if total > 0.0 { s_free / total } else { 0.0 };
        moving - ((moving as f64 * share).round() as usize).clamp(2, moving - 2)
    };
    let n_free = moving - n_line;
    let mut pos = Vec::with_capacity(n);
    for k in 0..n_free {
        let x = k as f64 / (n_free - 1) as f64;
        pos.push(s_free * x * x * (3.0 - 2.0 * x));
    }
    pos.extend(std::iter::repeat_n(s_free, rest));
    // The line: step k's advance is proportional to the speed profile (a smoothstep ramp
    // over the first `ramp` steps, taken at mid-step, then 1), normalised to the line.
    let speed: Vec<f64> = (1..=n_line)
        .map(|k| {
            if k <= ramp {
                let x = (k as f64 - 0.5) / ramp as f64;
                x * x * (3.0 - 2.0 * x)
            } else {
                1.0
            }
        })
        .collect();
    let sum: f64 = speed.iter().sum();
    let mut acc = 0.0;
    for v in &speed {
        acc += v;
        pos.push(s_free + (total - s_free) * acc / sum);
    }
    let mut out = Vec::with_capacity(n);
    let mut q = vec![0.0; path[0].len()];
    for (k, &s) in pos.iter().enumerate() {
        if k + 1 == pos.len() {
            out.push(path[path.len() - 1].clone());
        } else if s == s_free {
            out.push(path[line].clone());
        } else {
            path::at_arclength(path, &cum, s, &mut q);
            out.push(q.clone());
        }
    }
    Ok(out)
}

/// Where the entry search goes into the reference: before path index `at`, the reference
/// resuming at path index `resume` after its configurations `q`.
struct SearchSplice<'a> {
    at: usize,
    resume: usize,
    q: &'a [Vec<f64>],
}

/// The reference along `path` (`T_traj` points, the entry search's `search` points inserted
/// at their place on it, then `T_final` on the taught goal), and the index of the search's
/// first point when there is one.
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
fn make_reference(
    robot: &RobotModel,
    path: &[Vec<f64>],
    insertion_index: usize,
    q_taught: &[f64],
    grasp: &Isometry3<f64>,
    ee: &[[f64; 3]; 3],
    req: &PlanRequest,
    rest_steps: usize,
    line: (usize, usize),
    search: Option<SearchSplice<'_>>,
) -> Result<(Reference, Option<usize>), PlanError> {
    let mut q = if rest_steps == 0 {
        path::equal_arclength_points(path, req.t_traj.max(2))
    } else {
        rest_at_line_points(path, insertion_index, req.t_traj.max(2), rest_steps, line)?
    };
    // The entry search goes in before the first point at or past its place on the path; the
    // points after it that lie above its last pass hold at its end (the length stays
    // t_traj plus its points, the same for every placement).
    let search_start = search.map(|SearchSplice { at, resume, q: qs }| {
        let cum = path::cumulative(path);
        let mut buf = vec![0.0; q_taught.len()];
        let mut first_past = |i: usize| {
            let s_e = cum[i.min(cum.len() - 1)];
            (0..q.len())
                .find(|&k| arclength_of(path, &cum, &q[k], &mut buf) >= s_e - 1e-12)
                .unwrap_or(q.len() - 1)
        };
        let (k, k_resume) = (first_past(at), first_past(resume));
        let mut tail = q.split_off(k);
        if let Some(end) = qs.last() {
            for p in tail.iter_mut().take(k_resume.saturating_sub(k)) {
                p.clone_from(end);
            }
        }
        q.extend(qs.iter().cloned());
        q.extend(tail);
        k
    });
    let n = q.len();
    for _ in 0..req.t_final {
        q.push(q_taught.to_vec());
    }
    let total = q.len();
    let dof = q_taught.len();
    let dt = req.dt;
    let mut qd = vec![vec![0.0; dof]; total];
    for k in 0..n {
        let a = if k == 0 { 0 } else { k - 1 };
        let b = (k + 1).min(total - 1);
        if b > a {
            for i in 0..dof {
                qd[k][i] = (q[b][i] - q[a][i]) / ((b - a) as f64 * dt);
            }
        }
    }
    for k in 0..n {
        for (i, j) in robot.joints.iter().enumerate() {
            if qd[k][i].abs() > j.velocity {
                return Err(PlanError::TooFast {
                    joint: j.name.clone(),
                    speed: qd[k][i].abs(),
                    limit: j.velocity,
                    t_traj: req.t_traj,
                });
            }
        }
    }
    let ee: Vec<[f64; 9]> = q.iter().map(|c| ee_points(robot, c, grasp, ee)).collect();
    // First reference point at or past the free end of the disassembly line.
    let cum = path::cumulative(path);
    let s_ins = cum[insertion_index.min(cum.len() - 1)];
    let mut insertion_start = n;
    let mut buf = vec![0.0; dof];
    for k in 0..n {
        // arc-length position of reference point k: project by nearest waypoint segment
        let sk = arclength_of(path, &cum, &q[k], &mut buf);
        if sk >= s_ins - 1e-12 {
            insertion_start = k;
            break;
        }
    }
    let reference = Reference {
        dt,
        t_traj: n,
        t_final: req.t_final,
        q,
        qd,
        ee,
        insertion_start,
    };
    Ok((reference, search_start))
}

/// Arc length (rad) of the point of `path` nearest to `q` (projection onto every segment);
/// `buf` is scratch of `q.len()`.
pub fn arclength_of(path: &[Vec<f64>], cum: &[f64], q: &[f64], buf: &mut [f64]) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    for k in 0..path.len().saturating_sub(1) {
        let (a, b) = (&path[k], &path[k + 1]);
        let l2: f64 = a.iter().zip(b).map(|(x, y)| (y - x).powi(2)).sum();
        let t = if l2 > 0.0 {
            (a.iter()
                .zip(b)
                .zip(q)
                .map(|((x, y), z)| (y - x) * (z - x))
                .sum::<f64>()
                / l2)
                .clamp(0.0, 1.0)
        } else {
            0.0
        };
        for i in 0..q.len() {
            buf[i] = a[i] + (b[i] - a[i]) * t;
        }
        let d = dist(buf, q);
        if d < best.0 {
            best = (d, cum[k] + t * (cum[k + 1] - cum[k]));
        }
    }
    best.1
}

/// Options of [`plan_report`] (`fitbench plan TASK [--start S] [--seed N] [--repeat N]`).
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// Start name. Default "easy" when the task has it, else the first.
    pub start: Option<String>,
    /// First seed. Default 0.
    pub seed: u64,
    /// Runs, with seeds seed..seed+repeat. Default 1.
    pub repeat: usize,
    /// T_traj override (operator); the task's when None.
    pub t_traj: Option<usize>,
    /// T_final override (operator); the task's when None.
    pub t_final: Option<usize>,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            start: None,
            seed: 0,
            repeat: 1,
            t_traj: None,
            t_final: None,
        }
    }
}

/// The `fitbench plan` report.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanReport {
    /// Task name.
    pub task: String,
    /// Start name.
    pub start: String,
    /// Runs made.
    pub runs: usize,
    /// Runs that found a plan.
    pub solved: usize,
    /// Median planning time over solved runs (ms; world building excluded).
    pub median_ms: f64,
    /// 90th percentile planning time (ms).
    pub p90_ms: f64,
    /// Median joint-space path length (rad).
    pub path_length_rad: f64,
    /// Smallest clearance at the reference points on the free-space stretch, over all runs
    /// (mm). The insertion stretch is in contact by design and excluded.
    pub min_clearance_mm: f64,
    /// Waypoints of the first solved plan's path.
    pub waypoints: usize,
    /// Errors of the failed runs (seed, message).
    pub failures: Vec<(u64, String)>,
    /// Time to build the collision world once (ms).
    pub world_ms: f64,
}

/// Run the planner `repeat` times (seeds `seed..seed + repeat`; run `k` plans trial 0 of
/// `SeedTree::new(seed + k)`, i.e. against an estimate drawn with the task's noise) and report.
/// Returns the report and the first solved plan (for `--out`). A run that fails is counted
/// with its error; when every run fails with bad input (unknown start, unreachable or
/// colliding start or goal) that error is returned.
pub fn plan_report(
    task: &LoadedTask,
    opts: &ReportOptions,
    cfg: Option<&PlanConfig>,
) -> Result<(PlanReport, Option<Plan>), PlanError> {
    let cfg = match cfg {
        Some(c) => c.clone(),
        None => PlanConfig::from_task(task)?,
    };
    let assets = load_assets(task)?;
    let spec = &task.spec;
    let start_name = match &opts.start {
        Some(s) => s.clone(),
        None if spec.starts.contains_key("easy") => "easy".to_string(),
        None => spec.starts.keys().next().cloned().unwrap_or_default(),
    };
    let start_pose = task.start(&start_name)?.pose.to_isometry();
    let t0 = Instant::now();
    let nominal = TrialGeometry::nominal(spec);
    let mut world = assets.world(spec, &nominal.fixed_est, &nominal.grasp_nominal, &cfg.world)?;
    let world_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut times = Vec::new();
    let mut lengths = Vec::new();
    let mut first: Option<Plan> = None;
    let mut failures = Vec::new();
    let mut min_clear = f64::INFINITY;
    let mut last_bad: Option<PlanError> = None;
    for k in 0..opts.repeat.max(1) {
        let sd = opts.seed.wrapping_add(k as u64);
        let tree = SeedTree::new(sd);
        let trial = TrialGeometry::sample(spec, &assets.robot, &tree, 0);
        world.set_fixed_pose(&trial.fixed_est);
        let req = PlanRequest {
            start_name: start_name.clone(),
            start_pose,
            trial,
            t_traj: opts.t_traj.unwrap_or(spec.horizon.t_traj),
            t_final: opts.t_final.unwrap_or(spec.horizon.t_final),
            dt: spec.horizon.dt,
            noise: spec.noise.clone(),
        };
        let t = Instant::now();
        match plan(&assets, spec, &world, &req, &cfg, tree) {
            Ok(p) => {
                times.push(t.elapsed().as_secs_f64() * 1e3);
                lengths.push(p.path_length_rad);
                let mut s = world.scratch();
                for q in &p.path[..p.insertion_start] {
                    min_clear = min_clear.min(world.clearance_mm(q, &mut s));
                }
                if first.is_none() {
                    first = Some(p);
                }
            }
            Err(e) => {
                if last_bad.is_none() && e.is_bad_input() {
                    last_bad = Some(e.clone());
                }
                failures.push((sd, e.to_string()));
            }
        }
    }
    // Bad input in every run (an unknown start, a goal out of reach): the error itself.
    if times.is_empty()
        && let Some(e) = last_bad
    {
        return Err(e);
    }
    let pct = |v: &mut Vec<f64>, p: f64| -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        let idx = ((v.len() - 1) as f64 * p).round() as usize;
        v[idx]
    };
    let report = PlanReport {
        task: spec.name.clone(),
        start: start_name,
        runs: opts.repeat.max(1),
        solved: times.len(),
        median_ms: pct(&mut times, 0.5),
        p90_ms: pct(&mut times, 0.9),
        path_length_rad: pct(&mut lengths, 0.5),
        min_clearance_mm: if min_clear.is_finite() {
            min_clear
        } else {
            f64::NAN
        },
        waypoints: first.as_ref().map(|p| p.path.len()).unwrap_or(0),
        failures,
        world_ms,
    };
    Ok((report, first))
}
