//! Arm dynamics in the simulated cell: torques map to accelerations through M^-1, gravity
//! compensation holds the arm, bad inputs are rejected. Uses a hand-built arm.

use crate::sim_common;

use fitbench::scene::TrialGeometry;
use fitbench::sim::{Cell, SimConfig, SimError};

fn load_parts(
    task: &fitbench::task::LoadedTask,
) -> Result<(fitbench::cad::PartGeometry, fitbench::cad::PartGeometry), fitbench::scene::AssetError>
{
    let a = fitbench::scene::load_assets(task)?;
    Ok((a.fixed, a.grasped))
}
use fitbench::task::LoadedTask;
use nalgebra::{DMatrix, DVector};

fn cell_with(cfg: &SimConfig, q0: &[f64]) -> Result<Cell, SimError> {
    let task = LoadedTask::load("peg").unwrap();
    let (fixed, grasped) = load_parts(&task).unwrap();
    let trial = TrialGeometry::nominal(&task.spec);
    Cell::new(
        &task.spec,
        &sim_common::test_arm(),
        &fixed,
        &grasped,
        &trial,
        q0,
        cfg,
    )
}

const Q0: [f64; 7] = [0.3, 0.4, -0.5, -0.9, 0.7, -0.6, 0.2];

#[test]
fn unit_torque_acceleration_matches_inverse_mass_matrix() {
    let cfg = SimConfig {
        gravity: false,
        gravity_compensation: false,
        ..SimConfig::default()
    };
    let base = cell_with(&cfg, &Q0).unwrap();
    let n = base.dof();
    let m = base.mass_matrix();
    let (arm, damp) = base.armature_damping();
    let dt = base.physics_dt();
    let mut maug = DMatrix::from_row_slice(n, n, &m);
    for i in 0..n {
        maug[(i, i)] += arm[i] + dt * damp[i];
    }
    // M is symmetric positive definite.
    assert!((maug.clone() - maug.transpose()).abs().max() < 1e-12);
    let minv = maug.clone().try_inverse().unwrap();
    for k in 0..n {
        let mut cell = base.clone();
        cell.step_with_inner(1, &mut |_, tau| {
            tau.fill(0.0);
            tau[k] = 1.0;
        })
        .unwrap();
        let qdd = DVector::from_iterator(n, cell.qd().iter().map(|v| v / dt));
        let want = minv.column(k);
        let rel = (&qdd - want).norm() / want.norm();
        eprintln!("joint {k}: relative error {rel:.2e}");
        assert!(
            rel < 1e-3,
            "joint {k}: qdd {qdd:?} vs M^-1 e_k {want:?} (rel {rel})"
        );
    }
}

#[test]
fn gravity_compensation_holds_the_arm_and_without_it_the_arm_falls() {
    let cfg = SimConfig::default();
    let mut cell = cell_with(&cfg, &Q0).unwrap();
    let zero = [0.0; 7];
    for _ in 0..100 {
        cell.step(&zero).unwrap();
    }
    let drift = cell
        .q()
        .iter()
        .zip(Q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    eprintln!("drift {drift:.2e} rad");
    assert!(
        drift < 1e-6,
        "drift over 5 s with compensation: {drift} rad"
    );

    let off = SimConfig {
        gravity_compensation: false,
        ..SimConfig::default()
    };
    let mut cell = cell_with(&off, &Q0).unwrap();
    for _ in 0..10 {
        cell.step(&zero).unwrap();
    }
    let fall = cell
        .q()
        .iter()
        .zip(Q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        fall > 0.05,
        "without compensation the arm should fall: {fall} rad"
    );
}

#[test]
fn bad_inputs_are_clear_errors() {
    let cfg = SimConfig::default();
    let mut cell = cell_with(&cfg, &Q0).unwrap();
    let mut t = [0.0; 7];
    t[3] = f64::NAN;
    let before = cell.q().to_vec();
    match cell.step(&t) {
        Err(SimError::NonFiniteTorque {
            index: 3, joint, ..
        }) => assert_eq!(joint, "j3"),
        other => panic!("expected NonFiniteTorque, got {other:?}"),
    }
    assert_eq!(cell.q(), &before[..], "nothing moved");
    assert!(matches!(
        cell.step(&[0.0; 3]),
        Err(SimError::TorqueLength {
            got: 3,
            expected: 7
        })
    ));
    t[3] = f64::INFINITY;
    assert!(
        cell.step_with_inner(1, &mut |_, u| u.copy_from_slice(&t))
            .is_err()
    );

    // A link without inertia.
    let task = LoadedTask::load("peg").unwrap();
    let (fixed, grasped) = load_parts(&task).unwrap();
    let trial = TrialGeometry::nominal(&task.spec);
    let mut arm = sim_common::test_arm();
    arm.bodies[4].inertial = None;
    let e = Cell::new(&task.spec, &arm, &fixed, &grasped, &trial, &Q0, &cfg).err();
    match e {
        Some(SimError::NoInertia { body, joint, .. }) => {
            assert_eq!((body.as_str(), joint.as_str()), ("l3", "j3"));
            let msg = SimError::NoInertia {
                body,
                joint,
                problem: "no <inertial>".into(),
            }
            .to_string();
            assert!(msg.contains("<inertial>"), "{msg}");
        }
        other => panic!("expected NoInertia, got {other:?}"),
    }
    let mut arm = sim_common::test_arm();
    if let Some(i) = arm.bodies[2].inertial.as_mut() {
        i.mass = 0.0;
    }
    assert!(matches!(
        Cell::new(&task.spec, &arm, &fixed, &grasped, &trial, &Q0, &cfg),
        Err(SimError::NoInertia { .. })
    ));
    // Unknown [sim] field.
    let mut spec = task.spec.clone();
    let mut t = toml::Table::new();
    t.insert("frition".into(), toml::Value::Float(0.3));
    spec.sim = Some(t);
    let e = SimConfig::from_task(&spec).unwrap_err().to_string();
    assert!(e.contains("frition"), "{e}");
}

#[test]
fn clones_continue_bit_identically() {
    let cfg = SimConfig::default();
    let mut a = cell_with(&cfg, &Q0).unwrap();
    let u = [2.0, -1.0, 0.5, 1.0, -0.3, 0.2, 0.1];
    for _ in 0..3 {
        a.step(&u).unwrap();
    }
    let mut b = a.clone();
    for _ in 0..5 {
        a.step(&u).unwrap();
        b.step(&u).unwrap();
    }
    assert_eq!(a.state_hash(), b.state_hash());
    let qa: Vec<u64> = a.q().iter().map(|v| v.to_bits()).collect();
    let qb: Vec<u64> = b.q().iter().map(|v| v.to_bits()).collect();
    assert_eq!(qa, qb);
}
