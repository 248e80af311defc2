//! The generalization run (the paper's Table III): iLQG on a few training placements of the
//! grasped part, behavioural cloning into a network, then one noise-free rollout of the
//! network from every placement, training and test, with that placement's plan as its input.
//!
//! ## Placements
//!
//! [`sample_placements`] draws the grasped part's start pose as the paper does: x, y uniform
//! over a rectangle the arm reaches ([`PlacementRect::around_hard`]: a square of
//! [`DEFAULT_HALF_WIDTH_M`] half-width around the task's `hard` start, which is on the table
//! and reachable by construction of the task), z the z of that start (the part resting on the
//! table), roll from {0, pi}, pitch 0, yaw from {0, pi/2, 3pi/2}. A draw is kept only if
//! [`super::plan_trial`] from it succeeds (the planner is the feasibility test: a roll of pi
//! with a top grasp the arm cannot reach is rejected, the paper's rule); rejected draws are
//! counted. Draw `a` uses stream [`Purpose::Placement`] `[a]`, the estimation noise of trial
//! `a` and the planning streams of `tree.child(a)`, so the placements are a function of the
//! seed alone.
//!
//! ## The run ([`generalize`])
//!
//! Seed streams of the root `tree`: the split placements from `tree.child(0)` (the first
//! `train` are training, the rest test), the pre-training placements from `tree.child(3)`,
//! network initialisation `tree.child(4)`, pre-training `tree.child(1)`, fine-tuning
//! `tree.child(2)`.
//!
//! 1. **iLQG** (`mp-ilqg`: plan cost, PD warm start) per training placement, in parallel,
//!    until its noise-free rollout succeeds or `max_iterations` ran; a warm start that
//!    already succeeds is the teacher as it is (`data.warm_teachers`). Its data
//!    ([`DataConfig`], the task's `[nn.data]`): the final controller's noise-free rollout
//!    states, plus `data.rollouts` rollouts of it with its exploration noise scaled by
//!    `data.noise_scale` (default 5 at 1: the GPS supervised step's samples; a smaller
//!    scale, DART's, is the alternative; `docs/decisions.md`), each state labelled with the
//!    controller's mean action there ([`BcRollout::from_teacher`]).
//! 2. **Pre-training** (auxiliary data, the paper's: "random initial and goal positions
//!    independent of the task being solved"): the same on `pretrain` extra random
//!    placements drawn from an independent stream, unrelated to the split, each with its own
//!    goal drawn after its start. By default ([`FixedBox`], `pretrain_fixed`, `set
//!    pretrain_goals moved`) the fixed part itself is moved on the table (up to 6 cm, 30
//!    degrees) and the goal with it, so the auxiliary references start and end anywhere and
//!    still end in an insertion, at goals that are never evaluated: a network that memorised
//!    one descent fits them badly, one that descends where its attended direction points
//!    fits them all. The alternative ([`GoalBox`], `pretrain_goals`, `set pretrain_goals
//!    free`) lifts the goal into free space above the task's fixed part, so the auxiliary
//!    references contain no insertion (it generalizes worse: `docs/decisions.md`). `set
//!    pretrain_goals task` keeps the task's goal: insertions into the evaluated fit from
//!    random starts, training placements in all but name. Default 16 placements.
//! 3. **Cloning**: [`train_bc`] on the training placements' data, continuing from the
//!    pre-trained weights (and their normalisation).
//! 4. **Data aggregation** (DAgger, Ross et al. 2011; not in the paper, which stops after
//!    one supervised step; on by default, `dagger` = 2 rounds, `set dagger 0` or `--dagger
//!    0` for the paper's step alone): in each round the network drives `dagger_rollouts`
//!    rollouts from every training placement and every auxiliary placement (one
//!    noise-free, the others with that placement's teacher's exploration noise), every
//!    state it visits is labelled with that teacher's mean action K_t x + k_t, added to the
//!    cloning data (an auxiliary placement's reference with it), and the network fine-tuned
//!    on all of it. A rollout is relabelled only up to where it leaves the teacher's trust
//!    region (its points more than `dagger_radius_mm`, default 5, from the teacher's
//!    noise-free rollout at that step, [`trusted_prefix`]): farther off, the linear
//!    teacher's label extrapolates. Cloning alone only sees the teachers' states; a network
//!    that drifts a few millimetres off them meets states it never saw and the error
//!    compounds on the descent, which the paper's network avoids with its full GPS loop.
//!    The auxiliary placements matter: their teachers end at goals that are never
//!    evaluated, so their corrections teach the descent into a fit wherever it is rather
//!    than at the ten training placements' (`docs/decisions.md`). The relabelled states are counted per policy
//!    ([`PolicyReport::relabelled`]). Streams `tree.child(5).child(net).child(round)`;
//!    noise paths `[trial, 2^41, round, s]` of each placement's own tree. Test placements
//!    never have a teacher and are never relabelled.
//! 5. **Guided policy search rounds** (off by default, `--gps-rounds N`, `set gps_rounds
//!    N`; they run after cloning, before the DAgger rounds of 4): the paper trains its network inside guided policy search,
//!    not by one supervised step. Each round follows the reference's BADMM variant
//!    (`algorithm_badmm`) with a fixed policy weight `gps_weight` (its initial `pol_wt`,
//!    0.01): per training placement, in parallel, the network is linearised along its
//!    teacher's noise-free trajectory ([`linearise`], central differences) and the teacher
//!    takes one iLQG step from fresh samples on its cost plus `gps_weight/2 (u -
//!    pi(x))^T Sigma^-1 (u - pi(x))` (its KL bound to itself unchanged), so it keeps its cost
//!    while moving to where the network can follow; the network is then fine-tuned on the
//!    new teachers' rollouts. Simplifications: the network term's metric is the teacher's
//!    covariance (the reference fits the network's), the weight does not adapt, and the
//!    teachers sample themselves. Each network guides its own copy of the teachers. Streams
//!    `tree.child(6).child(net).child(round)`; noise paths `[trial, 3 2^40, round, s]`. It
//!    adds a term rather than bounding the KL to the network (mirror-descent GPS), which
//!    pulls the teachers onto a failing network (`docs/decisions.md`).
//! 6. **Evaluation**: one noise-free rollout of the network from every placement, in
//!    parallel; success = the rollout's success (within the task's threshold, 2 mm). The
//!    `mp-pd` baseline (the plan tracked by the joint PD, no network) from the same
//!    placements beside it, so that what the networks add to their plans shows.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::Rng as _;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{ExperimentError, TrialContext, plan_trial, train_until_success};
use crate::control::{LinearGaussian, Noise, Policy};
use crate::gps::{Method, TrainError, Trainer, trial_cell};
use crate::nn::{
    BcConfig, BcData, BcRollout, DataConfig, Net, NetConfig, NetDType, NetKind, train_bc,
};
use crate::plan::Plan;
use crate::scene::TrialGeometry;
use crate::seed::{Purpose, SeedTree};
use crate::sim::{SimConfig, StateLayout, rollout, rollouts};

/// Half-width of the default placement square around the hard start (m): 8 cm, so that
/// every placement stays on the table's free side, clear of the fixed part.
pub const DEFAULT_HALF_WIDTH_M: f64 = 0.08;

/// Auxiliary pre-training placements of a run by default (see the module docs, step 2).
pub const DEFAULT_PRETRAIN: usize = 16;

/// Draws tried per placement asked for before [`sample_placements`] gives up.
pub const ATTEMPTS_PER_PLACEMENT: u64 = 20;

/// The yaws a placement is drawn from (rad).
pub const YAWS: [f64; 3] = [
    0.0,
    std::f64::consts::FRAC_PI_2,
    3.0 * std::f64::consts::FRAC_PI_2,
];

/// The rolls a placement is drawn from (rad).
pub const ROLLS: [f64; 2] = [0.0, std::f64::consts::PI];

/// The rectangle of the table the placements' x, y are drawn from (world, m), and the z of
/// the part resting on the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlacementRect {
    /// x range [lo, hi] (m).
    pub x: [f64; 2],
    /// y range [lo, hi] (m).
    pub y: [f64; 2],
    /// z of the part's mesh frame resting on the table (m).
    pub z: f64,
}

impl PlacementRect {
    /// A square of half-width `half` (m) around the task's `hard` start (the part standing
    /// on the table), at its z.
    pub fn around_hard(
        spec: &crate::task::TaskSpec,
        half: f64,
    ) -> Result<PlacementRect, ExperimentError> {
        let hard = spec.starts.get("hard").ok_or_else(|| {
            ExperimentError::BadInput(format!(
                "task '{}' has no start 'hard' (the part on the table) to place the rectangle \
                 of placements around (starts: {})",
                spec.name,
                spec.starts.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })?;
        if !(half.is_finite() && half >= 0.0) {
            return Err(ExperimentError::BadInput(format!(
                "placement half-width {half} m: must be finite and >= 0 (e.g. 0.08)"
            )));
        }
        let [x, y, z] = hard.pose.xyz;
        Ok(PlacementRect {
            x: [x - half, x + half],
            y: [y - half, y + half],
            z,
        })
    }
}

/// Training or test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// iLQG ran from it and the network was cloned on its data.
    Train,
    /// Unseen in training.
    Test,
    /// Auxiliary pre-training data.
    Pretrain,
}

/// One feasible placement: the start pose, the trial's geometry and the plan from it.
#[derive(Debug, Clone)]
pub struct Placement {
    /// The draw index (its trial index for estimation noise and planning streams).
    pub trial: u64,
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
    /// Roll (rad), 0 or pi.
    pub roll: f64,
    /// Yaw (rad), one of [`YAWS`].
    pub yaw: f64,
    /// The pose (roll, pitch 0, yaw; as [`crate::task::PoseSpec::to_isometry`]).
    pub pose: Isometry3<f64>,
    /// The trial's geometry (estimation noise of trial `trial`).
    pub geometry: TrialGeometry,
    /// The plan from it.
    pub plan: Plan,
    /// The seed tree it was drawn from (its trial's streams).
    pub tree: SeedTree,
    /// The task (and its models, whose task the planner reads) with this placement's own
    /// goal, for an auxiliary placement with a moved fixed part ([`FixedBox`]) or a random
    /// goal ([`GoalBox`]); None when the fixed part and the goal are the task's.
    pub assets: Option<std::sync::Arc<crate::scene::TaskAssets>>,
}

impl Placement {
    /// The context of this placement: `ctx` with its own task and models when its goal is
    /// its own.
    pub fn context<'a>(&'a self, ctx: &TrialContext<'a>) -> TrialContext<'a> {
        with_own_goal(ctx, self.assets.as_deref())
    }

    /// This placement's trial as training takes it, in `ctx` (already [`Placement::context`]).
    pub fn setup<'a>(&'a self, ctx: &TrialContext<'a>) -> crate::gps::TrialSetup<'a> {
        crate::gps::TrialSetup {
            assets: ctx.assets,
            spec: ctx.spec,
            trial: &self.geometry,
            start_pose: &self.pose,
            plan: &self.plan,
            tree: &self.tree,
            trial_index: self.trial,
        }
    }
}

/// `ctx` with the task and models `own` (a placement's own goal), or `ctx` itself.
fn with_own_goal<'a>(
    ctx: &TrialContext<'a>,
    own: Option<&'a crate::scene::TaskAssets>,
) -> TrialContext<'a> {
    match own {
        Some(a) => TrialContext {
            assets: a,
            spec: &a.task.spec,
            ..*ctx
        },
        None => *ctx,
    }
}

/// Where the random goals of the auxiliary (pre-training) placements are drawn, in the fixed
/// part's frame: the task's goal moved by x, y uniform in [-`half_xy`, `half_xy`], z uniform
/// in [`z[0]`, `z[1]`] above the top of the fit (the goal lifted along its axis by the
/// insertion depth and that height; x, y are the fixed frame's) so
/// that the part ends in free space, and turned about the vertical by a yaw from [`YAWS`]. A
/// draw the planner cannot reach is rejected like a start. One reading of the paper's
/// auxiliary data (reference trajectories with random starts and goals, here with no
/// insertion), which makes the network follow the directions to its reference rather than
/// memorise one goal; no longer the default (see [`FixedBox`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalBox {
    /// Half-width of the square of x, y offsets (m).
    pub half_xy: f64,
    /// Range of the height above the top of the fit (m).
    pub z: [f64; 2],
}

