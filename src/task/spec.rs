//! The task file: what an assembly task is, field by field (see `tasks/README.md`).
//!
//! All lengths are metres and all angles radians inside the file, except the fields whose
//! names end in `_mm` or `_deg` (estimation noise and the success threshold, which an operator
//! thinks of in millimetres and degrees). Poses are `{ xyz = [x, y, z], rpy = [roll, pitch, yaw] }`
//! and are converted once, on load, to [`nalgebra::Isometry3`].

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The task-file format this build reads and writes.
pub const TASK_FORMAT: u32 = 1;

/// A rigid pose: position in metres, orientation as roll-pitch-yaw in radians
/// (extrinsic X, then Y, then Z, as in URDF).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Position (m).
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (rad). Default: no rotation.
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl PoseSpec {
    /// The identity pose.
    pub const IDENTITY: PoseSpec = PoseSpec {
        xyz: [0.0; 3],
        rpy: [0.0; 3],
    };

    /// The pose as an isometry.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]),
        )
    }

    /// The pose of an isometry (inverse of [`PoseSpec::to_isometry`] up to angle wrapping).
    pub fn from_isometry(iso: &Isometry3<f64>) -> PoseSpec {
        let (r, p, y) = iso.rotation.euler_angles();
        let t = iso.translation.vector;
        PoseSpec {
            xyz: [t.x, t.y, t.z],
            rpy: [r, p, y],
        }
    }

    /// True when every number is finite.
    pub fn is_finite(&self) -> bool {
        self.xyz
            .iter()
            .chain(self.rpy.iter())
            .all(|v| v.is_finite())
    }
}

/// The length unit a CAD file is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    /// Millimetres (the usual CAD export). Default.
    #[default]
    Mm,
    /// Centimetres.
    Cm,
    /// Metres.
    M,
    /// Inches.
    In,
}

impl LengthUnit {
    /// Metres per unit.
    pub fn to_metres(self) -> f64 {
        match self {
            LengthUnit::Mm => 1e-3,
            LengthUnit::Cm => 1e-2,
            LengthUnit::M => 1.0,
            LengthUnit::In => 0.0254,
        }
    }

    /// Parse `mm`, `cm`, `m` or `in`.
    pub fn parse(s: &str) -> Option<LengthUnit> {
        match s {
            "mm" => Some(LengthUnit::Mm),
            "cm" => Some(LengthUnit::Cm),
            "m" => Some(LengthUnit::M),
            "in" => Some(LengthUnit::In),
            _ => None,
        }
    }

    /// The unit's short name.
    pub fn name(self) -> &'static str {
        match self {
            LengthUnit::Mm => "mm",
            LengthUnit::Cm => "cm",
            LengthUnit::M => "m",
            LengthUnit::In => "in",
        }
    }
}

/// How a part's mesh becomes collision geometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionKind {
    /// One convex hull of the whole mesh (only for convex parts: a peg, a shaft).
    ConvexHull,
    /// One convex hull per OBJ object or group: exact for parts modelled as convex pieces.
    ConvexPieces,
    /// Approximate convex decomposition (parry's VHACD) at `decompose_resolution`.
    Decompose,
    /// The triangle mesh itself (fixed parts only; slower and leakier in the physics).
    Trimesh,
}

impl CollisionKind {
    /// Parse the snake_case name.
    pub fn parse(s: &str) -> Option<CollisionKind> {
        match s {
            "convex_hull" => Some(CollisionKind::ConvexHull),
            "convex_pieces" => Some(CollisionKind::ConvexPieces),
            "decompose" => Some(CollisionKind::Decompose),
            "trimesh" => Some(CollisionKind::Trimesh),
            _ => None,
        }
    }

    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            CollisionKind::ConvexHull => "convex_hull",
            CollisionKind::ConvexPieces => "convex_pieces",
            CollisionKind::Decompose => "decompose",
            CollisionKind::Trimesh => "trimesh",
        }
    }
}

fn default_resolution() -> u32 {
    64
}

