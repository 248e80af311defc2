//! The built-in parts, generated deterministically from their dimensions.
//!
//! Every part is a union of convex pieces, each a *loft*: a stack of convex polygons (the
//! same vertex count in every layer) at increasing heights, joined by quads and closed by two
//! caps. Pieces touch but do not overlap (except the gear teeth, which reach
//! [`GEAR_TOOTH_OVERLAP_MM`] into the ring so that no gap opens between them). Round features
//! are regular [`SEGMENTS`]-gons with a vertex at angle 0 (the same phase for pegs and bores,
//! so the radial clearance is uniform): outer cylinders are inscribed in their circle, bores
//! have their vertices on the bore circle (so the bore is within 12.5 (1 - cos(pi/64)) =
//! 0.015 mm of the nominal circle).
//!
//! All dimensions are millimetres; files are written in millimetres with fixed formatting, so
//! [`write_builtin_parts`] is reproducible bit for bit.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::io;
use std::path::{Path, PathBuf};

/// Number of segments of every round feature (cylinders, bores, their chamfers).
pub const SEGMENTS: usize = 64;
/// Size of every 45-degree chamfer (mm, along each face).
pub const CHAMFER_MM: f64 = 0.5;

/// Peg diameter (mm). Frame: origin at the bottom face centre, axis +z.
pub const PEG_DIAMETER_MM: f64 = 24.5;
/// Peg length (mm).
pub const PEG_LENGTH_MM: f64 = 46.0;

/// Hole block outer size x, y, z (mm). Frame: origin at the bottom face centre.
pub const HOLE_BLOCK_SIZE_MM: [f64; 3] = [80.0, 80.0, 40.0];
/// Diameter of the blind hole (mm), on the z axis.
pub const HOLE_DIAMETER_MM: f64 = 25.0;
/// Depth of the blind hole from the block top (mm); its bottom is at z = 10 mm.
pub const HOLE_DEPTH_MM: f64 = 30.0;

/// Shaft base plate size x, y, z (mm). Frame: origin at the plate's bottom face centre.
pub const SHAFT_PLATE_MM: [f64; 3] = [80.0, 80.0, 10.0];
/// Shaft diameter (mm).
pub const SHAFT_DIAMETER_MM: f64 = 24.5;
/// Height of the shaft above the plate top (mm).
pub const SHAFT_HEIGHT_MM: f64 = 67.0;

/// Gear thickness along its axis (mm). Frame: origin at the bottom face centre, axis +z.
pub const GEAR_HEIGHT_MM: f64 = 28.0;
/// Gear bore diameter (mm).
pub const GEAR_BORE_DIAMETER_MM: f64 = 25.0;
/// Number of teeth.
pub const GEAR_TEETH: usize = 20;
/// Root diameter (mm): the ring of the gear body.
pub const GEAR_ROOT_DIAMETER_MM: f64 = 56.0;
/// Outer (tip) diameter (mm): the flat tooth tips lie at this radius on the tooth axis.
pub const GEAR_OUTER_DIAMETER_MM: f64 = 64.0;
/// Half width of a tooth at its base (mm).
pub const GEAR_TOOTH_BASE_HALF_WIDTH_MM: f64 = 2.3;
/// Half width of a tooth at its tip (mm).
pub const GEAR_TOOTH_TIP_HALF_WIDTH_MM: f64 = 1.2;
/// How far a tooth's base reaches inside the root radius (mm, along the tooth axis), so that
/// its base corners lie inside the 64-gon ring.
pub const GEAR_TOOTH_OVERLAP_MM: f64 = 0.15;

/// Fixed U: base bar x, y, z (mm). Frame: origin at the bottom face centre; the U stands in
/// the x-z plane, opening up (+z).
pub const U_FIXED_BASE_MM: [f64; 3] = [50.0, 20.0, 15.0];
/// Fixed U: each arm x, y, z (mm), standing on the base bar's ends.
pub const U_FIXED_ARM_MM: [f64; 3] = [15.0, 20.0, 45.0];
/// Grasped U: the bar x, y, z (mm). Frame: origin at the centre of the bar's bottom face;
/// the U is inverted in the y-z plane (arms hang down, -z).
pub const U_GRASPED_BAR_MM: [f64; 3] = [19.0, 61.0, 15.0];
/// Grasped U: each arm x, y, z (mm), hanging below the bar's ends. The arms are 20 mm long in y so
/// that a top grasp over one end sits outside the fixed U (which is 20 mm thick).
pub const U_GRASPED_ARM_MM: [f64; 3] = [19.0, 20.0, 12.0];

