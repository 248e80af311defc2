//! Kinematics hot paths of the default arm: forward kinematics, Jacobians and IK, with a naive
//! 4x4-matrix forward kinematics measured in the same run as the baseline to quote ratios to.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fitbench::robot::{IkOptions, JointKind, RobotModel, default_robot};
use fitbench::seed::{Purpose, SeedTree};
use nalgebra::{Dyn, Isometry3, Matrix4, OMatrix, Point3, Rotation3, U3, U6};

/// Forward kinematics the textbook way: one homogeneous 4x4 product per joint, the rotation
/// built from axis-angle as a matrix.
fn fk_matrix4(m: &RobotModel, q: &[f64]) -> Matrix4<f64> {
    let mut t = Matrix4::<f64>::identity();
    for (j, &qi) in m.joints.iter().zip(q) {
        let motion = match j.kind {
            JointKind::Prismatic => Matrix4::new_translation(&(j.axis.into_inner() * qi)),
            _ => Rotation3::from_axis_angle(&j.axis, qi).to_homogeneous(),
        };
        t = t * j.origin.to_homogeneous() * motion;
    }
    t * m.tip_offset.to_homogeneous()
}

fn bench(c: &mut Criterion) {
    let m = default_robot().expect("default robot");
    let n = m.dof();
    let tree = SeedTree::new(42);
    let mut rng = tree.rng(Purpose::Misc, &[0]);
    let qs: Vec<Vec<f64>> = (0..64).map(|_| m.random_config(&mut rng)).collect();
    let targets: Vec<Isometry3<f64>> = qs.iter().map(|q| m.tip_pose(q)).collect();
    let point = Point3::new(0.05, 0.0, 0.0);

    let mut k = 0usize;
    c.bench_function("fk_matrix4_baseline", |b| {
        b.iter(|| {
            k = (k + 1) & 63;
            black_box(fk_matrix4(&m, black_box(&qs[k])))
        })
    });
    let mut frames = vec![Isometry3::identity(); n + 1];
    c.bench_function("forward_all_frames", |b| {
        b.iter(|| {
            k = (k + 1) & 63;
            m.forward(black_box(&qs[k]), &mut frames);
            black_box(&frames);
        })
    });
    c.bench_function("tip_pose", |b| {
        b.iter(|| {
            k = (k + 1) & 63;
            black_box(m.tip_pose(black_box(&qs[k])))
        })
    });
    let mut j6 = OMatrix::<f64, U6, Dyn>::zeros(n);
    c.bench_function("jacobian_6xn", |b| {
        b.iter(|| {
            k = (k + 1) & 63;
            black_box(m.jacobian(black_box(&qs[k]), &point, &mut j6));
        })
    });
    let mut j3 = OMatrix::<f64, U3, Dyn>::zeros(n);
    c.bench_function("point_jacobian_3xn", |b| {
        b.iter(|| {
            k = (k + 1) & 63;
            black_box(m.point_jacobian(black_box(&qs[k]), &point, &mut j3));
        })
    });
    let opts = IkOptions::default();
    let mut ik_rng = tree.rng(Purpose::Ik, &[0]);
    c.bench_function("ik_random_reachable_pose", |b| {
        b.iter(|| {
            k = (k + 1) & 63;
            black_box(m.ik(&targets[k], &opts, &mut ik_rng, None).ok())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
