//! The simulated cell: the arm as a rapier multibody holding the grasped part, the fixed part
//! and the table, driven by joint torques.

// Index loops over joints read like the equations (and as rapier's own code does).
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rapier3d_f64::glamx::{DMat3, DPose3, DQuat, DVec3};
use rapier3d_f64::parry::query;
use rapier3d_f64::parry::shape::SharedShape;
use rapier3d_f64::prelude::*;

use crate::cad::PartGeometry;
use crate::robot::{Geometry, IkOptions, JointKind, RobotModel};
use crate::scene::TrialGeometry;
use crate::task::TaskSpec;

use super::loft::RegularLoft;
use super::{SimConfig, SimError, StateLayout};

/// Penetration above this at the start (m) is an overlap error.
pub const START_OVERLAP_TOLERANCE: f64 = 1e-5;

const GROUP_ARM: Group = Group::GROUP_1;
const GROUP_PART: Group = Group::GROUP_2;
const GROUP_FIXED: Group = Group::GROUP_3;
const GROUP_TABLE: Group = Group::GROUP_4;

fn v3(v: &Vector3<f64>) -> DVec3 {
    DVec3::new(v.x, v.y, v.z)
}
fn p3(p: &Point3<f64>) -> DVec3 {
    DVec3::new(p.x, p.y, p.z)
}
fn nv(v: DVec3) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}
fn pose(iso: &Isometry3<f64>) -> DPose3 {
    DPose3::from(*iso)
}
fn iso(p: &DPose3) -> Isometry3<f64> {
    Isometry3::from(*p)
}

/// What happened during one control period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    /// Physics steps taken.
    pub physics_steps: usize,
    /// Largest number of active contact points on the grasped part during the period.
    pub contacts: usize,
    /// True when some joint torque hit its effort limit.
    pub saturated: bool,
}

/// What an inner-loop (1 kHz) controller sees at each physics step.
#[derive(Debug)]
pub struct InnerView<'a> {
    /// Physics step within the current call (0-based).
    pub step: usize,
    /// Time since the cell was built (s).
    pub time: f64,
    /// Joint angles (rad).
    pub q: &'a [f64],
    /// Joint velocities (rad/s).
    pub qd: &'a [f64],
    /// Believed pose of the grasped part's frame (FK of q with the nominal grasp).
    pub part_pose: Isometry3<f64>,
    /// Jacobian of the believed part frame: row-major 6 x n, rows 0-2 the linear velocity of
    /// its origin (m/s per rad/s), rows 3-5 the angular velocity (world frame).
    pub part_jacobian: &'a [f64],
}

/// A shape for geometric queries (penetration) with its name.
#[derive(Clone)]
struct Piece {
    name: String,
    shape: SharedShape,
}

/// The simulated robot cell. `Clone` branches a rollout from the current state (the clone
/// continues bit-identically): it shares the model and copies the physics state.
#[derive(Clone)]
pub struct Cell {
    model: std::sync::Arc<CellModel>,
    state: PhysicsState,
    scratch: StepBuffers,
}

/// What a cell is, fixed once it is built: the timing, the arm's joint map, the parts, the
/// goal and the trial's cell errors. Shared by every clone of the cell.
struct CellModel {
    params: IntegrationParameters,
    gravity: DVec3,
    /// Rigid bodies of the arm: [base, body 1, ..., body n].
    links: Vec<RigidBodyHandle>,
    /// Multibody link id of each body of `links`.
    link_ids: Vec<usize>,
    /// Assembly id (generalized coordinate index) of each joint.
    dof_ids: Vec<usize>,
    mb: MultibodyIndex,
    /// Joint axes in the child body frame.
    axes: Vec<DVec3>,
    effort: Vec<f64>,
    joint_names: Vec<String>,
    part_colliders: Vec<ColliderHandle>,
    /// Part frame in the last body's frame, nominal and true.
    part_in_body_nominal: Isometry3<f64>,
    part_in_body_true: Isometry3<f64>,
    ee_points: [Vector3<f64>; 3],
    goal_points: [Vector3<f64>; 3],
    goal_origin: Vector3<f64>,
    goal_axis: Vector3<f64>,
    depth: f64,
    success_mm: f64,
    grasped_pieces: Vec<Piece>,
    fixed_pieces: Vec<Piece>,
    fixed_pose: DPose3,
    fixed_aabbs: Vec<Aabb>,
    gravity_compensation: bool,
    /// Physics steps per control period.
    substeps: usize,
    dt: f64,
    physics_dt: f64,
    /// Joint limits (rad) per joint, None for an unlimited joint. Whether rapier holds a
    /// limit at the moment is its joint's `limit_axes` bit (see [`Cell::gate_limits`]).
    limits: Vec<Option<[f64; 2]>>,
    /// Mass of the grasped part (kg), part of the tip body's mass.
    part_mass: f64,
    /// The grasped part's centre of mass in the tip body's frame (m).
    part_com_in_body: DVec3,
    /// e of the trial: the gravity compensation takes the part's mass as (1 + e) m.
    payload_mass_error: f64,
    /// Coulomb friction of each joint while it moves (N m); empty: no joint friction.
    joint_friction: Vec<f64>,
    /// Breakaway friction of each joint while it is at rest (N m); empty with `joint_friction`.
    joint_stiction: Vec<f64>,
}

/// The cell's physics state: rapier's sets and what the cell tracks across steps.
#[derive(Clone)]
struct PhysicsState {
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    ccd: CCDSolver,
    soft: SoftBodySet,
    steps_done: u64,
    prev_points: Option<[f64; 9]>,
    track_penetration: bool,
    max_penetration: f64,
}

impl PhysicsState {
    /// The arm's multibody `mb`, built with the cell and never removed.
    fn arm(&self, mb: MultibodyIndex) -> &Multibody {
        self.multibody_joints
            .get_multibody(mb)
            .expect("the arm's multibody exists")
    }

    /// [`PhysicsState::arm`], mutable.
    fn arm_mut(&mut self, mb: MultibodyIndex) -> &mut Multibody {
        self.multibody_joints
            .get_multibody_mut(mb)
            .expect("the arm's multibody exists")
    }
}

/// Buffers of the physics loop, so that a step allocates nothing.
#[derive(Clone)]
struct StepBuffers {
    pipeline: Pipeline,
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Vec<f64>,
    tau_cmd: Vec<f64>,
    inner_cmd: Vec<f64>,
    jac: Vec<f64>,
}

/// rapier's pipeline: caches and scratch of its step, no state, so a clone starts a new one.
struct Pipeline(PhysicsPipeline);

impl Clone for Pipeline {
    fn clone(&self) -> Self {
        Pipeline(PhysicsPipeline::new())
    }
}

/// A joint's limit is handed to rapier only when the joint is within this distance (rad), plus
/// two physics steps of its current velocity, of the limit (see [`Cell::gate_limits`]).
const LIMIT_GATE_MARGIN: f64 = 0.05;

/// A joint moving slower than this (rad/s) is at rest for its friction: its bound is the
/// breakaway value, else the Coulomb value (see `Cell::set_joint_friction`). 1e-3, chosen:
/// below the joint speeds of an insertion (0.01 rad/s and up) and far above the creep of a
/// stuck joint under rapier's friction constraint with the default two solver sweeps
/// (tests/it/sim_cell_errors.rs; `docs/decisions.md`, "The cell's systematic errors").
pub const JOINT_REST_VELOCITY: f64 = 1e-3;

fn piece_shape(what: &str, points: &[Point3<f64>]) -> Result<SharedShape, SimError> {
    let pts: Vec<DVec3> = points.iter().map(p3).collect();
    SharedShape::convex_hull(&pts).ok_or_else(|| SimError::Shape {
        what: what.to_string(),
        reason: format!(
            "the convex hull of its {} points is degenerate (flat or empty)",
            pts.len()
        ),
    })
}

