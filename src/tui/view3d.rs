//! A 3D wireframe on a Braille canvas: an orbiting camera, orthographic projection, and the
//! feature edges of a mesh (edges between faces that meet at an angle, plus boundary edges),
//! so a hole block reads as a block with a hole and not as a cloud of triangles.

use crossterm::event::{KeyCode, KeyEvent};
use nalgebra::{Point3, Vector3};

use crate::cad::Mesh;

/// A line segment between two points (m).
pub type Edge = [Point3<f64>; 2];

/// An orbit camera around a target point: yaw about the world z axis, pitch above the x-y
/// plane, and a zoom over the view that fits the scene in its box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Point the camera looks at (m, world): the scene's centre, so orbit and zoom keep it
    /// in the middle of the box.
    pub target: Point3<f64>,
    /// Rotation about the world z axis (rad).
    pub yaw: f64,
    /// Elevation above the x-y plane (rad), within (-pi/2, pi/2).
    pub pitch: f64,
    /// Magnification over the fitted view: 1 shows the whole scene just inside its box, 2
    /// twice as close. Within [`Camera::ZOOM_RANGE`].
    pub zoom: f64,
}

impl Camera {
    /// The zoom's bounds: from ten times farther than the fit to a hundred times closer.
    pub const ZOOM_RANGE: (f64, f64) = (0.1, 100.0);

    /// A camera looking at `target` from the front-right and above, fitted (zoom 1).
    pub fn looking_at(target: Point3<f64>) -> Camera {
        Camera {
            target,
            yaw: -0.6,
            pitch: 0.45,
            zoom: 1.0,
        }
    }

    /// Turn the camera by `d_yaw` and `d_pitch` (rad), keeping the pitch within +-85 degrees.
    pub fn orbit(&mut self, d_yaw: f64, d_pitch: f64) {
        self.yaw = (self.yaw + d_yaw).rem_euclid(std::f64::consts::TAU);
        self.pitch = (self.pitch + d_pitch).clamp(-1.48, 1.48);
    }

    /// Zoom by `factor` (< 1 closer: the view's width is multiplied by it).
    pub fn zoom(&mut self, factor: f64) {
        let (lo, hi) = Self::ZOOM_RANGE;
        self.zoom = (self.zoom / factor).clamp(lo, hi);
    }

    /// The canvas bounds (`[x0, x1]`, `[y0, y1]`, m) of a box of `cols` x `rows` cells that
    /// show the view points `points` (from [`Camera::project`]) centred, with a 10% margin at
    /// zoom 1: a terminal cell is about twice as tall as wide, so the bounds keep the box's
    /// aspect and the picture undistorted.
    pub fn fit(
        &self,
        points: impl Iterator<Item = (f64, f64)>,
        cols: u16,
        rows: u16,
    ) -> ([f64; 2], [f64; 2]) {
        let (mut lo, mut hi) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for (x, y) in points {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        if !lo.0.is_finite() {
            (lo, hi) = ((0.0, 0.0), (0.0, 0.0));
        }
        let (cx, cy) = ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0);
        let (ex, ey) = ((hi.0 - lo.0) / 2.0, (hi.1 - lo.1) / 2.0);
        let aspect = cols.max(1) as f64 / (2.0 * rows.max(1) as f64);
        let yh = (ey * 1.1).max(ex * 1.1 / aspect).max(0.005) / self.zoom;
        let xh = yh * aspect;
        ([cx - xh, cx + xh], [cy - yh, cy + yh])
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

/// Orbit step of one arrow key (rad).
pub const ORBIT_STEP: f64 = 0.12;
/// Zoom factor of one `+`.
pub const ZOOM_STEP: f64 = 0.8;

/// The 3D view of the Task and Plan screens: the camera shown and where `0` puts it back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View3d {
    /// The camera the wireframes are drawn with (default: looking at the origin, fitted).
    pub camera: Camera,
    /// Where `0` puts the camera back: the loaded scene's centre, fitted.
    pub home: Camera,
}

impl Default for View3d {
    fn default() -> Self {
        View3d {
            camera: Camera::looking_at(Point3::origin()),
            home: Camera::looking_at(Point3::origin()),
        }
    }
}

impl View3d {
    /// The camera's keys: the arrows and hjkl orbit it by [`ORBIT_STEP`], `+` (`=`) and `-`
    /// zoom by [`ZOOM_STEP`], `0` puts it home; any other key leaves it.
    pub fn key(&mut self, key: KeyEvent) {
        match key.code {
            KeyCode::Left | KeyCode::Char('h') => self.camera.orbit(-ORBIT_STEP, 0.0),
            KeyCode::Right | KeyCode::Char('l') => self.camera.orbit(ORBIT_STEP, 0.0),
            KeyCode::Up | KeyCode::Char('k') => self.camera.orbit(0.0, ORBIT_STEP),
            KeyCode::Down | KeyCode::Char('j') => self.camera.orbit(0.0, -ORBIT_STEP),
            KeyCode::Char('+') | KeyCode::Char('=') => self.camera.zoom(ZOOM_STEP),
            KeyCode::Char('-') => self.camera.zoom(1.0 / ZOOM_STEP),
            KeyCode::Char('0') => self.camera = self.home,
            _ => {}
        }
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
