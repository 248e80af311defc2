//! A convex piece recognised as a *regular loft* (a stack of regular n-gons of the same phase
//! around one axis parallel to z: the peg, the shaft), as a parry shape whose support
//! functions cost O(1) instead of O(vertices).
//!
//! parry's `ConvexPolyhedron` finds its support point by scanning every vertex and its support
//! face by scanning every face: for the 192-vertex peg against the 64 wedges of the bore that
//! scan is a large share of a peg rollout (`docs/decisions.md`, "The regular loft's support
//! functions"). [`RegularLoft`] holds the SAME vertices (the hull's own points, not an
//! idealisation): the azimuth of the direction picks the vertex (or face) index, and its
//! neighbours are checked by their true dot product, so the support point is the exact
//! maximiser over the hull's vertices. Recognition only accepts pieces whose vertices lie within
//! [`LOFT_TOLERANCE`] of the ideal regular stack, far inside the margin that guarantees the
//! neighbour check is exact (checked in `recognise`).
//!
//! Point queries, ray casts and mass properties are delegated to the piece's
//! `ConvexPolyhedron`. Caps (faces with n > 4 vertices) are offered to the contact clipping as
//! the inscribed square with a vertex at the contact's azimuth, as parry does for its
//! cylinder's caps (parry's `ConvexPolyhedron` offers the first four vertices of the face, an
//! arc of 17 degrees of a 64-gon).

use std::f64::consts::TAU;

use rapier3d_f64::parry::bounding_volume::{Aabb, BoundingSphere};
use rapier3d_f64::parry::mass_properties::MassProperties;
use rapier3d_f64::parry::math::{Pose, Real, Vector};
use rapier3d_f64::parry::query::{PointProjection, PointQuery, Ray, RayCast, RayIntersection};
use rapier3d_f64::parry::shape::{
    ConvexPolyhedron, FeatureId, PackedFeatureId, PolygonalFeature, PolygonalFeatureMap, Shape,
    ShapeType, SupportMap, TypedShape,
};

/// Largest deviation (m) of a vertex from the ideal regular stack for a piece to be recognised
/// as a loft: 0.1 um (the part files carry 1 nm of rounding; 0.01 mm would be the scale of the
/// physics).
pub const LOFT_TOLERANCE: f64 = 1e-7;

/// Fewest polygon vertices for which the loft is worth it (the scan of a small hull is cheap).
pub const LOFT_MIN_SEGMENTS: usize = 12;

/// A convex regular loft around an axis parallel to z (see the module documentation).
#[derive(Debug, Clone)]
pub struct RegularLoft {
    /// Vertices per layer.
    n: usize,
    /// The axis (x, y).
    center: [f64; 2],
    /// Azimuth of vertex 0 (rad).
    phase: f64,
    /// Number of layers (>= 2), bottom to top.
    layers: usize,
    /// Vertices, layer-major; vertex k of a layer at azimuth phase + 2 pi k / n.
    points: Vec<Vector>,
    /// Outward unit normal of the quad between layers l and l + 1, segment j (vertices j and
    /// j + 1), at index l n + j.
    band_normals: Vec<Vector>,
    /// The same hull for point and ray queries and mass properties.
    hull: ConvexPolyhedron,
}

fn azimuth_index(a: f64, n: usize) -> f64 {
    a.rem_euclid(TAU) / TAU * n as f64
}

/// atan2(y, x) within 0.004 rad (octant reduction and a quadratic in the ratio): picking a
/// vertex or segment index from it is off by at most one for n < 700, which the neighbour
/// checks absorb. Pure arithmetic, so bit-identical everywhere.
fn approx_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return 0.0;
    }
    let a = lo / hi;
    let mut r = FRAC_PI_4 * a + 0.273 * a * (1.0 - a);
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

