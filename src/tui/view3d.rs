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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cad::MeshGroup;

    fn cube() -> Mesh {
        let v: Vec<Point3<f64>> = (0..8)
            .map(|i| Point3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        Mesh {
            vertices: v,
            groups: vec![MeshGroup {
                name: String::new(),
                start: 0,
                end: t.len(),
            }],
            triangles: t,
        }
    }

    #[test]
    fn a_cube_has_twelve_feature_edges() {
        // The diagonals of the faces are flat edges and must not be drawn.
        assert_eq!(feature_edges(&cube(), 20.0).len(), 12);
    }

    #[test]
    fn two_cubes_sharing_a_face_draw_as_one_box() {
        // A 2 x 1 x 1 box made of two unit cubes, each with its own vertices: the shared face
        // is inside and must vanish, leaving the box's 12 edges (its long edges split in two,
        // so 4 + 4 + 4 * 2 = 16 segments) and no edge around the interface square.
        let a = cube();
        let mut m = cube();
        let n = m.vertices.len() as u32;
        m.vertices
            .extend(a.vertices.iter().map(|p| Point3::new(p.x + 1.0, p.y, p.z)));
        m.triangles
            .extend(a.triangles.iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
        let e = feature_edges(&m, 20.0);
        assert_eq!(e.len(), 16);
        let on_interface = |p: &Point3<f64>| (p.x - 1.0).abs() < 1e-12;
        // Segments lying in the plane x = 1 would be the interface square's sides.
        assert!(!e.iter().any(|[p, q]| on_interface(p) && on_interface(q)));
    }

    #[test]
    fn projection_is_orthographic_and_orbits_about_the_target() {
        let mut c = Camera {
            target: Point3::origin(),
            yaw: 0.0,
            pitch: 0.0,
            half_width: 1.0,
        };
        // Looking along +y: x is to the right, z is up.
        assert_eq!(c.project(&Point3::new(1.0, 0.0, 0.0)), (1.0, 0.0));
        assert_eq!(c.project(&Point3::new(0.0, 0.0, 1.0)), (0.0, 1.0));
        // Depth does not change the picture.
        assert_eq!(
            c.project(&Point3::new(0.3, 5.0, 0.2)),
            c.project(&Point3::new(0.3, -5.0, 0.2))
        );
        // From straight above (pitch 90 deg), y points up on screen.
        c.pitch = std::f64::consts::FRAC_PI_2;
        let (x, y) = c.project(&Point3::new(0.0, 1.0, 0.0));
        assert!(x.abs() < 1e-12 && (y - 1.0).abs() < 1e-12, "{x} {y}");
        c.orbit(0.0, 1.0);
        assert!(c.pitch <= 1.48);
        c.zoom(1e-9);
        assert_eq!(c.half_width, 0.005);
    }
}
