//! The task's sim table.

use fitbench::sim::SimConfig;

use fitbench::task::LoadedTask;

#[test]
fn sim_table_overrides_defaults_and_names_bad_fields() {
    let mut spec = LoadedTask::load("peg").unwrap().spec;
    assert_eq!(SimConfig::from_task(&spec).unwrap(), SimConfig::default());
    let t: toml::Table =
        toml::from_str("friction = 0.8\narmature = [0.02]\ngravity = false").unwrap();
    spec.sim = Some(t);
    let c = SimConfig::from_task(&spec).unwrap();
    assert_eq!(
        (c.friction, c.armature_of(5), c.gravity),
        (0.8, 0.02, false)
    );
    assert_eq!(c.solver_iterations, 1);
    spec.sim = Some(toml::from_str("friction = -1.0").unwrap());
    let e = SimConfig::from_task(&spec).unwrap_err().to_string();
    assert!(e.contains("sim.friction") && e.contains("-1"), "{e}");
    spec.sim = Some(toml::from_str("piece_frames = 0").unwrap());
    let e = SimConfig::from_task(&spec).unwrap_err().to_string();
    assert!(e.contains("sim.piece_frames"), "{e}");
    spec.sim = Some(toml::from_str("soft_ccd_prediction = -1e-3").unwrap());
    let e = SimConfig::from_task(&spec).unwrap_err().to_string();
    assert!(e.contains("sim.soft_ccd_prediction"), "{e}");
    spec.sim = Some(toml::from_str("solver_iterations = \"four\"").unwrap());
    let e = SimConfig::from_task(&spec).unwrap_err().to_string();
    assert!(e.contains("solver_iterations"), "{e}");
}

/// The execution perturbations: none at scale 0, repeatable from their stream, friction
/// within its spread, the encoder read within half a count of the angle.
#[test]
fn execution_perturbations_are_bounded_and_repeat_from_their_seed() {
    use fitbench::sim::perturb::{ENCODER_RESOLUTION_RAD, FRICTION_SPREAD, Perturbation};
    let noise = fitbench::task::NoiseSpec::default();
    let effort = [30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 10.0];
    let tree = fitbench::seed::SeedTree::new(5);
    let none = Perturbation::draw(0.0, &noise, &effort, (10, 50), &tree, 0, 0);
    assert_eq!(none, Perturbation::none(10, 7));
    assert_eq!(none.read(2, 0.123456789), 0.123456789);
    for k in 0..20 {
        let p = Perturbation::draw(1.0, &noise, &effort, (10, 50), &tree, 0, k);
        assert_eq!(
            p,
            Perturbation::draw(1.0, &noise, &effort, (10, 50), &tree, 0, k)
        );
        assert!((p.friction_factor - 1.0).abs() <= FRICTION_SPREAD);
        for j in 0..7 {
            let q = 0.3 * j as f64 - 1.0 + 1e-3 * k as f64;
            assert!((p.read(j, q) - q).abs() <= 0.5 * ENCODER_RESOLUTION_RAD + 1e-15);
        }
        assert_eq!(p.torque.len(), 70);
    }
    let a = Perturbation::draw(1.0, &noise, &effort, (10, 50), &tree, 0, 1);
    let b = Perturbation::draw(1.0, &noise, &effort, (10, 50), &tree, 0, 2);
    assert_ne!(a, b, "each execution draws its own perturbations");
    // The rehearsals that choose a controller draw from another stream than the executions
    // it is judged on.
    let at = (fitbench::seed::Purpose::Rehearsal, 0, 1);
    let r = Perturbation::draw_from(1.0, &noise, &effort, (10, 50), &tree, at);
    assert_ne!(a.torque, r.torque);
    assert_ne!(a.friction_factor, r.friction_factor);
}

/// The torque scale shares the largest effort limit out by inertia: the heaviest joint gets
/// the whole limit, every other joint the same share of it as of the heaviest inertia, so the
/// same fraction of it gives every joint the same angular acceleration.
#[test]
fn the_torque_scale_gives_every_joint_the_same_acceleration() {
    use fitbench::sim::perturb::joint_torque_scale;
    let effort = [30.0, 30.0, 10.0];
    let g = [3.0, 0.03, 0.012];
    let s = joint_torque_scale(&effort, &g);
    assert_eq!(s[0], 30.0);
    for (si, gi) in s.iter().zip(g) {
        assert!((si / gi - 10.0).abs() < 1e-12, "{si} N m on {gi} kg m^2");
    }
    assert_eq!(joint_torque_scale(&effort, &[0.0; 3]), effort.to_vec());
}
