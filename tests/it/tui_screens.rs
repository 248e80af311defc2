//! Snapshots of every screen through ratatui's TestBackend, at 80x24 and 160x48: the Task
//! screen with peg loaded through the app (so the figures are the real ones), the Plan and
//! Train screens with the workbench's plan and iterations (a short horizon and 2 samples
//! keep them quick) and with constructed data, the Generalise screen without and with
//! results, the Sessions screen over a temporary store.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use fitbench::session::Store;
use fitbench::tui::data::{
    GeneraliseData, GeneraliseSetup, IterRow, Placement, PlanData, PolicyResult, Split, TaskInfo,
    TrainData,
};
use fitbench::tui::views::{ParamEditor, render_generalise, render_plan, render_train};
use fitbench::tui::{App, Mode, Tab, render};
use fitbench::workbench::{Action, ParamValue, Params};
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
fn screens_before_a_plan_say_what_to_press() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    for tab in [Tab::Plan, Tab::Train, Tab::Generalise] {
        app.ui.tab = tab;
        for (w, h) in SIZES {
            let s = app_screen(&app, w, h);
            match tab {
                // The workbench has the plan action: the hint says how to make one.
                Tab::Plan => assert!(s.contains("no plan yet: press p or type :plan"), "{s}"),
                // The editor lists every parameter with its value and unit.
                Tab::Train => {
                    assert!(
                        s.contains("no training yet") && s.contains("r  train"),
                        "{s}"
                    );
                    for p in fitbench::workbench::PARAMS {
                        assert!(s.contains(p.name), "{} missing\n{s}", p.name);
                    }
                    assert!(s.contains("1/s^2") && s.contains("mp-ilqg"), "{s}");
                }
                _ => assert!(
                    s.contains("not available yet") && s.contains("placements"),
                    "{s}"
                ),
            }
            insta::assert_snapshot!(format!("before_{}_{w}x{h}", tab.title()), s);
        }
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
                samples_final_mm: 1.5 * d,
                rollouts: 5 * (i + 1),
            }
        })
        .collect();
    let curve = |a: f64, tau: f64, floor: f64| -> Vec<f64> {
        (0..100)
            .map(|t| a * (-(t as f64) / tau).exp() + floor)
            .collect()
    };
    TrainData {
        method: "mp-ilqg".into(),
        rows,
        distance_mm: curve(60.0, 25.0, 0.28),
        samples_mm: vec![curve(70.0, 30.0, 3.0), curve(50.0, 20.0, 1.2)],
        dt: 0.05,
        success_mm: 2.0,
        live: false,
    }
}

fn editor(p: &Params) -> ParamEditor<'_> {
    ParamEditor {
        shown: p,
        committed: p,
        sel: 0,
        editing: None,
    }
}

#[test]
fn train_view_with_constructed_data() {
    let t = train_data();
    let p = Params::default();
    for (w, h) in SIZES {
        let s = screen(w, h, |f| render_train(f, f.area(), Some(&t), &editor(&p)));
        assert!(
            s.contains("cost per iteration") && s.contains("2 mm") && s.contains("noise-free"),
            "{s}"
        );
        // The last iteration is in the table: 40 exp(-0.45 * 11) = 0.28 mm, a success.
        assert!(s.contains("0.28") && s.contains("yes"), "{s}");
        insta::assert_snapshot!(format!("train_{w}x{h}"), s);
    }
}

