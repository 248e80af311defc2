//! Kinematics facts of the default arm and the PR2: Jacobians against finite differences, FK
//! against hand-computed chain products, IK on seeded random reachable poses, reachability of
//! the table workspace.

use std::path::PathBuf;
use std::time::Instant;

use fitbench::robot::{IkOptions, RobotModel, default_robot};
use fitbench::seed::{Purpose, SeedTree};
use nalgebra::{Dyn, Isometry3, OMatrix, Point3, Translation3, U3, U6, UnitQuaternion, Vector3};

fn pr2_dir() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/example-robot-data/robots/pr2_description/urdf/pr2.urdf");
    if d.exists() {
        Some(d)
    } else {
        println!("skipping PR2 checks: {} not found", d.display());
        None
    }
}

fn pr2() -> Option<RobotModel> {
    let urdf = pr2_dir()?;
    let mut packages = std::collections::BTreeMap::new();
    packages.insert(
        "example-robot-data".to_string(),
        urdf.parent()?.parent()?.parent()?.parent()?.to_path_buf(),
    );
    let (m, _) =
        RobotModel::from_urdf_file(&urdf, "torso_lift_link", "r_wrist_roll_link", &packages)
            .expect("PR2 loads");
    Some(m)
}

/// Central finite differences of the tip point and orientation vs the analytic Jacobian.
fn check_jacobian(model: &RobotModel, seed: u64) {
    let n = model.dof();
    let mut rng = SeedTree::new(seed).rng(Purpose::Misc, &[1]);
    let point = Point3::new(0.03, -0.02, 0.05);
    let mut j = OMatrix::<f64, U6, Dyn>::zeros(n);
    let mut jp = OMatrix::<f64, U3, Dyn>::zeros(n);
    let mut worst: f64 = 0.0;
    for _ in 0..50 {
        let q = model.random_config(&mut rng);
        let tip = model.jacobian(&q, &point, &mut j);
        let p = model.point_jacobian(&q, &point, &mut jp);
        assert!((tip * point - p).norm() < 1e-12);
        let h = 1e-6;
        let mut fd = OMatrix::<f64, U6, Dyn>::zeros(n);
        for i in 0..n {
            let mut qp = q.clone();
            let mut qm = q.clone();
            qp[i] += h;
            qm[i] -= h;
            let tp = model.tip_pose(&qp);
            let tm = model.tip_pose(&qm);
            let dp = ((tp * point) - (tm * point)) / (2.0 * h);
            let dr = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 {
                fd[(r, i)] = dp[r];
                fd[(r + 3, i)] = dr[r];
            }
        }
        let rel = (&j - &fd).norm() / fd.norm();
        worst = worst.max(rel);
        let relp = (&jp - fd.fixed_rows::<3>(0)).norm() / fd.fixed_rows::<3>(0).norm();
        worst = worst.max(relp);
    }
    println!(
        "{}: worst relative Jacobian error vs central differences {worst:.2e}",
        model.name
    );
    assert!(worst < 1e-6, "relative error {worst}");
}

#[test]
fn jacobian_matches_finite_differences_default_arm() {
    check_jacobian(&default_robot().unwrap(), 11);
}

#[test]
fn jacobian_matches_finite_differences_pr2() {
    if let Some(m) = pr2() {
        check_jacobian(&m, 12);
    }
}

#[test]
fn point_jacobians_share_one_pass() {
    let m = default_robot().unwrap();
    let mut rng = SeedTree::new(3).rng(Purpose::Misc, &[]);
    let q = m.random_config(&mut rng);
    let pts = [
        Point3::new(0.1, 0.0, 0.0),
        Point3::new(0.0, 0.05, -0.02),
        Point3::new(0.02, 0.0, 0.1),
    ];
    let mut work = OMatrix::<f64, U6, Dyn>::zeros(7);
    let mut outs = vec![OMatrix::<f64, U3, Dyn>::zeros(7); 3];
    m.point_jacobians(&q, &pts, &mut work, &mut outs);
    let mut single = OMatrix::<f64, U3, Dyn>::zeros(7);
    for (p, o) in pts.iter().zip(&outs) {
        m.point_jacobian(&q, p, &mut single);
        assert!((o - &single).norm() < 1e-12);
    }
}

