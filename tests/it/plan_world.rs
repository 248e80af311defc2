//! The collision world's guarantees: the motion bound of conservative advancement holds, and
//! conservative advancement never passes an edge that brute-force checks find colliding.

use fitbench::scene::{Pairs, TrialGeometry, load_assets};
use fitbench::seed::{Purpose, SeedTree};
use fitbench::task::LoadedTask;
use rand::Rng as _;

#[test]
fn motion_bound_holds_and_advancement_agrees_with_brute_force() {
    let task = LoadedTask::load("peg").unwrap();
    let a = load_assets(&task).unwrap();
    let n = TrialGeometry::nominal(&task.spec);
    let world = a
        .world(
            &task.spec,
            &n.fixed_est,
            &n.grasp_nominal,
            &Default::default(),
        )
        .unwrap();
    let robot = world.robot();
    let mut s = world.scratch();
    let mut buf = Vec::new();
    let mut rng = SeedTree::new(5).rng(Purpose::Misc, &[1]);
    let pts = &a.grasped.pieces[0].points;
    let (mut disagree, mut colliding) = (0, 0);
    for _ in 0..40 {
        let qa = robot.random_config(&mut rng);
        let qb: Vec<f64> = qa.iter().map(|v| v + rng.random_range(-0.2..0.2)).collect();
        // The bound: from t = 0.3, the part's points move no more than a dt + b dt^2.
        let (ca, cb) = world.motion_bound_coefficients(&qa, &qb, 0.3, &mut s);
        let at =
            |t: f64| -> Vec<f64> { qa.iter().zip(&qb).map(|(x, y)| x + (y - x) * t).collect() };
        let p0 = world.part_pose(&at(0.3));
        for k in 1..=20 {
            let dt = 0.7 * k as f64 / 20.0;
            let p1 = world.part_pose(&at(0.3 + dt));
            let moved = pts
                .iter()
                .map(|p| (p1 * p - p0 * p).norm())
                .fold(0.0, f64::max);
            assert!(
                moved <= ca * dt + cb * dt * dt + 1e-12,
                "{moved} > {ca} dt + {cb} dt^2"
            );
        }
        // Conservative advancement at 0.25 mm against brute force at 0.25 mm.
        let ca_free = world.motion_free(&qa, &qb, 0.25e-3, Pairs::All, &mut s, &mut buf);
        let brute = world
            .motion_free_discrete(&qa, &qb, 0.25e-3, &mut s, &mut buf)
            .is_some();
        if !brute {
            colliding += 1;
        }
        if ca_free && !brute {
            disagree += 1;
        }
    }
    assert!(
        colliding > 5,
        "too few colliding edges ({colliding}) to test anything"
    );
    assert_eq!(disagree, 0);
}