/// Where a part's mesh comes from and how it becomes collision geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshSpec {
    /// Mesh file (STL or OBJ), relative to the task file.
    pub mesh: PathBuf,
    /// Unit the mesh is written in.
    pub unit: LengthUnit,
    /// Collision approximation.
    pub collision: CollisionKind,
    /// VHACD voxel resolution for `collision = "decompose"` (default 64).
    pub decompose_resolution: u32,
}

/// The robot: which URDF and which serial chain of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// URDF file, relative to the task file.
    pub urdf: PathBuf,
    /// The chain's base link (its frame is the world frame).
    pub base_link: String,
    /// The chain's tip link (the palm that holds the grasped part).
    pub tip_link: String,
    /// `package://NAME/...` search paths: NAME = directory (relative to the task file).
    #[serde(default)]
    pub packages: BTreeMap<String, PathBuf>,
}

/// Declares a part spec: a name and the mesh fields every part has (with `mesh_spec`), then
/// the part's own fields. A macro because serde's `deny_unknown_fields`, which turns a
/// misspelt key into an error naming it, cannot be combined with a flattened `MeshSpec`.
macro_rules! part_spec {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $field:ident: $ty:ty,)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// A short name ("block", "peg").
            pub name: String,
            /// Mesh file (STL or OBJ), relative to the task file.
            pub mesh: PathBuf,
            /// Unit of the mesh file. Default `mm`.
            #[serde(default)]
            pub unit: LengthUnit,
            /// Collision approximation (`trimesh` only for the fixed part: a moving one needs
            /// convex pieces).
            pub collision: CollisionKind,
            /// VHACD resolution for `decompose` (default 64).
            #[serde(default = "default_resolution")]
            pub decompose_resolution: u32,
            $($(#[$fdoc])* pub $field: $ty,)*
        }

        impl $name {
            /// The mesh part of the spec.
            pub fn mesh_spec(&self) -> MeshSpec {
                MeshSpec {
                    mesh: self.mesh.clone(),
                    unit: self.unit,
                    collision: self.collision,
                    decompose_resolution: self.decompose_resolution,
                }
            }
        }
    };
}

part_spec! {
    /// The part mounted on the table.
    FixedPartSpec {
        /// True pose of the part's mesh frame in the world (robot base) frame.
        pose: PoseSpec,
    }
}

part_spec! {
    /// The part held in the robot's hand.
    GraspedPartSpec {
        /// Nominal pose of the part's mesh frame in the tip link frame.
        grasp: PoseSpec,
        /// The three end-effector points in the part's mesh frame (m); the state and the cost
        /// use them.
        ee_points: [[f64; 3]; 3],
    }
}

/// The assembled state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// Pose of the grasped part's mesh frame relative to the fixed part's mesh frame when
    /// assembled.
    pub pose: PoseSpec,
    /// Direction in which the assembled part comes out, in the fixed part's frame (unit after
    /// normalisation). Default +z. The planner tries it first when it searches for a disassembly
    /// motion, and the insertion depth is measured along it.
    #[serde(default = "default_axis")]
    pub axis: [f64; 3],
    /// Full insertion depth along `axis` (m): how far the part travels from first engagement to
    /// the goal. Reported depth is this minus the part's remaining distance along the axis.
    pub depth: f64,
}

fn default_axis() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// A named start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// What the start is ("held above the hole").
    #[serde(default)]
    pub description: String,
    /// Pose of the grasped part's mesh frame in the world at t = 0.
    pub pose: PoseSpec,
}

fn default_table_z() -> f64 {
    0.0
}
fn default_table_half() -> [f64; 2] {
    [0.6, 0.8]
}
fn default_table_center() -> [f64; 2] {
    [0.6, 0.0]
}

/// The table the fixed part stands on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableSpec {
    /// Height of the table plane in the world (m). Default 0.
    #[serde(default = "default_table_z")]
    pub z: f64,
    /// Centre of the table top in the world x-y plane (m). Default [0.6, 0].
    #[serde(default = "default_table_center")]
    pub center: [f64; 2],
    /// Half extents of the table top in x and y (m). Default [0.6, 0.8].
    #[serde(default = "default_table_half")]
    pub half_extents: [f64; 2],
}

