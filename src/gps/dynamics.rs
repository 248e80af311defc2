//! Time-varying linear-Gaussian dynamics fitted per step with a normal-inverse-Wishart
//! posterior whose prior is a Gaussian mixture over all kept transitions (reference
//! `DynamicsLRPrior` with `DynamicsPriorGMM`, `gauss_fit_joint_prior`).
//!
//! At step t, with the N points `y_n = [x_t; u_t; x_{t+1}]` (dimension D = 2 dX + dU), their
//! mean `m` and 1/N covariance `S`, and the prior `(mu0, Phi, m0, n0)`:
//!
//! ```text
//! Sigma = [N S + Phi + (N m0/(N + m0)) (m - mu0)(m - mu0)^T] / (N + n0),   + reg I on (x,u)
//! mean  = (N m + m0 mu0) / (N + m0)        (posterior mean; config posterior_mean)
//! F_t   = (Sigma_{xu,xu}^-1 Sigma_{xu,x'})^T,  f_t = mean_x' - F_t mean_xu,
//! Sigma_t = Sigma_{x'x'} - F_t Sigma_{xu,xu} F_t^T
//! ```

use std::collections::VecDeque;

use nalgebra::{DMatrix, DMatrixView, DVector, DVectorView};
use rayon::prelude::*;

use super::config::DynamicsConfig;
use super::gmm::Gmm;
use super::linalg::{cholesky_in_place, cholesky_solve_right_in_place, symmetrize};
use super::{GpsError, Samples};
use crate::seed::{Purpose, SeedTree};

/// Fitted dynamics `x_{t+1} = F_t [x_t; u_t] + f_t + N(0, Sigma_t)` for t = 0..T-2, and the
/// initial-state distribution. There is no transition out of the last step, so the vectors hold
/// T - 1 entries.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearDynamics {
    /// State dimension dX.
    pub dx: usize,
    /// Action dimension dU.
    pub du: usize,
    /// F_t (dX x (dX + dU)).
    pub f_mat: Vec<DMatrix<f64>>,
    /// f_t (dX).
    pub f_vec: Vec<DVector<f64>>,
    /// Sigma_t (dX x dX), the transition noise covariance.
    pub cov: Vec<DMatrix<f64>>,
    /// Mean of x_0.
    pub x0_mean: DVector<f64>,
    /// Covariance of x_0.
    pub x0_cov: DMatrix<f64>,
}

impl LinearDynamics {
    /// The horizon T (number of states).
    pub fn horizon(&self) -> usize {
        self.f_mat.len() + 1
    }
}

/// The dynamics prior: the newest trajectories and the mixture fitted to their transitions.
/// Carried across iterations; each [`DynamicsPrior::update`] warm-starts EM from the last fit.
#[derive(Debug, Clone)]
pub struct DynamicsPrior {
    cfg: DynamicsConfig,
    seed: SeedTree,
    /// Kept trajectories: (X: T x dX, U: T x dU, T).
    pool: VecDeque<(Vec<f64>, Vec<f64>, usize)>,
    dims: Option<(usize, usize)>,
    gmm: Option<Gmm>,
    updates: u64,
}

impl DynamicsPrior {
    /// An empty prior; EM initialisation draws from `seed`'s `Purpose::Gmm` streams, indexed
    /// by the update count.
    pub fn new(cfg: DynamicsConfig, seed: SeedTree) -> DynamicsPrior {
        DynamicsPrior {
            cfg,
            seed,
            pool: VecDeque::new(),
            dims: None,
            gmm: None,
            updates: 0,
        }
    }

    /// The mixture of the last update (None before the first).
    pub fn gmm(&self) -> Option<&Gmm> {
        self.gmm.as_ref()
    }

    /// Trajectories currently kept.
    pub fn trajectories(&self) -> usize {
        self.pool.len()
    }

