//! Friction decides a force-limited, compliant insertion onto the chamfer: mu 0.3 slides in,
//! mu 0.8 jams (the arm-held peg, 0.5 mm misaligned, 5 N of push, 2000 N/m laterally).

use crate::sim_common;

use fitbench::sim::SimConfig;
use nalgebra::Vector3;
use sim_common::{Tracker, scripted_insertion};

/// A compliant tracker: 2000 N/m, force limited to 5 N (a soft push once the target is far).
const SOFT: Tracker = Tracker {
    k: 2000.0,
    d: 60.0,
    kr: 30.0,
    dr: 1.0,
    f_max: 5.0,
    push: 5.0,
};

/// Lateral misalignment (m): outside the 0.25 mm radial clearance, inside the two 0.5 mm
/// chamfers. Statics on the 45 degree chamfers: the peg must deflect x = misalignment - 0.25 mm
/// against the 2000 N/m spring, so the tangential/normal force ratio there is
/// (5 - k x) / (5 + k x): 0.82 at 0.5 mm (near mu 0.8: the simulated peg sticks; the wrist's
/// rotational compliance adds a tilt that the point statics ignore), 0.96 at 0.3 mm (mu 0.8
/// slides), and far above mu 0.3 at both.
const MISALIGN: f64 = 0.0005;

fn push(mu: f64) -> f64 {
    push_with(mu, &SOFT, MISALIGN)
}

fn push_with(mu: f64, tr: &Tracker, off: f64) -> f64 {
    let cfg = SimConfig {
        friction: mu,
        ..SimConfig::default()
    };
    let r = scripted_insertion(
        "peg",
        &cfg,
        tr,
        0.001,
        Vector3::new(off, 0.0, 0.0),
        0.04,
        0.6,
    );
    eprintln!("mu {mu}: {r:?}");
    assert!(
        r.max_penetration_mm < 0.05,
        "penetration {} mm",
        r.max_penetration_mm
    );
    r.depth_mm
}

#[test]
fn low_friction_slides_in_high_friction_jams() {
    let slide = push(0.3);
    let jam = push(0.8);
    assert!(slide > 25.0, "mu 0.3 should insert: depth {slide} mm");
    assert!(jam < 5.0, "mu 0.8 should jam: depth {jam} mm");
    // Closer to the axis (0.3 mm, ratio 0.96 > 0.8) mu 0.8 slides in: the jam is the chamfer's
    // friction cone, not an artefact of contact.
    let near = push_with(0.8, &SOFT, 0.0003);
    assert!(
        near > 25.0,
        "mu 0.8 at 0.4 mm should slide in: depth {near} mm"
    );
}
