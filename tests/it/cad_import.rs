//! Import facts: formats agree, units convert, bad bytes give errors (never panics), warnings
//! fire on degenerate, open and implausibly sized meshes; collision approximations behave.

use std::path::Path;
use std::time::Instant;

use fitbench::cad::{
    CadError, Mesh, MeshWarning, load_mesh_bytes, load_mesh_file, mesh_report, part_geometry,
    piece_volume, signed_volume,
};
use fitbench::task::{CollisionKind, LengthUnit};

type Tri = [[f32; 3]; 3];

/// An axis-aligned box [0, s]^3 as 12 outward triangles.
fn cube(s: f32) -> Vec<Tri> {
    let v = |i: usize| {
        [
            if i & 1 != 0 { s } else { 0.0 },
            if i & 2 != 0 { s } else { 0.0 },
            if i & 4 != 0 { s } else { 0.0 },
        ]
    };
    let quads = [
        [0, 2, 3, 1], // z = 0, normal -z
        [4, 5, 7, 6], // z = s
        [0, 1, 5, 4], // y = 0
        [2, 6, 7, 3], // y = s
        [0, 4, 6, 2], // x = 0
        [1, 3, 7, 5], // x = s
    ];
    quads
        .iter()
        .flat_map(|q| [[v(q[0]), v(q[1]), v(q[2])], [v(q[0]), v(q[2]), v(q[3])]])
        .collect()
}

/// An L-shaped (non-convex) prism: the union of two touching boxes, as one closed surface
/// built from its 2-D outline extruded along z by `h`.
fn l_prism(h: f32) -> Vec<Tri> {
    let outline: [[f32; 2]; 6] = [
        [0.0, 0.0],
        [30.0, 0.0],
        [30.0, 10.0],
        [10.0, 10.0],
        [10.0, 30.0],
        [0.0, 30.0],
    ];
    let mut tris = Vec::new();
    // Caps, triangulated as two rectangles' worth of triangles with shared outline vertices.
    let cap = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]];
    for t in cap {
        let p = |i: usize, z: f32| [outline[i][0], outline[i][1], z];
        tris.push([p(t[0], 0.0), p(t[2], 0.0), p(t[1], 0.0)]);
        tris.push([p(t[0], h), p(t[1], h), p(t[2], h)]);
    }
    for i in 0..6 {
        let j = (i + 1) % 6;
        let a = [outline[i][0], outline[i][1], 0.0];
        let b = [outline[j][0], outline[j][1], 0.0];
        let c = [outline[j][0], outline[j][1], h];
        let d = [outline[i][0], outline[i][1], h];
        tris.push([a, b, c]);
        tris.push([a, c, d]);
    }
    tris
}

