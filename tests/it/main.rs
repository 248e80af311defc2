//! The integration tests, one binary: each module was its own test crate, but 34 binaries
//! linking the whole engine cost CI minutes. Run one module with
//! `cargo test --release --test it MODULE::`.
//!
//! The `unit_*` modules hold what were the lib's `#[cfg(test)]` unit tests (one module per
//! source area), so that the lib is not compiled a second time as a test harness
//! (`[lib] test = false`).

mod cad_family;
mod cad_import;
mod cad_parts;
mod cli_shards;
mod cli_show;
mod cli_tasks;
mod experiment_generalize;
mod experiment_train;
mod gps_cost;
mod gps_dynamics;
mod gps_ilqg;
mod gps_train;
mod gps_trajopt;
mod learn_unseen;
mod nn_bc;
mod nn_determinism;
mod nn_grad;
mod nn_io;
mod plan_builtin;
mod plan_world;
mod robot_kinematics;
mod robot_urdf;
mod script_train;
mod session_cli;
mod session_crash;
mod session_reference;
mod sim_cell_errors;
mod sim_common;
mod sim_contact;
mod sim_dynamics;
mod sim_friction;
mod sim_loft;
mod sim_rollout;
mod sim_settings;
mod tui_app;
mod tui_keys;
mod tui_screens;
mod tui_tmux;
mod unit_cad;
mod unit_control;
mod unit_experiment;
mod unit_gps;
mod unit_plan;
mod unit_scene;
mod unit_seed;
mod unit_session;
mod unit_sim;
mod unit_stages;
mod unit_task;
mod unit_tui;
mod unit_workbench;
