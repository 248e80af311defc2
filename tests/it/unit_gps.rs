//! Policy-search building blocks.

/// Dense kernels (src/gps/linalg.rs).
mod linalg {
    use fitbench::gps::linalg::*;
    use nalgebra::DMatrix;

    #[test]
    fn transposed_products_match_transpose_at_every_size() {
        for (r, k, c) in [(7, 9, 8), (2, 3, 4), (9, 4, 7), (6, 6, 6), (1, 7, 1)] {
            let a = DMatrix::from_fn(k, r, |i, j| (i as f64 + 1.0) * 0.3 - (j as f64) * 0.7);
            let b = DMatrix::from_fn(k, c, |i, j| ((i * j) as f64).sin());
            let mut y = DMatrix::from_element(r, c, 1.0);
            gemm_at(&mut y, 2.0, &a, &b, 0.5);
            let want = a.transpose() * &b * 2.0 + DMatrix::from_element(r, c, 0.5);
            assert!((&y - want).amax() < 1e-12);
            let bt = b.transpose();
            let mut z = DMatrix::zeros(r, c);
            gemm_bt(&mut z, 1.0, &a.transpose(), &bt, 0.0);
            assert!((z - a.transpose() * &b).amax() < 1e-12);
        }
    }

    #[test]
    fn cholesky_matches_and_rejects_indefinite() {
        let m = DMatrix::from_fn(6, 6, |i, j| ((i + 2 * j) as f64).cos());
        let spd = &m * m.transpose() + DMatrix::identity(6, 6);
        let mut l = spd.clone();
        assert!(cholesky_in_place(&mut l));
        assert!((&l * l.transpose() - &spd).amax() < 1e-12);
        let mut inv = DMatrix::zeros(6, 6);
        cholesky_inverse_into(&l, &mut inv);
        assert!((&inv * &spd - DMatrix::<f64>::identity(6, 6)).amax() < 1e-10);
        assert!((chol_logdet(&l) - spd.determinant().ln()).abs() < 1e-10);
        let mut bad = spd.clone();
        bad[(3, 3)] = -5.0;
        assert!(!cholesky_in_place(&mut bad));
    }

    /// The right-hand solve `X A = B` against the explicit inverse, on the dynamics fit's
    /// shape (32 x 39), on one whose rows are not a whole number of register blocks (13 x 9)
    /// and on degenerate ones; and the left solve agrees with it transposed.
    #[test]
    fn right_cholesky_solve_equals_the_inverse_and_the_transposed_left_solve() {
        for (m, n) in [(32, 39), (13, 9), (1, 7), (7, 1), (5, 5)] {
            let g = DMatrix::from_fn(n, n, |i, j| ((i * 5 + 2 * j) as f64).sin());
            let a = &g * g.transpose() + DMatrix::identity(n, n) * 0.3;
            let mut l = a.clone();
            assert!(cholesky_in_place(&mut l));
            let b = DMatrix::from_fn(m, n, |i, j| (i as f64 * 0.3 - j as f64 * 0.1).cos());
            let mut x = b.clone();
            cholesky_solve_right_in_place(&l, &mut x);
            let want = &b * a.clone().try_inverse().unwrap();
            assert!((&x - &want).amax() < 1e-9 * want.amax().max(1.0), "{m}x{n}");
            let mut y = b.transpose();
            cholesky_solve_in_place(&l, &mut y);
            assert!((y.transpose() - &x).amax() < 1e-9 * want.amax().max(1.0));
        }
    }

