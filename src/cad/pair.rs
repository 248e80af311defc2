//! The grasped part against the fixed part, on their collision geometry alone (no arm, no
//! table): distances, shape casts, and the straight motions that take the grasped part out of
//! the fixed one. The planner's disassembly search ([`slide`] over [`candidates`]) and the
//! drafting of a task from CAD ([`find_pull_out`]) both work on a [`PartPair`].

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::{Pose, Rot3, Vec3};
use parry3d_f64::query::{self, ShapeCastOptions};
use parry3d_f64::shape::SharedShape;

use super::types::PartGeometry;

/// Why a part's collision geometry has no parry shape.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A piece's points are all on a plane or a line.
    #[error(
        "collision piece '{what}' has no convex hull ({points} points, all coplanar or collinear)"
    )]
    Degenerate {
        /// The piece's name.
        what: String,
        /// How many points it had.
        points: usize,
    },
    /// Neither convex pieces nor a valid trimesh.
    #[error("no collision geometry (0 pieces and an invalid trimesh)")]
    Empty,
}

impl PartGeometry {
    /// One parry shape per convex piece (in the part frame), or the trimesh when there are no
    /// pieces: what the planner's world and [`PartPair`] check.
    pub fn collision_shapes(&self) -> Result<Vec<SharedShape>, ShapeError> {
        let v = |p: &nalgebra::Point3<f64>| Vec3::new(p.x, p.y, p.z);
        let mut out = Vec::new();
        for p in &self.pieces {
            let pts: Vec<Vec3> = p.points.iter().map(v).collect();
            let s = SharedShape::convex_mesh(pts.clone(), &p.faces)
                .or_else(|| SharedShape::convex_hull(&pts))
                .ok_or_else(|| ShapeError::Degenerate {
                    what: p.name.clone(),
                    points: pts.len(),
                })?;
            out.push(s);
        }
        if out.is_empty() {
            let pts: Vec<Vec3> = self.mesh.vertices.iter().map(v).collect();
            let s = SharedShape::trimesh(pts, self.mesh.triangles.clone())
                .map_err(|_| ShapeError::Empty)?;
            out.push(s);
        }
        Ok(out)
    }
}