/// The default [`GoalBox`]: offsets within 10 cm, 2 to 12 cm above the top of the fit.
pub const DEFAULT_GOAL_BOX: GoalBox = GoalBox {
    half_xy: 0.10,
    z: [0.02, 0.12],
};

/// `spec` with its goal moved as [`GoalBox`] says, from `rng`.
fn random_goal(
    spec: &crate::task::TaskSpec,
    b: &GoalBox,
    rng: &mut impl rand::Rng,
) -> crate::task::TaskSpec {
    let dx = b.half_xy * (2.0 * rng.random::<f64>() - 1.0);
    let dy = b.half_xy * (2.0 * rng.random::<f64>() - 1.0);
    let dz = b.z[0] + (b.z[1] - b.z[0]) * rng.random::<f64>();
    let yaw = YAWS[rng.random_range(0..YAWS.len())];
    let goal = spec.goal.pose.to_isometry();
    let a = nalgebra::Vector3::from(spec.goal.axis);
    let a = if a.norm() > 0.0 {
        a.normalize()
    } else {
        nalgebra::Vector3::z()
    };
    let up = a * (spec.goal.depth + dz);
    let lifted = Isometry3::from_parts(
        Translation3::new(dx + up.x, dy + up.y, up.z),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    ) * goal;
    let mut out = spec.clone();
    out.goal.pose = crate::task::PoseSpec::from_isometry(&lifted);
    out
}

/// Where the fixed part of an auxiliary (pre-training) placement is moved on the table, its
/// goal with it (the goal is in the fixed part's frame): x, y offsets uniform in
/// [-`half_xy`, `half_xy`], a turn about the vertical uniform in [-`yaw`, `yaw`], z kept (the
/// part stays on the table). The auxiliary references then start and end anywhere, as the
/// paper's do, and still end in an insertion: the network meets the fit at goals it is not
/// evaluated on, so it must find where to descend from its attended direction (a fixed goal
/// would let it memorise one descent). A draw the planner cannot reach, or whose start
/// collides with the moved part, is rejected like a start. Not the paper's data: its
/// auxiliary trajectories are only said to have "random initial and goal positions
/// independent of the task being solved".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FixedBox {
    /// Half-width of the square of x, y offsets of the fixed part (m).
    pub half_xy: f64,
    /// Largest turn of the fixed part about the vertical (rad).
    pub yaw: f64,
}

/// The default [`FixedBox`]: offsets within 6 cm, turns within 30 degrees.
pub const DEFAULT_FIXED_BOX: FixedBox = FixedBox {
    half_xy: 0.06,
    yaw: std::f64::consts::FRAC_PI_6,
};

/// `spec` with its fixed part (and so its goal) moved as [`FixedBox`] says, from `rng`.
fn random_fixed(
    spec: &crate::task::TaskSpec,
    b: &FixedBox,
    rng: &mut impl rand::Rng,
) -> crate::task::TaskSpec {
    let dx = b.half_xy * (2.0 * rng.random::<f64>() - 1.0);
    let dy = b.half_xy * (2.0 * rng.random::<f64>() - 1.0);
    let yaw = b.yaw * (2.0 * rng.random::<f64>() - 1.0);
    fixed_moved(spec, dx, dy, yaw)
}

/// `spec` with its fixed part turned by `yaw` (rad) about the vertical through its own origin,
/// then shifted by `dx`, `dy` (m) on the table; the goal, in its frame, moves with it.
fn fixed_moved(spec: &crate::task::TaskSpec, dx: f64, dy: f64, yaw: f64) -> crate::task::TaskSpec {
    let fixed = spec.fixed.pose.to_isometry();
    let moved = Isometry3::from_parts(
        Translation3::new(
            fixed.translation.x + dx,
            fixed.translation.y + dy,
            fixed.translation.z,
        ),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw) * fixed.rotation,
    );
    let mut out = spec.clone();
    out.fixed.pose = crate::task::PoseSpec::from_isometry(&moved);
    out
}

/// Placement `p` with the fixed part (and the goal with it) moved on the table by `dx`, `dy`
/// (m), planned again from the same start with the same streams.
pub fn with_fixed_moved(
    ctx: &TrialContext<'_>,
    p: &Placement,
    dx: f64,
    dy: f64,
) -> Result<Placement, ExperimentError> {
    let base = p.context(ctx);
    let spec = fixed_moved(base.spec, dx, dy, 0.0);
    let assets = std::sync::Arc::new(base.assets.with_spec(spec));
    let pctx = with_own_goal(ctx, Some(&assets));
    let name = format!("placement{}", p.trial);
    let (geometry, plan) = plan_trial(
        &pctx,
        &name,
        &p.pose,
        &p.tree,
        p.tree.child(p.trial),
        p.trial,
    )
    .map_err(|e| {
        ExperimentError::BadInput(format!(
            "task '{}': placement {} with the fixed part moved by ({dx}, {dy}) m has no plan: \
                 {e}; move it less",
            ctx.spec.name, p.trial
        ))
    })?;
    Ok(Placement {
        geometry,
        plan,
        assets: Some(assets),
        ..p.clone()
    })
}

/// Where the auxiliary placements' goals are: the random parts of [`draw_one`].
#[derive(Debug, Clone, Copy, Default)]
pub struct AuxGoals<'a> {
    /// Move the fixed part (and the goal with it) first.
    pub fixed: Option<&'a FixedBox>,
    /// Then move the goal into free space above it.
    pub goal: Option<&'a GoalBox>,
}

/// What [`sample_placements`] gives.
#[derive(Debug, Clone)]
pub struct Placements {
    /// The feasible placements, in draw order.
    pub placements: Vec<Placement>,
    /// Draws the planner rejected, with why (`trial: message`).
    pub rejected: Vec<String>,
}

/// `n` feasible placements of the grasped part's start (see the module docs), drawn from
/// `tree`; at most `n * ATTEMPTS_PER_PLACEMENT` draws before a [`ExperimentError::BadInput`]
/// that says how many were found. Plans of a batch of draws run in parallel; the result does
/// not depend on the thread count.
pub fn sample_placements(
    ctx: &TrialContext<'_>,
    n: usize,
    rect: &PlacementRect,
    goals: AuxGoals<'_>,
    tree: &SeedTree,
) -> Result<Placements, ExperimentError> {
    let cap = n as u64 * ATTEMPTS_PER_PLACEMENT;
    let mut out = Placements {
        placements: Vec::new(),
        rejected: Vec::new(),
    };
    let mut next = 0u64;
    while out.placements.len() < n {
        if next >= cap {
            return Err(ExperimentError::BadInput(format!(
                "task '{}': only {} of {n} placements have a plan after {cap} draws in x {:?}, \
                 y {:?} m (last rejections: {}); use a smaller rectangle or fewer placements",
                ctx.spec.name,
                out.placements.len(),
                rect.x,
                rect.y,
                out.rejected
                    .iter()
                    .rev()
                    .take(3)
                    .cloned()
                    .collect::<Vec<_>>()
                    .join("; ")
            )));
        }
        let batch = ((n - out.placements.len()) as u64).min(cap - next);
        let drawn: Vec<Result<Placement, String>> = (next..next + batch)
            .into_par_iter()
            .map(|a| draw_one(ctx, rect, goals, tree, a))
            .collect();
        next += batch;
        for d in drawn {
            match d {
                Ok(p) if out.placements.len() < n => out.placements.push(p),
                Ok(_) => {}
                Err(e) => out.rejected.push(e),
            }
        }
    }
    Ok(out)
}

/// Draw `a` (and, after its start, its fixed part's pose and its goal from `goals`) and plan
/// from it.
fn draw_one(
    ctx: &TrialContext<'_>,
    rect: &PlacementRect,
    goals: AuxGoals<'_>,
    tree: &SeedTree,
    a: u64,
) -> Result<Placement, String> {
    let mut rng = tree.rng(Purpose::Placement, &[a]);
    let x = rect.x[0] + (rect.x[1] - rect.x[0]) * rng.random::<f64>();
    let y = rect.y[0] + (rect.y[1] - rect.y[0]) * rng.random::<f64>();
    let roll = ROLLS[rng.random_range(0..ROLLS.len())];
    let yaw = YAWS[rng.random_range(0..YAWS.len())];
    let z = rect.z;
    let pose = Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, 0.0, yaw),
    );
    // The task with its own goal: the planner reads the task of the models.
    let assets = (goals.fixed.is_some() || goals.goal.is_some()).then(|| {
        let mut spec = ctx.spec.clone();
        if let Some(b) = goals.fixed {
            spec = random_fixed(&spec, b, &mut rng);
        }
        if let Some(b) = goals.goal {
            spec = random_goal(&spec, b, &mut rng);
        }
        std::sync::Arc::new(ctx.assets.with_spec(spec))
    });
    let name = format!("placement{a}");
    let pctx = with_own_goal(ctx, assets.as_deref());
    match plan_trial(&pctx, &name, &pose, tree, tree.child(a), a) {
        Ok((geometry, plan)) => Ok(Placement {
            trial: a,
            x,
            y,
            z,
            roll,
            yaw,
            pose,
            geometry,
            plan,
            tree: *tree,
            assets,
        }),
        Err(e) => Err(format!(
            "draw {a} (x {x:.3}, y {y:.3}, roll {roll:.2}, yaw {yaw:.2}): {e}"
        )),
    }
}

/// Which networks `policy` names: `attention`, `mlp` or `both`.
pub fn parse_policies(policy: &str) -> Option<Vec<NetKind>> {
    match policy {
        "attention" => Some(vec![NetKind::Attention]),
        "mlp" => Some(vec![NetKind::Mlp]),
        "both" => Some(vec![NetKind::Attention, NetKind::Mlp]),
        _ => None,
    }
}

/// Options of [`generalize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralizeOptions {
    /// Training placements (the paper: 10).
    pub train: usize,
    /// Test placements (the paper: 20).
    pub test: usize,
    /// The networks to clone and evaluate.
    pub policies: Vec<NetKind>,
    /// iLQG iterations at most per placement.
    pub max_iterations: u64,
    /// Auxiliary pre-training placements (default 16; 0 skips pre-training). On peg, seed
    /// 0, training placements only: 4 with random goals gave the attention network 1/10, 16
    /// gave 4/10 (4 with the task's goal: 3/10); each costs an iLQG run (16: 112 s with
    /// their pre-training).
    pub pretrain: usize,
    /// Free-space goals of the pre-training placements ([`GoalBox`]: the goal lifted above
    /// the fixed part, so that the auxiliary references end without an insertion); None (the
    /// default) keeps the goal in the fit. An options document without the field reads as
    /// [`DEFAULT_GOAL_BOX`], the default before [`FixedBox`].
    #[serde(default = "default_goal_box")]
    pub pretrain_goals: Option<GoalBox>,
    /// Where the fixed part of each pre-training placement is moved first ([`FixedBox`],
    /// its goal with it, so the auxiliary references still end in an insertion; default
    /// [`DEFAULT_FIXED_BOX`]); None keeps it where the task puts it.
    #[serde(default)]
    pub pretrain_fixed: Option<FixedBox>,
    /// Half-width of the placement square around the hard start (m).
    pub half_width_m: f64,
    /// Cloning settings (pre-training and fine-tuning alike).
    pub bc: BcConfig,
    /// How the cloning data is drawn from each teacher (the task's `[nn.data]`).
    #[serde(default)]
    pub data: DataConfig,
    /// The architecture of every network run; its `kind` is replaced by each of `policies`.
    #[serde(default)]
    pub net: NetConfig,
    /// Data-aggregation rounds after cloning over the training and the auxiliary
    /// placements (see the module docs; 0 = the paper's single supervised step). Default 2
    /// (`docs/decisions.md` has what they gain); an options document without the field ran
    /// none.
    #[serde(default)]
    pub dagger: usize,
    /// Rollouts of the network per placement (training and auxiliary) and round: one
    /// noise-free, the rest with the teacher's exploration noise. Default 3.
    #[serde(default)]
    pub dagger_rollouts: usize,
    /// The teacher's trust region in those rounds (mm): a network rollout is relabelled only
    /// up to its first step whose end-effector points are farther than this from the
    /// teacher's noise-free rollout at that step, since a time-varying linear teacher's
    /// label is its linearisation's, right only near its own trajectory. 0 relabels every
    /// state. Default 5.
    #[serde(default = "default_dagger_radius")]
    pub dagger_radius_mm: f64,
    /// Guided-policy-search rounds after cloning (see the module docs; 0 = the paper's
    /// single supervised step): each training placement's iLQG takes one step whose cost
    /// adds the network term (the network linearised along the teacher's trajectory), then
    /// the network is fine-tuned on the new teachers' rollouts. Default 0: they cost far
    /// more than they gained where measured (`docs/decisions.md`).
    #[serde(default)]
    pub gps_rounds: usize,
    /// Weight of the network term in the teachers' cost in those rounds (default 0.01, the
    /// reference BADMM's initial `pol_wt`).
    #[serde(default = "default_gps_weight")]
    pub gps_weight: f64,
    /// Train the teachers of these training placements only (indices) and stop there (the
    /// replay of a run cancelled after them), reporting them as
    /// [`GeneralizeReport::cancelled`]; None (the default) runs to the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teachers_only: Option<Vec<usize>>,
    /// Train only this shard's teachers and stop there ([`GeneralizeReport::shard`]); the
    /// units are the training placements (0 to train - 1), then the auxiliary ones.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<super::Shard>,
    /// Every teacher of the run, as its shards trained them: the run clones from these
    /// instead of training any.
    #[serde(skip)]
    pub teachers_given: Option<std::sync::Arc<Vec<TeacherRecord>>>,
}

