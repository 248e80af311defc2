//! Snapshots of every screen through ratatui's TestBackend, at 80x24 and 160x48: the Task
//! screen with peg loaded through the app (so the figures are the real ones), the Plan and
//! Train screens with the workbench's plan and iterations (a short horizon and 2 samples
//! keep them quick) and with constructed data, the Generalize screen without and with
//! results, the Sessions screen over a temporary store.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use fitbench::experiment::generalize::{
    GeneralizeReport, GeneralizeTimings, PlacementRect, PlacementResult, PolicyReport,
    Split as GSplit, SplitCount,
};
use fitbench::session::Store;
use fitbench::tui::app::ReplayPlot;
use fitbench::tui::data::{
    GeneralizeData, GeneralizeSetup, IterRow, PlanData, TaskInfo, TrainData,
};
use fitbench::tui::views::{
    GeneralizeEditor, ParamEditor, render_generalize, render_plan, render_train,
};
use fitbench::tui::{App, Mode, Tab, render};
use fitbench::workbench::{Action, Outcome, ParamValue, Params, Progress, Workbench};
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
    for tab in [Tab::Plan, Tab::Train, Tab::Generalize] {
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
                    // At 80x24 the editor scrolls: only the first rows show before it does.
                    let shown = if h >= 48 {
                        fitbench::workbench::PARAMS.len()
                    } else {
                        10
                    };
                    for p in &fitbench::workbench::PARAMS[..shown] {
                        assert!(s.contains(p.name), "{} missing\n{s}", p.name);
                    }
                    assert!(s.contains("1/s^2"), "{s}");
                    assert!(h < 48 || s.contains("mp-ilqg"), "{s}");
                }
                // The run's editor, the action `g` issues, no placements yet.
                _ => {
                    assert!(
                        s.contains("generalize train=10 test=20")
                            && s.contains("policy=attention")
                            && s.contains("no placements yet"),
                        "{s}"
                    );
                    for row in [
                        "task",
                        "train",
                        "test",
                        "policy",
                        "seed",
                        "max_iterations",
                        "pretrain_goals",
                        "dagger",
                    ] {
                        assert!(s.contains(row), "{row} missing\n{s}");
                    }
                    assert!(s.contains("peg"), "the workbench's task\n{s}");
                }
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
    app.ui.plan.cursor = 30;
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