fn link_shape(what: &str, g: &Geometry) -> Result<(SharedShape, DPose3), SimError> {
    let bad = |reason: String| SimError::Shape {
        what: what.to_string(),
        reason,
    };
    let pos_ok = |v: f64| v.is_finite() && v > 0.0;
    Ok(match g {
        Geometry::Box { half_extents: h } => {
            if !(pos_ok(h.x) && pos_ok(h.y) && pos_ok(h.z)) {
                return Err(bad(format!("box half extents {h:?} must be > 0")));
            }
            (SharedShape::cuboid(h.x, h.y, h.z), DPose3::IDENTITY)
        }
        Geometry::Cylinder { radius, length } => {
            if !(pos_ok(*radius) && pos_ok(*length)) {
                return Err(bad(format!("cylinder r {radius} l {length} must be > 0")));
            }
            // parry's cylinder runs along y, URDF's along z: turn y onto z.
            (
                SharedShape::cylinder(length / 2.0, *radius),
                DPose3::from_rotation(DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2)),
            )
        }
        Geometry::Sphere { radius } => {
            if !pos_ok(*radius) {
                return Err(bad(format!("sphere radius {radius} must be > 0")));
            }
            (SharedShape::ball(*radius), DPose3::IDENTITY)
        }
        Geometry::Capsule { radius, length } => {
            if !(pos_ok(*radius) && length.is_finite() && *length >= 0.0) {
                return Err(bad(format!("capsule r {radius} l {length} invalid")));
            }
            let h = length / 2.0;
            (
                SharedShape::capsule(DVec3::new(0.0, 0.0, -h), DVec3::new(0.0, 0.0, h), *radius),
                DPose3::IDENTITY,
            )
        }
        Geometry::Mesh(m) => (piece_shape(what, &m.vertices)?, DPose3::IDENTITY),
    })
}

/// The shape the physics uses for a piece: a [`RegularLoft`] (the same vertices, O(1) support
/// functions) when `lofts` is on and the piece is one, else the piece's hull itself.
fn sim_shape(piece: &Piece, lofts: bool) -> SharedShape {
    if lofts
        && let Some(hull) = piece.shape.as_convex_polyhedron()
        && let Some(loft) = RegularLoft::recognise(hull.points())
    {
        return SharedShape::new(loft);
    }
    piece.shape.clone()
}

/// One shape of several pieces for the physics: the piece itself when there is one, else their
/// compound (see [`sim_shape`]).
fn compound_of(pieces: &[Piece], lofts: bool) -> SharedShape {
    if pieces.len() == 1 {
        return sim_shape(&pieces[0], lofts);
    }
    SharedShape::compound(
        pieces
            .iter()
            .map(|p| (DPose3::IDENTITY, sim_shape(p, lofts)))
            .collect(),
    )
}

/// A part's convex pieces as rapier shapes; `what` ("grasped", "fixed") names a degenerate
/// piece in the error.
fn convex_pieces(what: &str, part: &PartGeometry) -> Result<Vec<Piece>, SimError> {
    part.pieces
        .iter()
        .map(|p| {
            Ok(Piece {
                name: p.name.clone(),
                shape: piece_shape(&format!("{what} piece '{}'", p.name), &p.points)?,
            })
        })
        .collect()
}

/// A part's colliders: few compounds of its `pieces` grouped about `axis` (see
/// `frame_groups`), each with the cell's contact skin and friction and the part's collision
/// `groups`, as (rotation in the part's frame, builder). Rapier clusters the manifolds of the
/// pieces of one collider sharing a contact normal into one (at most 4 points per contact
/// plane), which keeps contact solving fast.
fn grouped_colliders(
    pieces: &[Piece],
    axis: DVec3,
    cfg: &SimConfig,
    groups: InteractionGroups,
) -> Vec<(DQuat, ColliderBuilder)> {
    frame_groups(pieces, axis, cfg.piece_frames, cfg.loft_shapes)
        .into_iter()
        .map(|(r, shape)| {
            let builder = ColliderBuilder::new(shape)
                .contact_skin(cfg.contact_skin)
                .friction(cfg.friction)
                .collision_groups(groups);
            (r, builder)
        })
        .collect()
}

/// The physics shapes of a part's pieces, grouped into compounds each expressed in its own frame
/// (returned with the frame's rotation in the part's frame).
///
/// parry tests a compound against the other part piece by piece wherever their bounding boxes
/// overlap, and both boxes are taken in the compound's frame. The pieces of a bore or ring (thin
/// wedges around the axis) have boxes many times their volume in the part's frame except near
/// its x and y axes, and a peg's square box reaches into the wedges around its diagonals, so
/// most of a bore's pieces are tested every step. Here the candidate frames are the part's frame
/// turned about `axis` by multiples of 90°/`frames`; each piece goes to the frame in which its
/// box is smallest, and each non-empty group becomes one compound collider. The geometry is
/// unchanged (the same pieces at the same place); only the boxes are tighter. `frames` 1, or a
/// part of at most `frames` pieces, gives one compound in the part's frame.
fn frame_groups(
    pieces: &[Piece],
    axis: DVec3,
    frames: usize,
    lofts: bool,
) -> Vec<(DQuat, SharedShape)> {
    if frames <= 1 || pieces.len() <= frames {
        return vec![(DQuat::IDENTITY, compound_of(pieces, lofts))];
    }
    let axis = axis.try_normalize().unwrap_or(DVec3::Z);
    let base = DQuat::from_rotation_arc(DVec3::Z, axis);
    let rot = |j: usize| {
        base * DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2 * j as f64 / frames as f64)
    };
    let mut groups: Vec<Vec<(DPose3, SharedShape)>> = vec![Vec::new(); frames];
    for p in pieces {
        let volume = |j: usize| {
            let inv = DPose3::from_rotation(rot(j).inverse());
            let b = p.shape.compute_aabb(&inv);
            let e = b.maxs - b.mins;
            e.x * e.y * e.z
        };
        // The first frame of least volume (ties keep the part's frame).
        let mut best = 0;
        for j in 1..frames {
            if volume(j) < volume(best) * (1.0 - 1e-9) {
                best = j;
            }
        }
        let inv = DPose3::from_rotation(rot(best).inverse());
        groups[best].push((inv, sim_shape(p, lofts)));
    }
    groups
        .into_iter()
        .enumerate()
        .filter(|(_, g)| !g.is_empty())
        .map(|(j, g)| {
            if g.len() == 1 && j == 0 {
                (DQuat::IDENTITY, g[0].1.clone())
            } else {
                (rot(j), SharedShape::compound(g))
            }
        })
        .collect()
}

/// Rotation taking +x onto `axis` (the minimal one).
fn x_to(axis: DVec3) -> DQuat {
    DQuat::from_rotation_arc(DVec3::X, axis.normalize())
}

/// The grasped part as [`Cell::add_grasped`] attaches it: its frame in the last body's
/// (true and nominal grasp), its pieces and colliders, and their mass (kg) and first moment
/// (kg m, in the body's frame).
struct GraspedBuild {
    in_body_true: Isometry3<f64>,
    in_body_nominal: Isometry3<f64>,
    pieces: Vec<Piece>,
    colliders: Vec<ColliderHandle>,
    mass: f64,
    moment: DVec3,
}

/// The fixed part as [`Cell::add_fixed`] places it: its pieces, its pose and their bounding
/// boxes there.
struct FixedBuild {
    pieces: Vec<Piece>,
    pose: DPose3,
    aabbs: Vec<Aabb>,
}

/// The arm as [`Cell::add_bodies`] builds it: its bodies, their multibody link ids, the
/// joints' assembly ids, the multibody, and the joints' axes and limits (see [`CellModel`]).
struct ArmBuild {
    links: Vec<RigidBodyHandle>,
    link_ids: Vec<usize>,
    dof_ids: Vec<usize>,
    mb: MultibodyIndex,
    axes: Vec<DVec3>,
    limits: Vec<Option<[f64; 2]>>,
}

