//! Mesh measurements: triangle count, bounds, watertightness, volume.

use std::collections::HashMap;

use serde::Serialize;

use super::import::bbox;
use super::types::Mesh;

/// A summary of a mesh for humans and CI (`fitbench show`), in millimetres.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshReport {
    /// Number of triangles.
    pub triangles: usize,
    /// Bounding-box size along x, y, z (mm).
    pub bbox_mm: [f64; 3],
    /// True when, within every group, each edge is shared by exactly two triangles that
    /// traverse it in opposite directions (closed and consistently oriented).
    pub watertight: bool,
    /// Enclosed volume (mm^3) from the signed-volume sum over all triangles; `None` when the
    /// mesh is not watertight. Touching groups add up; overlapping groups count twice.
    pub volume_mm3: Option<f64>,
    /// The groups (OBJ objects or groups) in file order.
    pub groups: Vec<GroupReport>,
}

/// One group of a [`MeshReport`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupReport {
    /// The group name.
    pub name: String,
    /// Its triangle count.
    pub triangles: usize,
}

/// Measure a mesh: see [`MeshReport`].
pub fn mesh_report(mesh: &Mesh) -> MeshReport {
    let (lo, hi) = bbox(mesh);
    let d = (hi - lo) * 1e3;
    let watertight = edge_balance(mesh) == 0 && !mesh.triangles.is_empty();
    MeshReport {
        triangles: mesh.triangles.len(),
        bbox_mm: [d.x, d.y, d.z],
        watertight,
        volume_mm3: watertight.then(|| signed_volume(mesh) * 1e9),
        groups: mesh
            .groups
            .iter()
            .map(|g| GroupReport {
                name: g.name.clone(),
                triangles: g.end.saturating_sub(g.start),
            })
            .collect(),
    }
}

/// Signed volume enclosed by all triangles of the mesh (m^3): positive for an outward-oriented
/// closed surface.
pub fn signed_volume(mesh: &Mesh) -> f64 {
    triangles_volume(mesh, 0, mesh.triangles.len())
}

/// Signed volume of the triangles `start..end` (m^3), relative to their first vertex for accuracy.
pub(crate) fn triangles_volume(mesh: &Mesh, start: usize, end: usize) -> f64 {
    let tris = &mesh.triangles[start.min(end)..end.min(mesh.triangles.len())];
    let Some(first) = tris.first() else {
        return 0.0;
    };
    let o = mesh.vertices[first[0] as usize].coords;
    tris.iter()
        .map(|t| {
            let a = mesh.vertices[t[0] as usize].coords - o;
            let b = mesh.vertices[t[1] as usize].coords - o;
            let c = mesh.vertices[t[2] as usize].coords - o;
            a.dot(&b.cross(&c))
        })
        .sum::<f64>()
        / 6.0
}

/// Number of unmatched edges: per group, over every undirected edge, the number of uses
/// beyond one forward and one backward traversal (0 for a closed, consistently oriented mesh).
pub(crate) fn edge_balance(mesh: &Mesh) -> usize {
    let mut unmatched = 0usize;
    let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
    let mut ranges: Vec<(usize, usize)> = mesh.groups.iter().map(|g| (g.start, g.end)).collect();
    let covered: usize = ranges.iter().map(|(s, e)| e.saturating_sub(*s)).sum();
    if ranges.is_empty() || covered != mesh.triangles.len() {
        ranges = vec![(0, mesh.triangles.len())];
    }
    for (start, end) in ranges {
        edges.clear();
        let end = end.min(mesh.triangles.len());
        for t in &mesh.triangles[start.min(end)..end] {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let e = edges.entry((a.min(b), a.max(b))).or_insert((0, 0));
                if a < b {
                    e.0 += 1;
                } else {
                    e.1 += 1;
                }
            }
        }
        for (f, b) in edges.values() {
            if *f != 1 || *b != 1 {
                unmatched += (f.abs_diff(1) + b.abs_diff(1)) as usize;
            }
        }
    }
    unmatched
}
