//! The regular-loft shape is the same convex body as the piece's hull: its support point is the
//! exact maximiser over the hull's vertices, its support face is a face of the hull with the best
//! normal, its AABB is the hull's, and contacts against the bore's wedges measure the same
//! distance; pieces that are not regular lofts are not recognised.

use fitbench::scene::load_assets;
use fitbench::sim::RegularLoft;
use fitbench::task::LoadedTask;
use rapier3d_f64::glamx::{DPose3, DQuat, DVec3};
use rapier3d_f64::parry::query;
use rapier3d_f64::parry::shape::{
    ConvexPolyhedron, PolygonalFeature, PolygonalFeatureMap, Shape, SupportMap,
};

/// The hull points (m) of piece `name` of the task's grasped or fixed part.
fn piece(task: &str, fixed: bool, name: &str) -> Vec<DVec3> {
    let t = LoadedTask::load(task).unwrap();
    let a = load_assets(&t).unwrap();
    let part = if fixed { &a.fixed } else { &a.grasped };
    let p = part.pieces.iter().find(|p| p.name == name).unwrap();
    p.points.iter().map(|q| DVec3::new(q.x, q.y, q.z)).collect()
}

/// Deterministic directions: a Fibonacci sphere, the axes, and directions exactly at vertex
/// and segment-middle azimuths (ties between vertices and faces).
fn directions() -> Vec<DVec3> {
    let mut out = Vec::new();
    let m = 4000;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..m {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / m as f64;
        let r = (1.0 - z * z).sqrt();
        let a = golden * i as f64;
        out.push(DVec3::new(r * a.cos(), r * a.sin(), z));
    }
    for s in [1.0, -1.0] {
        out.push(DVec3::X * s);
        out.push(DVec3::Y * s);
        out.push(DVec3::Z * s);
    }
    for k in 0..128 {
        let a = std::f64::consts::PI * k as f64 / 64.0;
        for z in [-0.9, -0.5, 0.0, 0.3, 0.99] {
            out.push(DVec3::new(a.cos(), a.sin(), z).normalize());
        }
    }
    out
}

fn check_same_body(points: &[DVec3]) {
    let loft = RegularLoft::recognise(points).expect("recognised as a loft");
    let hull = ConvexPolyhedron::from_convex_hull(points).unwrap();
    let faces: Vec<DVec3> = hull.faces().iter().map(|f| f.normal).collect();
    for d in directions() {
        let best = points.iter().map(|p| p.dot(d)).fold(f64::MIN, f64::max);
        let s = loft.local_support_point(d);
        assert_eq!(s.dot(d), best, "support point towards {d:?}");
        assert!(points.contains(&s));
        // The support face: hull vertices on one plane whose normal is the best face normal (up
        // to the hull splitting quads that the files' 1 nm rounding left not quite planar).
        let mut f = PolygonalFeature::default();
        loft.local_support_feature_toward(d, s, &mut f);
        assert_eq!(f.num_vertices, 4);
        let v = &f.vertices;
        let nrm = (v[1] - v[0]).cross(v[3] - v[0]).normalize();
        let best_face = faces.iter().map(|n| n.dot(d)).fold(f64::MIN, f64::max);
        assert!(
            nrm.dot(d) >= best_face - 1e-6,
            "face towards {d:?}: {} < {best_face}",
            nrm.dot(d)
        );
        let h = v[0].dot(nrm);
        let support_h = points.iter().map(|p| p.dot(nrm)).fold(f64::MIN, f64::max);
        for p in &v[..4] {
            assert!(points.contains(p));
            // Planar and on the hull up to the part files' rounding (1 nm).
            assert!((p.dot(nrm) - h).abs() < 1e-8, "planar face");
        }
        assert!((h - support_h).abs() < 1e-8, "the face is on the hull");
    }
    for k in 0..20 {
        let a = k as f64 * 0.37;
        let pose = DPose3::from_parts(
            DVec3::new(0.1 * a.sin(), -0.2, 0.05 * k as f64),
            DQuat::from_axis_angle(DVec3::new(a.cos(), 0.3, a.sin()).normalize(), a),
        );
        let (l, h) = (loft.compute_aabb(&pose), hull.compute_aabb(&pose));
        assert!((l.mins - h.mins).abs().max_element() < 1e-15, "{l:?} {h:?}");
        assert!((l.maxs - h.maxs).abs().max_element() < 1e-15, "{l:?} {h:?}");
    }
    let (ml, mh) = (loft.mass_properties(1240.0), hull.mass_properties(1240.0));
    assert_eq!(ml.mass(), mh.mass());
}

#[test]
fn the_peg_as_a_loft_is_its_hull() {
    let peg = piece("peg", false, "hull");
    assert_eq!(RegularLoft::recognise(&peg).unwrap().dims(), (64, 3));
    check_same_body(&peg);
}

#[test]
fn the_shaft_as_a_loft_is_its_hull() {
    let shaft = piece("gear", true, "shaft");
    assert_eq!(RegularLoft::recognise(&shaft).unwrap().dims(), (64, 3));
    check_same_body(&shaft);
}

#[test]
fn pieces_that_are_not_regular_lofts_are_refused() {
    // A wedge of the bore (4-gon layers) and a box.
    assert!(RegularLoft::recognise(&piece("peg", true, "wedge_07")).is_none());
    assert!(RegularLoft::recognise(&piece("peg", true, "slab")).is_none());
    // The peg with one vertex moved 1 um radially (10 times the tolerance).
    let mut peg = piece("peg", false, "hull");
    let p = peg[100];
    let r = DVec3::new(p.x, p.y, 0.0).normalize();
    peg[100] = p + r * 1e-6;
    assert!(RegularLoft::recognise(&peg).is_none());
}

#[test]
fn contacts_with_the_bore_measure_the_same_as_the_hull() {
    let peg = piece("peg", false, "hull");
    let loft = RegularLoft::recognise(&peg).unwrap();
    let hull = ConvexPolyhedron::from_convex_hull(&peg).unwrap();
    let t = LoadedTask::load("peg").unwrap();
    let a = load_assets(&t).unwrap();
    let mut checked = 0;
    for w in a
        .fixed
        .pieces
        .iter()
        .filter(|p| p.name.starts_with("wedge"))
    {
        let pts: Vec<DVec3> = w.points.iter().map(|q| DVec3::new(q.x, q.y, q.z)).collect();
        let wedge = ConvexPolyhedron::from_convex_hull(&pts).unwrap();
        // The peg 20 mm into the bore (bottom at z = 20 mm), pushed 0.3 mm off the axis (through
        // the 0.25 mm clearance) and tilted a little.
        for (k, dx) in [(0, 0.0003), (1, 0.0002), (2, -0.00028)] {
            let pose = DPose3::from_parts(
                DVec3::new(dx, 0.0001 * k as f64, 0.02),
                DQuat::from_rotation_y(0.002 * k as f64),
            );
            let c_l = query::contact(&pose, &loft, &DPose3::IDENTITY, &wedge, 1e-3).unwrap();
            let c_h = query::contact(&pose, &hull, &DPose3::IDENTITY, &wedge, 1e-3).unwrap();
            match (c_l, c_h) {
                (Some(l), Some(h)) => {
                    assert!((l.dist - h.dist).abs() < 1e-12, "{} vs {}", l.dist, h.dist);
                    checked += 1;
                }
                (None, None) => {}
                (l, h) => panic!("loft {l:?} vs hull {h:?}"),
            }
        }
    }
    assert!(checked > 20, "{checked} contacts compared");
}
