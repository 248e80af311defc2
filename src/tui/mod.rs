//! The interactive workbench: a ratatui front over the workbench. Views are read-only
//! renderings of the workbench state; keys and the `:` command line become Actions.
//!
//! * [`state`]: the UI's state every screen shares and the pure key handler [`state::on_key`],
//!   which hands a screen's keys to its module in [`views`].
//! * [`app`]: owns the [`crate::workbench::Workbench`], runs actions as jobs, records the
//!   session, loads a task's models once per content hash.
//! * [`views`]: one module per screen (its state, keys and view over plain data), and
//!   `render(frame, area, &ViewState)`.
//! * [`data`]: that plain data (task figures, reference trajectory, iteration table).
//! * [`view3d`]: the orbit camera (with its keys) and feature edges of the wireframes.
//!
//! The terminal itself (raw mode, events, restoring it on exit and on panic) is the
//! binary's (`src/cli/tui.rs`); nothing here touches it.

pub mod app;
pub mod data;
pub mod state;
pub mod view3d;
pub mod views;

pub use app::App;
pub use state::{HelpLine, LOG_CAP, Mode, Tab, UiCommand, UiState, on_key};
pub use views::{ViewState, render};