    #[test]
    fn dot_matches_the_plain_sum_at_every_length() {
        for n in 0..13 {
            let a: Vec<f64> = (0..n).map(|i| i as f64 * 0.5 - 1.0).collect();
            let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
            let want: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot(&a, &b) - want).abs() < 1e-12, "{n}");
        }
    }

    /// The factor and the inverse at sizes around the block size of the blocked kernels
    /// (24) and at the mixture's 71: `L L^T = A`, `L^-1 L = I`, both exactly lower
    /// triangular; a matrix that is indefinite only in its last block is rejected.
    #[test]
    fn blocked_cholesky_and_triangular_inverse_at_every_block_boundary() {
        for n in [1, 5, 6, 23, 24, 25, 30, 47, 48, 49, 71, 140] {
            let m = DMatrix::from_fn(n, n, |i, j| ((i * 7 + 3 * j) as f64).sin());
            let spd = &m * m.transpose() + DMatrix::identity(n, n) * 0.5;
            let mut l = spd.clone();
            assert!(cholesky_in_place(&mut l), "{n}");
            assert!(
                (&l * l.transpose() - &spd).amax() < 1e-9 * spd.amax(),
                "{n}"
            );
            let mut inv = DMatrix::from_element(n, n, f64::NAN);
            lower_triangular_inverse(&l, &mut inv);
            assert!(
                (&inv * &l - DMatrix::<f64>::identity(n, n)).amax() < 1e-9,
                "{n}"
            );
            for j in 1..n {
                for i in 0..j {
                    assert_eq!(l[(i, j)], 0.0);
                    assert_eq!(inv[(i, j)], 0.0);
                }
            }
            if n > 1 {
                let mut bad = spd.clone();
                bad[(n - 1, n - 1)] = -1.0;
                assert!(!cholesky_in_place(&mut bad), "{n}");
            }
        }
    }
}

/// Settings (src/gps/config.rs).
mod config {
    use fitbench::gps::GpsError;
    use fitbench::gps::config::*;

    #[test]
    fn defaults_round_trip_and_unknown_fields_fail() {
        let c = GpsConfig::default();
        c.validate().unwrap();
        let s = toml::to_string(&c).unwrap();
        let back: GpsConfig = toml::from_str(&s).unwrap();
        assert_eq!(back, c);
        let partial: GpsConfig =
            toml::from_str("kl_step = 0.5\n[dynamics]\nmax_clusters = 4\n").unwrap();
        assert_eq!(partial.kl_step, 0.5);
        assert_eq!(partial.dynamics.max_clusters, 4);
        assert_eq!(partial.samples, 5);
        assert!(toml::from_str::<GpsConfig>("kl_stepp = 0.5").is_err());
        let bad = GpsConfig {
            kl_step: -1.0,
            ..GpsConfig::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(GpsError::Config {
                field: "kl_step",
                ..
            })
        ));
        let servo: GpsConfig = toml::from_str("[init]\nservo_omega = 12\n").unwrap();
        assert_eq!(servo.init.servo_omega, 12.0);
        servo.validate().unwrap();
        for omega in [-1.0, MAX_SERVO_OMEGA + 1.0, f64::NAN] {
            let mut bad = GpsConfig::default();
            bad.init.servo_omega = omega;
            assert!(matches!(
                bad.validate(),
                Err(GpsError::Config {
                    field: "init.servo_omega",
                    ..
                })
            ));
        }
    }
}

/// The dynamics prior mixture (src/gps/gmm.rs).
mod gmm {
    use fitbench::gps::config::DynamicsConfig;
    use fitbench::gps::gmm::*;
    use nalgebra::{DMatrix, DVector};

    use fitbench::seed::{Purpose, SeedTree};
    use rand_distr::{Distribution, StandardNormal};

