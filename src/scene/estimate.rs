//! Estimation noise and the cell's systematic errors: what is true in the cell and what the
//! robot believes, per trial.
//!
//! On the real robot the fixed part's pose comes from a camera (AprilTags in the paper) and the
//! grasp is only nominally where it was meant to be. For each trial fitbench draws, from the
//! trial's seed, the error of the fixed part's estimated pose and the error of the true grasp
//! against the nominal one. The planner and the controllers see only the estimates; the physics
//! uses the truth.
//!
//! The same draw holds the cell's systematic errors, which a real arm has and a perfect
//! simulation would not: the taught goal's own error (the plan ends where the operator taught,
//! not exactly on the true goal), the grasped part's mass as the gravity compensation knows it,
//! and each joint's Coulomb and breakaway friction. They belong to the trial's true cell: every
//! training rollout and every execution of the trial sees them.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use crate::robot::RobotModel;
use crate::seed::{Purpose, SeedTree};
use crate::task::{NoiseSpec, TaskSpec};

/// Half-width of the per-joint spread of the friction draws around the task's nominal
/// fractions (0.5: each joint's Coulomb and breakaway friction uniform within +-50%, chosen:
/// joint friction varies about that much between the joints of one arm and with lubrication).
pub const JOINT_FRICTION_SPREAD: f64 = 0.5;

/// The true and believed geometry of one trial, with the cell's systematic errors.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrialGeometry {
    /// True pose of the fixed part in the world (what the physics uses).
    pub fixed_true: Isometry3<f64>,
    /// Estimated pose of the fixed part (what the planner sees).
    pub fixed_est: Isometry3<f64>,
    /// Nominal grasp: the part's pose in the tip frame as the task states it (what the robot
    /// believes).
    pub grasp_nominal: Isometry3<f64>,
    /// True grasp: where the part really sits in the hand (what the physics uses).
    pub grasp_true: Isometry3<f64>,
    /// The taught goal's position error: where the part sits at the taught configuration minus
    /// its true goal, in the world frame (m). Zero: the taught goal is the true goal.
    #[serde(default)]
    pub taught_offset: Vector3<f64>,
    /// e: the gravity compensation takes the grasped part's mass as (1 + e) times its true
    /// mass (>= -1). Zero: the part's true mass.
    #[serde(default)]
    pub payload_mass_error: f64,
    /// Coulomb friction of each joint while it moves, as a fraction of the joint's torque scale
    /// (the cell's [`crate::sim::perturb::arm_torque_scale`], so the simulation sets it in
    /// N m), one per joint; empty: none.
    #[serde(default)]
    pub joint_friction: Vec<f64>,
    /// Breakaway friction of each joint while it is at rest, the same way (at least its
    /// `joint_friction`), one per joint; empty: none.
    #[serde(default)]
    pub joint_stiction: Vec<f64>,
}

impl TrialGeometry {
    /// The geometry without any noise: estimates equal the truth, and the cell is ideal.
    pub fn nominal(spec: &TaskSpec) -> TrialGeometry {
        let fixed = spec.fixed.pose.to_isometry();
        let grasp = spec.grasped.grasp.to_isometry();
        TrialGeometry {
            fixed_true: fixed,
            fixed_est: fixed,
            grasp_nominal: grasp,
            grasp_true: grasp,
            taught_offset: Vector3::zeros(),
            payload_mass_error: 0.0,
            joint_friction: Vec::new(),
            joint_stiction: Vec::new(),
        }
    }

