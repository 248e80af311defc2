//! Measuring a part along an axis: where its collision geometry is solid on the axis (a peg, a
//! shaft) and where it leaves a bore around it (a hole, a gear's bore), with the diameter of
//! each stretch. This is how `fitbench show` reports a task's fit dimensions from the CAD
//! itself rather than from what the task file claims.

use nalgebra::{Point3, Unit, Vector3};
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::query::Ray;
use serde::Serialize;

use super::types::PartGeometry;

/// What the axis passes through over one stretch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AxialKind {
    /// The axis is inside the part (a peg, a shaft, a slab).
    Solid,
    /// The axis is outside the part and the part closes around it in every direction (a bore).
    Bore,
}

/// One stretch of the axis over which the part's cross-section is the same.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxialSegment {
    /// Solid or bore.
    pub kind: AxialKind,
    /// Start of the stretch along the axis, from the part's first point on it (mm).
    pub from_mm: f64,
    /// End of the stretch (mm).
    pub to_mm: f64,
    /// Mean diameter over the stretch (mm): twice the mean distance from the axis to the
    /// surface, over directions around the axis.
    pub diameter_mm: f64,
}

impl AxialSegment {
    /// Length of the stretch (mm).
    pub fn length_mm(&self) -> f64 {
        self.to_mm - self.from_mm
    }
}

/// Directions around the axis used for each cross-section.
const DIRECTIONS: usize = 128;

/// The axial profile of `part` along the line through `origin` with direction `axis` (part
/// frame, m), sampled every `step` m. Stretches where the part is open on some side (neither
/// solid on the axis nor closed around it) are left out; stretches shorter than two samples
/// are dropped; neighbouring samples whose diameters differ by less than 0.2 mm merge.
pub fn axial_profile(
    part: &PartGeometry,
    origin: &Point3<f64>,
    axis: &Unit<Vector3<f64>>,
    step: f64,
) -> Vec<AxialSegment> {
    let verts = &part.mesh.vertices;
    if verts.is_empty() || step.is_nan() || step <= 0.0 {
        return Vec::new();
    }
    let t_of = |p: &Point3<f64>| (p - origin).dot(axis);
    let (tmin, tmax) = verts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(t_of(p)), b.max(t_of(p)))
        });
    let reach = verts
        .iter()
        .map(|p| (p - origin).norm())
        .fold(0.0, f64::max)
        * 2.0
        + 1.0;
    let shape = part.to_parry_shape();
    let pose = Pose::IDENTITY;
    // An orthonormal basis (u, v) of the plane normal to the axis.
    let a = axis.into_inner();
    let helper = if a.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = a.cross(&helper).normalize();
    let v = a.cross(&u);
    let g = |p: Vector3<f64>| Vector::new(p.x, p.y, p.z);
    let n = ((tmax - tmin) / step).floor() as usize;
    let mut samples: Vec<(f64, AxialKind, f64)> = Vec::with_capacity(n);
    for k in 0..n {
        let t = tmin + (k as f64 + 0.5) * step;
        let c = origin.coords + a * t;
        let solid = shape.contains_point(&pose, g(c));
        let mut sum = 0.0;
        let mut hits = 0;
        for i in 0..DIRECTIONS {
            let ang = i as f64 * std::f64::consts::TAU / DIRECTIONS as f64;
            let d = u * ang.cos() + v * ang.sin();
            let r = if solid {
                // From outside towards the axis: the first hit is the outer surface.
                let ray = Ray::new(g(c + d * reach), g(-d));
                shape
                    .cast_ray(&pose, &ray, reach, true)
                    .map(|toi| reach - toi)
            } else {
                let ray = Ray::new(g(c), g(d));
                shape.cast_ray(&pose, &ray, reach, true)
            };
            if let Some(r) = r {
                sum += r;
                hits += 1;
            }
        }
        if hits == DIRECTIONS {
            let kind = if solid {
                AxialKind::Solid
            } else {
                AxialKind::Bore
            };
            samples.push((t, kind, 2.0 * sum / DIRECTIONS as f64));
        } else {
            samples.push((t, AxialKind::Solid, f64::NAN));
        }
    }
    let mut out: Vec<(AxialSegment, usize)> = Vec::new();
    for (t, kind, d) in samples {
        let (from, to) = ((t - step / 2.0 - tmin) * 1e3, (t + step / 2.0 - tmin) * 1e3);
        if d.is_nan() {
            out.push((
                AxialSegment {
                    kind,
                    from_mm: from,
                    to_mm: to,
                    diameter_mm: f64::NAN,
                },
                1,
            ));
            continue;
        }
        let d = d * 1e3;
        match out.last_mut() {
            Some((seg, count))
                if seg.kind == kind
                    && !seg.diameter_mm.is_nan()
                    && (seg.diameter_mm - d).abs() < 0.2 =>
            {
                seg.diameter_mm = (seg.diameter_mm * *count as f64 + d) / (*count as f64 + 1.0);
                seg.to_mm = to;
                *count += 1;
            }
            _ => out.push((
                AxialSegment {
                    kind,
                    from_mm: from,
                    to_mm: to,
                    diameter_mm: d,
                },
                1,
            )),
        }
    }
    out.into_iter()
        .filter(|(s, c)| *c >= 2 && !s.diameter_mm.is_nan())
        .map(|(s, _)| s)
        .collect()
}

