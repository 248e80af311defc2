//! The scene: the cell as the planner sees it (collision world) and what is true against what
//! is estimated in each trial (estimation noise).
//!
//! * [`load_assets`] reads a task's robot and parts (robot model, collision geometry);
//! * [`CollisionWorld`] checks arm configurations against the fixed part, the table and the
//!   arm itself, with the grasped part in the hand;
//! * [`TrialGeometry`] holds the true and estimated fixed-part pose and grasp of one trial;
//! * [`draft_task`] drafts a task from the operator's own CAD.

mod draft;
mod estimate;
mod models;
mod world;

pub use draft::*;
pub use estimate::*;
pub use models::*;
pub use world::*;

impl TaskAssets {
    /// The collision world of this task with the fixed part at `fixed_pose` (the estimate)
    /// and the grasped part held at `grasp` (the nominal grasp).
    pub fn world(
        &self,
        fixed_pose: &nalgebra::Isometry3<f64>,
        grasp: &nalgebra::Isometry3<f64>,
        cfg: &WorldConfig,
    ) -> Result<CollisionWorld, SceneError> {
        let spec = &self.task.spec;
        CollisionWorld::new(
            self.robot.clone(),
            &self.grasped,
            &spec.grasped.name,
            grasp,
            &self.fixed,
            &spec.fixed.name,
            fixed_pose,
            &spec.table,
            cfg,
        )
    }
}