    /// Draw trial `trial`'s estimation errors and cell errors for the arm `robot` from `tree`
    /// (stream `Estimation`, `[trial]`): the fixed part's position and orientation error, the
    /// grasp's, then the taught goal's error, the payload mass error and each joint's friction
    /// and breakaway factors, in that order (so each draw is the same whatever follows it).
    pub fn sample(
        spec: &TaskSpec,
        robot: &RobotModel,
        tree: &SeedTree,
        trial: u64,
    ) -> TrialGeometry {
        let mut rng = tree.rng(Purpose::Estimation, &[trial]);
        let nominal = TrialGeometry::nominal(spec);
        let n: &NoiseSpec = &spec.noise;
        let mut draw = |sd: f64| -> Vector3<f64> {
            let v: [f64; 3] = [
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            ];
            Vector3::new(v[0], v[1], v[2]) * sd
        };
        let fp = draw(n.fixed_pos_mm * 1e-3);
        let fr = draw(n.fixed_rot_deg.to_radians());
        let gp = draw(n.grasp_pos_mm * 1e-3);
        let gr = draw(n.grasp_rot_deg.to_radians());
        let taught_offset = draw(n.taught_pos_mm * 1e-3);
        let e: f64 = StandardNormal.sample(&mut rng);
        // The compensated mass (1 + e) m stays >= 0.
        let payload_mass_error = (e * n.payload_mass_frac).max(-1.0);
        let (mut joint_friction, mut joint_stiction) = (Vec::new(), Vec::new());
        if n.joint_friction_frac > 0.0 || n.joint_stiction_frac > 0.0 {
            // Fractions of each joint's torque scale (its share of the largest effort limit by
            // inertia), which the cell knows.
            let mut factor = || 1.0 + JOINT_FRICTION_SPREAD * (2.0 * rng.random::<f64>() - 1.0);
            for _ in &robot.joints {
                let coulomb = n.joint_friction_frac * factor();
                let breakaway = n.joint_stiction_frac * factor();
                joint_friction.push(coulomb);
                joint_stiction.push(breakaway.max(coulomb));
            }
        }
        // Errors are applied in the part's own frame (the camera's error on the part, the
        // part's slip in the fingers), so they do not grow with the distance from the base.
        let fixed_err =
            Isometry3::from_parts(Translation3::from(fp), UnitQuaternion::from_scaled_axis(fr));
        let grasp_err =
            Isometry3::from_parts(Translation3::from(gp), UnitQuaternion::from_scaled_axis(gr));
        TrialGeometry {
            fixed_est: nominal.fixed_true * fixed_err,
            grasp_true: nominal.grasp_nominal * grasp_err,
            taught_offset,
            payload_mass_error,
            joint_friction,
            joint_stiction,
            ..nominal
        }
    }

    /// The taught goal: the grasped part's world pose at the taught configuration, its true
    /// goal displaced by [`TrialGeometry::taught_offset`] (the true goal when that is zero).
    pub fn goal_taught(&self, spec: &TaskSpec) -> Isometry3<f64> {
        let mut g = self.goal_true(spec);
        if self.taught_offset != Vector3::zeros() {
            g.translation.vector += self.taught_offset;
        }
        g
    }

    /// The grasped part's true goal pose in the world.
    pub fn goal_true(&self, spec: &TaskSpec) -> Isometry3<f64> {
        self.fixed_true * spec.goal.pose.to_isometry()
    }

    /// The grasped part's goal pose as the robot estimates it from the fixed part's estimate.
    pub fn goal_est(&self, spec: &TaskSpec) -> Isometry3<f64> {
        self.fixed_est * spec.goal.pose.to_isometry()
    }

    /// Size of the fixed-part estimation error: (position mm, angle deg).
    pub fn fixed_error(&self) -> (f64, f64) {
        let d = self.fixed_true.inverse() * self.fixed_est;
        (
            d.translation.vector.norm() * 1e3,
            d.rotation.angle().to_degrees(),
        )
    }

    /// Size of the grasp error: (position mm, angle deg).
    pub fn grasp_error(&self) -> (f64, f64) {
        let d = self.grasp_nominal.inverse() * self.grasp_true;
        (
            d.translation.vector.norm() * 1e3,
            d.rotation.angle().to_degrees(),
        )
    }
}