#[test]
fn fk_at_zero_is_the_hand_computed_chain_product() {
    let m = default_robot().unwrap();
    assert_eq!(m.dof(), 7);
    let q = [0.0; 7];
    // At q = 0 every joint rotation is the identity and all origins are pure translations along
    // x after the pan joint: palm = (0.2, -0.1, 0.45) + (0.1 + 0.4 + 0.321 + 0.12, 0, 0).
    let tip = m.tip_pose(&q);
    assert!((tip.translation.vector - Vector3::new(0.2 + 0.941, -0.1, 0.45)).norm() < 1e-12);
    assert!(tip.rotation.angle() < 1e-12);
    // A nonzero configuration against an explicit product of elementary transforms.
    let q = [0.3, -0.2, 0.5, -1.0, 0.7, -0.4, 1.1];
    let tr = |x: f64, y: f64, z: f64| {
        Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
    };
    let rz = |a: f64| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a),
        )
    };
    let ry = |a: f64| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a),
        )
    };
    let rx = |a: f64| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a),
        )
    };
    let expected = tr(0.2, -0.1, 0.45)
        * rz(q[0])
        * tr(0.1, 0.0, 0.0)
        * ry(q[1])
        * rx(q[2])
        * tr(0.4, 0.0, 0.0)
        * ry(q[3])
        * rx(q[4])
        * tr(0.321, 0.0, 0.0)
        * ry(q[5])
        * rx(q[6])
        * tr(0.12, 0.0, 0.0);
    let got = m.tip_pose(&q);
    assert!((got.translation.vector - expected.translation.vector).norm() < 1e-12);
    assert!(got.rotation.angle_to(&expected.rotation) < 1e-12);
    let mut frames = vec![Isometry3::identity(); 8];
    m.forward(&q, &mut frames);
    assert!(
        ((frames[7] * m.tip_offset).translation.vector - expected.translation.vector).norm()
            < 1e-12
    );
    // Elbow body frame (body 4) sits at the elbow: shoulder lift origin + 0.4 m along the rolled x.
    let elbow = tr(0.2, -0.1, 0.45)
        * rz(q[0])
        * tr(0.1, 0.0, 0.0)
        * ry(q[1])
        * rx(q[2])
        * tr(0.4, 0.0, 0.0)
        * ry(q[3]);
    assert!((frames[4].translation.vector - elbow.translation.vector).norm() < 1e-12);
}

fn ik_rate(model: &RobotModel, n: usize, seed: u64) -> (f64, f64) {
    let tree = SeedTree::new(seed);
    let opts = IkOptions::default();
    let mut ok = 0;
    let mut times = Vec::with_capacity(n);
    for k in 0..n {
        let mut rng = tree.rng(Purpose::Misc, &[k as u64]);
        let q = model.random_config(&mut rng);
        let target = model.tip_pose(&q);
        let mut ik_rng = tree.rng(Purpose::Ik, &[k as u64]);
        let t0 = Instant::now();
        let r = model.ik(&target, &opts, &mut ik_rng, None);
        times.push(t0.elapsed().as_secs_f64());
        if let Ok(sol) = r {
            let got = model.tip_pose(&sol.q);
            let dp = (got.translation.vector - target.translation.vector).norm();
            let dr = got.rotation.angle_to(&target.rotation);
            assert!(
                model.within_limits(&sol.q, 1e-12),
                "solution outside the limits"
            );
            if dp < 1e-5 && dr < 0.01f64.to_radians() {
                ok += 1;
            }
        }
    }
    times.sort_by(f64::total_cmp);
    (ok as f64 / n as f64, times[n / 2])
}

#[test]
fn ik_reaches_1000_random_reachable_poses() {
    let m = default_robot().unwrap();
    let (rate, median) = ik_rate(&m, 1000, 5);
    println!(
        "default arm IK: {:.1}% within 0.01 mm / 0.01 deg, median {:.1} us per solve",
        rate * 100.0,
        median * 1e6
    );
    assert!(rate >= 0.99, "success rate {rate}");
}

#[test]
fn ik_reaches_random_poses_pr2() {
    if let Some(m) = pr2() {
        let (rate, median) = ik_rate(&m, 200, 6);
        println!(
            "PR2 IK: {:.1}% within 0.01 mm / 0.01 deg, median {:.1} us per solve",
            rate * 100.0,
            median * 1e6
        );
        assert!(rate >= 0.99, "success rate {rate}");
    }
}

