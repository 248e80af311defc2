//! Axial profiles of the built-in parts.

use fitbench::cad::*;
use nalgebra::{Point3, Vector3};

use fitbench::cad::{generate, load_mesh_bytes, part_geometry};
use fitbench::task::{CollisionKind, LengthUnit};

fn part(name: &str, kind: CollisionKind) -> PartGeometry {
    let g = generate::builtin_parts()
        .into_iter()
        .find(|p| p.name == name)
        .unwrap();
    let bytes = generate::to_obj(&g);
    let (mesh, _) = load_mesh_bytes(bytes.as_bytes(), "x.obj", LengthUnit::Mm).unwrap();
    part_geometry(mesh, kind, 64).unwrap()
}

fn longest(p: &[AxialSegment], kind: AxialKind) -> AxialSegment {
    *p.iter()
        .filter(|s| s.kind == kind)
        .max_by(|a, b| a.length_mm().total_cmp(&b.length_mm()))
        .unwrap()
}

#[test]
fn the_hole_block_has_a_25_mm_bore_30_mm_deep() {
    let p = axial_profile(
        &part("hole_block", CollisionKind::ConvexPieces),
        &Point3::origin(),
        &Vector3::z_axis(),
        0.0005,
    );
    let bore = longest(&p, AxialKind::Bore);
    assert!((bore.diameter_mm - 25.0).abs() < 0.05, "{bore:?}");
    assert!((bore.length_mm() - 30.0).abs() < 1.0, "{bore:?}");
    assert!((bore.from_mm - 10.0).abs() < 0.6, "{bore:?}");
}

#[test]
fn the_peg_is_solid_24_5_mm_over_46_mm() {
    let p = axial_profile(
        &part("peg", CollisionKind::ConvexHull),
        &Point3::origin(),
        &Vector3::z_axis(),
        0.0005,
    );
    let s = longest(&p, AxialKind::Solid);
    assert!((s.diameter_mm - 24.5).abs() < 0.05, "{s:?}");
    let total: f64 = p.iter().map(|s| s.length_mm()).sum();
    assert!((total - 46.0).abs() < 0.6, "{p:?}");
}

#[test]
fn a_hull_of_the_gear_has_no_bore_but_its_pieces_do() {
    let pieces = axial_profile(
        &part("gear", CollisionKind::ConvexPieces),
        &Point3::origin(),
        &Vector3::z_axis(),
        0.0005,
    );
    let b = longest(&pieces, AxialKind::Bore);
    assert!(
        (b.diameter_mm - 25.0).abs() < 0.05 && b.length_mm() > 26.0,
        "{b:?}"
    );
    let hull = axial_profile(
        &part("gear", CollisionKind::ConvexHull),
        &Point3::origin(),
        &Vector3::z_axis(),
        0.0005,
    );
    assert!(hull.iter().all(|s| s.kind == AxialKind::Solid), "{hull:?}");
}
