//! The peg-in-hole family: generated meshes are closed and load through the CAD import as
//! exact convex pieces; the clearance measured on the collision geometry is the designed one;
//! drafting through `fitbench new-task --family` finds the insertion axis whichever way the peg
//! goes in and leaves every start and the goal reachable without collision; bad parameters
//! exit 2 naming the field, and so do parts with no way out.

use assert_cmd::Command;
use fitbench::cad::family::{FAMILY_SAMPLE, FamilySpec, Profile, family_member};
use fitbench::cad::generate::to_obj;
use fitbench::cad::{
    PartPair, capture_radius, fit_clearance, load_mesh_bytes, mesh_report, part_geometry,
};
use fitbench::task::{CollisionKind, LengthUnit};
use nalgebra::{Isometry3, Unit, Vector3};
use serde_json::Value;

fn fitbench() -> Command {
    Command::cargo_bin("fitbench").expect("binary")
}

/// A member's two parts as the task would load them: (fixed, grasped) collision geometry.
fn load(spec: &FamilySpec) -> (fitbench::cad::PartGeometry, fitbench::cad::PartGeometry) {
    let (fixed, grasped) = spec.generate().unwrap();
    let geom = |part, name: &str, kind| {
        let (mesh, warnings) =
            load_mesh_bytes(to_obj(part).as_bytes(), name, LengthUnit::Mm).unwrap();
        assert!(warnings.is_empty(), "{name}: {warnings:?}");
        let report = mesh_report(&mesh);
        assert!(report.watertight, "{} {name}: not watertight", spec.name());
        part_geometry(mesh, kind, 64).unwrap()
    };
    (
        geom(&fixed, "fixed.obj", CollisionKind::ConvexPieces),
        geom(&grasped, "grasped.obj", CollisionKind::ConvexHull),
    )
}

#[test]
fn sample_has_every_profile_edge_and_a_sideways_member_with_unique_names() {
    assert!(FAMILY_SAMPLE.len() >= 8);
    let names: Vec<String> = FAMILY_SAMPLE.iter().map(FamilySpec::name).collect();
    for (i, n) in names.iter().enumerate() {
        assert!(!names[..i].contains(n), "duplicate {n}");
        assert_eq!(family_member(n).unwrap().name(), *n);
    }
    assert!(
        names.contains(&"square-sharp-c0.5-d30".to_string()),
        "{names:?}"
    );
    for p in Profile::ALL {
        for chamfered in [false, true] {
            assert!(
                FAMILY_SAMPLE
                    .iter()
                    .any(|m| m.profile == p && (m.chamfer_mm > 0.0) == chamfered),
                "{p:?} chamfered {chamfered}"
            );
        }
    }
    assert!(FAMILY_SAMPLE.iter().any(|m| m.tilt_deg == 90.0));
    assert!(family_member("nope").is_err());
}

#[test]
fn members_are_closed_exact_pieces_and_the_peg_rests_inserted() {
    for spec in &FAMILY_SAMPLE {
        let (fixed, grasped) = load(spec);
        let n = match spec.profile {
            Profile::Round => 1 + 64,
            Profile::Hex => 1 + 6,
            Profile::Square | Profile::Flat => 1 + 4,
        };
        assert_eq!(fixed.pieces.len(), n, "{}", spec.name());
        assert_eq!(grasped.pieces.len(), 1);
        // The block's volume is its box minus the hole (minus the rim chamfer, at most a
        // few percent of the hole), the peg's its prism: pieces neither overlap nor leave gaps.
        let vol = |g: &fitbench::cad::PartGeometry| {
            g.pieces
                .iter()
                .map(fitbench::cad::piece_volume)
                .sum::<f64>()
                * 1e9
        };
        let [bx, by, bz] = spec.block_size_mm();
        let block = bx * by * bz;
        let v = vol(&fixed);
        assert!(
            v < block && v > block * 0.9,
            "{}: {v} of {block}",
            spec.name()
        );
        let section = match spec.profile {
            Profile::Round => std::f64::consts::PI * 0.25 * spec.width_mm.powi(2),
            Profile::Square => spec.width_mm.powi(2),
            Profile::Flat => spec.width_mm * spec.thickness_mm,
            Profile::Hex => 3f64.sqrt() / 2.0 * spec.width_mm.powi(2),
        };
        let peg = section * spec.peg_length_mm;
        let vg = vol(&grasped);
        assert!(
            (vg - peg).abs() < 0.01 * peg,
            "{}: peg {vg} mm^3, prism {peg}",
            spec.name()
        );
        // Assembled: touching (resting on the hole bottom), not penetrating; 0.1 mm further in
        // along the axis it penetrates.
        let pair = PartPair::from_geometry(&grasped, &fixed, 1e-6).unwrap();
        let goal = Isometry3::identity();
        assert_eq!(pair.distance(&goal, 1e-3), Some(0.0), "{}", spec.name());
        let a = Vector3::from(spec.axis());
        let deeper = Isometry3::translation(-1e-4 * a.x, -1e-4 * a.y, -1e-4 * a.z);
        assert_eq!(pair.distance(&deeper, 1e-3), None, "{}", spec.name());
    }
}

