//! The robot model: an immutable serial chain with its bodies' inertia and collision geometry.
//!
//! The chain runs from the base link (whose frame is the world frame) to the tip link. Links
//! joined by fixed joints, and side branches hanging off the chain (gripper fingers, with
//! their joints held at zero), are merged into the body of the actuated joint that moves them,
//! so body `i + 1` is everything joint `i` moves relative to body `i`, and body 0 is the static
//! base.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};

/// The kind of an actuated joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    /// Rotation about the axis within [lower, upper] (rad).
    Revolute,
    /// Rotation about the axis without limits (lower = -inf, upper = +inf).
    Continuous,
    /// Translation along the axis within [lower, upper] (m).
    Prismatic,
}

impl JointKind {
    /// The URDF name of the kind.
    pub fn name(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }
}

/// One actuated joint of the chain.
#[derive(Debug, Clone)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Transform from the parent body's frame to the joint frame at q = 0 (accumulates any
    /// fixed joints between the previous actuated joint and this one).
    pub origin: Isometry3<f64>,
    /// Joint axis in the joint frame (unit).
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit (rad or m; -inf for continuous joints).
    pub lower: f64,
    /// Upper position limit (rad or m; +inf for continuous joints).
    pub upper: f64,
    /// Effort limit (N m or N); torques are clamped to +-effort.
    pub effort: f64,
    /// Velocity limit (rad/s or m/s).
    pub velocity: f64,
    /// Viscous damping from the URDF `<dynamics damping>` (N m s/rad), 0 if absent.
    pub damping: f64,
    /// Coulomb friction from the URDF `<dynamics friction>` (N m), 0 if absent.
    pub friction: f64,
}

/// Mass properties of a body, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the body frame (m).
    pub com: Point3<f64>,
    /// Inertia tensor about the centre of mass, in body-frame axes (kg m^2), symmetric.
    pub inertia: Matrix3<f64>,
}

/// A triangle mesh used as collision geometry of a link (already scaled, metres, link frame
/// of the `<collision>` origin).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkMesh {
    /// Where it was loaded from (for messages).
    pub source: String,
    /// Vertices (m).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// A collision primitive or mesh.
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// A box with these half extents (m).
    Box {
        /// Half extents along x, y, z (m).
        half_extents: Vector3<f64>,
    },
    /// A cylinder along the local z axis (as in URDF).
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Full length (m).
        length: f64,
    },
    /// A sphere.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// A capsule along the local z axis.
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Length of the cylindrical part (m).
        length: f64,
    },
    /// A triangle mesh (use its convex hull for collision).
    Mesh(Arc<LinkMesh>),
}

/// One collision element of a body.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionGeom {
    /// The URDF link this came from.
    pub link: String,
    /// Pose of the geometry in the body frame.
    pub origin: Isometry3<f64>,
    /// The shape.
    pub geometry: Geometry,
}

/// A rigid body of the chain: the links one actuated joint moves, merged.
#[derive(Debug, Clone)]
pub struct Body {
    /// The URDF link whose frame is the body frame (the child link of the joint).
    pub name: String,
    /// Every URDF link merged into this body.
    pub links: Vec<String>,
    /// Combined mass properties (None only for the static base when it has no inertial).
    pub inertial: Option<Inertial>,
    /// Collision geometry in the body frame.
    pub collisions: Vec<CollisionGeom>,
}

/// An immutable robot model: the serial chain between two links of a URDF.
#[derive(Debug, Clone)]
pub struct RobotModel {
    /// The URDF robot name.
    pub name: String,
    /// The base link (world frame).
    pub base_link: String,
    /// The tip link (holds the grasped part).
    pub tip_link: String,
    /// Actuated joints from base to tip; `joints.len()` is the number of degrees of freedom.
    pub joints: Vec<Joint>,
    /// Bodies: `bodies[0]` is the static base, `bodies[i + 1]` is moved by `joints[i]`.
    pub bodies: Vec<Body>,
    /// Transform from the last body's frame to the tip link frame (fixed joints after the last
    /// actuated joint).
    pub tip_offset: Isometry3<f64>,
    /// Pairs of bodies (indices into `bodies`) whose collisions are ignored: neighbours, and
    /// any listed as disabled (SRDF style).
    pub disabled_collisions: Vec<(usize, usize)>,
}