    /// `f` run on a pool of `threads` threads.
    fn on_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        pool.install(f)
    }

    /// Two well-separated 2-D blobs: EM recovers their means, weights and covariances.
    #[test]
    fn em_recovers_two_separated_blobs() {
        let mut rng = SeedTree::new(3).rng(Purpose::Misc, &[1]);
        let n = 600;
        let mut data = DMatrix::zeros(2, n);
        for i in 0..n {
            let (cx, cy, s) = if i % 3 == 0 {
                (5.0, 0.0, 0.5)
            } else {
                (-5.0, 2.0, 1.0)
            };
            let a: f64 = StandardNormal.sample(&mut rng);
            let b: f64 = StandardNormal.sample(&mut rng);
            data[(0, i)] = cx + s * a;
            data[(1, i)] = cy + s * b;
        }
        let cfg = DynamicsConfig::default();
        let mut erng = SeedTree::new(9).rng(Purpose::Gmm, &[0]);
        let g = Gmm::fit(&data, 2, None, &cfg, &mut erng);
        let (small, big) = if g.mu[0][0] > 0.0 { (0, 1) } else { (1, 0) };
        assert!(
            (g.mu[small][0] - 5.0).abs() < 0.15 && g.mu[small][1].abs() < 0.15,
            "{:?}",
            g.mu
        );
        assert!((g.mu[big][0] + 5.0).abs() < 0.2 && (g.mu[big][1] - 2.0).abs() < 0.2);
        assert!((g.logmass[small].exp() - 1.0 / 3.0).abs() < 0.02);
        assert!((g.sigma[small][(0, 0)] - 0.25).abs() < 0.07);
        assert!((g.sigma[big][(1, 1)] - 1.0).abs() < 0.2);
        assert!(
            g.em_iterations < cfg.em_iterations,
            "relative stop test must fire"
        );
        // Every E-step of a cold fit evaluates each point under each component: at least
        // 2 (D = 2) multiply-adds of the whitening per pair and iteration are counted.
        let pairs = (data.ncols() * 2 * g.em_iterations) as u64;
        assert!(g.em_flops >= 2 * 2 * pairs, "{} flops", g.em_flops);
        // A warm start from the fit converges at once and keeps the likelihood.
        let g2 = Gmm::fit(&data, 2, Some((&g, 0)), &cfg, &mut erng);
        assert!(g2.em_flops < g.em_flops, "a warm fit does less work");
        assert!(g2.em_iterations <= 3, "{}", g2.em_iterations);
        assert!(
            g2.log_likelihood(&data)
                >= g.log_likelihood(&data) - 1e-6 * g.log_likelihood(&data).abs()
        );
        // Inference on points of one blob puts the prior on that blob.
        let pts = DMatrix::from_column_slice(2, 2, &[5.1, 0.0, 4.9, 0.1]);
        let mut mu0 = DVector::zeros(2);
        let mut phi = DMatrix::zeros(2, 2);
        let (m0, n0) = g.inference(&pts, &mut mu0, &mut phi);
        assert_eq!(m0, 1.0);
        assert!((n0 - (600.0 - 4.0) / 600.0).abs() < 1e-12);
        assert!((mu0[0] - 5.0).abs() < 0.2);
        assert!((phi[(0, 0)] - 0.25).abs() < 0.1);
    }

    /// A D x N matrix of points (`(d, n)`): entry (i, j) is `mean(i, j)` plus a standard
    /// normal draw from `rng`, drawn column by column.
    fn noisy_points(
        mut rng: fitbench::seed::Rng,
        (d, n): (usize, usize),
        mean: impl Fn(usize, usize) -> f64,
    ) -> DMatrix<f64> {
        DMatrix::from_fn(d, n, |i, j| {
            let z: f64 = StandardNormal.sample(&mut rng);
            mean(i, j) + z
        })
    }

    /// The parallel E- and M-steps give the same mixture bit for bit on 1 and 2 threads, cold
    /// and warm-started with dropped points (the incremental first E-step).
    #[test]
    fn fit_is_bit_identical_on_any_thread_count() {
        let data = noisy_points(
            SeedTree::new(5).rng(Purpose::Misc, &[2]),
            (9, 900),
            |i, j| (j % 4) as f64 * 3.0 * ((i + j % 4) % 3) as f64,
        );
        let cfg = DynamicsConfig::default();
        let run = |threads: usize| {
            on_threads(threads, || {
                let mut erng = SeedTree::new(9).rng(Purpose::Gmm, &[0]);
                let cold = Gmm::fit(&data.columns(0, 600).into_owned(), 6, None, &cfg, &mut erng);
                let warm = Gmm::fit(
                    &data.columns(300, 600).into_owned(),
                    6,
                    Some((&cold, 300)),
                    &cfg,
                    &mut erng,
                );
                (cold, warm)
            })
        };
        let (c1, w1) = run(1);
        let (c2, w2) = run(2);
        let bits = |g: &Gmm| -> Vec<u64> {
            g.mu.iter()
                .flat_map(|m| m.iter().copied().collect::<Vec<_>>())
                .chain(
                    g.sigma
                        .iter()
                        .flat_map(|s| s.iter().copied().collect::<Vec<_>>()),
                )
                .chain(g.logmass.iter().copied())
                .map(f64::to_bits)
                .collect()
        };
        assert_eq!(bits(&c1), bits(&c2));
        assert_eq!(bits(&w1), bits(&w2));
        // The warm fit on data that shares half of its points is at least as good there as
        // the mixture it started from.
        let shifted = data.columns(300, 600).into_owned();
        assert!(w1.log_likelihood(&shifted) >= c1.log_likelihood(&shifted));
    }

    /// A warm fit whose dropped points were the only ones of some components re-seeds those
    /// together at the pooled covariance, and an E-step whitens the points once for all of
    /// them. Their log densities still differ as their means say: for a common covariance S,
    /// log N(x; a, S) - log N(x; b, S) = ((x-b)' S^-1 (x-b) - (x-a)' S^-1 (x-a)) / 2. The fit
    /// stays the same bit for bit on 1 and 2 threads.
    #[test]
    fn components_reseeded_together_keep_their_own_densities() {
        // Points 0..300 in two clusters far from the two of points 300..900.
        let data = noisy_points(
            SeedTree::new(6).rng(Purpose::Misc, &[3]),
            (9, 900),
            |i, j| {
                let centre = if j < 300 {
                    40.0 + 20.0 * (j % 2) as f64
                } else {
                    -5.0 * (j % 2) as f64
                };
                centre * ((i % 3) as f64 - 1.0)
            },
        );
        let later = data.columns(300, 600).into_owned();
        // One EM iteration: the fit ends on the M-step that re-seeds.
        let one = DynamicsConfig {
            em_iterations: 1,
            ..DynamicsConfig::default()
        };
        let run = |threads: usize| {
            on_threads(threads, || {
                let mut erng = SeedTree::new(4).rng(Purpose::Gmm, &[0]);
                let cfg = DynamicsConfig::default();
                let cold = Gmm::fit(&data.columns(0, 600).into_owned(), 8, None, &cfg, &mut erng);
                let warm = Gmm::fit(&later, 8, Some((&cold, 300)), &one, &mut erng);
                let resp = warm.responsibilities(&later);
                (warm, resp)
            })
        };
        let (w1, r1) = run(1);
        let (w2, r2) = run(2);
        let bits = |m: &DMatrix<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&r1), bits(&r2), "the same on any thread count");
        assert_eq!(w1.mu, w2.mu);
        // Two components at one covariance and different means.
        let (a, b) = (0..w1.k())
            .flat_map(|a| (a + 1..w1.k()).map(move |b| (a, b)))
            .find(|&(a, b)| w1.sigma[a] == w1.sigma[b] && w1.mu[a] != w1.mu[b])
            .unwrap_or_else(|| {
                panic!(
                    "no two components share a covariance ({} re-seeded)",
                    w1.reseeded
                )
            });
        let chol = w1.sigma[a].clone().cholesky().expect("positive definite");
        let mahal = |x: &DVector<f64>, m: &DVector<f64>| {
            let r = chol.solve(&(x - m));
            (x - m).dot(&r)
        };
        let mut checked = 0;
        for i in 0..later.ncols() {
            let (ra, rb) = (r1[(i, a)], r1[(i, b)]);
            if ra < 1e-200 || rb < 1e-200 {
                continue;
            }
            let x = later.column(i).into_owned();
            let want = 0.5 * (mahal(&x, &w1.mu[b]) - mahal(&x, &w1.mu[a]));
            let got = (ra / rb).ln() - (w1.logmass[a] - w1.logmass[b]);
            assert!(
                (got - want).abs() <= 1e-6 * want.abs().max(1.0),
                "point {i}: log density difference {got}, expected {want}"
            );
            checked += 1;
        }
        assert!(checked >= 10, "{checked} points held by both components");
    }
}