impl Cell {
    /// Build the cell of one trial: the arm of `robot` at configuration `q0` (rad) with the
    /// grasped part welded to its tip at the TRUE grasp of `trial`, the fixed part static at its
    /// TRUE pose, and the task's table; the gravity compensation takes the part's mass with the
    /// trial's payload error, and each joint has the trial's Coulomb and breakaway friction.
    ///
    /// Errors: a moving body without valid inertia, a degenerate shape, a `q0` of the wrong
    /// length, cell errors of `trial` that do not fit the arm, or parts that overlap at the
    /// start (penetration above 0.01 mm).
    pub fn new(
        spec: &TaskSpec,
        robot: &RobotModel,
        fixed: &PartGeometry,
        grasped: &PartGeometry,
        trial: &TrialGeometry,
        q0: &[f64],
        cfg: &SimConfig,
    ) -> Result<Cell, SimError> {
        let substeps = Cell::check_inputs(spec, robot, trial, q0, cfg)?;
        let n = robot.joints.len();
        let params = Cell::integration_parameters(spec, cfg);
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let (arm, part, fx) = Cell::add_bodies(
            spec,
            robot,
            (fixed, grasped),
            trial,
            q0,
            cfg,
            (&mut bodies, &mut colliders, &mut multibody_joints),
        )?;
        let mut cell = Cell {
            model: std::sync::Arc::new(Cell::model(
                (spec, robot, trial, cfg),
                (params, substeps),
                arm,
                part,
                fx,
            )),
            state: Cell::physics_state(cfg, bodies, colliders, multibody_joints),
            scratch: Cell::step_buffers(n),
        };
        if cfg.ccd {
            cell.enable_link_ccd();
        }
        cell.check_start_overlap()?;
        cell.read_joints();
        Ok(cell)
    }

    /// The arm (its links, joints and multibody at `q0`), the grasped part on its tip, the
    /// fixed part and the table, added to rapier's sets.
    fn add_bodies(
        spec: &TaskSpec,
        robot: &RobotModel,
        (fixed, grasped): (&PartGeometry, &PartGeometry),
        trial: &TrialGeometry,
        q0: &[f64],
        cfg: &SimConfig,
        (bodies, colliders, multibody_joints): (
            &mut RigidBodySet,
            &mut ColliderSet,
            &mut MultibodyJointSet,
        ),
    ) -> Result<(ArmBuild, GraspedBuild, FixedBuild), SimError> {
        let n = robot.joints.len();
        let links = Cell::add_arm(robot, cfg, Cell::arm_groups(cfg), bodies, colliders)?;
        let (axes, limits) = Cell::add_joints(robot, &links, multibody_joints)?;
        let axis_fixed = v3(&Vector3::from(spec.goal.axis));
        let part = Cell::add_grasped(
            spec,
            robot,
            grasped,
            trial,
            cfg,
            (links[n], axis_fixed),
            (bodies, colliders),
        )?;
        let fx = Cell::add_fixed(fixed, trial, cfg, axis_fixed, bodies, colliders)?;
        Cell::add_table(spec, cfg, bodies, colliders);
        let (link_ids, mb, dof_ids) = Cell::assemble_multibody(
            robot,
            trial,
            q0,
            cfg,
            &links,
            (bodies, colliders, multibody_joints),
        )?;
        let arm = ArmBuild {
            links,
            link_ids,
            dof_ids,
            mb,
            axes,
            limits,
        };
        Ok((arm, part, fx))
    }

    /// The [`CellModel`] of the built `arm`, `part` and `fx`: the goal in the world at the
    /// trial's true fixed pose, and the trial's joint friction in N m (fractions of each
    /// joint's torque scale).
    fn model(
        (spec, robot, trial, cfg): (&TaskSpec, &RobotModel, &TrialGeometry, &SimConfig),
        (params, substeps): (IntegrationParameters, usize),
        arm: ArmBuild,
        part: GraspedBuild,
        fx: FixedBuild,
    ) -> CellModel {
        let scale = super::perturb::arm_torque_scale(robot, cfg);
        let in_torque =
            |fracs: &[f64]| -> Vec<f64> { fracs.iter().zip(&scale).map(|(f, s)| f * s).collect() };
        let spec_goal = trial.goal_true(spec);
        let ee_points = spec.ee_points();
        let goal_points = ee_points.map(|p| (spec_goal * Point3::from(p)).coords);
        let axis_local = Vector3::from(spec.goal.axis);
        let goal_axis = trial.fixed_true.rotation * axis_local.normalize();
        CellModel {
            params,
            gravity: if cfg.gravity {
                DVec3::new(0.0, 0.0, -9.81)
            } else {
                DVec3::ZERO
            },
            links: arm.links,
            link_ids: arm.link_ids,
            dof_ids: arm.dof_ids,
            mb: arm.mb,
            axes: arm.axes,
            effort: robot.joints.iter().map(|j| j.effort).collect(),
            joint_names: robot.joints.iter().map(|j| j.name.clone()).collect(),
            part_colliders: part.colliders,
            part_in_body_nominal: part.in_body_nominal,
            part_in_body_true: part.in_body_true,
            ee_points,
            goal_points,
            goal_origin: spec_goal.translation.vector,
            goal_axis,
            depth: spec.goal.depth,
            success_mm: spec.success_mm,
            grasped_pieces: part.pieces,
            fixed_pieces: fx.pieces,
            fixed_pose: fx.pose,
            fixed_aabbs: fx.aabbs,
            gravity_compensation: cfg.gravity_compensation,
            substeps,
            dt: spec.horizon.dt,
            physics_dt: spec.horizon.physics_dt,
            limits: arm.limits,
            part_mass: part.mass,
            part_com_in_body: if part.mass > 0.0 {
                part.moment / part.mass
            } else {
                DVec3::ZERO
            },
            payload_mass_error: trial.payload_mass_error,
            joint_friction: in_torque(&trial.joint_friction),
            joint_stiction: in_torque(&trial.joint_stiction),
        }
    }

    /// A fresh physics state over the built sets: nothing stepped yet, and the separation
    /// cache in the narrow phase when `cfg` asks for it.
    fn physics_state(
        cfg: &SimConfig,
        bodies: RigidBodySet,
        colliders: ColliderSet,
        multibody_joints: MultibodyJointSet,
    ) -> PhysicsState {
        PhysicsState {
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: if cfg.separation_cache {
                NarrowPhase::with_query_dispatcher(super::SeparationCache)
            } else {
                NarrowPhase::new()
            },
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints,
            ccd: CCDSolver::new(),
            soft: SoftBodySet::default(),
            steps_done: 0,
            prev_points: None,
            track_penetration: false,
            max_penetration: 0.0,
        }
    }

    /// The physics loop's buffers for an arm of `n` joints.
    fn step_buffers(n: usize) -> StepBuffers {
        StepBuffers {
            pipeline: Pipeline(PhysicsPipeline::new()),
            q: vec![0.0; n],
            qd: vec![0.0; n],
            tau: vec![0.0; n],
            tau_cmd: vec![0.0; n],
            inner_cmd: vec![0.0; n],
            jac: vec![0.0; 6 * n],
        }
    }

    /// Continuous collision detection on every moving body of the arm.
    fn enable_link_ccd(&mut self) {
        for &h in &self.model.links[1..] {
            self.state.bodies[h].enable_ccd(true);
        }
    }

    /// Refuse a start where the parts overlap by more than [`START_OVERLAP_TOLERANCE`].
    fn check_start_overlap(&self) -> Result<(), SimError> {
        let (depth, gi, fi) = self.penetration();
        if depth > START_OVERLAP_TOLERANCE {
            return Err(SimError::StartOverlap {
                grasped_piece: self.model.grasped_pieces[gi].name.clone(),
                fixed_piece: self.model.fixed_pieces[fi].name.clone(),
                depth_mm: depth * 1e3,
            });
        }
        Ok(())
    }

