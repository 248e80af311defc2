//! The application over the workbench: actions run as jobs in order while keys are handled,
//! every finished action is recorded, and a task's models load once per content hash.

use std::sync::Arc;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use fitbench::session::Store;
use fitbench::tui::{App, on_key};
use fitbench::workbench::{Action, ParamValue};

#[test]
fn keys_are_handled_while_jobs_run_and_every_action_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = App::new(Store::new(dir.path()), 0, "test").unwrap();
    app.submit(Action::LoadTask { task: "peg".into() });
    app.submit(Action::SetStart {
        start: "hard".into(),
    });
    app.submit(Action::SetParam {
        name: "kp".into(),
        value: ParamValue::Real(60.0),
    });
    // The job runs on its own thread: the key is handled now, not after it.
    assert!(app.busy());
    let yaw = app.ui.camera.yaw;
    let cmds = on_key(
        &mut app.ui,
        KeyEvent::new(KeyCode::Char('l'), KeyModifiers::NONE),
    );
    app.handle(cmds);
    assert!(app.ui.job_running);
    assert_ne!(app.ui.camera.yaw, yaw);
    app.wait_idle();
    assert_eq!(app.workbench().state().start.as_deref(), Some("hard"));
    assert_eq!(app.workbench().params().kp, 60.0);
    let id = app.close().unwrap().expect("a session");
    let s = Store::new(dir.path()).read(&id).unwrap();
    let cmds: Vec<&str> = s.records.iter().map(|r| r.command.as_str()).collect();
    assert_eq!(cmds, ["task peg", "start hard", "set kp 60"]);
    assert!(!s.interrupted());
    let v = fitbench::session::replay::verify(&s, &mut |_, _| {});
    assert!(v.mismatches.is_empty(), "{:?}", v.mismatches);
}

#[test]
fn models_load_once_per_content_hash() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = App::new(Store::new(dir.path()), 0, "test").unwrap();
    app.submit(Action::LoadTask { task: "peg".into() });
    app.wait_idle();
    let first = Arc::clone(app.scene().expect("peg scene"));
    app.submit(Action::LoadTask {
        task: "gear".into(),
    });
    app.wait_idle();
    let gear = Arc::clone(app.scene().expect("gear scene"));
    assert_ne!(gear.content_hash, first.content_hash);
    app.submit(Action::LoadTask { task: "peg".into() });
    app.wait_idle();
    // The same models, not a second load.
    assert!(Arc::ptr_eq(&first, app.scene().unwrap()));
    // The scene is what `fitbench show peg` measures: a 25 mm bore 29.5 mm long.
    let bore = first.parts[0]
        .profile
        .iter()
        .find(|s| matches!(s.kind, fitbench::cad::AxialKind::Bore))
        .expect("a bore");
    assert!((bore.diameter_mm - 25.0).abs() < 0.01, "{bore:?}");
    assert!((bore.length_mm() - 29.5).abs() < 0.01, "{bore:?}");
}

#[test]
fn a_bad_task_is_an_error_message_and_a_recorded_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = App::new(Store::new(dir.path()), 0, "test").unwrap();
    app.submit(Action::LoadTask {
        task: "/nonexistent/task.toml".into(),
    });
    app.wait_idle();
    let m = app.ui.message.clone().expect("a message");
    assert!(
        m.error && m.text.contains("/nonexistent/task.toml"),
        "{m:?}"
    );
    let id = app.close().unwrap().unwrap();
    let s = Store::new(dir.path()).read(&id).unwrap();
    assert_eq!(s.records.len(), 1);
    assert!(s.records[0].error.is_some());
}

#[test]
fn a_cancelled_job_changes_nothing_and_is_not_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = App::new(Store::new(dir.path()), 0, "test").unwrap();
    app.submit(Action::LoadTask { task: "peg".into() });
    app.wait_idle();
    app.submit(Action::LoadTask {
        task: "gear".into(),
    });
    // Cancel at once: the job stops at its next check, or finishes first if it is quicker.
    app.handle(vec![fitbench::tui::UiCommand::CancelJob]);
    app.wait_idle();
    let task = app
        .workbench()
        .state()
        .task
        .as_ref()
        .unwrap()
        .task
        .spec
        .name
        .clone();
    let id = app.close().unwrap().unwrap();
    let s = Store::new(dir.path()).read(&id).unwrap();
    let cmds: Vec<&str> = s.records.iter().map(|r| r.command.as_str()).collect();
    if task == "peg" {
        assert_eq!(
            cmds,
            ["task peg"],
            "cancelled: nothing changed, nothing recorded"
        );
    } else {
        assert_eq!(
            cmds,
            ["task peg", "task gear"],
            "finished before the cancel"
        );
    }
    // Either way the session replays bit for bit.
    let v = fitbench::session::replay::verify(&s, &mut |_, _| {});
    assert!(v.mismatches.is_empty(), "{:?}", v.mismatches);
}