#[test]
fn a_stale_plan_is_marked_on_the_plan_and_train_screens() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    app.submit(Action::Plan);
    app.submit(Action::SetParam {
        name: "t_final".into(),
        value: ParamValue::Integer(30),
    });
    app.wait_idle();
    for tab in [Tab::Plan, Tab::Train] {
        app.ui.tab = tab;
        for (w, h) in SIZES {
            let s = app_screen(&app, w, h);
            let flat: String = s.split_whitespace().collect::<Vec<_>>().join(" ");
            assert!(
                flat.contains("the plan is stale (t_final 20 -> 30 since it was made)"),
                "{s}"
            );
            insta::assert_snapshot!(format!("stale_{}_{w}x{h}", tab.title()), s);
        }
    }
    // The Task screen does not use the plan and carries no warning.
    app.ui.tab = Tab::Task;
    assert!(!app_screen(&app, 80, 24).contains("stale"));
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
    app.ui.view3d.camera.target = Point3::from(scene.goal_pose.translation.vector);
    app.ui.view3d.camera.zoom = 3.0;
    for (w, h) in SIZES {
        let s = screen(w, h, |f| {
            render_plan(f, f.area(), Some(&scene), &plan, &app.ui.view3d.camera, 40)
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
        cost_per_step: curve(0.4, 20.0, -0.2),
        eval_cost_per_step: curve(0.3, 15.0, -0.25),
        dt: 0.05,
        success_mm: 2.0,
        live: false,
        repeats: Some((17, 20)),
        polish: Some(fitbench::gps::Polish {
            iterations: 2,
            rollouts: 30,
            kept_iterations: 9,
            rehearsal_successes: 9,
            rehearsals: 10,
        }),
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
            (s.contains("cost per iteration") || s.contains("cost/iter"))
                && s.contains("2 mm")
                && s.contains("noise-free"),
            "{s}"
        );
        assert!(
            s.contains("cost per step") || s.contains("cost/step"),
            "the cost over time of the latest iteration\n{s}"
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
    app.submit(Action::ilqg(2));
    app.submit(Action::ilqg(1));
    app.wait_idle();
    app.ui.tab = Tab::Train;
    let trainer = app.workbench().state().trainer.clone().expect("a training");
    assert_eq!(trainer.iterations.len(), 3);
    assert_eq!(trainer.last_samples_distance_mm.len(), 2);
    let last = trainer.iterations.last().unwrap();
    // The cost over time of the latest iteration: one value per step (T = 40), and summed
    // over the steps the samples' mean is the iteration's cost (the mean total cost of its
    // samples, which the iLQG update computed on its own).
    assert_eq!(trainer.last_samples_cost.len(), 40);
    let total: f64 = trainer.last_samples_cost.iter().sum();
    assert!(
        (total - last.cost).abs() <= 1e-9 * last.cost.abs().max(1.0),
        "sum of the per-step mean {total} vs the iteration's cost {}",
        last.cost
    );
    let view = app.view();
    let t = view.train.expect("train data");
    assert_eq!(t.cost_per_step, trainer.last_samples_cost);
    // The noise-free rollout's per-step cost is the cost of its own states and torques.
    let eval = trainer.last_eval.as_ref().expect("an evaluation");
    assert_eq!(t.eval_cost_per_step, trainer.step_costs(eval));
    assert_eq!(t.eval_cost_per_step.len(), 40);
    drop(view);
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
        assert!(
            s.contains("cost per step") || s.contains("cost/step"),
            "{s}"
        );
        insta::assert_snapshot!(format!("train_workbench_{w}x{h}"), s);
    }
    // The parameter editor typing a value: the row shows what is typed, the status line
    // the prompt.
    app.ui.train.sel = 1;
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

/// A run as the workbench reports it: 10 training placements on a row, 20 test placements
/// on two rows, inside the rectangle they were drawn from; one training and two test
/// placements fail for the attention network (the training one where its iLQG teacher
/// failed too), the MLP does worse.
fn generalize_report() -> GeneralizeReport {
    let placements = |fails: &[usize]| -> Vec<PlacementResult> {
        (0..30)
            .map(|i| {
                let (split, x, y) = if i < 10 {
                    (GSplit::Train, 0.4 + 0.015 * i as f64, 0.05)
                } else {
                    let j = i - 10;
                    (
                        GSplit::Test,
                        0.4 + 0.015 * (j % 10) as f64,
                        -0.02 - 0.05 * (j / 10) as f64,
                    )
                };
                let ok = !fails.contains(&i);
                PlacementResult {
                    x,
                    y,
                    roll: 0.0,
                    yaw: 0.0,
                    split,
                    success: ok,
                    final_distance_mm: if ok { 0.5 } else { 12.0 },
                    depth_mm: if ok { 44.5 } else { 33.0 },
                    entry_offset_mm: 0.3,
                    // The teacher of training placement 3 failed (the attention network fails
                    // there too).
                    teacher_success: (i < 10).then_some(i != 3),
                    teacher_rollouts: (i < 10).then_some(SplitCount {
                        successes: if i == 3 { 0 } else { 2 },
                        total: 5,
                    }),
                    teacher_iterations: (i < 10).then_some(if i == 3 { 20 } else { 1 }),
                }
            })
            .collect()
    };
    let policy = |name: &str, fails: &[usize]| {
        PolicyReport::new(name, placements(fails), Default::default())
    };
    let mlp_fails: Vec<usize> = [3, 7].into_iter().chain(10..25).collect();
    GeneralizeReport {
        task: "u_shape".into(),
        rect: PlacementRect {
            x: [0.39, 0.55],
            y: [-0.13, 0.07],
            z: 0.02,
        },
        rejected: 4,
        teacher: SplitCount {
            successes: 9,
            total: 10,
        },
        teacher_rollouts: SplitCount {
            successes: 18,
            total: 50,
        },
        pretrain_teacher: SplitCount {
            successes: 14,
            total: 16,
        },
        warm_teachers: 0,
        results: vec![policy("attention", &[3, 17, 25]), policy("mlp", &mlp_fails)],
        mp_pd: Some(Box::new(policy("mp-pd", &[3, 12, 17, 25]))),
        timings: GeneralizeTimings::default(),
        noise: fitbench::task::NoiseSpec::none(),
        protocol: fitbench::experiment::generalize::Protocol::Fitbench,
        cancelled: None,
        shard: None,
        shard_teachers: Vec::new(),
    }
}

fn generalize_data() -> GeneralizeData {
    GeneralizeData::from_report(&generalize_report())
}

fn gen_editor(setup: &GeneralizeSetup) -> GeneralizeEditor<'_> {
    GeneralizeEditor {
        setup,
        sel: 1,
        editing: None,
    }
}

#[test]
fn generalize_view_with_constructed_results() {
    let d = generalize_data();
    assert_eq!(d.placements.len(), 30);
    assert_eq!(d.placements_policy, "attention");
    let setup = GeneralizeSetup::default();
    for (w, h) in SIZES {
        let s = screen(w, h, |f| {
            render_generalize(f, f.area(), &gen_editor(&setup), Some(&d), None)
        });
        // Table III: 9/10 and 18/20, 27/30 overall, 0.90 each; the MLP 8/10 and 5/20.
        assert!(s.contains("9/10  0.90") && s.contains("18/20  0.90"), "{s}");
        assert!(
            s.contains("27/30  0.90") && s.contains("13/30  0.43"),
            "{s}"
        );
        assert!(s.contains("■") && s.contains("●"), "{s}");
        // The placement whose teacher failed is hollow.
        assert!(s.contains("□"), "{s}");
        // The teachers' line (wrapped at either width).
        assert!(
            s.contains("9/10 teachers") && s.contains("18/50 of their"),
            "{s}"
        );
        insta::assert_snapshot!(format!("generalize_{w}x{h}"), s);
    }
}

/// A run cancelled after some of its teachers: the map shows them, the line says so.
#[test]
fn generalize_view_of_a_cancelled_run() {
    use fitbench::experiment::generalize::{GeneralizeMap, MapPoint, PartialRun, Split as S};
    let mut r = generalize_report();
    let map = GeneralizeMap {
        rect: r.rect,
        placements: (0..30)
            .map(|i| MapPoint {
                x: 0.40 + 0.005 * i as f64,
                y: -0.10 + 0.005 * i as f64,
                roll: 0.0,
                yaw: 0.0,
                split: if i < 10 { S::Train } else { S::Test },
                teacher_success: [0, 2, 5].contains(&i).then_some(i != 2),
            })
            .collect(),
        rejected: 4,
    };
    r.results.clear();
    r.teacher = SplitCount {
        successes: 2,
        total: 3,
    };
    r.cancelled = Some(PartialRun {
        teachers: vec![0, 2, 5],
        map,
    });
    let d = GeneralizeData::from_report(&r);
    assert!(d.cancelled && d.results.is_empty());
    assert_eq!(d.placements.len(), 30);
    let setup = GeneralizeSetup::default();
    for (w, h) in SIZES {
        let s = screen(w, h, |f| {
            render_generalize(f, f.area(), &gen_editor(&setup), Some(&d), None)
        });
        assert!(
            s.contains("cancelled with 3") && s.contains("2 of them"),
            "{s}"
        );
        assert!(s.contains("□") && s.contains("■"), "{s}");
        insta::assert_snapshot!(format!("generalize_cancelled_{w}x{h}"), s);
    }
}

/// While a run goes: the gauge names the phase and its count, the phases before it are done.
#[test]
fn generalize_view_while_a_run_goes() {
    let setup = GeneralizeSetup {
        task: "peg".into(),
        train: 10,
        test: 20,
        ..GeneralizeSetup::default()
    };
    let job = (
        "generalize train=10 test=20 policy=attention".to_string(),
        Some(Progress {
            phase: "ilqg".into(),
            done: 3,
            total: 10,
            message: "iLQG: 3 of 10 training placements done".into(),
            train: None,
            map: None,
        }),
    );
    for (w, h) in SIZES {
        let s = screen(w, h, |f| {
            render_generalize(f, f.area(), &gen_editor(&setup), None, Some(&job))
        });
        assert!(s.contains("ilqg 3/10"), "{s}");
        assert!(s.contains("✓ placements") && s.contains("▶ ilqg"), "{s}");
        assert!(s.contains("· evaluation"), "{s}");
        insta::assert_snapshot!(format!("generalize_running_{w}x{h}"), s);
    }
}

/// A stored session opened in the TUI draws its recorded `generalize` (map and Table III)
/// and its recorded training (iterations, cost per step, distances) from the records alone;
/// `fitbench tui --replay ID` is [`App::replay_only`].
#[test]
fn an_opened_session_plots_its_recorded_training_and_generalization() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::new(dir.path());
    // A session with a recorded generalization (the outcome as the workbench records it).
    let mut w = store.create(0, "test").unwrap();
    let mut wb = Workbench::new(0);
    w.record(
        &mut wb,
        None,
        &Action::generalize(10, 20, "both".into()),
        &Ok(Outcome::Generalized(generalize_report())),
        1.0,
    )
    .unwrap();
    let gen_id = w.id().to_string();
    w.finish().unwrap();
    let app = App::replay_only(Store::new(dir.path()), &gen_id).unwrap();
    assert_eq!(app.ui.tab, Tab::Sessions);
    let r = app.view().replay.expect("opened").clone();
    assert!(matches!(&r.plots[0], Some(ReplayPlot::Generalize(g)) if g.placements.len() == 30));
    let s = app_screen(&app, 160, 48).replace(&gen_id, "YYYYMMDD-HHMMSS-xxxx");
    let s = s.replace(&r.started[..19].replace('T', " "), "2026-01-01 00:00:00");
    assert!(
        s.contains("27/30  0.90") && s.contains("■") && s.contains("●"),
        "{s}"
    );
    assert!(s.contains("nothing recomputed"), "{s}");
    insta::assert_snapshot!("replay_generalize_160x48", s);

    // A training recorded through the app: plan, ilqg 2, ilqg 1, eval.
    let mut app = App::new(Store::new(dir.path()), 0, "test").unwrap();
    app.submit(Action::LoadTask { task: "peg".into() });
    for (name, v) in [("samples", 2), ("t_traj", 30), ("t_final", 10)] {
        app.submit(Action::SetParam {
            name: name.into(),
            value: ParamValue::Integer(v),
        });
    }
    app.submit(Action::Plan);
    app.submit(Action::ilqg(2));
    app.submit(Action::ilqg(1));
    app.submit(Action::Eval);
    app.wait_idle();
    let trainer = app.workbench().state().trainer.clone().expect("trained");
    let live = app.view().train.expect("train data").clone();
    let id = app.close().unwrap().expect("recorded");
    let app = App::replay_only(Store::new(dir.path()), &id).unwrap();
    let r = app.view().replay.expect("opened").clone();
    assert_eq!(r.steps.len(), 8);
    // The second `ilqg`: the training's three iterations and the latest curves, the same
    // figures the Train screen drew when they were computed.
    let Some(ReplayPlot::Train(t)) = &r.plots[6] else {
        panic!("a training plot at `ilqg 1`: {:?}", r.plots[6]);
    };
    assert_eq!(t.rows, live.rows);
    assert_eq!(t.cost_per_step, trainer.last_samples_cost);
    assert_eq!(t.eval_cost_per_step, live.eval_cost_per_step);
    assert_eq!(t.distance_mm, live.distance_mm);
    assert_eq!(t.samples_mm, live.samples_mm);
    // The first `ilqg` had two iterations of its own.
    let Some(ReplayPlot::Train(t1)) = &r.plots[5] else {
        panic!("a training plot at `ilqg 2`");
    };
    assert_eq!(t1.rows[..], live.rows[..2]);
    // `eval`: the training's iterations and the recorded distances.
    assert!(
        matches!(&r.plots[7], Some(ReplayPlot::Train(e)) if e.rows.len() == 3 && e.distance_mm.len() == 40)
    );
    assert!(r.plots[..4].iter().all(Option::is_none));
    // `plan`: the reference read back from the session's artifact, drawn as the Plan screen
    // draws it.
    let Some(ReplayPlot::Plan(p)) = &r.plots[4] else {
        panic!("a plan plot at `plan`: {:?}", r.plots[4]);
    };
    assert_eq!((p.t_traj, p.ee.len()), (30, 40));
    let mut app = app;
    app.ui.tab = Tab::Sessions;
    app.ui.sessions.replay_pos = 4;
    for (w, h) in SIZES {
        let s = app_screen(&app, w, h);
        assert!(
            s.contains("task peg (recorded)"),
            "the header names the task: {s}"
        );
        assert!(s.contains("plan: 30 steps along the plan"), "{s}");
    }
    // The Plan and Train screens draw what the session had at the step shown, with the
    // recorded task's parts, read again from its file.
    app.ui.tab = Tab::Plan;
    assert!(app.scene().is_none());
    app.poll();
    app.wait_idle();
    let scene = app.scene().expect("the recorded task's parts");
    assert_eq!(scene.name, "peg");
    assert!(app_screen(&app, 80, 24).contains("plan: 30 steps along the plan"));
    app.ui.tab = Tab::Train;
    assert!(app.view().train.is_none(), "no training yet at `plan`");
    app.ui.sessions.replay_pos = 6;
    assert_eq!(
        app.view().train.expect("the recorded training").rows,
        live.rows
    );
    assert!(app_screen(&app, 160, 48).contains("3 iterations"));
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
    app.ui.sessions.sel = 1;
    app.handle(vec![fitbench::tui::UiCommand::OpenSession(1)]);
    app.ui.sessions.replay_pos = 1;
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
            for mode in [
                Mode::Normal,
                Mode::Help,
                Mode::Command,
                Mode::EditParam,
                Mode::EditSetup,
            ] {
                app.ui.tab = tab;
                app.ui.mode = mode;
                let s = app_screen(&app, w, h);
                assert_eq!(s.lines().count(), h as usize);
                if (w < 80 || h < 24) && w * h >= 200 {
                    assert!(s.contains("terminal too small"), "{w}x{h}: {s}");
                }
            }
        }
        let s = screen(w, h, |f| {
            render_plan(f, f.area(), Some(&scene), &plan, &app.ui.view3d.camera, 99)
        });
        assert_eq!(s.lines().count(), h as usize);
        let p = Params::default();
        let s = screen(w, h, |f| {
            render_train(f, f.area(), Some(&train), &editor(&p))
        });
        assert_eq!(s.lines().count(), h as usize);
        let g = generalize_data();
        let setup = GeneralizeSetup::default();
        let s = screen(w, h, |f| {
            render_generalize(f, f.area(), &gen_editor(&setup), Some(&g), None)
        });
        assert_eq!(s.lines().count(), h as usize);
    }
}

