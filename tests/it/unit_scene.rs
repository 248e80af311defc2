//! Trial geometry noise (was a lib unit test in src/scene/estimate.rs).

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
