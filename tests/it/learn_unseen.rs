//! Learning a part fitbench was not tuned on: a sharp-edged square peg drafted by `new-task`,
//! whose fixed part is estimated 2 mm (four times its 0.5 mm diametral clearance) off, is
//! inserted from the hard start by the default mp-ilqg within the iteration limit, on
//! development seed 3 (a fixed trial: this pins the behaviour, it does not measure a rate);
//! its reference sweeps the sharp entry in a spiral, which the chamfered peg's does not need.

use assert_cmd::Command;
use fitbench::experiment::train_until_success;
use fitbench::gps::{GpsConfig, Method, Trainer};
use fitbench::scene::{TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;
use nalgebra::{Translation3, Vector3};

/// Train `task` from `start` on trial 0 of development seed `seed`, with the fixed part's
/// estimate moved to exactly `offset` (m, in the fixed part's frame) from the truth and its
/// orientation estimate kept as drawn; the rollouts to the first success, if any.
fn train_with_offset(
    task: &LoadedTask,
    start: &str,
    seed: u64,
    offset: Vector3<f64>,
) -> Option<u64> {
    let assets = load_assets(task).unwrap();
    let spec = &task.spec;
    let tree = SeedTree::new(seed);
    let mut trial = TrialGeometry::sample(spec, &assets.robot, &tree, 0);
    let drawn = trial.fixed_true.inverse() * trial.fixed_est;
    trial.fixed_est = trial.fixed_true * Translation3::from(offset) * drawn.rotation;
    let p = crate::sim_common::trial_plan(task, &assets, start, &trial, tree.child(0));
    let gps = GpsConfig::from_task(spec).unwrap();
    let mut t = Trainer::new(
        &fitbench::gps::TrialSetup {
            assets: &assets,
            spec,
            trial: &trial,
            start_pose: &spec.starts[start].pose.to_isometry(),
            plan: &p,
            tree: &tree,
            trial_index: 0,
        },
        Method::MpIlqg,
        gps,
    )
    .unwrap();
    train_until_success(&mut t, 20, &mut |_, _| true).unwrap().0
}

/// The family member `name` drafted by `new-task` into `tmp`.
fn draft(tmp: &std::path::Path, name: &str) -> LoadedTask {
    let dir = tmp.join(name);
    let out = Command::cargo_bin("fitbench")
        .unwrap()
        .args(["new-task", dir.to_str().unwrap(), "--family", name])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    LoadedTask::from_file(&dir.join("task.toml")).unwrap()
}

/// A sharp entry captures the part only within its clearance per side, less than the
/// offset the insertion line's tilt leaves there, so the reference sweeps a spiral at the
/// entry: its first pass lies a capture radius below the entry (the default press) and its
/// second one a press deeper, out to the radius it reports and back, each
/// within a capture radius of the last, and they lengthen the reference. The built-in peg's
/// chamfers capture the same offsets, so its reference has no search.
#[test]
fn a_sharp_entry_gets_a_spiral_search_and_a_chamfered_one_does_not() {
    let tmp = tempfile::tempdir().unwrap();
    let task = draft(tmp.path(), "square-sharp-c0.5-d30");
    let spec = &task.spec;
    let assets = load_assets(&task).unwrap();
    let tree = SeedTree::new(0);
    let trial = TrialGeometry::sample(spec, &assets.robot, &tree, 0);
    let p = crate::sim_common::trial_plan(&task, &assets, "easy", &trial, tree.child(0));
    let s = p.entry_search.clone().expect("a sharp entry has a search");
    assert!((s.capture_mm - 0.25).abs() < 0.02, "{s:?}");
    assert!(s.radius_mm > 2.0 * s.capture_mm, "{s:?}");
    let r = &p.reference;
    assert_eq!(r.t_traj, spec.horizon.t_traj + s.points, "{s:?}");
    assert_eq!(r.q.len(), r.t_traj + r.t_final);
    // The part (nominal grasp) against the taught goal: depth along the axis, and its
    // position.
    let robot = &assets.robot;
    let grasp = spec.grasped.grasp.to_isometry();
    let taught = robot.tip_pose(&p.q_taught) * grasp;
    let axis = taught.rotation * Vector3::from(spec.goal.axis);
    let at = |k: usize| (robot.tip_pose(&r.q[k]) * grasp).translation.vector;
    let along = |k: usize| (at(k) - taught.translation.vector).dot(&axis);
    assert_eq!(fitbench::plan::PlanConfig::default().search_press, None);
    assert_eq!(s.press_mm, s.capture_mm, "{s:?}");
    let press = s.press_mm * 1e-3;
    assert_eq!(s.passes, 2);
    let spiral = s.start..s.start + s.points;
    let per_pass = s.points / s.passes;
    let mut widest = 0.0f64;
    for k in spiral.clone() {
        let pass = 1 + (k - s.start) / per_pass;
        assert!(
            (along(k) - (spec.goal.depth - pass as f64 * press)).abs() < 0.05e-3,
            "point {k} at {} m along the axis",
            along(k)
        );
        let off = at(k) - at(s.start);
        widest = widest.max((off - axis * off.dot(&axis)).norm());
        if k > s.start {
            let step = (at(k) - at(k - 1)).norm();
            assert!(step < 1.5 * s.capture_mm * 1e-3, "step {step} m at {k}");
        }
    }
    assert!(
        widest * 1e3 > 0.8 * s.radius_mm && widest * 1e3 < s.radius_mm + 0.05,
        "reaches {widest} m, reports {} mm",
        s.radius_mm
    );
    // Before it the reference comes down the line to it (within a line step, the splice's
    // resolution); after it, on down to the goal, never back up.
    let line_step = fitbench::plan::PlanConfig::default().line_step;
    assert!(along(s.start - 2) > along(s.start));
    assert!(along(s.start - 1) > along(s.start) - line_step);
    assert!(along(spiral.end) < along(s.start));
    assert!(
        along(spiral.end) <= along(spiral.end - 1) + 1e-6,
        "back up after the search"
    );
    let peg = LoadedTask::load("peg").unwrap();
    let assets = load_assets(&peg).unwrap();
    let trial = TrialGeometry::sample(&peg.spec, &assets.robot, &tree, 0);
    let p = crate::sim_common::trial_plan(&peg, &assets, "easy", &trial, tree.child(0));
    assert_eq!(p.entry_search, None);
    assert_eq!(p.reference.t_traj, peg.spec.horizon.t_traj);
}

#[test]
fn a_sharp_square_peg_estimated_four_clearances_off_is_learned_from_the_hard_start() {
    let tmp = tempfile::tempdir().unwrap();
    let task = draft(tmp.path(), "square-sharp-c0.5-d30");
    assert_eq!(task.spec.clearance_mm, Some(0.5));
    let offset = Vector3::new(1.0, 1.0, 0.0).normalize() * 4.0 * 0.5e-3;
    let r = train_with_offset(&task, "hard", 3, offset);
    assert!(r.is_some(), "not inserted within 20 iterations");
}