fn binary_stl(tris: &[Tri]) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        out.extend_from_slice(&[0u8; 12]);
        for v in t {
            for c in v {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

fn ascii_stl(tris: &[Tri]) -> Vec<u8> {
    let mut s = String::from("solid cube\n");
    for t in tris {
        s.push_str("  facet normal 0 0 0\n    outer loop\n");
        for v in t {
            s.push_str(&format!("      vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    s.push_str("endsolid cube\n");
    s.into_bytes()
}

fn obj(groups: &[(&str, &[Tri])]) -> Vec<u8> {
    let mut s = String::new();
    let mut n = 1;
    for (name, tris) in groups {
        s.push_str(&format!("o {name}\n"));
        for t in tris.iter() {
            for v in t {
                s.push_str(&format!("v {} {} {}\n", v[0], v[1], v[2]));
            }
            s.push_str(&format!("f {} {} {}\n", n, n + 1, n + 2));
            n += 3;
        }
    }
    s.into_bytes()
}

fn load(bytes: &[u8], name: &str, unit: LengthUnit) -> (Mesh, Vec<MeshWarning>) {
    load_mesh_bytes(bytes, name, unit).expect("valid mesh loads")
}

#[test]
fn ascii_and_binary_stl_give_the_same_mesh() {
    let tris = cube(10.0);
    let (a, wa) = load(&ascii_stl(&tris), "cube.stl", LengthUnit::Mm);
    let (b, wb) = load(&binary_stl(&tris), "cube.STL", LengthUnit::Mm);
    assert_eq!(a, b);
    assert!(wa.is_empty() && wb.is_empty(), "{wa:?} {wb:?}");
    // Duplicates merged: 8 corners, 12 triangles; the OBJ soup gives the same.
    assert_eq!(a.vertices.len(), 8);
    assert_eq!(a.triangles.len(), 12);
    let (c, _) = load(&obj(&[("cube", &tris)]), "cube.obj", LengthUnit::Mm);
    assert_eq!(c.vertices, a.vertices);
    assert_eq!(c.triangles, a.triangles);
    let r = mesh_report(&a);
    assert!(r.watertight);
    assert!((r.volume_mm3.expect("closed") - 1000.0).abs() < 1e-9);
    assert_eq!(r.bbox_mm, [10.0, 10.0, 10.0]);
}

#[test]
fn a_binary_stl_whose_header_starts_with_solid_is_still_binary() {
    let mut bytes = binary_stl(&cube(10.0));
    bytes[..11].copy_from_slice(b"solid cube ");
    let (m, _) = load(&bytes, "cube.stl", LengthUnit::Mm);
    assert_eq!(m.triangles.len(), 12);
}

#[test]
fn units_convert_to_metres() {
    let tris = cube(10.0);
    for (unit, edge_m) in [
        (LengthUnit::Mm, 0.01),
        (LengthUnit::Cm, 0.1),
        (LengthUnit::M, 10.0),
        (LengthUnit::In, 0.254),
    ] {
        let (m, _) = load(&binary_stl(&tris), "c.stl", unit);
        let v = signed_volume(&m);
        assert!(
            (v - edge_m * edge_m * edge_m).abs() < 1e-12 * edge_m.powi(3),
            "{unit:?}: {v}"
        );
        let max = m.vertices.iter().map(|p| p.x).fold(0.0, f64::max);
        assert!((max - edge_m).abs() < 1e-12 * edge_m);
    }
}

#[test]
fn implausible_sizes_suggest_a_unit() {
    // A 100 mm part exported in mm but declared as metres: 173 m diagonal.
    let (_, w) = load(&binary_stl(&cube(100.0)), "c.stl", LengthUnit::M);
    assert!(
        matches!(
            w.as_slice(),
            [MeshWarning::ImplausibleSize {
                suggestion: Some(LengthUnit::Mm),
                ..
            }]
        ),
        "{w:?}"
    );
    // A 50 mm part exported in metres (0.05) but declared as mm: 0.087 mm diagonal.
    let (_, w) = load(&binary_stl(&cube(0.05)), "c.stl", LengthUnit::Mm);
    match w.as_slice() {
        [
            MeshWarning::ImplausibleSize {
                suggestion: Some(LengthUnit::M),
                diagonal_m,
                ..
            },
        ] => {
            assert!((diagonal_m - 0.05e-3 * 3f64.sqrt()).abs() < 1e-9);
            assert!(
                w[0].to_string().contains("did you mean unit = m?"),
                "{}",
                w[0]
            );
        }
        other => panic!("expected a size warning suggesting m, got {other:?}"),
    }
    // A plausible size gives no warning.
    let (_, w) = load(&binary_stl(&cube(50.0)), "c.stl", LengthUnit::Mm);
    assert!(w.is_empty());
}

#[test]
fn degenerate_and_open_meshes_warn() {
    let mut tris = cube(10.0);
    tris.push([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]); // repeated vertex
    let (m, w) = load(&binary_stl(&tris), "c.stl", LengthUnit::Mm);
    assert_eq!(m.triangles.len(), 12);
    assert!(
        w.contains(&MeshWarning::DegenerateTriangles {
            count: 1,
            removed: 1
        }),
        "{w:?}"
    );
    assert!(mesh_report(&m).watertight);

    let mut open = cube(10.0);
    open.pop();
    let (m, w) = load(&binary_stl(&open), "c.stl", LengthUnit::Mm);
    assert_eq!(w, vec![MeshWarning::OpenSurface { boundary_edges: 3 }]);
    let r = mesh_report(&m);
    assert!(!r.watertight && r.volume_mm3.is_none());

    // One triangle flipped: closed but inconsistently oriented, so not watertight.
    let mut flipped = cube(10.0);
    flipped[0].swap(1, 2);
    let (m, w) = load(&binary_stl(&flipped), "c.stl", LengthUnit::Mm);
    assert!(!mesh_report(&m).watertight);
    assert!(
        matches!(
            w.as_slice(),
            [MeshWarning::OpenSurface { boundary_edges: 6 }]
        ),
        "{w:?}"
    );

    // All triangles flipped: watertight, negative volume.
    let inverted: Vec<Tri> = cube(10.0).into_iter().map(|t| [t[0], t[2], t[1]]).collect();
    let (m, _) = load(&binary_stl(&inverted), "c.stl", LengthUnit::Mm);
    let r = mesh_report(&m);
    assert!(r.watertight);
    assert!((r.volume_mm3.expect("closed") + 1000.0).abs() < 1e-9);
}

#[test]
fn bad_inputs_are_errors() {
    let good = binary_stl(&cube(10.0));
    assert!(matches!(
        load_mesh_bytes(&good, "cube.step", LengthUnit::Mm),
        Err(CadError::UnknownExtension { ext, .. }) if ext == "step"
    ));
    assert!(matches!(
        load_mesh_bytes(&good, "cube", LengthUnit::Mm),
        Err(CadError::UnknownExtension { .. })
    ));
    assert!(matches!(
        load_mesh_bytes(b"", "x.stl", LengthUnit::Mm),
        Err(CadError::Empty { .. })
    ));
    assert!(matches!(
        load_mesh_bytes(b"", "x.obj", LengthUnit::Mm),
        Err(CadError::Empty { .. })
    ));
    // Every truncation of a binary STL is an error naming the truncation.
    for cut in 1..good.len() {
        match load_mesh_bytes(&good[..cut], "c.stl", LengthUnit::Mm) {
            Err(CadError::Truncated { .. }) => {}
            other => panic!("cut at {cut}: {other:?}"),
        }
    }
    // A binary STL announcing no triangles.
    assert!(matches!(
        load_mesh_bytes(
            &good[..84]
                .iter()
                .take(80)
                .chain(&[0u8; 4])
                .copied()
                .collect::<Vec<_>>(),
            "c.stl",
            LengthUnit::Mm
        ),
        Err(CadError::NoTriangles { .. })
    ));
    // ASCII truncated mid-file (no endsolid).
    let ascii = ascii_stl(&cube(10.0));
    for cut in (10..ascii.len() - 16).step_by(7) {
        assert!(
            load_mesh_bytes(&ascii[..cut], "c.stl", LengthUnit::Mm).is_err(),
            "ASCII cut at {cut} accepted"
        );
    }
    // NaN and infinity.
    let mut nan = cube(10.0);
    nan[3][1][2] = f32::NAN;
    assert!(matches!(
        load_mesh_bytes(&binary_stl(&nan), "c.stl", LengthUnit::Mm),
        Err(CadError::NonFinite { vertex: 10, .. })
    ));
    let mut inf = cube(10.0);
    inf[0][0][0] = f32::INFINITY;
    assert!(matches!(
        load_mesh_bytes(&obj(&[("c", &inf)]), "c.obj", LengthUnit::Mm),
        Err(CadError::NonFinite { .. })
    ));
    // OBJ oddities.
    assert!(matches!(
        load_mesh_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "c.obj", LengthUnit::Mm),
        Err(CadError::NoTriangles { .. })
    ));
    assert!(load_mesh_bytes(b"v 0 0 0\nv 1 0 0\nf 1 2 7\n", "c.obj", LengthUnit::Mm).is_err());
    assert!(load_mesh_bytes(b"v 0 zero 0\nf 1 1 1\n", "c.obj", LengthUnit::Mm).is_err());
    assert!(load_mesh_bytes(&[0xff, 0xfe, 0x00, 0x41], "c.obj", LengthUnit::Mm).is_err());
}

/// A deterministic xorshift64* stream for fuzzing.
struct Fuzz(u64);
impl Fuzz {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

#[test]
fn garbage_and_mutated_bytes_never_panic() {
    let mut f = Fuzz(0x9e37_79b9_7f4a_7c15);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/parts");
    let stl = std::fs::read(dir.join("peg.stl")).expect("peg.stl");
    let objt = std::fs::read(dir.join("u_fixed.obj")).expect("u_fixed.obj");
    let mut errors = 0;
    let ascii = ascii_stl(&cube(10.0));
    for i in 0..4000 {
        let bytes: Vec<u8> = match i % 4 {
            3 => {
                let mut b = ascii.clone();
                for _ in 0..1 + f.next() % 4 {
                    let k = (f.next() as usize) % b.len();
                    let alphabet = b" 0123456789.-+eE\nnafinsolidvertex";
                    b[k] = alphabet[(f.next() as usize) % alphabet.len()];
                }
                b.truncate(1 + (f.next() as usize) % b.len());
                b
            }
            0 => {
                let n = (f.next() % 600) as usize;
                (0..n).map(|_| f.next() as u8).collect()
            }
            1 => {
                let mut b = stl.clone();
                for _ in 0..1 + f.next() % 8 {
                    let k = (f.next() as usize) % b.len();
                    b[k] = f.next() as u8;
                }
                b
            }
            _ => {
                let mut b = objt.clone();
                for _ in 0..1 + f.next() % 8 {
                    let k = (f.next() as usize) % b.len();
                    let alphabet = b" 0123456789.-+efvo\n/#nan";
                    b[k] = alphabet[(f.next() as usize) % alphabet.len()];
                }
                b.truncate(1 + (f.next() as usize) % b.len());
                b
            }
        };
        for name in ["g.stl", "g.obj"] {
            if load_mesh_bytes(&bytes, name, LengthUnit::Mm).is_err() {
                errors += 1;
            }
        }
    }
    // Pure garbage is (almost) always rejected by both readers.
    assert!(errors >= 2000, "only {errors} of 8000 inputs rejected");
}

#[test]
fn truncated_obj_is_an_error_or_visibly_open() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/parts");
    let full = std::fs::read(dir.join("u_grasped.obj")).expect("u_grasped.obj");
    let (whole, _) = load(&full, "u.obj", LengthUnit::Mm);
    for cut in 1..full.len() - 1 {
        match load_mesh_bytes(&full[..cut], "u.obj", LengthUnit::Mm) {
            Err(_) => {}
            Ok((m, w)) => {
                assert!(m.triangles.len() < whole.triangles.len(), "cut {cut}");
                let open = w
                    .iter()
                    .any(|w| matches!(w, MeshWarning::OpenSurface { .. }));
                let closed_groups = mesh_report(&m).watertight;
                assert!(open != closed_groups, "cut {cut}: {w:?}");
                assert!(open || m.groups.len() < whole.groups.len(), "cut {cut}");
            }
        }
    }
}

#[test]
fn collision_approximations() {
    let (l, _) = load(&binary_stl(&l_prism(10.0)), "l.stl", LengthUnit::Mm);
    let l_volume = signed_volume(&l);
    assert!((l_volume * 1e9 - 5000.0).abs() < 1e-6);
    // One group, not convex: convex_pieces refuses and suggests decompose.
    match part_geometry(l.clone(), CollisionKind::ConvexPieces, 64) {
        Err(
            e @ CadError::NotConvex {
                hull_mm3, mesh_mm3, ..
            },
        ) => {
            // Hull of the L: the 30 x 30 square minus the triangle beyond the 30-10..10-30 chord.
            assert!(
                (hull_mm3 - (900.0 - 200.0) * 10.0).abs() < 1e-6,
                "{hull_mm3}"
            );
            assert!((mesh_mm3 - 5000.0).abs() < 1e-6);
            assert!(e.to_string().contains("decompose"));
        }
        other => panic!("expected NotConvex, got {other:?}"),
    }
    let hull = part_geometry(l.clone(), CollisionKind::ConvexHull, 64).expect("hull");
    assert_eq!(hull.piece_count(), 1);
    assert!((piece_volume(&hull.pieces[0]) * 1e9 - 7000.0).abs() < 1e-6);
    assert_eq!(hull.aabb_mm(), ([0.0, 0.0, 0.0], [30.0, 30.0, 10.0]));

    // The L split into two OBJ objects is exact as convex pieces.
    let a: Vec<Tri> = cube(10.0)
        .into_iter()
        .map(|t| t.map(|v| [v[0] * 3.0, v[1], v[2]]))
        .collect();
    let b: Vec<Tri> = cube(10.0)
        .into_iter()
        .map(|t| t.map(|v| [v[0], v[1] * 2.0 + 10.0, v[2]]))
        .collect();
    let (two, _) = load(&obj(&[("foot", &a), ("leg", &b)]), "l.obj", LengthUnit::Mm);
    // `g` groups split like `o` objects.
    let as_groups = String::from_utf8(obj(&[("foot", &a), ("leg", &b)]))
        .expect("utf8")
        .replace("o ", "g ");
    let (grouped, _) = load(as_groups.as_bytes(), "l.obj", LengthUnit::Mm);
    assert_eq!(grouped.groups.len(), 2);
    assert_eq!(grouped.groups[1].name, "leg");
    assert_eq!((grouped.groups[1].start, grouped.groups[1].end), (12, 24));
    let g = part_geometry(two, CollisionKind::ConvexPieces, 64).expect("pieces");
    assert_eq!(g.piece_count(), 2);
    assert_eq!(g.pieces[1].name, "leg");
    let total: f64 = g.pieces.iter().map(piece_volume).sum();
    assert!((total * 1e9 - 5000.0).abs() < 1e-6);

    // VHACD: more than one piece, covering the L without much excess.
    let d = part_geometry(l.clone(), CollisionKind::Decompose, 64).expect("decompose");
    let again = part_geometry(l.clone(), CollisionKind::Decompose, 64).expect("decompose");
    assert_eq!(d, again, "VHACD is deterministic");
    assert!(d.piece_count() >= 2, "{} pieces", d.piece_count());
    let total: f64 = d.pieces.iter().map(piece_volume).sum::<f64>() * 1e9;
    assert!(total > 0.9 * 5000.0 && total < 1.15 * 5000.0, "{total}");
    assert!(matches!(
        part_geometry(l.clone(), CollisionKind::Decompose, 2),
        Err(CadError::BadResolution { value: 2, .. })
    ));

    // Trimesh: no pieces, the shape is the mesh.
    let t = part_geometry(l, CollisionKind::Trimesh, 64).expect("trimesh");
    assert_eq!(t.piece_count(), 0);
    assert!(t.to_parry_shape().as_trimesh().is_some());
    assert_eq!(t.aabb_mm(), ([0.0, 0.0, 0.0], [30.0, 30.0, 10.0]));

    // A flat mesh has no hull.
    let flat: Vec<Tri> = vec![[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]];
    let (m, _) = load(&binary_stl(&flat), "f.stl", LengthUnit::Mm);
    assert!(matches!(
        part_geometry(m.clone(), CollisionKind::ConvexHull, 64),
        Err(CadError::Hull { .. })
    ));
    assert!(part_geometry(m.clone(), CollisionKind::ConvexPieces, 64).is_err());
    assert!(part_geometry(m, CollisionKind::Decompose, 64).is_err());
    // An open mesh still decomposes (or fails cleanly), without panicking.
    let mut open = cube(10.0);
    open.pop();
    let (m, _) = load(&binary_stl(&open), "o.stl", LengthUnit::Mm);
    let _ = part_geometry(m, CollisionKind::Decompose, 32);
}

/// Prints the import and decomposition figures of the gear (no timing assertions):
/// `cargo test --release --test it cad_import::measure -- --nocapture`.
#[test]
fn measure_import_and_vhacd_on_the_gear() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/parts/gear.obj");
    let t0 = Instant::now();
    let (mesh, _) = load_mesh_file(&path, LengthUnit::Mm).expect("gear loads");
    let import = t0.elapsed();
    let tris = mesh.triangles.len();
    let volume = signed_volume(&mesh);
    let t1 = Instant::now();
    let g = part_geometry(mesh, CollisionKind::Decompose, 64).expect("decompose");
    let vhacd = t1.elapsed();
    let total: f64 = g.pieces.iter().map(piece_volume).sum();
    println!(
        "gear.obj: {tris} triangles imported in {:.2} ms; VHACD (resolution 64): {} pieces in {:.3} s, hull volume {:.3} x mesh",
        import.as_secs_f64() * 1e3,
        g.piece_count(),
        vhacd.as_secs_f64(),
        total / volume
    );
    // VHACD's pieces are convex hulls of voxel clusters: they cover the gear, with some excess.
    assert!(g.piece_count() >= 2);
    // How much of the bore VHACD leaves free (informative: the free radius at mid-height).
    let shape = g.to_parry_shape();
    let free = (0..360)
        .map(|i| {
            let a = (i as f64).to_radians();
            let ray = parry3d_f64::query::Ray::new(
                parry3d_f64::math::Vector::new(0.0, 0.0, 0.014),
                parry3d_f64::math::Vector::new(a.cos(), a.sin(), 0.0),
            );
            shape.cast_local_ray(&ray, 1.0, true).unwrap_or(0.0) * 1e3
        })
        .fold(f64::INFINITY, f64::min);
    println!(
        "gear decomposed: smallest free bore radius at z = 14 mm: {free:.3} mm (convex_pieces: 12.49)"
    );

    // A large mesh: a 256 x 256-segment closed torus-like grid, 131072 triangles.
    let n = 256usize;
    let p = |i: usize, j: usize| {
        let (u, v) = (
            2.0 * std::f64::consts::PI * (i % n) as f64 / n as f64,
            2.0 * std::f64::consts::PI * (j % n) as f64 / n as f64,
        );
        let r = 40.0 + 10.0 * v.cos();
        [
            (r * u.cos()) as f32,
            (r * u.sin()) as f32,
            (10.0 * v.sin()) as f32,
        ]
    };
    let mut tris = Vec::with_capacity(2 * n * n);
    for i in 0..n {
        for j in 0..n {
            tris.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
            tris.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
        }
    }
    let bytes = binary_stl(&tris);
    let t2 = Instant::now();
    let (torus, w) = load(&bytes, "torus.stl", LengthUnit::Mm);
    let big = t2.elapsed();
    let r = mesh_report(&torus);
    println!(
        "torus.stl: {} triangles, {} vertices imported and checked in {:.1} ms, report in {:.1} ms",
        torus.triangles.len(),
        torus.vertices.len(),
        big.as_secs_f64() * 1e3,
        t2.elapsed().as_secs_f64() * 1e3 - big.as_secs_f64() * 1e3
    );
    assert!(w.is_empty(), "{w:?}");
    assert!(r.watertight);
    assert_eq!(torus.vertices.len(), n * n);
    // Torus volume 2 pi^2 R r^2 within the polygonal approximation.
    let exact = 2.0 * std::f64::consts::PI.powi(2) * 40.0 * 100.0;
    assert!((r.volume_mm3.expect("closed") - exact).abs() < 2e-3 * exact);
    assert!(
        total > 0.95 * volume && total < 1.5 * volume,
        "{}",
        total / volume
    );
}
