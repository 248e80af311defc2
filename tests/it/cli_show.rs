//! `fitbench show`, `robot` and `cad` through the real binary: the paper's dimensions, measured
//! from the CAD; reachability; and bad input giving exit code 2 with a message naming the file.

use assert_cmd::Command;
use serde_json::Value;

fn fitbench() -> Command {
    Command::cargo_bin("fitbench").expect("binary")
}

fn show(task: &str) -> Value {
    let out = fitbench()
        .args(["show", task, "--json"])
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn part<'a>(v: &'a Value, role: &str) -> &'a Value {
    v["parts"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["role"] == role)
        .unwrap()
}

/// The longest profile stretch of `kind` ("solid" or "bore"): (diameter, length) in mm.
fn longest(p: &Value, kind: &str) -> (f64, f64) {
    p["profile"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["kind"] == kind)
        .map(|s| {
            (
                s["diameter_mm"].as_f64().unwrap(),
                s["to_mm"].as_f64().unwrap() - s["from_mm"].as_f64().unwrap(),
            )
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or_else(|| panic!("no {kind} stretch in {p}"))
}

fn bbox(p: &Value) -> [f64; 3] {
    let b = p["bbox_mm"].as_array().unwrap();
    [
        b[0].as_f64().unwrap(),
        b[1].as_f64().unwrap(),
        b[2].as_f64().unwrap(),
    ]
}

fn near(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn all_reachable(v: &Value) {
    assert_eq!(v["robot"]["dof"], 7);
    assert_eq!(v["goal"]["ik_ok"], true, "{}", v["goal"]);
    let starts = v["starts"].as_array().unwrap();
    assert!(
        starts.iter().any(|s| s["name"] == "easy") && starts.iter().any(|s| s["name"] == "hard")
    );
    for s in starts {
        assert_eq!(s["ik_ok"], true, "{s}");
        assert_eq!(s["collision_free"], true, "{s}");
    }
    assert_eq!(v["goal"]["collision_free"], true, "{}", v["goal"]);
}

#[test]
fn peg_has_the_papers_dimensions() {
    let v = show("peg");
    let (hole_d, hole_len) = longest(part(&v, "fixed"), "bore");
    assert!(near(hole_d, 25.0, 0.1), "hole {hole_d}");
    assert!(near(hole_len, 30.0, 0.6), "hole depth {hole_len}");
    let peg = part(&v, "grasped");
    assert!(near(bbox(peg)[2], 46.0, 0.1), "peg length {:?}", bbox(peg));
    assert!(near(longest(peg, "solid").0, 24.5, 0.1));
    assert_eq!(v["clearance_mm"], 0.5);
    all_reachable(&v);
}

#[test]
fn gear_has_the_papers_dimensions() {
    let v = show("gear");
    let gear = part(&v, "grasped");
    assert!(
        near(bbox(gear)[2], 28.0, 0.1),
        "gear height {:?}",
        bbox(gear)
    );
    assert!(near(longest(gear, "bore").0, 25.0, 0.1), "bore");
    let shaft = part(&v, "fixed");
    let plate = shaft["profile"][0]["to_mm"].as_f64().unwrap();
    assert!(
        near(bbox(shaft)[2] - plate, 67.0, 0.1),
        "shaft height {} - {plate}",
        bbox(shaft)[2]
    );
    assert!(
        near(longest(shaft, "solid").0, 24.5, 0.1)
            || shaft["profile"].as_array().unwrap().iter().any(|s| near(
                s["diameter_mm"].as_f64().unwrap(),
                24.5,
                0.1
            ))
    );
    all_reachable(&v);
}

#[test]
fn u_shape_loads_and_is_reachable() {
    let v = show("u_shape");
    assert!(v["clearance_mm"].as_f64().unwrap() <= 1.0);
    assert_eq!(part(&v, "fixed")["pieces"], 3);
    all_reachable(&v);
}

#[test]
fn bad_tasks_exit_2_naming_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let peg = String::from_utf8_lossy(fitbench::task::embedded_file("peg/task.toml").unwrap())
        .into_owned();
    // A copy of peg on disk whose relative paths point into the repository's tasks/.
    let tasks = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks");
    let abs = peg.replace("\"../", &format!("\"{}/", tasks.display()));
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "unknown field",
            abs.replace("success_mm = 2.0", "success_mm = 2.0\nspeed = 3"),
            "speed",
        ),
        (
            "missing mesh",
            abs.replace("peg.stl", "nope.stl"),
            "nope.stl",
        ),
        (
            "wrong link",
            abs.replace("tip_link = \"palm\"", "tip_link = \"hand\""),
            "hand",
        ),
        (
            "unreachable start",
            abs.replace("xyz = [0.45, 0.05, 0.0005]", "xyz = [2.5, 0.05, 0.0005]"),
            "hard",
        ),
        (
            "bad unit",
            abs.replace("unit = \"mm\"", "unit = \"furlong\""),
            "unit",
        ),
        ("garbage", "\u{1}\u{2}[[[".to_string(), "task.toml"),
    ];
    for (what, text, needle) in cases {
        let p = dir.path().join("task.toml");
        std::fs::write(&p, text).unwrap();
        let out = fitbench()
            .args(["show", p.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(needle), "{what}: {err}");
        assert!(!err.contains("panicked"), "{what}: {err}");
    }
    let out = fitbench().args(["show", "no-such-task"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("peg, gear, u_shape"));
}

#[test]
fn robot_reports_the_default_arm_and_guesses_its_chain() {
    let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/robots/fitarm.urdf");
    let out = fitbench()
        .args(["robot", urdf.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["dof"], 7);
    assert_eq!(v["tip"], "palm");
    assert_eq!(v["joints"].as_array().unwrap().len(), 7);
    assert!(v["tip_at_zero"][0].as_f64().unwrap() > 0.5);
}

#[test]
fn robot_loads_the_real_pr2_right_arm() {
    let root =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/example-robot-data");
    let urdf = root.join("robots/pr2_description/urdf/pr2.urdf");
    if !urdf.exists() {
        eprintln!(
            "skipped: {} is absent (the PR2 URDF is not part of the repository)",
            urdf.display()
        );
        return;
    }
    let pk = format!("example-robot-data={}", root.display());
    let out = fitbench()
        .args([
            "robot",
            urdf.to_str().unwrap(),
            "--base",
            "torso_lift_link",
            "--tip",
            "r_wrist_roll_link",
            "--package",
            &pk,
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["dof"], 7);
    assert!(v["collision_meshes"]["loaded"].as_u64().unwrap() > 0);
    assert_eq!(
        v["collision_meshes"]["missing"].as_array().unwrap().len(),
        0
    );
    // Without --base/--tip the PR2 has two equally long chains: the error lists both.
    let out = fitbench()
        .args(["robot", urdf.to_str().unwrap(), "--package", &pk])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("r_gripper_l_finger_link") && err.contains("l_gripper_l_finger_link"),
        "{err}"
    );
}

#[test]
fn cad_reports_a_part_and_rejects_garbage() {
    let gear = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/parts/gear.obj");
    let out = fitbench()
        .args(["cad", gear.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["pieces"], 84);
    assert_eq!(v["watertight"], true);
    assert!(near(v["bbox_mm"][2].as_f64().unwrap(), 28.0, 0.01));
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in [
        (
            "a.stl",
            &b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0"[..],
        ),
        ("b.stl", &[0u8; 90][..]),
        ("c.obj", &b"v 1 2\nf 1 2 3\n"[..]),
        ("d.obj", &b""[..]),
        ("e.step", &b"ISO-10303"[..]),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let out = fitbench()
            .args(["cad", p.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(name), "{name}: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
}

#[test]
fn new_task_drafts_a_reachable_task_from_assembly_frame_cad() {
    let dir = tempfile::tempdir().unwrap();
    let parts = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/parts");
    // The peg in the hole block's frame, as a CAD tool exports an assembly: 10 mm up.
    let peg = std::fs::read_to_string(parts.join("peg.obj")).unwrap();
    let moved: String = peg
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(rest) => {
                let v: Vec<f64> = rest
                    .split_whitespace()
                    .map(|x| x.parse().unwrap())
                    .collect();
                format!("v {} {} {}\n", v[0], v[1], v[2] + 10.0)
            }
            None => format!("{l}\n"),
        })
        .collect();
    let peg_asm = dir.path().join("peg_asm.obj");
    std::fs::write(&peg_asm, moved).unwrap();
    let task_dir = dir.path().join("mine");
    let out = fitbench()
        .args([
            "new-task",
            task_dir.to_str().unwrap(),
            "--fixed",
            parts.join("hole_block.obj").to_str().unwrap(),
            "--grasped",
            peg_asm.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v = show(task_dir.to_str().unwrap());
    all_reachable(&v);
    let t = fitbench::task::LoadedTask::load(task_dir.to_str().unwrap()).unwrap();
    // The goal is the identity; the depth is the hole's (the peg's bottom is 10 mm up, the block is 40 mm tall).
    assert_eq!(t.spec.goal.pose, fitbench::task::PoseSpec::IDENTITY);
    assert!(
        (t.spec.goal.depth - 0.030).abs() < 1e-9,
        "{}",
        t.spec.goal.depth
    );
    // The easy start is straight above the goal.
    let easy = t.spec.starts["easy"].pose.to_isometry();
    let goal = t.spec.goal_in_world(&t.spec.fixed.pose.to_isometry());
    let d = goal.inverse() * easy;
    assert!(d.translation.x.abs() < 1e-9 && d.translation.y.abs() < 1e-9 && d.translation.z > 0.03);
    // A second run refuses to overwrite without --force.
    let again = fitbench()
        .args([
            "new-task",
            task_dir.to_str().unwrap(),
            "--fixed",
            parts.join("hole_block.obj").to_str().unwrap(),
            "--grasped",
            peg_asm.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}

#[test]
fn robot_rejects_garbage_and_truncated_urdfs() {
    let urdf = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/robots/fitarm.urdf"),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.urdf");
    for cut in [0, 1, 100, urdf.len() / 3, urdf.len() / 2, urdf.len() - 20] {
        std::fs::write(&p, &urdf.as_bytes()[..cut]).unwrap();
        let out = fitbench()
            .args([
                "robot",
                p.to_str().unwrap(),
                "--base",
                "base",
                "--tip",
                "palm",
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "cut {cut}: {err}");
        assert!(
            err.contains("bad.urdf") && !err.contains("panicked"),
            "cut {cut}: {err}"
        );
    }
    std::fs::write(&p, [0xffu8, 0xfe, 0, 1, 2]).unwrap();
    let out = fitbench()
        .args(["robot", p.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = fitbench()
        .args(["robot", "/no/such.urdf"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such.urdf"));
}

#[test]
fn plan_cli_reports_and_writes_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("ref.json");
    let out = fitbench()
        .args([
            "plan",
            "peg",
            "--start",
            "easy",
            "--repeat",
            "2",
            "--out",
            out_file.to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["runs"], 2);
    assert_eq!(v["solved"], 2);
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    assert_eq!(r["q"].as_array().unwrap().len(), 100);
    assert_eq!(r["ee"].as_array().unwrap().len(), 100);
    let bad = fitbench()
        .args(["plan", "peg", "--start", "sideways"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("sideways"));
}
