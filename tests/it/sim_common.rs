//! Shared fixtures of the simulation tests.
#![allow(dead_code)]
#![allow(clippy::needless_range_loop)]

use fitbench::robot::{Body, CollisionGeom, Geometry, Inertial, Joint, JointKind, RobotModel};
use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};

/// A hand-built 7-DoF arm (PR2-like proportions: shoulder at 0.45 m, 0.4 m upper arm, 0.32 m
/// forearm, light wrist), independent of the URDF loader.
pub fn test_arm() -> RobotModel {
    let axes = [
        Vector3::z(),
        Vector3::y(),
        Vector3::x(),
        Vector3::y(),
        Vector3::x(),
        Vector3::y(),
        Vector3::x(),
    ];
    let offsets = [
        Vector3::new(0.2, -0.1, 0.45),
        Vector3::new(0.1, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.4, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.32, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.0),
    ];
    let masses = [10.0, 8.0, 3.0, 2.0, 1.0, 0.6, 0.4];
    let mut joints = Vec::new();
    let mut bodies = vec![Body {
        name: "base".into(),
        links: vec!["base".into()],
        inertial: None,
        collisions: vec![],
    }];
    for i in 0..7 {
        joints.push(Joint {
            name: format!("j{i}"),
            kind: JointKind::Revolute,
            origin: Isometry3::translation(offsets[i].x, offsets[i].y, offsets[i].z),
            axis: Unit::new_normalize(axes[i]),
            lower: -3.0,
            upper: 3.0,
            effort: 50.0,
            velocity: 3.0,
            damping: 0.0,
            friction: 0.0,
        });
        let len = offsets.get(i + 1).map(|o| o.x).unwrap_or(0.05).max(0.05);
        let m = masses[i];
        let ii = m * len * len / 12.0 + 1e-3;
        bodies.push(Body {
            name: format!("l{i}"),
            links: vec![format!("l{i}")],
            inertial: Some(Inertial {
                mass: m,
                com: Point3::new(len / 2.0, 0.01, -0.005),
                inertia: Matrix3::new(2e-3, 1e-4, 0.0, 1e-4, ii, 0.0, 0.0, 0.0, ii + 5e-4),
            }),
            collisions: vec![CollisionGeom {
                link: format!("l{i}"),
                origin: Isometry3::translation(len / 2.0, 0.0, 0.0),
                geometry: Geometry::Box {
                    half_extents: Vector3::new(len / 2.0 - 0.01, 0.03, 0.03),
                },
            }],
        });
    }
    RobotModel {
        name: "test_arm".into(),
        base_link: "base".into(),
        tip_link: "l6".into(),
        joints,
        bodies,
        tip_offset: Isometry3::translation(0.06, 0.0, 0.0),
        disabled_collisions: vec![],
    }
}

use fitbench::scene::TrialGeometry;
use fitbench::scene::load_assets;
use fitbench::seed::{Purpose, SeedTree};
use fitbench::sim::{Cell, InnerView, SimConfig, rotation_error};
use fitbench::task::LoadedTask;
use nalgebra::{Translation3, UnitQuaternion};

/// A Cartesian impedance tracker on the believed part frame (what a 1 kHz Cartesian
/// controller does): force K (p* - p) saturated at `f_max`, minus D v; torque Kr e_rot - Dr w.
pub struct Tracker {
    /// Lateral / axial stiffness (N/m).
    pub k: f64,
    /// Linear damping (N s/m).
    pub d: f64,
    /// Rotational stiffness (N m/rad).
    pub kr: f64,
    /// Rotational damping (N m s/rad).
    pub dr: f64,
    /// Largest spring force (N).
    pub f_max: f64,
    /// When > 0: a constant push (N) down the world z axis replaces the axial spring, and the
    /// spring (unsaturated) acts laterally only.
    pub push: f64,
}