#[test]
fn long_messages_wrap_and_the_log_shows_them_all() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    let long = "parameter `kp` = 20000: above the maximum; allowed: [0, 10000] (1/s^2), the proportional gain of the PD warm start, whose stiffness the cell's torque limits bound; a value near 50 tracks the plan";
    app.ui.error(long);
    for (w, h) in SIZES {
        let s = app_screen(&app, w, h);
        let flat: String = s.split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(flat.contains("allowed: [0, 10000] (1/s^2)"), "not cut: {s}");
        insta::assert_snapshot!(format!("message_wrapped_{w}x{h}"), s);
    }
    // Longer than the bar's rows at 80 columns: the end points to the log.
    app.ui.error(format!("{long}; {long}"));
    let s = app_screen(&app, 80, 24);
    assert!(s.contains("… m: all of it"), "{s}");
    app.ui.mode = Mode::Messages;
    app.ui.messages.overlay_scroll = 0;
    for (w, h) in SIZES {
        let s = app_screen(&app, w, h);
        assert!(s.contains(" messages lines 1-"), "{s}");
        insta::assert_snapshot!(format!("messages_{w}x{h}"), s);
    }
}

/// The columns and rows of the box titled `title` (its inside) that hold a drawn Braille dot
/// (U+2801-U+28FF), as (drawn width, inner width, drawn height, inner height).
fn drawn_span(screen: &str, title: &str) -> (usize, usize, usize, usize) {
    let rows: Vec<Vec<char>> = screen
        .lines()
        .map(|l| l.trim_matches('"').chars().collect())
        .collect();
    let top = rows
        .iter()
        .position(|r| r.iter().collect::<String>().contains(title))
        .unwrap_or_else(|| panic!("no box `{title}` in\n{screen}"));
    let left = rows[top].iter().position(|&c| c == '┌').expect("a corner");
    let right = left
        + rows[top][left..]
            .iter()
            .position(|&c| c == '┐')
            .expect("a corner");
    let bottom = top
        + rows[top..]
            .iter()
            .position(|r| r.get(left) == Some(&'└'))
            .expect("a corner");
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for (y, r) in rows.iter().enumerate().take(bottom).skip(top + 1) {
        for (x, &c) in r.iter().enumerate().take(right).skip(left + 1) {
            if ('\u{2801}'..='\u{28ff}').contains(&c) {
                xs.push(x);
                ys.push(y);
            }
        }
    }
    let span = |v: &[usize]| {
        v.iter()
            .max()
            .map_or(0, |m| m + 1 - v.iter().min().unwrap())
    };
    (span(&xs), right - left - 1, span(&ys), bottom - top - 1)
}