impl RegularLoft {
    /// Recognise `points` (the vertices of a convex hull, m) as a regular loft within
    /// [`LOFT_TOLERANCE`]; None when they are not one (the caller keeps the plain hull).
    pub fn recognise(points: &[Vector]) -> Option<RegularLoft> {
        let tol = LOFT_TOLERANCE;
        let total = points.len();
        // Layers: distinct z values (sorted), every layer the same vertex count.
        let mut zs: Vec<f64> = points.iter().map(|p| p.z).collect();
        zs.sort_by(f64::total_cmp);
        let mut levels: Vec<f64> = Vec::new();
        for z in zs {
            match levels.last() {
                Some(&l) if (z - l).abs() <= tol => {}
                _ => levels.push(z),
            }
        }
        let layers = levels.len();
        if layers < 2 || !total.is_multiple_of(layers) {
            return None;
        }
        let n = total / layers;
        // (Above 512 segments the approximate azimuth could miss by more than one index.)
        if !(LOFT_MIN_SEGMENTS..=512).contains(&n) {
            return None;
        }
        let mut by_layer: Vec<Vec<Vector>> = vec![Vec::with_capacity(n); layers];
        for p in points {
            let l = levels.iter().position(|&z| (p.z - z).abs() <= tol)?;
            by_layer[l].push(*p);
        }
        if by_layer.iter().any(|v| v.len() != n) {
            return None;
        }
        // The axis: the mean of all vertices' (x, y).
        let cx = points.iter().map(|p| p.x).sum::<f64>() / total as f64;
        let cy = points.iter().map(|p| p.y).sum::<f64>() / total as f64;
        // Phase: from the vertex of the bottom layer with the smallest azimuth.
        let az = |p: &Vector| (p.y - cy).atan2(p.x - cx);
        let step = TAU / n as f64;
        let phase = by_layer[0]
            .iter()
            .map(|p| az(p).rem_euclid(step))
            .fold(f64::INFINITY, f64::min);
        let mut ordered = vec![Vector::ZERO; total];
        let mut radii = Vec::with_capacity(layers);
        for (l, layer) in by_layer.iter().enumerate() {
            let r = layer
                .iter()
                .map(|p| (p.x - cx).hypot(p.y - cy))
                .sum::<f64>()
                / n as f64;
            if r < 1e-6 {
                return None;
            }
            let mut seen = vec![false; n];
            for p in layer {
                let k = (azimuth_index(az(p) - phase, n).round() as usize) % n;
                let a = phase + step * k as f64;
                let ideal = Vector::new(cx + r * a.cos(), cy + r * a.sin(), levels[l]);
                if seen[k] || (*p - ideal).length() > tol {
                    return None;
                }
                seen[k] = true;
                ordered[l * n + k] = *p;
            }
            radii.push(r);
        }
        // Every layer's vertices are on the hull with the band quads as its faces: the profile
        // r(z) is strictly concave (or a straight prism of two layers).
        for l in 1..layers - 1 {
            let (z0, z1, z2) = (levels[l - 1], levels[l], levels[l + 1]);
            let interp = radii[l - 1] + (radii[l + 1] - radii[l - 1]) * (z1 - z0) / (z2 - z0);
            if radii[l] <= interp + 10.0 * tol {
                return None;
            }
        }
        // The neighbour check is exact while vertex deviations stay far below the sagitta of
        // one segment, r (1 - cos(2 pi / n)).
        let rmin = radii.iter().copied().fold(f64::INFINITY, f64::min);
        if tol > 0.01 * rmin * (1.0 - step.cos()) {
            return None;
        }
        let mut band_normals = Vec::with_capacity((layers - 1) * n);
        for l in 0..layers - 1 {
            for j in 0..n {
                let a = ordered[l * n + j];
                let b = ordered[l * n + (j + 1) % n];
                let d = ordered[(l + 1) * n + j];
                let nrm = (b - a).cross(d - a).try_normalize()?;
                let mid = (a + b) * 0.5 - Vector::new(cx, cy, a.z);
                if nrm.dot(mid) <= 0.0 {
                    return None;
                }
                band_normals.push(nrm);
            }
        }
        let hull = ConvexPolyhedron::from_convex_hull(points)?;
        Some(RegularLoft {
            n,
            center: [cx, cy],
            phase,
            layers,
            points: ordered,
            band_normals,
            hull,
        })
    }

