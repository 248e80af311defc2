//! The dynamics fit against a known linear-Gaussian system, with and without the mixture prior.

use fitbench::gps::{
    DynamicsConfig, DynamicsPrior, GpsError, LinearDynamics, Samples, fit_dynamics,
};
use fitbench::seed::{Purpose, SeedTree};
use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};

const DX: usize = 6;
const DU: usize = 2;
const T: usize = 12;

fn n01(rng: &mut fitbench::seed::Rng) -> f64 {
    <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
}

struct System {
    ab: DMatrix<f64>,
    noise_l: DMatrix<f64>,
}

fn system() -> System {
    let mut rng = SeedTree::new(21).rng(Purpose::Misc, &[0]);
    let mut ab = DMatrix::from_fn(DX, DX + DU, |_, _| 0.15 * n01(&mut rng));
    for i in 0..DX {
        ab[(i, i)] += 0.9;
    }
    let l = DMatrix::from_fn(
        DX,
        DX,
        |i, j| if i >= j { 0.02 * n01(&mut rng) } else { 0.0 },
    ) + DMatrix::identity(DX, DX) * 0.03;
    System { ab, noise_l: l }
}

/// N rollouts with a random linear feedback plus unit exploration noise (stream `label`).
fn rollouts(sys: &System, n: usize, label: u64) -> Samples {
    let mut rng = SeedTree::new(22).rng(Purpose::Exploration, &[label]);
    let gain = DMatrix::from_fn(DU, DX, |_, _| 0.1 * n01(&mut rng));
    let (mut xs, mut us) = (vec![], vec![]);
    for _ in 0..n {
        let mut x = DVector::from_fn(DX, |_, _| 0.5 * n01(&mut rng));
        for _ in 0..T {
            let u = &gain * &x + DVector::from_fn(DU, |_, _| n01(&mut rng));
            xs.extend_from_slice(x.as_slice());
            us.extend_from_slice(u.as_slice());
            let mut y = DVector::zeros(DX + DU);
            y.rows_mut(0, DX).copy_from(&x);
            y.rows_mut(DX, DU).copy_from(&u);
            x = &sys.ab * &y + &sys.noise_l * DVector::from_fn(DX, |_, _| n01(&mut rng));
        }
    }
    Samples::new(n, T, DX, DU, xs, us).unwrap()
}

fn mean_gain_error(fit: &LinearDynamics, sys: &System) -> f64 {
    fit.f_mat
        .iter()
        .map(|f| (f - &sys.ab).norm() / sys.ab.norm())
        .sum::<f64>()
        / fit.f_mat.len() as f64
}

#[test]
fn many_samples_recover_the_system() {
    let sys = system();
    let s = rollouts(&sys, 400, 1);
    let cfg = DynamicsConfig::default();
    let fit = fit_dynamics(&s, None, &cfg).unwrap();
    assert_eq!(fit.f_mat.len(), T - 1, "no transition out of the last step");
    let err = mean_gain_error(&fit, &sys);
    assert!(err < 0.05, "relative gain error {err}");
    let true_cov = &sys.noise_l * sys.noise_l.transpose();
    for (t, c) in fit.cov.iter().enumerate() {
        let rel = (c - &true_cov).norm() / true_cov.norm();
        assert!(rel < 0.25, "step {t}: noise covariance error {rel}");
        // f_t ~ 0 (no drift in the true system).
        assert!(fit.f_vec[t].amax() < 0.02, "{}", fit.f_vec[t]);
    }
    // Initial state: mean ~ 0 and variance ~ 0.25 per dimension.
    assert!(fit.x0_mean.amax() < 0.1);
    for i in 0..DX {
        assert!((fit.x0_cov[(i, i)] - 0.25).abs() < 0.06);
    }
}