#[test]
fn the_3d_scene_fills_its_box_after_load_and_after_reset() {
    let dir = tempfile::tempdir().unwrap();
    for task in ["peg", "gear", "u_shape"] {
        let mut app = App::new(Store::new(dir.path()), 0, "test").expect("store");
        app.submit(Action::LoadTask { task: task.into() });
        app.submit(Action::SetStart {
            start: "hard".into(),
        });
        app.wait_idle();
        for reset in [false, true] {
            if reset {
                // Orbit and zoom away, then `0`.
                for c in ['l', 'l', 'k', '+', '+', '+', '0'] {
                    let cmds = fitbench::tui::on_key(
                        &mut app.ui,
                        KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE),
                    );
                    app.handle(cmds);
                }
            }
            for (w, h) in [(120, 36), (80, 24)] {
                let s = app_screen(&app, w, h);
                let (dw, iw, dh, ih) = drawn_span(&s, "fixed · start hard · goal");
                assert!(
                    2 * dw >= iw || 2 * dh >= ih,
                    "{task} at {w}x{h} (reset {reset}): {dw} of {iw} columns, {dh} of {ih} rows\n{s}"
                );
                assert!(
                    s.contains("fixed") && s.contains("start ") && s.contains("goal"),
                    "{s}"
                );
            }
        }
    }
}

