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
