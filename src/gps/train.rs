//! Training one controller on the simulated cell: the guided-policy-search iteration.
//!
//! Each iteration draws N exploration noises (stream `Exploration`, `[trial, iteration,
//! sample]`), runs N rollouts of the current linear-Gaussian controller in parallel from the
//! trial's start, fits the dynamics and quadratises the cost on them, and takes the
//! KL-constrained step to the next controller ([`IlqgState::iterate`]); the new controller's
//! noise-free rollout is then evaluated (success, final distance, insertion depth). The
//! methods differ only in the cost and the first controller:
//!
//! | method | cost | first controller |
//! |---|---|---|
//! | `mp-ilqg` (the paper's) | tracks the plan's end-effector points | PD tracking the plan |
//! | `ilqg` (vanilla) | the goal's end-effector points at every step | the reference's init_pd |
//! | `mp-cost` (ablation) | tracks the plan | init_pd |
//! | `pd-warm` (ablation) | the goal | PD tracking the plan |
//!
//! The PD warm start carries the feed-forward of the joints' viscous damping
//! ([`crate::control::add_damping_feedforward`]): without it the 20 Hz PD lags the plan by
//! millimetres sideways.
//!
//! The goal the robot knows is the taught goal (the plan's last reference point), as on the
//! robot in the paper; the physics measures the distance to the true goal.

use serde::{Deserialize, Serialize};

use super::{
    Cost, GpsConfig, GpsError, IlqgState, IterationInfo, Samples, init_pd, zero_controller,
};
use crate::control::{JointServo, LinearGaussian, Noise, add_damping_feedforward, pd_warm_start};
use crate::plan::Plan;
use crate::scene::{TaskAssets, TrialGeometry};
use crate::seed::SeedTree;
use crate::sim::{Cell, Rollout, SimConfig, rollout, rollout_inner, rollouts};
use crate::task::TaskSpec;

/// How far (m) the part is lifted off its start when the true grasp puts it into the table.
pub const START_LIFT_M: f64 = 0.001;

/// The methods fitbench compares (`--method`, `set method`, the fixed-start tables): four that
/// learn a controller by policy search and the plan-tracking PD baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum Method {
    /// Plan-tracking cost and PD warm start: the paper's method. Default.
    #[serde(rename = "mp-ilqg")]
    #[default]
    MpIlqg,
    /// Standard distance-to-goal cost and the reference's default initialisation.
    #[serde(rename = "ilqg")]
    Ilqg,
    /// The plan tracked by a 1 kHz joint-trajectory PD controller (as MoveIt's controllers
    /// do on a robot), no learning.
    #[serde(rename = "mp-pd")]
    MpPd,
    /// Ablation: plan-tracking cost with the default initialisation.
    #[serde(rename = "mp-cost")]
    MpCost,
    /// Ablation: standard cost with the PD warm start.
    #[serde(rename = "pd-warm")]
    PdWarm,
}

