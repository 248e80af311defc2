//! Plain data the views draw: what a task looks like (computed once per task content hash),
//! and the shapes the Plan and Train views take (a reference trajectory, an iteration table),
//! so wiring a later stage into the TUI is a conversion into these types.

use nalgebra::{Isometry3, Point3, Vector3};

use super::view3d::{Camera, Edge, feature_edges};
use crate::cad::{AxialKind, AxialSegment, PartGeometry};
use crate::scene::TaskAssets;
use crate::task::LoadedTask;

/// One part of a task as the Task screen lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct PartSummary {
    /// `fixed` or `grasped`.
    pub role: &'static str,
    /// The part's name from the task.
    pub name: String,
    /// The mesh file as a person would look for it.
    pub file: String,
    /// Triangles of the mesh.
    pub triangles: usize,
    /// Convex pieces of the collision geometry (0 for a triangle mesh).
    pub pieces: usize,
    /// Collision approximation name.
    pub collision: &'static str,
    /// Bounding-box size (mm).
    pub bbox_mm: [f64; 3],
    /// Solid and bore stretches along the assembly axis (as `fitbench show` reports them).
    pub profile: Vec<AxialSegment>,
}

/// A task as the Task screen shows it: figures and the wireframes, in world poses.
#[derive(Debug, Clone)]
pub struct TaskInfo {
    /// Task name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Where it came from.
    pub origin: String,
    /// Content hash (16 hex digits).
    pub content_hash: String,
    /// Designed diametral clearance (mm), if the task states it.
    pub clearance_mm: Option<f64>,
    /// Success threshold at t = T (mm).
    pub success_mm: f64,
    /// Reference points along the plan (steps).
    pub t_traj: usize,
    /// Reference points on the goal (steps).
    pub t_final: usize,
    /// Control period (s).
    pub dt: f64,
    /// Robot name.
    pub robot: String,
    /// Robot base and tip links.
    pub chain: (String, String),
    /// Degrees of freedom.
    pub dof: usize,
    /// The fixed part, then the grasped part.
    pub parts: [PartSummary; 2],
    /// The named starts with their descriptions and grasped-part world poses.
    pub starts: Vec<(String, String, Isometry3<f64>)>,
    /// World pose of the fixed part.
    pub fixed_pose: Isometry3<f64>,
    /// World pose of the grasped part at the goal.
    pub goal_pose: Isometry3<f64>,
    /// Feature edges of the fixed part (part frame, m).
    pub fixed_edges: Vec<Edge>,
    /// Feature edges of the grasped part (part frame, m).
    pub grasped_edges: Vec<Edge>,
    /// The three end-effector points (grasped-part frame, m).
    pub ee_points: [Vector3<f64>; 3],
}

/// Feature-edge angle for the wireframes (deg): facets of a tessellated cylinder meet at
/// less than this, so a cylinder shows its rims and not its facets.
pub const EDGE_ANGLE_DEG: f64 = 35.0;

fn summary(
    role: &'static str,
    g: &PartGeometry,
    info: &crate::scene::PartInfo,
    profile: Vec<crate::cad::AxialSegment>,
) -> PartSummary {
    PartSummary {
        role,
        name: info.name.clone(),
        file: info.file.clone(),
        triangles: info.report.triangles,
        pieces: g.piece_count(),
        collision: g.kind.name(),
        bbox_mm: info.report.bbox_mm,
        profile,
    }
}

impl TaskInfo {
    /// Everything the Task screen shows, from a task and its loaded models (the same
    /// measurements as `fitbench show`). `content_hash` is the workbench's hash of the task.
    pub fn from_task(task: &LoadedTask, a: &TaskAssets, content_hash: &str) -> TaskInfo {
        let s = &task.spec;
        let [fixed_profile, grasped_profile] = a.axial_profiles(&s.goal);
        let fixed = summary("fixed", &a.fixed, &a.fixed_info, fixed_profile);
        let grasped = summary("grasped", &a.grasped, &a.grasped_info, grasped_profile);
        let fixed_pose = s.fixed.pose.to_isometry();
        TaskInfo {
            name: s.name.clone(),
            description: s.description.clone(),
            origin: task.display(),
            content_hash: content_hash.to_string(),
            clearance_mm: s.clearance_mm,
            success_mm: s.success_mm,
            t_traj: s.horizon.t_traj,
            t_final: s.horizon.t_final,
            dt: s.horizon.dt,
            robot: a.robot.name.clone(),
            chain: (s.robot.base_link.clone(), s.robot.tip_link.clone()),
            dof: a.robot.dof(),
            parts: [fixed, grasped],
            starts: s
                .starts
                .iter()
                .map(|(n, st)| (n.clone(), st.description.clone(), st.pose.to_isometry()))
                .collect(),
            goal_pose: s.goal_in_world(&fixed_pose),
            fixed_pose,
            fixed_edges: feature_edges(&a.fixed.mesh, EDGE_ANGLE_DEG),
            grasped_edges: feature_edges(&a.grasped.mesh, EDGE_ANGLE_DEG),
            ee_points: s.ee_points(),
        }
    }

