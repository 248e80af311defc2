//! Shared fixtures of the simulation tests.
#![allow(dead_code)]

use fitbench::robot::{Body, CollisionGeom, Geometry, Inertial, Joint, JointKind, RobotModel};
use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};

/// A hand-built 7-DoF arm (PR2-like proportions: shoulder at 0.45 m, 0.4 m upper arm, 0.32 m
/// forearm, light wrist), independent of the URDF loader.
pub fn test_arm() -> RobotModel {
    let axes = [
        Vector3::z(),
        Vector3::y(),
        Vector3::x(),
        Vector3::y(),
        Vector3::x(),
        Vector3::y(),
        Vector3::x(),
    ];
    let offsets = [
        Vector3::new(0.2, -0.1, 0.45),
        Vector3::new(0.1, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.4, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.32, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.0),
    ];
    let masses = [10.0, 8.0, 3.0, 2.0, 1.0, 0.6, 0.4];
    let mut joints = Vec::new();
    let mut bodies = vec![Body {
        name: "base".into(),
        links: vec!["base".into()],
        inertial: None,
        collisions: vec![],
    }];
    for i in 0..7 {
        joints.push(Joint {
            name: format!("j{i}"),
            kind: JointKind::Revolute,
            origin: Isometry3::translation(offsets[i].x, offsets[i].y, offsets[i].z),
            axis: Unit::new_normalize(axes[i]),
            lower: -3.0,
            upper: 3.0,
            effort: 50.0,
            velocity: 3.0,
            damping: 0.0,
            friction: 0.0,
        });
        let len = offsets.get(i + 1).map(|o| o.x).unwrap_or(0.05).max(0.05);
        let m = masses[i];
        let ii = m * len * len / 12.0 + 1e-3;
        bodies.push(Body {
            name: format!("l{i}"),
            links: vec![format!("l{i}")],
            inertial: Some(Inertial {
                mass: m,
                com: Point3::new(len / 2.0, 0.01, -0.005),
                inertia: Matrix3::new(2e-3, 1e-4, 0.0, 1e-4, ii, 0.0, 0.0, 0.0, ii + 5e-4),
            }),
            collisions: vec![CollisionGeom {
                link: format!("l{i}"),
                origin: Isometry3::translation(len / 2.0, 0.0, 0.0),
                geometry: Geometry::Box {
                    half_extents: Vector3::new(len / 2.0 - 0.01, 0.03, 0.03),
                },
            }],
        });
    }
    RobotModel {
        name: "test_arm".into(),
        base_link: "base".into(),
        tip_link: "l6".into(),
        joints,
        bodies,
        tip_offset: Isometry3::translation(0.06, 0.0, 0.0),
        disabled_collisions: vec![],
    }
}