impl Method {
    /// Every method's name, default first.
    pub const NAMES: &'static [&'static str] = &["mp-ilqg", "ilqg", "mp-pd", "mp-cost", "pd-warm"];

    /// The name used in the command language, the CLI and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Method::MpIlqg => "mp-ilqg",
            Method::Ilqg => "ilqg",
            Method::MpPd => "mp-pd",
            Method::MpCost => "mp-cost",
            Method::PdWarm => "pd-warm",
        }
    }

    /// Parse a method name (one of [`Method::NAMES`]).
    pub fn parse(s: &str) -> Option<Method> {
        match s {
            "mp-ilqg" => Some(Method::MpIlqg),
            "ilqg" => Some(Method::Ilqg),
            "mp-pd" => Some(Method::MpPd),
            "mp-cost" => Some(Method::MpCost),
            "pd-warm" => Some(Method::PdWarm),
            _ => None,
        }
    }

    /// Parse a comma-separated list of method names, naming the bad one and the choices.
    pub fn parse_list(s: &str) -> Result<Vec<Method>, String> {
        s.split(',')
            .map(str::trim)
            .filter(|m| !m.is_empty())
            .map(|m| {
                Method::parse(m).ok_or_else(|| {
                    format!(
                        "unknown method '{m}' (methods: {})",
                        Method::NAMES.join(", ")
                    )
                })
            })
            .collect()
    }

    /// The method itself when it learns a controller, `None` for the PD baseline
    /// (`mp-pd`), which tracks the plan with fixed gains.
    pub fn learning(self) -> Option<Method> {
        (self != Method::MpPd).then_some(self)
    }

    /// Whether the cost tracks the plan (else it pulls to the goal at every step).
    pub fn plan_cost(self) -> bool {
        matches!(self, Method::MpIlqg | Method::MpCost)
    }

    /// Whether the first controller is the PD tracker of the plan (else init_pd).
    pub fn pd_warm_start(self) -> bool {
        matches!(self, Method::MpIlqg | Method::PdWarm)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The simulation refused (start in collision, NaN torque, ...).
    #[error("simulation: {0}")]
    Sim(String),
    /// The policy search failed (e.g. the eta search diverged).
    #[error(transparent)]
    Gps(#[from] GpsError),
    /// A controller could not be built.
    #[error("controller: {0}")]
    Control(String),
}

/// One iteration of training, as reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainIteration {
    /// Iteration index (0-based).
    pub iteration: u64,
    /// Mean cost of the iteration's samples.
    pub cost: f64,
    /// KL(new || previous) of the update.
    pub kl: f64,
    /// Final eta of the KL constraint.
    pub eta: f64,
    /// Step multiplier used.
    pub step_mult: f64,
    /// True distance to the goal at t = T of the new controller's noise-free rollout (mm).
    pub final_distance_mm: f64,
    /// Its insertion depth (mm).
    pub depth_mm: f64,
    /// Its success.
    pub success: bool,
    /// Training rollouts so far (samples only; evaluations are not counted).
    pub rollouts: u64,
    /// Mean true distance of the iteration's samples at t = T (mm).
    pub samples_final_distance_mm: f64,
    /// The iteration's samples that succeeded (their controller's, the one before the update).
    #[serde(default)]
    pub samples_successes: u64,
}

/// The state of one training run: the trial's cell, the cost, the current controller and the
/// policy search's memory.
#[derive(Clone)]
pub struct Trainer {
    /// The method.
    pub method: Method,
    cell: Cell,
    cost: Cost,
    controller: LinearGaussian,
    ilqg: IlqgState,
    cfg: GpsConfig,
    tree: SeedTree,
    trial: u64,
    horizon: usize,
    /// Iterations so far.
    pub iterations: Vec<TrainIteration>,
    /// The latest noise-free evaluation.
    pub last_eval: Option<Rollout>,
    /// True distance to the goal (mm) at every step of each noisy sample of the latest
    /// iteration (for a front's chart; empty before the first iteration).
    pub last_samples_distance_mm: Vec<Vec<f64>>,
    /// The cost of each step of the latest iteration, averaged over its noisy samples (the
    /// cost the iteration optimised; its sum over the steps is that iteration's `cost`).
    /// Empty before the first iteration.
    pub last_samples_cost: Vec<f64>,
}

/// The first controller's exploration covariance, per joint: `initial_variance * (G_j / max G)^2`.
///
/// The reference draws the same torque variance on every joint (10 (N m)^2 on the PR2). On an
/// arm whose wrist has a thousandth of the shoulder's inertia that is a thousand times the
/// acceleration noise at the wrist, which spins the wrist and swamps every sample. Scaling the
/// torque noise by G gives each joint the same acceleration noise, and keeps `initial_variance`
/// meaning what it says for the heaviest joint. Used for every method alike, so the comparison
/// of methods is not skewed by it.
fn scale_exploration(
    c: LinearGaussian,
    g: &[f64],
    variance: f64,
) -> Result<LinearGaussian, TrainError> {
    let gmax = g.iter().copied().fold(0.0, f64::max).max(1e-12);
    let diag = nalgebra::DVector::from_iterator(
        c.du,
        (0..c.du).map(|j| variance * (g.get(j).copied().unwrap_or(gmax) / gmax).powi(2)),
    );
    let cov = vec![nalgebra::DMatrix::from_diagonal(&diag); c.t];
    let mut out = LinearGaussian::new(c.k_mat, c.k_vec, cov)
        .map_err(|e| TrainError::Control(e.to_string()))?;
    out.servo = c.servo;
    Ok(out)
}

