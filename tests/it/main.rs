//! The integration tests, one binary: each module was its own test crate, but 34 binaries
//! linking the whole engine cost CI minutes. Run one module with
//! `cargo test --release --test it MODULE::`.

mod cad_import;
mod cad_parts;
mod cli_show;
mod cli_tasks;
mod experiment_generalize;
mod experiment_train;
mod gps_cost;
mod gps_dynamics;
mod gps_ilqg;
mod gps_train;
mod gps_trajopt;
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
