//! The cell's systematic errors (`[noise]` `joint_friction_frac`, `joint_stiction_frac`,
//! `payload_mass_frac`, `taught_pos_mm`), as physical facts of the simulated cell: a joint
//! commanded below its breakaway torque stays at rest and above it moves; a gravity
//! compensation that takes the part's mass wrong lets the arm rise or sag; the plan ends on the
//! taught goal, off the true goal by the drawn error; and a bad field fails to load, naming it.

use assert_cmd::Command;
use fitbench::scene::{JOINT_FRICTION_SPREAD, TaskAssets, TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::sim::{Cell, SimConfig};
use fitbench::task::{LoadedTask, NoiseSpec, TaskOrigin, embedded_file};

/// The peg task with `noise` in place of its `[noise]`, and its models.
fn peg_with(noise: NoiseSpec) -> (LoadedTask, TaskAssets) {
    let mut task = LoadedTask::load("peg").unwrap();
    task.spec.noise = noise;
    let assets = load_assets(&task).unwrap();
    (task, assets)
}

/// The cell of `trial` at the peg's easy start (held 25 mm above the hole, touching nothing).
fn easy_cell(task: &LoadedTask, assets: &TaskAssets, trial: &TrialGeometry) -> Cell {
    Cell::at_start(
        &task.spec,
        assets,
        trial,
        "easy",
        &SimConfig::default(),
        &SeedTree::new(0),
        0,
    )
    .unwrap()
}

/// Hold `torque` (N m) on joint `k` alone for `steps` control periods; the largest |qd_k|
/// (rad/s) over the run and the joint's travel |q_k(end) - q_k(0)| (rad).
fn push_joint(cell: &Cell, k: usize, torque: f64, steps: usize) -> (f64, f64) {
    let mut c = cell.clone();
    let mut u = vec![0.0; c.dof()];
    u[k] = torque;
    let q0 = c.q()[k];
    let mut peak = 0.0f64;
    for _ in 0..steps {
        c.step_with_inner(c.substeps(), &mut |_, tau| tau.copy_from_slice(&u))
            .unwrap();
        peak = peak.max(c.qd()[k].abs());
    }
    (peak, (c.q()[k] - q0).abs())
}

/// Every joint of the arm, held at rest by its drawn breakaway friction: 0.8 of it does not
/// move the joint in a second (below 3e-5 rad and 1e-5 rad/s: rapier's friction constraint,
/// solved with the contacts in the cell's two Gauss-Seidel sweeps, leaves a creep of up to
/// 1e-5 rad in a second, 1e-9 with ten sweeps), while without friction the same torque moves
/// it by centiradians or more, a thousand times farther; 1.25 of it does move it;
/// the drawn values are each within +-50% of the task's fraction of the joint's torque scale.
#[test]
fn stiction_holds_a_joint_below_breakaway_and_lets_it_go_above() {
    let noise = NoiseSpec {
        joint_friction_frac: 0.01,
        joint_stiction_frac: 0.015,
        ..NoiseSpec::none()
    };
    let (task, assets) = peg_with(noise.clone());
    let trial = TrialGeometry::sample(&task.spec, &assets.robot, &SeedTree::new(5), 0);
    let n = assets.robot.dof();
    assert_eq!(trial.joint_friction.len(), n);
    assert_eq!(trial.joint_stiction.len(), n);
    let sim = fitbench::sim::SimConfig::from_task(&task.spec).unwrap();
    let scale = fitbench::sim::perturb::arm_torque_scale(&assets.robot, &sim);
    let with = easy_cell(&task, &assets, &trial);
    let (coulomb, breakaway) = with.joint_friction();
    for (i, s) in scale.iter().enumerate() {
        let (c, b) = (coulomb[i], breakaway[i]);
        let lo = 1.0 - JOINT_FRICTION_SPREAD;
        let hi = 1.0 + JOINT_FRICTION_SPREAD;
        assert!(
            (lo * noise.joint_friction_frac * s..=hi * noise.joint_friction_frac * s).contains(&c),
            "joint {i}: Coulomb {c} N m"
        );
        assert!(
            b >= c && b <= hi * noise.joint_stiction_frac * s,
            "joint {i}: breakaway {b} N m, Coulomb {c} N m"
        );
    }
    let frictionless = TrialGeometry {
        joint_friction: Vec::new(),
        joint_stiction: Vec::new(),
        ..trial.clone()
    };
    let without = easy_cell(&task, &assets, &frictionless);
    // The cell at rest without a command: still, with and without friction.
    for cell in [&with, &without] {
        for k in 0..n {
            let (peak, _) = push_joint(cell, k, 0.0, 20);
            assert!(peak < 1e-6, "joint {k} moves by itself at {peak} rad/s");
        }
    }
    for k in 0..n {
        let b = with.joint_friction().1[k];
        let (peak, travel) = push_joint(&with, k, 0.8 * b, 20);
        eprintln!(
            "joint {k}: 0.8 x breakaway {b:.4} N m: peak |qd| {peak:.2e} rad/s, travel {travel:.2e} rad"
        );
        assert!(
            peak < 1e-5 && travel < 3e-5,
            "joint {k}: 0.8 of its breakaway {b} N m moved it (peak {peak} rad/s, {travel} rad)"
        );
        let (_, free) = push_joint(&without, k, 0.8 * b, 20);
        eprintln!("joint {k}: the same without friction: travel {free:.2e} rad");
        assert!(
            free > 1e-2 && travel < 1e-3 * free,
            "joint {k}: {} N m moved it {free} rad without friction, {travel} rad with",
            0.8 * b
        );
        let (peak, travel) = push_joint(&with, k, 1.25 * b, 20);
        eprintln!("joint {k}: 1.25 x breakaway: peak {peak:.2e} rad/s, travel {travel:.2e} rad");
        assert!(
            travel > 1e-3 && peak.is_finite(),
            "joint {k}: 1.25 of its breakaway {b} N m moved it only {travel} rad"
        );
    }
}

/// With gravity on and compensated, and no torque commanded, the arm holds the part still when
/// the compensation knows the part's mass (factor 1), and the part rises when the compensation
/// takes it heavier (e > 0) and sags when it takes it lighter (e < 0), the drawn errors included.
#[test]
fn a_wrong_payload_mass_lets_the_compensated_arm_drift() {
    let (task, assets) = peg_with(NoiseSpec {
        payload_mass_frac: 0.2,
        ..NoiseSpec::none()
    });
    let nominal = TrialGeometry::nominal(&task.spec);
    let drift = |e: f64| -> f64 {
        let trial = TrialGeometry {
            payload_mass_error: e,
            ..nominal.clone()
        };
        let mut cell = easy_cell(&task, &assets, &trial);
        let (mass, factor) = cell.payload_mass();
        assert!(mass > 0.01 && mass < 0.1, "the peg weighs {mass} kg");
        assert_eq!(factor, 1.0 + e);
        let z0 = cell.part_pose_true().translation.z;
        let zero = vec![0.0; cell.dof()];
        for _ in 0..20 {
            cell.step(&zero).unwrap();
        }
        cell.part_pose_true().translation.z - z0
    };
    let held = drift(0.0);
    eprintln!("factor 1: {:.3e} mm", held * 1e3);
    assert!(held.abs() < 1e-6, "with factor 1 the part moved {held} m");
    for e in [0.5, -0.5] {
        let d = drift(e);
        eprintln!("factor {}: {:.3} mm", 1.0 + e, d * 1e3);
        assert!(
            d * e.signum() > 0.2e-3,
            "factor {}: the part moved {d} m in a second",
            1.0 + e
        );
    }
    let mut signs = [0, 0];
    for seed in 0..8 {
        let trial = TrialGeometry::sample(&task.spec, &assets.robot, &SeedTree::new(seed), 0);
        let e = trial.payload_mass_error;
        if e.abs() < 0.05 {
            continue;
        }
        let d = drift(e);
        eprintln!("seed {seed}: e {e:.3}: {:.3} mm", d * 1e3);
        assert!(d * e > 0.0, "seed {seed}: e {e} and drift {d} m disagree");
        signs[(e > 0.0) as usize] += 1;
    }
    assert!(
        signs[0] > 0 && signs[1] > 0,
        "draws of both signs: {signs:?}"
    );
}

/// The plan ends where the operator taught: forward kinematics of its last reference point
/// with the true grasp puts the part off the true goal by the drawn taught-goal error, and on
/// the true goal when `taught_pos_mm` is 0, both within the taught IK's tolerance (0.01 mm on
/// the tip, 1e-4 rad, which the 40 mm grasp turns into 0.004 mm more; 2e-5 m in all).
#[test]
fn the_plan_ends_on_the_taught_goal_off_the_true_goal_by_the_draw() {
    for taught_mm in [1.0, 0.0] {
        let (task, assets) = peg_with(NoiseSpec {
            taught_pos_mm: taught_mm,
            ..NoiseSpec::default()
        });
        let spec = &task.spec;
        for seed in 0..3 {
            let tree = SeedTree::new(seed);
            let trial = TrialGeometry::sample(spec, &assets.robot, &tree, 0);
            let p = crate::sim_common::trial_plan(&task, &assets, "easy", &trial, tree);
            let last = p.reference.q.last().unwrap();
            assert_eq!(last, &p.q_taught);
            let part = assets.robot.tip_pose(last) * trial.grasp_true;
            let off = part.translation.vector - trial.goal_true(spec).translation.vector;
            let drawn = trial.taught_offset;
            eprintln!(
                "taught {taught_mm} mm, seed {seed}: drawn {:.4} mm, plan ends {:.4} mm off, {:.2e} m from the draw",
                drawn.norm() * 1e3,
                off.norm() * 1e3,
                (off - drawn).norm()
            );
            if taught_mm == 0.0 {
                assert_eq!(drawn.norm(), 0.0);
                assert!(
                    off.norm() < 2e-5,
                    "seed {seed}: {} m off the true goal",
                    off.norm()
                );
            } else {
                assert!(drawn.norm() > 0.1e-3, "seed {seed}: drawn {drawn:?}");
                assert!(
                    (off - drawn).norm() < 2e-5,
                    "seed {seed}: the plan ends {off:?} m off the true goal, the draw is {drawn:?}"
                );
            }
        }
    }
}

fn peg_text() -> String {
    String::from_utf8_lossy(embedded_file("peg/task.toml").unwrap()).into_owned()
}

/// The cases of a bad `[noise]` table: (its lines, the field the error must name).
const BAD_NOISE: [(&str, &str); 8] = [
    ("taught_pos_mm = -0.1", "noise.taught_pos_mm"),
    ("taught_pos_mm = nan", "noise.taught_pos_mm"),
    ("payload_mass_frac = -0.2", "noise.payload_mass_frac"),
    ("payload_mass_frac = inf", "noise.payload_mass_frac"),
    ("joint_friction_frac = -0.01", "noise.joint_friction_frac"),
    ("joint_friction_frac = nan", "noise.joint_friction_frac"),
    ("joint_stiction_frac = -inf", "noise.joint_stiction_frac"),
    (
        "joint_friction_frac = 0.02\njoint_stiction_frac = 0.01",
        "noise.joint_stiction_frac",
    ),
];

/// A negative or non-finite field, or stiction below friction, fails to load with an error
/// naming the field and the file; the fields at 0 load, and give a trial without cell errors.
#[test]
fn bad_cell_error_fields_fail_to_load_naming_the_field() {
    let load = |noise: &str| {
        LoadedTask::from_text(
            format!("{}\n[noise]\n{noise}\n", peg_text()),
            TaskOrigin::File("/tmp/x/task.toml".into()),
        )
    };
    for (noise, field) in BAD_NOISE {
        let e = load(noise).unwrap_err().to_string();
        assert!(e.contains(field), "{noise}: {e}");
        assert!(e.contains("/tmp/x/task.toml"), "{noise}: {e}");
    }
    let zero = load(
        "taught_pos_mm = 0\npayload_mass_frac = 0\njoint_friction_frac = 0\njoint_stiction_frac = 0",
    )
    .unwrap();
    assert!(zero.spec.noise.cell_exact());
    let defaults = LoadedTask::load("peg").unwrap();
    assert_eq!(defaults.spec.noise.taught_pos_mm, 0.1);
    assert_eq!(defaults.spec.noise.payload_mass_frac, 0.2);
    assert_eq!(defaults.spec.noise.joint_friction_frac, 0.01);
    assert_eq!(defaults.spec.noise.joint_stiction_frac, 0.015);
    // At 0 the draw has no cell error, and the estimation errors are those of the defaults.
    let robot = load_assets(&defaults).unwrap().robot;
    let tree = SeedTree::new(11);
    let a = TrialGeometry::sample(&zero.spec, &robot, &tree, 3);
    let b = TrialGeometry::sample(&defaults.spec, &robot, &tree, 3);
    assert_eq!(a.taught_offset.norm(), 0.0);
    assert_eq!(a.payload_mass_error, 0.0);
    assert!(a.joint_friction.is_empty() && a.joint_stiction.is_empty());
    assert_eq!(a.fixed_est, b.fixed_est);
    assert_eq!(a.grasp_true, b.grasp_true);
    assert!(b.taught_offset.norm() > 0.0 && b.payload_mass_error != 0.0);
}

/// The same bad fields through the binary: `fitbench show` exits 2 and names the field.
#[test]
fn bad_cell_error_fields_exit_2_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let tasks = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks");
    let abs = peg_text().replace("\"../", &format!("\"{}/", tasks.display()));
    let p = dir.path().join("task.toml");
    for (noise, field) in BAD_NOISE {
        std::fs::write(&p, format!("{abs}\n[noise]\n{noise}\n")).unwrap();
        let out = Command::cargo_bin("fitbench")
            .unwrap()
            .args(["show", p.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{noise}: {err}");
        assert!(err.contains(field), "{noise}: {err}");
        assert!(err.contains("task.toml"), "{noise}: {err}");
        assert!(!err.contains("panicked"), "{noise}: {err}");
    }
}
