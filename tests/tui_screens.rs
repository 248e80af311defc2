//! Snapshots of every screen through ratatui's TestBackend, at 80x24 and 160x48: the Task
//! screen with peg loaded through the app (so the figures are the real ones), the Plan and
//! Train views with constructed data, the Sessions screen over a temporary store.

use fitbench::session::Store;
use fitbench::tui::data::{IterRow, PlanData, TaskInfo, TrainData};
use fitbench::tui::views::{render_plan, render_train};
use fitbench::tui::{App, Mode, Tab, render};
use fitbench::workbench::Action;
use nalgebra::Point3;
use ratatui::Terminal;
use ratatui::backend::TestBackend;

const SIZES: [(u16, u16); 2] = [(80, 24), (160, 48)];

fn screen(w: u16, h: u16, draw: impl FnOnce(&mut ratatui::Frame)) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).expect("test terminal");
    t.draw(draw).expect("draw");
    t.backend().to_string()
}

/// An app with peg loaded, recording into a temporary store; session ids are masked.
fn peg_app(dir: &std::path::Path) -> App {
    let mut app = App::new(Store::new(dir), 0, "test").expect("store");
    app.submit(Action::LoadTask { task: "peg".into() });
    app.wait_idle();
    assert!(app.scene().is_some(), "the peg models loaded");
    app
}

fn app_screen(app: &App, w: u16, h: u16) -> String {
    let s = screen(w, h, |f| render(f, f.area(), &app.view()));
    match app.session_id() {
        Some(id) => s.replace(id, "YYYYMMDD-HHMMSS-xxxx"),
        None => s,
    }
}

#[test]
fn task_screen_with_peg() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    for (w, h) in SIZES {
        let s = app_screen(&app, w, h);
        // The real figures of the peg task, as `fitbench show peg` prints them.
        assert!(s.contains("24.51 x 24.51 x 46.00 mm"), "{s}");
        assert!(s.contains("7 DoF"), "{s}");
        insta::assert_snapshot!(format!("task_peg_{w}x{h}"), s);
    }
    app.submit(Action::SetStart {
        start: "hard".into(),
    });
    app.wait_idle();
    let s = app_screen(&app, 160, 48);
    assert!(s.contains("▸hard"), "{s}");
    insta::assert_snapshot!("task_peg_hard_160x48", s);
    app.ui.mode = Mode::Help;
    insta::assert_snapshot!("help_80x24", app_screen(&app, 80, 24));
}

#[test]
fn unbuilt_screens_say_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    for tab in [Tab::Plan, Tab::Train, Tab::Generalise] {
        app.ui.tab = tab;
        let s = app_screen(&app, 80, 24);
        if tab == Tab::Plan {
            // The workbench has the plan action: the hint says how to make one.
            assert!(s.contains("no plan yet: press p or type :plan"), "{s}");
        } else if tab == Tab::Train {
            assert!(s.contains("no ilqg yet: press n or type :ilqg"), "{s}");
        } else {
            assert!(s.contains("not built in this version"), "{s}");
        }
        insta::assert_snapshot!(format!("missing_{}_80x24", tab.title()), s);
    }
}

#[test]
fn plan_screen_with_the_workbench_plan() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    app.submit(Action::SetStart {
        start: "hard".into(),
    });
    app.submit(Action::Plan);
    app.wait_idle();
    app.ui.tab = Tab::Plan;
    app.ui.plan_cursor = 30;
    for (w, h) in SIZES {
        let s = app_screen(&app, w, h);
        assert!(
            s.contains("plan: 80 steps along the plan, 20 on the goal"),
            "{s}"
        );
        assert!(s.contains("t = 1.50 s  step 31/100"), "{s}");
        insta::assert_snapshot!(format!("plan_workbench_{w}x{h}"), s);
    }
}

/// A reference trajectory from the easy start straight down to the goal: 80 steps along the
/// plan, 20 on the goal.
fn plan_for(s: &TaskInfo) -> PlanData {
    let start = s.start_pose("easy").expect("easy start");
    let a: Vec<Point3<f64>> = s
        .ee_points
        .iter()
        .map(|p| start * Point3::from(*p))
        .collect();
    let b = s.goal_points();
    let mut ee = Vec::new();
    for i in 0..100 {
        let f = (i as f64 / 79.0).min(1.0);
        ee.push([0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * f));
    }
    PlanData {
        ee,
        t_traj: 80,
        dt: s.dt,
    }
}

#[test]
fn plan_view_with_constructed_data() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    let scene = app.scene().expect("scene").clone();
    let plan = plan_for(&scene);
    // Look at the goal from close by, so the path down into the hole fills the view.
    app.ui.camera.target = Point3::from(scene.goal_pose.translation.vector);
    app.ui.camera.half_width = 0.06;
    for (w, h) in SIZES {
        let s = screen(w, h, |f| {
            render_plan(f, f.area(), Some(&scene), &plan, &app.ui.camera, 40)
        });
        // Step 41 of 100 at 0.05 s per step.
        assert!(s.contains("t = 2.00 s  step 41/100"), "{s}");
        assert!(s.contains("●") && s.contains("◆"), "{s}");
        insta::assert_snapshot!(format!("plan_{w}x{h}"), s);
    }
}