    /// Refuse inputs the cell cannot be built from: the configuration, `q0`, the trial's cell
    /// errors against the arm's `n` joints, and a control period that is not a whole number of
    /// physics steps. Returns the physics steps per control period.
    fn check_inputs(
        spec: &TaskSpec,
        robot: &RobotModel,
        trial: &TrialGeometry,
        q0: &[f64],
        cfg: &SimConfig,
    ) -> Result<usize, SimError> {
        cfg.validate()?;
        let n = robot.joints.len();
        if q0.len() != n || q0.iter().any(|v| !v.is_finite()) {
            return Err(SimError::BadConfiguration {
                reason: format!(
                    "{} values given for {} joints (all must be finite): {q0:?}",
                    q0.len(),
                    n
                ),
            });
        }
        if cfg.armature.len() != 1 && cfg.armature.len() != n {
            return Err(SimError::Config {
                field: "sim.armature".into(),
                message: format!(
                    "{} values for {} joints: give one value or one per joint",
                    cfg.armature.len(),
                    n
                ),
            });
        }
        for (what, v) in [
            ("joint_friction", &trial.joint_friction),
            ("joint_stiction", &trial.joint_stiction),
        ] {
            if !(v.is_empty() || v.len() == n) || v.iter().any(|f| !(f.is_finite() && *f >= 0.0)) {
                return Err(SimError::Input(format!(
                    "the trial's {what} has {} values {v:?} for {n} joints: give none or one finite fraction >= 0 of the joint's torque scale per joint (draw the trial for this robot)",
                    v.len()
                )));
            }
        }
        if trial.joint_friction.len() != trial.joint_stiction.len()
            || trial
                .joint_friction
                .iter()
                .zip(&trial.joint_stiction)
                .any(|(c, b)| b < c)
        {
            return Err(SimError::Input(format!(
                "the trial's breakaway friction {:?} must be at least its Coulomb friction {:?} (fractions of each joint's torque scale), joint by joint",
                trial.joint_stiction, trial.joint_friction
            )));
        }
        if !(trial.payload_mass_error.is_finite() && trial.payload_mass_error >= -1.0) {
            return Err(SimError::Input(format!(
                "the trial's payload mass error {} must be finite and >= -1 (the compensated mass (1 + e) m is not negative)",
                trial.payload_mass_error
            )));
        }
        if robot.bodies.len() != n + 1 {
            return Err(SimError::Load(format!(
                "robot model has {} bodies for {} joints (expected n + 1)",
                robot.bodies.len(),
                n
            )));
        }
        let hz = spec.horizon.dt / spec.horizon.physics_dt;
        let substeps = hz.round() as usize;
        if substeps == 0 || (hz - substeps as f64).abs() > 1e-6 {
            return Err(SimError::Config {
                field: "horizon.dt".into(),
                message: format!(
                    "{} s is not a whole multiple of physics_dt {} s",
                    spec.horizon.dt, spec.horizon.physics_dt
                ),
            });
        }
        Ok(substeps)
    }

    /// The collision groups of the arm's links and of its last link (the hand): each meets the
    /// fixed part and the table only where `cfg` lets it (`arm_contacts`, `hand_contacts`).
    fn arm_groups(cfg: &SimConfig) -> (InteractionGroups, InteractionGroups) {
        let arm_filter = if cfg.arm_contacts {
            GROUP_FIXED | GROUP_TABLE
        } else {
            Group::NONE
        };
        let arm_groups = InteractionGroups::new(GROUP_ARM, arm_filter, InteractionTestMode::And);
        let hand_filter = if cfg.hand_contacts {
            GROUP_FIXED | GROUP_TABLE
        } else {
            Group::NONE
        };
        let hand_groups = InteractionGroups::new(GROUP_ARM, hand_filter, InteractionTestMode::And);
        (arm_groups, hand_groups)
    }

    /// rapier's integration parameters of `cfg` at the task's physics step.
    fn integration_parameters(spec: &TaskSpec, cfg: &SimConfig) -> IntegrationParameters {
        let mut params = IntegrationParameters {
            dt: spec.horizon.physics_dt,
            length_unit: cfg.length_unit,
            contact_recycling: cfg.contact_recycling,
            num_solver_iterations: cfg.solver_iterations,
            num_internal_pgs_iterations: cfg.pgs_iterations,
            num_internal_stabilization_iterations: cfg.stabilization_iterations,
            normalized_prediction_distance: cfg.prediction_distance / cfg.length_unit,
            normalized_contact_recycle_distance: cfg.contact_recycle_distance / cfg.length_unit,
            ..IntegrationParameters::default()
        };
        params.contact_softness =
            SpringCoefficients::new(cfg.contact_natural_frequency, cfg.contact_damping_ratio);
        params.static_contact_softness =
            SpringCoefficients::new(cfg.contact_natural_frequency, cfg.contact_damping_ratio);
        params
    }

    /// The arm's bodies (body 0 fixed at the world origin, bodies 1..=n dynamic) and their
    /// colliders, the last body's in `hand_groups`, the others' in `arm_groups`.
    fn add_arm(
        robot: &RobotModel,
        cfg: &SimConfig,
        (arm_groups, hand_groups): (InteractionGroups, InteractionGroups),
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
    ) -> Result<Vec<RigidBodyHandle>, SimError> {
        let n = robot.joints.len();
        let mut links = Vec::with_capacity(n + 1);
        for (i, body) in robot.bodies.iter().enumerate() {
            let builder = if i == 0 {
                RigidBodyBuilder::fixed()
            } else {
                let joint = &robot.joints[i - 1];
                let inert = body.inertial.ok_or_else(|| SimError::NoInertia {
                    body: body.name.clone(),
                    joint: joint.name.clone(),
                    problem: "no <inertial>".into(),
                })?;
                let i3 = inert.inertia;
                let pd = i3.symmetric_eigenvalues().iter().all(|&e| e > 0.0);
                if !(inert.mass.is_finite()
                    && inert.mass > 0.0
                    && pd
                    && i3.iter().all(|v| v.is_finite()))
                {
                    return Err(SimError::NoInertia {
                        body: body.name.clone(),
                        joint: joint.name.clone(),
                        problem: format!(
                            "mass {} kg and inertia eigenvalues {:?} kg m^2",
                            inert.mass,
                            i3.symmetric_eigenvalues().as_slice()
                        ),
                    });
                }
                let m = DMat3::from_cols_array(&[
                    i3[(0, 0)],
                    i3[(1, 0)],
                    i3[(2, 0)],
                    i3[(0, 1)],
                    i3[(1, 1)],
                    i3[(2, 1)],
                    i3[(0, 2)],
                    i3[(1, 2)],
                    i3[(2, 2)],
                ]);
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .soft_ccd_prediction(cfg.soft_ccd_prediction)
                    .additional_mass_properties(MassProperties::with_inertia_matrix(
                        p3(&inert.com),
                        inert.mass,
                        m,
                    ))
            };
            let h = bodies.insert(builder.build());
            for (k, c) in body.collisions.iter().enumerate() {
                let what = format!("link '{}' collision #{k}", c.link);
                let (shape, local) = link_shape(&what, &c.geometry)?;
                let col = ColliderBuilder::new(shape)
                    .position(pose(&c.origin) * local)
                    .density(0.0)
                    .contact_skin(cfg.contact_skin)
                    .friction(cfg.friction)
                    .collision_groups(if i == n { hand_groups } else { arm_groups })
                    .build();
                colliders.insert_with_parent(col, h, bodies);
            }
            links.push(h);
        }
        Ok(links)
    }

    /// The arm's revolute joints between `links` in `multibody_joints`: their axes in the
    /// child body's frame and their limits (None for an unlimited joint).
    #[allow(clippy::type_complexity)]
    fn add_joints(
        robot: &RobotModel,
        links: &[RigidBodyHandle],
        multibody_joints: &mut MultibodyJointSet,
    ) -> Result<(Vec<DVec3>, Vec<Option<[f64; 2]>>), SimError> {
        let n = robot.joints.len();
        let mut axes = Vec::with_capacity(n);
        let mut limits = Vec::with_capacity(n);
        for (i, joint) in robot.joints.iter().enumerate() {
            match joint.kind {
                JointKind::Revolute | JointKind::Continuous => {}
                JointKind::Prismatic => {
                    return Err(SimError::UnsupportedJoint {
                        joint: joint.name.clone(),
                        kind: joint.kind.name().into(),
                    });
                }
            }
            let a = v3(&joint.axis);
            let r = DPose3::from_rotation(x_to(a));
            let mut builder = RevoluteJointBuilder::new(DVec3::X).contacts_enabled(false);
            if joint.kind == JointKind::Revolute
                && joint.lower.is_finite()
                && joint.upper.is_finite()
            {
                builder = builder.limits([joint.lower, joint.upper]);
                limits.push(Some([joint.lower, joint.upper]));
            } else {
                limits.push(None);
            }
            let mut gj: GenericJoint = builder.build().into();
            gj.set_local_frame1(pose(&joint.origin) * r);
            gj.set_local_frame2(r);
            multibody_joints
                .insert(links[i], links[i + 1], gj, true)
                .ok_or_else(|| SimError::Load(format!("joint '{}' closes a loop", joint.name)))?;
            axes.push(a.normalize());
        }
        Ok((axes, limits))
    }

