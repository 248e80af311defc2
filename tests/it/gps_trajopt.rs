//! Trajectory optimisation against known answers: the batch optimum of a linear-quadratic
//! problem, the KL bound, Monte-Carlo expectations, and the indefinite-cost safeguards.
#![allow(clippy::needless_range_loop, clippy::field_reassign_with_default)]

use fitbench::control::LinearGaussian;
use fitbench::gps::traj_opt::{forward_pass, kl_divergence, lqr_backward};
use fitbench::gps::{
    GpsConfig, GpsError, LinearDynamics, QuadCost, TrajOptWorkspace, estimate_cost, is_finite,
    optimise, step_mult_update, zero_controller,
};
use fitbench::seed::{Purpose, SeedTree};
use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};

const DX: usize = 4;
const DU: usize = 2;
const T: usize = 12;

fn n01(rng: &mut fitbench::seed::Rng) -> f64 {
    <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
}

fn randm(rng: &mut fitbench::seed::Rng, r: usize, c: usize, s: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| s * n01(rng))
}

/// A random linear system with noise and a random convex quadratic cost.
fn problem(seed: u64) -> (LinearDynamics, QuadCost) {
    let mut rng = SeedTree::new(seed).rng(Purpose::Misc, &[0]);
    let n = DX + DU;
    let mut f_mat = vec![];
    let mut f_vec = vec![];
    let mut cov = vec![];
    for _ in 0..T - 1 {
        let mut f = randm(&mut rng, DX, n, 0.2);
        for i in 0..DX {
            f[(i, i)] += 1.0;
        }
        f_mat.push(f);
        f_vec.push(randm(&mut rng, DX, 1, 0.1).column(0).into_owned());
        let l = randm(&mut rng, DX, DX, 0.05);
        cov.push(&l * l.transpose() + DMatrix::identity(DX, DX) * 1e-3);
    }
    let l0 = randm(&mut rng, DX, DX, 0.1);
    let dynamics = LinearDynamics {
        dx: DX,
        du: DU,
        f_mat,
        f_vec,
        cov,
        x0_mean: randm(&mut rng, DX, 1, 1.0).column(0).into_owned(),
        x0_cov: &l0 * l0.transpose() + DMatrix::identity(DX, DX) * 1e-3,
    };
    let mut quad = QuadCost {
        c_mat: vec![],
        c_vec: vec![],
        cc: vec![],
        sample_costs: vec![],
    };
    for _ in 0..T {
        let m = randm(&mut rng, n, n, 0.5);
        quad.c_mat
            .push(&m * m.transpose() + DMatrix::identity(n, n) * 0.1);
        quad.c_vec
            .push(randm(&mut rng, n, 1, 1.0).column(0).into_owned());
        quad.cc.push(n01(&mut rng));
    }
    (dynamics, quad)
}

/// Deterministic total cost of the open-loop actions `u` (T x DU) from x0 under the mean dynamics.
fn open_loop_cost(d: &LinearDynamics, q: &QuadCost, u: &DVector<f64>) -> f64 {
    let mut x = d.x0_mean.clone();
    let mut j = 0.0;
    for t in 0..T {
        let mut y = DVector::zeros(DX + DU);
        y.rows_mut(0, DX).copy_from(&x);
        y.rows_mut(DX, DU).copy_from(&u.rows(t * DU, DU));
        j += 0.5 * y.dot(&(&q.c_mat[t] * &y)) + y.dot(&q.c_vec[t]) + q.cc[t];
        if t + 1 < T {
            x = &d.f_mat[t] * &y + &d.f_vec[t];
        }
    }
    j
}

