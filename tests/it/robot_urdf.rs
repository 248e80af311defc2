//! URDF loading facts: the PR2's chain and meshes, merged inertia (parallel-axis theorem),
//! side branches, mesh scaling and resolution, and errors (never panics) for bad input.

use std::collections::BTreeMap;
use std::path::PathBuf;

use fitbench::robot::{
    DEFAULT_ROBOT_URDF, Geometry, JointKind, PackageResolver, RobotError, RobotModel, RobotWarning,
    default_robot, guess_chain,
};
use nalgebra::{Matrix3, Vector3};

fn no_files(f: &str) -> Result<Vec<u8>, String> {
    Err(format!("no file {f}"))
}

fn load(xml: &str, base: &str, tip: &str) -> Result<(RobotModel, Vec<RobotWarning>), RobotError> {
    RobotModel::from_urdf_str(xml, "test.urdf", base, tip, &no_files)
}

fn pr2_paths() -> Option<(PathBuf, PathBuf)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/example-robot-data");
    let urdf = root.join("robots/pr2_description/urdf/pr2.urdf");
    if urdf.exists() {
        Some((root, urdf))
    } else {
        println!("skipping: PR2 URDF not found at {}", urdf.display());
        None
    }
}

#[test]
fn pr2_right_arm_loads_with_meshes() {
    let Some((root, urdf)) = pr2_paths() else {
        return;
    };
    let mut packages = BTreeMap::new();
    packages.insert("example-robot-data".to_string(), root.clone());
    let (m, warnings) =
        RobotModel::from_urdf_file(&urdf, "torso_lift_link", "r_wrist_roll_link", &packages)
            .unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(m.dof(), 7);
    let names: Vec<&str> = m.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "r_shoulder_pan_joint",
            "r_shoulder_lift_joint",
            "r_upper_arm_roll_joint",
            "r_elbow_flex_joint",
            "r_forearm_roll_joint",
            "r_wrist_flex_joint",
            "r_wrist_roll_joint"
        ]
    );
    assert_eq!(m.joints[4].kind, JointKind::Continuous);
    assert_eq!(m.joints[0].effort, 30.0);
    assert_eq!(m.joints[5].effort, 10.0);
    assert_eq!(m.joints[0].damping, 10.0);
    assert!((m.joints[0].lower + 2.2853981634).abs() < 1e-12);
    // The upper arm (fixed to the roll link) is merged into body 3; the gripper into body 7.
    assert!(m.bodies[3].links.contains(&"r_upper_arm_link".to_string()));
    assert!(
        m.bodies[7]
            .links
            .contains(&"r_gripper_l_finger_tip_link".to_string())
    );
    // Mass is conserved: every link below torso_lift_link lands in exactly one body.
    let robot = urdf_rs::read_file(&urdf).unwrap();
    let mut below = vec!["torso_lift_link".to_string()];
    let mut i = 0;
    while i < below.len() {
        let p = below[i].clone();
        for j in &robot.joints {
            if j.parent.link == p {
                below.push(j.child.link.clone());
            }
        }
        i += 1;
    }
    let expected: f64 = robot
        .links
        .iter()
        .filter(|l| below.contains(&l.name))
        .map(|l| l.inertial.mass.value)
        .sum();
    let got: f64 = m
        .bodies
        .iter()
        .filter_map(|b| b.inertial.map(|i| i.mass))
        .sum();
    assert!((got - expected).abs() < 1e-9, "{got} vs {expected}");
    // Body 3's mass: roll link dummy 0.1 + upper arm 6.01769.
    assert!((m.bodies[3].inertial.unwrap().mass - 6.11769).abs() < 1e-9);
    // STL meshes resolved through package://example-robot-data.
    let meshes: Vec<_> = m.bodies[1..]
        .iter()
        .flat_map(|b| &b.collisions)
        .filter_map(|c| match &c.geometry {
            Geometry::Mesh(mesh) => Some(mesh.clone()),
            _ => None,
        })
        .collect();
    assert!(meshes.len() >= 7, "{} meshes", meshes.len());
    for mesh in &meshes {
        assert!(!mesh.triangles.is_empty());
        // PR2 meshes are in metres: every arm part fits in a 0.6 m box.
        for v in &mesh.vertices {
            assert!(v.coords.amax() < 0.6, "{}: {v}", mesh.source);
        }
    }
    // The PR2's forearm roll, elbow and wrist flex origins: 0.4 m upper arm, 0.321 m forearm.
    assert!((m.joints[3].origin.translation.vector - Vector3::new(0.4, 0.0, 0.0)).norm() < 1e-12);
    assert!((m.joints[5].origin.translation.vector - Vector3::new(0.321, 0.0, 0.0)).norm() < 1e-12);
}

