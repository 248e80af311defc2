//! Learning a part fitbench was not tuned on: a sharp-edged square peg drafted by `new-task`,
//! whose fixed part is estimated 2 mm (four times its 0.5 mm diametral clearance) off, is
//! inserted from the hard start by the default mp-ilqg within the iteration limit, on
//! development seed 3 (a fixed trial: this pins the behaviour, it does not measure a rate).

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
        &assets,
        spec,
        &trial,
        &spec.starts[start].pose.to_isometry(),
        &p,
        Method::MpIlqg,
        gps,
        tree,
        0,
    )
    .unwrap();
    train_until_success(&mut t, 20, &mut |_| true).unwrap().0
}

#[test]
fn a_sharp_square_peg_estimated_four_clearances_off_is_learned_from_the_hard_start() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("square");
    let out = Command::cargo_bin("fitbench")
        .unwrap()
        .args([
            "new-task",
            dir.to_str().unwrap(),
            "--family",
            "square-sharp-c0.5-d30",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let task = LoadedTask::from_file(&dir.join("task.toml")).unwrap();
    assert_eq!(task.spec.clearance_mm, Some(0.5));
    let offset = Vector3::new(1.0, 1.0, 0.0).normalize() * 4.0 * 0.5e-3;
    let r = train_with_offset(&task, "hard", 3, offset);
    assert!(r.is_some(), "not inserted within 20 iterations");
}