/// The trial's cell at its start: the arm where the plan starts (the robot plans from the
/// configuration it is in; an IK of its own could pick another solution, an elbow or wrist
/// flipped, and a tracker would then swing the arm across the cell to the plan's first
/// point). Only when the true grasp puts the part into the table or the fixed part there is
/// the arm placed by IK instead (see [`START_LIFT_M`]). Used by training and by the
/// joint-trajectory PD baseline alike.
pub fn trial_cell(setup: &TrialSetup<'_>, sim_cfg: &SimConfig) -> Result<Cell, TrainError> {
    let TrialSetup {
        assets,
        spec,
        trial,
        start_pose,
        plan,
        tree,
        trial_index,
    } = *setup;
    let placed = Cell::new(
        spec,
        &assets.robot,
        &assets.fixed,
        &assets.grasped,
        trial,
        &plan.q_start,
        sim_cfg,
    );
    match placed {
        Ok(c) => Ok(c),
        Err(first) => {
            // The true grasp differs from the nominal one, so at the planned start a part
            // resting on the table can sit a fraction of a millimetre inside it. The arm is
            // then placed by IK of the start pose with the true grasp, lifted by 1 mm,
            // seeded at the plan's start so that IK converges to the same arm posture.
            let mut pose = *start_pose;
            pose.translation.vector.z += START_LIFT_M;
            let mut rng = tree.rng(crate::seed::Purpose::Ik, &[trial_index]);
            Cell::at_part_pose(
                spec,
                assets,
                trial,
                &pose,
                sim_cfg,
                &mut rng,
                Some(&plan.q_start),
            )
            .map_err(|e| TrainError::Sim(format!("{first}; placing by IK: {e}")))
        }
    }
}

/// Executions of a trained controller by default, each with its own perturbations.
pub const DEFAULT_REPEATS: u64 = 20;

/// How a trained controller is executed again: how many times, and how hard the cell is
/// perturbed ([`crate::sim::perturb`]; scale 1 = its documented magnitudes, 0 = none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Repeat {
    /// Executions (default [`DEFAULT_REPEATS`]; 0 = none).
    pub executions: u64,
    /// Factor on every perturbation magnitude (default 1).
    pub scale: f64,
}

impl Repeat {
    /// No repeated executions.
    pub const NONE: Repeat = Repeat {
        executions: 0,
        scale: 0.0,
    };
}

impl Default for Repeat {
    fn default() -> Self {
        Repeat {
            executions: DEFAULT_REPEATS,
            scale: 1.0,
        }
    }
}

/// What one trial's training was set up with, for executing its controller again.
#[derive(Clone, Copy)]
pub struct TrialSetup<'a> {
    /// The task's models.
    pub assets: &'a TaskAssets,
    /// The task as trained.
    pub spec: &'a TaskSpec,
    /// The trial's true and estimated geometry.
    pub trial: &'a TrialGeometry,
    /// The part's world pose at the start.
    pub start_pose: &'a nalgebra::Isometry3<f64>,
    /// The plan trained on.
    pub plan: &'a Plan,
    /// The trial's seed tree and its index in it.
    pub tree: &'a SeedTree,
    /// The trial's index.
    pub trial_index: u64,
}

/// How a controller fared when executed again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Repeats {
    /// Executions.
    pub repeats: u64,
    /// Those that put the part within the success distance.
    pub successes: u64,
    /// Each execution's true final distance to the goal (mm).
    pub final_distance_mm: Vec<f64>,
}