impl Tracker {
    /// Torques that pull the part frame towards (p_target, r_target).
    pub fn torques(
        &self,
        v: &InnerView<'_>,
        p_target: &Vector3<f64>,
        r_target: &UnitQuaternion<f64>,
        tau: &mut [f64],
    ) {
        let n = v.q.len();
        let j = v.part_jacobian;
        let mut lin = Vector3::zeros();
        let mut ang = Vector3::zeros();
        for k in 0..3 {
            for i in 0..n {
                lin[k] += j[k * n + i] * v.qd[i];
                ang[k] += j[(3 + k) * n + i] * v.qd[i];
            }
        }
        let e = p_target - v.part_pose.translation.vector;
        let mut f = e * self.k;
        if self.push > 0.0 {
            f.z = -self.push;
        } else if f.norm() > self.f_max {
            f *= self.f_max / f.norm();
        }
        let f = f - lin * self.d;
        let t = rotation_error(&v.part_pose.rotation, r_target) * self.kr - ang * self.dr;
        for (i, o) in tau.iter_mut().enumerate() {
            let mut a = 0.0;
            for k in 0..3 {
                a += j[k * n + i] * f[k] + j[(3 + k) * n + i] * t[k];
            }
            *o = a;
        }
    }
}

/// The default tracker of the insertion tests.
pub const TRACKER: Tracker = Tracker {
    k: 3000.0,
    d: 100.0,
    kr: 30.0,
    dr: 1.0,
    f_max: 15.0,
    push: 0.0,
};

/// Outcome of a scripted insertion.
#[derive(Debug)]
pub struct Insertion {
    /// Final depth (mm).
    pub depth_mm: f64,
    /// Full depth of the task (mm).
    pub goal_depth_mm: f64,
    /// Largest parry-measured penetration (mm).
    pub max_penetration_mm: f64,
    /// Final true distance (mm).
    pub distance_mm: f64,
    /// Physics steps simulated.
    pub steps: usize,
}

/// Start `above` m above the entry (goal depth + `above` above the goal) along its axis (plus a lateral `offset`, world), then lower
/// the target along the axis at `speed` m/s to 3 mm below the goal, and hold `settle` s.
pub fn scripted_insertion(
    task: &str,
    cfg: &SimConfig,
    tracker: &Tracker,
    above: f64,
    offset: Vector3<f64>,
    speed: f64,
    settle: f64,
) -> Insertion {
    let task = LoadedTask::load(task).unwrap();
    let models = load_assets(&task).unwrap();
    let trial = TrialGeometry::nominal(&task.spec);
    let goal = trial.goal_true(&task.spec);
    let axis = trial.fixed_true.rotation * Vector3::from(task.spec.goal.axis).normalize();
    let above = above + task.spec.goal.depth;
    let start = Translation3::from(axis * above + offset) * goal;
    let mut rng = SeedTree::new(1).rng(Purpose::Ik, &[0]);
    let mut cell =
        Cell::at_part_pose(&task.spec, &models, &trial, &start, cfg, &mut rng, None).unwrap();
    cell.set_penetration_tracking(true);
    let travel = above + 0.003;
    let r_target = start.rotation;
    let p0 = start.translation.vector;
    let steps = ((travel / speed + settle) / cell.physics_dt()) as usize;
    let dtp = cell.physics_dt();
    cell.step_with_inner(steps, &mut |v, tau| {
        let s = (v.step as f64 * dtp * speed).min(travel);
        let p = p0 - axis * s;
        tracker.torques(v, &p, &r_target, tau);
    })
    .unwrap();
    Insertion {
        depth_mm: cell.depth_mm(),
        goal_depth_mm: cell.goal_depth_mm(),
        max_penetration_mm: cell.max_penetration() * 1e3,
        distance_mm: cell.true_distance_mm(),
        steps,
    }
}

/// The plan of `trial` from `start` of `task`, with the task's planner settings and the
/// planning streams of `tree`.
pub fn trial_plan(
    task: &fitbench::task::LoadedTask,
    assets: &fitbench::scene::TaskAssets,
    start: &str,
    trial: &fitbench::scene::TrialGeometry,
    tree: fitbench::seed::SeedTree,
) -> fitbench::plan::Plan {
    let spec = &task.spec;
    let cfg = fitbench::plan::PlanConfig::from_task(task).unwrap();
    let world = assets
        .world(spec, &trial.fixed_est, &trial.grasp_nominal, &cfg.world)
        .unwrap();
    let req = fitbench::plan::PlanRequest {
        start_name: start.into(),
        start_pose: spec.starts[start].pose.to_isometry(),
        trial: trial.clone(),
        t_traj: spec.horizon.t_traj,
        t_final: spec.horizon.t_final,
        dt: spec.horizon.dt,
        noise: spec.noise.clone(),
    };
    fitbench::plan::plan(assets, spec, &world, &req, &cfg, tree).unwrap()
}