/// With 5 samples the per-step regression is under-determined (5 points, 8 regressors); a
/// mixture prior fitted on earlier trajectories of the same system makes the fit much closer.
#[test]
fn prior_from_earlier_data_improves_a_five_sample_fit() {
    let sys = system();
    let cfg = DynamicsConfig::default();
    let mut prior = DynamicsPrior::new(cfg.clone(), SeedTree::new(5));
    prior.update(&rollouts(&sys, 10, 2)).unwrap();
    prior.update(&rollouts(&sys, 10, 3)).unwrap();
    let mut with = 0.0;
    let mut without = 0.0;
    for label in 10..15 {
        let s = rollouts(&sys, 5, label);
        with += mean_gain_error(&fit_dynamics(&s, Some(&prior), &cfg).unwrap(), &sys);
        without += mean_gain_error(&fit_dynamics(&s, None, &cfg).unwrap(), &sys);
    }
    eprintln!(
        "5-sample relative gain error: with prior {:.4}, without {:.4}",
        with / 5.0,
        without / 5.0
    );
    assert!(with < 0.5 * without, "with prior {with}, without {without}");
    // The reference's empirical-mean variant is also helped by the prior; ours is not worse
    // than it by more than noise.
    let emp = DynamicsConfig {
        posterior_mean: false,
        ..cfg.clone()
    };
    let s = rollouts(&sys, 5, 20);
    let e_post = mean_gain_error(&fit_dynamics(&s, Some(&prior), &cfg).unwrap(), &sys);
    let e_emp = mean_gain_error(&fit_dynamics(&s, Some(&prior), &emp).unwrap(), &sys);
    assert!(
        e_post < 1.1 * e_emp,
        "posterior mean {e_post} vs empirical {e_emp}"
    );
}

/// Quirk decisions: exactly max_trajectories kept, n0 follows the current pool, the EM stop
/// test fires on warm starts, and fits are deterministic in the seed.
#[test]
fn prior_bookkeeping_follows_our_quirk_decisions() {
    let sys = system();
    let cfg = DynamicsConfig::default();
    let mut prior = DynamicsPrior::new(cfg.clone(), SeedTree::new(8));
    prior.update(&rollouts(&sys, 10, 30)).unwrap();
    let first = prior.gmm().unwrap().clone();
    assert_eq!(first.n_points, 10 * (T - 1));
    prior.update(&rollouts(&sys, 10, 31)).unwrap();
    prior.update(&rollouts(&sys, 10, 32)).unwrap();
    assert_eq!(
        prior.trajectories(),
        20,
        "keeps exactly max_trajectories (the reference keeps 19)"
    );
    let g = prior.gmm().unwrap();
    assert_eq!(
        g.n_points,
        20 * (T - 1),
        "the mixture's N follows the pool (not frozen at the first fit)"
    );
    assert!(
        g.em_iterations < cfg.em_iterations,
        "EM relative stop test fires"
    );
    // K = clamp(points / 40, 2, 20).
    assert_eq!(g.k(), (20 * (T - 1)) / 40);
    let mut again = DynamicsPrior::new(cfg.clone(), SeedTree::new(8));
    for l in 30..33 {
        again.update(&rollouts(&sys, 10, l)).unwrap();
    }
    let a = again.gmm().unwrap();
    assert!(a.mu.iter().zip(&g.mu).all(|(x, y)| {
        x.iter()
            .zip(y.iter())
            .all(|(p, q)| p.to_bits() == q.to_bits())
    }));
}

#[test]
fn degenerate_inputs_are_errors_or_floored() {
    let cfg = DynamicsConfig::default();
    let one = Samples::new(1, 3, 2, 1, vec![0.0; 6], vec![0.0; 3]).unwrap();
    assert!(matches!(
        fit_dynamics(&one, None, &cfg),
        Err(GpsError::TooFewSamples { n: 1 })
    ));
    // Identical start states: the initial covariance is the floor, not zero.
    let s = Samples::new(
        2,
        3,
        2,
        1,
        vec![1.0, 2.0, 0.1, 0.0, 0.3, 0.1, 1.0, 2.0, 0.2, 0.1, 0.1, 0.4],
        vec![0.5, -0.5, 0.2, 0.1, 0.3, -0.2],
    )
    .unwrap();
    let fit = fit_dynamics(&s, None, &cfg).unwrap();
    assert_eq!(fit.x0_cov[(0, 0)], cfg.initial_state_var);
    assert_eq!(fit.x0_mean.as_slice(), &[1.0, 2.0]);
    let mut prior = DynamicsPrior::new(cfg.clone(), SeedTree::new(1));
    prior.update(&s).unwrap();
    let other = Samples::new(2, 3, 3, 1, vec![0.0; 18], vec![0.0; 6]).unwrap();
    assert!(matches!(
        prior.update(&other),
        Err(GpsError::Dimension { .. })
    ));
    // A prior over another dimension is an error, not silently ignored.
    assert!(matches!(
        fit_dynamics(&other, Some(&prior), &cfg),
        Err(GpsError::Dimension { .. })
    ));
}

