//! The script runner, the session commands and replay, through the real binary.

use std::fs;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use serde_json::Value;

/// A temporary directory with a copy of the fixture task and a sessions store.
struct Env {
    dir: tempfile::TempDir,
}

impl Env {
    fn new() -> Env {
        let dir = tempfile::tempdir().unwrap();
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/fixture");
        let t = dir.path().join("task");
        fs::create_dir_all(&t).unwrap();
        for f in ["task.toml", "block.stl", "peg.stl", "robot.urdf"] {
            fs::copy(src.join(f), t.join(f)).unwrap();
        }
        Env { dir }
    }
    fn task(&self) -> String {
        self.dir.path().join("task/task.toml").display().to_string()
    }
    fn store(&self) -> PathBuf {
        self.dir.path().join("store")
    }
    fn script(&self, name: &str, text: &str) -> PathBuf {
        let p = self.dir.path().join(name);
        fs::write(&p, text.replace("TASK", &self.task())).unwrap();
        p
    }
    fn cmd(&self) -> Command {
        let mut c = Command::cargo_bin("fitbench").unwrap();
        c.arg("--sessions").arg(self.store());
        c.env_remove("FITBENCH_SESSIONS");
        c
    }
    fn ids(&self) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(self.store())
            .map(|rd| {
                rd.flatten()
                    .map(|e| e.file_name().into_string().unwrap())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }
}

struct Out {
    code: i32,
    stdout: String,
    stderr: String,
}

fn run(mut c: Command) -> Out {
    let o = c.output().unwrap();
    let out = Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    };
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    out
}

const GOOD: &str = "\
# a comment line
task TASK
start easy   # trailing comment
set kp 72.125
set alpha 0.000123456789012345
set seed 18446744073709551615
set method mp-pd
set samples 3
assert new == 0
assert new != 1
save
help
";

#[test]
fn a_script_replays_bit_for_bit_on_one_and_two_threads() {
    let env = Env::new();
    let script = env.script(
        "good.fbs",
        &GOOD.replace("assert new == 0\nassert new != 1\n", ""),
    );
    for (record_threads, replay_threads) in [("1", "2"), ("2", "1")] {
        let mut c = env.cmd();
        c.args(["--threads", record_threads, "run"])
            .arg(&script)
            .arg("--json");
        let o = run(c);
        assert_eq!(o.code, 0, "{}", o.stderr);
        let v: Value = serde_json::from_str(&o.stdout).unwrap();
        let id = v["session"].as_str().unwrap().to_string();
        assert_eq!(v["assertions_failed"], 0);
        let actions = v["actions"].as_array().unwrap();
        assert_eq!(actions.len(), 9);
        assert_eq!(actions[0]["line"], 2);
        assert_eq!(actions[0]["outcome"]["kind"], "task_loaded");
        assert_eq!(actions[2]["outcome"]["new"], 72.125);
        assert_eq!(
            actions[3]["outcome"]["new"].as_f64().unwrap().to_bits(),
            0.000123456789012345f64.to_bits()
        );
        assert_eq!(actions[4]["outcome"]["new"].as_u64(), Some(u64::MAX));
        for threads in [replay_threads, record_threads] {
            let mut c = env.cmd();
            c.args(["--threads", threads, "replay", &id, "--verify", "--json"]);
            let o = run(c);
            assert_eq!(o.code, 0, "{}", o.stderr);
            let r: Value = serde_json::from_str(&o.stdout).unwrap();
            assert_eq!(r["session"], id.as_str());
            assert_eq!(r["actions"], 9);
            assert_eq!(r["mismatches"], Value::Array(vec![]));
        }
        // The artifact is in the session folder.
        let art = env.store().join(&id).join("artifacts/save-001.json");
        let saved: Value = serde_json::from_slice(&fs::read(art).unwrap()).unwrap();
        assert_eq!(saved["params"]["kp"], 72.125);
        assert_eq!(saved["start"], "easy");
    }
}

