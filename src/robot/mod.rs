//! The robot: a URDF's serial chain as an immutable [`RobotModel`], with forward kinematics,
//! Jacobians and inverse kinematics on nalgebra.

mod model;

pub use model::*;
