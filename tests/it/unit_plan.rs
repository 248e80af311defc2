//! Path resampling and time-parametrisation.

use fitbench::plan::{
    Trajectory, at_arclength, cumulative, dist, equal_arclength_points, simplify,
};

fn l_path() -> Vec<Vec<f64>> {
    vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 2.0]]
}

#[test]
fn arclength_points_are_equally_spaced_on_the_path() {
    let p = l_path();
    let pts = equal_arclength_points(&p, 7);
    assert_eq!(pts.len(), 7);
    assert_eq!(pts[0], p[0]);
    assert_eq!(pts[6], p[2]);
    // Total length 3, six intervals of 0.5 along the path.
    let cum = cumulative(&p);
    let mut buf = [0.0; 2];
    for (k, q) in pts.iter().enumerate() {
        let s = k as f64 * 0.5;
        at_arclength(&p, &cum, s, &mut buf);
        assert!(dist(&buf, q) < 1e-15, "{k}");
    }
    assert_eq!(pts[2], vec![1.0, 0.0]);
}

#[test]
fn trajectory_respects_velocity_and_acceleration_limits() {
    let p = l_path();
    let vel = [0.5, 0.8];
    let t = Trajectory::new(&p, &vel, 2.0);
    // Segment 1 moves joint 0 only (limit 0.5), segment 2 joint 1 only (limit 0.8): the
    // global path speed is 0.5.
    assert!((t.v_max - 0.5).abs() < 1e-15);
    // Trapezoid: 0.25 s ramps, cruise over 3 - 2 * 0.0625 rad.
    assert!((t.duration - (0.5 + (3.0 - 0.125) / 0.5)).abs() < 1e-12);
    let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
    let (mut q2, mut qd2) = ([0.0; 2], [0.0; 2]);
    let h = 1e-6;
    let mut tt = 0.0;
    while tt < t.duration - h {
        t.sample(tt, &mut q, &mut qd);
        for i in 0..2 {
            assert!(
                qd[i].abs() <= vel[i] + 1e-12,
                "joint {i} at {tt}: {}",
                qd[i]
            );
        }
        // qd is the derivative of q (away from the corner).
        t.sample(tt + h, &mut q2, &mut qd2);
        if (q[0] - 1.0).abs() > 1e-3 {
            for i in 0..2 {
                assert!(((q2[i] - q[i]) / h - qd[i]).abs() < 1e-4, "{tt}");
            }
        }
        tt += 0.01;
    }
    t.sample(t.duration, &mut q, &mut qd);
    assert_eq!(q, [1.0, 2.0]);
    assert_eq!(qd, [0.0, 0.0]);
}

#[test]
fn simplify_drops_collinear_points() {
    let mut p = vec![vec![0.0], vec![0.5], vec![0.5], vec![1.0]];
    simplify(&mut p, 1e-12);
    assert_eq!(p, vec![vec![0.0], vec![1.0]]);
}
