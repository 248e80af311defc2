//! Trial geometry noise.

use fitbench::scene::*;
use fitbench::seed::SeedTree;

use fitbench::task::LoadedTask;

#[test]
fn noise_has_the_stated_spread_and_is_seeded() {
    let t = LoadedTask::load("peg").unwrap();
    let robot = load_assets(&t).unwrap().robot;
    let tree = SeedTree::new(3);
    let n = 2000;
    let (mut sp, mut sr, mut gp) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let g = TrialGeometry::sample(&t.spec, &robot, &tree, i);
        assert_eq!(g, TrialGeometry::sample(&t.spec, &robot, &tree, i));
        let (p, r) = g.fixed_error();
        sp += p * p;
        sr += r * r;
        gp += g.grasp_error().0.powi(2);
    }
    // E|v|^2 = 3 sd^2 for a 3-D isotropic normal.
    let rms = |s: f64| (s / n as f64 / 3.0).sqrt();
    assert!((rms(sp) - 2.0).abs() < 0.1, "fixed position sd {}", rms(sp));
    assert!(
        (rms(sr) - 1.0).abs() < 0.05,
        "fixed rotation sd {}",
        rms(sr)
    );
    assert!(
        (rms(gp) - 0.5).abs() < 0.025,
        "grasp position sd {}",
        rms(gp)
    );
    assert_ne!(
        TrialGeometry::sample(&t.spec, &robot, &tree, 0),
        TrialGeometry::sample(&t.spec, &robot, &tree, 1)
    );
    let z = TrialGeometry::nominal(&t.spec);
    assert_eq!(z.fixed_error(), (0.0, 0.0));
}

/// The cell's systematic errors have the stated spreads: the taught goal's error per axis
/// (mm), the payload mass error (relative, clamped at -1), each joint's friction within
/// +-50% of the task's fraction of its effort limit (breakaway at least the Coulomb value);
/// `NoiseSpec::none()` gives none of them.
#[test]
fn cell_errors_have_the_stated_spread() {
    let t = LoadedTask::load("peg").unwrap();
    let robot = load_assets(&t).unwrap().robot;
    let noise = &t.spec.noise;
    let tree = SeedTree::new(4);
    let n = 2000;
    let (mut taught, mut payload) = (0.0, 0.0);
    for i in 0..n {
        let g = TrialGeometry::sample(&t.spec, &robot, &tree, i);
        taught += (g.taught_offset * 1e3).norm_squared();
        payload += g.payload_mass_error.powi(2);
        assert!(g.payload_mass_error >= -1.0);
        assert_eq!(g.joint_friction.len(), robot.dof());
        // Fractions of each joint's torque scale (the cell sets them in N m).
        for k in 0..robot.dof() {
            let (c, b) = (g.joint_friction[k], g.joint_stiction[k]);
            let f = c / noise.joint_friction_frac;
            assert!((1.0 - JOINT_FRICTION_SPREAD..=1.0 + JOINT_FRICTION_SPREAD).contains(&f));
            assert!(b >= c && b <= (1.0 + JOINT_FRICTION_SPREAD) * noise.joint_stiction_frac);
        }
    }
    let taught_sd = (taught / n as f64 / 3.0).sqrt();
    let payload_sd = (payload / n as f64).sqrt();
    assert!((taught_sd - 0.1).abs() < 0.005, "taught sd {taught_sd} mm");
    assert!((payload_sd - 0.2).abs() < 0.01, "payload sd {payload_sd}");
    let mut exact = t.spec.clone();
    exact.noise = fitbench::task::NoiseSpec::none();
    let z = TrialGeometry::sample(&exact, &robot, &tree, 0);
    assert_eq!(z.taught_offset.norm(), 0.0);
    assert_eq!(z.payload_mass_error, 0.0);
    assert!(z.joint_friction.is_empty() && z.joint_stiction.is_empty());
    assert_eq!(z, TrialGeometry::nominal(&t.spec));
}
