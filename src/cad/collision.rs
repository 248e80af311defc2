//! Collision approximations of a mesh: one convex hull, one hull per group, VHACD, or the
//! mesh itself; and their conversion to parry shapes for the planner and the simulation.

use nalgebra::Point3;
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::shape::SharedShape;
use parry3d_f64::transformation::try_convex_hull;
use parry3d_f64::transformation::vhacd::{VHACD, VHACDParameters};

use super::error::CadError;
use super::import::bbox;
use super::report::triangles_volume;
use super::types::{ConvexPiece, Mesh, PartGeometry};
use crate::task::CollisionKind;

/// Smallest VHACD voxel resolution accepted by [`part_geometry`].
pub const MIN_DECOMPOSE_RESOLUTION: u32 = 8;
/// Largest VHACD voxel resolution accepted by [`part_geometry`] (memory grows as its cube).
pub const MAX_DECOMPOSE_RESOLUTION: u32 = 512;
/// `convex_pieces` on a single group refuses meshes whose hull exceeds their volume by this factor.
pub const CONVEXITY_TOLERANCE: f64 = 1.02;

fn to_glam(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

fn to_na(v: Vector) -> Point3<f64> {
    Point3::new(v.x, v.y, v.z)
}

/// The convex hull of `points` as a named piece, checked to be a valid parry polyhedron.
fn hull_piece(name: &str, points: &[Vector]) -> Result<ConvexPiece, CadError> {
    let (pts, faces) = try_convex_hull(points).map_err(|e| CadError::Hull {
        piece: name.to_string(),
        reason: format!("{e:?}"),
    })?;
    if faces.len() < 4 {
        return Err(CadError::Hull {
            piece: name.to_string(),
            reason: format!("the hull has only {} faces", faces.len()),
        });
    }
    if SharedShape::convex_mesh(pts.clone(), &faces).is_none() {
        return Err(CadError::Hull {
            piece: name.to_string(),
            reason: "the hull is flat (all points coplanar)".to_string(),
        });
    }
    Ok(ConvexPiece {
        name: name.to_string(),
        points: pts.into_iter().map(to_na).collect(),
        faces,
    })
}

/// Volume of a convex piece (m^3).
pub fn piece_volume(piece: &ConvexPiece) -> f64 {
    let Some(o) = piece.points.first().map(|p| p.coords) else {
        return 0.0;
    };
    piece
        .faces
        .iter()
        .filter_map(|f| {
            let a = piece.points.get(f[0] as usize)?.coords - o;
            let b = piece.points.get(f[1] as usize)?.coords - o;
            let c = piece.points.get(f[2] as usize)?.coords - o;
            Some(a.dot(&b.cross(&c)))
        })
        .sum::<f64>()
        / 6.0
}

/// Turn a mesh (metres) into collision geometry of the given kind.
///
/// * `ConvexHull`: one hull of all vertices.
/// * `ConvexPieces`: one hull per group; a single group that is clearly not convex (hull
///   volume above [`CONVEXITY_TOLERANCE`] times the mesh volume) is an error suggesting `decompose`.
/// * `Decompose`: parry's VHACD at voxel `resolution` (see [`MIN_DECOMPOSE_RESOLUTION`]..=[`MAX_DECOMPOSE_RESOLUTION`]).
/// * `Trimesh`: no pieces; the mesh is checked to be a valid parry trimesh.
///
/// `resolution` is used only by `Decompose`.
pub fn part_geometry(
    mesh: Mesh,
    kind: CollisionKind,
    resolution: u32,
) -> Result<PartGeometry, CadError> {
    let points: Vec<Vector> = mesh.vertices.iter().map(to_glam).collect();
    let pieces = match kind {
        CollisionKind::ConvexHull => vec![hull_piece("hull", &points)?],
        CollisionKind::ConvexPieces => {
            let mut pieces = Vec::with_capacity(mesh.groups.len().max(1));
            let whole = [super::types::MeshGroup {
                name: String::new(),
                start: 0,
                end: mesh.triangles.len(),
            }];
            let groups = if mesh.groups.is_empty() {
                &whole[..]
            } else {
                &mesh.groups[..]
            };
            let mut group_points: Vec<Vector> = Vec::new();
            for (i, g) in groups.iter().enumerate() {
                group_points.clear();
                let end = g.end.min(mesh.triangles.len());
                for t in &mesh.triangles[g.start.min(end)..end] {
                    for &v in t {
                        if let Some(p) = mesh.vertices.get(v as usize) {
                            group_points.push(to_glam(p));
                        }
                    }
                }
                let name = if g.name.is_empty() {
                    format!("piece #{i}")
                } else {
                    g.name.clone()
                };
                let piece = hull_piece(&name, &group_points)?;
                if groups.len() == 1 {
                    let mesh_v = triangles_volume(&mesh, g.start, end).abs();
                    let hull_v = piece_volume(&piece);
                    if hull_v > CONVEXITY_TOLERANCE * mesh_v {
                        return Err(CadError::NotConvex {
                            name,
                            hull_mm3: hull_v * 1e9,
                            mesh_mm3: mesh_v * 1e9,
                        });
                    }
                }
                pieces.push(piece);
            }
            pieces
        }
        CollisionKind::Decompose => {
            if !(MIN_DECOMPOSE_RESOLUTION..=MAX_DECOMPOSE_RESOLUTION).contains(&resolution) {
                return Err(CadError::BadResolution {
                    value: resolution,
                    min: MIN_DECOMPOSE_RESOLUTION,
                    max: MAX_DECOMPOSE_RESOLUTION,
                });
            }
            let params = VHACDParameters {
                resolution,
                ..Default::default()
            };
            let decomposition = VHACD::decompose(&params, &points, &mesh.triangles, true);
            let mut pieces = Vec::new();
            for (i, (pts, _)) in decomposition
                .compute_exact_convex_hulls(&points, &mesh.triangles)
                .into_iter()
                .enumerate()
            {
                // Re-hull so that every piece is checked the same way; skip slivers.
                if let Ok(piece) = hull_piece(&format!("vhacd #{i}"), &pts) {
                    pieces.push(piece);
                }
            }
            if pieces.is_empty() {
                return Err(CadError::EmptyDecomposition { resolution });
            }
            pieces
        }
        CollisionKind::Trimesh => {
            SharedShape::trimesh(points, mesh.triangles.clone()).map_err(|e| {
                CadError::Trimesh {
                    kind,
                    reason: e.to_string(),
                }
            })?;
            Vec::new()
        }
    };
    Ok(PartGeometry { kind, mesh, pieces })
}

impl PartGeometry {
    /// The parry shape of this geometry, in the part frame (m): a convex polyhedron for one
    /// piece, a compound of convex polyhedra for several, or the triangle mesh for `trimesh`.
    /// Built fresh on each call; keep the result rather than calling it in a loop.
    pub fn to_parry_shape(&self) -> SharedShape {
        let mut shapes: Vec<(Pose, SharedShape)> = self
            .pieces
            .iter()
            .filter_map(|p| {
                let pts: Vec<Vector> = p.points.iter().map(to_glam).collect();
                SharedShape::convex_mesh(pts.clone(), &p.faces)
                    .or_else(|| SharedShape::convex_hull(&pts))
            })
            .map(|s| (Pose::IDENTITY, s))
            .collect();
        if shapes.len() == 1
            && let Some((_, s)) = shapes.pop()
        {
            return s;
        }
        if !shapes.is_empty() {
            return SharedShape::compound(shapes);
        }
        let points: Vec<Vector> = self.mesh.vertices.iter().map(to_glam).collect();
        match SharedShape::trimesh(points.clone(), self.mesh.triangles.clone()) {
            Ok(s) => s,
            // Only reachable for a PartGeometry not built by `part_geometry`: fall back to
            // the hull of the vertices, or a point-sized ball when there are none.
            Err(_) => SharedShape::convex_hull(&points).unwrap_or_else(|| SharedShape::ball(0.0)),
        }
    }

    /// Axis-aligned bounds of the collision geometry in the part frame, as (min, max) in mm.
    pub fn aabb_mm(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut any = false;
        for p in self.pieces.iter().flat_map(|p| p.points.iter()) {
            any = true;
            for k in 0..3 {
                lo[k] = lo[k].min(p[k] * 1e3);
                hi[k] = hi[k].max(p[k] * 1e3);
            }
        }
        if !any {
            let (l, h) = bbox(&self.mesh);
            return (
                [l.x * 1e3, l.y * 1e3, l.z * 1e3],
                [h.x * 1e3, h.y * 1e3, h.z * 1e3],
            );
        }
        (lo, hi)
    }

    /// Number of convex pieces (0 for `trimesh`).
    pub fn piece_count(&self) -> usize {
        self.pieces.len()
    }
}
