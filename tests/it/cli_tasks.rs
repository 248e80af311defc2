//! `fitbench tasks` and task-file errors, through the real binary.

use assert_cmd::Command;

fn fitbench() -> Command {
    Command::cargo_bin("fitbench").expect("binary")
}

#[test]
fn tasks_json_lists_the_three_builtins() {
    let out = fitbench()
        .args(["tasks", "--json"])
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<&str> = v["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["peg", "gear", "u_shape"]);
    for t in v["tasks"].as_array().unwrap() {
        assert!(!t["description"].as_str().unwrap().is_empty());
        assert!(t["path"].as_str().unwrap().contains("task.toml"));
    }
}

#[test]
fn tasks_lists_local_task_files() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("tasks/mine");
    std::fs::create_dir_all(&sub).unwrap();
    let text = fitbench::task::embedded_file("peg/task.toml").unwrap();
    let text = String::from_utf8_lossy(text).replace("name = \"peg\"", "name = \"mine\"");
    std::fs::write(sub.join("task.toml"), text).unwrap();
    let out = fitbench()
        .args(["tasks", "--json"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t["name"] == "mine")
    );
}

/// The peg task as a file in `dir` with `extra` appended (its mesh and URDF paths made
/// absolute, so the file works from anywhere).
fn peg_file_with(dir: &std::path::Path, extra: &str) -> std::path::PathBuf {
    let tasks = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks");
    let text = std::fs::read_to_string(tasks.join("peg/task.toml")).unwrap();
    let text = text.replace("\"../", &format!("\"{}/", tasks.display()));
    let path = dir.join("task.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

/// `fitbench --quiet run` of a script `text` in `dir` (sessions kept in `dir` too).
fn run_script(dir: &std::path::Path, text: &str) -> std::process::Output {
    let script = dir.join("s.fbs");
    std::fs::write(&script, text).unwrap();
    fitbench()
        .args(["--quiet", "run"])
        .arg(&script)
        .arg("--sessions")
        .arg(dir.join("sessions"))
        .output()
        .unwrap()
}

#[test]
fn a_task_files_gps_table_sets_the_policy_search() {
    let dir = tempfile::tempdir().unwrap();
    let task = peg_file_with(dir.path(), "[gps]\nsamples = 3\nkl_step = 0.75\n");
    let out = run_script(
        dir.path(),
        &format!(
            "task {}\nassert params.samples == 3\nassert params.kl_step == 0.75\nstart easy\nplan\nilqg 1\nassert rollouts == 3\nset samples 4\nplan\nilqg 1\nassert rollouts == 4\n",
            task.display()
        ),
    );
    assert!(
        out.status.success(),
        "stdout {}\nstderr {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_misspelt_gps_field_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let task = peg_file_with(dir.path(), "[gps]\nkl_stepp = 0.75\n");
    let out = run_script(dir.path(), &format!("task {}\n", task.display()));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("kl_stepp") && err.contains("[gps]"), "{err}");
}