/// The batch optimum of the deterministic problem (Hessian and gradient of the quadratic
/// open-loop cost by central differences, which are exact for a quadratic).
fn batch_optimum(d: &LinearDynamics, q: &QuadCost) -> DVector<f64> {
    let m = T * DU;
    let z = DVector::zeros(m);
    let h = 1.0;
    let j0 = open_loop_cost(d, q, &z);
    let mut g = DVector::zeros(m);
    let mut hess = DMatrix::zeros(m, m);
    let e = |i: usize| {
        let mut v = DVector::zeros(m);
        v[i] = h;
        v
    };
    for i in 0..m {
        g[i] = (open_loop_cost(d, q, &e(i)) - open_loop_cost(d, q, &(-e(i)))) / (2.0 * h);
        for k in 0..m {
            let (ei, ek) = (e(i), e(k));
            hess[(i, k)] = (open_loop_cost(d, q, &(&ei + &ek))
                - open_loop_cost(d, q, &ei)
                - open_loop_cost(d, q, &ek)
                + j0)
                / (h * h);
        }
    }
    -hess.lu().solve(&g).unwrap()
}

/// The mean closed-loop actions of a controller from x0 under the mean dynamics.
fn closed_loop_actions(d: &LinearDynamics, c: &LinearGaussian) -> DVector<f64> {
    let mut x = d.x0_mean.clone();
    let mut out = DVector::zeros(T * DU);
    for t in 0..T {
        let u = &c.k_mat[t] * &x + &c.k_vec[t];
        out.rows_mut(t * DU, DU).copy_from(&u);
        if t + 1 < T {
            let mut y = DVector::zeros(DX + DU);
            y.rows_mut(0, DX).copy_from(&x);
            y.rows_mut(DX, DU).copy_from(&u);
            x = &d.f_mat[t] * &y + &d.f_vec[t];
        }
    }
    out
}

/// Without the KL term the backward pass is the Riccati solution: its closed loop reproduces
/// the batch optimum of the linear-quadratic problem, and its covariance is Q_uu^-1 (the
/// Hessian of the cost-to-go in u). With the KL term and a tiny eta (the cost weight 1/eta ->
/// inf) the gains converge to the same solution.
#[test]
fn backward_pass_without_kl_is_the_riccati_solution() {
    for seed in [1, 2, 3] {
        let (d, q) = problem(seed);
        let mut ws = TrajOptWorkspace::new(T, DX, DU);
        let mut c = zero_controller(T, DX, DU);
        lqr_backward(&q, &d, None, &mut c, &mut ws).unwrap();
        let u_dp = closed_loop_actions(&d, &c);
        let u_batch = batch_optimum(&d, &q);
        let err = (&u_dp - &u_batch).amax();
        assert!(err < 1e-6 * (1.0 + u_batch.amax()), "seed {seed}: {err}");
        // The last step has no future: Sigma_{T-1} = C_uu^-1 exactly.
        let cuu = q.c_mat[T - 1].view((DX, DX), (DU, DU)).into_owned();
        assert!((&c.cov[T - 1] * &cuu - DMatrix::<f64>::identity(DU, DU)).amax() < 1e-10);
        // KL term with a vanishing eta: same gains (relative to the prior controller's scale).
        let prev = zero_controller(T, DX, DU);
        let mut ck = zero_controller(T, DX, DU);
        lqr_backward(&q, &d, Some((&prev, 1e-9)), &mut ck, &mut ws).unwrap();
        for t in 0..T {
            assert!((&ck.k_mat[t] - &c.k_mat[t]).amax() < 1e-6 * (1.0 + c.k_mat[t].amax()));
            assert!((&ck.k_vec[t] - &c.k_vec[t]).amax() < 1e-6 * (1.0 + c.k_vec[t].amax()));
        }
    }
}

fn prev_controller(seed: u64) -> LinearGaussian {
    let mut rng = SeedTree::new(seed).rng(Purpose::Misc, &[7]);
    let k: Vec<_> = (0..T).map(|_| randm(&mut rng, DU, DX, 0.3)).collect();
    let b: Vec<_> = (0..T)
        .map(|_| randm(&mut rng, DU, 1, 0.3).column(0).into_owned())
        .collect();
    let cov: Vec<_> = (0..T).map(|_| DMatrix::identity(DU, DU) * 2.0).collect();
    LinearGaussian::new(k, b, cov).unwrap()
}