/// Converts a nalgebra isometry to parry's pose.
fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.into_inner();
    Pose::from_parts(
        Vec3::new(t.x, t.y, t.z),
        Rot3::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

fn aabb_distance(a: &Aabb, b: &Aabb) -> f64 {
    let dx = (b.mins.x - a.maxs.x).max(a.mins.x - b.maxs.x).max(0.0);
    let dy = (b.mins.y - a.maxs.y).max(a.mins.y - b.maxs.y).max(0.0);
    let dz = (b.mins.z - a.maxs.z).max(a.mins.z - b.maxs.z).max(0.0);
    (dx * dx + dy * dy + dz * dz).sqrt()
}

/// The grasped part's shapes (in its own frame) against the fixed part's (at `fixed_pose`),
/// with the penetration accepted as resting contact.
#[derive(Clone)]
pub struct PartPair {
    part: Vec<SharedShape>,
    fixed: Vec<SharedShape>,
    fixed_pose: Pose,
    touch_tolerance: f64,
}

impl PartPair {
    /// The pair from the two parts' shapes, the fixed part at `fixed_pose`; penetration up to
    /// `touch_tolerance` (m) is touching, not collision.
    pub fn new(
        part: Vec<SharedShape>,
        fixed: Vec<SharedShape>,
        fixed_pose: &Isometry3<f64>,
        touch_tolerance: f64,
    ) -> PartPair {
        PartPair {
            part,
            fixed,
            fixed_pose: to_pose(fixed_pose),
            touch_tolerance,
        }
    }

    /// The pair from the two parts' collision geometry, the fixed part's mesh frame as the
    /// pair's frame (so poses of the grasped part are relative to the fixed part).
    pub fn from_geometry(
        grasped: &PartGeometry,
        fixed: &PartGeometry,
        touch_tolerance: f64,
    ) -> Result<PartPair, ShapeError> {
        Ok(PartPair::new(
            grasped.collision_shapes()?,
            fixed.collision_shapes()?,
            &Isometry3::identity(),
            touch_tolerance,
        ))
    }

    /// Moves the fixed part to `pose`.
    pub fn set_fixed_pose(&mut self, pose: &Isometry3<f64>) {
        self.fixed_pose = to_pose(pose);
    }

    /// Distance between the grasped part at `part_world` and the fixed part (m), capped at
    /// `cap` (pieces whose AABBs are farther apart are skipped); `None` when they penetrate
    /// deeper than the touch tolerance.
    pub fn distance(&self, part_world: &Isometry3<f64>, cap: f64) -> Option<f64> {
        let pa = to_pose(part_world);
        let pb = self.fixed_pose;
        let mut best = f64::INFINITY;
        for sa in &self.part {
            for sb in &self.fixed {
                let lb = aabb_distance(&sa.compute_aabb(&pa), &sb.compute_aabb(&pb));
                // Skip pieces provably farther than the closest so far (never overlapping ones:
                // they may penetrate).
                if lb > 0.0 && lb >= best.min(cap) {
                    continue;
                }
                let d = query::distance(&pa, &**sa, &pb, &**sb)
                    .map(|d| d.distance)
                    .unwrap_or(0.0);
                if d <= 0.0 {
                    let depth = match query::contact(&pa, &**sa, &pb, &**sb, 0.0) {
                        Ok(Some(c)) => (-c.dist).max(0.0),
                        Ok(None) => 0.0,
                        Err(_) => f64::INFINITY,
                    };
                    if depth > self.touch_tolerance {
                        return None;
                    }
                }
                best = best.min(d.max(0.0));
            }
        }
        Some(best.min(cap))
    }

    /// The translation along `dir` (unit) after which the grasped part, starting at
    /// `part_world`, lies entirely beyond the fixed part (the two separated by a slab normal to
    /// `dir`): `max over fixed points of p.dir - min over part points of p.dir` (m; may be
    /// negative when already beyond). Exact for convex pieces, an upper bound for a trimesh.
    pub fn slab_travel(&self, part_world: &Isometry3<f64>, dir: &Unit<Vector3<f64>>) -> f64 {
        // A rotation taking `dir` to +z: AABBs in that frame give the projections on `dir`.
        let rot = UnitQuaternion::rotation_between(&dir.into_inner(), &Vector3::z())
            .unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        let r = to_pose(&Isometry3::from_parts(Translation3::identity(), rot));
        let pp = to_pose(part_world);
        let fixed_max = self
            .fixed
            .iter()
            .map(|s| s.compute_aabb(&(r * self.fixed_pose)).maxs.z)
            .fold(f64::NEG_INFINITY, f64::max);
        let part_min = self
            .part
            .iter()
            .map(|s| s.compute_aabb(&(r * pp)).mins.z)
            .fold(f64::INFINITY, f64::min);
        fixed_max - part_min
    }

    /// First contact of the grasped part, translated from `part_world` along `dir` (unit) by
    /// up to `max_travel` (m), with the fixed part: the travel at impact, or `None` when the
    /// whole translation is free. Shape casting (time of impact) per piece pair; contacts at
    /// the start that separate along `dir` are not impacts.
    pub fn cast(
        &self,
        part_world: &Isometry3<f64>,
        dir: &Unit<Vector3<f64>>,
        max_travel: f64,
    ) -> Option<f64> {
        let pa = to_pose(part_world);
        let v = Vec3::new(dir.x, dir.y, dir.z);
        let opts = ShapeCastOptions {
            max_time_of_impact: max_travel,
            target_distance: 0.0,
            stop_at_penetration: false,
            compute_impact_geometry_on_penetration: false,
        };
        let mut first: Option<f64> = None;
        for sa in &self.part {
            for sb in &self.fixed {
                let hit =
                    query::cast_shapes(&pa, v, &**sa, &self.fixed_pose, Vec3::ZERO, &**sb, opts);
                let t = match hit {
                    Ok(Some(h)) => h.time_of_impact,
                    Ok(None) => continue,
                    // A pair parry cannot cast: treat as blocked at once (never loosen).
                    Err(_) => 0.0,
                };
                first = Some(first.map_or(t, |f: f64| f.min(t)));
            }
        }
        first
    }
}

/// A candidate direction and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The direction (unit, in the pair's frame).
    pub dir: Unit<Vector3<f64>>,
    /// Where it came from ("goal.axis", "grasped part +x axis", ...).
    pub source: String,
}

