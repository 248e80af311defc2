//! Crash safety: a process writing a session is killed with SIGKILL; the session must read
//! back with every complete record, at most one torn line (a warning), marked interrupted,
//! and its recorded prefix must replay bit for bit.
//!
//! [`kill_while_recording`] is the harness. It is pointed at (1) a child process that records
//! real workbench actions through the session store as fast as it can (this test binary re-run
//! with `FITBENCH_CRASH_CHILD` set), (2) `fitbench run` of a long script of short actions, and
//! (3) a script whose `ilqg 10` is killed in the middle.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fitbench::session::{Store, replay};
use fitbench::workbench::{Action, ParamValue, Workbench};

const CHILD_ENV: &str = "FITBENCH_CRASH_CHILD";

/// Not a test of its own: the body of the child process, which the test below starts with
/// `FITBENCH_CRASH_CHILD` naming its store.
#[test]
#[ignore = "helper: the child process of a_killed_writer_loses_nothing_but_its_last_line"]
fn crash_child_appender() {
    let dir = std::env::var_os(CHILD_ENV).expect("FITBENCH_CRASH_CHILD names the store");
    let store = Store::new(dir);
    let mut wb = Workbench::new(4);
    let mut w = store.create(4, "crash-child").unwrap();
    for i in 0u64.. {
        // `help` records a few kilobytes, so a kill often lands in the middle of a write.
        let action = if i % 2 == 0 {
            Action::Help
        } else {
            Action::SetParam {
                name: "samples".into(),
                value: ParamValue::Integer(1 + i % 100),
            }
        };
        w.apply(&mut wb, None, action, &mut |_| {})
            .unwrap()
            .unwrap();
    }
}

/// Start `cmd` (which records one session into `store`), SIGKILL it once the session's log
/// holds at least `min_records` complete lines, then check what is on disk. Returns the
/// number of records that survived.
fn kill_while_recording(mut cmd: Command, store: &Path, min_records: usize) -> usize {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the recording process");
    let t0 = Instant::now();
    let log = loop {
        let found = std::fs::read_dir(store).ok().and_then(|rd| {
            rd.flatten()
                .map(|e| e.path().join("log.jsonl"))
                .find(|p| p.is_file())
        });
        if let Some(log) = found {
            let n = std::fs::read(&log)
                .map(|b| b.iter().filter(|&&c| c == b'\n').count())
                .unwrap_or(0);
            if n >= min_records {
                break log;
            }
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("the recording process wrote fewer than {min_records} records in 60 s");
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the recording process ended on its own ({status}) before it was killed");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    child.kill().expect("SIGKILL"); // Child::kill is SIGKILL on Unix
    let _ = child.wait();
    let dir = log.parent().unwrap();
    let id = dir.file_name().unwrap().to_str().unwrap();
    let bytes = std::fs::read(&log).unwrap();
    let complete = bytes.iter().filter(|&&c| c == b'\n').count();
    let s = Store::new(store)
        .read(id)
        .expect("a killed session still reads");
    assert!(s.interrupted(), "no end record after a kill");
    assert_eq!(s.records.len(), complete, "every complete line is a record");
    assert!(s.records.len() >= min_records);
    let torn = !bytes.is_empty() && *bytes.last().unwrap() != b'\n';
    assert_eq!(s.warnings.len(), usize::from(torn), "{:?}", s.warnings);
    let listing = Store::new(store).list().unwrap();
    assert_eq!(listing.sessions.len(), 1);
    assert!(listing.sessions[0].interrupted);
    let r = replay::verify(&s, &mut |_, _| {});
    assert!(r.mismatches.is_empty(), "{:?}", r.mismatches.first());
    s.records.len()
}

#[test]
fn a_killed_writer_loses_nothing_but_its_last_line() {
    for round in 0..3 {
        let store = tempfile::tempdir().unwrap();
        let mut cmd = Command::new(std::env::current_exe().unwrap());
        cmd.args([
            "session_crash::crash_child_appender",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(CHILD_ENV, store.path());
        let n = kill_while_recording(cmd, store.path(), 20 + 15 * round);
        assert!(n >= 20);
    }
}

#[test]
fn a_killed_fitbench_run_replays_what_it_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/fixture/task.toml");
    let mut script = format!("task {}\n", fixture.display());
    for i in 0..20_000 {
        script += if i % 2 == 0 {
            "help\n"
        } else {
            "set kl_step 0.5\n"
        };
    }
    let path = dir.path().join("long.fbs");
    std::fs::write(&path, script).unwrap();
    let store = dir.path().join("store");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_fitbench"));
    cmd.arg("--quiet")
        .arg("--sessions")
        .arg(&store)
        .arg("run")
        .arg(&path);
    let n = kill_while_recording(cmd, &store, 200);
    assert!((200..20_001).contains(&n), "{n}");
}

/// The case: SIGKILL in the middle of a long action (`ilqg 200` on the built-in peg,
/// minutes of rollouts). Every action completed before it (task, start, plan) is in the log
/// and replays; the killed action left no line; the session lists as interrupted.
#[test]
fn a_kill_in_the_middle_of_ilqg_keeps_every_completed_action() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("train.fbs");
    std::fs::write(&path, "task peg\nstart easy\nplan\nilqg 200\n").unwrap();
    let store = dir.path().join("store");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_fitbench"));
    cmd.arg("--quiet")
        .arg("--sessions")
        .arg(&store)
        .arg("run")
        .arg(&path);
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start fitbench run");
    let t0 = Instant::now();
    // Wait until the three quick actions are recorded, then give ilqg time to be mid-way.
    loop {
        let n = std::fs::read_dir(&store)
            .ok()
            .and_then(|rd| {
                rd.flatten()
                    .map(|e| e.path().join("log.jsonl"))
                    .find(|p| p.is_file())
            })
            .and_then(|p| std::fs::read(p).ok())
            .map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count());
        if n >= 3 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "task, start and plan were not recorded in 120 s"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "fitbench run ended before the kill"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "ilqg 200 finished before the kill"
    );
    child.kill().expect("SIGKILL");
    let _ = child.wait();
    let listing = Store::new(&store).list().unwrap();
    assert_eq!(listing.sessions.len(), 1);
    assert!(listing.sessions[0].interrupted);
    let s = Store::new(&store).read(&listing.sessions[0].id).unwrap();
    assert_eq!(
        s.records.len(),
        3,
        "task, start and plan, and nothing of the killed ilqg"
    );
    let r = replay::verify(&s, &mut |_, _| {});
    assert!(r.mismatches.is_empty(), "{:?}", r.mismatches.first());
}