    /// The world pose of the grasped part at start `name`, if the task has it.
    pub fn start_pose(&self, name: &str) -> Option<&Isometry3<f64>> {
        self.starts.iter().find(|s| s.0 == name).map(|s| &s.2)
    }

    /// The three end-effector points at the goal, in the world (m).
    pub fn goal_points(&self) -> [Point3<f64>; 3] {
        self.ee_points.map(|p| self.goal_pose * Point3::from(p))
    }

    /// The centre of the box around the fixed part, the grasped part at the goal and at every
    /// start (m, world): where the camera looks.
    pub fn centre(&self) -> Point3<f64> {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        let mut add = |edges: &[Edge], pose: &Isometry3<f64>| {
            for p in edges.iter().flatten() {
                let w = (pose * p).coords;
                lo = lo.inf(&w);
                hi = hi.sup(&w);
            }
        };
        add(&self.fixed_edges, &self.fixed_pose);
        add(&self.grasped_edges, &self.goal_pose);
        for (_, _, pose) in &self.starts {
            add(&self.grasped_edges, pose);
        }
        if lo.x.is_finite() {
            Point3::from((lo + hi) / 2.0)
        } else {
            Point3::from(self.goal_pose.translation.vector)
        }
    }

    /// The view points of what the Task and Plan screens draw of the parts: the fixed part,
    /// the grasped part at the goal and at `start`, projected by `camera`.
    pub fn view_points<'a>(
        &'a self,
        start: Option<&'a Isometry3<f64>>,
        camera: &'a Camera,
    ) -> impl Iterator<Item = (f64, f64)> + 'a {
        let placed = [
            Some((&self.fixed_edges, &self.fixed_pose)),
            Some((&self.grasped_edges, &self.goal_pose)),
            start.map(|p| (&self.grasped_edges, p)),
        ];
        placed.into_iter().flatten().flat_map(move |(edges, pose)| {
            edges
                .iter()
                .flatten()
                .map(move |p| camera.project(&(pose * p)))
        })
    }
}

/// Text for a profile stretch: `bore  diameter 25.000 mm over 29.50 mm`.
pub fn profile_line(seg: &AxialSegment) -> String {
    format!(
        "{} {:7.3} mm dia over {:6.2} mm",
        match seg.kind {
            AxialKind::Solid => "solid",
            AxialKind::Bore => "bore ",
        },
        seg.diameter_mm,
        seg.length_mm()
    )
}

/// A reference trajectory for the Plan view: the three end-effector points per step (world,
/// m); the first `t_traj` steps follow the plan, the rest sit on the goal.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanData {
    /// The points, one triple per step.
    pub ee: Vec<[Point3<f64>; 3]>,
    /// Steps along the plan (the rest are the T_final goal points).
    pub t_traj: usize,
    /// Control period (s), for the time axis.
    pub dt: f64,
}

impl PlanData {
    /// The Plan view's data from a planner's reference (its `ee` rows are the three points
    /// `[x0, y0, z0, x1, y1, z1, x2, y2, z2]` in the world, m).
    pub fn from_reference(r: &crate::plan::Reference) -> PlanData {
        PlanData {
            ee: r
                .ee
                .iter()
                .map(|e| [0, 1, 2].map(|k| Point3::new(e[3 * k], e[3 * k + 1], e[3 * k + 2])))
                .collect(),
            t_traj: r.t_traj,
            dt: r.dt,
        }
    }
}

/// One iLQG iteration as the Train view's table lists it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterRow {
    /// Mean cost of the iteration's rollouts.
    pub cost: f64,
    /// KL divergence of the update (nats per step).
    pub kl: f64,
    /// The dual variable eta.
    pub eta: f64,
    /// Step-size multiplier.
    pub step_mult: f64,
    /// Distance of the grasped part to its goal at t = T of the noise-free rollout (mm).
    pub final_distance_mm: f64,
    /// Whether that distance is within the success threshold.
    pub success: bool,
    /// Mean distance at t = T of the iteration's noisy samples (mm).
    pub samples_final_mm: f64,
    /// Training rollouts so far.
    pub rollouts: u64,
}

