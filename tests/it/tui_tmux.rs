//! End to end in a real terminal: tmux runs the built `fitbench tui peg` with a temporary
//! session store, keys are sent, the pane is captured and checked for the task's real numbers,
//! the window is resized, `q` quits, and the session on disk replays with `--verify`.
//! Skipped with a message when tmux is not installed, unless `FITBENCH_REQUIRE_TMUX` is set
//! (as CI sets it): then a missing tmux fails them.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_fitbench");

struct Tmux {
    socket: String,
}

impl Tmux {
    fn run(&self, args: &[&str]) -> Output {
        Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("tmux runs")
    }

    fn screen(&self) -> String {
        String::from_utf8_lossy(&self.run(&["capture-pane", "-p"]).stdout).into_owned()
    }

    fn keys(&self, literal: &str) {
        self.run(&["send-keys", "-l", literal]);
    }

    fn key(&self, name: &str) {
        self.run(&["send-keys", name]);
    }

    /// Wait until the pane shows `what` (up to 60 s on a loaded machine).
    fn wait_for(&self, what: &str) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if s.contains(what) {
                return s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "the pane never showed `{what}`; it shows:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .output();
    }
}

/// Whether tmux runs here; without it a test skips with a message, or fails when
/// `FITBENCH_REQUIRE_TMUX` is set.
fn tmux_here() -> bool {
    let here = Command::new("tmux").arg("-V").output().is_ok();
    assert!(
        here || std::env::var_os("FITBENCH_REQUIRE_TMUX").is_none(),
        "tmux is not installed and FITBENCH_REQUIRE_TMUX is set"
    );
    if !here {
        eprintln!("skipped: tmux is not installed");
    }
    here
}

fn fitbench(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .env("FITBENCH_SESSIONS", dir)
        .args(args)
        .output()
        .expect("fitbench runs")
}

#[test]
fn tui_in_tmux_records_a_session_that_verifies() {
    if !tmux_here() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let t = Tmux {
        socket: format!("fitbench-tui-{}-{nanos}", std::process::id()),
    };
    let cmd = format!(
        "FITBENCH_SESSIONS='{}' '{BIN}' tui peg; echo EXIT=$?; sleep 60",
        dir.path().display()
    );
    let out = t.run(&[
        "new-session",
        "-d",
        "-x",
        "160",
        "-y",
        "48",
        "sh",
        "-c",
        &cmd,
    ]);
    assert!(out.status.success(), "tmux new-session: {out:?}");

    // The real figures of the peg task (as `fitbench show peg` measures them).
    let s = t.wait_for("24.51 x 24.51 x 46.00 mm");
    assert!(
        s.contains("80.00 x 80.00 x 40.00 mm, 1292 tris, 65 pieces"),
        "{s}"
    );
    assert!(s.contains("bore   25.000 mm dia over  29.50 mm"), "{s}");
    assert!(s.contains("robot fitarm: base -> palm, 7 DoF"), "{s}");
    assert!(s.contains("clearance 0.5 mm"), "{s}");

    t.keys(":start hard");
    t.key("Enter");
    let s = t.wait_for("▸hard");
    assert!(s.contains("start hard"), "{s}");
    t.keys(":set kp 60");
    t.key("Enter");
    let s = t.wait_for("kp: 50 -> 60 1/s^2");
    assert!(s.contains("kp 60  kd 9"), "{s}");

    // Plan from the hard start as a job, and show it with its time slider.
    t.key("2");
    t.key("p");
    let s = t.wait_for("plan: 80 steps along the plan, 20 on the goal");
    assert!(s.contains("step 1/100"), "{s}");
    t.key("}");
    t.wait_for("step 11/100");
    t.key("1");

    // A resize redraws at the new size with the same state.
    t.run(&["resize-window", "-x", "80", "-y", "24"]);
    let s = t.wait_for("kp 60  kd 9");
    assert!(s.lines().all(|l| l.chars().count() <= 80), "{s}");

    t.key("q");
    let s = t.wait_for("EXIT=");
    assert!(s.contains("EXIT=0"), "{s}");
    assert!(s.contains("recorded"), "{s}");

    // The session is on disk, finished, with the three actions, and replays bit for bit.
    let store = fitbench::session::Store::new(dir.path());
    let listing = store.list().unwrap();
    assert_eq!(listing.sessions.len(), 1, "{:?}", listing.sessions);
    let sess = &listing.sessions[0];
    assert!(!sess.interrupted);
    let rec = store.read(&sess.id).unwrap();
    let cmds: Vec<&str> = rec.records.iter().map(|r| r.command.as_str()).collect();
    assert_eq!(cmds, ["task peg", "start hard", "set kp 60", "plan"]);
    assert_eq!(rec.manifest.front, "tui");
    assert_eq!(rec.manifest.params.kp, 60.0);
    let v = fitbench(dir.path(), &["replay", &sess.id, "--verify"]);
    assert!(v.status.success(), "replay --verify: {v:?}");
    assert!(String::from_utf8_lossy(&v.stdout).contains("0 mismatches"));
}

