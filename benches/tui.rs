//! TUI responsiveness: one frame of each screen rendered at 160x48 (target < 5 ms), and the
//! latency of handling a key (key handler, app, poll, and the frame it causes) while a
//! workbench job runs (a plan, iLQG iterations, a generalization run; target < 50 ms),
//! printed as median, 99th percentile and maximum before the criterion runs.

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use fitbench::session::Store;
use fitbench::tui::data::{
    GeneralizeData, GeneralizeSetup, IterRow, Placement, PlanData, PolicyResult, Split, TrainData,
};
use fitbench::tui::views::{
    GeneralizeEditor, ParamEditor, render_generalize, render_plan, render_train,
};
use fitbench::tui::{App, Tab, on_key, render};
use fitbench::workbench::Progress;
use fitbench::workbench::{Action, Params};
use nalgebra::Point3;
use ratatui::Terminal;
use ratatui::backend::TestBackend;

/// Down and Up in an editor: the keys the Train and Generalize latencies press.
const UP_DOWN: [KeyEvent; 2] = [
    KeyEvent::new(KeyCode::Down, KeyModifiers::NONE),
    KeyEvent::new(KeyCode::Up, KeyModifiers::NONE),
];

fn peg_app(dir: &std::path::Path) -> App {
    let mut app = App::new(Store::new(dir), 0, "bench").expect("store");
    app.submit(Action::LoadTask { task: "peg".into() });
    app.submit(Action::SetStart {
        start: "hard".into(),
    });
    app.wait_idle();
    app
}

/// Key latency while a job runs: press `l` (orbit: the whole wireframe is redrawn) and time
/// key handling plus the next frame, keeping a `plan` job (RRT-Connect and the reference,
/// about 0.2 s) running behind it.
fn key_latency(app: &mut App, term: &mut Terminal<TestBackend>) {
    let orbit = [KeyEvent::new(KeyCode::Char('l'), KeyModifiers::NONE)];
    let (times, with_job) = time_keys(app, term, (&orbit, 400, 2), &mut |app| {
        if !app.busy() {
            app.submit(Action::Plan);
        }
    });
    app.wait_idle();
    let q = quantile(&times);
    println!(
        "key latency with a job running (Task screen, 160x48): median {:.3} ms, p99 {:.3} ms, max {:.3} ms ({with_job}/{} keys while a job ran)",
        q(0.5),
        q(0.99),
        q(1.0),
        times.len()
    );
}

/// Key latency on the Train screen while iLQG iterations run: Down and Up in the parameter
/// editor (and the frame each causes, charts and table included), with `ilqg 1` jobs (5
/// samples of T = 100 steps, about a second each) kept running behind them.
fn train_key_latency(app: &mut App, term: &mut Terminal<TestBackend>) {
    app.submit(Action::Plan);
    app.wait_idle();
    app.ui.tab = Tab::Train;
    let (times, with_job) = time_keys(app, term, (&UP_DOWN, 300, 5), &mut |app| {
        if !app.busy() {
            app.submit(Action::ilqg(1));
        }
    });
    app.wait_idle();
    let q = quantile(&times);
    println!(
        "key latency with ilqg running (Train screen, 160x48): median {:.3} ms, p99 {:.3} ms, max {:.3} ms ({with_job}/{} keys while a job ran, {} iterations)",
        q(0.5),
        q(0.99),
        q(1.0),
        times.len(),
        app.workbench()
            .state()
            .trainer
            .as_ref()
            .map_or(0, |t| t.iterations.len())
    );
    app.ui.tab = Tab::Task;
}

/// Key latency on the Generalize screen while a generalization run goes (its teachers' iLQG
/// on every core): Down and Up in the run's editor and the frame each causes, for 300 keys,
/// then the run is cancelled.
fn generalize_key_latency(app: &mut App, term: &mut Terminal<TestBackend>) {
    app.ui.tab = Tab::Generalize;
    app.submit(Action::generalize(4, 4, "attention".into()));
    let (times, with_job) = time_keys(app, term, (&UP_DOWN, 300, 5), &mut |_| {});
    app.handle(vec![fitbench::tui::UiCommand::CancelJob]);
    app.wait_idle();
    let q = quantile(&times);
    println!(
        "key latency with generalize running (Generalize screen, 160x48): median {:.3} ms, p99 {:.3} ms, max {:.3} ms ({with_job}/{} keys while it ran)",
        q(0.5),
        q(0.99),
        q(1.0),
        times.len(),
    );
    app.ui.tab = Tab::Task;
}

/// Press `keys` in turn `n` times, `sleep_ms` apart, after `before` each time, and time each
/// key's handling with the poll and the frame it causes (ms, sorted); also how many keys came
/// while a job ran.
fn time_keys(
    app: &mut App,
    term: &mut Terminal<TestBackend>,
    (keys, n, sleep_ms): (&[KeyEvent], usize, u64),
    before: &mut dyn FnMut(&mut App),
) -> (Vec<f64>, usize) {
    let mut times = Vec::new();
    let mut with_job = 0;
    for i in 0..n {
        std::thread::sleep(std::time::Duration::from_millis(sleep_ms));
        before(app);
        let t0 = Instant::now();
        let running = app.busy();
        let cmds = on_key(&mut app.ui, keys[i % keys.len()]);
        app.handle(cmds);
        app.poll();
        term.draw(|f| render(f, f.area(), &app.view()))
            .expect("draw");
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        with_job += running as usize;
    }
    times.sort_by(f64::total_cmp);
    (times, with_job)
}

