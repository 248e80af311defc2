//! The scene: the cell as the planner sees it (collision world) and what is true against what
//! is estimated in each trial (estimation noise).

mod estimate;
mod models;

pub use estimate::*;
pub use models::*;