    /// The vertices (layer-major, by azimuth).
    pub fn points(&self) -> &[Vector] {
        &self.points
    }

    /// Vertices per layer and number of layers.
    pub fn dims(&self) -> (usize, usize) {
        (self.n, self.layers)
    }

    /// The index (0..n) of the segment whose azimuth range holds the direction (x, y), up to
    /// one (see [`approx_atan2`]).
    fn segment_of(&self, x: f64, y: f64) -> usize {
        let t = (approx_atan2(y, x) - self.phase) * (self.n as f64 / TAU);
        (t.floor() as isize).rem_euclid(self.n as isize) as usize
    }

    /// The index of the vertex nearest in azimuth to the direction (x, y), up to one.
    fn vertex_of(&self, x: f64, y: f64) -> usize {
        let t = (approx_atan2(y, x) - self.phase) * (self.n as f64 / TAU);
        (t.round() as isize).rem_euclid(self.n as isize) as usize
    }

    /// Index of vertex `k` (any integer) of layer `l`.
    fn vid(&self, l: usize, k: isize) -> usize {
        l * self.n + k.rem_euclid(self.n as isize) as usize
    }

    fn cap_feature(&self, top: bool, azimuth: (f64, f64), out: &mut PolygonalFeature) {
        let n = self.n;
        let l = if top { self.layers - 1 } else { 0 };
        let k0 = self.vertex_of(azimuth.0, azimuth.1) as isize;
        let edge_base = (self.layers * n + (self.layers - 1) * n) as u32 + if top { 4 } else { 0 };
        for i in 0..4 {
            // Counter-clockwise seen from outside: increasing azimuth on top, decreasing below.
            let q = ((i * n + 2) / 4) as isize;
            let k = if top { k0 + q } else { k0 - q };
            let v = self.vid(l, k);
            out.vertices[i] = self.points[v];
            out.vids[i] = PackedFeatureId::vertex(v as u32);
            out.eids[i] = PackedFeatureId::edge(edge_base + i as u32);
        }
        out.fid = PackedFeatureId::face(((self.layers - 1) * n + usize::from(top)) as u32);
        out.num_vertices = 4;
    }

    fn feature(&self, dir: Vector, azimuth: (f64, f64), out: &mut PolygonalFeature) {
        let n = self.n;
        // Best face: a cap, or a band quad of the segments around the direction's azimuth.
        let mut best = if dir.z >= 0.0 {
            (dir.z, None)
        } else {
            (-dir.z, None)
        };
        let top = dir.z >= 0.0;
        if dir.x != 0.0 || dir.y != 0.0 {
            let j0 = self.segment_of(dir.x, dir.y) as isize;
            for dj in -1..=1 {
                let j = (j0 + dj).rem_euclid(n as isize) as usize;
                for l in 0..self.layers - 1 {
                    let d = self.band_normals[l * n + j].dot(dir);
                    if d > best.0 {
                        best = (d, Some((l, j)));
                    }
                }
            }
        }
        match best.1 {
            None => self.cap_feature(top, azimuth, out),
            Some((l, j)) => {
                let j = j as isize;
                let v = [
                    self.vid(l, j),
                    self.vid(l, j + 1),
                    self.vid(l + 1, j + 1),
                    self.vid(l + 1, j),
                ];
                let ln = self.layers * n;
                let (jj, jn) = (j as usize, (j as usize + 1) % n);
                // Ring edges l n + j; vertical edges (layers n) + l n + k.
                let e = [
                    l * n + jj,
                    ln + l * n + jn,
                    (l + 1) * n + jj,
                    ln + l * n + jj,
                ];
                for i in 0..4 {
                    out.vertices[i] = self.points[v[i]];
                    out.vids[i] = PackedFeatureId::vertex(v[i] as u32);
                    out.eids[i] = PackedFeatureId::edge(e[i] as u32);
                }
                out.fid = PackedFeatureId::face((l * n + jj) as u32);
                out.num_vertices = 4;
            }
        }
    }
}

