//! The interactive workbench: a ratatui front over the workbench. Views are read-only
//! renderings of the workbench state; keys and the `:` command line become Actions.

pub mod view3d;
