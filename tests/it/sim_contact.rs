//! Contact physics of the built-in tasks: scripted insertions reach full depth without
//! penetrating the CAD pieces; a misaligned part stops at the rim.

use crate::sim_common;

use fitbench::sim::SimConfig;
use nalgebra::Vector3;
use sim_common::{TRACKER, scripted_insertion};

fn full_insertion(task: &str) {
    let r = scripted_insertion(
        task,
        &SimConfig::default(),
        &TRACKER,
        0.002,
        Vector3::zeros(),
        0.025,
        0.4,
    );
    eprintln!("{task}: {r:?}");
    assert!(
        r.depth_mm >= r.goal_depth_mm - 0.5,
        "{task}: depth {} of {} mm",
        r.depth_mm,
        r.goal_depth_mm
    );
    assert!(
        r.max_penetration_mm < 0.05,
        "{task}: penetration {} mm",
        r.max_penetration_mm
    );
}

#[test]
fn peg_inserts_fully_without_penetration() {
    full_insertion("peg");
}

#[test]
fn gear_inserts_fully_without_penetration() {
    full_insertion("gear");
}

#[test]
fn u_shape_inserts_fully_without_penetration() {
    full_insertion("u_shape");
}

#[test]
fn peg_misaligned_by_1_5_mm_stops_at_the_rim() {
    let r = scripted_insertion(
        "peg",
        &SimConfig::default(),
        &TRACKER,
        0.002,
        Vector3::new(0.0015, 0.0, 0.0),
        0.025,
        0.4,
    );
    eprintln!("misaligned: {r:?}");
    assert!(r.depth_mm < 1.0, "depth {} mm", r.depth_mm);
    assert!(
        r.max_penetration_mm < 0.05,
        "penetration {} mm",
        r.max_penetration_mm
    );
}
