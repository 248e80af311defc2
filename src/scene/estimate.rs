//! Estimation noise: what is true in the cell and what the robot believes, per trial.
//!
//! On the real robot the fixed part's pose comes from a camera (AprilTags in the paper) and the
//! grasp is only nominally where it was meant to be. For each trial fitbench draws, from the
//! trial's seed, the error of the fixed part's estimated pose and the error of the true grasp
//! against the nominal one. The planner and the controllers see only the estimates; the physics
//! uses the truth.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand_distr::{Distribution, StandardNormal};

use crate::seed::{Purpose, SeedTree};
use crate::task::{NoiseSpec, TaskSpec};

/// The true and believed geometry of one trial.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrialGeometry {
    /// True pose of the fixed part in the world (what the physics uses).
    pub fixed_true: Isometry3<f64>,
    /// Estimated pose of the fixed part (what the planner sees).
    pub fixed_est: Isometry3<f64>,
    /// Nominal grasp: the part's pose in the tip frame as the task states it (what the robot believes).
    pub grasp_nominal: Isometry3<f64>,
    /// True grasp: where the part really sits in the hand (what the physics uses).
    pub grasp_true: Isometry3<f64>,
}

impl TrialGeometry {
    /// The geometry without any noise: estimates equal the truth.
    pub fn nominal(spec: &TaskSpec) -> TrialGeometry {
        let fixed = spec.fixed.pose.to_isometry();
        let grasp = spec.grasped.grasp.to_isometry();
        TrialGeometry {
            fixed_true: fixed,
            fixed_est: fixed,
            grasp_nominal: grasp,
            grasp_true: grasp,
        }
    }

    /// Draw trial `trial`'s estimation errors from `tree` (stream `Estimation`, `[trial]`).
    pub fn sample(spec: &TaskSpec, tree: &SeedTree, trial: u64) -> TrialGeometry {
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
        // Errors are applied in the part's own frame (the camera's error on the part, the
        // part's slip in the fingers), so they do not grow with the distance from the base.
        let fixed_err =
            Isometry3::from_parts(Translation3::from(fp), UnitQuaternion::from_scaled_axis(fr));
        let grasp_err =
            Isometry3::from_parts(Translation3::from(gp), UnitQuaternion::from_scaled_axis(gr));
        TrialGeometry {
            fixed_est: nominal.fixed_true * fixed_err,
            grasp_true: nominal.grasp_nominal * grasp_err,
            ..nominal
        }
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
