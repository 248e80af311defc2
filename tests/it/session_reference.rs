//! Every reference session under `sessions/` replays bit for bit (see sessions/README.md for
//! how to re-record one on purpose).

use std::path::Path;

use assert_cmd::Command;
use serde_json::Value;

#[test]
fn every_reference_session_replays_with_zero_mismatches() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut dirs: Vec<_> = std::fs::read_dir(root.join("sessions"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("manifest.json").is_file())
        .collect();
    dirs.sort();
    assert!(
        !dirs.is_empty(),
        "there must be at least one reference session"
    );
    for dir in dirs {
        let rel = dir.strip_prefix(root).unwrap();
        let o = Command::cargo_bin("fitbench")
            .unwrap()
            .current_dir(root)
            .args(["--quiet", "replay"])
            .arg(rel)
            .args(["--verify", "--json"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}: {stderr}\nIf the change is intended, re-record: sessions/README.md",
            rel.display()
        );
        let r: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(r["actions"].as_u64().unwrap() >= 4, "{}", rel.display());
        assert_eq!(r["mismatches"], Value::Array(vec![]));
        // The reference session loads a task, picks a start, sets a gain and asserts.
        let log = std::fs::read_to_string(dir.join("log.jsonl")).unwrap();
        for kind in ["load_task", "set_start", "set_param", "assert"] {
            assert!(
                log.contains(&format!("\"action\":\"{kind}\"")),
                "{kind} missing in {}",
                rel.display()
            );
        }
        assert!(
            !log.contains("\"passed\":false"),
            "a reference session has no failed assertion"
        );
    }
}
