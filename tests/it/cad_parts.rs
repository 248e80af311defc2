//! Facts about the generated built-in parts: closed, the right volume and size, bores of the
//! right diameter, clearances between mating parts, and reproducible files.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use fitbench::cad::generate::*;
use fitbench::cad::{
    PartGeometry, load_mesh_file, mesh_report, part_geometry, piece_volume, signed_volume,
};
use fitbench::task::{CollisionKind, LengthUnit};
use parry3d_f64::math::{Pose, Vector};
use parry3d_f64::query::Ray;

fn parts_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/parts")
}

fn load(file: &str) -> fitbench::cad::Mesh {
    let (mesh, warnings) =
        load_mesh_file(&parts_dir().join(file), LengthUnit::Mm).expect("built-in part loads");
    assert!(
        warnings.is_empty(),
        "{file}: unexpected warnings {warnings:?}"
    );
    mesh
}

/// Volume of a 45-degree chamfer ring removed from a cylinder edge of radius r (mm^3):
/// cylinder slice of height c minus the frustum from r - c to r.
fn chamfer_loss(r: f64, c: f64) -> f64 {
    let frustum = PI * c / 3.0 * (r * r + r * (r - c) + (r - c) * (r - c));
    PI * r * r * c - frustum
}

/// Chamfer at a bore rim of radius r: material removed (the frustum from r to r + c minus the
/// bore cylinder slice).
fn bore_chamfer_loss(r: f64, c: f64) -> f64 {
    let frustum = PI * c / 3.0 * (r * r + r * (r + c) + (r + c) * (r + c));
    frustum - PI * r * r * c
}

/// Area of one gear tooth outside the root circle (mm^2), integrated numerically.
fn tooth_area_outside_root() -> f64 {
    let rr = 0.5 * GEAR_ROOT_DIAMETER_MM;
    let base = rr - GEAR_TOOTH_OVERLAP_MM;
    let ro = 0.5 * GEAR_OUTER_DIAMETER_MM;
    let n = 200_000;
    let du = (ro - base) / n as f64;
    (0..n)
        .map(|i| {
            let u = base + (i as f64 + 0.5) * du;
            let s = (u - base) / (ro - base);
            let w = GEAR_TOOTH_BASE_HALF_WIDTH_MM
                + s * (GEAR_TOOTH_TIP_HALF_WIDTH_MM - GEAR_TOOTH_BASE_HALF_WIDTH_MM);
            let inside = if u >= rr {
                0.0
            } else {
                (rr * rr - u * u).sqrt()
            };
            2.0 * (w - inside).max(0.0) * du
        })
        .sum()
}

struct Expect {
    file: &'static str,
    volume_mm3: f64,
    bbox_mm: [f64; 3],
    groups: usize,
}