    /// Add the samples' trajectories, keep the newest `max_trajectories`, and refit the mixture
    /// on every kept (x_t, u_t, x_{t+1}) with K = max(2, min(max_clusters, points /
    /// min_points_per_cluster)) components.
    pub fn update(&mut self, samples: &Samples) -> Result<(), GpsError> {
        if let Some((dx, du)) = self.dims {
            samples.check_dims(dx, du)?;
        }
        if samples.t < 2 {
            return Err(GpsError::Dimension {
                what: "horizon T for a dynamics prior",
                got: samples.t,
                expected: 2,
            });
        }
        self.dims = Some((samples.dx, samples.du));
        for s in 0..samples.n {
            let xs =
                samples.x[s * samples.t * samples.dx..(s + 1) * samples.t * samples.dx].to_vec();
            let us =
                samples.u[s * samples.t * samples.du..(s + 1) * samples.t * samples.du].to_vec();
            self.pool.push_back((xs, us, samples.t));
        }
        let mut dropped = 0;
        while self.pool.len() > self.cfg.max_trajectories {
            if let Some((_, _, t)) = self.pool.pop_front() {
                dropped += t - 1;
            }
        }
        let (dx, du) = (samples.dx, samples.du);
        let d = 2 * dx + du;
        let npts: usize = self.pool.iter().map(|(_, _, t)| t - 1).sum();
        let mut data = DMatrix::zeros(d, npts);
        let mut col = 0;
        for (xs, us, t) in &self.pool {
            for k in 0..t - 1 {
                let mut c = data.column_mut(col);
                c.rows_mut(0, dx).copy_from_slice(&xs[k * dx..(k + 1) * dx]);
                c.rows_mut(dx, du)
                    .copy_from_slice(&us[k * du..(k + 1) * du]);
                c.rows_mut(dx + du, dx)
                    .copy_from_slice(&xs[(k + 1) * dx..(k + 2) * dx]);
                col += 1;
            }
        }
        let k = (npts / self.cfg.min_points_per_cluster).clamp(2, self.cfg.max_clusters.max(2));
        let mut rng = self.seed.rng(Purpose::Gmm, &[self.updates]);
        self.gmm = Some(Gmm::fit(
            &data,
            k,
            self.gmm.as_ref().map(|g| (g, dropped)),
            &self.cfg,
            &mut rng,
        ));
        self.updates += 1;
        Ok(())
    }

    /// The NIW priors for the component weights in the columns of `w` (K x m): their means
    /// (D x m), their Phi flattened as columns (D^2 x m) and `(m0, n0)`, scaled by the
    /// strength ([`Gmm::moments_many`]).
    fn eval_many(&self, w: &DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>, f64, f64)> {
        let g = self.gmm.as_ref()?;
        let (mus, mut phis, m0, n0) = g.moments_many(w);
        let s = self.cfg.prior_strength;
        phis *= m0 * s;
        Some((mus, phis, m0 * s, n0 * s))
    }

    /// The last fit's responsibilities of `samples`' transitions (N (T - 1) x K, row
    /// `t N + s` for sample s at step t) when `samples` are the newest trajectories of the
    /// pool, bit for bit, and the mixture's responsibilities are current
    /// ([`Gmm::last_responsibilities`]): the E-step that ended the fit already evaluated
    /// them, so [`fit_dynamics`] need not evaluate them again.
    fn known_responsibilities(&self, samples: &Samples) -> Option<DMatrix<f64>> {
        let r = self.gmm.as_ref()?.last_responsibilities()?;
        let (n, tt) = (samples.n, samples.t);
        if self.pool.len() < n || tt < 2 {
            return None;
        }
        let npts: usize = self.pool.iter().map(|(_, _, t)| t - 1).sum();
        if r.nrows() != npts {
            return None;
        }
        let first = self.pool.len() - n;
        for (s, (xs, us, t)) in self.pool.iter().skip(first).enumerate() {
            let same = *t == tt
                && xs.len() == tt * samples.dx
                && us.len() == tt * samples.du
                && (0..tt).all(|k| {
                    bits_eq(&xs[k * samples.dx..(k + 1) * samples.dx], samples.x(s, k))
                        && bits_eq(&us[k * samples.du..(k + 1) * samples.du], samples.u(s, k))
                });
            if !same {
                return None;
            }
        }
        let base = npts - n * (tt - 1);
        let k = r.ncols();
        Some(DMatrix::from_fn(n * (tt - 1), k, |row, c| {
            let (t, s) = (row / n, row % n);
            r[(base + s * (tt - 1) + t, c)]
        }))
    }

