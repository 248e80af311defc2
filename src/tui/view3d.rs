//! A 3D wireframe on a Braille canvas: an orbiting camera, orthographic projection, and the
//! feature edges of a mesh (edges between faces that meet at an angle, plus boundary edges),
//! so a hole block reads as a block with a hole and not as a cloud of triangles.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::cad::Mesh;

/// A line segment between two points (m).
pub type Edge = [Point3<f64>; 2];

/// An orbit camera around a target point: yaw about the world z axis, pitch above the x-y
/// plane, and a half-width of the view (m) that zooms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Point the camera looks at (m, world).
    pub target: Point3<f64>,
    /// Rotation about the world z axis (rad).
    pub yaw: f64,
    /// Elevation above the x-y plane (rad), within (-pi/2, pi/2).
    pub pitch: f64,
    /// Half the width of the view (m): smaller is closer.
    pub half_width: f64,
}

impl Camera {
    /// A camera looking at `target` from the front-right and above, showing `half_width` m each side.
    pub fn looking_at(target: Point3<f64>, half_width: f64) -> Camera {
        Camera {
            target,
            yaw: -0.6,
            pitch: 0.45,
            half_width,
        }
    }

    /// Turn the camera by `d_yaw` and `d_pitch` (rad), keeping the pitch within +-85 degrees.
    pub fn orbit(&mut self, d_yaw: f64, d_pitch: f64) {
        self.yaw = (self.yaw + d_yaw).rem_euclid(std::f64::consts::TAU);
        self.pitch = (self.pitch + d_pitch).clamp(-1.48, 1.48);
    }

    /// Zoom by `factor` (< 1 closer), within 5 mm and 5 m.
    pub fn zoom(&mut self, factor: f64) {
        self.half_width = (self.half_width * factor).clamp(0.005, 5.0);
    }

    /// Project a world point to view coordinates (x right, y up, in metres from the target).
    pub fn project(&self, p: &Point3<f64>) -> (f64, f64) {
        let d = p - self.target;
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        // Right vector in the x-y plane, up vector tilted by the pitch.
        let right = Vector3::new(cy, sy, 0.0);
        let fwd = Vector3::new(-sy, cy, 0.0);
        let up = Vector3::new(0.0, 0.0, 1.0) * cp + fwd * sp;
        (d.dot(&right), d.dot(&up))
    }
}

/// The feature edges of a mesh as pairs of vertex positions in the mesh frame: boundary edges
/// and edges whose two faces meet at more than `angle_deg`.
///
/// Vertices are matched by position (to 0.1 um), and a face that coincides with an opposite
/// face (where two convex pieces of a part touch) is inside the solid: such pairs cancel, so a
/// part built from pieces draws as its outside only.
pub fn feature_edges(mesh: &Mesh, angle_deg: f64) -> Vec<Edge> {
    use std::collections::HashMap;
    let cos_limit = angle_deg.to_radians().cos();
    let key = |p: &Point3<f64>| {
        let q = |x: f64| (x * 1e7).round() as i64;
        [q(p.x), q(p.y), q(p.z)]
    };
    let mut ids: HashMap<[i64; 3], u32> = HashMap::new();
    let mut pos: Vec<Point3<f64>> = Vec::new();
    let canon: Vec<u32> = mesh
        .vertices
        .iter()
        .map(|p| {
            *ids.entry(key(p)).or_insert_with(|| {
                pos.push(*p);
                (pos.len() - 1) as u32
            })
        })
        .collect();
    let normal = |t: &[u32; 3]| -> Option<Vector3<f64>> {
        let p = |i: u32| pos.get(i as usize).copied();
        let (a, b, c) = (p(t[0])?, p(t[1])?, p(t[2])?);
        (b - a).cross(&(c - a)).try_normalize(1e-18)
    };
    let mut edges: HashMap<(u32, u32), Vec<Vector3<f64>>> = HashMap::new();
    for t in &mesh.triangles {
        let Some(t) = t
            .iter()
            .map(|&i| canon.get(i as usize).copied())
            .collect::<Option<Vec<u32>>>()
        else {
            continue;
        };
        let t = [t[0], t[1], t[2]];
        let Some(n) = normal(&t) else { continue };
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push(n);
        }
    }
    let is_feature = |ns: &mut Vec<Vector3<f64>>| {
        // Cancel coincident opposite faces (interfaces between pieces).
        let mut i = 0;
        while i < ns.len() {
            match (i + 1..ns.len()).find(|&j| ns[i].dot(&ns[j]) < -0.9999) {
                Some(j) => {
                    ns.swap_remove(j);
                    ns.swap_remove(i);
                }
                None => i += 1,
            }
        }
        match ns.len() {
            0 => false,
            2 => ns[0].dot(&ns[1]) < cos_limit,
            _ => true,
        }
    };
    let mut out: Vec<((u32, u32), Edge)> = edges
        .into_iter()
        .filter_map(|((a, b), mut ns)| {
            if !is_feature(&mut ns) {
                return None;
            }
            Some(((a, b), [*pos.get(a as usize)?, *pos.get(b as usize)?]))
        })
        .collect();
    out.sort_by_key(|(k, _)| *k);
    out.into_iter().map(|(_, e)| e).collect()
}

/// Edges placed in the world by `pose` and projected by `camera`: line segments in view
/// coordinates, ready for a canvas whose bounds are `[-half_width, half_width]` (scaled by the
/// aspect ratio of the area).
pub fn project_edges(
    edges: &[[Point3<f64>; 2]],
    pose: &Isometry3<f64>,
    camera: &Camera,
) -> Vec<(f64, f64, f64, f64)> {
    edges
        .iter()
        .map(|[a, b]| {
            let (x1, y1) = camera.project(&(pose * a));
            let (x2, y2) = camera.project(&(pose * b));
            (x1, y1, x2, y2)
        })
        .collect()
}
