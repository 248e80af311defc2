//! The run's report: each placement's result under each policy and mp-pd, the failures, the
//! timings and the table.

use super::*;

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

impl PolicyReport {
    /// The report of `policy` from its placements' `results`: the successes counted per split.
    pub fn new(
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

/// What a shard of a generalization run trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardPart {
    /// Which shard.
    pub shard: crate::experiment::Shard,
    /// Its units: training placement i is unit i, auxiliary placement j is unit train + j.
    pub units: Vec<u64>,
    /// The run's units in all (training and auxiliary placements).
    pub of: u64,
}

/// What a generalization run stopped after its teachers kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartialRun {
    /// The training placements (indices, ascending) whose teachers finished.
    pub teachers: Vec<u64>,
    /// The placements, with those teachers' outcomes.
    pub map: GeneralizeMap,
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
    pub(super) fn of(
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

pub(super) fn no_count() -> SplitCount {
    SplitCount {
        successes: 0,
        total: 0,
    }
}

/// The report of a run with the networks' `results` (empty when it stopped after its
/// teachers; the caller then says so in [`GeneralizeReport::cancelled`]).
pub(super) fn report(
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

/// Phase 6 for one network: its noise-free rollout from every placement of the split, in
/// parallel (`outcomes` the training placements' teachers, in order).
pub(super) fn evaluate_all(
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
    Ok(PolicyReport::new(kind.name(), results, relabelled))
}

/// One noise-free rollout of `net` from `p` with its plan as the input; `teacher` is how
/// its iLQG teacher fared for a training placement, None for a test placement.
pub(super) fn evaluate(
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
pub(super) fn mp_pd_all(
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
    Ok(PolicyReport::new("mp-pd", results, Relabelled::default()))
}

/// Placement `p`'s result of rollout `r` in `cell`, given the plan of `input`.
pub(super) fn placement_result(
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
pub(super) fn failures(r: &PolicyReport) -> String {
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