/// The Train screen after a plan and three iterations on the workbench (T = 30 + 10 steps,
/// 2 samples): the table lists the workbench's own figures, the distance chart has the
/// samples and the noise-free rollout.
#[test]
fn train_screen_after_a_few_iterations() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    for (name, v) in [("samples", 2), ("t_traj", 30), ("t_final", 10)] {
        app.submit(Action::SetParam {
            name: name.into(),
            value: ParamValue::Integer(v),
        });
    }
    app.submit(Action::Plan);
    app.submit(Action::Ilqg { n: 2 });
    app.submit(Action::Ilqg { n: 1 });
    app.wait_idle();
    app.ui.tab = Tab::Train;
    let trainer = app.workbench().state().trainer.clone().expect("a training");
    assert_eq!(trainer.iterations.len(), 3);
    assert_eq!(trainer.last_samples_distance_mm.len(), 2);
    let last = trainer.iterations.last().unwrap();
    for (w, h) in SIZES {
        let s = app_screen(&app, w, h);
        assert!(
            s.contains("mp-ilqg · 3 iterations · 6 rollouts") || s.contains("mp-ilqg · 3 it ·"),
            "{s}"
        );
        assert!(
            s.contains(&format!("{:.2}", last.final_distance_mm)),
            "the last final distance {} is shown\n{s}",
            last.final_distance_mm
        );
        assert!(s.contains("samples") && s.contains("noise-free"), "{s}");
        insta::assert_snapshot!(format!("train_workbench_{w}x{h}"), s);
    }
    // The parameter editor typing a value: the row shows what is typed, the status line
    // the prompt.
    app.ui.param_sel = 1;
    for k in [KeyCode::Enter, KeyCode::Backspace, KeyCode::Char('4')] {
        let cmds = fitbench::tui::on_key(&mut app.ui, KeyEvent::new(k, KeyModifiers::NONE));
        assert!(cmds.is_empty());
    }
    let s = app_screen(&app, 160, 48);
    assert!(s.contains("set kd = 4"), "{s}");
    insta::assert_snapshot!("train_editing_160x48", s);
    app.ui.mode = Mode::Help;
    let s = app_screen(&app, 80, 24);
    assert!(s.contains("help: Train") && s.contains("Left/Right"), "{s}");
    insta::assert_snapshot!("help_train_80x24", s);
}

fn generalise_data() -> GeneraliseData {
    // 10 training placements on a row, 20 test placements on two rows; one of each fails.
    let placements = (0..30)
        .map(|i| {
            let (split, x, y) = if i < 10 {
                (Split::Train, 0.4 + 0.03 * i as f64, 0.1)
            } else {
                let j = i - 10;
                (
                    Split::Test,
                    0.4 + 0.03 * (j % 10) as f64,
                    -0.1 - 0.1 * (j / 10) as f64,
                )
            };
            let ok = i != 3 && i != 17 && i != 25;
            Placement {
                x,
                y,
                roll: 0.0,
                yaw: 0.0,
                split,
                success: Some(ok),
                final_distance_mm: Some(if ok { 0.5 } else { 12.0 }),
            }
        })
        .collect();
    GeneraliseData {
        placements,
        results: vec![
            PolicyResult {
                policy: "attention".into(),
                train: (9, 10),
                test: (18, 20),
            },
            PolicyResult {
                policy: "mlp".into(),
                train: (8, 10),
                test: (5, 20),
            },
        ],
    }
}

#[test]
fn generalise_view_with_constructed_results() {
    let d = generalise_data();
    let setup = GeneraliseSetup::default();
    for (w, h) in SIZES {
        let s = screen(w, h, |f| {
            render_generalise(f, f.area(), &setup, Some(&d), None)
        });
        // Table III: 9/10 and 18/20, 27/30 overall, 0.90 each.
        assert!(s.contains("9/10  0.90") && s.contains("18/20  0.90"), "{s}");
        assert!(
            s.contains("27/30  0.90") && s.contains("13/30  0.43"),
            "{s}"
        );
        assert!(s.contains("■") && s.contains("●"), "{s}");
        assert!(!s.contains("not available yet"), "{s}");
        insta::assert_snapshot!(format!("generalise_{w}x{h}"), s);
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
            for mode in [Mode::Normal, Mode::Help, Mode::Command, Mode::EditParam] {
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
        let p = Params::default();
        let s = screen(w, h, |f| {
            render_train(f, f.area(), Some(&train), &editor(&p))
        });
        assert_eq!(s.lines().count(), h as usize);
        let g = generalise_data();
        let s = screen(w, h, |f| {
            render_generalise(f, f.area(), &GeneraliseSetup::default(), Some(&g), None)
        });
        assert_eq!(s.lines().count(), h as usize);
    }
}
