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
