//! Cost derivatives against finite differences; the quadratic model against the cost.
#![allow(clippy::needless_range_loop, clippy::field_reassign_with_default)]

use fitbench::gps::{
    Cost, CostConfig, CostDerivatives, PointTermConfig, Ramp, Samples, quadratise,
};
use fitbench::seed::{Purpose, SeedTree};
use fitbench::sim::StateLayout;
use rand_distr::{Distribution, StandardNormal};

fn randn(rng: &mut fitbench::seed::Rng, n: usize, s: f64) -> Vec<f64> {
    (0..n)
        .map(|_| s * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng))
        .collect()
}

fn configs() -> Vec<CostConfig> {
    let mut paper = CostConfig::default();
    paper.point_terms = vec![PointTermConfig {
        l1: 2.0,
        l2: 2.0,
        ramp: Ramp::Constant,
        final_multiplier: 1.0,
    }];
    paper.point_weights = (0..9).map(|i| 0.5 + 0.1 * i as f64).collect();
    paper.final_velocity_weight = 0.3;
    vec![CostConfig::default(), paper]
}

/// Gradient and Hessian of every cost agree with central differences of the value (and of the
/// analytic gradient), at steps with every ramp value, for the standard and motion-plan costs.
#[test]
fn cost_derivatives_match_finite_differences() {
    let lay = StateLayout::new(7);
    let horizon = 20;
    let mut rng = SeedTree::new(11).rng(Purpose::Misc, &[1]);
    for cfg in configs() {
        let goal = randn(&mut rng, 9, 0.1);
        let refs = randn(&mut rng, 9 * horizon, 0.1);
        let costs = [
            Cost::standard(lay, &cfg, &goal, horizon).unwrap(),
            Cost::motion_plan(lay, &cfg, &refs, horizon).unwrap(),
        ];
        for cost in &costs {
            for &t in &[0, 7, horizon - 1] {
                for scale in [1e-3, 0.05, 0.3] {
                    // Points near (scale 1e-3: inside the log's convex core) and far from target.
                    let mut x = randn(&mut rng, lay.dx(), 0.5);
                    for i in 0..9 {
                        x[lay.points() + i] =
                            cost.target(t)[i] + scale * randn(&mut rng, 1, 1.0)[0];
                    }
                    let u = randn(&mut rng, lay.du(), 3.0);
                    let mut d = CostDerivatives::new(&lay);
                    let l = cost.derivatives(t, &x, &u, &mut d);
                    assert!((l - cost.value(t, &x, &u)).abs() < 1e-12);
                    let h = 1e-6 * scale.max(1e-2);
                    let mut dd = CostDerivatives::new(&lay);
                    for i in 0..lay.dx() {
                        let (mut xp, mut xm) = (x.clone(), x.clone());
                        xp[i] += h;
                        xm[i] -= h;
                        let g = (cost.value(t, &xp, &u) - cost.value(t, &xm, &u)) / (2.0 * h);
                        let tol = 1e-6 * (1.0 + g.abs());
                        assert!(
                            (g - d.lx[i]).abs() < tol,
                            "lx[{i}] t={t} s={scale}: fd {g} vs {}",
                            d.lx[i]
                        );
                        // Hessian column i from differences of the analytic gradient.
                        cost.derivatives(t, &xp, &u, &mut dd);
                        let gp = dd.lx.clone();
                        let gup = dd.lu.clone();
                        cost.derivatives(t, &xm, &u, &mut dd);
                        for j in 0..lay.dx() {
                            let hfd = (gp[j] - dd.lx[j]) / (2.0 * h);
                            let tol = 1e-4 * (1.0 + hfd.abs());
                            assert!(
                                (hfd - d.lxx[(j, i)]).abs() < tol,
                                "lxx[{j},{i}] t={t} s={scale}: fd {hfd} vs {}",
                                d.lxx[(j, i)]
                            );
                        }
                        for j in 0..lay.du() {
                            let hfd = (gup[j] - dd.lu[j]) / (2.0 * h);
                            assert!((hfd - d.lux[(j, i)]).abs() < 1e-6);
                        }
                    }
                    for i in 0..lay.du() {
                        let (mut up, mut um) = (u.clone(), u.clone());
                        up[i] += 1e-5;
                        um[i] -= 1e-5;
                        let g = (cost.value(t, &x, &up) - cost.value(t, &x, &um)) / 2e-5;
                        assert!((g - d.lu[i]).abs() < 1e-7 * (1.0 + g.abs()));
                        cost.derivatives(t, &x, &up, &mut dd);
                        let gp = dd.lu.clone();
                        cost.derivatives(t, &x, &um, &mut dd);
                        for j in 0..lay.du() {
                            let hfd = (gp[j] - dd.lu[j]) / 2e-5;
                            assert!((hfd - d.luu[(j, i)]).abs() < 1e-6);
                        }
                    }
                }
            }
        }
    }
}