fn expectations() -> Vec<Expect> {
    let c = CHAMFER_MM;
    let rp = 0.5 * PEG_DIAMETER_MM;
    let rh = 0.5 * HOLE_DIAMETER_MM;
    let rs = 0.5 * SHAFT_DIAMETER_MM;
    let rb = 0.5 * GEAR_BORE_DIAMETER_MM;
    let rr = 0.5 * GEAR_ROOT_DIAMETER_MM;
    let [hx, hy, hz] = HOLE_BLOCK_SIZE_MM;
    let [px, py, pz] = SHAFT_PLATE_MM;
    let ub = U_FIXED_BASE_MM;
    let ua = U_FIXED_ARM_MM;
    let gb = U_GRASPED_BAR_MM;
    let ga = U_GRASPED_ARM_MM;
    // A 45-degree chamfer of size c along an edge of length l removes c^2/2 * l.
    let edge = |l: f64| 0.5 * c * c * l;
    vec![
        Expect {
            file: "peg.obj",
            volume_mm3: PI * rp * rp * PEG_LENGTH_MM - chamfer_loss(rp, c),
            bbox_mm: [PEG_DIAMETER_MM, PEG_DIAMETER_MM, PEG_LENGTH_MM],
            groups: 1,
        },
        Expect {
            file: "hole_block.obj",
            volume_mm3: hx * hy * hz - PI * rh * rh * HOLE_DEPTH_MM - bore_chamfer_loss(rh, c),
            bbox_mm: HOLE_BLOCK_SIZE_MM,
            groups: 1 + SEGMENTS,
        },
        Expect {
            file: "shaft.obj",
            volume_mm3: px * py * pz + PI * rs * rs * SHAFT_HEIGHT_MM - chamfer_loss(rs, c),
            bbox_mm: [px, py, pz + SHAFT_HEIGHT_MM],
            groups: 2,
        },
        Expect {
            file: "gear.obj",
            volume_mm3: PI * (rr * rr - rb * rb) * GEAR_HEIGHT_MM - bore_chamfer_loss(rb, c)
                + GEAR_TEETH as f64 * tooth_area_outside_root() * GEAR_HEIGHT_MM,
            bbox_mm: [
                GEAR_OUTER_DIAMETER_MM,
                GEAR_OUTER_DIAMETER_MM,
                GEAR_HEIGHT_MM,
            ],
            groups: SEGMENTS + GEAR_TEETH,
        },
        Expect {
            file: "u_fixed.obj",
            volume_mm3: ub[0] * ub[1] * ub[2] + 2.0 * ua[0] * ua[1] * ua[2] - 2.0 * edge(ua[1]),
            bbox_mm: [ub[0], ub[1], ub[2] + ua[2]],
            groups: 3,
        },
        Expect {
            file: "u_grasped.obj",
            // Each arm's four bottom edges are chamfered (a chamfered-frustum bottom slab).
            volume_mm3: gb[0] * gb[1] * gb[2] + 2.0 * ga[0] * ga[1] * ga[2]
                - 2.0 * {
                    let (a, b) = (ga[0], ga[1]);
                    let (a2, b2) = (a - 2.0 * c, b - 2.0 * c);
                    // Prismatoid between a x b (top) and a2 x b2 (bottom) over height c.
                    let frustum =
                        c / 6.0 * (a * b + a2 * b2 + 4.0 * (a + a2) / 2.0 * (b + b2) / 2.0);
                    a * b * c - frustum
                },
            bbox_mm: [gb[0], gb[1], gb[2] + ga[2]],
            groups: 3,
        },
    ]
}

#[test]
fn parts_are_closed_with_analytic_volume_and_size() {
    for e in expectations() {
        let mesh = load(e.file);
        let r = mesh_report(&mesh);
        assert!(r.watertight, "{}: not watertight", e.file);
        let v = r.volume_mm3.expect("closed mesh has a volume");
        let rel = (v - e.volume_mm3).abs() / e.volume_mm3;
        println!(
            "{}: volume {v:.1} mm^3, analytic {:.1}, {:.3}% off",
            e.file,
            e.volume_mm3,
            rel * 100.0
        );
        assert!(
            rel < 0.01,
            "{}: volume {v:.1} mm^3 vs analytic {:.1} ({:.3}%)",
            e.file,
            e.volume_mm3,
            rel * 100.0
        );
        for k in 0..3 {
            assert!(
                (r.bbox_mm[k] - e.bbox_mm[k]).abs() < 0.1,
                "{}: bbox {:?} vs {:?}",
                e.file,
                r.bbox_mm,
                e.bbox_mm
            );
        }
        assert_eq!(r.groups.len(), e.groups, "{}: groups", e.file);
        // Convex pieces: each group is convex, so its hull has the group's volume.
        let geom = part_geometry(mesh, CollisionKind::ConvexPieces, 64).expect("convex pieces");
        assert_eq!(geom.piece_count(), e.groups);
        let hulls: f64 = geom.pieces.iter().map(piece_volume).sum::<f64>() * 1e9;
        assert!(
            (hulls - v).abs() < 1e-6 * v,
            "{}: hull volumes {hulls} vs mesh {v}",
            e.file
        );
    }
}

