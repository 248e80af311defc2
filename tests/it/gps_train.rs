//! The training loop on the simulated cell: it runs, counts rollouts, and is deterministic.

use fitbench::gps::{GpsConfig, Method, Trainer};
use fitbench::scene::{TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;

fn trainer(method: Method, seed: u64) -> Trainer {
    let task = LoadedTask::load("peg").unwrap();
    let assets = load_assets(&task).unwrap();
    let spec = &task.spec;
    let tree = SeedTree::new(seed);
    let trial = TrialGeometry::sample(spec, &assets.robot, &tree, 0);
    let p = crate::sim_common::trial_plan(&task, &assets, "easy", &trial, tree);
    Trainer::new(
        &assets,
        spec,
        &trial,
        &spec.starts["easy"].pose.to_isometry(),
        &p,
        method,
        GpsConfig::default(),
        tree,
        0,
    )
    .unwrap()
}

#[test]
fn the_pd_warm_start_tracks_the_plan_down_into_the_hole() {
    let t = trainer(Method::MpIlqg, 1);
    let e = t.evaluate().unwrap();
    eprintln!(
        "PD warm start, peg easy: final distance {:.2} mm, depth {:.2} mm, success {}",
        e.final_distance_mm, e.depth_mm, e.success
    );
    // Tracking the plan from 25 mm above the hole must at least enter it.
    assert!(e.depth_mm > 5.0, "depth {} mm", e.depth_mm);
}

#[test]
fn iterations_count_rollouts_and_repeat_bit_for_bit() {
    let mut a = trainer(Method::MpIlqg, 2);
    let mut b = trainer(Method::MpIlqg, 2);
    for _ in 0..2 {
        let ra = a.iterate().unwrap();
        let rb = b.iterate().unwrap();
        assert_eq!(ra.cost.to_bits(), rb.cost.to_bits());
        assert_eq!(
            ra.final_distance_mm.to_bits(),
            rb.final_distance_mm.to_bits()
        );
        assert!(ra.kl.is_finite() && ra.eta.is_finite() && ra.cost.is_finite());
    }
    assert_eq!(a.rollouts(), 10);
    let ca = a.controller();
    let cb = b.controller();
    assert_eq!(ca, cb);
}
