//! Task loading and validation.

use std::path::{Path, PathBuf};

use fitbench::task::*;

fn peg_text() -> String {
    String::from_utf8_lossy(embedded_file("peg/task.toml").expect("peg is embedded")).into_owned()
}

fn load(text: &str) -> Result<LoadedTask, TaskError> {
    LoadedTask::from_text(
        text.to_string(),
        TaskOrigin::File(PathBuf::from("/tmp/x/task.toml")),
    )
}

#[test]
fn builtins_load_and_validate() {
    for name in BUILTIN_TASKS {
        let t = LoadedTask::load(name).unwrap();
        assert_eq!(t.spec.name, *name);
        // T = T_traj + T_final: 80 + 20, and 100 + 20 for u_shape (its slow descent, see
        // its task file).
        let steps = if *name == "u_shape" { 120 } else { 100 };
        assert_eq!(t.spec.horizon.steps(), steps, "{name}");
        assert!(t.spec.starts.contains_key("easy") && t.spec.starts.contains_key("hard"));
        assert_eq!(t.spec.controller.kp, 50.0);
        assert_eq!(t.spec.controller.kd, 9.0);
        assert_eq!(t.spec.noise.fixed_pos_mm, 2.0);
        assert_eq!(t.spec.success_mm, 2.0);
    }
}

#[test]
fn unknown_field_is_named_with_its_line() {
    let text = peg_text().replace("success_mm = 2.0", "success_mm = 2.0\nsucess = 3");
    let e = load(&text).unwrap_err().to_string();
    assert!(e.contains("/tmp/x/task.toml"), "{e}");
    assert!(e.contains("sucess"), "{e}");
    assert!(e.contains("line"), "{e}");
}

#[test]
fn bad_values_name_the_field_and_range() {
    let cases = [
        ("dt = 0.05", "dt = -1.0", "horizon.dt"),
        (
            "physics_dt = 0.001",
            "physics_dt = 0.0007",
            "horizon.physics_dt",
        ),
        ("format = 1", "format = 7", "format"),
        ("success_mm = 2.0", "success_mm = 0.0", "success_mm"),
        ("t_traj = 80", "t_traj = 0", "horizon.t_traj"),
        (
            "collision = \"convex_hull\"",
            "collision = \"trimesh\"",
            "grasped.collision",
        ),
        (
            "pose = { xyz = [0.6, -0.15, 0.0]",
            "pose = { xyz = [600.0, -0.15, 0.0]",
            "fixed.pose",
        ),
        ("[starts.hard]", "[starts.tricky]", "starts"),
        (
            "[0.0, 0.02, 0.04]]",
            "[0.04, 0.0, 0.08]]",
            "grasped.ee_points",
        ),
    ];
    for (from, to, field) in cases {
        let text = peg_text().replacen(from, to, 1);
        assert_ne!(text, peg_text(), "case {from} did not apply");
        let e = load(&text).unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    let text = peg_text();
    for cut in (0..text.len()).step_by(97) {
        let _ = load(&text[..cut]);
    }
    for g in ["", "\u{0}\u{1}", "[[[", "format = \"one\"", "x = 1"] {
        assert!(load(g).is_err());
    }
}

#[test]
fn builtin_paths_resolve_inside_tasks() {
    let t = LoadedTask::load("peg").unwrap();
    assert_eq!(
        t.file_display(Path::new("../robots/fitarm.urdf")),
        "tasks/robots/fitarm.urdf (built in)"
    );
    assert!(t.read(Path::new("../nope.txt")).is_err());
    assert!(t.read(Path::new("../../../etc/passwd")).is_err());
}

#[test]
fn unknown_start_lists_the_starts() {
    let t = LoadedTask::load("peg").unwrap();
    let e = t.start("medium").unwrap_err().to_string();
    assert!(e.contains("easy") && e.contains("hard"), "{e}");
}