/// What became of a training's final controller: the polishing that chose it and how it fared
/// executed again on a perturbed cell. Reported by a trial and by the workbench's `train`,
/// whose JSON carries these fields inline.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Kept {
    /// Executions again of the final controller (0: none).
    #[serde(default)]
    pub repeats: u64,
    /// Those that succeeded.
    #[serde(default)]
    pub repeat_successes: u64,
    /// The iterations after the first success and the controller kept
    /// ([`Trainer::polish`]); None without a success or with polishing off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polish: Option<crate::gps::Polish>,
}

impl Kept {
    /// The controller `polish` kept (None: no polishing), executed again as `rep` says.
    pub fn new(polish: Option<crate::gps::Polish>, rep: &Repeats) -> Kept {
        Kept {
            repeats: rep.repeats,
            repeat_successes: rep.successes,
            polish,
        }
    }
}

/// What [`repeat_executions`] executes: a trained controller, or the `mp-pd` baseline's 1 kHz
/// joint PD with its gains on G (kg m^2 per joint).
#[derive(Clone, Copy)]
pub enum Executed<'a> {
    /// A linear-Gaussian controller, without exploration noise.
    Controller(&'a LinearGaussian),
    /// The joint PD tracking the plan ([`mp_pd_rollout`]).
    Pd(&'a [f64]),
}

/// Execute `what` `repeat.executions` times, each on a cell perturbed as
/// [`crate::sim::perturb`] draws it (magnitudes times `repeat.scale`), in parallel;
/// bit-identical on any thread count.
pub fn repeat_executions(
    setup: &TrialSetup<'_>,
    what: Executed<'_>,
    repeat: Repeat,
) -> Result<Repeats, TrainError> {
    let stream = (crate::seed::Purpose::Execution, 0);
    perturbed_executions(setup, what, repeat, stream)
}

/// Rehearsals per candidate controller when polishing chooses among them (10: one rehearsal
/// in ten is a 10% step of the success rate it estimates).
pub const REHEARSALS: u64 = 10;

/// Rehearse `controller`, candidate `candidate` of a polishing: [`REHEARSALS`] executions on
/// cells perturbed at the default magnitudes, drawn from the `Rehearsal` stream (executions
/// `candidate * 2^16 + k`), never from the `Execution` stream the final controller is
/// judged on.
pub fn rehearse(
    setup: &TrialSetup<'_>,
    controller: &LinearGaussian,
    candidate: u64,
) -> Result<Repeats, TrainError> {
    let repeat = Repeat {
        executions: REHEARSALS,
        scale: 1.0,
    };
    let stream = (crate::seed::Purpose::Rehearsal, candidate << 16);
    perturbed_executions(setup, Executed::Controller(controller), repeat, stream)
}

/// `repeat.executions` executions of `what`, execution k perturbed as drawn at
/// `(stream.0, trial, stream.1 + k)`.
fn perturbed_executions(
    setup: &TrialSetup<'_>,
    what: Executed<'_>,
    repeat: Repeat,
    stream: (crate::seed::Purpose, u64),
) -> Result<Repeats, TrainError> {
    let (m, scale) = (repeat.executions, repeat.scale);
    use crate::sim::perturb::{Perturbation, Perturbed};
    use rayon::prelude::*;
    let sim = |e: crate::sim::SimError| TrainError::Sim(e.to_string());
    let base = SimConfig::from_task(setup.spec).map_err(sim)?;
    let horizon = setup.plan.reference.q.len();
    let torque_scale = crate::sim::perturb::arm_torque_scale(&setup.assets.robot, &base);
    let substeps = setup.spec.horizon.substeps();
    let runs: Vec<Rollout> = (0..m)
        .into_par_iter()
        .map(|k| {
            let p = Perturbation::draw_from(
                scale,
                &setup.spec.noise,
                &torque_scale,
                (horizon, substeps),
                setup.tree,
                (stream.0, setup.trial_index, stream.1 + k),
            );
            let mut geometry = setup.trial.clone();
            geometry.grasp_true *= p.grasp_slip;
            let mut cfg = base.clone();
            cfg.friction *= p.friction_factor;
            let cell = trial_cell(
                &TrialSetup {
                    trial: &geometry,
                    ..*setup
                },
                &cfg,
            )?;
            let dof = cell.dof();
            match what {
                Executed::Controller(c) => {
                    let policy = Perturbed {
                        policy: c,
                        perturbation: &p,
                        dof,
                    };
                    rollout(&cell, &policy, &Noise::zeros(horizon, dof), horizon).map_err(sim)
                }
                Executed::Pd(g) => mp_pd_rollout(&cell, setup.plan, g, Some(&p)).map_err(sim),
            }
        })
        .collect::<Result<_, _>>()?;
    Ok(Repeats {
        repeats: m,
        successes: runs.iter().filter(|r| r.success).count() as u64,
        final_distance_mm: runs.iter().map(|r| r.final_distance_mm).collect(),
    })
}

/// Gains of the joint-trajectory PD baseline (`mp-pd`), per joint from the same G as the warm
/// start: Kp_i = omega^2 G_i (N m/rad), Kd_i = 2 omega G_i (N m s/rad): each joint, taken
/// alone, is a critically damped second-order system of natural frequency omega.
///
/// omega = 25 rad/s (about 4 Hz of bandwidth), a stiff but ordinary figure for a position-
/// controlled arm's trajectory controller (chosen, not taken from a PR2 configuration); at
/// 1 kHz it is far inside the discrete stability limit, where the 20 Hz warm start is limited
/// to about 7 rad/s (`docs/decisions.md`, "A joint servo under the learned torques
/// (`[gps.init] servo_omega`)").
pub const MP_PD_OMEGA: f64 = 25.0;

/// The `mp-pd` baseline: one noise-free rollout of the plan tracked by a 1 kHz joint PD
/// (gains [`MP_PD_OMEGA`] on `g`), the reference interpolated linearly between its points;
/// with `perturbation`, its encoders and torque errors (see [`crate::sim::perturb`]).
pub fn mp_pd_rollout(
    cell: &crate::sim::Cell,
    plan: &Plan,
    g: &[f64],
    perturbation: Option<&crate::sim::perturb::Perturbation>,
) -> Result<Rollout, crate::sim::SimError> {
    let r = &plan.reference;
    let t = r.q.len();
    let n = g.len();
    let sub = cell.substeps() as f64;
    let servo = JointServo::on_inertia(r.q.clone(), r.dt, g, MP_PD_OMEGA);
    rollout_inner(cell, t, &mut |s, v, tau| {
        let f = v.step as f64 / sub;
        for (i, tau) in tau.iter_mut().enumerate().take(n) {
            let (q, err) = match perturbation {
                Some(p) => (p.read(i, v.q[i]), p.torque_error(s, i, n)),
                None => (v.q[i], 0.0),
            };
            *tau = servo.torque(s, f, i, q, v.qd[i]) + err;
        }
    })
}

/// The cell of `setup` and the PD warm start's G on it ([`warm_start_g`]): what the `mp-pd`
/// baseline's rollout ([`mp_pd_rollout`]) and its executions again take.
pub fn pd_baseline(
    setup: &TrialSetup<'_>,
    sim_cfg: &SimConfig,
) -> Result<(Cell, Vec<f64>), TrainError> {
    let cell = trial_cell(setup, sim_cfg)?;
    let g = warm_start_g(setup.assets, setup.spec, &cell);
    Ok((cell, g))
}

/// G of the PD warm start (kg m^2 per joint): the task's `controller.g` when it gives one,
/// else the arm's joint-space inertia diagonal plus the simulated armature.
pub fn warm_start_g(assets: &TaskAssets, spec: &TaskSpec, cell: &Cell) -> Vec<f64> {
    if let Some(g) = &spec.controller.g {
        return g.clone();
    }
    let mut g = assets.robot.default_g();
    let (armature, _) = cell.armature_damping();
    for (gi, a) in g.iter_mut().zip(armature) {
        *gi += a;
    }
    g
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("method", &self.method)
            .field("trial", &self.trial)
            .field("horizon", &self.horizon)
            .field("iterations", &self.iterations)
            .finish_non_exhaustive()
    }
}