#[test]
fn table_workspace_is_reachable_palm_down() {
    let m = default_robot().unwrap();
    let tree = SeedTree::new(9);
    let opts = IkOptions::default();
    // Palm pointing down: palm x axis along -z of the base, at three yaws about the vertical.
    let mut failures = Vec::new();
    let mut k = 0;
    for (&z, yaw) in [0.0, 0.05, 0.1].iter().zip([0.0, 0.8, -0.8]) {
        let down = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        for ix in 0..=5 {
            for iy in 0..=7 {
                let x = 0.35 + 0.1 * ix as f64;
                let y = -0.45 + 0.1 * iy as f64;
                let target = Isometry3::from_parts(Translation3::new(x, y, z), down);
                let mut rng = tree.rng(Purpose::Ik, &[k]);
                k += 1;
                if m.ik(&target, &opts, &mut rng, None).is_err() {
                    failures.push((x, y, z));
                }
            }
        }
    }
    assert!(failures.is_empty(), "unreachable palm-down: {failures:?}");
}

#[test]
fn ik_failure_says_how_close_it_got() {
    let m = default_robot().unwrap();
    let target = Isometry3::translation(3.0, 0.0, 0.45);
    let mut rng = SeedTree::new(1).rng(Purpose::Ik, &[]);
    let opts = IkOptions {
        max_attempts: 3,
        ..IkOptions::default()
    };
    let err = m.ik(&target, &opts, &mut rng, None).unwrap_err();
    let msg = err.to_string();
    match err {
        fitbench::robot::RobotError::IkFailed {
            position_error,
            attempts,
            ..
        } => {
            assert_eq!(attempts, 3);
            // The palm reaches at most 0.941 m from the pan axis origin at (0.2, -0.1): the
            // closest it can get to x = 3 is about 3 - 1.14 m.
            assert!(
                position_error > 1.8 && position_error < 1.9,
                "{position_error}"
            );
        }
        other => panic!("wrong error {other:?}"),
    }
    assert!(msg.contains("mm"), "{msg}");
}

#[test]
fn ik_all_gives_distinct_solutions_nearest_first() {
    let m = default_robot().unwrap();
    let q0 = [-0.3, 0.4, -1.0, -1.2, 0.5, -0.8, 0.2];
    let target = m.tip_pose(&q0);
    let mut rng = SeedTree::new(4).rng(Purpose::Ik, &[]);
    let start = [-0.25, 0.35, -1.1, -1.1, 0.4, -0.7, 0.3];
    let sols = m
        .ik_all(&target, &IkOptions::default(), &mut rng, Some(&start))
        .unwrap();
    assert!(sols.len() >= 3, "only {} solutions", sols.len());
    let d = |q: &[f64]| {
        q.iter()
            .zip(&start)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
    };
    for w in sols.windows(2) {
        assert!(d(&w[0].q) <= d(&w[1].q));
        assert!(
            w[0].q
                .iter()
                .zip(&w[1].q)
                .any(|(a, b)| (a - b).abs() > 0.05)
        );
    }
    for s in &sols {
        let t = m.tip_pose(&s.q);
        assert!((t.translation.vector - target.translation.vector).norm() < 1e-5);
    }
}

