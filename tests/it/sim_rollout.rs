//! Rollouts: determinism (same seed, same bits; any thread count), the start-overlap error,
//! the bench's insertion in contact, and the real arm holding still.

use fitbench::control::Noise;
use fitbench::scene::TrialGeometry;
use fitbench::scene::load_assets;
use fitbench::seed::{Purpose, SeedTree};
use fitbench::sim::bench::{Scenario, rollout_hash, run, setup};
use fitbench::sim::{Cell, SimConfig, SimError, rollout, rollouts};
use fitbench::task::LoadedTask;
use nalgebra::Translation3;

#[test]
fn rollouts_are_bit_identical_across_runs_and_thread_counts() {
    let task = LoadedTask::load("peg").unwrap();
    let s = setup(&task).unwrap();
    let t = 12; // 0.6 s: enough to diverge if anything were nondeterministic
    let tree = SeedTree::new(42);
    let noises: Vec<Noise> = (0..4)
        .map(|i| Noise::draw(&tree, &[0, 0, i], t, s.cell.dof(), 2.0))
        .collect();
    let a = rollout(&s.cell, &s.policy, &noises[0], t).unwrap();
    let b = rollout(&s.cell, &s.policy, &noises[0], t).unwrap();
    assert_eq!(rollout_hash(&a), rollout_hash(&b));
    let bits =
        |r: &fitbench::sim::Rollout| -> Vec<u64> { r.x.iter().map(|v| v.to_bits()).collect() };
    assert_eq!(bits(&a), bits(&b));
    // A different noise gives a different rollout (the noise reaches the arm).
    let c = rollout(&s.cell, &s.policy, &noises[1], t).unwrap();
    assert_ne!(bits(&a), bits(&c));
    let run_on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| rollouts(&s.cell, &s.policy, &noises, t).unwrap())
    };
    let one: Vec<u64> = run_on(1).iter().map(rollout_hash).collect();
    let two: Vec<u64> = run_on(2).iter().map(rollout_hash).collect();
    assert_eq!(one, two);
    assert_eq!(one[0], rollout_hash(&a));
    // State layout: velocities are zero at t = 0 and finite differences afterwards.
    let l = s.cell.layout();
    assert!(
        a.x_row(0)[l.point_vels()..l.point_vels() + 9]
            .iter()
            .all(|&v| v == 0.0)
    );
    let dt = s.cell.dt();
    for k in 0..9 {
        let fd = (a.x_row(2)[l.points() + k] - a.x_row(1)[l.points() + k]) / dt;
        assert_eq!(fd.to_bits(), a.x_row(2)[l.point_vels() + k].to_bits());
    }
}

#[test]
fn overlapping_start_is_a_clear_error() {
    let task = LoadedTask::load("peg").unwrap();
    let models = load_assets(&task).unwrap();
    let trial = TrialGeometry::nominal(&task.spec);
    // 10 mm into the block, 5 mm off the hole's axis: the peg cuts through the hole wall.
    let start = Translation3::new(0.005, 0.0, 0.02) * trial.goal_true(&task.spec);
    let mut rng = SeedTree::new(1).rng(Purpose::Ik, &[0]);
    let e = Cell::at_part_pose(
        &task.spec,
        &models,
        &trial,
        &start,
        &SimConfig::default(),
        &mut rng,
        None,
    )
    .err();
    match e {
        Some(SimError::StartOverlap { depth_mm, .. }) => {
            // The peg (r 12.25 mm) 5 mm off the hole's axis (r 12.5 mm) overlaps the wall by
            // about 4.75 mm radially; the reported depth is geometric, of that order.
            assert!(depth_mm > 1.0 && depth_mm < 10.0, "depth {depth_mm} mm");
            let msg = e.unwrap().to_string();
            assert!(msg.contains("penetrates") && msg.contains("mm"), "{msg}");
        }
        other => panic!("expected StartOverlap, got {other:?}"),
    }
}

#[test]
fn unreachable_start_is_an_ik_error() {
    let task = LoadedTask::load("peg").unwrap();
    let models = load_assets(&task).unwrap();
    let trial = TrialGeometry::nominal(&task.spec);
    let far = Translation3::new(3.0, 0.0, 0.5) * trial.goal_true(&task.spec);
    let mut rng = SeedTree::new(1).rng(Purpose::Ik, &[0]);
    match Cell::at_part_pose(
        &task.spec,
        &models,
        &trial,
        &far,
        &SimConfig::default(),
        &mut rng,
        None,
    ) {
        Err(e @ SimError::StartIk { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("workspace"), "{msg}");
        }
        Err(e) => panic!("expected StartIk, got {e}"),
        Ok(_) => panic!("a start 3 m away cannot be reachable"),
    }
}

#[test]
fn bench_rollout_pushes_into_contact() {
    let task = LoadedTask::load("peg").unwrap();
    let r = run(&task, Scenario::Aligned).unwrap();
    eprintln!("{r:?}");
    assert!(
        r.contact_fraction > 0.3,
        "contact fraction {}",
        r.contact_fraction
    );
    assert!(r.contacts_mean > 0.0);
    assert_eq!(r.physics_steps, 5000);
    assert!(r.steps_per_s.is_finite() && r.steps_per_s > 0.0);
    assert!(
        r.lateral_mm.abs() < 0.1,
        "aligned: {} mm across the axis",
        r.lateral_mm
    );
}

/// Pressed sideways once it is in, the peg (0.5 mm of diametral clearance) still goes in, and
/// ends against the wall: moved across the axis by about its clearance per side, 0.25 mm.
#[test]
fn the_wall_scenario_presses_the_part_against_the_wall_as_it_goes_in() {
    let task = LoadedTask::load("peg").unwrap();
    let r = run(&task, Scenario::Wall).unwrap();
    eprintln!("{r:?}");
    assert!(
        (0.15..0.6).contains(&r.lateral_mm),
        "{} mm across the axis",
        r.lateral_mm
    );
    assert!(r.depth_mm.0 > 0.9 * r.depth_mm.1, "depth {:?}", r.depth_mm);
    assert!(r.contacts_mean > 0.0);
}

#[test]
fn the_real_arm_holds_still_under_gravity_compensation() {
    let task = LoadedTask::load("peg").unwrap();
    let models = load_assets(&task).unwrap();
    let trial = TrialGeometry::nominal(&task.spec);
    let mut cell = Cell::at_start(
        &task.spec,
        &models,
        &trial,
        "easy",
        &SimConfig::default(),
        &SeedTree::new(3),
        0,
    )
    .unwrap();
    let q0 = cell.q().to_vec();
    let zero = vec![0.0; cell.dof()];
    for _ in 0..100 {
        cell.step(&zero).unwrap();
    }
    let drift = cell
        .q()
        .iter()
        .zip(&q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!("fitarm drift over 5 s: {drift:.2e} rad");
    assert!(drift < 1e-6, "drift {drift} rad");
    // The same arm without compensation sags (so the hold above is the compensation's doing).
    let mut sag = Cell::at_start(
        &task.spec,
        &models,
        &trial,
        "easy",
        &SimConfig {
            gravity_compensation: false,
            ..SimConfig::default()
        },
        &SeedTree::new(3),
        0,
    )
    .unwrap();
    for _ in 0..10 {
        sag.step(&zero).unwrap();
    }
    let fall = sag
        .q()
        .iter()
        .zip(&q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!("fitarm sag without compensation over 0.5 s: {fall:.2e} rad");
    assert!(fall > 1e-3, "sag {fall} rad");
}