    /// Mean and per-dimension variance of the kept trajectories' initial states.
    fn initial_state(&self, dx: usize) -> Option<(DVector<f64>, DVector<f64>)> {
        if self.pool.is_empty() || self.dims.map(|d| d.0) != Some(dx) {
            return None;
        }
        let n = self.pool.len() as f64;
        let mut mean = DVector::zeros(dx);
        for (xs, _, _) in &self.pool {
            mean += DVector::from_column_slice(&xs[..dx]);
        }
        mean /= n;
        let mut var = DVector::zeros(dx);
        for (xs, _, _) in &self.pool {
            for i in 0..dx {
                var[i] += (xs[i] - mean[i]).powi(2) / n;
            }
        }
        Some((mean, var))
    }
}

fn bits_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// One step's fit: (F_t, f_t, Sigma_t).
type StepFit = (DMatrix<f64>, DVector<f64>, DMatrix<f64>);

/// Per-step buffers of [`fit_dynamics`].
struct StepScratch {
    pts: DMatrix<f64>,
    mean: DVector<f64>,
    sigma: DMatrix<f64>,
    diff: DVector<f64>,
    /// One coefficient per point for [`step_covariance`].
    coefs: Vec<f64>,
    a: DMatrix<f64>,
}

impl StepScratch {
    fn new(d: usize, n: usize, nxu: usize) -> Self {
        StepScratch {
            pts: DMatrix::zeros(d, n),
            mean: DVector::zeros(d),
            sigma: DMatrix::zeros(d, d),
            diff: DVector::zeros(d),
            coefs: vec![0.0; n],
            a: DMatrix::zeros(nxu, nxu),
        }
    }
}

/// One step's normal-inverse-Wishart prior: the mean `mu0`, the scale matrix `Phi` and the
/// strengths `(m0, n0)`.
struct StepPrior<'a> {
    mu0: DVectorView<'a, f64>,
    phi: DMatrixView<'a, f64>,
    m0: f64,
    n0: f64,
}

/// Rows of [`step_covariance`] kept in registers at once.
const COV_ROWS: usize = 8;

/// The step's joint covariance into `sigma` (before symmetrising): the 1/N covariance S of
/// the N points (columns of `pts`, centred on their `mean` in place), and with a prior
/// `[N S + Phi + (N m0 / (N + m0)) (m - mu0)(m - mu0)^T] / (N + n0)` (`diff` receives
/// `m - mu0`; `coefs` is scratch of N values). One pass over the matrix, each element's
/// operations in the order of one rank-one update per point followed by the prior's terms, so
/// the bits are those of [`DMatrix::ger`] per point and the prior's updates one after another.
fn step_covariance(
    pts: &mut DMatrix<f64>,
    mean: &DVector<f64>,
    prior: Option<&StepPrior<'_>>,
    diff: &mut DVector<f64>,
    coefs: &mut [f64],
    sigma: &mut DMatrix<f64>,
) {
    let (d, n) = pts.shape();
    let nf = n as f64;
    let coefs = &mut coefs[..n];
    for mut c in pts.column_iter_mut() {
        c -= mean;
    }
    if let Some(p) = prior {
        diff.copy_from(mean);
        *diff -= &p.mu0;
    }
    let (w, ps) = (1.0 / nf, pts.as_slice());
    let pc = prior.map(|p| nf * p.m0 / (nf + p.m0));
    // The value of element (i, j) from its accumulated sample term.
    let finish = |acc: f64, i: usize, j: usize, a: f64| match prior {
        Some(p) => (a * diff[i] + (acc * nf + p.phi[(i, j)])) / (nf + p.n0),
        None => acc,
    };
    for j in 0..d {
        for (c, s) in coefs.iter_mut().zip(0..n) {
            *c = w * ps[s * d + j];
        }
        let a = pc.map_or(0.0, |c| c * diff[j]);
        let col = &mut sigma.as_mut_slice()[j * d..(j + 1) * d];
        let mut i0 = 0;
        for chunk in col.chunks_mut(COV_ROWS) {
            let mut acc = [0.0; COV_ROWS];
            let len = chunk.len();
            for (s, &c) in coefs.iter().enumerate() {
                let x = &ps[s * d + i0..s * d + i0 + len];
                for (v, &xi) in acc.iter_mut().zip(x) {
                    *v += c * xi;
                }
            }
            for (r, (y, &v)) in chunk.iter_mut().zip(&acc).enumerate() {
                *y = finish(v, i0 + r, j, a);
            }
            i0 += len;
        }
    }
}