fn train_data() -> TrainData {
    let rows = (0..12)
        .map(|i| {
            let d = 40.0 * (-0.45 * i as f64).exp();
            IterRow {
                cost: 2.0 * (-0.3 * i as f64).exp() + 0.1,
                kl: 0.2 - 0.01 * i as f64,
                eta: 1.0 + 0.5 * i as f64,
                step_mult: if i % 3 == 2 { 0.5 } else { 1.0 },
                final_distance_mm: d,
                success: d <= 2.0,
            }
        })
        .collect();
    TrainData {
        rows,
        distance_mm: (0..100)
            .map(|t| 60.0 * (-(t as f64) / 25.0).exp() + 0.8)
            .collect(),
        dt: 0.05,
        success_mm: 2.0,
    }
}

#[test]
fn train_view_with_constructed_data() {
    let t = train_data();
    for (w, h) in SIZES {
        let s = screen(w, h, |f| render_train(f, f.area(), &t));
        assert!(
            s.contains("cost per iteration") && s.contains("2 mm"),
            "{s}"
        );
        // The last iteration is in the table: 40 exp(-0.45 * 11) = 0.28 mm, a success.
        assert!(s.contains("0.28") && s.contains("yes"), "{s}");
        insta::assert_snapshot!(format!("train_{w}x{h}"), s);
    }
}

#[test]
fn sessions_screen_over_a_temporary_store() {
    let dir = tempfile::tempdir().unwrap();
    // Two sessions recorded through the app: one finished, one interrupted (a crash).
    let app = peg_app(dir.path());
    app.close().expect("finish");
    let mut app = peg_app(dir.path());
    app.submit(Action::SetParam {
        name: "kp".into(),
        value: fitbench::workbench::ParamValue::Real(60.0),
    });
    app.wait_idle();
    drop(app);
    let mut app = App::new(Store::new(dir.path()), 0, "test").expect("store");
    app.ui.tab = Tab::Sessions;
    let listed: Vec<_> = app.view().sessions.to_vec();
    assert_eq!(listed.len(), 3);
    assert_eq!(
        listed
            .iter()
            .map(|s| (s.actions, s.interrupted))
            .collect::<Vec<_>>(),
        [(1, false), (2, true), (0, true)]
    );
    let own = app.session_id().unwrap_or("-").to_string();
    let mask = |mut s: String| {
        for (i, x) in listed.iter().enumerate() {
            s = s.replace(&x.id, &format!("session-{i}-id-xxxxxx"));
            // The replay view shows the opening time of the session.
            // Sessions opened within one second share a time: mask them all alike.
            s = s.replace(&x.started[..19].replace('T', " "), "2026-01-01 00:00:00");
        }
        s.replace(&own, "session-2-id-xxxxxx")
    };
    for (w, h) in SIZES {
        insta::assert_snapshot!(format!("sessions_{w}x{h}"), mask(app_screen(&app, w, h)));
    }
    // Open the second one and step to its `set`: the recorded outcome, not recomputed.
    app.ui.session_sel = 1;
    app.handle(vec![fitbench::tui::UiCommand::OpenSession(1)]);
    app.ui.replay_pos = 1;
    let s = mask(app_screen(&app, 160, 48));
    assert!(s.contains("kp: 50 -> 60 1/s^2"), "{s}");
    insta::assert_snapshot!("replay_160x48", s);
    insta::assert_snapshot!("replay_80x24", mask(app_screen(&app, 80, 24)));
}

#[test]
fn every_screen_draws_at_any_size_from_tiny_to_wide() {
    // Resizing must never panic or spill: draw every screen, the help and the prompt at
    // sizes from 1x1 up, each the full buffer and nothing outside it.
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    let scene = app.scene().expect("scene").clone();
    let plan = plan_for(&scene);
    let train = train_data();
    for (w, h) in [
        (1, 1),
        (7, 3),
        (20, 6),
        (40, 12),
        (80, 24),
        (123, 37),
        (240, 70),
    ] {
        for tab in Tab::ALL {
            for mode in [Mode::Normal, Mode::Help, Mode::Command] {
                app.ui.tab = tab;
                app.ui.mode = mode;
                let s = app_screen(&app, w, h);
                assert_eq!(s.lines().count(), h as usize);
            }
        }
        let s = screen(w, h, |f| {
            render_plan(f, f.area(), Some(&scene), &plan, &app.ui.camera, 99)
        });
        assert_eq!(s.lines().count(), h as usize);
        let s = screen(w, h, |f| render_train(f, f.area(), &train));
        assert_eq!(s.lines().count(), h as usize);
    }
}

#[test]
fn train_screen_shows_the_workbench_training() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    app.submit(Action::Plan);
    app.submit(Action::Ilqg { n: 1 });
    app.wait_idle();
    app.ui.tab = Tab::Train;
    let s = app_screen(&app, 160, 48);
    assert!(!s.contains("no ilqg yet"), "{s}");
    assert!(s.contains("final mm") && s.contains("step"), "{s}");
}
