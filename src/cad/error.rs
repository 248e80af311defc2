//! The CAD stage's errors and warnings.

use std::fmt;
use std::path::PathBuf;

use crate::task::{CollisionKind, LengthUnit};

/// Why a mesh could not be imported or turned into collision geometry.
#[derive(Debug, thiserror::Error)]
pub enum CadError {
    /// The file could not be read from disk.
    #[error("cannot read mesh file {path}: {source} (check the path in the task file)")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The file holds no bytes at all.
    #[error("mesh file {name} is empty (0 bytes): re-export it from the CAD tool")]
    Empty {
        /// The file name.
        name: String,
    },
    /// The file holds no triangles (only a header, vertices without faces, ...).
    #[error("mesh file {name} contains no triangles: export the part as a surface mesh")]
    NoTriangles {
        /// The file name.
        name: String,
    },
    /// The file ends before the data it announces.
    #[error(
        "mesh file {name} is truncated: {detail} (the export or copy was interrupted; re-export it)"
    )]
    Truncated {
        /// The file name.
        name: String,
        /// What was expected and what was found.
        detail: String,
    },
    /// The bytes are not a valid file of the format the extension names.
    #[error("mesh file {name} cannot be parsed as {format}: {detail}")]
    Unparsable {
        /// The file name.
        name: String,
        /// The format tried ("STL", "OBJ").
        format: &'static str,
        /// The parser's message.
        detail: String,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error(
        "mesh file {name}: vertex {vertex} has a non-finite coordinate {value} (repair the mesh in the CAD tool)"
    )]
    NonFinite {
        /// The file name.
        name: String,
        /// Index of the vertex (OBJ) or of the triangle corner (STL) in file order (0-based).
        vertex: usize,
        /// The offending value.
        value: f64,
    },
    /// A face refers to a vertex the file does not define (OBJ).
    #[error("mesh file {name}: a face refers to vertex {index}, but only {count} exist")]
    BadIndex {
        /// The file name.
        name: String,
        /// The out-of-range index (0-based).
        index: usize,
        /// The number of vertices.
        count: usize,
    },
    /// The extension is neither `.stl` nor `.obj`.
    #[error(
        "mesh file {name}: unknown extension {ext:?}; fitbench reads .stl (binary or ASCII) and .obj"
    )]
    UnknownExtension {
        /// The file name.
        name: String,
        /// The extension found ("" when none).
        ext: String,
    },
    /// `convex_pieces` on a mesh with a single group that is clearly not convex.
    #[error(
        "mesh {name} has a single group but is not convex (hull volume {hull_mm3:.1} mm^3 > 1.02 x mesh volume {mesh_mm3:.1} mm^3): \
         split it into one OBJ object per convex piece, or use collision = \"decompose\""
    )]
    NotConvex {
        /// The group name.
        name: String,
        /// Volume of its convex hull (mm^3).
        hull_mm3: f64,
        /// Volume of the mesh (mm^3).
        mesh_mm3: f64,
    },
    /// A group (or the whole mesh) is flat or too small to have a 3-D convex hull.
    #[error(
        "cannot build the convex hull of {piece}: {reason} (the piece is flat or degenerate; remove it or merge it with a neighbour)"
    )]
    Hull {
        /// The group or piece name.
        piece: String,
        /// Why.
        reason: String,
    },
    /// The VHACD resolution is outside the range it supports.
    #[error(
        "decompose_resolution = {value} is out of range: use {min}..={max} (64 is a good start)"
    )]
    BadResolution {
        /// The requested resolution.
        value: u32,
        /// Smallest allowed.
        min: u32,
        /// Largest allowed.
        max: u32,
    },
    /// VHACD produced no convex piece.
    #[error(
        "convex decomposition of the mesh produced no piece at resolution {resolution}: check that the mesh is closed, or raise decompose_resolution"
    )]
    EmptyDecomposition {
        /// The resolution used.
        resolution: u32,
    },
    /// The triangle mesh cannot be used as a collision shape.
    #[error("cannot use the mesh as a {kind:?} collision shape: {reason}")]
    Trimesh {
        /// The requested kind.
        kind: CollisionKind,
        /// parry's message.
        reason: String,
    },
}

/// Something suspicious about an imported mesh that does not stop the import.
#[derive(Debug, Clone, PartialEq)]
pub enum MeshWarning {
    /// Triangles with (near) zero area; `removed` of them had repeated vertices and were dropped.
    DegenerateTriangles {
        /// Number of degenerate triangles found.
        count: usize,
        /// How many were dropped (those whose corners merged into fewer than three vertices).
        removed: usize,
    },
    /// The surface is open: edges not matched by an oppositely oriented edge in the same group.
    OpenSurface {
        /// Number of boundary (unmatched) edges.
        boundary_edges: usize,
    },
    /// The bounding-box diagonal after unit conversion is implausible for a part.
    ImplausibleSize {
        /// The bounding-box diagonal (m).
        diagonal_m: f64,
        /// The declared unit.
        unit: LengthUnit,
        /// The unit that would give a plausible size, if one does.
        suggestion: Option<LengthUnit>,
    },
}

impl fmt::Display for MeshWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshWarning::DegenerateTriangles { count, removed } => write!(
                f,
                "{count} degenerate (zero-area) triangles, {removed} of them removed"
            ),
            MeshWarning::OpenSurface { boundary_edges } => write!(
                f,
                "the surface is not watertight: {boundary_edges} boundary edges (volume and convexity checks are unreliable)"
            ),
            MeshWarning::ImplausibleSize {
                diagonal_m,
                unit,
                suggestion,
            } => {
                write!(
                    f,
                    "implausible size: bounding-box diagonal {:.4} mm with unit = {}",
                    diagonal_m * 1e3,
                    unit.name()
                )?;
                if let Some(s) = suggestion {
                    write!(f, "; did you mean unit = {}?", s.name())?;
                }
                Ok(())
            }
        }
    }
}