/// Fit the per-step dynamics of `samples` (N >= 2) with the mixture prior (None: plain
/// ridge-regularised least squares on the samples alone).
pub fn fit_dynamics(
    samples: &Samples,
    prior: Option<&DynamicsPrior>,
    cfg: &DynamicsConfig,
) -> Result<LinearDynamics, GpsError> {
    let (n, tt, dx, du) = (samples.n, samples.t, samples.dx, samples.du);
    if n < 2 {
        return Err(GpsError::TooFewSamples { n });
    }
    if tt < 2 {
        return Err(GpsError::Dimension {
            what: "horizon T",
            got: tt,
            expected: 2,
        });
    }
    let nxu = dx + du;
    let d = nxu + dx;
    let nf = n as f64;
    let mut out = LinearDynamics {
        dx,
        du,
        f_mat: Vec::with_capacity(tt - 1),
        f_vec: Vec::with_capacity(tt - 1),
        cov: Vec::with_capacity(tt - 1),
        x0_mean: DVector::zeros(dx),
        x0_cov: DMatrix::zeros(dx, dx),
    };
    // Responsibilities of the prior's components for every (step, sample) point at once
    // (one matrix product, or the prior's own when it was just fitted on these samples);
    // per step, the prior uses their mean over the step's points.
    if let Some(g) = prior.and_then(|p| p.gmm.as_ref())
        && g.dim() != d
    {
        return Err(GpsError::Dimension {
            what: "dynamics prior dimension (2 dX + dU of its trajectories)",
            got: g.dim(),
            expected: d,
        });
    }
    let priors = prior.and_then(|p| {
        let g = p.gmm.as_ref()?;
        let resp = p.known_responsibilities(samples).unwrap_or_else(|| {
            let mut all = DMatrix::zeros(d, n * (tt - 1));
            for t in 0..tt - 1 {
                for s in 0..n {
                    let mut c = all.column_mut(t * n + s);
                    c.rows_mut(0, dx).copy_from_slice(samples.x(s, t));
                    c.rows_mut(dx, du).copy_from_slice(samples.u(s, t));
                    c.rows_mut(nxu, dx).copy_from_slice(samples.x(s, t + 1));
                }
            }
            g.responsibilities(&all)
        });
        let w = DMatrix::from_fn(resp.ncols(), tt - 1, |c, t| {
            (0..n).map(|s| resp[(t * n + s, c)]).sum::<f64>() / nf
        });
        // Every step's (mu0, Phi) from two matrix products.
        p.eval_many(&w)
    });
    // Each step's fit is independent: in parallel, each with its own buffers (the same
    // result on any thread count).
    let fits: Vec<Result<StepFit, GpsError>> = (0..tt - 1)
        .into_par_iter()
        .map_init(
            || StepScratch::new(d, n, nxu),
            |ws, t| {
                let StepScratch {
                    pts,
                    mean,
                    sigma,
                    diff,
                    coefs,
                    a,
                } = ws;
                for s in 0..n {
                    let mut c = pts.column_mut(s);
                    c.rows_mut(0, dx).copy_from_slice(samples.x(s, t));
                    c.rows_mut(dx, du).copy_from_slice(samples.u(s, t));
                    c.rows_mut(nxu, dx).copy_from_slice(samples.x(s, t + 1));
                }
                mean.copy_from(&pts.column_mean());
                let prior = priors.as_ref().map(|(mus, phis, m0, n0)| StepPrior {
                    mu0: mus.column(t),
                    phi: DMatrixView::from_slice(
                        &phis.as_slice()[t * d * d..(t + 1) * d * d],
                        d,
                        d,
                    ),
                    m0: *m0,
                    n0: *n0,
                });
                step_covariance(pts, mean, prior.as_ref(), diff, coefs, sigma);
                if let Some(p) = prior.filter(|_| cfg.posterior_mean) {
                    *mean *= nf / (nf + p.m0);
                    mean.axpy(p.m0 / (nf + p.m0), &p.mu0, 1.0);
                }
                symmetrize(sigma);
                for i in 0..nxu {
                    sigma[(i, i)] += cfg.regularization;
                }
                a.copy_from(&sigma.view((0, 0), (nxu, nxu)));
                if !cholesky_in_place(a) {
                    return Err(GpsError::FitSingular {
                        t,
                        regularization: cfg.regularization,
                    });
                }
                // F = Sigma_{x',xu} A^-1 (A symmetric: the transpose of A^-1 Sigma_{xu,x'}).
                let mut f = sigma.view((nxu, 0), (dx, nxu)).into_owned();
                cholesky_solve_right_in_place(a, &mut f);
                let mut fv = mean.rows(nxu, dx).into_owned();
                fv.gemv(-1.0, &f, &mean.rows(0, nxu), 1.0);
                // Sigma_x'x' - F Sigma_{xu,x'} = Sigma_x'x' - Sigma_{x',xu} A^-1 Sigma_{xu,x'}
                let mut cov = sigma.view((nxu, nxu), (dx, dx)).into_owned();
                cov.gemm(-1.0, &f, &sigma.view((0, nxu), (nxu, dx)), 1.0);
                symmetrize(&mut cov);
                Ok((f, fv, cov))
            },
        )
        .collect();
    for fit in fits {
        let (f, fv, cov) = fit?;
        out.f_mat.push(f);
        out.f_vec.push(fv);
        out.cov.push(cov);
    }
    // Initial state.
    (out.x0_mean, out.x0_cov) = initial_state(samples, prior, cfg);
    Ok(out)
}

