//! CAD import: STL and OBJ meshes in any unit become meshes in metres, are checked, and are
//! turned into collision geometry (convex hull, convex pieces, VHACD decomposition, trimesh).

mod types;

pub use types::*;