    /// The grasped part's colliders on the arm's last body `tip` at the trial's true grasp
    /// (few compounds of its pieces, see `frame_groups`), grouped about the insertion axis
    /// `axis_fixed` (the fixed part's frame) as it sits at the goal.
    fn add_grasped(
        spec: &TaskSpec,
        robot: &RobotModel,
        grasped: &PartGeometry,
        trial: &TrialGeometry,
        cfg: &SimConfig,
        (tip, axis_fixed): (RigidBodyHandle, DVec3),
        (bodies, colliders): (&mut RigidBodySet, &mut ColliderSet),
    ) -> Result<GraspedBuild, SimError> {
        let part_in_body_true = robot.tip_offset * trial.grasp_true;
        let part_in_body_nominal = robot.tip_offset * trial.grasp_nominal;
        let part_groups = InteractionGroups::new(
            GROUP_PART,
            GROUP_FIXED | GROUP_TABLE,
            InteractionTestMode::And,
        );
        let grasped_pieces = convex_pieces("grasped", grasped)?;
        if grasped_pieces.is_empty() {
            return Err(SimError::Shape {
                what: "grasped part".into(),
                reason: "it has no convex pieces (a moving part cannot be a trimesh)".into(),
            });
        }
        // The insertion axis in the grasped part's frame (where it sits at the goal).
        let goal_rot = pose(&spec.goal.pose.to_isometry()).rotation;
        let axis_grasped = goal_rot.inverse() * axis_fixed;
        let mut part_colliders = Vec::new();
        let (mut part_mass, mut part_moment) = (0.0, DVec3::ZERO);
        for (r, builder) in grouped_colliders(&grasped_pieces, axis_grasped, cfg, part_groups) {
            let at = pose(&part_in_body_true) * DPose3::from_rotation(r);
            let col = builder.position(at).density(cfg.part_density).build();
            let mp = col.mass_properties();
            part_mass += mp.mass();
            part_moment += (at * mp.local_com) * mp.mass();
            part_colliders.push(colliders.insert_with_parent(col, tip, bodies));
        }
        Ok(GraspedBuild {
            in_body_true: part_in_body_true,
            in_body_nominal: part_in_body_nominal,
            pieces: grasped_pieces,
            colliders: part_colliders,
            mass: part_mass,
            moment: part_moment,
        })
    }

    /// The fixed part, static at the trial's true pose: its pieces (one trimesh when it has
    /// none), their bounding boxes there, and its colliders grouped about `axis_fixed`.
    fn add_fixed(
        fixed: &PartGeometry,
        trial: &TrialGeometry,
        cfg: &SimConfig,
        axis_fixed: DVec3,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
    ) -> Result<FixedBuild, SimError> {
        let fixed_pose = pose(&trial.fixed_true);
        let fixed_body = bodies.insert(RigidBodyBuilder::fixed().pose(fixed_pose).build());
        let fixed_groups = InteractionGroups::new(
            GROUP_FIXED,
            GROUP_ARM | GROUP_PART,
            InteractionTestMode::And,
        );
        let fixed_pieces = if fixed.pieces.is_empty() {
            let pts: Vec<DVec3> = fixed.mesh.vertices.iter().map(p3).collect();
            let shape = SharedShape::trimesh(pts, fixed.mesh.triangles.clone()).map_err(|e| {
                SimError::Shape {
                    what: "fixed part trimesh".into(),
                    reason: e.to_string(),
                }
            })?;
            vec![Piece {
                name: "trimesh".into(),
                shape,
            }]
        } else {
            convex_pieces("fixed", fixed)?
        };
        let fixed_aabbs = fixed_pieces
            .iter()
            .map(|p| p.shape.compute_aabb(&fixed_pose))
            .collect();
        for (r, builder) in grouped_colliders(&fixed_pieces, axis_fixed, cfg, fixed_groups) {
            let col = builder.position(DPose3::from_rotation(r)).build();
            colliders.insert_with_parent(col, fixed_body, bodies);
        }
        Ok(FixedBuild {
            pieces: fixed_pieces,
            pose: fixed_pose,
            aabbs: fixed_aabbs,
        })
    }

    /// The table top: a 5 cm slab whose top face is at the task's `table.z`.
    fn add_table(
        spec: &TaskSpec,
        cfg: &SimConfig,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
    ) {
        let t = &spec.table;
        let table_body = bodies.insert(
            RigidBodyBuilder::fixed()
                .translation(DVec3::new(t.center[0], t.center[1], t.z - 0.025))
                .build(),
        );
        let table_groups = InteractionGroups::new(
            GROUP_TABLE,
            GROUP_ARM | GROUP_PART,
            InteractionTestMode::And,
        );
        colliders.insert_with_parent(
            ColliderBuilder::cuboid(t.half_extents[0], t.half_extents[1], 0.025)
                .contact_skin(cfg.contact_skin)
                .friction(cfg.friction)
                .collision_groups(table_groups)
                .build(),
            table_body,
            bodies,
        );
    }

    /// The multibody of the arm's `links`: each body's link id, the multibody, each joint's
    /// degree of freedom; the masses from the colliders, the armature, damping and the trial's
    /// breakaway friction per joint; the arm put at `q0`.
    #[allow(clippy::type_complexity)]
    fn assemble_multibody(
        robot: &RobotModel,
        trial: &TrialGeometry,
        q0: &[f64],
        cfg: &SimConfig,
        links: &[RigidBodyHandle],
        (bodies, colliders, multibody_joints): (
            &mut RigidBodySet,
            &ColliderSet,
            &mut MultibodyJointSet,
        ),
    ) -> Result<(Vec<usize>, MultibodyIndex, Vec<usize>), SimError> {
        let n = robot.joints.len();
        let mut link_ids = Vec::with_capacity(n + 1);
        let mut mb_index = None;
        for &h in links {
            let id = multibody_joints
                .rigid_body_link(h)
                .ok_or_else(|| SimError::Load("arm body not in the multibody".into()))?;
            mb_index = Some(id.multibody);
            link_ids.push(id.id);
        }
        let mb = mb_index.ok_or_else(|| SimError::Load("robot has no bodies".into()))?;
        for h in links {
            bodies[*h].recompute_mass_properties_from_colliders(colliders);
        }
        let mut dof_ids = Vec::with_capacity(n);
        {
            let m = multibody_joints
                .get_multibody_mut(mb)
                .ok_or_else(|| SimError::Load("multibody missing".into()))?;
            // Fix the root before anything else (until the first forward kinematics the root
            // is a free joint and the arm would fall to the origin).
            m.forward_kinematics(bodies, true);
            for i in 0..n {
                let link = m
                    .link(link_ids[i + 1])
                    .ok_or_else(|| SimError::Load("multibody link missing".into()))?;
                dof_ids.push(link.assembly_id());
            }
            if m.ndofs() != n {
                return Err(SimError::Load(format!(
                    "multibody has {} degrees of freedom for {} joints",
                    m.ndofs(),
                    n
                )));
            }
            for i in 0..n {
                m.armature_mut()[dof_ids[i]] = cfg.armature_of(i);
                m.damping_mut()[dof_ids[i]] = robot.joints[i].damping;
                // At rest at the start: the breakaway value (see `set_joint_friction`).
                if let Some(&b) = trial.joint_stiction.get(i) {
                    m.frictions_mut()[dof_ids[i]] = b;
                }
            }
            let mut disp = vec![0.0; n];
            for i in 0..n {
                disp[dof_ids[i]] = q0[i];
            }
            m.apply_displacements(&disp);
            m.forward_kinematics(bodies, true);
            m.update_rigid_bodies(bodies, true);
        }
        Ok((link_ids, mb, dof_ids))
    }