impl Default for TableSpec {
    fn default() -> Self {
        TableSpec {
            z: default_table_z(),
            center: default_table_center(),
            half_extents: default_table_half(),
        }
    }
}

fn d_t_traj() -> usize {
    80
}
fn d_t_final() -> usize {
    20
}
fn d_dt() -> f64 {
    0.05
}
fn d_physics_dt() -> f64 {
    0.001
}

/// The horizon T = T_traj + T_final in control steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HorizonSpec {
    /// Reference points along the plan (steps). Default 80.
    #[serde(default = "d_t_traj")]
    pub t_traj: usize,
    /// Reference points on the goal after the plan (steps). Default 20.
    #[serde(default = "d_t_final")]
    pub t_final: usize,
    /// Control period: torques are held this long (s). Default 0.05 (20 Hz).
    #[serde(default = "d_dt")]
    pub dt: f64,
    /// Physics step (s). Default 0.001 (1 kHz).
    #[serde(default = "d_physics_dt")]
    pub physics_dt: f64,
}

impl Default for HorizonSpec {
    fn default() -> Self {
        HorizonSpec {
            t_traj: d_t_traj(),
            t_final: d_t_final(),
            dt: d_dt(),
            physics_dt: d_physics_dt(),
        }
    }
}

impl HorizonSpec {
    /// T = T_traj + T_final.
    pub fn steps(&self) -> usize {
        self.t_traj + self.t_final
    }

    /// Physics steps per control period, dt / physics_dt rounded (a valid task makes it whole).
    pub fn substeps(&self) -> usize {
        (self.dt / self.physics_dt).round().max(1.0) as usize
    }
}

fn d_kp() -> f64 {
    50.0
}
fn d_kd() -> f64 {
    9.0
}

/// The PD warm start u = G [Kp (q* - q) + Kd (qd* - qd)].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Proportional gain (1/s^2 after G). Default 50.
    #[serde(default = "d_kp")]
    pub kp: f64,
    /// Derivative gain (1/s after G). Default 9.
    #[serde(default = "d_kd")]
    pub kd: f64,
    /// Diagonal of G (kg m^2 per joint). Default: from the arm's link inertias.
    #[serde(default)]
    pub g: Option<Vec<f64>>,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        ControllerSpec {
            kp: d_kp(),
            kd: d_kd(),
            g: None,
        }
    }
}

/// What the robot does not know exactly, drawn per trial: the error of the fixed part's
/// estimated pose, the true grasp against the nominal one, and the cell's systematic errors
/// (the taught goal, the payload mass the gravity compensation uses, joint friction). Every
/// rollout and every execution of a trial sees the same draw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseSpec {
    /// Fixed-part position estimate, per axis (mm). Default 2.
    pub fixed_pos_mm: f64,
    /// Fixed-part orientation estimate, per axis (deg). Default 1.
    pub fixed_rot_deg: f64,
    /// True grasp position against nominal, per axis (mm). Default 0.5.
    pub grasp_pos_mm: f64,
    /// True grasp orientation against nominal, per axis (deg). Default 1.
    pub grasp_rot_deg: f64,
    /// The taught goal's position against the true goal, per world axis (mm). Default 0.1,
    /// chosen: the part's play inside the fit while it is taught plus the arm's repeatability.
    pub taught_pos_mm: f64,
    /// The grasped part's mass as the gravity compensation knows it, relative standard
    /// deviation (1). Default 0.2, chosen: the density uncertainty of a printed part's infill.
    pub payload_mass_frac: f64,
    /// Coulomb friction of each joint as a fraction of its torque scale (the largest effort
    /// limit shared out by the joints' inertias), each joint's drawn uniformly within +-50%
    /// (1). Default 0.01, chosen: about 1% of a motor's rated torque.
    pub joint_friction_frac: f64,
    /// Breakaway (static) friction of each joint as a fraction of its torque scale, drawn like
    /// `joint_friction_frac` and at least a joint's drawn Coulomb value (1). Default 0.015,
    /// chosen: 1.5 times the Coulomb value. Must be at least `joint_friction_frac`.
    pub joint_stiction_frac: f64,
}

