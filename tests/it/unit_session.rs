//! Session recording and replay.

use std::fs;
use std::path::Path;

use fitbench::session::*;
use fitbench::workbench::{Action, Outcome, Workbench};

use fitbench::workbench::{ParamValue, command};

fn fixture(dir: &Path) -> String {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/fixture");
    let t = dir.join("task");
    fs::create_dir_all(&t).unwrap();
    for f in ["task.toml", "block.stl", "peg.stl", "robot.urdf"] {
        fs::copy(src.join(f), t.join(f)).unwrap();
    }
    t.join("task.toml").display().to_string()
}

const SCRIPT: &str = "task TASK\nstart hard\nset kp 60\nassert new == 60\nassert old > 100\nsave\n";

/// Record SCRIPT (with the fixture's path) into a new session of `store`.
fn record(store: &Store, task: &str, finish: bool) -> String {
    let mut wb = Workbench::new(11);
    let mut w = store.create(11, "test").unwrap();
    for l in command::parse_script(&SCRIPT.replace("TASK", task)).unwrap() {
        w.apply(&mut wb, Some(l.line), l.action, &mut |_| {})
            .unwrap()
            .unwrap();
    }
    let id = w.id().to_string();
    if finish {
        let end = w.finish().unwrap();
        assert_eq!(end.actions, 6);
        assert_eq!(end.assertions_failed, 1);
    }
    id
}

#[test]
fn a_session_is_written_and_read_back() {
    let d = tempfile::tempdir().unwrap();
    let task = fixture(d.path());
    let store = Store::new(d.path().join("store"));
    let id = record(&store, &task, true);
    assert!(is_session_id(&id), "{id}");
    let s = store.read(&id).unwrap();
    assert!(!s.interrupted());
    assert!(s.warnings.is_empty());
    assert_eq!(s.records.len(), 6);
    assert_eq!(s.records[2].command, "set kp 60");
    assert_eq!(s.records[2].line, Some(3));
    assert_eq!(s.assertions_failed(), 1);
    assert_eq!(s.manifest.seed, 11);
    assert_eq!(s.manifest.task.as_deref(), Some("fixture"));
    assert_eq!(
        s.manifest.params.kp, 60.0,
        "the manifest follows the params"
    );
    assert_eq!(s.manifest.format_version, FORMAT_VERSION);
    assert!(s.manifest.started.ends_with('Z') && s.manifest.started.len() == 27);
    // Outcomes come back typed, without recomputing.
    let outs = s.outcomes().unwrap();
    let Ok(Outcome::ParamSet(p)) = &outs[2] else {
        panic!("{:?}", outs[2])
    };
    assert_eq!(p.new, ParamValue::Real(60.0));
    // The artifact is on disk with the bytes the outcome describes.
    let Ok(Outcome::Saved(sv)) = &outs[5] else {
        panic!()
    };
    let bytes = fs::read(s.artifact_path(&sv.artifact)).unwrap();
    assert_eq!(bytes.len() as u64, sv.bytes);
    assert_eq!(
        format!(
            "{:016x}",
            fitbench::task::fnv1a64(&bytes, fitbench::task::FNV_OFFSET)
        ),
        sv.hash
    );
    // No temporary files are left behind.
    for e in fs::read_dir(&s.dir)
        .unwrap()
        .chain(fs::read_dir(s.dir.join("artifacts")).unwrap())
    {
        let n = e.unwrap().file_name().into_string().unwrap();
        assert!(!n.starts_with('.'), "left over: {n}");
    }
    let listing = store.list().unwrap();
    assert_eq!(listing.sessions.len(), 1);
    assert_eq!(listing.sessions[0].actions, 6);
    assert!(!listing.sessions[0].interrupted);
}