    /// Build the cell with the arm where inverse kinematics puts the grasped part at
    /// `part_world` (world pose of the part frame) with the TRUE grasp of `trial`. The IK starts
    /// from `q_seed` when given, then from random configurations drawn from `rng`.
    pub fn at_part_pose(
        spec: &TaskSpec,
        models: &crate::scene::TaskAssets,
        trial: &TrialGeometry,
        part_world: &Isometry3<f64>,
        cfg: &SimConfig,
        rng: &mut crate::seed::Rng,
        q_seed: Option<&[f64]>,
    ) -> Result<Cell, SimError> {
        let sol = models
            .robot
            .config_for_part_pose(
                part_world,
                &trial.grasp_true,
                &IkOptions::default(),
                rng,
                q_seed,
            )
            .map_err(|e| SimError::StartIk {
                pose: format!("{:?}", crate::task::PoseSpec::from_isometry(part_world)),
                reason: e.to_string(),
            })?;
        Cell::new(
            spec,
            &models.robot,
            &models.fixed,
            &models.grasped,
            trial,
            &sol.q,
            cfg,
        )
    }

    /// Build the cell of a named start of the task (the start's part pose, IK with the true
    /// grasp, IK restarts from the `Ik` stream of `tree` at `[trial_index]`).
    pub fn at_start(
        spec: &TaskSpec,
        models: &crate::scene::TaskAssets,
        trial: &TrialGeometry,
        start: &str,
        cfg: &SimConfig,
        tree: &crate::seed::SeedTree,
        trial_index: u64,
    ) -> Result<Cell, SimError> {
        let s = spec.starts.get(start).ok_or_else(|| {
            SimError::Input(format!(
                "no start '{start}' in task '{}' (starts: {})",
                spec.name,
                spec.starts.keys().cloned().collect::<Vec<_>>().join(", ")
            ))
        })?;
        let mut rng = tree.rng(crate::seed::Purpose::Ik, &[trial_index]);
        Cell::at_part_pose(
            spec,
            models,
            trial,
            &s.pose.to_isometry(),
            cfg,
            &mut rng,
            None,
        )
    }

    /// Degrees of freedom n.
    pub fn dof(&self) -> usize {
        self.model.links.len() - 1
    }

    /// The state layout of this cell.
    pub fn layout(&self) -> StateLayout {
        StateLayout::new(self.dof())
    }

    /// Control period (s).
    pub fn dt(&self) -> f64 {
        self.model.dt
    }

    /// Physics step (s).
    pub fn physics_dt(&self) -> f64 {
        self.model.physics_dt
    }

    /// Physics steps per control period.
    pub fn substeps(&self) -> usize {
        self.model.substeps
    }

    /// Physics steps taken since the cell was built.
    pub fn physics_steps(&self) -> u64 {
        self.state.steps_done
    }

    /// Joint effort limits (N m).
    pub fn effort_limits(&self) -> &[f64] {
        &self.model.effort
    }

    /// The joint angles (rad) as measured.
    pub fn q(&self) -> &[f64] {
        &self.scratch.q
    }

    /// The joint velocities (rad/s) as measured.
    pub fn qd(&self) -> &[f64] {
        &self.scratch.qd
    }

    fn read_joints(&mut self) {
        let m = self.state.arm(self.model.mb);
        let v = m.generalized_velocity();
        for i in 0..self.scratch.q.len() {
            let link = m.link(self.model.link_ids[i + 1]).expect("link exists");
            self.scratch.q[i] = link.joint().coords()[3];
            self.scratch.qd[i] = v[self.model.dof_ids[i]];
        }
    }

    fn tip_pose(&self) -> Isometry3<f64> {
        iso(self.state.bodies[self.model.links[self.model.links.len() - 1]].position())
    }

    /// The believed pose of the grasped part (forward kinematics of q with the nominal grasp).
    pub fn part_pose_believed(&self) -> Isometry3<f64> {
        self.tip_pose() * self.model.part_in_body_nominal
    }

    /// The true pose of the grasped part (with the true grasp).
    pub fn part_pose_true(&self) -> Isometry3<f64> {
        self.tip_pose() * self.model.part_in_body_true
    }

    /// The three end-effector points as the robot believes them (world, m), point-major.
    pub fn believed_points(&self) -> [f64; 9] {
        let p = self.part_pose_believed();
        let mut out = [0.0; 9];
        for (k, e) in self.model.ee_points.iter().enumerate() {
            let w = p * Point3::from(*e);
            out[3 * k..3 * k + 3].copy_from_slice(&[w.x, w.y, w.z]);
        }
        out
    }

    /// The true distance to the goal: max over the three end-effector points of |true point -
    /// true goal point| (mm).
    pub fn true_distance_mm(&self) -> f64 {
        let p = self.part_pose_true();
        self.model
            .ee_points
            .iter()
            .zip(&self.model.goal_points)
            .map(|(e, g)| ((p * Point3::from(*e)).coords - g).norm())
            .fold(0.0, f64::max)
            * 1e3
    }

    /// Insertion depth (mm): goal depth minus the part's remaining distance to its true goal
    /// along the goal axis, clamped to [0, depth].
    pub fn depth_mm(&self) -> f64 {
        let rem = (self.part_pose_true().translation.vector - self.model.goal_origin)
            .dot(&self.model.goal_axis);
        (self.model.depth - rem).clamp(0.0, self.model.depth) * 1e3
    }

    /// Full insertion depth of the task (mm).
    pub fn goal_depth_mm(&self) -> f64 {
        self.model.depth * 1e3
    }

    /// Success threshold (mm).
    pub fn success_mm(&self) -> f64 {
        self.model.success_mm
    }

    /// Write the state x (layout [`StateLayout`]) into `x` and remember the points for the next
    /// finite difference. Call once per control step, before acting.
    pub fn observe(&mut self, x: &mut [f64]) {
        let l = self.layout();
        let n = self.dof();
        x[l.q()..l.q() + n].copy_from_slice(&self.scratch.q);
        x[l.qd()..l.qd() + n].copy_from_slice(&self.scratch.qd);
        let p = self.believed_points();
        x[l.points()..l.points() + 9].copy_from_slice(&p);
        let v = &mut x[l.point_vels()..l.point_vels() + 9];
        match self.state.prev_points {
            None => v.fill(0.0),
            Some(prev) => {
                for k in 0..9 {
                    v[k] = (p[k] - prev[k]) / self.model.dt;
                }
            }
        }
        self.state.prev_points = Some(p);
    }

    /// Largest geometric penetration (m) between the grasped part (true pose) and the fixed
    /// part's pieces, measured with parry on the CAD pieces (not rapier's contact distances),
    /// with the indices of the grasped and fixed piece; 0 when they do not touch.
    pub fn penetration(&self) -> (f64, usize, usize) {
        let part = pose(&self.part_pose_true());
        let mut best = (0.0, 0, 0);
        for (gi, g) in self.model.grasped_pieces.iter().enumerate() {
            let ga = g.shape.compute_aabb(&part);
            for (fi, f) in self.model.fixed_pieces.iter().enumerate() {
                if !ga.intersects(&self.model.fixed_aabbs[fi]) {
                    continue;
                }
                if let Ok(Some(c)) = query::contact(
                    &part,
                    g.shape.as_ref(),
                    &self.model.fixed_pose,
                    f.shape.as_ref(),
                    0.0,
                ) && -c.dist > best.0
                {
                    best = (-c.dist, gi, fi);
                }
            }
        }
        best
    }

    /// Track the largest penetration after every physics step (costs a query per step).
    pub fn set_penetration_tracking(&mut self, on: bool) {
        self.state.track_penetration = on;
        self.state.max_penetration = 0.0;
    }

