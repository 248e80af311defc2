//! The measured reasons behind the simulation defaults, re-checked: rapier's own defaults for
//! contact recycling distance and contact softness break a sub-millimetre insertion
//! (penetration beyond 0.05 mm), ours keep it.

use crate::sim_common;

use fitbench::sim::SimConfig;
use nalgebra::Vector3;
use sim_common::{TRACKER, scripted_insertion};

fn peg(cfg: &SimConfig) -> sim_common::Insertion {
    let r = scripted_insertion("peg", cfg, &TRACKER, 0.002, Vector3::zeros(), 0.025, 0.3);
    eprintln!("{cfg:?}\n  -> {r:?}");
    r
}

#[test]
fn recycling_at_rapiers_distance_keeps_stale_contacts_ours_does_not() {
    let ours = peg(&SimConfig::default());
    assert!(ours.depth_mm > ours.goal_depth_mm - 0.5);
    // rapier's default recycle distance is 0.05 length units: 0.5 mm at length unit 0.01.
    // Measured on parry's plain hull of the peg (whose cap offers the contact clipping an arc of
    // four vertices): with the regular-loft shape the scripted push stays out of the walls even
    // at 0.5 mm, but the bench's PD push then stops at the rim (1.6 of 30 mm), so 0.01 mm stays.
    let rapier = peg(&SimConfig {
        contact_recycle_distance: 5e-4,
        loft_shapes: false,
        ..SimConfig::default()
    });
    // Stale contact points (reused while the peg slides up to 0.5 mm) let it sink into the
    // walls: the geometric penetration breaks the 0.05 mm bound that 0.01 mm keeps.
    assert!(ours.max_penetration_mm < 0.05);
    assert!(
        rapier.max_penetration_mm > 0.05,
        "penetration {} mm",
        rapier.max_penetration_mm
    );
}

#[test]
fn rapiers_default_softness_lets_the_push_sink_into_the_part() {
    let ours = peg(&SimConfig::default());
    let soft = peg(&SimConfig {
        contact_natural_frequency: 30.0,
        ..SimConfig::default()
    });
    assert!(ours.max_penetration_mm < 0.05);
    assert!(
        soft.max_penetration_mm > 2.0 * ours.max_penetration_mm,
        "30 Hz {} mm vs 200 Hz {} mm",
        soft.max_penetration_mm,
        ours.max_penetration_mm
    );
}

#[test]
fn the_separation_cache_finds_the_contacts_parrys_dispatcher_finds() {
    // The cache only skips GJK on pairs a separating axis proves apart, so the insertion is
    // the same physics: the same depth and distance (to rounding, as GJK may start from an
    // older direction) and the penetration bound.
    let cached = peg(&SimConfig::default());
    let plain = peg(&SimConfig {
        separation_cache: false,
        ..SimConfig::default()
    });
    assert!(cached.depth_mm > cached.goal_depth_mm - 0.5);
    assert!((cached.depth_mm - plain.depth_mm).abs() < 0.01);
    assert!((cached.distance_mm - plain.distance_mm).abs() < 0.01);
    assert!(cached.max_penetration_mm < 0.05 && plain.max_penetration_mm < 0.05);
}

#[test]
fn a_joint_driven_into_its_limit_stops_there() {
    // Limits are handed to rapier only near them (Cell::gate_limits): a joint pushed at full
    // effort must still stop at its URDF limit, not run through it.
    use fitbench::scene::{TrialGeometry, load_assets};
    use fitbench::seed::SeedTree;
    use fitbench::sim::Cell;
    use fitbench::task::LoadedTask;
    let task = LoadedTask::load("peg").unwrap();
    let models = load_assets(&task).unwrap();
    let trial = TrialGeometry::nominal(&task.spec);
    let cfg = SimConfig::default();
    let mut cell = Cell::at_start(
        &task.spec,
        &models,
        &trial,
        "easy",
        &cfg,
        &SeedTree::new(0),
        0,
    )
    .unwrap();
    let j = models
        .robot
        .joints
        .iter()
        .position(|j| j.name == "elbow_flex_joint")
        .expect("the arm has an elbow");
    let (lo, hi) = (models.robot.joints[j].lower, models.robot.joints[j].upper);
    let q0 = cell.q()[j];
    // Toward the nearer limit, at the joint's effort limit.
    let (limit, sign) = if q0 - lo < hi - q0 {
        (lo, -1.0)
    } else {
        (hi, 1.0)
    };
    let mut tau = vec![0.0; cell.dof()];
    tau[j] = sign * cell.effort_limits()[j];
    let mut closest = f64::INFINITY;
    for _ in 0..40 {
        cell.step(&tau).unwrap();
        let q = cell.q()[j];
        assert!(
            q > lo - 0.02 && q < hi + 0.02,
            "joint at {q} rad, limits [{lo}, {hi}]"
        );
        closest = closest.min((q - limit).abs());
    }
    assert!(
        closest < 0.05,
        "the joint never reached its limit {limit} (closest {closest} rad, from {q0})"
    );
}