#[test]
fn peg_stl_and_obj_agree() {
    let stl = load("peg.stl");
    let obj = load("peg.obj");
    assert_eq!(stl.triangles.len(), obj.triangles.len());
    assert_eq!(stl.vertices.len(), obj.vertices.len());
    let (a, b) = (signed_volume(&stl), signed_volume(&obj));
    assert!((a - b).abs() < 1e-6 * a, "{a} vs {b}");
    let g = part_geometry(stl, CollisionKind::ConvexHull, 64).expect("hull");
    let (lo, hi) = g.aabb_mm();
    assert!((lo[2]).abs() < 1e-6 && (hi[2] - PEG_LENGTH_MM).abs() < 1e-5);
    // Vertex at angle 0 on the circumradius; edge midpoints at +-y on the apothem.
    let rv = polygon_radius(0.5 * PEG_DIAMETER_MM);
    assert!(
        (hi[0] - lo[0] - 2.0 * rv).abs() < 1e-5,
        "x extent {}",
        hi[0] - lo[0]
    );
    assert!(
        (hi[1] - lo[1] - 2.0 * rv).abs() < 1e-5,
        "y extent {}",
        hi[1] - lo[1]
    );
}

fn geometry(file: &str) -> PartGeometry {
    part_geometry(load(file), CollisionKind::ConvexPieces, 64).expect("pieces")
}

/// Radius of the free bore (mm) at height z_mm, sampled on `n` directions from the axis.
fn bore_radii(g: &PartGeometry, z_mm: f64, n: usize) -> Vec<f64> {
    let shape = g.to_parry_shape();
    (0..n)
        .map(|i| {
            let a = 2.0 * PI * (i as f64 + 0.37) / n as f64;
            let ray = Ray::new(
                Vector::new(0.0, 0.0, z_mm * 1e-3),
                Vector::new(a.cos(), a.sin(), 0.0),
            );
            shape
                .cast_local_ray(&ray, 1.0, true)
                .expect("the ray hits the bore wall")
                * 1e3
        })
        .collect()
}

fn check_bore(file: &str, heights: &[f64]) {
    let g = geometry(file);
    let shape = g.to_parry_shape();
    for &z in heights {
        let radii = bore_radii(&g, z, 2048);
        let (min, max) = radii
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(*r), b.max(*r)));
        assert!(
            min >= 12.485 && (min - 12.5).abs() <= 0.05 && (max - 12.5).abs() <= 0.05,
            "{file} at z = {z} mm: bore radius in [{min:.4}, {max:.4}] mm"
        );
        // No piece intrudes into the 12.485 mm cylinder.
        for i in 0..720 {
            let a = 2.0 * PI * i as f64 / 720.0;
            for r in [0.0, 6.0, 12.0, 12.485] {
                let p = Vector::new(r * a.cos() * 1e-3, r * a.sin() * 1e-3, z * 1e-3);
                assert!(
                    !shape.contains_local_point(p),
                    "{file}: material at r = {r} mm, angle {a:.3}, z = {z} mm"
                );
            }
        }
    }
}

#[test]
fn hole_block_bore_is_25_mm() {
    let bottom = HOLE_BLOCK_SIZE_MM[2] - HOLE_DEPTH_MM;
    check_bore(
        "hole_block.obj",
        &[bottom + 0.01, 25.0, HOLE_BLOCK_SIZE_MM[2] - 0.51],
    );
    // The bore is blind: straight down from the axis the slab is hit at its top.
    let shape = geometry("hole_block.obj").to_parry_shape();
    let ray = Ray::new(Vector::new(0.0, 0.0, 0.035), Vector::new(0.0, 0.0, -1.0));
    let t = shape
        .cast_local_ray(&ray, 1.0, true)
        .expect("hits the hole bottom");
    assert!(
        (0.035 - t - bottom * 1e-3).abs() < 1e-9,
        "hole bottom at {} mm",
        (0.035 - t) * 1e3
    );
}

