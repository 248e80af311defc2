//! The layout of the state vector x: the one place that says where each quantity sits.

/// Offsets of the parts of the state x = [q (n), qd (n), p (9), pd (9)].
///
/// * `q`: joint angles (rad), `qd`: joint velocities (rad/s), both as measured;
/// * `p`: the three end-effector points of the grasped part (m, world frame) as the robot
///   believes them: forward kinematics of the measured q with the *nominal* grasp;
/// * `pd`: their velocities (m/s), finite differences over one control period,
///   (p_t - p_{t-1}) / dt, and 0 at t = 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StateLayout {
    /// Degrees of freedom n.
    pub dof: usize,
}

impl StateLayout {
    /// The layout for an arm with `dof` joints.
    pub const fn new(dof: usize) -> StateLayout {
        StateLayout { dof }
    }
    /// dX = 2 n + 18.
    pub const fn dx(&self) -> usize {
        2 * self.dof + 18
    }
    /// dU = n.
    pub const fn du(&self) -> usize {
        self.dof
    }
    /// Offset of q.
    pub const fn q(&self) -> usize {
        0
    }
    /// Offset of qd.
    pub const fn qd(&self) -> usize {
        self.dof
    }
    /// Offset of the points p (3 x 3, point-major: p0.x, p0.y, p0.z, p1.x, ...).
    pub const fn points(&self) -> usize {
        2 * self.dof
    }
    /// Coordinates of the points (3 points x 3), and of their velocities.
    pub const fn point_dims(&self) -> usize {
        9
    }
    /// Offset of the point velocities (same order as the points).
    pub const fn point_vels(&self) -> usize {
        2 * self.dof + 9
    }
}
