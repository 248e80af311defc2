//! The task's sim table (was a lib unit test in src/sim/config.rs).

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