#[test]
fn measured_clearance_is_the_designed_one_on_every_sample_member() {
    for spec in &FAMILY_SAMPLE {
        let (fixed, grasped) = load(spec);
        let pair = PartPair::from_geometry(&grasped, &fixed, 1e-6).unwrap();
        let axis = Unit::new_normalize(Vector3::from(spec.axis()));
        let c = fit_clearance(&pair, &Isometry3::identity(), &axis, spec.depth_mm * 1e-3)
            .unwrap_or_else(|| panic!("{}: no clearance measured", spec.name()));
        assert!(
            (c.diametral_mm - spec.clearance_mm).abs() <= 0.02,
            "{}: measured {} mm, designed {} mm",
            spec.name(),
            c.diametral_mm,
            spec.clearance_mm
        );
        // A square or flat hole is wider across its corners than across its flats.
        if matches!(spec.profile, Profile::Square | Profile::Flat) {
            assert!(c.widest_mm > 1.3 * c.diametral_mm, "{}: {c:?}", spec.name());
        }
    }
}

/// The capture radius at the entry is the clearance per side with sharp edges; with 45-degree
/// chamfers of width w on the peg and the rim, their slopes meet 2w - delta below the entry at
/// an overlap delta, so the part gets the 0.05 mm drop the measure asks for out to
/// c/2 + 2w - 0.05 mm.
#[test]
fn capture_radius_is_the_clearance_per_side_plus_the_chamfers() {
    for spec in &FAMILY_SAMPLE {
        let (fixed, grasped) = load(spec);
        let pair = PartPair::from_geometry(&grasped, &fixed, 1e-6).unwrap();
        let axis = Unit::new_normalize(Vector3::from(spec.axis()));
        let r = capture_radius(&pair, &Isometry3::identity(), &axis, spec.depth_mm * 1e-3)
            .unwrap_or_else(|| panic!("{}: does not pass the entry on the axis", spec.name()))
            * 1e3;
        let w = spec.chamfer_mm;
        let expect = 0.5 * spec.clearance_mm + if w > 0.0 { 2.0 * w - 0.05 } else { 0.0 };
        assert!(
            (r - expect).abs() <= 0.02,
            "{}: capture {r} mm, expected {expect} mm",
            spec.name()
        );
    }
}