/// One convex piece of a generated part (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedPiece {
    /// The piece name (the OBJ object name).
    pub name: String,
    /// Vertices (mm).
    pub vertices: Vec<[f64; 3]>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// A generated part: its name (the file stem) and convex pieces (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedPart {
    /// File stem: `peg`, `hole_block`, `shaft`, `gear`, `u_fixed`, `u_grasped`.
    pub name: &'static str,
    /// The convex pieces.
    pub pieces: Vec<GeneratedPiece>,
}

/// A closed convex loft: layers (z, convex polygon counter-clockwise seen from +z), all with
/// the same vertex count, at strictly increasing z.
pub(crate) fn loft(name: String, layers: &[(f64, Vec<[f64; 2]>)]) -> GeneratedPiece {
    let n = layers.first().map_or(0, |l| l.1.len());
    let mut vertices = Vec::with_capacity(n * layers.len());
    for (z, poly) in layers {
        vertices.extend(poly.iter().map(|p| [p[0], p[1], *z]));
    }
    let mut triangles = Vec::new();
    let idx = |layer: usize, j: usize| (layer * n + j % n) as u32;
    for j in 1..n.saturating_sub(1) {
        triangles.push([idx(0, 0), idx(0, j + 1), idx(0, j)]);
    }
    for i in 0..layers.len().saturating_sub(1) {
        for j in 0..n {
            let (a, b, c, d) = (idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    let top = layers.len().saturating_sub(1);
    for j in 1..n.saturating_sub(1) {
        triangles.push([idx(top, 0), idx(top, j), idx(top, j + 1)]);
    }
    GeneratedPiece {
        name,
        vertices,
        triangles,
    }
}

/// The angle of round-feature vertex `k` (rad).
pub(crate) fn seg_angle(k: usize) -> f64 {
    2.0 * PI * (k % SEGMENTS) as f64 / SEGMENTS as f64
}

/// A point at radius `r` on the ray at angle `a`.
fn polar(r: f64, a: f64) -> [f64; 2] {
    let (s, c) = a.sin_cos();
    [r * c, r * s]
}

/// The circumradius (mm) of the [`SEGMENTS`]-gon that stands for a circle of radius `r`: its
/// vertices lie as far outside the circle as its edge midpoints lie inside,
/// `2 r / (1 + cos(pi / SEGMENTS))`.
pub fn polygon_radius(r: f64) -> f64 {
    2.0 * r / (1.0 + (PI / SEGMENTS as f64).cos())
}

/// The vertex at angle `a` of the polygon standing for the circle of radius `r`.
fn round(r: f64, a: f64) -> [f64; 2] {
    polar(polygon_radius(r), a)
}

/// The regular [`SEGMENTS`]-gon standing for the circle of radius `r`.
pub(crate) fn ngon(r: f64) -> Vec<[f64; 2]> {
    (0..SEGMENTS).map(|k| round(r, seg_angle(k))).collect()
}

/// An axis-aligned rectangle, counter-clockwise.
pub(crate) fn rect(x0: f64, x1: f64, y0: f64, y1: f64) -> Vec<[f64; 2]> {
    vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

/// An axis-aligned box piece.
pub(crate) fn cuboid(name: &str, x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> GeneratedPiece {
    let r = rect(x[0], x[1], y[0], y[1]);
    loft(name.to_string(), &[(z[0], r.clone()), (z[1], r)])
}

/// Where the ray at angle `a` from the axis leaves the centred `w` x `h` rectangle.
fn ray_to_rect(a: f64, w: f64, h: f64) -> [f64; 2] {
    let (s, c) = a.sin_cos();
    let t = (0.5 * w / c.abs().max(1e-300)).min(0.5 * h / s.abs().max(1e-300));
    [t * c, t * s]
}

/// The wall around a prismatic bore through a centred `w` x `d` block, as one convex wedge per
/// bore edge: wedge `k` runs from the bore's edge `k` (vertices `inner[k]`, `inner[k + 1]`, on
/// the rays at `angles[k]`, `angles[k + 1]` from the axis) out along those rays to the block's
/// sides, taking in any block corner between the two rays (so every wedge is convex), from
/// `bottom` to `top` (mm; `(w, d)` the block, `(bottom, top)` its height span). With `chamfer` > 0 the wedge's top `chamfer` mm is a 45-degree loft
/// layer out to `rim` (the bore grown by `chamfer`, vertex for vertex). `inner` and `rim` are
/// convex, counter-clockwise, and span less than a half turn per edge.
pub(crate) fn wedge_ring(
    prefix: &str,
    angles: &[f64],
    inner: &[[f64; 2]],
    rim: &[[f64; 2]],
    (w, d): (f64, f64),
    (bottom, top): (f64, f64),
    chamfer: f64,
) -> Vec<GeneratedPiece> {
    let n = angles.len();
    let corners = [
        [0.5 * w, 0.5 * d],
        [-0.5 * w, 0.5 * d],
        [-0.5 * w, -0.5 * d],
        [0.5 * w, -0.5 * d],
    ];
    let mut pieces = Vec::with_capacity(n);
    for k in 0..n {
        let (a0, a1) = (angles[k], angles[(k + 1) % n]);
        let a1 = if a1 <= a0 { a1 + 2.0 * PI } else { a1 };
        let mut outer = vec![ray_to_rect(a0, w, d)];
        // Block corners strictly between the two rays (one on a ray is already a ray's end).
        let mut inside: Vec<(f64, [f64; 2])> = Vec::new();
        for c in corners {
            let ca = c[1].atan2(c[0]).rem_euclid(2.0 * PI);
            for ca in [ca, ca + 2.0 * PI] {
                if ca > a0 + 1e-9 && ca < a1 - 1e-9 {
                    inside.push((ca, c));
                }
            }
        }
        inside.sort_by(|a, b| a.0.total_cmp(&b.0));
        outer.extend(inside.iter().map(|(_, c)| *c));
        outer.push(ray_to_rect(a1, w, d));
        let j = (k + 1) % n;
        let layer = |a: [f64; 2], b: [f64; 2]| {
            let mut p = vec![a];
            p.extend_from_slice(&outer);
            p.push(b);
            p
        };
        let base = layer(inner[k], inner[j]);
        let layers = if chamfer > 0.0 {
            vec![
                (bottom, base.clone()),
                (top - chamfer, base),
                (top, layer(rim[k], rim[j])),
            ]
        } else {
            vec![(bottom, base.clone()), (top, base)]
        };
        pieces.push(loft(format!("{prefix}{k:02}"), &layers));
    }
    pieces
}

/// The peg: one convex piece.
pub fn peg() -> GeneratedPart {
    let r = 0.5 * PEG_DIAMETER_MM;
    GeneratedPart {
        name: "peg",
        pieces: vec![loft(
            "peg".to_string(),
            &[
                (0.0, ngon(r - CHAMFER_MM)),
                (CHAMFER_MM, ngon(r)),
                (PEG_LENGTH_MM, ngon(r)),
            ],
        )],
    }
}

/// The hole block: the slab below the hole and [`SEGMENTS`] wedges around the bore.
pub fn hole_block() -> GeneratedPart {
    let [w, d, h] = HOLE_BLOCK_SIZE_MM;
    let r = 0.5 * HOLE_DIAMETER_MM;
    let bottom = h - HOLE_DEPTH_MM;
    let mut pieces = vec![cuboid(
        "slab",
        [-0.5 * w, 0.5 * w],
        [-0.5 * d, 0.5 * d],
        [0.0, bottom],
    )];
    let angles: Vec<f64> = (0..SEGMENTS).map(seg_angle).collect();
    pieces.extend(wedge_ring(
        "wedge_",
        &angles,
        &ngon(r),
        &ngon(r + CHAMFER_MM),
        (w, d),
        (bottom, h),
        CHAMFER_MM,
    ));
    GeneratedPart {
        name: "hole_block",
        pieces,
    }
}

/// The shaft: base plate and shaft.
pub fn shaft() -> GeneratedPart {
    let [w, d, t] = SHAFT_PLATE_MM;
    let r = 0.5 * SHAFT_DIAMETER_MM;
    let top = t + SHAFT_HEIGHT_MM;
    GeneratedPart {
        name: "shaft",
        pieces: vec![
            cuboid("plate", [-0.5 * w, 0.5 * w], [-0.5 * d, 0.5 * d], [0.0, t]),
            loft(
                "shaft".to_string(),
                &[
                    (t, ngon(r)),
                    (top - CHAMFER_MM, ngon(r)),
                    (top, ngon(r - CHAMFER_MM)),
                ],
            ),
        ],
    }
}

/// The gear: [`SEGMENTS`] ring sectors around the bore and one prism per tooth.
pub fn gear() -> GeneratedPart {
    let rb = 0.5 * GEAR_BORE_DIAMETER_MM;
    let rr = 0.5 * GEAR_ROOT_DIAMETER_MM;
    let ro = 0.5 * GEAR_OUTER_DIAMETER_MM;
    let h = GEAR_HEIGHT_MM;
    let mut pieces = Vec::with_capacity(SEGMENTS + GEAR_TEETH);
    for k in 0..SEGMENTS {
        let (a0, a1) = (seg_angle(k), seg_angle(k + 1));
        let (o0, o1) = (round(rr, a0), round(rr, a1));
        let lead = vec![
            round(rb + CHAMFER_MM, a0),
            o0,
            o1,
            round(rb + CHAMFER_MM, a1),
        ];
        let bore = vec![round(rb, a0), o0, o1, round(rb, a1)];
        pieces.push(loft(
            format!("ring_{k:02}"),
            &[(0.0, lead), (CHAMFER_MM, bore.clone()), (h, bore)],
        ));
    }
    let base = rr - GEAR_TOOTH_OVERLAP_MM;
    let (wb, wt) = (GEAR_TOOTH_BASE_HALF_WIDTH_MM, GEAR_TOOTH_TIP_HALF_WIDTH_MM);
    for j in 0..GEAR_TEETH {
        let phi = 2.0 * PI * j as f64 / GEAR_TEETH as f64;
        let (s, c) = phi.sin_cos();
        let rot = |u: f64, v: f64| [u * c - v * s, u * s + v * c];
        let poly = vec![rot(base, -wb), rot(ro, -wt), rot(ro, wt), rot(base, wb)];
        pieces.push(loft(
            format!("tooth_{j:02}"),
            &[(0.0, poly.clone()), (h, poly)],
        ));
    }
    GeneratedPart {
        name: "gear",
        pieces,
    }
}

/// The fixed U: base bar and two arms, chamfered at the slot's top inner edges.
pub fn u_fixed() -> GeneratedPart {
    let [bx, by, bz] = U_FIXED_BASE_MM;
    let [ax, _, az] = U_FIXED_ARM_MM;
    let (x0, x1) = (-0.5 * bx, 0.5 * bx);
    let (y0, y1) = (-0.5 * by, 0.5 * by);
    let top = bz + az;
    let arm = |name: &str, outer: f64, inner: f64| {
        // `inner` is the slot-side x, chamfered by CHAMFER_MM at the top.
        let cut = inner + CHAMFER_MM * (outer - inner).signum();
        let (lo, hi) = (outer.min(inner), outer.max(inner));
        let (clo, chi) = (outer.min(cut), outer.max(cut));
        loft(
            name.to_string(),
            &[
                (bz, rect(lo, hi, y0, y1)),
                (top - CHAMFER_MM, rect(lo, hi, y0, y1)),
                (top, rect(clo, chi, y0, y1)),
            ],
        )
    };
    GeneratedPart {
        name: "u_fixed",
        pieces: vec![
            cuboid("base", [x0, x1], [y0, y1], [0.0, bz]),
            arm("arm_neg_x", x0, x0 + ax),
            arm("arm_pos_x", x1, x1 - ax),
        ],
    }
}

/// The grasped U: bar and two arms hanging below it, chamfered on the arms' bottom edges.
pub fn u_grasped() -> GeneratedPart {
    let [bx, by, bz] = U_GRASPED_BAR_MM;
    let [_, ay, az] = U_GRASPED_ARM_MM;
    let (x0, x1) = (-0.5 * bx, 0.5 * bx);
    let (y0, y1) = (-0.5 * by, 0.5 * by);
    let c = CHAMFER_MM;
    let arm = |name: &str, ya: f64, yb: f64| {
        loft(
            name.to_string(),
            &[
                (-az, rect(x0 + c, x1 - c, ya + c, yb - c)),
                (-az + c, rect(x0, x1, ya, yb)),
                (0.0, rect(x0, x1, ya, yb)),
            ],
        )
    };
    GeneratedPart {
        name: "u_grasped",
        pieces: vec![
            cuboid("bar", [x0, x1], [y0, y1], [0.0, bz]),
            arm("arm_neg_y", y0, y0 + ay),
            arm("arm_pos_y", y1 - ay, y1),
        ],
    }
}

/// All built-in parts, in a fixed order.
pub fn builtin_parts() -> Vec<GeneratedPart> {
    vec![peg(), hole_block(), shaft(), gear(), u_fixed(), u_grasped()]
}

/// A number in fixed notation with 6 decimals (micrometre/1000), never `-0.000000`.
fn fmt_mm(out: &mut String, v: f64) {
    let start = out.len();
    let _ = write!(out, "{v:.6}");
    if out[start..]
        .trim_start_matches('-')
        .bytes()
        .all(|b| b == b'0' || b == b'.')
    {
        out.truncate(start);
        out.push_str("0.000000");
    }
}

/// The part as Wavefront OBJ text (mm), one `o` object per convex piece.
pub fn to_obj(part: &GeneratedPart) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# fitbench built-in part `{}`", part.name);
    out.push_str(
        "# units: mm; one object per convex piece; generated by fitbench::cad::generate\n",
    );
    let mut offset = 1usize;
    for piece in &part.pieces {
        let _ = writeln!(out, "o {}", piece.name);
        for v in &piece.vertices {
            out.push('v');
            for c in v {
                out.push(' ');
                fmt_mm(&mut out, *c);
            }
            out.push('\n');
        }
        for t in &piece.triangles {
            let _ = writeln!(
                out,
                "f {} {} {}",
                t[0] as usize + offset,
                t[1] as usize + offset,
                t[2] as usize + offset
            );
        }
        offset += piece.vertices.len();
    }
    out
}

/// The part as a binary STL (mm, f32), all pieces in one solid.
pub fn to_stl(part: &GeneratedPart) -> Vec<u8> {
    let count: usize = part.pieces.iter().map(|p| p.triangles.len()).sum();
    let mut out = Vec::with_capacity(84 + 50 * count);
    let mut header = [b' '; 80];
    let text = format!("fitbench built-in part {} (mm)", part.name);
    let n = text.len().min(80);
    header[..n].copy_from_slice(&text.as_bytes()[..n]);
    out.extend_from_slice(&header);
    out.extend_from_slice(&(count as u32).to_le_bytes());
    for piece in &part.pieces {
        for t in &piece.triangles {
            let [a, b, c] = t.map(|i| piece.vertices[i as usize]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let nrm = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let len = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt();
            let nrm = if len > 0.0 {
                nrm.map(|x| x / len)
            } else {
                [0.0; 3]
            };
            for x in nrm.iter().chain(a.iter()).chain(b.iter()).chain(c.iter()) {
                out.extend_from_slice(&(*x as f32).to_le_bytes());
            }
            out.extend_from_slice(&[0, 0]);
        }
    }
    out
}

/// Write every built-in part into `dir` (created if missing): `NAME.obj` for all parts, and
/// `peg.stl` (binary) for the single-piece peg. Returns the paths written, in order. The bytes
/// depend only on this source code, so regenerating gives identical files.
pub fn write_builtin_parts(dir: &Path) -> io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    for part in builtin_parts() {
        if part.pieces.len() == 1 {
            let path = dir.join(format!("{}.stl", part.name));
            std::fs::write(&path, to_stl(&part))?;
            written.push(path);
        }
        let path = dir.join(format!("{}.obj", part.name));
        std::fs::write(&path, to_obj(&part))?;
        written.push(path);
    }
    Ok(written)
}