/// The `p` quantile of sorted `times`.
fn quantile(times: &[f64]) -> impl Fn(f64) -> f64 + '_ {
    move |p: f64| times[((times.len() - 1) as f64 * p) as usize]
}

fn main() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut app = peg_app(dir.path());
    let mut term = Terminal::new(TestBackend::new(160, 48)).expect("terminal");
    key_latency(&mut app, &mut term);
    train_key_latency(&mut app, &mut term);
    generalize_key_latency(&mut app, &mut term);

    let scene = app.scene().expect("peg scene").clone();
    let start = *scene.start_pose("easy").expect("easy");
    let goal = scene.goal_points();
    let plan = PlanData {
        ee: (0..100)
            .map(|i| {
                let f = (i as f64 / 79.0).min(1.0);
                [0, 1, 2].map(|k| {
                    let a = start * Point3::from(scene.ee_points[k]);
                    a + (goal[k] - a) * f
                })
            })
            .collect(),
        t_traj: 80,
        dt: 0.05,
    };
    let curve = |a: f64, tau: f64| -> Vec<f64> {
        (0..100)
            .map(|t| a * (-(t as f64) / tau).exp() + 0.5)
            .collect()
    };
    let train = TrainData {
        method: "mp-ilqg".into(),
        rows: (0..50)
            .map(|i| IterRow {
                cost: (-0.1 * i as f64).exp(),
                kl: 0.2,
                eta: 1.0,
                step_mult: 1.0,
                final_distance_mm: 30.0 * (-0.2 * i as f64).exp(),
                success: i > 20,
                samples_final_mm: 40.0 * (-0.2 * i as f64).exp(),
                rollouts: 5 * (i + 1),
            })
            .collect(),
        distance_mm: curve(50.0, 20.0),
        samples_mm: (0..5)
            .map(|s| curve(50.0 + s as f64, 15.0 + s as f64))
            .collect(),
        cost_per_step: curve(0.3, 20.0),
        eval_cost_per_step: curve(0.2, 25.0),
        dt: 0.05,
        success_mm: 2.0,
        live: false,
        repeats: Some((18, 20)),
        polish: None,
    };
    let params = Params::default();
    let editor = ParamEditor {
        shown: &params,
        committed: &params,
        sel: 4,
        editing: None,
    };

    let mut c = Criterion::default().configure_from_args();
    c.bench_function("frame_task_160x48", |b| {
        b.iter(|| {
            app.ui.view3d.camera.orbit(0.01, 0.0);
            term.draw(|f| render(f, f.area(), &app.view()))
                .expect("draw");
            black_box(term.backend().buffer().area);
        })
    });
    app.ui.tab = Tab::Sessions;
    c.bench_function("frame_sessions_160x48", |b| {
        b.iter(|| {
            term.draw(|f| render(f, f.area(), &app.view()))
                .expect("draw");
        })
    });
    let cam = app.ui.view3d.camera;
    c.bench_function("frame_plan_160x48", |b| {
        b.iter(|| {
            term.draw(|f| render_plan(f, f.area(), Some(&scene), &plan, &cam, 40))
                .expect("draw");
        })
    });
    app.ui.tab = Tab::Train;
    c.bench_function("frame_train_workbench_160x48", |b| {
        b.iter(|| {
            term.draw(|f| render(f, f.area(), &app.view()))
                .expect("draw");
        })
    });
    app.ui.tab = Tab::Sessions;
    c.bench_function("frame_train_160x48", |b| {
        b.iter(|| {
            term.draw(|f| render_train(f, f.area(), Some(&train), &editor))
                .expect("draw");
        })
    });
    // The Generalize screen with the paper's 30 placements and two policies, mid-run.
    let gen_data = GeneralizeData {
        placements: (0..30)
            .map(|i| Placement {
                x: 0.4 + 0.005 * i as f64,
                y: 0.1 * ((i % 7) as f64 / 7.0),
                roll: 0.0,
                yaw: 0.0,
                split: if i < 10 { Split::Train } else { Split::Test },
                success: Some(i % 5 != 0),
                final_distance_mm: Some(1.0),
                teacher_success: (i < 10).then_some(i != 3),
            })
            .collect(),
        placements_policy: "attention".into(),
        results: ["attention", "mlp"]
            .iter()
            .map(|p| PolicyResult {
                policy: p.to_string(),
                train: (9, 10),
                test: (16, 20),
            })
            .collect(),
        rect: Some([[0.38, 0.56], [-0.01, 0.11]]),
        teacher: (10, 10),
        teacher_rollouts: (21, 50),
        rejected: 3,
        cancelled: false,
    };
    let setup = GeneralizeSetup::default();
    let gen_job = (
        "generalize train=10 test=20 policy=both".to_string(),
        Some(Progress {
            phase: "evaluation".into(),
            done: 12,
            total: 30,
            message: "attention from 12 of 30 placements".into(),
            train: None,
            map: None,
        }),
    );
    c.bench_function("frame_generalize_160x48", |b| {
        b.iter(|| {
            term.draw(|f| {
                render_generalize(
                    f,
                    f.area(),
                    &GeneralizeEditor {
                        setup: &setup,
                        sel: 1,
                        editing: None,
                    },
                    Some(&gen_data),
                    Some(&gen_job),
                )
            })
            .expect("draw");
        })
    });
    c.final_summary();
}