#[test]
fn replay_verifies_bit_for_bit_and_reports_the_first_difference() {
    let d = tempfile::tempdir().unwrap();
    let task = fixture(d.path());
    let store = Store::new(d.path().join("store"));
    let id = record(&store, &task, true);
    let s = store.read(&id).unwrap();
    let mut seen = Vec::new();
    let r = replay::verify(&s, &mut |i, _| seen.push(i));
    assert_eq!(r.actions, 6);
    assert_eq!(seen, vec![0, 1, 2, 3, 4, 5]);
    assert!(r.mismatches.is_empty(), "{:?}", r.mismatches);
    assert!(!r.cancelled);
    // Cancelled once the third action has started: it stops before the fourth.
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let r = replay::verify_until(&s, &cancel, &mut |i, _| {
        if i == 2 {
            cancel.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    });
    assert!(r.cancelled && r.mismatches.is_empty());
    assert_eq!(r.actions, 3);
    // Change one recorded bit: 60 becomes the next f64 up.
    let mut t = s.clone();
    let next = f64::from_bits(60f64.to_bits() + 1);
    t.records[2].outcome.as_mut().unwrap()["new"] = serde_json::json!(next);
    let r = replay::verify(&t, &mut |_, _| {});
    assert_eq!(r.mismatches.len(), 1);
    let m = &r.mismatches[0];
    assert_eq!((m.index, m.path.as_str()), (2, "outcome.new"));
    assert_eq!(m.recorded.as_f64().unwrap().to_bits(), next.to_bits());
    assert_eq!(m.recomputed, serde_json::json!(60.0));
    // A different seed in the manifest changes the recorded params of the load.
    let mut u = s.clone();
    u.manifest.seed = 12;
    let r = replay::verify(&u, &mut |_, _| {});
    assert_eq!(r.mismatches[0].path, "outcome.params.seed");
}

#[test]
fn a_torn_last_line_is_a_warning_and_nothing_before_it_is_lost() {
    let d = tempfile::tempdir().unwrap();
    let task = fixture(d.path());
    let store = Store::new(d.path().join("store"));
    let id = record(&store, &task, false);
    let log = d.path().join("store").join(&id).join("log.jsonl");
    let full = fs::read(&log).unwrap();
    // Cut the last line in half, as a crash in the middle of a write would.
    let body = &full[..full.len() - 1];
    let last_start = body.iter().rposition(|&b| b == b'\n').unwrap() + 1;
    let cut = last_start + (full.len() - last_start) / 2;
    fs::write(&log, &full[..cut]).unwrap();
    let s = store.read(&id).unwrap();
    assert_eq!(s.records.len(), 5, "the five complete lines survive");
    assert_eq!(s.warnings.len(), 1);
    assert!(s.warnings[0].contains("line 6") && s.warnings[0].contains("incomplete"));
    assert!(s.interrupted());
    assert_eq!(
        s.manifest.params.kp, 40.0,
        "an unfinished session's manifest has the params of its task load"
    );
    assert!(replay::verify(&s, &mut |_, _| {}).mismatches.is_empty());
    let l = store.list().unwrap();
    assert_eq!(l.sessions[0].actions, 5);
    assert!(l.sessions[0].interrupted);
    assert_eq!(l.warnings.len(), 1);
}

#[test]
fn a_garbage_line_in_the_middle_is_an_error_naming_it() {
    let d = tempfile::tempdir().unwrap();
    let task = fixture(d.path());
    let store = Store::new(d.path().join("store"));
    let id = record(&store, &task, true);
    let log = d.path().join("store").join(&id).join("log.jsonl");
    let text = fs::read_to_string(&log).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[2] = "{\"action\": garbage";
    fs::write(&log, lines.join("\n") + "\n").unwrap();
    let e = store.read(&id).unwrap_err();
    assert!(e.is_bad_input());
    let msg = e.to_string();
    assert!(msg.contains("log.jsonl") && msg.contains("line 3"), "{msg}");
    // A repeated line is caught by the index check.
    let text2 = text.lines().collect::<Vec<_>>();
    let dup = [text2[0], text2[1], text2[1], text2[2]].join("\n") + "\n";
    fs::write(&log, dup).unwrap();
    let msg = store.read(&id).unwrap_err().to_string();
    assert!(msg.contains("line 3") && msg.contains("index 1"), "{msg}");
    // The listing skips it with a warning instead of failing.
    let l = store.list().unwrap();
    assert!(l.sessions.is_empty());
    assert!(l.warnings[0].contains(&id));
}

#[test]
fn an_unknown_format_version_is_a_clear_error() {
    let d = tempfile::tempdir().unwrap();
    let task = fixture(d.path());
    let store = Store::new(d.path().join("store"));
    let id = record(&store, &task, true);
    let mpath = d.path().join("store").join(&id).join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_slice(&fs::read(&mpath).unwrap()).unwrap();
    m["format_version"] = serde_json::json!(99);
    m["something_new"] = serde_json::json!(true);
    fs::write(&mpath, serde_json::to_vec(&m).unwrap()).unwrap();
    let msg = store.read(&id).unwrap_err().to_string();
    assert!(
        msg.contains("format_version") && msg.contains("99") && msg.contains("format 1"),
        "{msg}"
    );
    m.as_object_mut().unwrap().remove("format_version");
    fs::write(&mpath, serde_json::to_vec(&m).unwrap()).unwrap();
    let msg = store.read(&id).unwrap_err().to_string();
    assert!(
        msg.contains("format_version") && msg.contains("missing"),
        "{msg}"
    );
    fs::write(&mpath, b"{ not json").unwrap();
    let msg = store.read(&id).unwrap_err().to_string();
    assert!(
        msg.contains("manifest.json") && msg.contains("not valid JSON"),
        "{msg}"
    );
}

#[test]
fn ids_are_unique_sortable_and_checked() {
    let d = tempfile::tempdir().unwrap();
    let store = Store::new(d.path());
    let mut ids = Vec::new();
    for _ in 0..40 {
        let w = store.create(5, "test").unwrap();
        ids.push(w.id().to_string());
        w.finish().unwrap();
    }
    let mut uniq = ids.clone();
    uniq.sort();
    uniq.dedup();
    assert_eq!(uniq.len(), 40);
    let listed: Vec<String> = store
        .list()
        .unwrap()
        .sessions
        .into_iter()
        .map(|s| s.id)
        .collect();
    assert_eq!(listed, ids, "oldest first");
    assert!(matches!(
        store.read("../etc"),
        Err(SessionError::BadId { .. })
    ));
    assert!(matches!(
        store.read("20000101-000000-0000"),
        Err(SessionError::NoSuchSession { .. })
    ));
    store.remove(&ids[0]).unwrap();
    assert_eq!(store.list().unwrap().sessions.len(), 39);
    assert!(is_session_id("20261214-031500-ab12"));
    assert!(!is_session_id("20261214-031500-AB12"));
    assert!(!is_session_id("20261214-031500-ab1"));
    // An empty or missing store lists nothing.
    assert!(
        Store::new(d.path().join("none"))
            .list()
            .unwrap()
            .sessions
            .is_empty()
    );
}

#[test]
fn errors_are_recorded_and_replayed() {
    let d = tempfile::tempdir().unwrap();
    let store = Store::new(d.path());
    let mut wb = Workbench::new(0);
    let mut w = store.create(0, "test").unwrap();
    let r = w
        .apply(
            &mut wb,
            Some(1),
            Action::LoadTask {
                task: "/nope/task.toml".into(),
            },
            &mut |_| {},
        )
        .unwrap();
    assert!(r.is_err());
    let id = w.id().to_string();
    drop(w); // no end record: interrupted
    let s = store.read(&id).unwrap();
    assert!(s.interrupted());
    let e = s.records[0].error.as_ref().unwrap();
    assert!(e.bad_input && e.message.contains("/nope/task.toml"));
    assert!(replay::verify(&s, &mut |_, _| {}).mismatches.is_empty());
    assert_eq!(s.outcomes().unwrap()[0].as_ref().unwrap_err(), &e.message);
}

#[test]
fn a_session_recorded_through_jobs_equals_one_recorded_blocking() {
    let d = tempfile::tempdir().unwrap();
    let task = fixture(d.path());
    let store = Store::new(d.path().join("store"));
    let blocking = record(&store, &task, true);
    // The TUI's path: spawn, poll to the end, commit, then record.
    let mut wb = Workbench::new(11);
    let mut w = store.create(11, "tui").unwrap();
    for l in command::parse_script(&SCRIPT.replace("TASK", &task)).unwrap() {
        let t0 = std::time::Instant::now();
        let h = wb.spawn(l.action.clone());
        let finished = h.wait(&mut |_| {});
        let result = wb.finish(finished);
        w.record(
            &mut wb,
            Some(l.line),
            &l.action,
            &result,
            t0.elapsed().as_secs_f64(),
        )
        .unwrap();
    }
    let jobs = w.id().to_string();
    w.finish().unwrap();
    let a = store.read(&blocking).unwrap();
    let b = store.read(&jobs).unwrap();
    assert_eq!(a.records.len(), b.records.len());
    for (x, y) in a.records.iter().zip(&b.records) {
        assert_eq!(x.outcome, y.outcome, "{}", x.command);
        assert_eq!(x.action, y.action);
    }
    assert_eq!(
        fs::read(a.artifact_path("save-001.json")).unwrap(),
        fs::read(b.artifact_path("save-001.json")).unwrap()
    );
    assert!(replay::verify(&b, &mut |_, _| {}).mismatches.is_empty());
}

/// Stamps (src/session/time.rs).
mod time {
    use fitbench::session::time::*;

    #[test]
    fn known_dates() {
        let s = Stamp { secs: 0, nanos: 0 };
        assert_eq!(s.rfc3339(), "1970-01-01T00:00:00.000000Z");
        // 2000-02-29 (a leap day of a century leap year) 12:34:56 = 951827696.
        let s = Stamp {
            secs: 951_827_696,
            nanos: 789_000_000,
        };
        assert_eq!(s.rfc3339(), "2000-02-29T12:34:56.789000Z");
        assert_eq!(s.id_prefix(), "20000229-123456");
        // 2026-12-14T03:15:00Z = 1797218100.
        let s = Stamp {
            secs: 1_797_218_100,
            nanos: 0,
        };
        assert_eq!(s.id_prefix(), "20261214-031500");
        // Consecutive days never repeat or skip across 400 years.
        let mut prev = civil_from_days(-1);
        for z in 0..146_097 {
            let c = civil_from_days(z);
            assert!(c > prev, "{c:?} after {prev:?}");
            prev = c;
        }
        assert_eq!(civil_from_days(146_097), (2370, 1, 1));
    }
}

/// Replay comparison (src/session/replay.rs).
mod replay_diff {
    use fitbench::session::replay::*;
    use serde_json::Value;

    use serde_json::json;

    #[test]
    fn first_difference_finds_the_path() {
        let a = json!({"outcome": {"kind": "param_set", "new": 60.0, "xs": [1, 2, 3]}});
        assert_eq!(first_difference("", &a, &a.clone()), None);
        let b =
            json!({"outcome": {"kind": "param_set", "new": 60.000000000000014, "xs": [1, 2, 3]}});
        let (p, ra, rb) = first_difference("", &a, &b).unwrap();
        assert_eq!(p, "outcome.new");
        assert_eq!((ra, rb), (json!(60.0), json!(60.000000000000014)));
        let c = json!({"outcome": {"kind": "param_set", "new": 60.0, "xs": [1, 2]}});
        let (p, ra, rb) = first_difference("", &a, &c).unwrap();
        assert_eq!(
            (p.as_str(), ra, rb),
            ("outcome.xs[2]", json!(3), Value::Null)
        );
        let d = json!({"outcome": {"kind": "param_set", "new": 60.0, "xs": [1, 2, 3], "extra": 1}});
        assert_eq!(first_difference("", &a, &d).unwrap().0, "outcome.extra");
    }

    #[test]
    fn json_text_round_trips_f64_bits() {
        // Values whose shortest decimal has 17 digits: the parser must give back the same bits.
        let mut x = 0.1f64;
        for i in 0..2000 {
            x = (x * 1.000_000_119 + (i as f64).sqrt() * 1e-7).fract() + 1e-300 * i as f64;
            let v = serde_json::to_value(x).unwrap();
            let text = serde_json::to_string(&v).unwrap();
            let back: Value = serde_json::from_str(&text).unwrap();
            assert_eq!(back.as_f64().unwrap().to_bits(), x.to_bits(), "{text}");
            assert_eq!(back, v);
        }
    }
}
