//! The robot: a URDF's serial chain as an immutable [`RobotModel`], with forward kinematics,
//! Jacobians and inverse kinematics on nalgebra.
//!
//! * [`RobotModel::from_urdf_str`] / [`RobotModel::from_urdf_file`] load the chain between a
//!   base and a tip link ([`guess_chain`] proposes them), merging fixed links and side branches
//!   into the moving bodies; [`PackageResolver`] maps `package://` mesh paths.
//! * [`RobotModel::forward`], [`RobotModel::jacobian`], [`RobotModel::point_jacobian`] are
//!   allocation-free; [`RobotModel::ik`] / [`RobotModel::ik_all`] solve inverse kinematics
//!   with seeded restarts.
//! * [`DEFAULT_ROBOT_URDF`] is fitbench's default 7-DoF arm (PR2 right-arm kinematics).

mod error;
mod kinematics;
mod model;
mod urdf;

pub use error::{RobotError, RobotWarning};
pub use kinematics::{IkOptions, IkSolution};
pub use model::*;
pub use urdf::{PackageResolver, guess_chain};

/// The default arm's URDF text (`tasks/robots/fitarm.urdf`), primitives only (no meshes).
pub const DEFAULT_ROBOT_URDF: &str = include_str!("../../tasks/robots/fitarm.urdf");
/// The default arm's base link.
pub const DEFAULT_BASE_LINK: &str = "base";
/// The default arm's tip link (the palm that holds the part).
pub const DEFAULT_TIP_LINK: &str = "palm";

/// The default arm as a model (`tasks/robots/fitarm.urdf`, chain `base` → `palm`).
pub fn default_robot() -> Result<RobotModel, RobotError> {
    let (model, _) = RobotModel::from_urdf_str(
        DEFAULT_ROBOT_URDF,
        "tasks/robots/fitarm.urdf",
        DEFAULT_BASE_LINK,
        DEFAULT_TIP_LINK,
        &|f| Err(format!("the default robot has no meshes (asked for {f})")),
    )?;
    Ok(model)
}
