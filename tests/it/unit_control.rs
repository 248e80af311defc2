//! Exploration noise and the PD warm start.

use fitbench::control::*;
use fitbench::seed::SeedTree;
use fitbench::sim::StateLayout;

#[test]
fn noise_is_smooth_unit_std_and_seeded() {
    let tree = SeedTree::new(5);
    let a = Noise::draw(&tree, &[0, 1, 2], 100, 7, 2.0);
    let b = Noise::draw(&tree, &[0, 1, 2], 100, 7, 2.0);
    let c = Noise::draw(&tree, &[0, 1, 3], 100, 7, 2.0);
    assert!(
        a.data
            .iter()
            .zip(&b.data)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert_ne!(a.data, c.data);
    let raw = Noise::draw(&tree, &[0, 1, 2], 100, 7, 0.0);
    for j in 0..7 {
        let col: Vec<f64> = (0..100).map(|s| a.data[s * 7 + j]).collect();
        let m = col.iter().sum::<f64>() / 100.0;
        let v = col.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 100.0;
        assert!((v - 1.0).abs() < 1e-12, "unit std after rescale: {v}");
        // Lag-1 autocorrelation: a Gaussian filter of std 2 gives exp(-1/16) ~ 0.94 for
        // white input; white noise gives ~0.
        let ac = |c: &[f64]| {
            let m = c.iter().sum::<f64>() / c.len() as f64;
            let num: f64 = c.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
            num / c.iter().map(|x| (x - m).powi(2)).sum::<f64>()
        };
        let rawc: Vec<f64> = (0..100).map(|s| raw.data[s * 7 + j]).collect();
        assert!(ac(&col) > 0.8, "smoothed autocorrelation {}", ac(&col));
        assert!(ac(&rawc).abs() < 0.35, "raw autocorrelation {}", ac(&rawc));
    }
    assert_eq!(reflect(-1, 5), 0);
    assert_eq!(reflect(5, 5), 4);
    assert_eq!(reflect(-3, 5), 2);
}

#[test]
fn pd_warm_start_is_the_pd_law_and_noise_has_its_covariance() {
    let layout = StateLayout::new(2);
    let q_ref = vec![vec![0.5, -0.2]; 3];
    let qd_ref = vec![vec![0.1, 0.0]; 3];
    let g = [2.0, 0.5];
    let pol = pd_warm_start(&q_ref, &qd_ref, 50.0, 9.0, &g, layout, 4.0).unwrap();
    let mut x = vec![0.0; layout.dx()];
    x[0] = 0.1;
    x[1] = 0.3;
    x[2] = -0.4;
    x[3] = 0.2;
    x[layout.points()] = 7.0; // points must not matter
    let mut u = [0.0; 2];
    pol.act(1, &x, &[0.0, 0.0], &mut u);
    let want0 = 2.0 * (50.0 * (0.5 - 0.1) + 9.0 * (0.1 + 0.4));
    let want1 = 0.5 * (50.0 * (-0.2 - 0.3) + 9.0 * (0.0 - 0.2));
    assert!((u[0] - want0).abs() < 1e-12 && (u[1] - want1).abs() < 1e-12);
    let mut un = [0.0; 2];
    pol.act(1, &x, &[1.0, -0.5], &mut un);
    // Sigma = 4 I: L = 2 I.
    assert!((un[0] - u[0] - 2.0).abs() < 1e-12 && (un[1] - u[1] + 1.0).abs() < 1e-12);
    assert!((pol.inv_cov[0][(0, 0)] - 0.25).abs() < 1e-12);
    assert!(pd_warm_start(&q_ref, &qd_ref, 50.0, 9.0, &g[..1], layout, 4.0).is_err());
}

#[test]
fn damping_feedforward_adds_d_times_the_reference_velocity() {
    let layout = StateLayout::new(2);
    let q_ref = vec![vec![0.1, -0.2], vec![0.3, 0.0]];
    let qd_ref = vec![vec![1.0, -2.0], vec![0.5, 0.25]];
    let g = [2.0, 0.5];
    let d = [10.0, 0.1];
    let mut c = pd_warm_start(&q_ref, &qd_ref, 50.0, 9.0, &g, layout, 1.0).unwrap();
    add_damping_feedforward(&mut c, &qd_ref, &d).unwrap();
    let x = [
        0.05, -0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 0.0,
    ];
    let mut u = [0.0; 2];
    for t in 0..2 {
        c.act(t, &x, &[0.0, 0.0], &mut u);
        for i in 0..2 {
            let pd = g[i] * (50.0 * (q_ref[t][i] - x[i]) + 9.0 * (qd_ref[t][i] - x[2 + i]));
            let want = pd + d[i] * qd_ref[t][i];
            assert!(
                (u[i] - want).abs() < 1e-12,
                "t {t} joint {i}: {} vs {want}",
                u[i]
            );
        }
    }
    assert!(add_damping_feedforward(&mut c, &qd_ref, &d[..1]).is_err());
}