    /// Largest penetration (m) seen since tracking was switched on.
    pub fn max_penetration(&self) -> f64 {
        self.state.max_penetration
    }

    /// Active contact points on the grasped part now.
    pub fn part_contacts(&self) -> usize {
        let mut count = 0;
        for &c in &self.model.part_colliders {
            for pair in self.state.narrow_phase.contact_pairs_with(c) {
                if let PairContacts::Rigid(r) = &pair.contacts {
                    count += r
                        .solver_manifolds()
                        .iter()
                        .map(|m| m.data.solver_contacts.len())
                        .sum::<usize>();
                }
            }
        }
        count
    }

    /// Gravity-compensation torques for the current configuration: tau = -sum J_v^T m g, J_v
    /// the Jacobian of each body's centre of mass, with the grasped part's mass m_p taken as
    /// (1 + e) m_p (e the trial's payload mass error): the term -e m_p J_p^T g at the part's
    /// centre of mass is added to the bodies' exact one.
    pub fn gravity_torques(&self, out: &mut [f64]) {
        out.fill(0.0);
        let m = self.state.arm(self.model.mb);
        for k in 1..self.model.links.len() {
            let mass = self.state.bodies[self.model.links[k]].mass();
            let j = m.body_jacobian(self.model.link_ids[k]);
            let f = self.model.gravity * mass;
            for (i, o) in out.iter_mut().enumerate() {
                let c = self.model.dof_ids[i];
                *o -= j[(0, c)] * f.x + j[(1, c)] * f.y + j[(2, c)] * f.z;
            }
        }
        if self.model.payload_mass_error != 0.0 && self.model.part_mass > 0.0 {
            let k = self.model.links.len() - 1;
            let tip = &self.state.bodies[self.model.links[k]];
            let r = tip.position() * self.model.part_com_in_body - tip.center_of_mass();
            let j = m.body_jacobian(self.model.link_ids[k]);
            let f = self.model.gravity * (self.model.payload_mass_error * self.model.part_mass);
            for (i, o) in out.iter_mut().enumerate() {
                let c = self.model.dof_ids[i];
                let w = DVec3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
                let v = DVec3::new(j[(0, c)], j[(1, c)], j[(2, c)]) + w.cross(r);
                *o -= v.dot(f);
            }
        }
    }

    /// The grasped part's mass (kg) and the factor 1 + e on it in the gravity compensation.
    pub fn payload_mass(&self) -> (f64, f64) {
        (self.model.part_mass, 1.0 + self.model.payload_mass_error)
    }

    /// Each joint's Coulomb and breakaway friction (N m); empty without joint friction.
    pub fn joint_friction(&self) -> (&[f64], &[f64]) {
        (&self.model.joint_friction, &self.model.joint_stiction)
    }

    /// Set each joint's dry friction bound for the next physics step: its breakaway value
    /// while it is at rest (|qd| below [`JOINT_REST_VELOCITY`]), its Coulomb value while it
    /// moves. rapier solves the friction implicitly, as a velocity constraint towards qd = 0
    /// whose impulse is bounded by the friction times the step (MuJoCo's `frictionloss`), so
    /// it holds a joint exactly at rest below the bound and never reverses a moving one,
    /// whatever the joint's inertia.
    fn set_joint_friction(&mut self) {
        let m = self.state.arm_mut(self.model.mb);
        for i in 0..self.model.joint_friction.len() {
            let bound = if self.scratch.qd[i].abs() < JOINT_REST_VELOCITY {
                self.model.joint_stiction[i]
            } else {
                self.model.joint_friction[i]
            };
            m.frictions_mut()[self.model.dof_ids[i]] = bound;
        }
    }

    /// The joint-space mass matrix M = sum_b J_b^T diag(m_b, I_b) J_b (row-major n x n, kg m^2),
    /// from rapier's body Jacobians (at each body's centre of mass), without armature.
    pub fn mass_matrix(&self) -> Vec<f64> {
        let n = self.dof();
        let mut out = vec![0.0; n * n];
        let m = self.state.arm(self.model.mb);
        for k in 1..self.model.links.len() {
            let rb = &self.state.bodies[self.model.links[k]];
            let mass = rb.mass();
            let inertia = rb.mass_properties().effective_angular_inertia();
            let j = m.body_jacobian(self.model.link_ids[k]);
            for a in 0..n {
                let ca = self.model.dof_ids[a];
                let wa = DVec3::new(j[(3, ca)], j[(4, ca)], j[(5, ca)]);
                let iwa = inertia * wa;
                for b in 0..n {
                    let cb = self.model.dof_ids[b];
                    let lin = (0..3).map(|r| j[(r, ca)] * j[(r, cb)]).sum::<f64>() * mass;
                    let wb = DVec3::new(j[(3, cb)], j[(4, cb)], j[(5, cb)]);
                    out[a * n + b] += lin + iwa.dot(wb);
                }
            }
        }
        out
    }

    /// Armature and viscous damping per joint as the multibody holds them.
    pub fn armature_damping(&self) -> (Vec<f64>, Vec<f64>) {
        let m = self.state.arm(self.model.mb);
        (
            self.model
                .dof_ids
                .iter()
                .map(|&c| m.armature()[c])
                .collect(),
            self.model.dof_ids.iter().map(|&c| m.damping()[c]).collect(),
        )
    }

