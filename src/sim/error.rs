//! Errors of the simulation stage.

/// What went wrong building or stepping the simulated cell. Each variant carries the data that
/// explains it and says how to fix it.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SimError {
    /// A `[sim]` field is unknown, of the wrong type, or out of range.
    #[error("task field `{field}`: {message}")]
    Config {
        /// The field, dotted (`sim.friction`).
        field: String,
        /// What is wrong and what would be right.
        message: String,
    },
    /// A moving body of the arm has no inertial or a zero/invalid mass or inertia.
    #[error(
        "robot body '{body}' (moved by joint '{joint}') has {problem}; give its URDF link an <inertial> with mass > 0 and a positive-definite inertia"
    )]
    NoInertia {
        /// The body (its URDF link name).
        body: String,
        /// The joint that moves it.
        joint: String,
        /// What is wrong (`no <inertial>`, `mass 0`, ...).
        problem: String,
    },
    /// A joint kind the simulation does not drive.
    #[error("joint '{joint}' is {kind}: the simulation drives revolute and continuous joints only")]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its kind.
        kind: String,
    },
    /// A collision shape could not be built (degenerate convex piece, bad primitive).
    #[error("{what}: cannot build a collision shape: {reason}")]
    Shape {
        /// Which piece or link geometry.
        what: String,
        /// Why.
        reason: String,
    },
    /// The parts overlap at the start.
    #[error(
        "at the start the grasped part's piece '{grasped_piece}' penetrates the fixed part's piece '{fixed_piece}' by {depth_mm:.3} mm; move the start pose away from the fixed part"
    )]
    StartOverlap {
        /// Piece of the grasped part.
        grasped_piece: String,
        /// Piece of the fixed part.
        fixed_piece: String,
        /// Geometric penetration depth (mm).
        depth_mm: f64,
    },
    /// The initial configuration has the wrong length or a non-finite entry.
    #[error("initial configuration: {reason}")]
    BadConfiguration {
        /// What is wrong.
        reason: String,
    },
    /// Inverse kinematics found no configuration for the start pose.
    #[error(
        "no arm configuration reaches start pose {pose} with the true grasp: {reason}; choose a start inside the arm's workspace"
    )]
    StartIk {
        /// The start pose (m, rad).
        pose: String,
        /// The solver's reason.
        reason: String,
    },
    /// A torque vector of the wrong length.
    #[error("torque vector has {got} entries, the arm has {expected} joints")]
    TorqueLength {
        /// Entries given.
        got: usize,
        /// Degrees of freedom.
        expected: usize,
    },
    /// A NaN or infinite torque was commanded.
    #[error(
        "torque for joint '{joint}' (index {index}) is {value}: torques must be finite (check the controller)"
    )]
    NonFiniteTorque {
        /// The joint.
        joint: String,
        /// Its index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The physics produced a non-finite state (a blow-up).
    #[error(
        "the simulation diverged at physics step {step}: {what} is not finite; lower the gains or raise the armature"
    )]
    Diverged {
        /// Physics step counter.
        step: u64,
        /// What went non-finite.
        what: String,
    },
    /// Loading a task's models failed.
    #[error("loading the task's models: {0}")]
    Load(String),
    /// Inputs of a rollout disagree (noise shape, horizon).
    #[error("rollout input: {0}")]
    Input(String),
}