#[test]
fn config_for_part_pose_puts_the_part_there() {
    let m = default_robot().unwrap();
    let grasp = Isometry3::from_parts(
        Translation3::new(0.04, 0.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
    );
    let down = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    let part = Isometry3::from_parts(Translation3::new(0.6, -0.1, 0.1), down);
    let mut rng = SeedTree::new(2).rng(Purpose::Ik, &[]);
    let sol = m
        .config_for_part_pose(&part, &grasp, &IkOptions::default(), &mut rng, None)
        .unwrap();
    let held = m.tip_pose(&sol.q) * grasp;
    assert!((held.translation.vector - part.translation.vector).norm() < 1.1e-5);
    assert!(held.rotation.angle_to(&part.rotation) < 1.1e-4);
}

#[test]
fn default_g_is_the_mass_matrix_diagonal() {
    let m = default_robot().unwrap();
    let g = m.default_g();
    assert_eq!(g.len(), 7);
    // M_ii = e_i^T M e_i = twice the kinetic energy at qd = e_i: check against the energy
    // computed from finite-difference body velocities.
    let q = m.mid_config();
    let inertials = m.body_inertials();
    let mut frames0 = vec![Isometry3::identity(); 8];
    let mut frames1 = vec![Isometry3::identity(); 8];
    m.forward(&q, &mut frames0);
    let h = 1e-7;
    for i in 0..7 {
        let mut q1 = q.clone();
        q1[i] += h;
        m.forward(&q1, &mut frames1);
        let mut two_t = 0.0;
        for (b, inr) in inertials.iter().enumerate() {
            let c0 = frames0[b + 1] * inr.com;
            let c1 = frames1[b + 1] * inr.com;
            let v = (c1 - c0) / h;
            let w = (frames1[b + 1].rotation * frames0[b + 1].rotation.inverse()).scaled_axis() / h;
            let r = frames0[b + 1].rotation.to_rotation_matrix();
            let iw = r.matrix() * inr.inertia * r.matrix().transpose();
            two_t += inr.mass * v.norm_squared() + w.dot(&(iw * w));
        }
        assert!(
            (two_t - g[i]).abs() < 1e-5 * g[i],
            "joint {i}: {two_t} vs {}",
            g[i]
        );
    }
    // The shoulder moves the whole arm, the wrist roll only the hand.
    assert!(g[0] > g[6] && g[1] > g[5] && g[6] >= 1e-3);
    println!("default G = {g:?}");
}

/// A 20-joint chain with mixed axes, a prismatic joint and rotated origins: exercises the
/// long-chain path of `point_jacobian` and prismatic columns.
fn long_chain() -> RobotModel {
    let mut xml = String::from(r#"<robot name="long"><link name="l0"/>"#);
    for i in 0..20 {
        let (kind, axis) = match i % 4 {
            0 => ("revolute", "0 0 1"),
            1 => ("revolute", "0.6 0.8 0"),
            2 => ("prismatic", "1 0 0"),
            _ => ("continuous", "0 1 0"),
        };
        xml += &format!(
            r#"<joint name="j{i}" type="{kind}"><parent link="l{i}"/><child link="l{n}"/>
               <origin xyz="0.05 0.01 0.02" rpy="0.1 -0.2 0.3"/><axis xyz="{axis}"/>
               <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
               <link name="l{n}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"#,
            n = i + 1
        );
    }
    xml += "</robot>";
    RobotModel::from_urdf_str(&xml, "long", "l0", "l20", &|_| Err(String::new()))
        .unwrap()
        .0
}

#[test]
fn long_chain_jacobians_agree_and_match_finite_differences() {
    let m = long_chain();
    assert_eq!(m.dof(), 20);
    check_jacobian(&m, 13);
    let mut rng = SeedTree::new(8).rng(Purpose::Misc, &[]);
    let q = m.random_config(&mut rng);
    let pt = Point3::new(0.1, -0.2, 0.05);
    let mut j6 = OMatrix::<f64, U6, Dyn>::zeros(20);
    let mut j3 = OMatrix::<f64, U3, Dyn>::zeros(20);
    m.jacobian(&q, &pt, &mut j6);
    m.point_jacobian(&q, &pt, &mut j3);
    assert!((j6.fixed_rows::<3>(0) - &j3).norm() < 1e-12);
    // Prismatic columns: unit linear velocity along the axis, no angular velocity.
    for i in (2..20).step_by(4) {
        assert!((j6.fixed_rows::<3>(0).column(i).norm() - 1.0).abs() < 1e-12);
        assert!(j6.fixed_rows::<3>(3).column(i).norm() < 1e-15);
    }
}

#[test]
fn ik_is_deterministic_and_starts_from_start() {
    let m = default_robot().unwrap();
    let q0 = [-0.5, 0.3, -0.7, -1.4, 0.2, -0.9, 0.4];
    let target = m.tip_pose(&q0);
    // Already at the target: no iteration, first attempt, same joints.
    let mut rng = SeedTree::new(1).rng(Purpose::Ik, &[]);
    let sol = m
        .ik(&target, &IkOptions::default(), &mut rng, Some(&q0))
        .unwrap();
    assert_eq!((sol.attempts, sol.iterations), (1, 0));
    assert_eq!(sol.q, q0.to_vec());
    // Same seed, same bits.
    let far = Isometry3::from_parts(
        Translation3::new(0.6, -0.2, 0.1),
        UnitQuaternion::from_euler_angles(0.0, 1.5, 0.3),
    );
    let run = |seed| {
        let mut rng = SeedTree::new(seed).rng(Purpose::Ik, &[7]);
        m.ik(&far, &IkOptions::default(), &mut rng, None).unwrap().q
    };
    let a = run(3);
    let b = run(3);
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    // Bad options and a wrong start length are errors.
    let bad = IkOptions {
        max_step: 0.0,
        ..IkOptions::default()
    };
    assert!(m.ik(&far, &bad, &mut rng, None).is_err());
    assert!(
        m.ik(&far, &IkOptions::default(), &mut rng, Some(&[0.0; 3]))
            .is_err()
    );
}