impl Trainer {
    /// Set up training of `method` for a trial: the cell at the start (`start_pose`, the part's
    /// world pose the plan started from; see [`trial_cell`]) with the trial's true geometry,
    /// the cost and the first controller from `plan`. `kp`, `kd` are the PD warm start's
    /// gains; G is the arm's joint-space inertia diagonal plus the simulated armature.
    pub fn new(
        setup: &TrialSetup<'_>,
        method: Method,
        cfg: GpsConfig,
    ) -> Result<Trainer, TrainError> {
        let TrialSetup {
            assets,
            spec,
            plan,
            trial_index,
            ..
        } = *setup;
        let tree = *setup.tree;
        if method.learning().is_none() {
            return Err(TrainError::Control(format!(
                "{method} tracks the plan with fixed gains: it has no controller to train"
            )));
        }
        cfg.validate()?;
        let sim_cfg = SimConfig::from_task(spec).map_err(|e| TrainError::Sim(e.to_string()))?;
        let cell = trial_cell(setup, &sim_cfg)?;
        let r = &plan.reference;
        let horizon = r.q.len();
        let layout = cell.layout();
        let refs: Vec<f64> = r.ee.iter().flat_map(|p| p.iter().copied()).collect();
        let cost = if method.plan_cost() {
            Cost::motion_plan(layout, &cfg.cost, &refs, horizon)?
        } else {
            let goal = r.ee.last().copied().unwrap_or([0.0; 9]);
            Cost::standard(layout, &cfg.cost, &goal, horizon)?
        };
        let g = warm_start_g(assets, spec, &cell);
        let omega = cfg.init.servo_omega;
        let servoed = method.pd_warm_start() && omega > 0.0;
        let controller = if servoed {
            // The PD warm start run as the servo: the 20 Hz controller starts with no torque
            // of its own.
            let mut c = zero_controller(horizon, layout.dx(), layout.du());
            c.servo = Some(JointServo::on_inertia(r.q.clone(), r.dt, &g, omega));
            c
        } else if method.pd_warm_start() {
            let (kp, kd) = (spec.controller.kp, spec.controller.kd);
            pd_warm_start(
                &r.q,
                &r.qd,
                kp,
                kd,
                &g,
                cell.layout(),
                cfg.init.initial_variance,
            )
            .map_err(|e| TrainError::Control(e.to_string()))?
        } else {
            let mut c = cell.clone();
            let mut x0 = vec![0.0; layout.dx()];
            c.observe(&mut x0);
            init_pd(&x0, layout.du(), horizon, &cfg.init)?
        };
        let mut controller = controller;
        if method.pd_warm_start() && !servoed {
            let (_, damping) = cell.armature_damping();
            add_damping_feedforward(&mut controller, &r.qd, &damping)
                .map_err(|e| TrainError::Control(e.to_string()))?;
        }
        // On the servo the exploration variance is scaled by (Kp_servo / Kp_warm)^2, so that a
        // torque draw moves a joint as far against the servo as against the 20 Hz warm start
        // (a warm start with no stiffness of its own, kp 0, leaves it as it is).
        let kp = spec.controller.kp;
        let stiffer = if servoed && kp > 0.0 {
            omega * omega / kp
        } else {
            1.0
        };
        let variance = cfg.init.initial_variance * stiffer * stiffer;
        let controller = scale_exploration(controller, &g, variance)?;
        let ilqg = IlqgState::new(cfg.clone(), tree.child(trial_index))?;
        Ok(Trainer {
            method,
            cell,
            cost,
            controller,
            ilqg,
            cfg,
            tree,
            trial: trial_index,
            horizon,
            iterations: Vec::new(),
            last_eval: None,
            last_samples_distance_mm: Vec::new(),
            last_samples_cost: Vec::new(),
        })
    }