/// The eta search meets the KL bound within 10%, the new controller's expected cost is lower
/// than the previous one's, and a looser bound buys a lower cost.
#[test]
fn kl_step_is_met_within_ten_percent() {
    let cfg = GpsConfig::default();
    for seed in [4, 5] {
        let (d, q) = problem(seed);
        let prev = prev_controller(seed);
        let mut ws = TrajOptWorkspace::new(T, DX, DU);
        let j_prev = estimate_cost(&prev, &d, &q, &mut ws);
        let mut last = j_prev;
        for eps in [0.05 * T as f64, 0.2 * T as f64, 1.0 * T as f64] {
            let mut eta = 1.0;
            let (c, info) = optimise(&q, &d, &prev, &mut eta, eps, &cfg, &mut ws).unwrap();
            assert!(info.converged, "{info:?}");
            assert!((info.kl - eps).abs() < 0.1 * eps, "{info:?}");
            assert_eq!(eta, info.eta);
            forward_pass(&c, &d, &mut ws);
            assert!((kl_divergence(&c, &prev, &mut ws) - info.kl).abs() < 1e-9 * info.kl);
            let j = estimate_cost(&c, &d, &q, &mut ws);
            assert!(j < last, "seed {seed} eps {eps}: {j} !< {last}");
            last = j;
        }
        // KL of a controller from itself is 0.
        forward_pass(&prev, &d, &mut ws);
        assert!(kl_divergence(&prev, &prev, &mut ws).abs() < 1e-12);
    }
}

fn log_gauss(x: &DVector<f64>, m: &DVector<f64>, cov: &DMatrix<f64>) -> f64 {
    let ch = cov.clone().cholesky().unwrap();
    let d = x - m;
    let z = ch.l().solve_lower_triangular(&d).unwrap();
    -0.5 * z.norm_squared()
        - 0.5 * cov.determinant().ln()
        - 0.5 * d.len() as f64 * (2.0 * std::f64::consts::PI).ln()
}

/// The closed-form KL and the Laplace cost estimate agree with Monte Carlo over sampled
/// trajectories of the linear-Gaussian system.
#[test]
fn kl_and_expected_cost_match_monte_carlo() {
    let (d, q) = problem(8);
    let prev = prev_controller(8);
    let cfg = GpsConfig::default();
    let mut ws = TrajOptWorkspace::new(T, DX, DU);
    let mut eta = 1.0;
    let (c, info) = optimise(&q, &d, &prev, &mut eta, 0.5 * T as f64, &cfg, &mut ws).unwrap();
    let j_est = estimate_cost(&c, &d, &q, &mut ws);
    let mut rng = SeedTree::new(8).rng(Purpose::Misc, &[9]);
    let runs = 20000;
    let (mut kl_sum, mut j_sum, mut j_sq) = (0.0, 0.0, 0.0);
    let l0 = d.x0_cov.clone().cholesky().unwrap().l();
    let ldyn: Vec<_> = d
        .cov
        .iter()
        .map(|s| s.clone().cholesky().unwrap().l())
        .collect();
    for _ in 0..runs {
        let mut x = &d.x0_mean + &l0 * DVector::from_fn(DX, |_, _| n01(&mut rng));
        let mut j = 0.0;
        for t in 0..T {
            let m_new = &c.k_mat[t] * &x + &c.k_vec[t];
            let u = &m_new + &c.chol[t] * DVector::from_fn(DU, |_, _| n01(&mut rng));
            let m_prev = &prev.k_mat[t] * &x + &prev.k_vec[t];
            kl_sum += log_gauss(&u, &m_new, &c.cov[t]) - log_gauss(&u, &m_prev, &prev.cov[t]);
            let mut y = DVector::zeros(DX + DU);
            y.rows_mut(0, DX).copy_from(&x);
            y.rows_mut(DX, DU).copy_from(&u);
            j += 0.5 * y.dot(&(&q.c_mat[t] * &y)) + y.dot(&q.c_vec[t]) + q.cc[t];
            if t + 1 < T {
                x = &d.f_mat[t] * &y
                    + &d.f_vec[t]
                    + &ldyn[t] * DVector::from_fn(DX, |_, _| n01(&mut rng));
            }
        }
        j_sum += j;
        j_sq += j * j;
    }
    let j_mc = j_sum / runs as f64;
    let j_se = ((j_sq / runs as f64 - j_mc * j_mc) / runs as f64).sqrt();
    assert!(
        (j_mc - j_est).abs() < 4.0 * j_se,
        "cost MC {j_mc} +- {j_se} vs Laplace {j_est}"
    );
    let kl_mc = kl_sum / runs as f64;
    // Per-step KLs are positive here, so clipping at 0 does not bias the comparison.
    assert!(
        (kl_mc - info.kl).abs() < 0.05 * info.kl,
        "KL MC {kl_mc} vs closed form {}",
        info.kl
    );
}

