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
    let yaw = app.ui.view3d.camera.yaw;
    let cmds = on_key(
        &mut app.ui,
        KeyEvent::new(KeyCode::Char('l'), KeyModifiers::NONE),
    );
    app.handle(cmds);
    assert!(app.ui.job_running);
    assert_ne!(app.ui.view3d.camera.yaw, yaw);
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
    let m = app.ui.messages.current.clone().expect("a message");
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

fn press(app: &mut App, code: KeyCode) {
    let cmds = on_key(&mut app.ui, KeyEvent::new(code, KeyModifiers::NONE));
    app.handle(cmds);
}

/// Poll (never blocking on the job) until `done` holds; false if the app went idle first.
fn poll_until(app: &mut App, mut done: impl FnMut(&App) -> bool) -> bool {
    loop {
        app.poll();
        if done(app) {
            return true;
        }
        if !app.busy() {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

/// peg with a short horizon (T = 30 + 10) and 2 samples per iteration, so training is quick.
fn quick_peg(dir: &std::path::Path) -> App {
    let mut app = App::new(Store::new(dir), 0, "test").unwrap();
    app.submit(Action::LoadTask { task: "peg".into() });
    for (name, v) in [("samples", 2), ("t_traj", 30), ("t_final", 10)] {
        app.submit(Action::SetParam {
            name: name.into(),
            value: ParamValue::Integer(v),
        });
    }
    app.wait_idle();
    app
}

/// [`quick_peg`] without a proportional gain and without the servo: the warm start does not
/// track the plan, so a training does not reach the goal within a few iterations and runs
/// until cancelled.
fn quick_peg_that_does_not_insert(dir: &std::path::Path) -> App {
    let mut app = quick_peg(dir);
    app.submit(Action::SetParam {
        name: "kp".into(),
        value: ParamValue::Real(0.0),
    });
    app.submit(Action::SetParam {
        name: "servo_omega".into(),
        value: ParamValue::Real(0.0),
    });
    app.wait_idle();
    app
}

#[test]
fn train_key_runs_in_the_background_draws_live_and_x_cancels() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = quick_peg_that_does_not_insert(dir.path());
    press(&mut app, KeyCode::Char('3'));
    // `r`: train (planning first) for at most max_iterations = 20.
    press(&mut app, KeyCode::Char('r'));
    assert!(app.ui.job_running, "the key returned while the job runs");
    // The Train view shows each iteration as the job reports it, before the job is over.
    let live = poll_until(&mut app, |a| {
        a.view().train.is_some_and(|t| t.live && t.rows.len() >= 2)
    });
    assert!(live, "two iterations were drawn while `train` ran");
    {
        let v = app.view();
        let t = v.train.unwrap();
        assert_eq!(t.samples_mm.len(), 2, "one curve per sample");
        assert_eq!(
            t.distance_mm.len(),
            40,
            "the noise-free rollout, T = 40 steps"
        );
        assert_eq!(t.rows[1].rollouts, 4);
        assert!(
            app.workbench().state().trainer.is_none(),
            "not committed yet"
        );
    }
    press(&mut app, KeyCode::Char('x'));
    app.wait_idle();
    // Cancelled: the plan and the iterations it finished are kept (two at least, since two
    // were drawn), and the view shows them as committed.
    assert!(app.workbench().state().plan.is_some());
    let kept = app.workbench().state().trainer.clone().expect("kept");
    assert!(
        (2..20).contains(&kept.iterations.len()),
        "{}",
        kept.iterations.len()
    );
    let t = app.view().train.expect("the Train view has what was kept");
    assert!(!t.live);
    assert_eq!(t.rows.len(), kept.iterations.len());
    let m = app.ui.messages.current.clone().expect("a message");
    assert!(m.text.contains("cancelled after"), "{m:?}");
    // Two iterations at most, then `e`: the view shows the committed training and the
    // eval's distances are those of the trainer's noise-free rollout.
    app.submit(Action::SetParam {
        name: "max_iterations".into(),
        value: ParamValue::Integer(2),
    });
    press(&mut app, KeyCode::Char('r'));
    app.wait_idle();
    press(&mut app, KeyCode::Char('n'));
    press(&mut app, KeyCode::Char('e'));
    app.wait_idle();
    let trainer = app.workbench().state().trainer.clone().expect("trained");
    assert_eq!(trainer.iterations.len(), 3);
    let v = app.view();
    let t = v.train.expect("the Train view has the training");
    assert!(!t.live);
    assert_eq!(t.rows.len(), 3);
    assert_eq!(
        t.distance_mm,
        trainer.last_eval.as_ref().unwrap().distance_mm
    );
    assert_eq!(
        t.rows[2].final_distance_mm,
        trainer.iterations[2].final_distance_mm
    );
    drop(v);
    let id = app.close().unwrap().expect("a session");
    let s = Store::new(dir.path()).read(&id).unwrap();
    let cmds: Vec<&str> = s.records.iter().map(|r| r.command.as_str()).collect();
    assert_eq!(
        cmds,
        [
            "task peg",
            "set samples 2",
            "set t_traj 30",
            "set t_final 10",
            "set kp 0",
            "set servo_omega 0",
            "train (cancelled)",
            "set max_iterations 2",
            "train",
            "ilqg 1",
            "eval"
        ]
    );
    // The cancelled training replays to the same iterations, bit for bit.
    let v = fitbench::session::replay::verify(&s, &mut |_, _| {});
    assert!(v.mismatches.is_empty(), "{:?}", v.mismatches);
}

#[test]
fn editor_changes_are_recorded_sets_and_bad_values_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = App::new(Store::new(dir.path()), 0, "test").unwrap();
    app.submit(Action::LoadTask { task: "peg".into() });
    app.wait_idle();
    press(&mut app, KeyCode::Char('3'));
    let kp = app.workbench().params().kp;
    // Two steps up before the workbench has run the first: they add up.
    press(&mut app, KeyCode::Right);
    press(&mut app, KeyCode::Right);
    app.wait_idle();
    let stepped = app.workbench().params().kp;
    assert!(stepped > kp, "{kp} -> {stepped}");
    // kd: type 4.5.
    press(&mut app, KeyCode::Down);
    press(&mut app, KeyCode::Enter);
    for _ in 0..8 {
        press(&mut app, KeyCode::Backspace);
    }
    for c in "4.5".chars() {
        press(&mut app, KeyCode::Char(c));
    }
    press(&mut app, KeyCode::Enter);
    // A value out of range: the workbench's message, nothing issued.
    press(&mut app, KeyCode::Enter);
    for _ in 0..8 {
        press(&mut app, KeyCode::Backspace);
    }
    for c in "-3".chars() {
        press(&mut app, KeyCode::Char(c));
    }
    press(&mut app, KeyCode::Enter);
    let m = app.ui.messages.current.clone().expect("an error");
    assert!(
        m.error && m.text.contains("kd") && m.text.contains("[0, 1000]"),
        "{m:?}"
    );
    press(&mut app, KeyCode::Esc);
    app.wait_idle();
    assert_eq!(app.workbench().params().kd, 4.5);
    assert_eq!(app.ui.train.params, *app.workbench().params());
    let id = app.close().unwrap().expect("a session");
    let s = Store::new(dir.path()).read(&id).unwrap();
    let cmds: Vec<String> = s.records.iter().map(|r| r.command.clone()).collect();
    let step1 = fitbench::tui::views::step_value(
        &fitbench::workbench::param_info("kp").unwrap().kind,
        &ParamValue::Real(kp),
        true,
        1,
    );
    assert_eq!(
        cmds,
        [
            "task peg".to_string(),
            format!("set kp {step1}"),
            format!("set kp {stepped}"),
            "set kd 4.5".to_string()
        ]
    );
}

#[test]
fn the_queue_is_listed_and_cleared_and_the_live_session_shows_as_live() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = quick_peg_that_does_not_insert(dir.path());
    app.submit(Action::train(None, None));
    app.submit(Action::SetParam {
        name: "kd".into(),
        value: ParamValue::Real(7.0),
    });
    app.submit(Action::ilqg(1));
    app.handle(vec![fitbench::tui::UiCommand::ShowQueue]);
    let m = app.ui.messages.current.clone().unwrap().text;
    assert!(
        m.contains("queued behind `train`") && m.contains("`set kd 7`, `ilqg 1`"),
        "{m}"
    );
    app.handle(vec![fitbench::tui::UiCommand::ClearQueue]);
    assert!(
        app.ui
            .messages
            .current
            .clone()
            .unwrap()
            .text
            .contains("dropped the 2")
    );
    app.handle(vec![fitbench::tui::UiCommand::CancelJob]);
    app.wait_idle();
    assert_eq!(app.workbench().params().kd, 9.0, "the queued set never ran");
    // The Sessions screen lists this session as live, with its task and actions so far.
    app.refresh_sessions();
    let live = app.view().live_session.clone().expect("recording");
    assert_eq!(live.task.as_deref(), Some("peg"));
    assert!(live.actions >= 5, "{}", live.actions);
    app.ui.tab = fitbench::tui::Tab::Sessions;
    let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(120, 30)).unwrap();
    t.draw(|f| fitbench::tui::render(f, f.area(), &app.view()))
        .unwrap();
    let s = t.backend().to_string();
    assert!(
        s.contains("live (this)") && !s.contains("interrupted"),
        "{s}"
    );
}