/// The words of `narrow` that run into the screen's edge or a box's border and are not whole
/// words of `wide` (the same state drawn wider): words cut by a layout. A line that reaches
/// an edge deliberately ends in `…`; numbers are left out (axis labels differ with the width).
fn cut_words(narrow: &str, wide: &str) -> Vec<String> {
    let border = |c: char| "│┌┐└┘─├┤┬┴┼━┃".contains(c);
    let word_of = |t: &str| t.trim_matches(|c: char| !c.is_alphanumeric()).to_string();
    let whole: std::collections::HashSet<String> = wide
        .split(|c: char| c.is_whitespace() || border(c) || c == '"')
        .map(word_of)
        .collect();
    let mut out = Vec::new();
    for row in narrow.lines().map(|l| l.trim_matches('"')) {
        for run in row.split(border) {
            let Some(last) = run.split(' ').next_back() else {
                continue;
            };
            let w = word_of(last);
            if run.ends_with(' ') || last.ends_with('…') || w.is_empty() {
                continue;
            }
            if w.chars().any(|c| c.is_alphabetic()) && !whole.contains(&w) {
                out.push(format!("`{w}` in `{run}`"));
            }
        }
    }
    out
}

#[test]
fn no_screen_cuts_a_word_at_80x24() {
    let dir = tempfile::tempdir().unwrap();
    let mut app = peg_app(dir.path());
    app.submit(Action::SetStart {
        start: "hard".into(),
    });
    for (name, v) in [("samples", 2), ("t_traj", 30), ("t_final", 10)] {
        app.submit(Action::SetParam {
            name: name.into(),
            value: ParamValue::Integer(v),
        });
    }
    app.submit(Action::Plan);
    app.submit(Action::ilqg(2));
    app.wait_idle();
    app.refresh_sessions();
    let mut cuts = Vec::new();
    for mode in [Mode::Normal, Mode::Help, Mode::Messages] {
        for tab in Tab::ALL {
            app.ui.tab = tab;
            app.ui.mode = mode;
            app.ui.messages.overlay_scroll = 0;
            let narrow = app_screen(&app, 80, 24);
            let wide = app_screen(&app, 160, 48);
            for c in cut_words(&narrow, &wide) {
                cuts.push(format!("{} {mode:?}: {c}", tab.title()));
            }
        }
    }
    assert!(cuts.is_empty(), "cut words:\n{}", cuts.join("\n"));
}