#[test]
fn a_failed_assertion_exits_1_and_is_recorded() {
    let env = Env::new();
    let script = env.script(
        "fail.fbs",
        "task TASK\nset samples 9\nassert new < 9\nassert new == 9\n",
    );
    let mut c = env.cmd();
    c.arg("run").arg(&script);
    let o = run(c);
    assert_eq!(o.code, 1, "{}\n{}", o.stdout, o.stderr);
    assert!(o.stderr.contains("line 3"), "{}", o.stderr);
    assert!(o.stdout.contains("1 assertion failed"), "{}", o.stdout);
    // stderr is a pipe here: progress comes as plain lines, one per action and phase.
    assert!(o.stderr.contains("[1/4] line 1: task "), "{}", o.stderr);
    assert!(o.stderr.contains("hash 1/3"), "{}", o.stderr);
    assert!(
        !o.stderr.contains('\r'),
        "no carriage returns off a terminal"
    );
    let id = env.ids().pop().unwrap();
    // Replay re-computes the same failure: no mismatch, exit 0.
    let mut c = env.cmd();
    c.args(["replay", &id, "--verify"]);
    let o = run(c);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stdout.contains("0 mismatches"), "{}", o.stdout);
}

#[test]
fn bad_lines_exit_2_naming_the_line() {
    let env = Env::new();
    let cases = [
        (
            "unknown.fbs",
            "task TASK\n\nfrobnicate 3\n",
            "line 3",
            "frobnicate",
        ),
        ("value.fbs", "task TASK\nset kp -4\n", "line 2", "-4"),
        ("range.fbs", "set samples 1000\n", "line 1", "1..=100"),
        (
            "field.fbs",
            "task TASK\nassert final_distance_mm < 2\n",
            "line 2",
            "final_distance_mm",
        ),
        (
            "missing.fbs",
            "set kp 60\ntask /no/such/dir/task.toml\nset kd 3\n",
            "line 2",
            "/no/such/dir/task.toml",
        ),
        (
            "start.fbs",
            "task TASK\nstart sideways\n",
            "line 2",
            "easy, hard",
        ),
    ];
    for (name, text, line, token) in cases {
        let script = env.script(name, text);
        let mut c = env.cmd();
        c.arg("run").arg(&script);
        let o = run(c);
        assert_eq!(o.code, 2, "{name}: {}\n{}", o.stdout, o.stderr);
        assert!(o.stderr.contains(line), "{name}: {}", o.stderr);
        assert!(o.stderr.contains(token), "{name}: {}", o.stderr);
        assert!(
            o.stderr.contains(name),
            "{name}: the script is named: {}",
            o.stderr
        );
    }
    // Parse errors stop before anything runs: only the runtime errors made sessions
    // (field, missing, start), and the one that failed at line 2 of 3 never ran line 3.
    let ids = env.ids();
    assert_eq!(ids.len(), 3, "{ids:?}");
    let mut c = env.cmd();
    c.args(["sessions", "--json"]);
    let v: Value = serde_json::from_str(&run(c).stdout).unwrap();
    let counts: Vec<u64> = v["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["actions"].as_u64().unwrap())
        .collect();
    assert_eq!(counts, vec![2, 2, 2]);
    // A missing script is bad input too.
    let mut c = env.cmd();
    c.args(["run", "/no/such/script.fbs"]);
    let o = run(c);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("/no/such/script.fbs"), "{}", o.stderr);
}

