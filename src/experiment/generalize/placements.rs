//! Placements: where the grasped part starts (and, for auxiliary placements, the goal or
//! the fixed part of their own), each kept only when the planner finds a plan from it.

use super::*;

/// Half-width of the default placement square around the hard start (m): 8 cm, so that
/// every placement stays on the table's free side, clear of the fixed part.
pub const DEFAULT_HALF_WIDTH_M: f64 = 0.08;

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
    /// The spec with this placement's own goal, for an auxiliary placement with a moved
    /// fixed part ([`FixedBox`]) or a random goal ([`GoalBox`]); None when the fixed part and
    /// the goal are the run's.
    pub spec: Option<std::sync::Arc<crate::task::TaskSpec>>,
}

impl Placement {
    /// The context of this placement: `ctx` with its own spec when its goal is its own.
    pub fn context<'a>(&'a self, ctx: &TrialContext<'a>) -> TrialContext<'a> {
        with_own_goal(ctx, self.spec.as_deref())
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

/// `ctx` with the spec `own` (a placement's own goal), or `ctx` itself: the planner then
/// allows for the pose errors of that spec.
pub(super) fn with_own_goal<'a>(
    ctx: &TrialContext<'a>,
    own: Option<&'a crate::task::TaskSpec>,
) -> TrialContext<'a> {
    match own {
        Some(spec) => TrialContext {
            spec,
            plan_noise: &spec.noise,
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
/// memorise one goal; not the default (see [`FixedBox`]).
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
pub(super) fn random_goal(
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
pub(super) fn random_fixed(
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
pub(super) fn fixed_moved(
    spec: &crate::task::TaskSpec,
    dx: f64,
    dy: f64,
    yaw: f64,
) -> crate::task::TaskSpec {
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
    let spec = std::sync::Arc::new(spec);
    let pctx = with_own_goal(ctx, Some(&spec));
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
        spec: Some(spec),
        ..p.clone()
    })
}

/// Where the auxiliary placements' goals are: the random parts of `draw_one`.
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
pub(super) fn draw_one(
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
    // The spec with the placement's own goal.
    let own = (goals.fixed.is_some() || goals.goal.is_some()).then(|| {
        let mut spec = ctx.spec.clone();
        if let Some(b) = goals.fixed {
            spec = random_fixed(&spec, b, &mut rng);
        }
        if let Some(b) = goals.goal {
            spec = random_goal(&spec, b, &mut rng);
        }
        std::sync::Arc::new(spec)
    });
    let name = format!("placement{a}");
    let pctx = with_own_goal(ctx, own.as_deref());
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
            spec: own,
        }),
        Err(e) => Err(format!(
            "draw {a} (x {x:.3}, y {y:.3}, roll {roll:.2}, yaw {yaw:.2}): {e}"
        )),
    }
}