impl NoiseSpec {
    /// No estimation error, no grasp slip and no systematic error of the cell: every estimate
    /// is the truth and the cell is ideal.
    pub fn none() -> NoiseSpec {
        NoiseSpec {
            fixed_pos_mm: 0.0,
            fixed_rot_deg: 0.0,
            grasp_pos_mm: 0.0,
            grasp_rot_deg: 0.0,
            taught_pos_mm: 0.0,
            payload_mass_frac: 0.0,
            joint_friction_frac: 0.0,
            joint_stiction_frac: 0.0,
        }
    }

    /// True when the pose estimates are exact: the fixed part's estimate and the grasp are
    /// the truth (the cell's systematic errors may still be present).
    pub fn poses_exact(&self) -> bool {
        self.fixed_pos_mm == 0.0
            && self.fixed_rot_deg == 0.0
            && self.grasp_pos_mm == 0.0
            && self.grasp_rot_deg == 0.0
    }

    /// True when the cell has no systematic error (taught goal, payload mass, joint friction).
    pub fn cell_exact(&self) -> bool {
        self.taught_pos_mm == 0.0
            && self.payload_mass_frac == 0.0
            && self.joint_friction_frac == 0.0
            && self.joint_stiction_frac == 0.0
    }
}

impl Default for NoiseSpec {
    fn default() -> Self {
        NoiseSpec {
            fixed_pos_mm: 2.0,
            fixed_rot_deg: 1.0,
            grasp_pos_mm: 0.5,
            grasp_rot_deg: 1.0,
            taught_pos_mm: 0.1,
            payload_mass_frac: 0.2,
            joint_friction_frac: 0.01,
            joint_stiction_frac: 0.015,
        }
    }
}

fn d_success() -> f64 {
    2.0
}

/// A whole task file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Task-file format version (this build reads 1).
    pub format: u32,
    /// Task name (`peg`).
    pub name: String,
    /// One line for `fitbench tasks`.
    #[serde(default)]
    pub description: String,
    /// The robot.
    pub robot: RobotSpec,
    /// The part on the table.
    pub fixed: FixedPartSpec,
    /// The part in the hand.
    pub grasped: GraspedPartSpec,
    /// The assembled state.
    pub goal: GoalSpec,
    /// Named starts (at least `easy` and `hard`).
    pub starts: BTreeMap<String, StartSpec>,
    /// The table.
    #[serde(default)]
    pub table: TableSpec,
    /// The horizon.
    #[serde(default)]
    pub horizon: HorizonSpec,
    /// The PD warm start.
    #[serde(default)]
    pub controller: ControllerSpec,
    /// Estimation noise and the cell's systematic errors.
    #[serde(default)]
    pub noise: NoiseSpec,
    /// Success: grasped part within this distance of its true goal at t = T (mm). Default 2.
    #[serde(default = "d_success")]
    pub success_mm: f64,
    /// Clearance the parts were designed with (diametral, mm), for reports. Optional.
    #[serde(default)]
    pub clearance_mm: Option<f64>,
    /// Simulation settings (`[sim]`), read by the simulation stage.
    #[serde(default)]
    pub sim: Option<toml::Table>,
    /// Planning settings (`[plan]`), read by the planning stage.
    #[serde(default)]
    pub plan: Option<toml::Table>,
    /// Policy-search settings (`[gps]`), read by the policy-search stage.
    #[serde(default)]
    pub gps: Option<toml::Table>,
    /// Network settings (`[nn]`), read by the network stage.
    #[serde(default)]
    pub nn: Option<toml::Table>,
}

impl TaskSpec {
    /// The goal pose of the grasped part in the world, given the fixed part's world pose.
    pub fn goal_in_world(&self, fixed_pose: &Isometry3<f64>) -> Isometry3<f64> {
        fixed_pose * self.goal.pose.to_isometry()
    }

    /// The end-effector points as vectors in the part frame.
    pub fn ee_points(&self) -> [Vector3<f64>; 3] {
        self.grasped
            .ee_points
            .map(|p| Vector3::new(p[0], p[1], p[2]))
    }
}