#[test]
fn sessions_are_listed_shown_and_removed() {
    let env = Env::new();
    let script = env.script("good.fbs", GOOD);
    let mut ids = Vec::new();
    for _ in 0..3 {
        let mut c = env.cmd();
        c.args(["--quiet", "run"]).arg(&script).arg("--json");
        let o = run(c);
        assert_eq!(
            o.code, 1,
            "`assert new == 0` fails (samples is 3): {}",
            o.stderr
        );
        assert!(
            o.stderr.lines().all(|l| !l.starts_with('[')),
            "--quiet: {}",
            o.stderr
        );
        let v: Value = serde_json::from_str(&o.stdout).unwrap();
        assert_eq!(v["assertions_failed"], 1);
        ids.push(v["session"].as_str().unwrap().to_string());
    }
    let mut c = env.cmd();
    c.args(["sessions", "--json"]);
    let o = run(c);
    assert_eq!(o.code, 0);
    let v: Value = serde_json::from_str(&o.stdout).unwrap();
    let listed: Vec<&str> = v["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap())
        .collect();
    assert_eq!(listed, ids, "oldest first");
    let first = &v["sessions"][0];
    assert_eq!(first["task"], "fixture");
    assert_eq!(first["actions"], 11);
    assert_eq!(first["interrupted"], false);
    assert!(first["started"].as_str().unwrap().ends_with('Z'));
    // The same through FITBENCH_SESSIONS instead of --sessions.
    let mut c = Command::cargo_bin("fitbench").unwrap();
    c.env("FITBENCH_SESSIONS", env.store())
        .args(["sessions", "--json"]);
    let v2: Value = serde_json::from_str(&run(c).stdout).unwrap();
    assert_eq!(v2, v);
    let mut c = env.cmd();
    c.args(["sessions", "show", &ids[1]]);
    let o = run(c);
    assert_eq!(o.code, 0);
    assert!(
        o.stdout.contains("set kp 72.125") && o.stdout.contains("kp: 40 -> 72.125"),
        "{}",
        o.stdout
    );
    assert!(o.stdout.contains("1 assertions failed"), "{}", o.stdout);
    let mut c = env.cmd();
    c.args(["replay", &ids[1], "--json"]);
    let v: Value = serde_json::from_str(&run(c).stdout).unwrap();
    assert_eq!(v["actions"].as_array().unwrap().len(), 11);
    assert_eq!(v["manifest"]["seed"], 0);
    let mut c = env.cmd();
    c.args(["sessions", "rm", &ids[1]]);
    assert_eq!(run(c).code, 0);
    // Ids sort by time to the second (the suffix only makes them unique), so compare as sets.
    let mut left = vec![ids[0].clone(), ids[2].clone()];
    left.sort();
    assert_eq!(env.ids(), left);
    for bad in ["../x", "20000101-000000-0000"] {
        let mut c = env.cmd();
        c.args(["sessions", "rm", bad]);
        let o = run(c);
        assert_eq!(o.code, 2, "{bad}");
        assert!(o.stderr.contains(bad), "{}", o.stderr);
    }
}

/// Run the good script once and return the session's folder.
fn one_session(env: &Env) -> (String, PathBuf) {
    let script = env.script(
        "ok.fbs",
        "task TASK\nstart hard\nset kp 55\nassert new == 55\nsave\n",
    );
    let mut c = env.cmd();
    c.args(["--quiet", "run"]).arg(&script);
    assert_eq!(run(c).code, 0);
    let id = env.ids().pop().unwrap();
    let dir = env.store().join(&id);
    (id, dir)
}

#[test]
fn a_corrupted_log_is_named_and_a_torn_line_is_ignored() {
    let env = Env::new();
    let (id, dir) = one_session(&env);
    let log = dir.join("log.jsonl");
    let text = fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 6, "5 actions and the end record");
    // Garbage in the middle: an error naming the file and line, exit 2, in every command.
    let mut bad = lines.clone();
    bad[2] = "this is not json";
    fs::write(&log, bad.join("\n") + "\n").unwrap();
    for args in [
        vec!["replay", &id, "--verify"],
        vec!["replay", &id],
        vec!["sessions", "show", &id],
    ] {
        let mut c = env.cmd();
        c.args(&args);
        let o = run(c);
        assert_eq!(o.code, 2, "{args:?}");
        assert!(
            o.stderr.contains("log.jsonl") && o.stderr.contains("line 3"),
            "{}",
            o.stderr
        );
    }
    // The listing skips it with a warning and still succeeds.
    let mut c = env.cmd();
    c.args(["sessions", "--json"]);
    let o = run(c);
    assert_eq!(o.code, 0);
    assert!(
        o.stderr.contains("warning") && o.stderr.contains(&id),
        "{}",
        o.stderr
    );
    // A torn last line (the end record cut in half): a warning, the rest replays.
    let mut torn = lines[..5].join("\n") + "\n";
    torn.push_str(&lines[5][..lines[5].len() / 2]);
    fs::write(&log, torn).unwrap();
    let mut c = env.cmd();
    c.args(["replay", &id, "--verify", "--json"]);
    let o = run(c);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(
        o.stderr.contains("warning") && o.stderr.contains("line 6"),
        "{}",
        o.stderr
    );
    let r: Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(r["actions"], 5);
    let mut c = env.cmd();
    c.args(["sessions", "--json"]);
    let v: Value = serde_json::from_str(&run(c).stdout).unwrap();
    assert_eq!(v["sessions"][0]["interrupted"], true);
    // A tampered outcome: replay --verify exits 1 naming action, field, both values.
    let tampered = lines[..5]
        .join("\n")
        .replace("\"new\":55.0", "\"new\":55.5")
        + "\n";
    fs::write(&log, tampered).unwrap();
    let mut c = env.cmd();
    c.args(["replay", &id, "--verify"]);
    let o = run(c);
    assert_eq!(o.code, 1, "{}", o.stdout);
    assert!(
        o.stderr.contains("action 2")
            && o.stderr.contains("outcome.new")
            && o.stderr.contains("55.5")
            && o.stderr.contains("55.0"),
        "{}",
        o.stderr
    );
}