#[test]
fn replay_flag_opens_a_session_read_only() {
    if !tmux_here() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("s.fbs");
    std::fs::write(&script, "task peg\nstart easy\nset kd 7\n").unwrap();
    let r = fitbench(dir.path(), &["run", script.to_str().unwrap()]);
    assert!(r.status.success(), "{r:?}");
    let store = fitbench::session::Store::new(dir.path());
    let id = store.list().unwrap().sessions[0].id.clone();
    let t = Tmux {
        socket: format!("fitbench-tui-replay-{}", std::process::id()),
    };
    let cmd = format!(
        "FITBENCH_SESSIONS='{}' '{BIN}' tui --replay {id}; echo EXIT=$?; sleep 60",
        dir.path().display()
    );
    t.run(&[
        "new-session",
        "-d",
        "-x",
        "120",
        "-y",
        "30",
        "sh",
        "-c",
        &cmd,
    ]);
    let s = t.wait_for("recorded outcome 1/3");
    assert!(s.contains("(read-only)"), "{s}");
    t.key("End");
    let s = t.wait_for("recorded outcome 3/3");
    assert!(s.contains("kd: 9 -> 7 1/s"), "{s}");
    // An action is refused: nothing may change a replayed session.
    t.keys(":set kp 1");
    t.key("Enter");
    t.wait_for("read-only replay");
    // `v` re-verifies it as a job, as `replay --verify` does.
    t.key("v");
    t.wait_for("verified: 3 actions replayed, 0 mismatches");
    t.key("q");
    assert!(t.wait_for("EXIT=").contains("EXIT=0"));
    assert_eq!(store.list().unwrap().sessions.len(), 1, "no new session");
    assert_eq!(store.read(&id).unwrap().records.len(), 3);
}

/// A tmux server of its own running `fitbench tui peg` at 120x36, with training made quick
/// (T = 30 + 10, 2 samples) and kept from succeeding (kp 0), so a job is still running when
/// it is cancelled.
fn quick_peg_in_tmux(dir: &Path, name: &str) -> Tmux {
    let t = Tmux {
        socket: format!("fitbench-tui-{name}-{}", std::process::id()),
    };
    let cmd = format!(
        "FITBENCH_SESSIONS='{}' '{BIN}' tui peg; echo EXIT=$?; sleep 60",
        dir.display()
    );
    let out = t.run(&[
        "new-session",
        "-d",
        "-x",
        "120",
        "-y",
        "36",
        "sh",
        "-c",
        &cmd,
    ]);
    assert!(out.status.success(), "tmux new-session: {out:?}");
    t.wait_for("clearance 0.5 mm");
    for (set, shown) in [
        (":set samples 2", "samples: 5 -> 2"),
        (":set t_traj 30", "t_traj: 80 -> 30"),
        (":set t_final 10", "t_final: 20 -> 10"),
        (":set kp 0", "kp: 50 -> 0"),
        (":set servo_omega 0", "servo_omega: 25 -> 0"),
    ] {
        t.keys(set);
        t.key("Enter");
        t.wait_for(shown);
    }
    t
}

/// The one session in `dir`: finished, replaying with 0 mismatches; its records.
fn the_session_replays(dir: &Path) -> Vec<fitbench::session::ActionRecord> {
    let store = fitbench::session::Store::new(dir);
    let listing = store.list().unwrap();
    assert_eq!(listing.sessions.len(), 1, "{:?}", listing.sessions);
    assert!(!listing.sessions[0].interrupted);
    let id = listing.sessions[0].id.clone();
    let v = fitbench(dir, &["replay", &id, "--verify"]);
    assert!(v.status.success(), "replay --verify: {v:?}");
    assert!(String::from_utf8_lossy(&v.stdout).contains("0 mismatches"));
    store.read(&id).unwrap().records
}

/// The iterations a recorded training outcome holds.
fn recorded_iterations(r: &fitbench::session::ActionRecord) -> usize {
    match r.typed_outcome().unwrap() {
        Some(fitbench::workbench::Outcome::Trained(t)) => {
            assert!(t.cancelled, "{t:?}");
            t.iterations.len()
        }
        other => panic!("`{}` recorded {other:?}", r.command),
    }
}

#[test]
fn cancelling_ilqg_and_quitting_during_train_keep_the_finished_iterations() {
    if !tmux_here() {
        return;
    }
    // `x` during `ilqg 40`, after some iterations.
    let dir = tempfile::tempdir().unwrap();
    let t = quick_peg_in_tmux(dir.path(), "cancel");
    t.keys(":plan");
    t.key("Enter");
    t.wait_for("plan from easy");
    t.key("3");
    t.keys(":ilqg 40");
    t.key("Enter");
    t.wait_for("ilqg 3/40");
    t.key("x");
    t.wait_for("cancelled after");
    t.key("q");
    assert!(t.wait_for("EXIT=").contains("EXIT=0"));
    drop(t);
    let recs = the_session_replays(dir.path());
    let last = recs.last().unwrap();
    assert_eq!(last.command, "ilqg 40 (cancelled)");
    assert!((2..40).contains(&recorded_iterations(last)));

    // `q`, `y` during `train`: quitting cancels the job the same way.
    let dir = tempfile::tempdir().unwrap();
    let t = quick_peg_in_tmux(dir.path(), "quit");
    t.key("3");
    t.key("r");
    t.wait_for("train 3/20");
    t.key("q");
    t.wait_for("a job is running");
    t.key("y");
    assert!(t.wait_for("EXIT=").contains("EXIT=0"));
    drop(t);
    let recs = the_session_replays(dir.path());
    let last = recs.last().unwrap();
    assert_eq!(last.command, "train (cancelled)");
    assert!((2..20).contains(&recorded_iterations(last)));
}