    fn check_torques(&self, torques: &[f64]) -> Result<(), SimError> {
        if torques.len() != self.dof() {
            return Err(SimError::TorqueLength {
                got: torques.len(),
                expected: self.dof(),
            });
        }
        for (i, &v) in torques.iter().enumerate() {
            if !v.is_finite() {
                return Err(SimError::NonFiniteTorque {
                    joint: self.model.joint_names[i].clone(),
                    index: i,
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// One physics step with the commanded torques in `self.scratch.tau_cmd`: add gravity
    /// compensation, clamp to the effort limits, apply as body torques, step, read joints.
    fn physics_step(&mut self) -> Result<bool, SimError> {
        let n = self.dof();
        if self.model.gravity_compensation {
            let mut g = std::mem::take(&mut self.scratch.tau);
            self.gravity_torques(&mut g);
            self.scratch.tau = g;
        } else {
            self.scratch.tau.fill(0.0);
        }
        // The effort limit bounds the commanded (motor) torque; the gravity-compensation term
        // is added on top, as the PR2-like arm's passive counterbalance carries its own weight
        // (its shoulder's gravity load exceeds the 30 N m motor limit when stretched out).
        let mut saturated = false;
        for i in 0..n {
            let t = self.scratch.tau_cmd[i];
            let e = self.model.effort[i];
            let c = t.clamp(-e, e);
            saturated |= c != t;
            self.scratch.tau[i] += c;
        }
        self.gate_limits();
        if !self.model.joint_friction.is_empty() {
            self.set_joint_friction();
        }
        for &h in &self.model.links {
            self.state.bodies[h].reset_torques(false);
        }
        for i in 0..n {
            let child = self.model.links[i + 1];
            let a = self.state.bodies[child].rotation() * self.model.axes[i];
            let t = a * self.scratch.tau[i];
            self.state.bodies[child].add_torque(t, false);
            if i > 0 {
                self.state.bodies[self.model.links[i]].add_torque(-t, false);
            }
        }
        self.scratch.pipeline.0.step(
            self.model.gravity,
            &self.model.params,
            &mut self.state.islands,
            &mut self.state.broad_phase,
            &mut self.state.narrow_phase,
            &mut self.state.bodies,
            &mut self.state.colliders,
            &mut self.state.impulse_joints,
            &mut self.state.multibody_joints,
            &mut self.state.soft,
            &mut self.state.ccd,
            &(),
            &(),
        );
        self.state.steps_done += 1;
        self.read_joints();
        if let Some(i) =
            (0..n).find(|&i| !(self.scratch.q[i].is_finite() && self.scratch.qd[i].is_finite()))
        {
            return Err(SimError::Diverged {
                step: self.state.steps_done,
                what: format!("joint '{}'", self.model.joint_names[i]),
            });
        }
        if self.state.track_penetration {
            let d = self.penetration().0;
            if d > self.state.max_penetration {
                self.state.max_penetration = d;
            }
        }
        Ok(saturated)
    }

    /// Hand each joint limit to rapier only while the joint is near it.
    ///
    /// rapier builds a limit constraint for every limited joint at every step, each with an
    /// M^-1 solve, and solves it with impulse bounds [0, 0] while the joint is inside its range:
    /// a cost on every step for no effect (`docs/decisions.md`, "Joint limits handed to rapier
    /// only near them"). Such a constraint applies exactly zero impulse, so dropping it while
    /// the joint is more than [`LIMIT_GATE_MARGIN`] plus two steps of its velocity from both
    /// ends changes nothing; it is back before the joint can reach the limit, and rapier then
    /// enforces it as usual.
    fn gate_limits(&mut self) {
        let m = self.state.arm_mut(self.model.mb);
        for (i, limits) in self.model.limits.iter().enumerate() {
            let Some([lo, hi]) = *limits else {
                continue;
            };
            let margin = LIMIT_GATE_MARGIN + 2.0 * self.scratch.qd[i].abs() * self.model.physics_dt;
            let q = self.scratch.q[i];
            let near = !(q > lo + margin && q < hi - margin);
            let axes = &mut m
                .link_mut(self.model.link_ids[i + 1])
                .expect("link exists")
                .joint
                .data
                .limit_axes;
            if axes.contains(JointAxesMask::ANG_X) != near {
                axes.set(JointAxesMask::ANG_X, near);
            }
        }
    }

    /// Hold joint torques `torques` (N m) for one control period (dt / physics_dt physics
    /// steps), clamped to the effort limits and re-applied every physics step, plus gravity
    /// compensation (when on) recomputed every physics step. NaN or infinite torques are rejected before anything moves.
    pub fn step(&mut self, torques: &[f64]) -> Result<StepInfo, SimError> {
        self.check_torques(torques)?;
        self.scratch.tau_cmd.copy_from_slice(torques);
        let mut info = StepInfo::default();
        for _ in 0..self.model.substeps {
            self.counted_physics_step(&mut info)?;
        }
        Ok(info)
    }

    /// One physics step, counted in `info` with its saturation and contacts.
    fn counted_physics_step(&mut self, info: &mut StepInfo) -> Result<(), SimError> {
        info.saturated |= self.physics_step()?;
        info.contacts = info.contacts.max(self.part_contacts());
        info.physics_steps += 1;
        Ok(())
    }

    /// [`Cell::step`] under `servo`: at every physics step of control step `s` the joint
    /// torques are `torques` plus the servo's, the servo reading each joint angle through
    /// `read` (joint, true angle) -> read angle.
    pub fn step_servoed(
        &mut self,
        torques: &[f64],
        servo: &crate::control::JointServo,
        s: usize,
        read: &dyn Fn(usize, f64) -> f64,
    ) -> Result<StepInfo, SimError> {
        self.check_torques(torques)?;
        let n = self.dof();
        if !servo.fits(n, s) {
            return Err(SimError::Input(servo.misfit(n, s)));
        }
        let mut info = StepInfo::default();
        for k in 0..self.model.substeps {
            let f = k as f64 / self.model.substeps as f64;
            for i in 0..n {
                let q = read(i, self.scratch.q[i]);
                self.scratch.tau_cmd[i] = torques[i] + servo.torque(s, f, i, q, self.scratch.qd[i]);
            }
            self.check_torques(&self.scratch.tau_cmd)?;
            self.counted_physics_step(&mut info)?;
        }
        Ok(info)
    }

    /// Run `physics_steps` physics steps with an inner-loop controller: before each step `f`
    /// sees the joint state and the believed part frame with its Jacobian and writes the joint
    /// torques (N m; gravity compensation is added on top when on), as a 1 kHz joint or
    /// Cartesian tracker would.
    pub fn step_with_inner(
        &mut self,
        physics_steps: usize,
        f: &mut dyn FnMut(&InnerView<'_>, &mut [f64]),
    ) -> Result<StepInfo, SimError> {
        let mut info = StepInfo::default();
        let mut cmd = std::mem::take(&mut self.scratch.inner_cmd);
        let mut result = Ok(());
        for s in 0..physics_steps {
            self.part_jacobian_into();
            let view = InnerView {
                step: s,
                time: self.state.steps_done as f64 * self.model.physics_dt,
                q: &self.scratch.q,
                qd: &self.scratch.qd,
                part_pose: self.part_pose_believed(),
                part_jacobian: &self.scratch.jac,
            };
            f(&view, &mut cmd);
            if let Err(e) = self.check_torques(&cmd) {
                result = Err(e);
                break;
            }
            self.scratch.tau_cmd.copy_from_slice(&cmd);
            if let Err(e) = self.counted_physics_step(&mut info) {
                result = Err(e);
                break;
            }
        }
        self.scratch.inner_cmd = cmd;
        result.map(|_| info)
    }

    /// Fill `self.scratch.jac` with the Jacobian of the believed part frame (see [`InnerView`]).
    fn part_jacobian_into(&mut self) {
        let n = self.dof();
        let m = self.state.arm(self.model.mb);
        let last = self.model.links.len() - 1;
        let j = m.body_jacobian(self.model.link_ids[last]);
        let com = nv(self.state.bodies[self.model.links[last]].center_of_mass());
        let r = self.part_pose_believed().translation.vector - com;
        for i in 0..n {
            let c = self.model.dof_ids[i];
            let w = Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
            let v = Vector3::new(j[(0, c)], j[(1, c)], j[(2, c)]) + w.cross(&r);
            for k in 0..3 {
                self.scratch.jac[k * n + i] = v[k];
                self.scratch.jac[(3 + k) * n + i] = w[k];
            }
        }
    }

    /// Set joint angles and velocities directly (teleport), then forward kinematics.
    pub fn set_state(&mut self, q: &[f64], qd: &[f64]) -> Result<(), SimError> {
        let n = self.dof();
        if q.len() != n || qd.len() != n || q.iter().chain(qd).any(|v| !v.is_finite()) {
            return Err(SimError::BadConfiguration {
                reason: format!("set_state needs {n} finite angles and velocities"),
            });
        }
        // The multibody set and the bodies are borrowed apart (the kinematics write both).
        let m = self
            .state
            .multibody_joints
            .get_multibody_mut(self.model.mb)
            .expect("the arm's multibody exists");
        let mut disp = vec![0.0; n];
        for i in 0..n {
            disp[self.model.dof_ids[i]] = q[i] - self.scratch.q[i];
        }
        m.apply_displacements(&disp);
        {
            let mut v = m.generalized_velocity_mut();
            for i in 0..n {
                v[self.model.dof_ids[i]] = qd[i];
            }
        }
        m.forward_kinematics(&self.state.bodies, false);
        m.update_rigid_bodies(&mut self.state.bodies, true);
        self.read_joints();
        self.state.prev_points = None;
        Ok(())
    }

    /// Forget the previous points, so the next observation has zero point velocities (the
    /// start of a rollout).
    pub fn reset_observation(&mut self) {
        self.state.prev_points = None;
    }

    /// A hash of the full dynamic state (every body pose and joint velocity, by bits), to
    /// compare runs for bit-identity.
    pub fn state_hash(&self) -> u64 {
        let mut h = crate::task::FNV_OFFSET;
        for &b in &self.model.links {
            let p = self.state.bodies[b].position();
            for v in [
                p.translation.x,
                p.translation.y,
                p.translation.z,
                p.rotation.x,
                p.rotation.y,
                p.rotation.z,
                p.rotation.w,
            ] {
                h = crate::task::fnv1a64(&v.to_bits().to_le_bytes(), h);
            }
        }
        for v in &self.scratch.qd {
            h = crate::task::fnv1a64(&v.to_bits().to_le_bytes(), h);
        }
        h
    }
}

/// The rotation error vector (axis * angle, world frame) taking `from` to `to`.
pub fn rotation_error(from: &UnitQuaternion<f64>, to: &UnitQuaternion<f64>) -> Vector3<f64> {
    (to * from.inverse()).scaled_axis()
}
