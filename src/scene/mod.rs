//! The scene: the cell as the planner sees it (collision world) and what is true against what
//! is estimated in each trial (estimation noise).

mod draft;
mod estimate;
mod models;

pub use draft::*;
pub use estimate::*;
pub use models::*;
