//! CAD import: STL and OBJ meshes in any unit become meshes in metres, are checked, and are
//! turned into collision geometry (convex hull, convex pieces, VHACD decomposition, trimesh).
//! [`generate`] writes the built-in parts (peg, hole block, shaft, gear, the two U's).
//! [`family`] generates parametrised peg-in-hole assemblies in the assembly frame.

mod collision;
mod error;
pub mod family;
pub mod generate;
mod import;
mod measure;
mod pair;
mod report;
mod types;

pub use collision::{
    CONVEXITY_TOLERANCE, MAX_DECOMPOSE_RESOLUTION, MIN_DECOMPOSE_RESOLUTION, part_geometry,
    piece_volume,
};
pub use error::{CadError, MeshWarning};
pub(crate) use import::bbox;
pub use import::{
    MAX_PLAUSIBLE_DIAGONAL_M, MIN_PLAUSIBLE_DIAGONAL_M, load_mesh_bytes, load_mesh_file,
};
pub use measure::{
    AxialKind, AxialSegment, FitClearance, axial_profile, capture_radius, fit_clearance,
};
pub use pair::{
    Candidate, PartPair, PullOut, PullOutConfig, ShapeError, Slide, candidates, find_pull_out,
    normal_basis, slide,
};
pub use report::{GroupReport, MeshReport, mesh_report, signed_volume};
pub use types::*;