#[test]
fn pr2_meshes_missing_give_warnings_not_errors() {
    let Some((_, urdf)) = pr2_paths() else { return };
    let xml = std::fs::read_to_string(&urdf).unwrap();
    let (m, warnings) = RobotModel::from_urdf_str(
        &xml,
        "pr2.urdf",
        "torso_lift_link",
        "r_wrist_roll_link",
        &no_files,
    )
    .unwrap();
    assert_eq!(m.dof(), 7);
    assert!(!warnings.is_empty());
    assert!(
        warnings
            .iter()
            .all(|w| matches!(w, RobotWarning::MissingMesh { file, .. } if file.ends_with(".stl")))
    );
    assert!(
        m.bodies
            .iter()
            .flat_map(|b| &b.collisions)
            .all(|c| !matches!(c.geometry, Geometry::Mesh(_)))
    );
}

#[test]
fn default_arm_structure() {
    let m = default_robot().unwrap();
    assert_eq!(m.dof(), 7);
    assert_eq!(m.bodies.len(), 8);
    assert_eq!(
        m.disabled_collisions,
        (0..7).map(|i| (i, i + 1)).collect::<Vec<_>>()
    );
    // The palm is 0.12 m along x from the wrist roll body.
    assert!((m.tip_offset.translation.vector - Vector3::new(0.12, 0.0, 0.0)).norm() < 1e-12);
    for (i, b) in m.bodies.iter().enumerate().skip(1) {
        let inr = b.inertial.unwrap();
        assert!(inr.mass >= 0.1, "body {i}");
        let eig = inr.inertia.symmetric_eigenvalues();
        assert!(eig.min() > 0.0);
        // Triangle inequality of principal moments: a physical rigid body.
        let (a, bb, c) = (eig[0], eig[1], eig[2]);
        assert!(a + bb >= c - 1e-12 && a + c >= bb - 1e-12 && bb + c >= a - 1e-12);
        if i >= 6 {
            assert!(eig.min() >= 1e-3, "wrist body {i} moment {}", eig.min());
        }
        assert!(!b.collisions.is_empty() || b.links.iter().all(|l| l.ends_with("roll_link")));
    }
    // The shoulder pan joint is 0.45 m above the table.
    assert!((m.joints[0].origin.translation.z - 0.45).abs() < 1e-12);
    assert_eq!(
        guess_chain(DEFAULT_ROBOT_URDF).unwrap(),
        ("base".to_string(), "palm".to_string())
    );
}

const MERGE: &str = r#"<robot name="merge">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="5" velocity="1"/>
  </joint>
  <link name="a">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>
  </link>
  <joint name="fix" type="fixed">
    <parent link="a"/><child link="b"/><origin xyz="0 0 0.5" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="b">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>
  </link>
  <joint name="finger" type="prismatic">
    <parent link="b"/><child link="f"/><origin xyz="0.2 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.1" effort="5" velocity="1"/>
    <mimic joint="j1"/>
  </joint>
  <link name="f">
    <inertial><mass value="2"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <collision><geometry><sphere radius="0.01"/></geometry></collision>
  </link>
</robot>"#;