/// The exact log/l2 Hessian is indefinite far from the target (the log is concave there)
/// and positive definite close to it.
#[test]
fn log_term_hessian_is_exact_not_convexified() {
    let lay = StateLayout::new(7);
    let mut cfg = CostConfig::default();
    cfg.point_terms = vec![PointTermConfig {
        l1: 1.0,
        l2: 0.0,
        ramp: Ramp::Constant,
        final_multiplier: 1.0,
    }];
    let cost = Cost::standard(lay, &cfg, &[0.0; 9], 5).unwrap();
    let mut x = vec![0.0; lay.dx()];
    x[lay.points()] = 0.1; // |d|^2 = 0.01 >> alpha = 1e-5
    let mut d = CostDerivatives::new(&lay);
    cost.derivatives(0, &x, &[0.0; 7], &mut d);
    // Along d: l = 0.5 log(alpha + r^2) has second derivative (alpha - r^2)/(alpha + r^2)^2 < 0.
    let (a, r2) = (1e-5, 0.01);
    let want = (a - r2) / ((a + r2) * (a + r2));
    assert!((d.lxx[(lay.points(), lay.points())] - want).abs() < 1e-9 * want.abs());
    x[lay.points()] = 1e-4; // r^2 = 1e-8 << alpha: convex
    cost.derivatives(0, &x, &[0.0; 7], &mut d);
    assert!(d.lxx[(lay.points(), lay.points())] > 0.0);
}

#[test]
fn ramps_match_the_reference() {
    let m = Ramp::Linear.multipliers(4, 10.0);
    assert_eq!(m, vec![0.25, 0.5, 0.75, 10.0]);
    assert_eq!(Ramp::Quadratic.multipliers(2, 1.0), vec![0.25, 1.0]);
    assert_eq!(Ramp::FinalOnly.multipliers(3, 10.0), vec![0.0, 0.0, 10.0]);
    assert_eq!(Ramp::Constant.multipliers(2, 3.0), vec![1.0, 3.0]);
}

/// With one sample the quadratic model is the second-order Taylor expansion: exact value at
/// the sample, error O(delta^3) nearby; with several samples C, c, cc are the averages.
#[test]
fn quadratic_model_is_the_taylor_expansion_averaged() {
    let lay = StateLayout::new(7);
    let horizon = 6;
    let cfg = CostConfig::default();
    let mut rng = SeedTree::new(5).rng(Purpose::Misc, &[2]);
    let goal = randn(&mut rng, 9, 0.05);
    let cost = Cost::standard(lay, &cfg, &goal, horizon).unwrap();
    let n = 3;
    let x = randn(&mut rng, n * horizon * lay.dx(), 0.05);
    let u = randn(&mut rng, n * horizon * lay.du(), 1.0);
    let all = Samples::new(n, horizon, lay.dx(), lay.du(), x.clone(), u.clone()).unwrap();
    let q_all = quadratise(&cost, &all).unwrap();
    let mut sum_cc = vec![0.0; horizon];
    for s in 0..n {
        let one = Samples::new(
            1,
            horizon,
            lay.dx(),
            lay.du(),
            x[s * horizon * lay.dx()..(s + 1) * horizon * lay.dx()].to_vec(),
            u[s * horizon * lay.du()..(s + 1) * horizon * lay.du()].to_vec(),
        )
        .unwrap();
        let q = quadratise(&cost, &one).unwrap();
        for t in 0..horizon {
            sum_cc[t] += q.cc[t] / n as f64;
            let mut y = nalgebra::DVector::zeros(lay.dx() + lay.du());
            y.rows_mut(0, lay.dx()).copy_from_slice(one.x(0, t));
            y.rows_mut(lay.dx(), lay.du()).copy_from_slice(one.u(0, t));
            let model = |y: &nalgebra::DVector<f64>| {
                0.5 * y.dot(&(&q.c_mat[t] * y)) + y.dot(&q.c_vec[t]) + q.cc[t]
            };
            let l0 = cost.value(t, one.x(0, t), one.u(0, t));
            assert!((model(&y) - l0).abs() < 1e-9 * (1.0 + l0.abs()));
            let dir = nalgebra::DVector::from_vec(randn(&mut rng, lay.dx() + lay.du(), 1.0));
            let mut errs = vec![];
            for eps in [1e-3, 5e-4] {
                let yp = &y + &dir * eps;
                let lp = cost.value(t, &yp.as_slice()[..lay.dx()], &yp.as_slice()[lay.dx()..]);
                errs.push((model(&yp) - lp).abs());
            }
            // Third-order error: halving the step divides it by ~8 (allow 4, or both negligible).
            assert!(errs[1] < errs[0] / 4.0 || errs[0] < 1e-10, "t={t} {errs:?}");
        }
    }
    for t in 0..horizon {
        assert!((q_all.cc[t] - sum_cc[t]).abs() < 1e-9 * (1.0 + sum_cc[t].abs()));
    }
    let total: f64 = (0..n)
        .map(|s| {
            (0..horizon)
                .map(|t| cost.value(t, all.x(s, t), all.u(s, t)))
                .sum::<f64>()
        })
        .sum();
    assert!((q_all.mean_cost() - total / n as f64).abs() < 1e-9);
}

#[test]
fn bad_inputs_are_errors() {
    let lay = StateLayout::new(7);
    let cfg = CostConfig::default();
    assert!(Cost::standard(lay, &cfg, &[0.0; 8], 10).is_err());
    assert!(Cost::motion_plan(lay, &cfg, &[0.0; 9], 10).is_err());
    assert!(Cost::standard(lay, &cfg, &[f64::NAN; 9], 10).is_err());
    assert!(Samples::new(2, 3, 4, 1, vec![0.0; 23], vec![0.0; 6]).is_err());
    let mut x = vec![0.0; 24];
    x[13] = f64::INFINITY;
    let e = Samples::new(2, 3, 4, 1, x, vec![0.0; 6]).unwrap_err();
    assert!(
        matches!(
            e,
            fitbench::gps::GpsError::NonFinite {
                sample: 1,
                t: 0,
                index: 1,
                ..
            }
        ),
        "{e:?}"
    );
}