fn default_dagger_radius() -> f64 {
    5.0
}

fn default_gps_weight() -> f64 {
    0.01
}

fn default_goal_box() -> Option<GoalBox> {
    Some(DEFAULT_GOAL_BOX)
}

impl Default for GeneralizeOptions {
    fn default() -> Self {
        GeneralizeOptions {
            train: 10,
            test: 20,
            policies: vec![NetKind::Attention],
            max_iterations: 20,
            pretrain: DEFAULT_PRETRAIN,
            pretrain_goals: None,
            pretrain_fixed: Some(DEFAULT_FIXED_BOX),
            half_width_m: DEFAULT_HALF_WIDTH_M,
            bc: BcConfig::default(),
            data: DataConfig::default(),
            net: NetConfig::default(),
            dagger: DEFAULT_DAGGER,
            dagger_rollouts: 3,
            dagger_radius_mm: default_dagger_radius(),
            gps_rounds: 0,
            gps_weight: default_gps_weight(),
            teachers_only: None,
            shard: None,
            teachers_given: None,
        }
    }
}

/// Successes out of placements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitCount {
    /// Successful rollouts.
    pub successes: u64,
    /// Placements.
    pub total: u64,
}

/// One placement's evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlacementResult {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Roll (rad).
    pub roll: f64,
    /// Yaw (rad).
    pub yaw: f64,
    /// `train` or `test`.
    pub split: Split,
    /// The network's noise-free rollout succeeded.
    pub success: bool,
    /// Its true final distance to the goal (mm).
    pub final_distance_mm: f64,
    /// How deep the part was in the fit at the end (mm, along the insertion axis from the
    /// entry; 0 outside it).
    #[serde(default)]
    pub depth_mm: f64,
    /// How far sideways it reached the approach line (mm): at the first step of the
    /// insertion stretch (the top of the line, above the parts), the largest distance of an
    /// end-effector point from its reference point across the insertion direction (the
    /// reference's from that step to its last), so that lagging behind along the line does
    /// not count: it tells a network that missed the line from one that lost the fit on
    /// the descent.
    #[serde(default)]
    pub entry_offset_mm: f64,
    /// Training placements: whether its iLQG teacher succeeded (a network cloned from a
    /// failed teacher has nothing right to copy there). None for test placements.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teacher_success: Option<bool>,
    /// Training placements: how many of its teacher's noisy cloning rollouts succeeded, out
    /// of how many (how robust the teacher is: a student drifts like a noisy rollout, and
    /// cannot be expected to succeed where its teacher's own noisy rollouts fail). None for
    /// test placements.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teacher_rollouts: Option<SplitCount>,
    /// Training placements: the iLQG iterations its teacher took (0: the warm start alone,
    /// which already succeeded). None for test placements.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teacher_iterations: Option<u64>,
}

/// One policy's results (its JSON document in the generalization report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyReport {
    /// `attention` or `mlp`.
    pub policy: String,
    /// Training placements.
    pub train: SplitCount,
    /// Test placements.
    pub test: SplitCount,
    /// Every placement, training first.
    pub placements: Vec<PlacementResult>,
    /// The states its DAgger rounds relabelled (all zero without them).
    #[serde(default)]
    pub relabelled: Relabelled,
}

/// The network's states the DAgger rounds relabelled with a teacher's action, by where the
/// rollout started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Relabelled {
    /// From the training placements (their iLQG teachers).
    pub training: u64,
    /// From the auxiliary placements (their own iLQG teachers, toward their own goals).
    pub auxiliary: u64,
}

/// Wall-clock time per phase (s); not reproducible, kept apart from the results.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct GeneralizeTimings {
    /// Sampling and planning the placements.
    pub placements_s: f64,
    /// iLQG on the training placements.
    pub ilqg_s: f64,
    /// iLQG on the pre-training placements and pre-training of every network.
    pub pretrain_s: f64,
    /// Cloning (fine-tuning) of every network.
    pub cloning_s: f64,
    /// Data-aggregation rounds (network rollouts from the training and auxiliary placements,
    /// relabelling and fine-tuning) of every network.
    #[serde(default)]
    pub dagger_s: f64,
    /// Guided-policy-search rounds (an iLQG step toward the network on every training
    /// placement, then fine-tuning) of every network.
    #[serde(default)]
    pub gps_s: f64,
    /// Noise-free rollouts of every network from every placement.
    pub evaluation_s: f64,
}

/// The report of [`generalize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralizeReport {
    /// Task name.
    pub task: String,
    /// The rectangle the placements were drawn from.
    pub rect: PlacementRect,
    /// Draws the planner rejected (split and pre-training placements).
    pub rejected: u64,
    /// Training placements whose iLQG teacher succeeded.
    pub teacher: SplitCount,
    /// Of those teachers, how many are the warm start alone, which already succeeded
    /// ([`DataConfig::warm_teachers`]).
    #[serde(default)]
    pub warm_teachers: u64,
    /// The noisy cloning rollouts of those teachers that succeeded, out of all of them.
    #[serde(default = "no_count")]
    pub teacher_rollouts: SplitCount,
    /// Auxiliary (pre-training) placements whose iLQG teacher reached its own goal.
    #[serde(default = "no_count")]
    pub pretrain_teacher: SplitCount,
    /// Per policy, in the order asked for.
    pub results: Vec<PolicyReport>,
    /// The mp-pd baseline from the same placements (the plan tracked by the joint PD, no
    /// network): what the networks add to their plans. None when the run made no networks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mp_pd: Option<Box<PolicyReport>>,
    /// Where the time went (not compared between runs).
    pub timings: GeneralizeTimings,
    /// The estimation noise and cell errors every placement's geometry was drawn with (the
    /// task's `[noise]` as the run saw it; the four pose fields zero: the poses known exactly,
    /// `--noise none`).
    #[serde(default)]
    pub noise: crate::task::NoiseSpec,
    /// The protocol the run followed ([`Protocol::of`] its settings).
    #[serde(default)]
    pub protocol: Protocol,
    /// Set when the run stopped after its first training teachers (cancelled, or
    /// [`GeneralizeOptions::teachers_only`]): what it kept. `results` is then empty and
    /// `teacher` counts only the teachers kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cancelled: Option<PartialRun>,
    /// Set for a shard's run ([`GeneralizeOptions::shard`]): the units it trained. `results`
    /// is then empty, and `teacher` and `pretrain_teacher` count its teachers only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardPart>,
    /// A shard's teachers, for its shard file; not recorded in a session.
    #[serde(skip)]
    pub shard_teachers: Vec<TeacherRecord>,
}

/// The protocol a generalization run followed, named from its settings so that a report
/// cannot be mistaken for the other's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// The paper's section V-B: auxiliary data with free-space goals, one supervised step (no
    /// DAgger or guided rounds), the poses known exactly.
    Paper,
    /// fitbench's default: auxiliary placements with the fixed part moved (their references
    /// end in insertions), [`DEFAULT_DAGGER`] DAgger rounds, the poses known exactly.
    Fitbench,
    /// Any other combination of those settings.
    #[default]
    Custom,
}

impl Protocol {
    /// The protocol of a run with `opts`, its placements drawn with `noise`.
    pub fn of(opts: &GeneralizeOptions, noise: &crate::task::NoiseSpec) -> Protocol {
        let common = opts.pretrain > 0 && opts.gps_rounds == 0 && noise.poses_exact();
        let free = opts.pretrain_goals.is_some() && opts.pretrain_fixed.is_none();
        let moved = opts.pretrain_goals.is_none() && opts.pretrain_fixed == Some(DEFAULT_FIXED_BOX);
        match (common, opts.dagger) {
            (true, 0) if free => Protocol::Paper,
            (true, DEFAULT_DAGGER) if moved => Protocol::Fitbench,
            _ => Protocol::Custom,
        }
    }

    /// Its name in the report and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Paper => "paper",
            Protocol::Fitbench => "fitbench",
            Protocol::Custom => "custom",
        }
    }
}

/// DAgger rounds of a generalization run by default ([`GeneralizeOptions::dagger`]).
pub const DEFAULT_DAGGER: usize = 2;

/// What a shard of a generalization run trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardPart {
    /// Which shard.
    pub shard: super::Shard,
    /// Its units: training placement i is unit i, auxiliary placement j is unit train + j.
    pub units: Vec<u64>,
    /// The run's units in all (training and auxiliary placements).
    pub of: u64,
}

/// One teacher as a shard writes it: what cloning and relabelling need of it, not its iLQG
/// state (so a sharded run cannot take guided-policy-search rounds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeacherRecord {
    /// Its unit ([`ShardPart::units`]).
    pub unit: u64,
    /// How it fared.
    pub outcome: TeacherOutcome,
    /// The states of its cloning rollouts, the noise-free one first (T rows of dX each).
    pub states: RolloutStates,
    /// Its final controller.
    pub controller: LinearGaussian,
}

/// What a generalization run stopped after its teachers kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialRun {
    /// The training placements (indices, ascending) whose teachers finished.
    pub teachers: Vec<u64>,
    /// The placements, with those teachers' outcomes.
    pub map: GeneralizeMap,
}

/// Progress of [`generalize`].
#[derive(Debug, Clone)]
pub struct GeneralizeProgress {
    /// `placements`, `ilqg`, `pretrain`, `cloning`, `evaluation`.
    pub phase: &'static str,
    /// Done in this phase.
    pub done: u64,
    /// Total in this phase.
    pub total: u64,
    /// For a person.
    pub message: String,
    /// The map so far, when it changed: once the placements are drawn and as each training
    /// placement's teacher finishes.
    pub map: Option<Box<GeneralizeMap>>,
}

/// The placements of a run in progress, for a front to draw before the run is over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeneralizeMap {
    /// The rectangle they are drawn from.
    pub rect: PlacementRect,
    /// The training and test placements in draw order.
    pub placements: Vec<MapPoint>,
    /// Draws the planner rejected so far.
    pub rejected: u64,
}

/// One placement on the map of a run in progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapPoint {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Roll (rad).
    pub roll: f64,
    /// Yaw (rad).
    pub yaw: f64,
    /// `train` or `test`.
    pub split: Split,
    /// A training placement's iLQG teacher succeeded (None: not trained yet, or a test one).
    pub teacher_success: Option<bool>,
}