impl From<&crate::gps::TrainIteration> for IterRow {
    fn from(i: &crate::gps::TrainIteration) -> IterRow {
        IterRow {
            cost: i.cost,
            kl: i.kl,
            eta: i.eta,
            step_mult: i.step_mult,
            final_distance_mm: i.final_distance_mm,
            success: i.success,
            samples_final_mm: i.samples_final_distance_mm,
            rollouts: i.rollouts,
        }
    }
}

/// Policy-search progress for the Train view.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainData {
    /// The method being trained.
    pub method: String,
    /// The iterations so far.
    pub rows: Vec<IterRow>,
    /// Distance to the goal (mm) over time of the latest noise-free rollout, one value per
    /// step (empty when there is none yet).
    pub distance_mm: Vec<f64>,
    /// The same for each noisy sample of the latest iteration.
    pub samples_mm: Vec<Vec<f64>>,
    /// The cost of each step of the latest iteration, averaged over its noisy samples
    /// (empty when there is none yet).
    pub cost_per_step: Vec<f64>,
    /// The cost of each step of the latest noise-free rollout.
    pub eval_cost_per_step: Vec<f64>,
    /// Control period (s).
    pub dt: f64,
    /// Success threshold (mm).
    pub success_mm: f64,
    /// Taken from a job's progress while it runs (not yet committed to the workbench).
    pub live: bool,
    /// The final controller executed again on a perturbed cell: (successes, executions);
    /// None before `train` has finished.
    pub repeats: Option<(u64, u64)>,
    /// What polishing after the first success kept; None without it.
    pub polish: Option<crate::gps::Polish>,
}

impl TrainData {
    /// The Train view's data from a trainer's figures.
    pub fn from_snapshot(
        s: &crate::workbench::TrainSnapshot,
        method: &str,
        dt: f64,
        success_mm: f64,
        live: bool,
    ) -> TrainData {
        TrainData {
            method: method.to_string(),
            rows: s.iterations.iter().map(IterRow::from).collect(),
            distance_mm: s.curves.eval_distance_mm.clone(),
            samples_mm: s.curves.samples_distance_mm.clone(),
            cost_per_step: s.curves.cost_per_step.clone(),
            eval_cost_per_step: s.curves.eval_cost_per_step.clone(),
            dt,
            success_mm,
            live,
            repeats: None,
            polish: None,
        }
    }
}

/// Which set a placement of a generalization run belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// An iLQG controller was trained there and the network cloned it.
    Train,
    /// Only the network ran there.
    Test,
}

/// One placement of the parts in a generalization run (as the generalization report's JSON has it).
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Position on the table (m, world).
    pub x: f64,
    /// Position on the table (m, world).
    pub y: f64,
    /// Roll (rad): 0 or pi.
    pub roll: f64,
    /// Yaw (rad): 0, pi/2 or 3pi/2.
    pub yaw: f64,
    /// Training or test placement.
    pub split: Split,
    /// The network's noise-free rollout succeeded (None: not run yet).
    pub success: Option<bool>,
    /// Its distance to the goal at t = T (mm), once run.
    pub final_distance_mm: Option<f64>,
    /// A training placement's iLQG teacher succeeded (None: a test placement, or unknown).
    pub teacher_success: Option<bool>,
}

impl Placement {
    /// A placement at `x`, `y` turned `(roll, yaw)`, of the experiment's `split` (pre-training
    /// ones draw as training ones), not run yet.
    fn at(
        x: f64,
        y: f64,
        (roll, yaw): (f64, f64),
        split: crate::experiment::generalize::Split,
        teacher_success: Option<bool>,
    ) -> Placement {
        use crate::experiment::generalize::Split as S;
        Placement {
            x,
            y,
            roll,
            yaw,
            split: if split == S::Test {
                Split::Test
            } else {
                Split::Train
            },
            success: None,
            final_distance_mm: None,
            teacher_success,
        }
    }
}

/// Successes of one policy on the training and the test placements: a column pair of the
/// paper's Table III.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyResult {
    /// `attention` or `mlp`.
    pub policy: String,
    /// Successes on the training placements, and how many there are.
    pub train: (u64, u64),
    /// Successes on the test placements, and how many there are.
    pub test: (u64, u64),
}

/// What the Generalize screen shows of a run: the placements (map) and the results table.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GeneralizeData {
    /// Every placement of the run, coloured by the outcome of the first policy's rollout.
    pub placements: Vec<Placement>,
    /// The policy the placements' outcomes are of.
    pub placements_policy: String,
    /// One row per policy evaluated, then the mp-pd baseline from the same placements.
    pub results: Vec<PolicyResult>,
    /// The rectangle the placements were drawn from: x [lo, hi], y [lo, hi] (m, world).
    pub rect: Option<[[f64; 2]; 2]>,
    /// Training placements whose iLQG teacher succeeded, and how many there are.
    pub teacher: (u64, u64),
    /// The teachers' noisy cloning rollouts that succeeded, and how many there are (0, 0:
    /// not reported).
    pub teacher_rollouts: (u64, u64),
    /// Draws the planner rejected.
    pub rejected: u64,
    /// The run was cancelled after its first `teacher.1` teachers: no network was trained.
    pub cancelled: bool,
}