/// The fit right after a prior update on the same samples takes the responsibilities from the
/// update's last E-step instead of evaluating them again. Handing it the same trajectories in
/// another order (so the shortcut does not apply, and every per-step sum runs in another
/// order) must give the same dynamics to rounding: the shortcut maps each transition to its
/// own responsibilities. The mixture's own responsibilities equal a fresh evaluation too.
#[test]
fn responsibilities_of_the_last_em_step_give_the_fresh_fit() {
    let sys = system();
    let cfg = DynamicsConfig::default();
    let mut prior = DynamicsPrior::new(cfg.clone(), SeedTree::new(9));
    prior.update(&rollouts(&sys, 10, 30)).unwrap();
    let s = rollouts(&sys, 5, 31);
    prior.update(&s).unwrap();
    let g = prior.gmm().unwrap();
    let r = g
        .last_responsibilities()
        .expect("a converged fit ends on an E-step");
    let npts = 15 * (T - 1);
    assert_eq!(r.nrows(), npts);
    let order = [3usize, 0, 4, 1, 2];
    let (mut xs, mut us) = (vec![], vec![]);
    for &k in &order {
        for t in 0..T {
            xs.extend_from_slice(s.x(k, t));
            us.extend_from_slice(s.u(k, t));
        }
    }
    let permuted = Samples::new(5, T, DX, DU, xs, us).unwrap();
    let a = fit_dynamics(&s, Some(&prior), &cfg).unwrap();
    let b = fit_dynamics(&permuted, Some(&prior), &cfg).unwrap();
    for t in 0..T - 1 {
        let scale = a.f_mat[t].amax().max(1.0);
        assert!(
            (&a.f_mat[t] - &b.f_mat[t]).amax() < 1e-8 * scale,
            "step {t}: F differs by {}",
            (&a.f_mat[t] - &b.f_mat[t]).amax()
        );
        assert!((&a.cov[t] - &b.cov[t]).amax() < 1e-10);
        assert!((&a.f_vec[t] - &b.f_vec[t]).amax() < 1e-8);
    }
    // A wrong weight would move F by far more than rounding: a prior for other data does.
    let mut other = DynamicsPrior::new(cfg.clone(), SeedTree::new(9));
    other.update(&rollouts(&sys, 10, 40)).unwrap();
    let c = fit_dynamics(&s, Some(&other), &cfg).unwrap();
    assert!((&a.f_mat[0] - &c.f_mat[0]).amax() > 1e-6);
}

/// The prior's moments from the centred moment table equal the definition
/// `mu0 = sum w_k mu_k`, `Phi = sum w_k (Sigma_k + (mu_k - mu0)(mu_k - mu0)^T)`, one weight
/// vector at a time and many at once.
#[test]
fn mixture_moments_match_their_definition() {
    let sys = system();
    let cfg = DynamicsConfig {
        min_points_per_cluster: 20,
        ..DynamicsConfig::default()
    };
    let mut prior = DynamicsPrior::new(cfg, SeedTree::new(3));
    prior.update(&rollouts(&sys, 12, 50)).unwrap();
    let g = prior.gmm().unwrap();
    let (k, d) = (g.k(), g.dim());
    assert!(k >= 3, "K = {k}");
    let w = DMatrix::from_fn(k, 4, |c, j| ((c * 3 + j * 5) % 7) as f64 + 0.5);
    let (mus, phis, _, _) = g.moments_many(&w);
    for j in 0..4 {
        let wj: Vec<f64> = w.column(j).iter().map(|v| v / w.column(j).sum()).collect();
        let mut mu0 = DVector::zeros(d);
        for (m, wc) in g.mu.iter().zip(&wj) {
            mu0 += m * *wc;
        }
        let mut phi = DMatrix::zeros(d, d);
        for ((m, sg), wc) in g.mu.iter().zip(&g.sigma).zip(&wj) {
            let dm = m - &mu0;
            phi += (sg + &dm * dm.transpose()) * *wc;
        }
        let got_phi = DMatrix::from_column_slice(d, d, phis.column(j).as_slice());
        assert!((&got_phi - &phi).amax() < 1e-12 * phi.amax().max(1e-300) + 1e-15);
        assert!((mus.column(j) - &mu0).amax() < 1e-12 * mu0.amax().max(1.0));
        let (mut m1, mut p1) = (DVector::zeros(d), DMatrix::zeros(d, d));
        g.moments(&wj, &mut m1, &mut p1);
        assert!((p1 - &phi).amax() < 1e-12 * phi.amax() + 1e-15);
    }
}