impl SupportMap for RegularLoft {
    fn local_support_point(&self, dir: Vector) -> Vector {
        let n = self.n;
        let k = if dir.x != 0.0 || dir.y != 0.0 {
            self.vertex_of(dir.x, dir.y)
        } else {
            0
        };
        let ks = [(k + n - 1) % n, k, (k + 1) % n];
        let mut best = self.points[k];
        let mut best_dot = best.dot(dir);
        for layer in self.points.chunks_exact(n) {
            for &kk in &ks {
                let p = layer[kk];
                let d = p.dot(dir);
                if d > best_dot {
                    best_dot = d;
                    best = p;
                }
            }
        }
        best
    }
}

impl PolygonalFeatureMap for RegularLoft {
    fn local_support_feature(&self, dir: Vector, out_feature: &mut PolygonalFeature) {
        self.feature(dir, (dir.x, dir.y), out_feature);
    }

    fn local_support_feature_toward(
        &self,
        dir: Vector,
        hint: Vector,
        out_feature: &mut PolygonalFeature,
    ) {
        let (hx, hy) = (hint.x - self.center[0], hint.y - self.center[1]);
        let az = if hx.hypot(hy) > 1e-9 {
            (hx, hy)
        } else {
            (dir.x, dir.y)
        };
        self.feature(dir, az, out_feature);
    }
}

impl PointQuery for RegularLoft {
    fn project_local_point(&self, pt: Vector, solid: bool) -> PointProjection {
        self.hull.project_local_point(pt, solid)
    }

    fn project_local_point_and_get_feature(&self, pt: Vector) -> (PointProjection, FeatureId) {
        self.hull.project_local_point_and_get_feature(pt)
    }
}

impl RayCast for RegularLoft {
    fn cast_local_ray_and_get_normal(
        &self,
        ray: &Ray,
        max_time_of_impact: Real,
        solid: bool,
    ) -> Option<RayIntersection> {
        self.hull
            .cast_local_ray_and_get_normal(ray, max_time_of_impact, solid)
    }
}

impl Shape for RegularLoft {
    fn compute_local_aabb(&self) -> Aabb {
        self.hull.local_aabb()
    }

    fn compute_local_bounding_sphere(&self) -> BoundingSphere {
        self.hull.local_bounding_sphere()
    }

    fn clone_dyn(&self) -> Box<dyn Shape> {
        Box::new(self.clone())
    }

    fn scale_dyn(&self, scale: Vector, num_subdivisions: u32) -> Option<Box<dyn Shape>> {
        self.hull.scale_dyn(scale, num_subdivisions)
    }

    /// The exact AABB of the posed vertices from six support points (O(1) each).
    fn compute_aabb(&self, position: &Pose) -> Aabb {
        let r = position.rotation;
        let mut mins = Vector::ZERO;
        let mut maxs = Vector::ZERO;
        for i in 0..3 {
            let mut e = Vector::ZERO;
            e[i] = 1.0;
            let local = r.inverse() * e;
            maxs[i] = (r * self.local_support_point(local))[i];
            mins[i] = (r * self.local_support_point(-local))[i];
        }
        Aabb::new(mins + position.translation, maxs + position.translation)
    }

    fn mass_properties(&self, density: Real) -> MassProperties {
        self.hull.mass_properties(density)
    }

    fn is_convex(&self) -> bool {
        true
    }

    fn shape_type(&self) -> ShapeType {
        ShapeType::Custom
    }

    fn as_typed_shape(&self) -> TypedShape<'_> {
        TypedShape::Custom(self)
    }

    fn ccd_thickness(&self) -> Real {
        self.hull.ccd_thickness()
    }

    fn ccd_angular_thickness(&self) -> Real {
        self.hull.ccd_angular_thickness()
    }

    fn as_support_map(&self) -> Option<&dyn SupportMap> {
        Some(self as &dyn SupportMap)
    }

    fn as_polygonal_feature_map(&self) -> Option<(&dyn PolygonalFeatureMap, Real)> {
        Some((self as &dyn PolygonalFeatureMap, 0.0))
    }
}
