//! The example training script: run it on 1 thread, then `replay --verify` on 2 (rollouts run
//! in parallel, so this is the determinism check that matters; the reference sessions, recorded
//! on 2 threads, are replayed on whatever the test runner has by `session_reference`).

use assert_cmd::Command;
use serde_json::Value;

fn run(store: &std::path::Path, threads: &str) -> String {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/train.fbs");
    let out = Command::cargo_bin("fitbench")
        .unwrap()
        .args(["--quiet", "--threads", threads, "--sessions"])
        .arg(store)
        .arg("run")
        .arg(&script)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["assertions_failed"], 0);
    let trained = v["actions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["outcome"]["kind"] == "trained")
        .expect("an ilqg outcome");
    let it = trained["outcome"]["iterations"].as_array().unwrap();
    assert_eq!(it.len(), 2);
    for i in it {
        assert!(
            i["cost"].as_f64().unwrap().is_finite() && i["kl"].as_f64().unwrap() >= 0.0,
            "{i}"
        );
    }
    v["session"].as_str().unwrap().to_string()
}

fn verify(store: &std::path::Path, id: &str, threads: &str) {
    let out = Command::cargo_bin("fitbench")
        .unwrap()
        .args(["--quiet", "--threads", threads, "--sessions"])
        .arg(store)
        .args(["replay", id, "--verify", "--json"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["mismatches"], Value::Array(vec![]));
}

#[test]
fn the_training_script_replays_bit_for_bit_on_1_and_2_threads() {
    let dir = tempfile::tempdir().unwrap();
    let a = run(dir.path(), "1");
    verify(dir.path(), &a, "2");
}
