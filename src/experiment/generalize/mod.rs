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
//!    scale, DART's, is the alternative; `docs/decisions.md`, "The cloning data's noise"),
//!    each state labelled with the controller's mean action there
//!    ([`BcRollout::from_teacher`]).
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
//!    references contain no insertion (it generalizes worse: `docs/decisions.md`, "The
//!    generalization run's defaults, measured"). `set pretrain_goals task` keeps the task's
//!    goal: insertions into the evaluated fit from random starts, training placements in all
//!    but name. Default 16 placements.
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
//!    than at the ten training placements' (`docs/decisions.md`, "The generalization run's
//!    defaults, measured"). The relabelled states are counted per policy
//!    ([`PolicyReport::relabelled`]). Streams `tree.child(5).child(net).child(round)`;
//!    noise paths `[trial, 2^41, round, s]` of each placement's own tree. Test placements
//!    never have a teacher and are never relabelled.
//! 5. **Guided policy search rounds** (off by default, `--gps-rounds N`, `set gps_rounds
//!    N`; they run after cloning, before the DAgger rounds of 4): the paper trains its
//!    network inside guided policy search, not by one supervised step. Each round follows
//!    the reference's BADMM variant (`algorithm_badmm`) with a fixed policy weight
//!    `gps_weight` (its initial `pol_wt`, 0.01): per training placement, in parallel, the
//!    network is linearised along its teacher's noise-free trajectory ([`linearise`],
//!    central differences) and the teacher takes one iLQG step from fresh samples on its
//!    cost plus `gps_weight/2 (u - pi(x))^T Sigma^-1 (u - pi(x))` (its KL bound to itself
//!    unchanged), so it keeps its cost while moving to where the network can follow; the
//!    network is then fine-tuned on the new teachers' rollouts. Simplifications: the network
//!    term's metric is the teacher's covariance (the reference fits the network's), the
//!    weight does not adapt, and the teachers sample themselves. Each network guides its own
//!    copy of the teachers. Streams `tree.child(6).child(net).child(round)`; noise paths
//!    `[trial, 3 2^40, round, s]`. It adds a term rather than bounding the KL to the network
//!    (mirror-descent GPS), which pulls the teachers onto a failing network
//!    (`docs/decisions.md`, "The generalization run's defaults, measured").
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

mod cloning;
mod placements;
mod report;
mod teachers;

pub use cloning::*;
pub use placements::*;
pub use report::*;
pub use teachers::*;

/// Auxiliary pre-training placements of a run by default (see the module docs, step 2).
pub const DEFAULT_PRETRAIN: usize = 16;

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
    /// Auxiliary pre-training placements (default 16; 0 skips pre-training); each costs an
    /// iLQG run (why 16: `docs/decisions.md`, "The generalization run's defaults, measured").
    pub pretrain: usize,
    /// Free-space goals of the pre-training placements ([`GoalBox`]: the goal lifted above
    /// the fixed part, so that the auxiliary references end without an insertion); None (the
    /// default) keeps the goal in the fit. An options document without the field reads as
    /// [`DEFAULT_GOAL_BOX`]: such a document describes a run with free-space goals.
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
    /// (what they gain: `docs/decisions.md`, "The generalization run's defaults, measured");
    /// an options document without the field reads as 0.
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
    /// more than they gain (`docs/decisions.md`, "The generalization run's defaults,
    /// measured").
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
