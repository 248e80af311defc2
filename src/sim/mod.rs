//! The contact-rich simulation of the cell (rapier3d-f64): the arm as a multibody driven by
//! joint torques, the grasped part welded to its hand at the true grasp, the fixed part static
//! at its true pose, and the table.
//!
//! * [`SimConfig`]: the task's `[sim]` table, with the reason for each default.
//! * [`Cell`]: the world of one trial; [`Cell::step`] holds joint torques for one control
//!   period (1 kHz physics under a 20 Hz zero-order hold), [`Cell::step_with_inner`] runs a
//!   1 kHz inner-loop controller; `Clone` branches from a state.
//! * [`StateLayout`]: where q, qd, the end-effector points and their velocities sit in x.
//! * [`rollout`] / [`rollouts`]: a [`crate::control::Policy`] for T steps, many in parallel,
//!   bit-identical on any thread count.
//! * [`perturb`]: what differs between two executions of one controller on a real cell.
//! * [`bench`](mod@bench): the `fitbench bench sim` measurement.

pub mod bench;
mod cell;
mod config;
mod dispatch;
mod error;
mod layout;
mod loft;
pub mod perturb;
mod rollout;

pub use cell::*;
pub use config::SimConfig;
pub use dispatch::SeparationCache;
pub use error::SimError;
pub use layout::StateLayout;
pub use loft::{LOFT_MIN_SEGMENTS, LOFT_TOLERANCE, RegularLoft};
pub use rollout::{Rollout, rollout, rollout_inner, rollout_pushed, rollouts};