impl GeneralizeMap {
    /// The map of `placements` (the first `train` are the training ones) with the teachers'
    /// outcomes known so far (by placement; None or missing: not trained yet).
    fn of(
        rect: &PlacementRect,
        placements: &Placements,
        train: usize,
        teachers: &[Option<TeacherOutcome>],
    ) -> Box<GeneralizeMap> {
        Box::new(GeneralizeMap {
            rect: *rect,
            placements: placements
                .placements
                .iter()
                .enumerate()
                .map(|(i, p)| MapPoint {
                    x: p.x,
                    y: p.y,
                    roll: p.roll,
                    yaw: p.yaw,
                    split: if i < train { Split::Train } else { Split::Test },
                    teacher_success: teachers.get(i).copied().flatten().map(|t| t.success),
                })
                .collect(),
            rejected: placements.rejected.len() as u64,
        })
    }
}

/// The states of a teacher's rollouts: per rollout, T rows of dX.
pub type RolloutStates = Vec<Vec<Vec<f64>>>;

/// A teacher's outcome, its cloning rollouts' states and the trained controller.
type Teacher = (TeacherOutcome, RolloutStates, Trainer);

/// How a teacher fared: its noise-free rollout, and its noisy cloning rollouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TeacherOutcome {
    /// Its noise-free rollout succeeded.
    pub success: bool,
    /// Of its noisy cloning rollouts, how many succeeded.
    pub rollouts: SplitCount,
    /// The iLQG iterations it took (0: the warm start alone, [`DataConfig::warm_teachers`]).
    #[serde(default)]
    pub iterations: u64,
}

fn no_count() -> SplitCount {
    SplitCount {
        successes: 0,
        total: 0,
    }
}

/// A training error of placement `p`, named as the experiment reports it.
fn placement_err(ctx: &TrialContext<'_>, p: &Placement, source: TrainError) -> ExperimentError {
    ExperimentError::Train {
        task: ctx.spec.name.clone(),
        start: format!("placement{}", p.trial),
        trial: p.trial,
        source: Box::new(source),
    }
}

/// The simulated cell of placement `p` (its trial's estimation noise and geometry).
/// The joint servo of placement `p` when the teachers ran on one (`gps.init.servo_omega`
/// above 0): its plan tracked on `cell`'s G, as [`crate::gps::Trainer::new`] builds it, so
/// that the network's actions are the corrections its teachers' were.
fn placement_servo(
    ctx: &TrialContext<'_>,
    p: &Placement,
    cell: &crate::sim::Cell,
) -> Option<crate::control::JointServo> {
    let omega = ctx.gps.init.servo_omega;
    (omega > 0.0).then(|| {
        let ctx = &p.context(ctx);
        let g = crate::gps::warm_start_g(ctx.assets, ctx.spec, cell);
        let r = &p.plan.reference;
        crate::control::JointServo::on_inertia(r.q.clone(), r.dt, &g, omega)
    })
}

fn placement_cell(
    ctx: &TrialContext<'_>,
    p: &Placement,
    sim_cfg: &SimConfig,
) -> Result<crate::sim::Cell, ExperimentError> {
    let ctx = &p.context(ctx);
    trial_cell(&p.setup(ctx), sim_cfg).map_err(|e| placement_err(ctx, p, e))
}

/// iLQG from one placement and its cloning data (one noise-free and `data.rollouts` noisy
/// rollouts of the final controller, labelled with its mean actions). Returns the teacher's
/// success too.
fn teacher_data(
    ctx: &TrialContext<'_>,
    p: &Placement,
    data: &DataConfig,
    cancel: &AtomicBool,
) -> Result<Teacher, ExperimentError> {
    let err = |source| placement_err(ctx, p, source);
    let ctx = &p.context(ctx);
    let mut trainer = Trainer::new(&p.setup(ctx), Method::MpIlqg, ctx.gps.clone()).map_err(err)?;
    if data.warm_teachers {
        // A warm start that succeeds ends training before its first iteration.
        trainer.last_eval = Some(trainer.evaluate().map_err(err)?);
    }
    train_until_success(&mut trainer, ctx.max_iterations, &mut |_, _| {
        !cancel.load(Ordering::Relaxed)
    })
    .map_err(err)?;
    if cancel.load(Ordering::Relaxed) {
        return Err(ExperimentError::Cancelled);
    }
    let (mut outcome, mut states) = teacher_states(ctx, p, &trainer, &[1 << 40], data)?;
    if outcome.success && data.polish_iterations > 0 {
        // Polish (DataConfig::polish_iterations): go on iterating, keep the controller
        // whose noisy rollouts succeed most.
        let mut best = trainer.clone();
        for _ in 0..data.polish_iterations {
            if outcome.rollouts.successes == outcome.rollouts.total
                || cancel.load(Ordering::Relaxed)
            {
                break;
            }
            match trainer.iterate() {
                Ok(row) if row.success => {
                    let (o, st) = teacher_states(ctx, p, &trainer, &[1 << 40], data)?;
                    if o.rollouts.successes > outcome.rollouts.successes {
                        (outcome, states, best) = (o, st, trainer.clone());
                    }
                }
                Ok(_) => {}
                Err(TrainError::Gps(
                    crate::gps::GpsError::EtaDiverged { .. }
                    | crate::gps::GpsError::FitSingular { .. },
                )) => break,
                Err(e) => return Err(err(e)),
            }
        }
        trainer = best;
    }
    if cancel.load(Ordering::Relaxed) {
        return Err(ExperimentError::Cancelled);
    }
    Ok((outcome, states, trainer))
}

/// The cloning data of `trainer`'s current controller from placement `p`: the states of its
/// noise-free rollout and of `data.rollouts` noisy ones, their noise scaled by
/// `data.noise_scale` (noise paths `[trial, path.., s]`,
/// disjoint from the training iterations' `[trial, it, s]`, it < 2^32), and its success.
fn teacher_states(
    ctx: &TrialContext<'_>,
    p: &Placement,
    trainer: &Trainer,
    path: &[u64],
    data: &DataConfig,
) -> Result<(TeacherOutcome, RolloutStates), ExperimentError> {
    let err = |source| placement_err(ctx, p, source);
    let eval = match trainer.last_eval.clone() {
        Some(e) => e,
        None => trainer.evaluate().map_err(err)?,
    };
    let t = eval.t;
    let du = eval.du;
    let noises: Vec<Noise> = (0..data.rollouts as u64)
        .map(|s| {
            let mut at = vec![p.trial];
            at.extend_from_slice(path);
            at.push(s);
            let mut n = Noise::draw(&p.tree, &at, t, du, 2.0);
            n.data.iter_mut().for_each(|v| *v *= data.noise_scale);
            n
        })
        .collect();
    let noisy = rollouts(trainer.cell(), trainer.controller(), &noises, t)
        .map_err(|e| err(TrainError::Sim(e.to_string())))?;
    let states = std::iter::once(&eval)
        .chain(noisy.iter())
        .map(|r| (0..r.t).map(|s| r.x_row(s).to_vec()).collect())
        .collect();
    let outcome = TeacherOutcome {
        iterations: trainer.iterations.len() as u64,
        success: eval.success,
        rollouts: SplitCount {
            successes: noisy.iter().filter(|r| r.success).count() as u64,
            total: noisy.len() as u64,
        },
    };
    Ok((outcome, states))
}

/// Relative step of the central differences of [`linearise`]: `h_j = LINEARISE_STEP (1 +
/// |x_j|)`.
pub const LINEARISE_STEP: f64 = 1e-5;

/// `policy` linearised along `states` (one state of dX per step; T = `like.t`): at step t,
/// `K_t = d pi_t / dx` at `x_t` by central differences and `k_t = pi_t(x_t) - K_t x_t`, so the
/// linear controller reproduces the policy's action at `x_t` and its first-order change
/// around it. The covariances are `like`'s (the teacher's), so the penalty built from it
/// measures how far the teacher's and the network's mean actions differ in the teacher's
/// own exploration metric (the network term of a guided-policy-search step,
/// [`crate::gps::QuadCost::add_policy_penalty`]).
pub fn linearise(
    policy: &dyn Policy,
    states: &[Vec<f64>],
    like: &LinearGaussian,
) -> Result<LinearGaussian, ExperimentError> {
    let (t, dx, du) = (like.t, like.dx, like.du);
    if states.len() != t || states.iter().any(|x| x.len() != dx) {
        return Err(ExperimentError::BadInput(format!(
            "linearise: {} states of {:?} numbers for a controller of T = {t}, dX = {dx}",
            states.len(),
            states.first().map(|x| x.len())
        )));
    }
    let zeros = vec![0.0; du];
    let (mut up, mut um) = (vec![0.0; du], vec![0.0; du]);
    let mut out = like.clone();
    for (step, x0) in states.iter().enumerate() {
        let mut x = x0.clone();
        let k = &mut out.k_mat[step];
        for j in 0..dx {
            let h = LINEARISE_STEP * (1.0 + x0[j].abs());
            x[j] = x0[j] + h;
            policy.act(step, &x, &zeros, &mut up);
            x[j] = x0[j] - h;
            policy.act(step, &x, &zeros, &mut um);
            x[j] = x0[j];
            for i in 0..du {
                k[(i, j)] = (up[i] - um[i]) / (2.0 * h);
            }
        }
        policy.act(step, x0, &zeros, &mut up);
        let kv = &mut out.k_vec[step];
        for i in 0..du {
            kv[i] = up[i] - (0..dx).map(|j| k[(i, j)] * x0[j]).sum::<f64>();
        }
    }
    Ok(out)
}