/// Directions to try, in order: `first` (directions in the fixed part's frame, with their
/// sources), the part's axes at the goal, the fixed part's axes (its opening is along one of
/// them for every built-in task), then `sampled` directions spread evenly on the sphere (a
/// Fibonacci lattice: deterministic, no randomness). Duplicates are dropped.
pub fn candidates(
    first: &[(Vector3<f64>, String)],
    fixed_pose: &Isometry3<f64>,
    goal_pose: &Isometry3<f64>,
    sampled: usize,
) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    let mut add = |v: Vector3<f64>, source: String| {
        if let Some(d) = Unit::try_new(v, 1e-12)
            && !out.iter().any(|c| c.dir.dot(&d) > 1.0 - 1e-9)
        {
            out.push(Candidate { dir: d, source });
        }
    };
    for (v, source) in first {
        add(fixed_pose.rotation * v, source.clone());
    }
    let names = ["+x", "-x", "+y", "-y", "+z", "-z"];
    let axes = [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ];
    for (a, n) in axes.iter().zip(names) {
        add(goal_pose.rotation * a, format!("grasped part {n} axis"));
    }
    for (a, n) in axes.iter().zip(names) {
        add(fixed_pose.rotation * a, format!("fixed part {n} axis"));
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for k in 0..sampled {
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / sampled as f64;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = golden * k as f64;
        add(
            Vector3::new(r * phi.cos(), r * phi.sin(), z),
            format!("sampled direction #{k}"),
        );
    }
    out
}

/// Outcome of sliding the grasped part (alone, without the arm) along a direction.
#[derive(Debug, Clone, PartialEq)]
pub enum Slide {
    /// Freed by the margin after this travel (m).
    Freed(f64),
    /// Penetrates the fixed part after this travel (m).
    Blocked(f64),
    /// Still within the margin after the longest travel tried (m).
    NotFreed(f64),
}

/// Slide the grasped part from `goal` along `dir` until it is beyond the fixed part by
/// `cfg.margin`, travelling at most `cfg.max_travel` (`cfg.sampled` is not read): the travel
/// is the slab travel (the part's lowest point along `dir` passes the fixed part's highest by
/// the margin, so the distance is at least the margin), and the translation is checked by a
/// discrete check at `cfg.resolution` (the first step, where the part may rest on the fixed
/// part) and shape casting for the rest.
pub fn slide(
    pair: &PartPair,
    goal: &Isometry3<f64>,
    dir: &Unit<Vector3<f64>>,
    cfg: &PullOutConfig,
) -> Slide {
    let (margin, max_travel, resolution) = (cfg.margin, cfg.max_travel, cfg.resolution);
    if pair.distance(goal, margin).is_none() {
        return Slide::Blocked(0.0);
    }
    let length = (pair.slab_travel(goal, dir) + margin).max(resolution);
    if length > max_travel {
        return Slide::NotFreed(max_travel);
    }
    let first = Translation3::from(dir.into_inner() * resolution) * goal;
    if pair.distance(&first, margin).is_none() {
        return Slide::Blocked(resolution);
    }
    if let Some(t) = pair.cast(&first, dir, length - resolution) {
        return Slide::Blocked(resolution + t);
    }
    let end = Translation3::from(dir.into_inner() * length) * goal;
    match pair.distance(&end, margin) {
        Some(d) if d >= margin * (1.0 - 1e-9) => Slide::Freed(length),
        Some(_) => Slide::NotFreed(length),
        None => Slide::Blocked(length),
    }
}