/// An indefinite cost (negative curvature in u) never yields a NaN controller: eta is raised
/// until Q_uu is positive definite, and when even eta = 1e16 cannot fix it the search fails
/// with an error.
#[test]
fn indefinite_cost_never_gives_a_nan_controller() {
    let (d, mut q) = problem(6);
    for c in q.c_mat.iter_mut() {
        for i in 0..DU {
            c[(DX + i, DX + i)] -= 20.0;
        }
    }
    let cfg = GpsConfig::default();
    let prev = prev_controller(6);
    let mut ws = TrajOptWorkspace::new(T, DX, DU);
    let mut eta = 1e-6;
    let (c, info) = optimise(&q, &d, &prev, &mut eta, 0.2 * T as f64, &cfg, &mut ws).unwrap();
    assert!(is_finite(&c));
    assert!(info.eta_increases > 0, "{info:?}");
    assert!(info.kl.is_finite() && info.kl >= 0.0);
    for t in 0..T {
        assert!(
            c.cov[t].clone().cholesky().is_some(),
            "step {t} covariance not PD"
        );
    }
    // A previous controller with (numerically) no precision: nothing can fix Q_uu.
    let flat = LinearGaussian::new(
        prev.k_mat.clone(),
        prev.k_vec.clone(),
        vec![DMatrix::identity(DU, DU) * 1e30; T],
    )
    .unwrap();
    let mut eta = 1.0;
    let e = optimise(&q, &d, &flat, &mut eta, 0.2 * T as f64, &cfg, &mut ws).unwrap_err();
    assert!(
        matches!(e, GpsError::EtaDiverged { eta, .. } if eta >= 1e16),
        "{e:?}"
    );
    assert_eq!(eta, 1.0, "eta is left untouched on failure");
}

#[test]
fn step_multiplier_follows_the_reference_rule() {
    let cfg = GpsConfig::default();
    // Actual improvement as predicted: the model is trusted, the step grows by the max (5).
    assert_eq!(step_mult_update(1.0, 2.0, 2.0, &cfg), 5.0);
    // No actual improvement: mult = pred / (2 pred) = 0.5.
    assert!((step_mult_update(1.0, 2.0, 0.0, &cfg) - 0.5).abs() < 1e-12);
    // Things got worse: clipped at 0.1, and the product at min_step_mult.
    assert!((step_mult_update(1.0, 1.0, -10.0, &cfg) - 0.1).abs() < 1e-12);
    assert_eq!(step_mult_update(0.2, 1.0, -10.0, &cfg), cfg.min_step_mult);
    let reference = GpsConfig {
        min_step_mult: 0.01,
        ..GpsConfig::default()
    };
    assert_eq!(step_mult_update(0.02, 1.0, -10.0, &reference), 0.01);
    assert_eq!(step_mult_update(9.0, 1.0, 1.0, &cfg), 10.0);
}