#[test]
fn gear_bore_is_25_mm() {
    check_bore(
        "gear.obj",
        &[CHAMFER_MM + 0.01, 14.0, GEAR_HEIGHT_MM - 0.01],
    );
}

fn distance_mm(a: &PartGeometry, pa: Pose, b: &PartGeometry, pb: Pose) -> f64 {
    let (sa, sb) = (a.to_parry_shape(), b.to_parry_shape());
    parry3d_f64::query::distance(&pa, &*sa, &pb, &*sb)
        .expect("supported shapes")
        .distance
        * 1e3
}

#[test]
fn mating_parts_have_the_designed_clearance() {
    // Same polygon phase: the gap between parallel edges is (12.5 - 12.25) scaled to apothems.
    let radial = (polygon_radius(12.5) - polygon_radius(12.25)) * (PI / SEGMENTS as f64).cos();
    let peg = geometry("peg.obj");
    let hole = geometry("hole_block.obj");
    let bottom = (HOLE_BLOCK_SIZE_MM[2] - HOLE_DEPTH_MM) * 1e-3;
    let d = distance_mm(
        &hole,
        Pose::IDENTITY,
        &peg,
        Pose::translation(0.0, 0.0, bottom + 0.001),
    );
    assert!((d - radial).abs() < 1e-4, "peg in hole: {d} mm vs {radial}");
    // Fully inserted: touching the bottom.
    let d = distance_mm(
        &hole,
        Pose::IDENTITY,
        &peg,
        Pose::translation(0.0, 0.0, bottom + 0.0001),
    );
    assert!(
        (d - 0.1).abs() < 1e-4,
        "peg 0.1 mm above the bottom: {d} mm"
    );
    // Off axis by 0.3 mm the peg collides.
    let d = distance_mm(
        &hole,
        Pose::IDENTITY,
        &peg,
        Pose::translation(0.0003, 0.0, bottom + 0.001),
    );
    assert_eq!(d, 0.0);

    let shaft = geometry("shaft.obj");
    let gear = geometry("gear.obj");
    let d = distance_mm(
        &shaft,
        Pose::IDENTITY,
        &gear,
        Pose::translation(0.0, 0.0, 0.03),
    );
    assert!(
        (d - radial).abs() < 1e-4,
        "gear on shaft: {d} mm vs {radial}"
    );

    // The U's: bar in the slot on the base bar, arms straddling it; 1 mm total gap in x and y.
    let uf = geometry("u_fixed.obj");
    let ug = geometry("u_grasped.obj");
    let seat = U_FIXED_BASE_MM[2] * 1e-3;
    let d = distance_mm(
        &uf,
        Pose::IDENTITY,
        &ug,
        Pose::translation(0.0, 0.0, seat + 0.0001),
    );
    assert!((d - 0.1).abs() < 1e-4, "U seated 0.1 mm high: {d} mm");
    let d = distance_mm(
        &uf,
        Pose::IDENTITY,
        &ug,
        Pose::translation(0.0, 0.0, seat + 0.01),
    );
    assert!(
        (d - 0.5).abs() < 1e-4,
        "U lifted 10 mm: side gaps {d} mm (0.5 each side)"
    );
    for (dx, dy) in [(0.0006, 0.0), (0.0, 0.0006)] {
        let d = distance_mm(
            &uf,
            Pose::IDENTITY,
            &ug,
            Pose::translation(dx, dy, seat + 0.001),
        );
        assert_eq!(d, 0.0, "U shifted ({dx}, {dy}) m must collide");
    }
}

#[test]
fn regenerated_files_are_byte_identical() {
    let dir = tempfile::tempdir().expect("temp dir");
    let written = write_builtin_parts(dir.path()).expect("write parts");
    assert_eq!(written.len(), 7);
    for path in written {
        let name = path.file_name().expect("file name");
        let fresh = std::fs::read(&path).expect("read fresh");
        let committed = std::fs::read(parts_dir().join(name)).expect("read committed");
        assert!(fresh == committed, "{name:?} differs from tasks/parts");
    }
}