/// `f` over `items` in parallel (in order, as `par_iter` gives them), telling `tick` on the
/// calling thread, each time one finishes, how many have, which one it was and `note` of its
/// result: the parallel work runs on a scoped thread, the calling thread only counts.
fn par_map_counted<T: Sync, R: Send, M: Send>(
    items: &[T],
    f: impl Fn(&T) -> R + Sync + Send,
    note: impl Fn(&R) -> M + Sync + Send,
    tick: &mut dyn FnMut(u64, usize, M),
) -> Vec<R> {
    let (tx, rx) = std::sync::mpsc::channel::<(usize, M)>();
    std::thread::scope(|s| {
        let worker = s.spawn(move || {
            items
                .par_iter()
                .enumerate()
                .map(|(i, x)| {
                    let r = f(x);
                    let _ = tx.send((i, note(&r)));
                    r
                })
                .collect::<Vec<R>>()
        });
        // The loop ends when the worker is done and its sender dropped.
        for (done, (i, m)) in rx.iter().enumerate() {
            tick(done as u64 + 1, i, m);
        }
        match worker.join() {
            Ok(v) => v,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}

/// iLQG from each of `placements`, in parallel, and the cloning data of its final controller
/// ([`teacher_data`]), in placement order; `tick` is told, as each finishes, how many have,
/// its index and how it fared (None: an error, or cancelled).
fn teachers(
    ctx: &TrialContext<'_>,
    placements: &[Placement],
    cfg: &DataConfig,
    cancel: &AtomicBool,
    tick: &mut dyn FnMut(u64, usize, Option<TeacherOutcome>),
) -> Vec<Result<Teacher, ExperimentError>> {
    par_map_counted(
        placements,
        |p| teacher_data(ctx, p, cfg, cancel),
        |r| r.as_ref().ok().map(|t| t.0),
        tick,
    )
}

/// The cloning data of `per`, the teachers of the first `per.len()` of `placements` (each
/// its outcome, rollout states and controller): their rollouts in placement order, the
/// noise-free one first, each placement with its own reference (index = its position),
/// labelled with its mean actions and precisions ([`BcRollout::from_teacher`]); and each
/// teacher's outcome and controller.
fn assemble(
    placements: &[Placement],
    per: Vec<(TeacherOutcome, RolloutStates, LinearGaussian)>,
    layout: StateLayout,
) -> (BcData, Vec<TeacherOutcome>, Vec<LinearGaussian>) {
    let mut data = BcData::new(layout);
    let mut ok = Vec::with_capacity(per.len());
    let mut controllers = Vec::with_capacity(per.len());
    for (p, (outcome, states, controller)) in placements.iter().zip(per) {
        ok.push(outcome);
        let r = data.add_reference(p.plan.reference.ee.clone());
        for s in states {
            data.rollouts
                .push(BcRollout::from_teacher(r, s, &controller));
        }
        controllers.push(controller);
    }
    (data, ok, controllers)
}

/// The trainers of `per` apart, and the rest as [`assemble`] takes it.
fn split_trainers(
    per: Vec<Teacher>,
) -> (
    Vec<(TeacherOutcome, RolloutStates, LinearGaussian)>,
    Vec<Trainer>,
) {
    per.into_iter()
        .map(|(o, s, t)| ((o, s, t.controller().clone()), t))
        .unzip()
}

/// The records of `units` from `given` (each unit once, as the merge checked), in order, as
/// [`assemble`] takes them.
fn from_records(
    given: &[TeacherRecord],
    units: std::ops::Range<u64>,
) -> Result<Vec<(TeacherOutcome, RolloutStates, LinearGaussian)>, ExperimentError> {
    units
        .map(|u| {
            given
                .iter()
                .find(|r| r.unit == u)
                .map(|r| (r.outcome, r.states.clone(), r.controller.clone()))
                .ok_or_else(|| {
                    ExperimentError::BadInput(format!(
                        "the shards hold no teacher of unit {u}; run every shard of the run"
                    ))
                })
        })
        .collect()
}

/// The cloning data of `placements` (pre-training's, and the tests'): iLQG from each, in
/// parallel, then the states of its final controller's rollouts drawn as `cfg` says
/// ([`assemble`]). Also each teacher's success and the trained teachers. `tick` is told
/// how many teachers are done as each finishes.
pub fn cloning_data(
    ctx: &TrialContext<'_>,
    placements: &[Placement],
    layout: StateLayout,
    cfg: &DataConfig,
    cancel: &AtomicBool,
    tick: &mut dyn FnMut(u64),
) -> Result<(BcData, Vec<TeacherOutcome>, Vec<Trainer>), ExperimentError> {
    let per: Vec<Teacher> = teachers(ctx, placements, cfg, cancel, &mut |done, _, _| tick(done))
        .into_iter()
        .collect::<Result<_, _>>()?;
    let (per, trainers) = split_trainers(per);
    let (data, outcomes, _) = assemble(placements, per, layout);
    Ok((data, outcomes, trainers))
}

/// The network acting, with the teacher's exploration noise L_t eps_t added (the teacher's
/// covariance is what its own samples explored with). `net` has noise scale 0.
struct NoisyNet<'a> {
    net: &'a crate::nn::NetPolicy,
    teacher: &'a LinearGaussian,
}

impl Policy for NoisyNet<'_> {
    fn servo(&self) -> Option<&crate::control::JointServo> {
        self.net.servo()
    }

    fn act(&self, t: usize, x: &[f64], eps: &[f64], u: &mut [f64]) {
        let du = u.len();
        self.net.act(t, x, eps, u);
        let l = &self.teacher.chol[t.min(self.teacher.t.saturating_sub(1))];
        for i in 0..du {
            for j in 0..=i {
                u[i] += l[(i, j)] * eps[j];
            }
        }
    }
}

/// The states `net` visits from placement `p` (training or auxiliary, `teacher` its own) in
/// DAgger round `round`: `rollouts` rollouts, the first noise-free, each cut at its first
/// step whose end-effector points are more than `radius_mm` from the teacher's noise-free
/// rollout at that step (0 = not cut; an empty rollout is dropped).
fn net_states(
    ctx: &TrialContext<'_>,
    net: &Net,
    (p, teacher): (&Placement, &LinearGaussian),
    sim_cfg: &SimConfig,
    round: usize,
    (n_rollouts, radius_mm): (usize, f64),
) -> Result<Vec<Vec<Vec<f64>>>, ExperimentError> {
    let err = |source| placement_err(ctx, p, source);
    let cell = placement_cell(ctx, p, sim_cfg)?;
    let du = cell.layout().du();
    let mut policy = net
        .policy(p.plan.reference.ee.clone())
        .and_then(|p| p.with_noise_std(vec![0.0; du]))
        .map_err(nn_err)?;
    policy.servo = placement_servo(ctx, p, &cell);
    let noisy = NoisyNet {
        net: &policy,
        teacher,
    };
    let t = p.plan.reference.q.len();
    let layout = cell.layout();
    let own = rollout(&cell, teacher, &Noise::zeros(t, du), t)
        .map_err(|e| err(TrainError::Sim(e.to_string())))?;
    let own: Vec<Vec<f64>> = (0..own.t).map(|s| own.x_row(s).to_vec()).collect();
    let mut out = Vec::with_capacity(n_rollouts);
    for s in 0..n_rollouts as u64 {
        let r = if s == 0 {
            rollout(&cell, &policy, &Noise::zeros(t, du), t)
        } else {
            // Paths disjoint from the training iterations' and the teacher samples'.
            let noise = Noise::draw(&p.tree, &[p.trial, 2 << 40, round as u64, s], t, du, 2.0);
            rollout(&cell, &noisy, &noise, t)
        }
        .map_err(|e| err(TrainError::Sim(e.to_string())))?;
        let states: Vec<Vec<f64>> = (0..r.t).map(|s| r.x_row(s).to_vec()).collect();
        let n = trusted_prefix(layout, &states, &own, radius_mm);
        if n > 0 {
            out.push(states[..n].to_vec());
        }
    }
    Ok(out)
}

/// How many leading steps of `states` stay within `radius_mm` of `teacher` (one state per
/// step, both in `layout`): the steps before the first one at which any of the three
/// end-effector points is farther than `radius_mm` from the teacher's at the same step, at
/// most the shorter length. `radius_mm <= 0` keeps every step both have.
pub fn trusted_prefix(
    layout: StateLayout,
    states: &[Vec<f64>],
    teacher: &[Vec<f64>],
    radius_mm: f64,
) -> usize {
    let o = layout.points();
    let apart_mm = |a: &[f64], b: &[f64]| -> f64 {
        (0..3)
            .map(|k| {
                (0..3)
                    .map(|c| (a[o + 3 * k + c] - b[o + 3 * k + c]).powi(2))
                    .sum::<f64>()
            })
            .fold(0.0f64, f64::max)
            .sqrt()
            * 1e3
    };
    states
        .iter()
        .zip(teacher)
        .take_while(|(a, b)| radius_mm <= 0.0 || apart_mm(a, b) <= radius_mm)
        .count()
}

fn nn_err(e: crate::nn::NnError) -> ExperimentError {
    match e {
        crate::nn::NnError::Cancelled { .. } => ExperimentError::Cancelled,
        e => ExperimentError::BadInput(format!("network: {e}")),
    }
}

/// The placements of a run: the split (the first `opts.train` are training) and the
/// auxiliary pre-training ones, drawn from the rectangle `rect`.
struct Drawn {
    rect: PlacementRect,
    split: Placements,
    aux: Placements,
}

/// The training placements' iLQG teachers, in placement order: their cloning data, how each
/// fared, and the trained controllers. Some of the training placements only when the run
/// stopped after their teachers ([`GeneralizeOptions::teachers_only`], or a cancel).
struct Taught {
    /// The training placements they are of (indices, ascending).
    indices: Vec<usize>,
    data: BcData,
    outcomes: Vec<TeacherOutcome>,
    controllers: Vec<LinearGaussian>,
    /// Their iLQG state (empty when they came from shards).
    trainers: Vec<Trainer>,
}

/// The generalization run (see the module docs). `progress` is told at every phase, as each
/// placement's iLQG teacher or evaluation finishes (on the calling thread) and after every
/// cloning epoch; `cancel` stops it between iterations and epochs. A run cancelled after some
/// training teachers finished returns those as a partial report
/// ([`GeneralizeReport::cancelled`]), which `teachers_only` reproduces.
pub fn generalize(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    tree: &SeedTree,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<GeneralizeReport, ExperimentError> {
    validate(opts)?;
    let ctx = &TrialContext {
        max_iterations: opts.max_iterations,
        repeat: crate::gps::Repeat::NONE,
        ..*ctx
    };
    let mut timings = GeneralizeTimings::default();
    let drawn = draw(ctx, opts, tree, cancel, progress, &mut timings)?;
    let t0 = Instant::now();
    if let Some(shard) = opts.shard {
        let mut r = shard_teachers(ctx, opts, &drawn, shard, cancel, progress)?;
        timings.ilqg_s = t0.elapsed().as_secs_f64();
        r.timings = timings;
        return Ok(r);
    }
    let taught = match &opts.teachers_given {
        Some(given) => given_teachers(ctx, opts, &drawn, given)?,
        None => train_teachers(ctx, opts, &drawn, cancel, progress)?,
    };
    timings.ilqg_s = t0.elapsed().as_secs_f64();
    let partial = |timings| {
        let mut r = report(
            (ctx, opts),
            &drawn,
            &taught,
            Vec::new(),
            no_count(),
            timings,
        );
        r.cancelled = Some(PartialRun {
            teachers: taught.indices.iter().map(|&i| i as u64).collect(),
            map: *GeneralizeMap::of(&drawn.rect, &drawn.split, opts.train, &known(&taught)),
        });
        r
    };
    if opts.teachers_only.is_some() || taught.outcomes.len() < opts.train {
        return Ok(partial(timings));
    }
    match networks(
        ctx,
        opts,
        tree,
        (&drawn, &taught),
        cancel,
        progress,
        &mut timings,
    ) {
        Ok((results, pretrain_teacher)) => {
            let t0 = Instant::now();
            let mp_pd = mp_pd_all(ctx, &drawn.split.placements, &taught.outcomes)?;
            timings.evaluation_s += t0.elapsed().as_secs_f64();
            let mut r = report(
                (ctx, opts),
                &drawn,
                &taught,
                results,
                pretrain_teacher,
                timings,
            );
            r.mp_pd = Some(Box::new(mp_pd));
            Ok(r)
        }
        Err(ExperimentError::Cancelled) => Ok(partial(timings)),
        Err(e) => Err(e),
    }
}

/// Refuse options the run cannot start from.
fn validate(opts: &GeneralizeOptions) -> Result<(), ExperimentError> {
    if opts.train == 0 {
        return Err(ExperimentError::BadInput(
            "train=0: the network needs at least one training placement".into(),
        ));
    }
    if opts.policies.is_empty() {
        return Err(ExperimentError::BadInput(
            "no policy to evaluate: attention, mlp or both".into(),
        ));
    }
    let sharded = opts.shard.is_some() || opts.teachers_given.is_some();
    if sharded && opts.gps_rounds > 0 {
        return Err(ExperimentError::BadInput(format!(
            "gps_rounds {}: the guided rounds go on training the teachers, whose iLQG state a \
             shard does not keep; shard a run with gps_rounds 0",
            opts.gps_rounds
        )));
    }
    if sharded && opts.teachers_only.is_some() {
        return Err(ExperimentError::BadInput(
            "a shard trains its own share of the teachers; it cannot also replay a cancelled \
             run's"
                .into(),
        ));
    }
    opts.bc.validate().map_err(nn_err)
}

/// A shard's run: the teachers of its units (training placements, then auxiliary ones, as
/// [`super::Shard::takes`] picks them), in parallel, reported with their records
/// ([`GeneralizeReport::shard_teachers`]) and no network.
fn shard_teachers(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    drawn: &Drawn,
    shard: super::Shard,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<GeneralizeReport, ExperimentError> {
    let train = opts.train as u64;
    let units: Vec<u64> = (0..train + opts.pretrain as u64)
        .filter(|&u| shard.takes(u))
        .collect();
    let placements: Vec<Placement> = units
        .iter()
        .map(|&u| match u.checked_sub(train) {
            None => drawn.split.placements[u as usize].clone(),
            Some(j) => drawn.aux.placements[j as usize].clone(),
        })
        .collect();
    let n = units.len() as u64;
    progress(GeneralizeProgress {
        phase: "ilqg",
        done: 0,
        total: n,
        message: format!("shard {shard}: iLQG on {n} of the run's teachers"),
        map: None,
    });
    let per = teachers(ctx, &placements, &opts.data, cancel, &mut |done, _, _| {
        progress(GeneralizeProgress {
            phase: "ilqg",
            done,
            total: n,
            message: format!("shard {shard}: iLQG: {done} of {n} teachers done"),
            map: None,
        })
    });
    let mut records = Vec::with_capacity(units.len());
    for (&unit, r) in units.iter().zip(per) {
        let (outcome, states, trainer) = r?;
        records.push(TeacherRecord {
            unit,
            outcome,
            states,
            controller: trainer.controller().clone(),
        });
    }
    let count = |aux: bool| {
        let of: Vec<&TeacherRecord> = records
            .iter()
            .filter(|r| (r.unit >= train) == aux)
            .collect();
        SplitCount {
            successes: of.iter().filter(|r| r.outcome.success).count() as u64,
            total: of.len() as u64,
        }
    };
    let outcomes: Vec<TeacherOutcome> = records
        .iter()
        .filter(|r| r.unit < train)
        .map(|r| r.outcome)
        .collect();
    Ok(GeneralizeReport {
        task: ctx.spec.name.clone(),
        rect: drawn.rect,
        rejected: (drawn.split.rejected.len() + drawn.aux.rejected.len()) as u64,
        teacher: count(false),
        teacher_rollouts: teacher_rollouts(&outcomes),
        warm_teachers: warm_teachers(&outcomes),
        pretrain_teacher: count(true),
        results: Vec::new(),
        mp_pd: None,
        timings: GeneralizeTimings::default(),
        noise: ctx.spec.noise.clone(),
        protocol: Protocol::of(opts, &ctx.spec.noise),
        cancelled: None,
        shard: Some(ShardPart {
            shard,
            units,
            of: train + opts.pretrain as u64,
        }),
        shard_teachers: records,
    })
}

/// Refuse a teacher record (read from a shard file) whose controller or states are not of
/// this arm's sizes (dX = `dx`, dU = `du`) or not of one horizon.
fn check_record(r: &TeacherRecord, dx: usize, du: usize) -> Result<(), ExperimentError> {
    let c = &r.controller;
    let square =
        |m: &[nalgebra::DMatrix<f64>]| m.len() == c.t && m.iter().all(|m| m.shape() == (du, du));
    let ok = (c.dx, c.du) == (dx, du)
        && c.t > 0
        && c.k_mat.len() == c.t
        && c.k_mat.iter().all(|k| k.shape() == (du, dx))
        && c.k_vec.len() == c.t
        && c.k_vec.iter().all(|k| k.len() == du)
        && square(&c.cov)
        && square(&c.chol)
        && square(&c.inv_cov)
        && !r.states.is_empty()
        && r.states
            .iter()
            .all(|s| !s.is_empty() && s.len() <= c.t && s.iter().all(|x| x.len() == dx));
    if ok {
        Ok(())
    } else {
        Err(ExperimentError::BadInput(format!(
            "the shards' teacher of unit {} is not of this arm (dX {dx}, dU {du}) or not of one \
             horizon; run its shard again",
            r.unit
        )))
    }
}

/// The training placements' teachers as the run's shards trained them (`given`, every unit
/// once).
fn given_teachers(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    drawn: &Drawn,
    given: &[TeacherRecord],
) -> Result<Taught, ExperimentError> {
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let expected = (opts.train + opts.pretrain) as u64;
    if given.len() as u64 != expected {
        return Err(ExperimentError::BadInput(format!(
            "the shards hold {} teachers, the run has {expected} ({} training, {} auxiliary \
             placements); merge the shards of this run",
            given.len(),
            opts.train,
            opts.pretrain
        )));
    }
    for r in given {
        check_record(r, layout.dx(), layout.dof)?;
    }
    let per = from_records(given, 0..opts.train as u64)?;
    let (data, outcomes, controllers) =
        assemble(&drawn.split.placements[..opts.train], per, layout);
    Ok(Taught {
        indices: (0..opts.train).collect(),
        data,
        outcomes,
        controllers,
        trainers: Vec::new(),
    })
}

/// `Err(Cancelled)` once `cancel` is set.
fn check(cancel: &AtomicBool) -> Result<(), ExperimentError> {
    if cancel.load(Ordering::Relaxed) {
        Err(ExperimentError::Cancelled)
    } else {
        Ok(())
    }
}

/// Phase 0: the split placements (`tree.child(0)`) and the auxiliary ones (`tree.child(3)`),
/// each planned.
fn draw(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    tree: &SeedTree,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
    timings: &mut GeneralizeTimings,
) -> Result<Drawn, ExperimentError> {
    let rect = PlacementRect::around_hard(ctx.spec, opts.half_width_m)?;
    let n = opts.train + opts.test;
    let t0 = Instant::now();
    progress(GeneralizeProgress {
        phase: "placements",
        done: 0,
        total: (n + opts.pretrain) as u64,
        message: format!(
            "planning {n} placements and {} for pre-training",
            opts.pretrain
        ),
        map: None,
    });
    let split = sample_placements(ctx, n, &rect, AuxGoals::default(), &tree.child(0))?;
    let aux = sample_placements(
        ctx,
        opts.pretrain,
        &rect,
        AuxGoals {
            fixed: opts.pretrain_fixed.as_ref(),
            goal: opts.pretrain_goals.as_ref(),
        },
        &tree.child(3),
    )?;
    timings.placements_s = t0.elapsed().as_secs_f64();
    check(cancel)?;
    progress(GeneralizeProgress {
        phase: "placements",
        done: (n + opts.pretrain) as u64,
        total: (n + opts.pretrain) as u64,
        message: format!(
            "{n} placements drawn ({} unreachable draws redrawn)",
            split.rejected.len()
        ),
        map: Some(GeneralizeMap::of(&rect, &split, opts.train, &[])),
    });
    Ok(Drawn { rect, split, aux })
}

/// Phase 1: iLQG on the training placements (those of `teachers_only` when set), in
/// parallel, the map redrawn as each teacher finishes. Cancelled, it keeps the teachers that
/// finished, and is `Err(Cancelled)` when there are none.
fn train_teachers(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    drawn: &Drawn,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<Taught, ExperimentError> {
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let indices: Vec<usize> = match &opts.teachers_only {
        Some(only) => only.iter().copied().filter(|&i| i < opts.train).collect(),
        None => (0..opts.train).collect(),
    };
    let train_p: Vec<Placement> = indices
        .iter()
        .map(|&i| drawn.split.placements[i].clone())
        .collect();
    let train = indices.len();
    progress(GeneralizeProgress {
        phase: "ilqg",
        done: 0,
        total: train as u64,
        message: format!("iLQG on {train} training placements"),
        map: None,
    });
    let mut so_far: Vec<Option<TeacherOutcome>> = vec![None; opts.train];
    let per = teachers(
        ctx,
        &train_p,
        &opts.data,
        cancel,
        &mut |done, i, outcome| {
            so_far[indices[i]] = outcome;
            progress(GeneralizeProgress {
                phase: "ilqg",
                done,
                total: train as u64,
                message: format!("iLQG: {done} of {train} training placements done"),
                map: Some(GeneralizeMap::of(
                    &drawn.rect,
                    &drawn.split,
                    opts.train,
                    &so_far,
                )),
            })
        },
    );
    // The finished teachers: all of them unless cancelled.
    let (mut kept, mut kept_p, mut kept_i) = (Vec::new(), Vec::new(), Vec::new());
    for ((r, p), i) in per.into_iter().zip(train_p).zip(indices) {
        match r {
            Ok(t) => {
                kept.push(t);
                kept_p.push(p);
                kept_i.push(i);
            }
            Err(ExperimentError::Cancelled) => {}
            Err(e) => return Err(e),
        }
    }
    if kept.is_empty() {
        check(cancel)?;
    }
    let (per, trainers) = split_trainers(kept);
    let (data, outcomes, controllers) = assemble(&kept_p, per, layout);
    let taught = Taught {
        indices: kept_i,
        data,
        outcomes,
        controllers,
        trainers,
    };
    let ok = taught.outcomes.iter().filter(|o| o.success).count();
    let rollouts = teacher_rollouts(&taught.outcomes);
    progress(GeneralizeProgress {
        phase: "ilqg",
        done: taught.outcomes.len() as u64,
        total: train as u64,
        message: format!(
            "iLQG succeeded on {ok}/{}; their noisy rollouts on {}/{}",
            taught.outcomes.len(),
            rollouts.successes,
            rollouts.total
        ),
        map: Some(GeneralizeMap::of(
            &drawn.rect,
            &drawn.split,
            opts.train,
            &known(&taught),
        )),
    });
    Ok(taught)
}

/// The teachers' noisy cloning rollouts that succeeded, out of all of them.
fn teacher_rollouts(outcomes: &[TeacherOutcome]) -> SplitCount {
    SplitCount {
        successes: outcomes.iter().map(|o| o.rollouts.successes).sum(),
        total: outcomes.iter().map(|o| o.rollouts.total).sum(),
    }
}

/// The successful teachers that are the warm start alone.
fn warm_teachers(outcomes: &[TeacherOutcome]) -> u64 {
    outcomes
        .iter()
        .filter(|o| o.success && o.iterations == 0)
        .count() as u64
}

/// The teachers' outcomes of `taught`, by training placement, as the map takes them.
fn known(taught: &Taught) -> Vec<Option<TeacherOutcome>> {
    let n = taught.indices.last().map_or(0, |&i| i + 1);
    let mut k = vec![None; n];
    for (&i, &o) in taught.indices.iter().zip(&taught.outcomes) {
        k[i] = Some(o);
    }
    k
}

/// The report of a run with the networks' `results` (empty when it stopped after its
/// teachers; the caller then says so in [`GeneralizeReport::cancelled`]).
fn report(
    (ctx, opts): (&TrialContext<'_>, &GeneralizeOptions),
    drawn: &Drawn,
    taught: &Taught,
    results: Vec<PolicyReport>,
    pretrain_teacher: SplitCount,
    timings: GeneralizeTimings,
) -> GeneralizeReport {
    GeneralizeReport {
        task: ctx.spec.name.clone(),
        rect: drawn.rect,
        rejected: (drawn.split.rejected.len() + drawn.aux.rejected.len()) as u64,
        teacher: SplitCount {
            successes: taught.outcomes.iter().filter(|o| o.success).count() as u64,
            total: taught.outcomes.len() as u64,
        },
        teacher_rollouts: teacher_rollouts(&taught.outcomes),
        warm_teachers: warm_teachers(&taught.outcomes),
        pretrain_teacher,
        results,
        mp_pd: None,
        timings,
        noise: ctx.spec.noise.clone(),
        protocol: Protocol::of(opts, &ctx.spec.noise),
        cancelled: None,
        shard: None,
        shard_teachers: Vec::new(),
    }
}

/// The networks of the run after its teachers: pre-training, cloning, the guided-policy-search
/// and DAgger rounds, and the evaluation from every placement. Returns each policy's report
/// and how the auxiliary teachers fared.
fn networks(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    tree: &SeedTree,
    (drawn, taught): (&Drawn, &Taught),
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
    timings: &mut GeneralizeTimings,
) -> Result<(Vec<PolicyReport>, SplitCount), ExperimentError> {
    let train_p = &drawn.split.placements[..opts.train];
    let t0 = Instant::now();
    let (mut nets, aux_teachers, pretrain_teacher) =
        pretrained_nets(ctx, opts, tree, &drawn.aux, cancel, progress)?;
    timings.pretrain_s = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    for (net, &kind) in nets.iter_mut().zip(&opts.policies) {
        fit_net(
            (net, kind),
            &taught.data,
            (&opts.bc, &tree.child(2)),
            "cloning",
            cancel,
            progress,
        )?;
    }
    timings.cloning_s = t0.elapsed().as_secs_f64();
    check(cancel)?;

    // Guided-policy-search rounds, each network with its own copy of the teachers (they
    // move toward the network they guide).
    // Without rounds every network keeps the original teachers (no copies).
    let t0 = Instant::now();
    let mut guided: Vec<Vec<LinearGaussian>> = Vec::with_capacity(nets.len());
    for (ni, (net, &kind)) in nets.iter_mut().zip(&opts.policies).enumerate() {
        if opts.gps_rounds == 0 {
            guided.push(taught.controllers.clone());
            continue;
        }
        let mut trainers = taught.trainers.clone();
        gps_rounds(
            ctx,
            opts,
            (net, kind),
            (train_p, &mut trainers),
            &tree.child(6).child(ni as u64),
            cancel,
            progress,
        )?;
        guided.push(controllers(&trainers));
    }
    timings.gps_s = t0.elapsed().as_secs_f64();
    check(cancel)?;

    let t0 = Instant::now();
    let mut relabels = Vec::with_capacity(nets.len());
    for (ni, (net, &kind)) in nets.iter_mut().zip(&opts.policies).enumerate() {
        let dagger = Dagger {
            opts,
            train_p,
            teachers: &guided[ni],
            aux: &drawn.aux.placements,
            aux_teachers: &aux_teachers,
            tree: &tree.child(5).child(ni as u64),
        };
        relabels.push(dagger.run(ctx, net, kind, &taught.data, cancel, progress)?);
    }
    timings.dagger_s = t0.elapsed().as_secs_f64();
    check(cancel)?;

    let t0 = Instant::now();
    let mut results = Vec::new();
    for ((net, &kind), &relabelled) in nets.iter().zip(&opts.policies).zip(&relabels) {
        results.push(evaluate_all(
            ctx,
            net,
            kind,
            &drawn.split.placements,
            &taught.outcomes,
            relabelled,
            progress,
        )?);
        check(cancel)?;
    }
    timings.evaluation_s = t0.elapsed().as_secs_f64();
    Ok((results, pretrain_teacher))
}

/// [`train_bc`] of `net` (of `kind`) on `data` with `bc` from the stream `tree`, each epoch
/// reported as phase `phase`; `cancel` stops it between epochs.
fn fit_net(
    (net, kind): (&mut Net, NetKind),
    data: &BcData,
    (bc, tree): (&BcConfig, &SeedTree),
    phase: &'static str,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<(), ExperimentError> {
    train_bc(net, data, bc, tree, &mut |e| {
        progress(GeneralizeProgress {
            phase,
            done: e.epoch as u64 + 1,
            total: bc.max_epochs as u64,
            message: format!("{} epoch {}: val {:.4}", kind.name(), e.epoch, e.val_loss),
            map: None,
        });
        !cancel.load(Ordering::Relaxed)
    })
    .map_err(nn_err)?;
    Ok(())
}

/// The controllers of `trainers`, in order.
fn controllers(trainers: &[Trainer]) -> Vec<LinearGaussian> {
    trainers.iter().map(|t| t.controller().clone()).collect()
}

/// Phase 2: the networks (one per policy, `tree.child(4)`), pre-trained (`tree.child(1)`) on
/// the auxiliary placements' teachers when there are any. Returns them, the auxiliary
/// teachers' controllers (kept only for the DAgger rounds) and how many reached their goal.
fn pretrained_nets(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    tree: &SeedTree,
    aux: &Placements,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<(Vec<Net>, Vec<LinearGaussian>, SplitCount), ExperimentError> {
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let aux_data = if let (Some(given), true) = (&opts.teachers_given, opts.pretrain > 0) {
        let (train, pretrain) = (opts.train as u64, opts.pretrain as u64);
        let per = from_records(given, train..train + pretrain)?;
        Some(assemble(&aux.placements, per, layout))
    } else if opts.pretrain > 0 {
        progress(GeneralizeProgress {
            phase: "pretrain",
            done: 0,
            total: opts.pretrain as u64,
            message: format!("iLQG on {} auxiliary placements", opts.pretrain),
            map: None,
        });
        let per: Vec<Teacher> = teachers(
            ctx,
            &aux.placements,
            &opts.data,
            cancel,
            &mut |done, _, _| {
                progress(GeneralizeProgress {
                    phase: "pretrain",
                    done,
                    total: opts.pretrain as u64,
                    message: format!(
                        "iLQG: {done} of {} auxiliary placements done",
                        opts.pretrain
                    ),
                    map: None,
                })
            },
        )
        .into_iter()
        .collect::<Result<_, _>>()?;
        Some(assemble(&aux.placements, split_trainers(per).0, layout))
    } else {
        None
    };
    let pretrain_teacher = SplitCount {
        successes: aux_data
            .as_ref()
            .map_or(0, |d| d.1.iter().filter(|o| o.success).count() as u64),
        total: opts.pretrain as u64,
    };
    let (aux_data, aux_teachers) = match aux_data {
        Some((d, _, ts)) if opts.dagger > 0 => (Some(d), ts),
        Some((d, _, _)) => (Some(d), Vec::new()),
        None => (None, Vec::new()),
    };
    let mut nets = Vec::new();
    for &kind in &opts.policies {
        let mut net = Net::new(
            &NetConfig {
                kind,
                ..opts.net.clone()
            },
            layout,
            NetDType::F32,
            &tree.child(4),
        )
        .map_err(nn_err)?;
        if let Some(d) = &aux_data {
            fit_net(
                (&mut net, kind),
                d,
                (&opts.bc, &tree.child(1)),
                "pretrain",
                cancel,
                progress,
            )?;
        }
        nets.push(net);
    }
    Ok((nets, aux_teachers, pretrain_teacher))
}

/// Phase 4, the DAgger rounds of one network: what it relabels from, and its streams
/// (`tree.child(round)`).
struct Dagger<'a> {
    opts: &'a GeneralizeOptions,
    train_p: &'a [Placement],
    /// The training placements' teachers (after the guided rounds), in order.
    teachers: &'a [LinearGaussian],
    aux: &'a [Placement],
    /// The auxiliary placements' teachers, in order (empty without DAgger rounds).
    aux_teachers: &'a [LinearGaussian],
    tree: &'a SeedTree,
}

impl Dagger<'_> {
    /// `opts.dagger` rounds on `net` from the cloning data `train_data`: in each, the network's
    /// rollouts from every training and auxiliary placement relabelled by its teacher and
    /// added to the data, then the network fine-tuned on all of it. Returns the states
    /// relabelled.
    fn run(
        &self,
        ctx: &TrialContext<'_>,
        net: &mut Net,
        kind: NetKind,
        train_data: &BcData,
        cancel: &AtomicBool,
        progress: &mut dyn FnMut(GeneralizeProgress),
    ) -> Result<Relabelled, ExperimentError> {
        let opts = self.opts;
        let sim_cfg =
            SimConfig::from_task(ctx.spec).map_err(|e| ExperimentError::BadInput(e.to_string()))?;
        let mut data = train_data.clone();
        // (placement, teacher, index of its reference in `data`): the training placements
        // (train_data holds their references 0..train, in order), then the auxiliary ones,
        // whose references are added after them.
        let mut relabel: Vec<(&Placement, &LinearGaussian, usize)> = self
            .train_p
            .iter()
            .zip(self.teachers)
            .enumerate()
            .map(|(i, (p, t))| (p, t, i))
            .collect();
        if opts.dagger > 0 {
            for (p, t) in self.aux.iter().zip(self.aux_teachers) {
                let r = data.add_reference(p.plan.reference.ee.clone());
                relabel.push((p, t, r));
            }
        }
        let mut relabelled = Relabelled::default();
        for round in 0..opts.dagger {
            progress(GeneralizeProgress {
                phase: "dagger",
                done: round as u64,
                total: opts.dagger as u64,
                message: format!(
                    "{} round {}: {} rollouts from each training and auxiliary placement",
                    kind.name(),
                    round + 1,
                    opts.dagger_rollouts.max(1)
                ),
                map: None,
            });
            let visited: Vec<Vec<Vec<Vec<f64>>>> = relabel
                .par_iter()
                .map(|&(p, teacher, _)| {
                    net_states(
                        ctx,
                        net,
                        (p, teacher),
                        &sim_cfg,
                        round,
                        (opts.dagger_rollouts.max(1), opts.dagger_radius_mm),
                    )
                })
                .collect::<Result<_, _>>()?;
            for (states, &(_, teacher, r)) in visited.into_iter().zip(&relabel) {
                for s in states {
                    let n = s.len() as u64;
                    if r < opts.train {
                        relabelled.training += n;
                    } else {
                        relabelled.auxiliary += n;
                    }
                    data.rollouts.push(BcRollout::from_teacher(r, s, teacher));
                }
            }
            check(cancel)?;
            let sub = self.tree.child(round as u64);
            train_bc(net, &data, &opts.bc, &sub, &mut |e| {
                progress(GeneralizeProgress {
                    phase: "dagger",
                    done: round as u64,
                    total: opts.dagger as u64,
                    message: format!(
                        "{} round {} epoch {}: val {:.4}",
                        kind.name(),
                        round + 1,
                        e.epoch,
                        e.val_loss
                    ),
                    map: None,
                });
                !cancel.load(Ordering::Relaxed)
            })
            .map_err(nn_err)?;
        }
        Ok(relabelled)
    }
}

/// Phase 6 for one network: its noise-free rollout from every placement of the split, in
/// parallel (`outcomes` the training placements' teachers, in order).
fn evaluate_all(
    ctx: &TrialContext<'_>,
    net: &Net,
    kind: NetKind,
    placements: &[Placement],
    outcomes: &[TeacherOutcome],
    relabelled: Relabelled,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<PolicyReport, ExperimentError> {
    let sim_cfg =
        SimConfig::from_task(ctx.spec).map_err(|e| ExperimentError::BadInput(e.to_string()))?;
    let n = placements.len();
    progress(GeneralizeProgress {
        phase: "evaluation",
        done: 0,
        total: n as u64,
        message: format!("{} from {n} placements", kind.name()),
        map: None,
    });
    let indexed: Vec<(usize, &Placement)> = placements.iter().enumerate().collect();
    let results: Vec<PlacementResult> = par_map_counted(
        &indexed,
        |(i, p)| evaluate(ctx, net, p, &sim_cfg, outcomes.get(*i).copied()),
        |_| (),
        &mut |done, _, ()| {
            progress(GeneralizeProgress {
                phase: "evaluation",
                done,
                total: n as u64,
                message: format!("{} from {done} of {n} placements", kind.name()),
                map: None,
            })
        },
    )
    .into_iter()
    .collect::<Result<_, _>>()?;
    Ok(policy_report(kind.name(), results, relabelled))
}

/// The report of `policy` from its placements' `results`.
fn policy_report(
    policy: &str,
    results: Vec<PlacementResult>,
    relabelled: Relabelled,
) -> PolicyReport {
    let count = |s: Split| SplitCount {
        successes: results.iter().filter(|r| r.split == s && r.success).count() as u64,
        total: results.iter().filter(|r| r.split == s).count() as u64,
    };
    PolicyReport {
        policy: policy.to_string(),
        train: count(Split::Train),
        test: count(Split::Test),
        placements: results,
        relabelled,
    }
}

/// `opts.gps_rounds` rounds of guided policy search for `net` (of `kind`) from the training
/// placements `train_p` and their teachers `trainers` (in order), BADMM style (the reference's
/// `algorithm_badmm` with a fixed policy weight): per round, in parallel over the placements,
/// the network is linearised along its teacher's noise-free trajectory ([`linearise`]) and
/// the teacher takes one iLQG step (fresh samples, dynamics fit, the usual KL bound to
/// itself) on its cost plus `opts.gps_weight` times the network term
/// ([`crate::gps::QuadCost::add_policy_penalty`], [`Trainer::iterate_toward`]), so it keeps
/// improving its cost while moving toward what the network does; a step that loses the
/// teacher's success, ends farther from the goal, or whose eta search gives out is not
/// taken (the teacher stays as it was). Then the network is fine-tuned (streams
/// `tree.child(round)`) on the new teachers' rollouts (noise paths `[trial, 3 2^40, round,
/// s]`), continuing from its weights.
fn gps_rounds(
    ctx: &TrialContext<'_>,
    opts: &GeneralizeOptions,
    (net, kind): (&mut Net, NetKind),
    (train_p, trainers): (&[Placement], &mut [Trainer]),
    tree: &SeedTree,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(GeneralizeProgress),
) -> Result<(), ExperimentError> {
    use crate::gps::GpsError;
    let layout = crate::sim::StateLayout::new(ctx.assets.robot.dof());
    let du = layout.du();
    let rounds = opts.gps_rounds as u64;
    for round in 0..rounds {
        if cancel.load(Ordering::Relaxed) {
            return Err(ExperimentError::Cancelled);
        }
        progress(GeneralizeProgress {
            phase: "gps",
            done: round,
            total: rounds,
            message: format!(
                "{} round {}: an iLQG step toward the network on {} placements",
                kind.name(),
                round + 1,
                train_p.len()
            ),
            map: None,
        });
        let per: Vec<(TeacherOutcome, RolloutStates)> = train_p
            .par_iter()
            .zip(trainers.par_iter_mut())
            .map(|(p, trainer)| {
                let err = |source| placement_err(ctx, p, source);
                let policy = net
                    .policy(p.plan.reference.ee.clone())
                    .and_then(|pol| pol.with_noise_std(vec![0.0; du]))
                    .map_err(nn_err)?;
                let eval = match trainer.last_eval.clone() {
                    Some(e) => e,
                    None => trainer.evaluate().map_err(err)?,
                };
                let states: Vec<Vec<f64>> = (0..trainer.controller().t)
                    .map(|s| eval.x_row(s).to_vec())
                    .collect();
                let anchor = linearise(&policy, &states, trainer.controller())?;
                let before = trainer.clone();
                let was = (eval.success, eval.final_distance_mm);
                match trainer.iterate_toward(Some((&anchor, opts.gps_weight))) {
                    // A teacher is a source of labels: a step that loses its success, or
                    // ends farther from the goal, is not taken (iLQG is not monotone;
                    // docs/decisions.md).
                    Ok(row) if row.success || (!was.0 && row.final_distance_mm <= was.1) => {}
                    Ok(_) => *trainer = before,
                    Err(TrainError::Gps(
                        GpsError::EtaDiverged { .. } | GpsError::FitSingular { .. },
                    )) => *trainer = before,
                    Err(e) => return Err(err(e)),
                }
                teacher_states(ctx, p, trainer, &[3 << 40, round], &opts.data)
            })
            .collect::<Result<_, _>>()?;
        let mut data = BcData::new(layout);
        let mut ok = 0;
        for ((p, (outcome, states)), trainer) in train_p.iter().zip(per).zip(trainers.iter()) {
            ok += u64::from(outcome.success);
            let r = data.add_reference(p.plan.reference.ee.clone());
            for st in states {
                data.rollouts
                    .push(BcRollout::from_teacher(r, st, trainer.controller()));
            }
        }
        train_bc(net, &data, &opts.bc, &tree.child(round), &mut |e| {
            progress(GeneralizeProgress {
                phase: "gps",
                done: round,
                total: rounds,
                message: format!(
                    "{} round {} (teachers {ok}/{}) epoch {}: val {:.4}",
                    kind.name(),
                    round + 1,
                    train_p.len(),
                    e.epoch,
                    e.val_loss
                ),
                map: None,
            });
            !cancel.load(Ordering::Relaxed)
        })
        .map_err(nn_err)?;
    }
    Ok(())
}

/// One noise-free rollout of `net` from `p` with its plan as the input; `teacher` is how
/// its iLQG teacher fared for a training placement, None for a test placement.
fn evaluate(
    ctx: &TrialContext<'_>,
    net: &Net,
    p: &Placement,
    sim_cfg: &SimConfig,
    teacher: Option<TeacherOutcome>,
) -> Result<PlacementResult, ExperimentError> {
    evaluate_on_plan(ctx, net, p, p, sim_cfg, teacher)
}

/// One noise-free rollout of `net` in placement `p`'s cell, given the plan of `input` (its
/// reference as the network's input and, with a servo, as the servo's; `p` itself is the
/// evaluation's): what the network does when the plan it is given is another placement's.
pub fn evaluate_on_plan(
    ctx: &TrialContext<'_>,
    net: &Net,
    p: &Placement,
    input: &Placement,
    sim_cfg: &SimConfig,
    teacher: Option<TeacherOutcome>,
) -> Result<PlacementResult, ExperimentError> {
    let err = |source| placement_err(ctx, p, source);
    let cell = placement_cell(ctx, p, sim_cfg)?;
    let mut policy = net
        .policy(input.plan.reference.ee.clone())
        .map_err(nn_err)?;
    policy.servo = placement_servo(ctx, input, &cell);
    let t = input.plan.reference.q.len();
    let r = rollout(&cell, &policy, &Noise::zeros(t, cell.layout().du()), t)
        .map_err(|e| err(TrainError::Sim(e.to_string())))?;
    Ok(placement_result(&r, &cell, p, input, teacher))
}

/// The mp-pd baseline from every placement (`outcomes` the training placements' teachers,
/// in order): the plan tracked by the 1 kHz joint PD, no network, in the same cell as the
/// networks' evaluation; what the networks add to it.
fn mp_pd_all(
    ctx: &TrialContext<'_>,
    placements: &[Placement],
    outcomes: &[TeacherOutcome],
) -> Result<PolicyReport, ExperimentError> {
    let sim_cfg =
        SimConfig::from_task(ctx.spec).map_err(|e| ExperimentError::BadInput(e.to_string()))?;
    let indexed: Vec<(usize, &Placement)> = placements.iter().enumerate().collect();
    let results: Vec<PlacementResult> = indexed
        .par_iter()
        .map(|&(i, p)| {
            let err = |source| placement_err(ctx, p, source);
            let (cell, g) =
                crate::gps::pd_baseline(&p.setup(&p.context(ctx)), &sim_cfg).map_err(err)?;
            let r = crate::gps::mp_pd_rollout(&cell, &p.plan, &g, None)
                .map_err(|e| err(TrainError::Sim(e.to_string())))?;
            Ok(placement_result(&r, &cell, p, p, outcomes.get(i).copied()))
        })
        .collect::<Result<_, ExperimentError>>()?;
    Ok(policy_report("mp-pd", results, Relabelled::default()))
}

/// Placement `p`'s result of rollout `r` in `cell`, given the plan of `input`.
fn placement_result(
    r: &crate::sim::Rollout,
    cell: &crate::sim::Cell,
    p: &Placement,
    input: &Placement,
    teacher: Option<TeacherOutcome>,
) -> PlacementResult {
    let reference = &input.plan.reference;
    let entry_offset_mm = entry_offset_mm(
        &reference.ee,
        reference.insertion_start,
        &r.x,
        r.dx,
        cell.layout().points(),
    );
    PlacementResult {
        x: p.x,
        y: p.y,
        roll: p.roll,
        yaw: p.yaw,
        split: if teacher.is_some() {
            Split::Train
        } else {
            Split::Test
        },
        success: r.success,
        final_distance_mm: r.final_distance_mm,
        depth_mm: r.depth_mm,
        entry_offset_mm,
        teacher_success: teacher.map(|o| o.success),
        teacher_rollouts: teacher.map(|o| o.rollouts),
        teacher_iterations: teacher.map(|o| o.iterations),
    }
}

/// The placements policy `r` failed, a line each: where it was and where it ended.
fn failures(r: &PolicyReport) -> String {
    let mut out = String::new();
    for (i, p) in r.placements.iter().enumerate().filter(|(_, p)| !p.success) {
        let split = match p.split {
            Split::Train => "training",
            Split::Test => "test",
            Split::Pretrain => "auxiliary",
        };
        let teacher = match p.teacher_success {
            Some(false) => ", its teacher failed too",
            _ => "",
        };
        out.push_str(&format!(
            "{} failed placement {i} ({split}) at x {:.3} m, y {:.3} m, yaw {:.0} deg: reached the line {:.1} mm off, ended {:.1} mm from the goal, {:.1} mm deep{teacher}\n",
            r.policy,
            p.x,
            p.y,
            p.yaw.to_degrees(),
            p.entry_offset_mm,
            p.final_distance_mm,
            p.depth_mm,
        ));
    }
    out
}

/// The sideways offset at the entry of [`PlacementResult::entry_offset_mm`]: the reference's
/// points `ee` with its insertion stretch from step `k`, states `x` of `dx` values a step with
/// the end-effector points from index `pts`. Public for the tests in tests/it only.
#[doc(hidden)]
pub fn entry_offset_mm(ee: &[[f64; 9]], k: usize, x: &[f64], dx: usize, pts: usize) -> f64 {
    let Some(last) = ee.len().checked_sub(1).filter(|last| k <= *last) else {
        return 0.0;
    };
    let Some(state) = x.get(k * dx + pts..k * dx + pts + 9) else {
        return 0.0;
    };
    let axis = nalgebra::Vector3::from_fn(|c, _| ee[last][c] - ee[k][c]);
    let axis = axis.try_normalize(1e-9);
    (0..3)
        .map(|j| {
            let d = nalgebra::Vector3::from_fn(|c, _| state[3 * j + c] - ee[k][3 * j + c]);
            let across = axis.map_or(d, |a| d - a * a.dot(&d));
            across.norm() * 1e3
        })
        .fold(0.0, f64::max)
}

/// Table III as text: train, test and overall successes and rates per policy.
pub fn render_table(report: &GeneralizeReport) -> String {
    let mut out = format!(
        "Table III: generalization on {} (iLQG teachers {}/{} on the training placements, {} of them the warm start alone; {} draws rejected by the planner)\n",
        report.task,
        report.teacher.successes,
        report.teacher.total,
        report.warm_teachers,
        report.rejected
    );
    out.push_str(match report.protocol {
        Protocol::Paper => "Protocol: the paper's (auxiliary goals in free space, one supervised step)\n",
        Protocol::Fitbench => "Protocol: fitbench's (auxiliary placements with the fixed part moved, cloning, then DAgger rounds)\n",
        Protocol::Custom => "Protocol: custom (neither the paper's nor fitbench's default settings)\n",
    });
    let n = &report.noise;
    if n.poses_exact() {
        out.push_str("Poses known exactly (no estimation noise, no grasp slip; --noise none)\n");
    } else {
        out.push_str(&format!(
            "Estimation noise per placement (std. dev. per axis): fixed part {} mm, {} deg; grasp {} mm, {} deg\n",
            n.fixed_pos_mm, n.fixed_rot_deg, n.grasp_pos_mm, n.grasp_rot_deg
        ));
    }
    if !n.cell_exact() {
        out.push_str(&format!(
            "Cell errors per placement: taught goal {} mm per axis, payload mass {}% (std. dev.); joint friction {}% and breakaway {}% of the joints' torque scales, +-50% per joint\n",
            n.taught_pos_mm,
            n.payload_mass_frac * 100.0,
            n.joint_friction_frac * 100.0,
            n.joint_stiction_frac * 100.0
        ));
    }
    let pt = report.pretrain_teacher;
    if pt.total > 0 {
        out.push_str(&format!(
            "Pre-trained on {} auxiliary teachers; {} reached their own goals\n",
            pt.total, pt.successes
        ));
    }
    let tr = report.teacher_rollouts;
    if tr.total > 0 {
        out.push_str(&format!(
            "The teachers' noisy cloning rollouts succeeded {}/{} ({:.2}): a network drifting like them cannot be expected to do better\n",
            tr.successes,
            tr.total,
            tr.successes as f64 / tr.total as f64
        ));
    }
    out.push_str(&format!(
        "{:<10} {:>14} {:>14} {:>14}\n",
        "policy", "train", "test", "overall"
    ));
    let cell = |s: u64, n: u64| {
        let rate = if n == 0 { 0.0 } else { s as f64 / n as f64 };
        format!("{s}/{n} ({rate:.2})")
    };
    for r in report.results.iter().chain(report.mp_pd.as_deref()) {
        out.push_str(&format!(
            "{:<10} {:>14} {:>14} {:>14}\n",
            r.policy,
            cell(r.train.successes, r.train.total),
            cell(r.test.successes, r.test.total),
            cell(
                r.train.successes + r.test.successes,
                r.train.total + r.test.total
            )
        ));
    }
    for r in report.results.iter().chain(report.mp_pd.as_deref()) {
        out.push_str(&failures(r));
    }
    let t = &report.timings;
    out.push_str(&format!(
        "time: placements {:.1} s, iLQG {:.1} s, pre-training {:.1} s, cloning {:.1} s, evaluation {:.1} s\n",
        t.placements_s, t.ilqg_s, t.pretrain_s, t.cloning_s, t.evaluation_s
    ));
    out
}