#[test]
fn fixed_links_and_side_branches_merge_with_parallel_axis_inertia() {
    let (m, _) = load(MERGE, "base", "b").unwrap();
    assert_eq!(m.dof(), 1);
    let inr = m.bodies[1].inertial.unwrap();
    assert!((inr.mass - 4.0).abs() < 1e-12);
    // b rotated 90 deg about z sits at z = 0.5 (y of b along -x of a); f at b's x = 0.2, i.e.
    // (0, 0.2, 0.5) in a's frame. Centre of mass = (1*0 + 1*(0,0,.5) + 2*(0,.2,.5)) / 4.
    let c = Vector3::new(0.0, 0.1, 0.375);
    assert!((inr.com.coords - c).norm() < 1e-12, "{}", inr.com);
    // Inertia about the centre: own (a: diag(.01,.02,.03); b rotated: diag(.02,.01,.03)) plus
    // sum m (|d|^2 I - d d^T).
    let pts = [
        (1.0, Vector3::new(0.0, 0.0, 0.0)),
        (1.0, Vector3::new(0.0, 0.0, 0.5)),
        (2.0, Vector3::new(0.0, 0.2, 0.5)),
    ];
    let mut expected = Matrix3::from_diagonal(&Vector3::new(0.03, 0.03, 0.06));
    for (mass, p) in pts {
        let d = p - c;
        expected += mass * (Matrix3::identity() * d.norm_squared() - d * d.transpose());
    }
    assert!(
        (inr.inertia - expected).norm() < 1e-12,
        "{}\n{}",
        inr.inertia,
        expected
    );
    // The finger's collision sphere is carried into the body at (0, 0.2, 0.5).
    let col = &m.bodies[1].collisions[0];
    assert_eq!(col.link, "f");
    assert!((col.origin.translation.vector - Vector3::new(0.0, 0.2, 0.5)).norm() < 1e-12);
    // Tip offset: the fixed joint to b.
    assert!((m.tip_offset.translation.vector - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-12);
}

#[test]
fn errors_name_the_problem() {
    // Mimic joint in the chain.
    let e = load(MERGE, "base", "f").unwrap_err();
    assert!(
        matches!(&e, RobotError::MimicInChain { joint, .. } if joint == "finger"),
        "{e}"
    );
    // Zero DoF.
    let e = load(MERGE, "a", "b").unwrap_err();
    assert!(matches!(e, RobotError::ZeroDof { .. }), "{e}");
    // Tip upstream of base.
    let e = load(DEFAULT_ROBOT_URDF, "palm", "base").unwrap_err();
    assert!(
        matches!(&e, RobotError::TipNotDownstream { tip_ancestors, .. } if tip_ancestors.is_empty()),
        "{e}"
    );
    let e = load(DEFAULT_ROBOT_URDF, "elbow_flex_link", "shoulder_lift_link").unwrap_err();
    assert!(e.to_string().contains("base"), "{e}");
    // Wrong link name lists close candidates.
    let e = load(DEFAULT_ROBOT_URDF, "base", "palmm").unwrap_err();
    match &e {
        RobotError::UnknownLink {
            role, candidates, ..
        } => {
            assert_eq!(*role, "tip");
            assert_eq!(candidates[0], "palm");
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("palm"));
    let e = load(DEFAULT_ROBOT_URDF, "wrist", "palm").unwrap_err();
    assert!(
        matches!(&e, RobotError::UnknownLink { candidates, .. } if candidates.iter().any(|c| c == "wrist_flex_link")),
        "{e}"
    );
    // A moving link without mass.
    let no_mass = MERGE.replace(
        r#"<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>"#,
        "",
    )
    .replace(r#"<mass value="2"/>"#, r#"<mass value="0"/>"#);
    let e = load(&no_mass, "base", "b").unwrap_err();
    assert!(
        matches!(&e, RobotError::NoInertial { joint, .. } if joint == "j1"),
        "{e}"
    );
    // Not a tree: a link with two parents.
    let two_parents = MERGE.replace(
        "</robot>",
        r#"<joint name="loop" type="fixed"><parent link="base"/><child link="b"/></joint></robot>"#,
    );
    let e = load(&two_parents, "base", "b").unwrap_err();
    assert!(matches!(e, RobotError::NotSerial { .. }), "{e}");
    // Bad limits.
    let bad = MERGE.replace(r#"lower="-1" upper="1""#, r#"lower="1" upper="-1""#);
    let e = load(&bad, "base", "b").unwrap_err();
    assert!(
        matches!(&e, RobotError::BadJoint { joint, .. } if joint == "j1"),
        "{e}"
    );
}

#[test]
fn garbage_and_truncated_urdfs_are_errors_not_panics() {
    let inputs = [
        "".to_string(),
        "not xml at all".to_string(),
        "<robot name=\"x\"><link name=\"a\"/><joint".to_string(),
        "\u{0}\u{1}\u{2}<<<>>>".to_string(),
        "<robot><link/></robot>".to_string(),
    ];
    for s in inputs.iter().cloned().chain(
        // Every prefix cut of the default arm at 97 points.
        (1..97).map(|k| DEFAULT_ROBOT_URDF[..DEFAULT_ROBOT_URDF.len() * k / 97].to_string()),
    ) {
        let r = load(&s, "base", "palm");
        assert!(r.is_err(), "accepted: {s:.80}");
        assert!(!r.unwrap_err().to_string().is_empty());
        let _ = guess_chain(&s);
    }
    let e = load("not xml at all", "base", "palm").unwrap_err();
    assert!(matches!(e, RobotError::Xml { .. }));
    assert!(e.to_string().starts_with("test.urdf"));
}

#[test]
fn meshes_are_resolved_scaled_or_warned() {
    let dir = tempfile::tempdir().unwrap();
    let tri = stl_io::Triangle {
        normal: stl_io::Normal::new([0.0, 0.0, 1.0]),
        vertices: [
            stl_io::Vertex::new([0.0, 0.0, 0.0]),
            stl_io::Vertex::new([1.0, 0.0, 0.0]),
            stl_io::Vertex::new([0.0, 1.0, 0.0]),
        ],
    };
    let mut f = std::fs::File::create(dir.path().join("tri.stl")).unwrap();
    stl_io::write_stl(&mut f, [tri].iter()).unwrap();
    drop(f);
    std::fs::create_dir(dir.path().join("pkg")).unwrap();
    std::fs::copy(dir.path().join("tri.stl"), dir.path().join("pkg/tri.stl")).unwrap();
    let xml = MERGE
        .replace(
            r#"<collision><geometry><sphere radius="0.01"/></geometry></collision>"#,
            r#"<collision><geometry><mesh filename="tri.stl" scale="0.001 0.002 0.003"/></geometry></collision>
               <collision><geometry><mesh filename="package://mine/tri.stl"/></geometry></collision>
               <collision><geometry><mesh filename="package://other/tri.stl"/></geometry></collision>
               <collision><geometry><mesh filename="missing.stl"/></geometry></collision>
               <collision><geometry><mesh filename="tri.dae"/></geometry></collision>"#,
        );
    let mut packages = BTreeMap::new();
    packages.insert("mine".to_string(), dir.path().join("pkg"));
    let resolver = PackageResolver {
        urdf_dir: Some(dir.path().to_path_buf()),
        packages,
    };
    let (m, warnings) =
        RobotModel::from_urdf_str(&xml, "t.urdf", "base", "b", &|f| resolver.read(f)).unwrap();
    let meshes: Vec<_> = m.bodies[1]
        .collisions
        .iter()
        .filter_map(|c| match &c.geometry {
            Geometry::Mesh(mesh) => Some(mesh.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(meshes.len(), 2);
    let xs: Vec<f64> = meshes[0].vertices.iter().map(|v| v.x).collect();
    let ys: Vec<f64> = meshes[0].vertices.iter().map(|v| v.y).collect();
    assert!((xs.iter().cloned().fold(0.0, f64::max) - 0.001).abs() < 1e-9);
    assert!((ys.iter().cloned().fold(0.0, f64::max) - 0.002).abs() < 1e-9);
    assert!((meshes[1].vertices.iter().map(|v| v.x).fold(0.0, f64::max) - 1.0).abs() < 1e-9);
    assert_eq!(warnings.len(), 3, "{warnings:?}");
    let text: Vec<String> = warnings.iter().map(|w| w.to_string()).collect();
    assert!(
        text[0].contains("package 'other' is not mapped") && text[0].contains("mine"),
        "{}",
        text[0]
    );
    assert!(text[1].contains("missing.stl"), "{}", text[1]);
    assert!(text[2].contains("only STL"), "{}", text[2]);
    for w in &warnings {
        assert!(matches!(w, RobotWarning::MissingMesh { link, .. } if link == "f"));
    }
}

#[test]
fn guess_chain_finds_the_unique_longest_chain_or_lists_candidates() {
    assert_eq!(
        guess_chain(MERGE).unwrap(),
        ("base".to_string(), "b".to_string())
    );
    if let Some((_, urdf)) = pr2_paths() {
        let xml = std::fs::read_to_string(urdf).unwrap();
        match guess_chain(&xml).unwrap_err() {
            RobotError::AmbiguousChain { candidates, .. } => {
                assert!(candidates.len() >= 2, "{candidates:?}");
                println!("PR2 tip candidates: {candidates:?}");
            }
            other => panic!("{other:?}"),
        }
    }
    let two_roots = r#"<robot name="r"><link name="a"/><link name="b"/></robot>"#;
    assert!(matches!(
        guess_chain(two_roots),
        Err(RobotError::AmbiguousChain { .. })
    ));
}