/// The initial state's mean and diagonal covariance over `samples`, with the prior's initial
/// state at `cfg.prior_strength` when it has one, each variance at least
/// `cfg.initial_state_var`.
fn initial_state(
    samples: &Samples,
    prior: Option<&DynamicsPrior>,
    cfg: &DynamicsConfig,
) -> (DVector<f64>, DMatrix<f64>) {
    let (n, dx) = (samples.n, samples.dx);
    let nf = n as f64;
    let mut m = DVector::zeros(dx);
    for s in 0..n {
        m += DVector::from_column_slice(samples.x(s, 0));
    }
    m /= nf;
    let mut c = DMatrix::zeros(dx, dx);
    for s in 0..n {
        let x0 = samples.x(s, 0);
        for i in 0..dx {
            c[(i, i)] += (x0[i] - m[i]).powi(2) / nf;
        }
    }
    if let Some((pm, pv)) = prior.and_then(|p| p.initial_state(dx)) {
        let m0 = cfg.prior_strength;
        let dd = &m - &pm;
        c *= nf;
        for i in 0..dx {
            c[(i, i)] += m0 * pv[i];
        }
        c.ger(nf * m0 / (nf + m0), &dd, &dd, 1.0);
        c /= nf + m0;
    }
    for i in 0..dx {
        if c[(i, i)] < cfg.initial_state_var {
            c[(i, i)] = cfg.initial_state_var;
        }
    }
    (m, c)
}