#[test]
fn an_unknown_manifest_format_exits_2_naming_the_field() {
    let env = Env::new();
    let (id, dir) = one_session(&env);
    let m = dir.join("manifest.json");
    let text = fs::read_to_string(&m)
        .unwrap()
        .replace("\"format_version\": 1", "\"format_version\": 7");
    fs::write(&m, text).unwrap();
    for args in [
        vec!["replay", &id, "--verify"],
        vec!["sessions", "show", &id],
    ] {
        let mut c = env.cmd();
        c.args(&args);
        let o = run(c);
        assert_eq!(o.code, 2);
        assert!(
            o.stderr.contains("manifest.json")
                && o.stderr.contains("format_version")
                && o.stderr.contains('7'),
            "{}",
            o.stderr
        );
    }
    let mut c = env.cmd();
    c.args(["replay", "20000101-000000-0000"]);
    let o = run(c);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("no session"), "{}", o.stderr);
}

/// A generalization run (tiny: peg, one training and one test placement, no pre-training, one
/// iLQG iteration) replays with zero mismatches: its outcome's wall-clock `timings` differ
/// between the runs and are left out of the comparison, everything else is bit for bit.
#[test]
fn a_generalize_session_replays_bit_for_bit_apart_from_its_timings() {
    let env = Env::new();
    let mut c = env.cmd();
    c.args(crate::experiment_generalize::TINY_GENERALIZE);
    let o = run(c);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let v: Value = serde_json::from_str(&o.stdout).unwrap();
    let id = v["session"].as_str().unwrap().to_string();
    assert!(v["timings"]["cloning_s"].as_f64().unwrap() > 0.0);
    let mut c = env.cmd();
    c.args(["replay", &id, "--verify", "--json"]);
    let o = run(c);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let r: Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(r["mismatches"], Value::Array(vec![]), "{r}");
    // The comparison still sees the results: a changed success is a difference.
    let rec = serde_json::json!({"outcome": {"kind": "generalized", "timings": {"cloning_s": 1.0},
        "results": [{"train": {"successes": 1}}]}});
    let mut other = rec.clone();
    other["outcome"]["timings"]["cloning_s"] = 2.0.into();
    let strip = fitbench::session::replay::without_wall_clock;
    assert_eq!(
        fitbench::session::replay::first_difference("", &strip(rec.clone()), &strip(other.clone())),
        None
    );
    other["outcome"]["results"][0]["train"]["successes"] = 0.into();
    assert!(fitbench::session::replay::first_difference("", &strip(rec), &strip(other)).is_some());
}
