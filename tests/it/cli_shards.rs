//! `experiment fixed-starts` and `experiment generalize` with `--shard I/N --out DIR`, and
//! `fitbench merge DIR`, through the real binary: the shards, run as separate processes, merge
//! into the unsharded report; a directory with a shard missing, doubled or from another run is
//! refused with exit 2.

use std::path::Path;

use assert_cmd::Command;
use serde_json::Value;

/// The experiment's arguments: two methods of the peg, three trials of one iteration, two
/// executions again (12 trials in 4 cells, so 3 shards of 4).
const RUN: [&str; 12] = [
    "experiment",
    "fixed-starts",
    "--tasks",
    "peg",
    "--methods",
    "mp-pd,mp-ilqg",
    "--trials",
    "3",
    "--iterations",
    "1",
    "--repeats",
    "2",
];

fn fitbench(store: &Path) -> Command {
    let mut c = Command::cargo_bin("fitbench").unwrap();
    c.arg("--sessions").arg(store).arg("--quiet");
    c.env_remove("FITBENCH_SESSIONS");
    c
}

/// The JSON document of a run without the fields that differ between runs by construction
/// (its sessions and wall-clock time).
fn report(stdout: &[u8]) -> Value {
    let mut v: Value = serde_json::from_slice(stdout).unwrap();
    let m = v.as_object_mut().unwrap();
    assert!(m.remove("session").is_some() && m.remove("wall_s").is_some());
    v
}

#[test]
fn three_shards_merge_into_the_unsharded_report_and_a_broken_set_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (store, out) = (dir.path().join("store"), dir.path().join("shards"));
    let whole = fitbench(&store).args(RUN).arg("--json").output().unwrap();
    assert!(whole.status.success(), "{whole:?}");
    for i in 1..=3 {
        let o = fitbench(&store)
            .args(RUN)
            .args(["--shard", &format!("{i}/3"), "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "shard {i}: {o:?}");
        assert!(
            out.join(format!("fixed-starts-shard-{i}-of-3.json"))
                .exists()
        );
    }
    let merged = fitbench(&store)
        .arg("merge")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(merged.status.success(), "{merged:?}");
    let (w, m) = (report(&whole.stdout), report(&merged.stdout));
    assert_eq!(
        serde_json::to_string_pretty(&w).unwrap(),
        serde_json::to_string_pretty(&m).unwrap(),
        "byte for byte"
    );
    let trials: usize = w["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["trial_results"].as_array().unwrap().len())
        .sum();
    assert_eq!(trials, 12);
    // The tables as text: the same, but for the line naming the session(s) and the time.
    let text = |c: &mut Command| {
        let o = c.output().unwrap();
        assert!(o.status.success(), "{o:?}");
        let s = String::from_utf8(o.stdout).unwrap();
        s.lines()
            .filter(|l| !l.starts_with("session"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(
        text(fitbench(&store).arg("merge").arg(&out)),
        text(fitbench(&store).args(RUN))
    );

    // Shard 3 missing: refused, naming the file to run.
    let refused = |dir: &Path, want: &str| {
        let o = fitbench(&store).arg("merge").arg(dir).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{o:?}");
        let e = String::from_utf8(o.stderr).unwrap();
        assert!(e.contains(want), "{e}");
    };
    let part = dir.path().join("part");
    refused(&part, "give the `--out DIR` the shards were written to");
    std::fs::create_dir_all(&part).unwrap();
    for i in 1..=2 {
        let name = format!("fixed-starts-shard-{i}-of-3.json");
        std::fs::copy(out.join(&name), part.join(&name)).unwrap();
    }
    refused(&part, "fixed-starts-shard-3-of-3.json not found");
    // Shard 2 there twice.
    std::fs::copy(
        out.join("fixed-starts-shard-2-of-3.json"),
        part.join("fixed-starts-shard-2-of-3 (copy).json"),
    )
    .unwrap();
    refused(&part, "shard 2/3 is there twice");
    // Shard 3 run with another iteration limit: not the same run.
    let o = fitbench(&store)
        .args(&RUN[..9])
        .args(["2", "--repeats", "2", "--shard", "3/3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{o:?}");
    refused(
        &out,
        "fixed-starts-shard-3-of-3.json is not a shard of the same run",
    );
    refused(&dir.path().join("store"), "holds no shard files");
}

/// A tiny generalization run: two training placements, one test placement and one auxiliary
/// placement (three teachers, so one a shard), one iLQG iteration, one DAgger round (which
/// relabels with the auxiliary teacher too).
const GENERALIZE: [&str; 15] = [
    "experiment",
    "generalize",
    "--task",
    "peg",
    "--train",
    "2",
    "--test",
    "1",
    "--pretrain",
    "1",
    "--iterations",
    "1",
    "--dagger",
    "1",
    "--json",
];

#[test]
fn three_generalization_shards_merge_into_the_unsharded_report() {
    let dir = tempfile::tempdir().unwrap();
    let (store, out) = (dir.path().join("store"), dir.path().join("shards"));
    let whole = fitbench(&store).args(GENERALIZE).output().unwrap();
    assert!(whole.status.success(), "{whole:?}");
    for i in 1..=3 {
        let o = fitbench(&store)
            .args(GENERALIZE)
            .args(["--shard", &format!("{i}/3"), "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "shard {i}: {o:?}");
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(
            v["units"],
            serde_json::json!([i - 1]),
            "unit i - 1 is shard i's"
        );
    }
    let merged = fitbench(&store)
        .arg("merge")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(merged.status.success(), "{merged:?}");
    let strip = |stdout: &[u8]| {
        let mut v = report(stdout);
        assert!(v.as_object_mut().unwrap().remove("timings").is_some());
        serde_json::to_string_pretty(&v).unwrap()
    };
    assert_eq!(strip(&whole.stdout), strip(&merged.stdout), "byte for byte");
    let w: Value = serde_json::from_slice(&whole.stdout).unwrap();
    assert_eq!(
        (w["train"]["total"].as_u64(), w["test"]["total"].as_u64()),
        (Some(2), Some(1))
    );
    assert_eq!(w["pretrain_teacher"]["total"], 1);

    // Shard 2 missing: refused, naming the file to run.
    std::fs::remove_file(out.join("generalize-shard-2-of-3.json")).unwrap();
    let o = fitbench(&store).arg("merge").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let e = String::from_utf8(o.stderr).unwrap();
    assert!(e.contains("generalize-shard-2-of-3.json not found"), "{e}");
    // The guided rounds go on training the teachers, which a shard does not keep.
    let o = fitbench(&store)
        .args(GENERALIZE)
        .args(["--gps-rounds", "1", "--shard", "2/3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    assert!(
        String::from_utf8(o.stderr)
            .unwrap()
            .contains("gps_rounds 1")
    );
}