fn show(task: &std::path::Path) -> Value {
    let out = fitbench()
        .args(["show", task.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Every start and the goal: reachable by IK, some solution free of collisions.
fn all_free(v: &Value) {
    for s in v["starts"].as_array().unwrap() {
        assert_eq!(s["ik_ok"], true, "{s}");
        assert_eq!(s["collision_free"], true, "{s}");
    }
    assert_eq!(v["goal"]["ik_ok"], true, "{}", v["goal"]);
    assert_eq!(v["goal"]["collision_free"], true, "{}", v["goal"]);
}

fn new_task(dir: &std::path::Path, args: &[&str]) -> std::process::Output {
    fitbench()
        .args(["new-task", dir.to_str().unwrap()])
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn sideways_member_drafts_its_true_axis_and_a_free_goal() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, true_axis) in [
        ("square-chamfer-c0.5-d30-side", Vector3::new(-1.0, 0.0, 0.0)),
        ("square-sharp-c0.5-d30", Vector3::z()),
    ] {
        let dir = tmp.path().join(name);
        let out = new_task(&dir, &["--family", name]);
        assert!(
            out.status.success(),
            "{name}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(dir.join("fixed.obj").is_file() && dir.join("grasped.obj").is_file());
        let t = fitbench::task::LoadedTask::from_file(&dir.join("task.toml")).unwrap();
        let axis = Vector3::from(t.spec.goal.axis).normalize();
        let angle = axis.dot(&true_axis).clamp(-1.0, 1.0).acos().to_degrees();
        assert!(angle < 2.0, "{name}: axis {axis:?}, {angle} deg off");
        // The depth is the hole's, the written clearance the designed one (measured).
        assert!(
            (t.spec.goal.depth - 0.030).abs() < 1e-4,
            "{}",
            t.spec.goal.depth
        );
        let c = t.spec.clearance_mm.unwrap();
        assert!((c - 0.5).abs() <= 0.02, "{name}: clearance {c}");
        // The easy start is the goal pulled straight back along the axis.
        let goal = t.spec.goal_in_world(&t.spec.fixed.pose.to_isometry());
        let easy = t.spec.starts["easy"].pose.to_isometry();
        let d = (goal.inverse() * easy).translation.vector;
        assert!(
            d.normalize().dot(&true_axis) > 0.9999 && d.norm() > 0.03,
            "{d:?}"
        );
        // The part that goes in sideways, its hole 40 mm above the table, stands on a
        // fixture so that the arm holding it at the goal clears the table wherever the
        // estimate may put it; the one that drops in from above stands on the table.
        let (fixed, grasped) = load(&family_member(name).unwrap());
        let fixed_pose = t.spec.fixed.pose.to_isometry();
        let lowest = fixed
            .mesh
            .vertices
            .iter()
            .map(|p| (fixed_pose * p).z)
            .fold(f64::INFINITY, f64::min);
        let sideways = name.ends_with("-side");
        let on_fixture = String::from_utf8_lossy(&out.stdout).contains("on a fixture");
        assert_eq!(on_fixture, sideways, "{name}");
        if sideways {
            assert!(
                lowest > 0.019 && lowest < 0.201,
                "{name}: lowest at {lowest} m"
            );
        } else {
            assert!(lowest.abs() < 1e-9, "{name}: lowest at {lowest} m");
        }
        let v = show(&dir.join("task.toml"));
        all_free(&v);
        let m = v["clearance_measured_mm"].as_f64().unwrap();
        assert!((m - 0.5).abs() <= 0.02, "{name}: show measured {m}");
        // The straight pull-out from the goal along the drafted axis is free of the fixed
        // part, and a few degrees off it is blocked: the axis is the fit's.
        let pair = PartPair::from_geometry(&grasped, &fixed, 1e-6).unwrap();
        let slide = |a: Vector3<f64>| {
            fitbench::cad::slide(
                &pair,
                &Isometry3::identity(),
                &Unit::new_normalize(a),
                &fitbench::cad::PullOutConfig::default(),
            )
        };
        assert!(matches!(slide(axis), fitbench::cad::Slide::Freed(_)));
        let off = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), 3f64.to_radians());
        assert!(matches!(
            slide(off * axis),
            fitbench::cad::Slide::Blocked(_)
        ));
    }
}

#[test]
fn bad_family_parameters_exit_2_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bad");
    let cases: [(&[&str], &str); 6] = [
        (
            &["--family", "square", "--clearance-mm", "3"],
            "clearance_mm",
        ),
        (&["--family", "round", "--depth-mm", "70"], "depth_mm"),
        (&["--family", "hex", "--width-mm", "2"], "width_mm"),
        (&["--family", "square", "--chamfer-mm", "6"], "chamfer_mm"),
        (
            &["--family", "square", "--peg-length-mm", "20"],
            "peg_length_mm",
        ),
        (&["--family", "triangle"], "square-sharp-c0.5-d30"),
    ];
    for (args, field) in cases {
        let out = new_task(&dir, args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!dir.join("task.toml").exists());
    }
    // Neither the meshes nor a family: exit 2 naming the missing flags.
    let out = new_task(&dir, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--fixed") && err.contains("--family"), "{err}");
    // Meshes that overlap at the goal (the built-in peg at the block's base, inside its slab)
    // have no way out: exit 2 saying so.
    let parts = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/parts");
    let out = new_task(
        &dir,
        &[
            "--fixed",
            parts.join("hole_block.obj").to_str().unwrap(),
            "--grasped",
            parts.join("peg.obj").to_str().unwrap(),
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no straight motion"), "{err}");
    // `--family list` names every sample member.
    let out = new_task(&dir, &["--family", "list"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for m in &FAMILY_SAMPLE {
        assert!(text.contains(&m.name()), "{}", m.name());
    }
}

/// The sideways member trains from both starts: `fitbench train` with the default mp-ilqg
/// inserts it within the iteration limit from the easy and the hard start, on development
/// seed 10 (a fixed trial: this pins the behaviour, it does not measure a rate).
#[test]
fn sideways_member_trains_from_both_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let name = "square-chamfer-c0.5-d30-side";
    let dir = tmp.path().join(name);
    assert!(new_task(&dir, &["--family", name]).status.success());
    let task = dir.join("task.toml");
    for start in ["easy", "hard"] {
        let out = fitbench()
            .args([
                "--quiet",
                "--sessions",
                tmp.path().join("s").to_str().unwrap(),
            ])
            .args(["train", task.to_str().unwrap(), "--start", start])
            .args(["--seed", "10", "--repeats", "0", "--json"])
            .output()
            .unwrap();
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["success"], true, "{start}: {v}");
        let depth = v["depth_mm"].as_f64().unwrap();
        assert!(depth > 28.0, "{start}: depth {depth} mm of 30");
        assert!(out.status.success(), "{start}");
    }
}