    /// The trial's cell at its start (every rollout branches from it).
    pub fn cell(&self) -> &Cell {
        &self.cell
    }

    /// The current controller.
    pub fn controller(&self) -> &LinearGaussian {
        &self.controller
    }

    /// The noise-free rollout of the current controller.
    pub fn evaluate(&self) -> Result<Rollout, TrainError> {
        let du = self.cell.layout().du();
        rollout(
            &self.cell,
            &self.controller,
            &Noise::zeros(self.horizon, du),
            self.horizon,
        )
        .map_err(|e| TrainError::Sim(e.to_string()))
    }

    /// The cost l(x_t, u_t) of every step of rollout `r` under this training's cost (the one
    /// the iterations optimise): one value per step, `r.t` of them.
    pub fn step_costs(&self, r: &Rollout) -> Vec<f64> {
        (0..r.t.min(self.cost.horizon()))
            .map(|s| self.cost.value(s, r.x_row(s), r.u_row(s)))
            .collect()
    }

    /// Training rollouts so far.
    pub fn rollouts(&self) -> u64 {
        self.iterations.last().map_or(0, |i| i.rollouts)
    }

    /// One iteration: N noisy rollouts in parallel, the iLQG update, the noise-free evaluation.
    pub fn iterate(&mut self) -> Result<TrainIteration, TrainError> {
        self.iterate_toward(None)
    }