impl GeneralizeData {
    /// The Generalize screen's data from a run's report (the workbench's `generalized`
    /// outcome, live or recorded): the placements with the first policy's outcomes.
    pub fn from_report(r: &crate::experiment::generalize::GeneralizeReport) -> GeneralizeData {
        use crate::experiment::generalize::Split as S;
        if let Some(c) = &r.cancelled {
            return GeneralizeData {
                teacher: (r.teacher.successes, r.teacher.total),
                teacher_rollouts: (r.teacher_rollouts.successes, r.teacher_rollouts.total),
                rejected: r.rejected,
                cancelled: true,
                ..GeneralizeData::from_map(&c.map)
            };
        }
        let first = r.results.first();
        GeneralizeData {
            placements: first.map_or_else(Vec::new, |p| {
                p.placements
                    .iter()
                    .filter(|q| q.split != S::Pretrain)
                    .map(|q| Placement {
                        success: Some(q.success),
                        final_distance_mm: Some(q.final_distance_mm),
                        ..Placement::at(q.x, q.y, (q.roll, q.yaw), q.split, q.teacher_success)
                    })
                    .collect()
            }),
            placements_policy: first.map_or_else(String::new, |p| p.policy.clone()),
            results: r
                .results
                .iter()
                .chain(r.mp_pd.as_deref())
                .map(|p| PolicyResult {
                    policy: p.policy.clone(),
                    train: (p.train.successes, p.train.total),
                    test: (p.test.successes, p.test.total),
                })
                .collect(),
            rect: Some([r.rect.x, r.rect.y]),
            teacher: (r.teacher.successes, r.teacher.total),
            teacher_rollouts: (r.teacher_rollouts.successes, r.teacher_rollouts.total),
            rejected: r.rejected,
            cancelled: false,
        }
    }
}

impl GeneralizeData {
    /// The Generalize screen's data of a run in progress: its placements, grey until the
    /// network runs from them, hollow where a teacher failed; no results yet.
    pub fn from_map(m: &crate::experiment::generalize::GeneralizeMap) -> GeneralizeData {
        use crate::experiment::generalize::Split as S;
        GeneralizeData {
            placements: m
                .placements
                .iter()
                .map(|q| Placement::at(q.x, q.y, (q.roll, q.yaw), q.split, q.teacher_success))
                .collect(),
            placements_policy: String::new(),
            results: Vec::new(),
            rect: Some([m.rect.x, m.rect.y]),
            teacher: (
                m.placements
                    .iter()
                    .filter(|q| q.teacher_success == Some(true))
                    .count() as u64,
                m.placements.iter().filter(|q| q.split == S::Train).count() as u64,
            ),
            teacher_rollouts: (0, 0),
            rejected: m.rejected,
            cancelled: false,
        }
    }
}

/// The parameters of a generalization run as the Generalize screen lists them.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralizeSetup {
    /// The task (built-in name or path): the workbench's loaded task.
    pub task: String,
    /// Training placements.
    pub train: u64,
    /// Test placements.
    pub test: u64,
    /// `attention`, `mlp` or `both`.
    pub policy: String,
    /// The seed the placements are drawn from (the workbench's `seed`).
    pub seed: u64,
    /// iLQG iterations at most per training placement (the workbench's `max_iterations`).
    pub max_iterations: u64,
    /// Auxiliary pre-training placements (the workbench's `pretrain`).
    pub pretrain: u64,
    /// Where their references end (the workbench's `pretrain_goals`).
    pub pretrain_goals: String,
    /// DAgger rounds after cloning (the workbench's `dagger`).
    pub dagger: u64,
}

impl Default for GeneralizeSetup {
    /// The paper's: U-shape, 10 training and 20 test placements, the attention network.
    fn default() -> Self {
        GeneralizeSetup {
            task: "u_shape".into(),
            train: 10,
            test: 20,
            policy: "attention".into(),
            seed: 0,
            max_iterations: 20,
            pretrain: crate::experiment::generalize::DEFAULT_PRETRAIN as u64,
            pretrain_goals: crate::workbench::PretrainGoals::default().name().into(),
            dagger: crate::workbench::Params::default().dagger,
        }
    }
}
