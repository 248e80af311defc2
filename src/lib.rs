//! # fitbench
//!
//! A terminal workbench that learns contact-rich robotic assembly from CAD, after Thomas et al.,
//! *Learning Robotic Assembly from CAD*: a geometric motion plan computed from the CAD guides
//! iLQG policy search (a cost that tracks the plan and a PD tracking controller as the warm
//! start) in a contact-rich physics simulation, and a network with soft attention over the
//! plan generalizes the learned controllers to new part placements.
//!
//! ## The pipeline
//!
//! ```text
//! task ──► cad (meshes → collision shapes) ┐
//!     └──► robot (URDF → kinematic model)   ├─► scene ─► plan ─► sim ─► gps ─► nn ─► experiment
//!                                                                  workbench ◄── tui · run · replay · CLI
//!                                                                  session (every action, on disk)
//! ```
//!
//! Each stage is a module of plain blocking functions with explicit inputs; stages depend only
//! on stages before them. The workbench alone sequences them.
//!
//! ## Guarantees
//!
//! * **Determinism**: every random draw comes from a [`seed::SeedTree`] stream named by its
//!   purpose and indices, so results do not depend on thread count or scheduling.
//! * **No panics on input**: malformed task files, meshes and URDFs give errors that name the
//!   file, the field or line, the value, and what would fix it.
#![warn(missing_docs)]

pub mod cad;
pub mod control;
pub mod experiment;
pub mod gps;
pub mod nn;
pub mod plan;
pub mod robot;
pub mod scene;
pub mod seed;
pub mod session;
pub mod sim;
pub mod task;
pub mod tui;
pub mod workbench;