/// Settings of [`find_pull_out`] (m).
#[derive(Debug, Clone, PartialEq)]
pub struct PullOutConfig {
    /// The motion must take the part this far from the fixed part (m). Default 5e-3, the
    /// planner's `retreat_margin`.
    pub margin: f64,
    /// Longest motion tried (m). Default 0.3, the planner's `max_retreat`.
    pub max_travel: f64,
    /// Resolution of the first step off resting contact (m). Default 0.05e-3.
    pub resolution: f64,
    /// Evenly spread directions tried after the axes and face normals. Default 64.
    pub sampled: usize,
}

impl Default for PullOutConfig {
    fn default() -> Self {
        PullOutConfig {
            margin: 5e-3,
            max_travel: 0.3,
            resolution: 0.05e-3,
            sampled: 64,
        }
    }
}

/// The direction in which the grasped part comes out of the fixed part.
#[derive(Debug, Clone, PartialEq)]
pub struct PullOut {
    /// The direction (unit, in the pair's frame).
    pub axis: Unit<Vector3<f64>>,
    /// The candidate it was refined from.
    pub source: String,
    /// The constrained stretch (m): how far the part travels along `axis` before it is
    /// `margin` away from the fixed part.
    pub stretch: f64,
    /// Full insertion depth along `axis` (m): the slab travel, from where the part's leading
    /// face passes the fixed part's outermost point to the goal.
    pub depth: f64,
    /// How many candidate directions were tried.
    pub tried: usize,
    /// How many candidates freed the part.
    pub freed: usize,
}

/// The travel along `dir` from `goal` after which the part is first at least `margin` from the
/// fixed part (m), sampled every `step`, up to `length`.
fn constrained_stretch(
    pair: &PartPair,
    goal: &Isometry3<f64>,
    dir: &Unit<Vector3<f64>>,
    margin: f64,
    length: f64,
    step: f64,
) -> f64 {
    let n = (length / step).ceil() as usize;
    for k in 0..=n {
        let t = (k as f64 * step).min(length);
        let at = Translation3::from(dir.into_inner() * t) * goal;
        if pair.distance(&at, margin).is_some_and(|d| d >= margin) {
            return t;
        }
    }
    length
}

/// Unit vectors `(e1, e2)` normal to `a` with `e1` the projection of `hint` (or of y, when
/// `hint` is nearly parallel to `a`).
pub fn normal_basis(
    a: &Unit<Vector3<f64>>,
    hint: &Vector3<f64>,
) -> (Unit<Vector3<f64>>, Unit<Vector3<f64>>) {
    let proj = |v: &Vector3<f64>| v - a.into_inner() * a.dot(v);
    let e1 = Unit::try_new(proj(hint), 1e-6)
        .or_else(|| Unit::try_new(proj(&Vector3::y()), 1e-6))
        .unwrap_or_else(|| Unit::new_normalize(proj(&Vector3::z())));
    let e2 = Unit::new_normalize(a.cross(&e1));
    (e1, e2)
}

/// The face normals of the part's convex pieces (in its frame), largest faces first, and the
/// principal axes of its vertices, both signs: where a prismatic part's insertion axis lies.
fn shape_directions(part: &PartGeometry) -> Vec<(Vector3<f64>, String)> {
    let mut faces: Vec<(f64, Vector3<f64>)> = Vec::new();
    for p in &part.pieces {
        for f in &p.faces {
            let [a, b, c] = f.map(|i| p.points[i as usize]);
            let n = (b - a).cross(&(c - a));
            let area = 0.5 * n.norm();
            if area > 0.0 {
                // Coplanar triangles (a polygon's fan) count as one face.
                let n = n / (2.0 * area);
                match faces.iter_mut().find(|(_, m)| m.dot(&n) > 1.0 - 1e-9) {
                    Some(f) => f.0 += area,
                    None => faces.push((area, n)),
                }
            }
        }
    }
    faces.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut out: Vec<(Vector3<f64>, String)> = Vec::new();
    for (k, (_, n)) in faces.iter().enumerate().take(24) {
        out.push((-n, format!("against face normal #{k} of the grasped part")));
        out.push((*n, format!("face normal #{k} of the grasped part")));
    }
    let verts = &part.mesh.vertices;
    if !verts.is_empty() {
        let c = verts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / verts.len() as f64;
        let cov = verts
            .iter()
            .map(|p| (p.coords - c) * (p.coords - c).transpose())
            .sum::<nalgebra::Matrix3<f64>>();
        let eig = cov.symmetric_eigen();
        for k in 0..3 {
            let v: Vector3<f64> = eig.eigenvectors.column(k).into();
            out.push((v, format!("principal axis #{k} of the grasped part")));
            out.push((
                -v,
                format!("principal axis #{k} of the grasped part, reversed"),
            ));
        }
    }
    out
}