    /// [`Trainer::iterate`] with the cost model augmented by `weight` times the policy term
    /// of `policy` ([`super::QuadCost::add_policy_penalty`]): a guided-policy-search step
    /// toward a network policy linearised as `policy` (of this trainer's shape). The KL bound
    /// to the current controller stays as it is.
    pub fn iterate_toward(
        &mut self,
        penalty: Option<(&LinearGaussian, f64)>,
    ) -> Result<TrainIteration, TrainError> {
        let it = self.iterations.len() as u64;
        let layout = self.cell.layout();
        let (dx, du, t) = (layout.dx(), layout.du(), self.horizon);
        let n = self.cfg.samples;
        let noises: Vec<Noise> = (0..n as u64)
            .map(|s| Noise::draw(&self.tree, &[self.trial, it, s], t, du, 2.0))
            .collect();
        let rs = rollouts(&self.cell, &self.controller, &noises, t)
            .map_err(|e| TrainError::Sim(e.to_string()))?;
        let mut x = Vec::with_capacity(n * t * dx);
        let mut u = Vec::with_capacity(n * t * du);
        for r in &rs {
            x.extend_from_slice(&r.x);
            u.extend_from_slice(&r.u);
        }
        let samples = Samples::new(n, t, dx, du, x, u)?;
        let mut fitted = self.ilqg.fit(&samples, &self.cost, &self.controller)?;
        if let Some((policy, weight)) = penalty {
            fitted.quad.add_policy_penalty(policy, weight)?;
        }
        let (mut next, info): (LinearGaussian, IterationInfo) =
            self.ilqg.update(fitted, &self.controller)?;
        next.servo = self.controller.servo.clone();
        self.controller = next;
        let eval = self.evaluate()?;
        let row = TrainIteration {
            iteration: it,
            cost: info.cost,
            kl: info.kl,
            eta: info.eta,
            step_mult: info.step_mult,
            final_distance_mm: eval.final_distance_mm,
            depth_mm: eval.depth_mm,
            success: eval.success,
            rollouts: self.rollouts() + n as u64,
            samples_final_distance_mm: rs.iter().map(|r| r.final_distance_mm).sum::<f64>()
                / n.max(1) as f64,
            samples_successes: rs.iter().filter(|r| r.success).count() as u64,
        };
        self.last_eval = Some(eval);
        self.last_samples_distance_mm = rs.iter().map(|r| r.distance_mm.clone()).collect();
        let mut mean = vec![0.0; t];
        for r in &rs {
            for (m, c) in mean.iter_mut().zip(self.step_costs(r)) {
                *m += c / n.max(1) as f64;
            }
        }
        self.last_samples_cost = mean;
        self.iterations.push(row.clone());
        Ok(row)
    }
}
