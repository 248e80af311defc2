//! The data the CAD stage produces: triangle meshes in metres and their collision geometry.

use nalgebra::Point3;

use crate::task::CollisionKind;

/// A named group of triangles (an OBJ object or group), `triangles[start..end]`.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshGroup {
    /// The object or group name in the file ("" when unnamed).
    pub name: String,
    /// First triangle of the group.
    pub start: usize,
    /// One past the last triangle of the group.
    pub end: usize,
}

/// A triangle mesh in metres, in the part's mesh frame (the CAD frame of the file).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertices (m), merged where the file repeats them.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as indices into `vertices`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Groups (one per OBJ object or group; one group for an STL).
    pub groups: Vec<MeshGroup>,
}

/// One convex piece of a part: its hull's vertices and faces, in the part frame (m).
#[derive(Debug, Clone, PartialEq)]
pub struct ConvexPiece {
    /// Where it came from (group name, or `vhacd #i`).
    pub name: String,
    /// Hull vertices (m).
    pub points: Vec<Point3<f64>>,
    /// Hull faces as indices into `points`, outward.
    pub faces: Vec<[u32; 3]>,
}

/// A part's collision geometry: convex pieces, or (for fixed parts only) the mesh itself.
#[derive(Debug, Clone, PartialEq)]
pub struct PartGeometry {
    /// The approximation that made it.
    pub kind: CollisionKind,
    /// The mesh it was made from.
    pub mesh: Mesh,
    /// Convex pieces (empty for `trimesh`).
    pub pieces: Vec<ConvexPiece>,
}