/// Find the direction in which the grasped part (`grasped`, at `goal` relative to the fixed
/// part in `pair`'s frame) can be pulled straight out of the fixed part: every candidate (the
/// axes, the grasped part's face normals and principal axes, `cfg.sampled` directions on the
/// sphere) is slid out with [`slide`]; of those that free it, the one with the longest
/// constrained stretch is centred in its cone of free directions (bisection on two normal
/// planes, twice), so a small clearance and a sampled start still give the fit's axis. `None`
/// when no candidate frees the part.
pub fn find_pull_out(
    pair: &PartPair,
    grasped: &PartGeometry,
    goal: &Isometry3<f64>,
    cfg: &PullOutConfig,
) -> Option<PullOut> {
    let first: Vec<(Vector3<f64>, String)> = shape_directions(grasped)
        .into_iter()
        .map(|(v, s)| (goal.rotation * v, s))
        .collect();
    // The axes first (exact for the common case), then the shape's own directions.
    let mut cands = candidates(&[], &Isometry3::identity(), goal, 0);
    cands.extend(candidates(
        &first,
        &Isometry3::identity(),
        goal,
        cfg.sampled,
    ));
    let mut seen: Vec<Candidate> = Vec::new();
    for c in cands {
        if !seen.iter().any(|s| s.dir.dot(&c.dir) > 1.0 - 1e-9) {
            seen.push(c);
        }
    }
    let free = |d: &Unit<Vector3<f64>>| matches!(slide(pair, goal, d, cfg), Slide::Freed(_));
    let mut best: Option<(f64, Candidate)> = None;
    let mut freed = 0;
    for c in &seen {
        if let Slide::Freed(length) = slide(pair, goal, &c.dir, cfg) {
            freed += 1;
            let s = constrained_stretch(pair, goal, &c.dir, cfg.margin, length, 0.5e-3);
            if best.as_ref().is_none_or(|(b, _)| s > *b + 1e-9) {
                best = Some((s, c.clone()));
            }
        }
    }
    let (_, chosen) = best?;
    // Centre the direction in its free cone: on each of two normal planes, the largest free
    // tilt each way (bisection, up to 0.2 rad), then tilt by half their difference.
    let mut axis = chosen.dir;
    for _ in 0..2 {
        for k in 0..2 {
            let (e1, e2) = normal_basis(&axis, &Vector3::x());
            let e = if k == 0 { e1 } else { e2 };
            let tilt = |a: f64| {
                Unit::new_normalize(axis.into_inner() * a.cos() + e.into_inner() * a.sin())
            };
            let reach = |sign: f64| {
                let cap = 0.2;
                if free(&tilt(sign * cap)) {
                    return cap;
                }
                let (mut lo, mut hi) = (0.0, cap);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    if free(&tilt(sign * mid)) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                lo
            };
            let (plus, minus) = (reach(1.0), reach(-1.0));
            axis = tilt(0.5 * (plus - minus));
        }
    }
    // A refinement that only moves the candidate by bisection noise keeps the candidate.
    if axis.dot(&chosen.dir) > (1e-5f64).cos() {
        axis = chosen.dir;
    }
    let length = match slide(pair, goal, &axis, cfg) {
        Slide::Freed(l) => l,
        _ => {
            axis = chosen.dir;
            cfg.max_travel
        }
    };
    let stretch = constrained_stretch(pair, goal, &axis, cfg.margin, length, 0.5e-3);
    Some(PullOut {
        axis,
        source: chosen.source,
        stretch,
        depth: pair.slab_travel(goal, &axis),
        tried: seen.len(),
        freed,
    })
}
