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