/// The diametral clearance of a fit, measured on the collision geometry at the goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FitClearance {
    /// The smallest diametral clearance across the axis (mm): over directions normal to the
    /// axis, the free travel of the grasped part one way plus the other way.
    pub diametral_mm: f64,
    /// The direction it was found in (unit, the fixed part's frame).
    pub direction: [f64; 3],
    /// The largest over the same directions (mm): a round fit has about the same, a square
    /// one `sqrt(2)` times the smallest (across its corners).
    pub widest_mm: f64,
}

/// Directions across the axis (over half a turn; each is measured both ways).
const CLEARANCE_DIRECTIONS: usize = 90;

/// The diametral clearance of the grasped part at `goal` (relative to the fixed part, in
/// `pair`'s frame) across `axis` (the direction it comes out in, unit): the part is lifted
/// 0.5 mm (at most a quarter of `depth`, m) off its resting contact along `axis`, then for each
/// of `CLEARANCE_DIRECTIONS` directions normal to it (every 2 degrees from the fixed part's x
/// projected on the normal plane) shape-cast both ways; the two free travels add up to the
/// diametral clearance in that direction. `None` when the part is free to move 20 mm in some
/// direction across the axis (it is not held by a fit there) or penetrates at the start.
pub fn fit_clearance(
    pair: &super::PartPair,
    goal: &nalgebra::Isometry3<f64>,
    axis: &Unit<Vector3<f64>>,
    depth: f64,
) -> Option<FitClearance> {
    let lift = (0.5e-3f64).min(0.25 * depth.max(0.0));
    let start = nalgebra::Translation3::from(axis.into_inner() * lift) * goal;
    pair.distance(&start, 1e-3)?;
    let (e1, e2) = super::normal_basis(axis, &Vector3::x());
    let reach = 0.02;
    let mut best: Option<FitClearance> = None;
    let mut widest = 0.0f64;
    for i in 0..CLEARANCE_DIRECTIONS {
        let a = std::f64::consts::PI * i as f64 / CLEARANCE_DIRECTIONS as f64;
        let d = Unit::new_normalize(e1.into_inner() * a.cos() + e2.into_inner() * a.sin());
        let plus = pair.cast(&start, &d, reach)?;
        let minus = pair.cast(&start, &-d, reach)?;
        let c = (plus + minus) * 1e3;
        widest = widest.max(c);
        if best.is_none_or(|b| c < b.diametral_mm) {
            best = Some(FitClearance {
                diametral_mm: c,
                direction: [d.x, d.y, d.z],
                widest_mm: 0.0,
            });
        }
    }
    best.map(|b| FitClearance {
        widest_mm: widest,
        ..b
    })
}

/// Directions across the axis in which [`capture_radius`] is measured (over a full turn).
const CAPTURE_DIRECTIONS: usize = 12;

/// How far (m) below the entry the part must get before it first touches, at an offset, for
/// that offset to count as captured: it then meets a slope (a chamfer), not the entry's face.
const CAPTURE_DROP: f64 = 0.05e-3;

/// How far off the axis (m) the grasped part can meet the fixed part's entry and still start
/// in: for each of `CAPTURE_DIRECTIONS` directions across `axis` (unit, `pair`'s frame), the
/// largest offset at which the part, lowered along the axis from 1 mm above the entry (`depth`
/// from `goal`), passes `CAPTURE_DROP` below the entry before it touches (bisection to 5 um,
/// up to 5 mm); the smallest over the directions. The clearance per side for sharp edges, about
/// that plus the chamfers' widths with chamfers. `None` when the part cannot pass the entry on
/// the axis itself.
pub fn capture_radius(
    pair: &super::PartPair,
    goal: &nalgebra::Isometry3<f64>,
    axis: &Unit<Vector3<f64>>,
    depth: f64,
) -> Option<f64> {
    let h0 = 1e-3;
    let travel = h0 + CAPTURE_DROP;
    let (e1, e2) = super::normal_basis(axis, &Vector3::x());
    let above = axis.into_inner() * (depth + h0);
    let down = -*axis;
    let free = |off: Vector3<f64>| {
        let start = nalgebra::Translation3::from(above + off) * goal;
        pair.cast(&start, &down, travel).is_none()
    };
    if !free(Vector3::zeros()) {
        return None;
    }
    let r_hi = 5e-3;
    let mut best = r_hi;
    for i in 0..CAPTURE_DIRECTIONS {
        let a = std::f64::consts::TAU * i as f64 / CAPTURE_DIRECTIONS as f64;
        let d = e1.into_inner() * a.cos() + e2.into_inner() * a.sin();
        if free(d * best) {
            continue;
        }
        let (mut lo, mut hi) = (0.0, best);
        while hi - lo > 5e-6 {
            let mid = 0.5 * (lo + hi);
            if free(d * mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        best = lo;
    }
    Some(best)
}
