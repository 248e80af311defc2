//! Errors and warnings of the robot stage.

use std::fmt::Write as _;

/// Why a URDF could not become a [`crate::robot::RobotModel`], or why inverse kinematics failed.
///
/// Every message names the file, link or joint concerned and says how to fix it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// The text is not a URDF urdf-rs can parse (not XML, truncated, a required attribute missing).
    #[error(
        "{source_name}: not a readable URDF: {message}. Fix the XML (is the file complete, are all required attributes present?)"
    )]
    Xml {
        /// Where the URDF came from (file path or label).
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// A link named as base or tip does not exist.
    #[error("{source_name}: no link named '{name}' for the {role}; closest links: {}. Use one of the URDF's link names", candidates.join(", "))]
    UnknownLink {
        /// Where the URDF came from.
        source_name: String,
        /// "base" or "tip".
        role: &'static str,
        /// The name asked for.
        name: String,
        /// The closest link names (by edit distance), best first.
        candidates: Vec<String>,
    },
    /// The tip is not downstream of the base in the kinematic tree.
    #[error("{source_name}: tip link '{tip}' is not downstream of base link '{base}' (the tip's ancestors are: {}). Choose a base that is an ancestor of the tip", tip_ancestors.join(" <- "))]
    TipNotDownstream {
        /// Where the URDF came from.
        source_name: String,
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
        /// The tip's ancestors, nearest first, up to the root.
        tip_ancestors: Vec<String>,
    },
    /// The URDF is not a tree or the chain contains a joint type fitbench cannot drive.
    #[error(
        "{source_name}: the chain is not a serial chain of revolute/continuous/prismatic/fixed joints: {reason}. Fix the URDF or choose another base/tip"
    )]
    NotSerial {
        /// Where the URDF came from.
        source_name: String,
        /// What breaks seriality (link with two parents, a planar/floating/spherical joint, a cycle).
        reason: String,
    },
    /// A body moved by an actuated joint has no mass.
    #[error("{source_name}: the body moved by joint '{joint}' (links {}) has no mass (mass {mass} kg); give link '{link}' an <inertial> with mass > 0", links.join(", "))]
    NoInertial {
        /// Where the URDF came from.
        source_name: String,
        /// The joint that moves the body.
        joint: String,
        /// The body's link (child of the joint).
        link: String,
        /// All links merged into the body.
        links: Vec<String>,
        /// Their total mass (kg).
        mass: f64,
    },
    /// A mimic joint lies on the chain.
    #[error(
        "{source_name}: joint '{joint}' on the chain mimics '{mimicked}'; mimic joints are not supported in the chain. Choose a tip before it or remove the <mimic>"
    )]
    MimicInChain {
        /// Where the URDF came from.
        source_name: String,
        /// The mimic joint.
        joint: String,
        /// The joint it mimics.
        mimicked: String,
    },
    /// The chain has no actuated joint.
    #[error(
        "{source_name}: no actuated joint between '{base}' and '{tip}'; choose links with at least one revolute, continuous or prismatic joint between them"
    )]
    ZeroDof {
        /// Where the URDF came from.
        source_name: String,
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// A joint's limits, axis or effort make it unusable.
    #[error("{source_name}: joint '{joint}': {field} = {value} is invalid: {fix}")]
    BadJoint {
        /// Where the URDF came from.
        source_name: String,
        /// The joint.
        joint: String,
        /// The offending field (`limit.lower`, `axis`, `limit.effort`, ...).
        field: &'static str,
        /// Its value, as text.
        value: String,
        /// What to change.
        fix: &'static str,
    },
    /// No unique tip could be guessed, or there is not exactly one root link.
    #[error("{source_name}: cannot guess the chain: {reason}; candidates: {}. Name the base and tip links explicitly", candidates.join(", "))]
    AmbiguousChain {
        /// Where the URDF came from.
        source_name: String,
        /// Why.
        reason: String,
        /// Candidate links.
        candidates: Vec<String>,
    },
    /// The joint vector has the wrong length.
    #[error("joint vector has {got} values but the robot has {dof} degrees of freedom")]
    WrongDof {
        /// Values given.
        got: usize,
        /// Degrees of freedom.
        dof: usize,
    },
    /// An [`crate::robot::IkOptions`] field is out of range.
    #[error("IK option {field} = {value} is invalid: it must be finite and > 0")]
    BadIkOptions {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// Inverse kinematics did not reach the target within tolerance.
    #[error("{}", ik_message(*attempts, *position_error, *rotation_error, joints_at_limit))]
    IkFailed {
        /// Attempts (random restarts) made.
        attempts: usize,
        /// Best position error reached (m).
        position_error: f64,
        /// Best rotation error reached (rad).
        rotation_error: f64,
        /// Joints on a limit in the best attempt (name, value, limit).
        joints_at_limit: Vec<(String, f64, f64)>,
    },
}

fn ik_message(attempts: usize, pos: f64, rot: f64, at_limit: &[(String, f64, f64)]) -> String {
    let mut s = format!(
        "inverse kinematics failed after {attempts} attempts: closest was {:.3} mm and {:.4} deg from the target",
        pos * 1e3,
        rot.to_degrees()
    );
    if at_limit.is_empty() {
        s.push_str("; no joint was on a limit, so the target is probably out of reach");
    } else {
        s.push_str("; joints on their limits: ");
        for (i, (name, value, limit)) in at_limit.iter().enumerate() {
            if i > 0 {
                s.push_str(", ");
            }
            let _ = write!(s, "{name} at {value:.4} (limit {limit:.4})");
        }
    }
    s.push_str(". Move the target closer to the arm's workspace, or raise max_attempts");
    s
}

/// Something the loader skipped or changed, with the reason; the model is still usable.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum RobotWarning {
    /// A collision mesh could not be found or read; the geometry was skipped.
    MissingMesh {
        /// The link whose collision it was.
        link: String,
        /// The filename as written in the URDF.
        file: String,
        /// Why it could not be used.
        reason: String,
    },
}

impl std::fmt::Display for RobotWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RobotWarning::MissingMesh { link, file, reason } => write!(
                f,
                "link '{link}': collision mesh '{file}' skipped: {reason} (map its package with a package path, or fix the filename)"
            ),
        }
    }
}
