//! Training trials end to end: `train` reaches the goal from the peg's easy start and counts
//! its rollouts, the 1 kHz PD baseline runs without learning, a trial repeats bit for bit, and
//! the CLI's `train --json` carries the fields operators and CI read.

use std::sync::atomic::AtomicBool;

use assert_cmd::Command;
use fitbench::experiment::{Method, TrialContext, run_trial};
use fitbench::gps::{GpsConfig, REHEARSALS};
use fitbench::plan::PlanConfig;
use fitbench::scene::load_assets;
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;

fn trial(method: Method, seed: u64) -> fitbench::experiment::TrialResult {
    repeated(method, seed, fitbench::gps::Repeat::NONE)
}

fn repeated(
    method: Method,
    seed: u64,
    repeat: fitbench::gps::Repeat,
) -> fitbench::experiment::TrialResult {
    let task = LoadedTask::load("peg").unwrap();
    let assets = load_assets(&task).unwrap();
    let plan_cfg = PlanConfig::from_task(&task).unwrap();
    let gps = GpsConfig::default();
    let ctx = TrialContext {
        assets: &assets,
        spec: &task.spec,
        plan_noise: &task.spec.noise,
        plan_cfg: &plan_cfg,
        gps: &gps,
        max_iterations: 4,
        repeat,
    };
    run_trial(
        &ctx,
        method,
        "easy",
        &SeedTree::new(seed),
        0,
        &AtomicBool::new(false),
    )
    .unwrap()
}

#[test]
fn mp_ilqg_inserts_the_peg_from_the_easy_start_and_counts_samples_only() {
    let r = trial(Method::MpIlqg, 3);
    eprintln!(
        "peg easy mp-ilqg: success {}, {:.2} mm, depth {:.2} mm, {} rollouts",
        r.success, r.final_distance_mm, r.depth_mm, r.rollouts
    );
    assert!(r.success, "final distance {} mm", r.final_distance_mm);
    assert!(r.depth_mm > 29.0, "depth {} mm of 30", r.depth_mm);
    // Five samples per iteration, the evaluations not counted; polishing's iterations and
    // rehearsals counted on top of the first success's.
    let first = r.rollouts_to_success.expect("a success");
    assert_eq!(first % 5, 0);
    let p = r
        .kept
        .polish
        .as_ref()
        .expect("a successful trial is polished");
    assert_eq!(r.rollouts, first + p.rollouts);
    let rehearsals = p.rollouts - 5 * p.iterations;
    assert!(
        rehearsals >= REHEARSALS && rehearsals.is_multiple_of(REHEARSALS),
        "{p:?}"
    );
    assert_eq!(r.iterations.len() as u64, p.kept_iterations);
    assert_eq!(r.iterations.last().unwrap().rollouts, 5 * p.kept_iterations);
}

#[test]
fn the_pd_baseline_does_not_learn_and_a_trial_repeats_bit_for_bit() {
    let a = trial(Method::MpPd, 4);
    let b = trial(Method::MpPd, 4);
    assert!(a.iterations.is_empty());
    assert_eq!(a.rollouts, 0);
    assert_eq!(a.final_distance_mm.to_bits(), b.final_distance_mm.to_bits());
    assert_eq!(a.depth_mm.to_bits(), b.depth_mm.to_bits());
    // Tracking the plan at 1 kHz from just above the hole gets the peg in.
    assert!(a.depth_mm > 5.0, "depth {} mm", a.depth_mm);
}

#[test]
fn train_json_has_the_contract_fields_and_exit_code_follows_success() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::cargo_bin("fitbench")
        .unwrap()
        .args(["--quiet", "--sessions"])
        .arg(dir.path())
        .args([
            "train",
            "peg",
            "--start",
            "easy",
            "--seed",
            "3",
            "--iterations",
            "4",
            "--json",
        ])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "success",
        "final_distance_mm",
        "depth_mm",
        "rollouts",
        "iterations",
        "wall_s",
    ] {
        assert!(v.get(k).is_some(), "missing {k} in {v}");
    }
    let it = &v["iterations"][0];
    for k in [
        "cost",
        "kl",
        "eta",
        "step_mult",
        "final_distance_mm",
        "success",
    ] {
        assert!(it.get(k).is_some(), "missing iterations[0].{k}");
    }
    assert_eq!(
        out.status.code(),
        Some(if v["success"] == true { 0 } else { 1 })
    );
    // Bad input: exit 2 naming the option.
    let bad = Command::cargo_bin("fitbench")
        .unwrap()
        .args(["--quiet", "--sessions"])
        .arg(dir.path())
        .args(["train", "peg", "--method", "sgd"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--method sgd"));
}

/// A controller that succeeded succeeds in every exact repeat of its cell (scale 0), and fewer
/// of its executions succeed as the cell's perturbations grow, down to fewer than all: the
/// repeatability count measures something and can fail.
#[test]
fn repeat_successes_fall_as_the_execution_perturbations_grow() {
    use fitbench::gps::Repeat;
    let run = |scale: f64| {
        let r = repeated(
            Method::MpIlqg,
            3,
            Repeat {
                executions: 8,
                scale,
            },
        );
        assert!(r.success, "the trained controller succeeds noise-free");
        assert_eq!(r.kept.repeats, 8);
        r.kept.repeat_successes
    };
    let counts: Vec<u64> = [0.0, 1.0, 8.0].iter().map(|&s| run(s)).collect();
    eprintln!("peg easy seed 3: repeat successes at scale 0, 1, 8: {counts:?} of 8");
    assert_eq!(counts[0], 8, "an exact repeat is the noise-free rollout");
    assert!(counts[1] >= counts[2], "{counts:?}");
    assert!(
        counts[2] < 8,
        "eight times the perturbations still all succeed: {counts:?}"
    );
}

/// The PD baseline's executions again: exact repeats reproduce its one noise-free result.
#[test]
fn the_pd_baseline_repeats_its_noise_free_result_exactly_at_scale_zero() {
    let r = repeated(
        Method::MpPd,
        4,
        fitbench::gps::Repeat {
            executions: 3,
            scale: 0.0,
        },
    );
    assert_eq!(r.kept.repeats, 3);
    assert_eq!(r.kept.repeat_successes, if r.success { 3 } else { 0 });
}
