//! A Gaussian mixture fitted by EM: the prior over (x_t, u_t, x_{t+1}) triples of the dynamics
//! fit (reference `utility/gmm.py`, with the quirk decisions of the module documentation).

use nalgebra::{DMatrix, DVector};
use rand::Rng as _;

use super::config::DynamicsConfig;
use super::linalg::{chol_logdet, cholesky_in_place, gemm_bt};
use crate::seed::Rng;

/// A Gaussian mixture in D dimensions with K components.
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    /// Component means (D each).
    pub mu: Vec<DVector<f64>>,
    /// Component covariances (D x D, regularised).
    pub sigma: Vec<DMatrix<f64>>,
    /// Log mixing weights (sum of exp = 1).
    pub logmass: Vec<f64>,
    /// Number of points of the last fit.
    pub n_points: usize,
    /// EM iterations the last fit ran.
    pub em_iterations: usize,
    /// Components re-seeded during the last fit.
    pub reseeded: usize,
    /// The inverse Cholesky factors L_k^-1 stacked (K D x D), so one matrix product gives
    /// every point's whitened coordinates under every component.
    linv: DMatrix<f64>,
    /// L_k^-1 mu_k stacked (K D).
    linv_mu: DVector<f64>,
    logdet: Vec<f64>,
}

/// Points per block of the E-step product (keeps the K D x block result in cache).
const BLOCK: usize = 256;

fn logsumexp(v: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = v.clone().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + v.map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// Lower Cholesky factor of `s`, adding jitter (10x each time, from 1e-10 of the mean diagonal)
/// until it factors; the covariance is updated to the jittered one.
fn robust_chol(s: &mut DMatrix<f64>) -> DMatrix<f64> {
    let d = s.nrows();
    let mut l = s.clone();
    if cholesky_in_place(&mut l) {
        return l;
    }
    let scale = (s.trace() / d.max(1) as f64).abs().max(1e-12);
    let mut jitter = 1e-10 * scale;
    loop {
        l.copy_from(s);
        for i in 0..d {
            l[(i, i)] += jitter;
        }
        if cholesky_in_place(&mut l) || !jitter.is_finite() {
            for i in 0..d {
                s[(i, i)] += jitter;
            }
            return l;
        }
        jitter *= 10.0;
    }
}

impl Gmm {
    /// The dimension D.
    pub fn dim(&self) -> usize {
        self.mu.first().map_or(0, |m| m.len())
    }

    /// The number of components K.
    pub fn k(&self) -> usize {
        self.mu.len()
    }

    fn refactor(&mut self, k: usize) {
        let d = self.dim();
        let l = robust_chol(&mut self.sigma[k]);
        self.logdet[k] = chol_logdet(&l);
        let mut inv = DMatrix::identity(d, d);
        l.solve_lower_triangular_mut(&mut inv);
        let lm = &inv * &self.mu[k];
        self.linv.view_mut((k * d, 0), (d, d)).copy_from(&inv);
        self.linv_mu.rows_mut(k * d, d).copy_from(&lm);
    }

    /// Fit K components to `data` (D x N, one point per column) by EM. `warm` (same K and D)
    /// is the starting point; otherwise every point is assigned to a uniformly random component
    /// drawn from `rng` and each component starts at its points' mean and covariance.
    /// A cold fit stops at a relative log-likelihood change below `em_tolerance`, a warm one
    /// below `em_warm_tolerance`.
    pub fn fit(
        data: &DMatrix<f64>,
        k: usize,
        warm: Option<&Gmm>,
        cfg: &DynamicsConfig,
        rng: &mut Rng,
    ) -> Gmm {
        let warm_ok = warm.is_some_and(|w| w.k() == k.max(1) && w.dim() == data.nrows());
        let tol = if warm_ok {
            cfg.em_warm_tolerance
        } else {
            cfg.em_tolerance
        };
        let (d, n) = data.shape();
        let k = k.max(1);
        let reg = cfg.regularization;
        // Pooled moments, for empty or re-seeded components.
        let mean = data.column_mean();
        let mut centred = data.clone();
        for mut c in centred.column_iter_mut() {
            c -= &mean;
        }
        let mut pooled = DMatrix::zeros(d, d);
        gemm_bt(&mut pooled, 1.0 / n.max(1) as f64, &centred, &centred, 0.0);
        for i in 0..d {
            pooled[(i, i)] += reg;
        }
        let mut g = match warm {
            Some(w) if w.k() == k && w.dim() == d => {
                let mut g = w.clone();
                g.n_points = n;
                g
            }
            _ => {
                let mut g = Gmm {
                    mu: vec![mean.clone(); k],
                    sigma: vec![pooled.clone(); k],
                    logmass: vec![-(k as f64).ln(); k],
                    n_points: n,
                    em_iterations: 0,
                    reseeded: 0,
                    linv: DMatrix::zeros(k * d, d),
                    linv_mu: DVector::zeros(k * d),
                    logdet: vec![0.0; k],
                };
                // K distinct random points as seeds; every point joins its nearest seed
                // (Euclidean). Unlike the reference's uniformly random assignment, this breaks
                // the symmetry between components from the start.
                let mut seeds: Vec<usize> = Vec::with_capacity(k);
                while seeds.len() < k.min(n) {
                    let i = rng.random_range(0..n);
                    if !seeds.contains(&i) {
                        seeds.push(i);
                    }
                }
                let assign: Vec<usize> = (0..n)
                    .map(|i| {
                        let mut best = (f64::INFINITY, 0);
                        for (c, &j) in seeds.iter().enumerate() {
                            let dist: f64 = data
                                .column(i)
                                .iter()
                                .zip(data.column(j).iter())
                                .map(|(a, b)| (a - b) * (a - b))
                                .sum();
                            if dist < best.0 {
                                best = (dist, c);
                            }
                        }
                        best.1
                    })
                    .collect();
                for c in 0..k {
                    let idx: Vec<usize> = (0..n).filter(|&i| assign[i] == c).collect();
                    if idx.is_empty() {
                        continue;
                    }
                    let mut m = DVector::zeros(d);
                    for &i in &idx {
                        m += data.column(i);
                    }
                    m /= idx.len() as f64;
                    let mut s = DMatrix::identity(d, d) * reg;
                    for &i in &idx {
                        let diff = data.column(i) - &m;
                        s.ger(1.0 / idx.len() as f64, &diff, &diff, 1.0);
                    }
                    g.mu[c] = m;
                    g.sigma[c] = s;
                }
                g
            }
        };
        g.reseeded = 0;
        for c in 0..k {
            g.refactor(c);
        }
        let mut logobs = DMatrix::zeros(n, k);
        let mut z = DMatrix::zeros(0, 0);
        let mut scratch = DMatrix::zeros(d, n);
        let mut idx: Vec<usize> = Vec::with_capacity(n);
        let mut prev_ll = f64::NEG_INFINITY;
        let mut just_reseeded = false;
        let mut iters = 0;
        let mut tmp = DVector::zeros(d);
        for _ in 0..cfg.em_iterations {
            iters += 1;
            // Sparse E-step (Neal & Hinton): once responsibilities are known, a point is only
            // re-evaluated under the components that held more than 1e-10 of it; a full pass
            // runs first, after a re-seed, and every 10th iteration.
            let active = if iters == 1 || just_reseeded || iters % 10 == 0 {
                n * k
            } else {
                logobs.iter().filter(|&&r| r > 1e-10).count()
            };
            // The dense pass is one matrix product; the sparse one pays off below ~1/4 density.
            if 4 * active > n * k {
                g.estep(data, &mut logobs, &mut z);
            } else {
                g.estep_sparse(data, &mut logobs, &mut tmp);
            }
            let mut ll = 0.0;
            for i in 0..n {
                let lse = logsumexp((0..k).map(|c| logobs[(i, c)]));
                ll += lse;
                for c in 0..k {
                    logobs[(i, c)] = (logobs[(i, c)] - lse).exp(); // responsibilities
                }
            }
            if !just_reseeded && ll < prev_ll {
                break;
            }
            if (ll - prev_ll).abs() < tol * prev_ll.abs() {
                break;
            }
            prev_ll = ll;
            just_reseeded = false;
            // M-step.
            for c in 0..k {
                let nk: f64 = logobs.column(c).sum();
                if nk < cfg.min_cluster_points.max(1e-12) {
                    let i = rng.random_range(0..n.max(1));
                    if n > 0 {
                        g.mu[c] = data.column(i).into_owned();
                    }
                    g.sigma[c].copy_from(&pooled);
                    g.logmass[c] = -(k as f64).ln();
                    g.reseeded += 1;
                    just_reseeded = true;
                } else {
                    // Points with a negligible responsibility (< 1e-10 of the largest) are
                    // skipped: they change the moments by less than rounding.
                    let rmax = logobs.column(c).max();
                    idx.clear();
                    idx.extend((0..n).filter(|&i| logobs[(i, c)] > 1e-10 * rmax));
                    let nk: f64 = idx.iter().map(|&i| logobs[(i, c)]).sum();
                    let mut m = DVector::zeros(d);
                    let xs = data.as_slice();
                    for &i in &idx {
                        let w = logobs[(i, c)] / nk;
                        for (mr, xr) in m.iter_mut().zip(&xs[i * d..(i + 1) * d]) {
                            *mr += w * xr;
                        }
                    }
                    scratch.resize_mut(d, idx.len(), 0.0);
                    let ys = scratch.as_mut_slice();
                    for (j, &i) in idx.iter().enumerate() {
                        let w = (logobs[(i, c)] / nk).sqrt();
                        for ((y, xr), mr) in ys[j * d..(j + 1) * d]
                            .iter_mut()
                            .zip(&xs[i * d..(i + 1) * d])
                            .zip(m.iter())
                        {
                            *y = (xr - mr) * w;
                        }
                    }
                    gemm_bt(&mut g.sigma[c], 1.0, &scratch, &scratch, 0.0);
                    super::linalg::symmetrize(&mut g.sigma[c]);
                    for r in 0..d {
                        g.sigma[c][(r, r)] += reg;
                    }
                    g.mu[c] = m;
                    g.logmass[c] = (nk / n as f64).ln();
                }
                g.refactor(c);
            }
            let lse = logsumexp(g.logmass.iter().copied());
            for lm in &mut g.logmass {
                *lm -= lse;
            }
        }
        g.em_iterations = iters;
        g
    }

    /// Log density of each point (column of `data`) under each component, plus its log mass,
    /// into `logobs` (N x K); `z` is scratch of K D x min(N, BLOCK).
    fn estep(&self, data: &DMatrix<f64>, logobs: &mut DMatrix<f64>, z: &mut DMatrix<f64>) {
        let (d, n) = data.shape();
        debug_assert_eq!(d, self.dim());
        let k = self.k();
        let c0 = 0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln();
        let mut start = 0;
        while start < n {
            let len = BLOCK.min(n - start);
            if z.ncols() != len || z.nrows() != k * d {
                *z = DMatrix::zeros(k * d, len);
            }
            z.gemm(1.0, &self.linv, &data.columns(start, len), 0.0);
            let lmu = self.linv_mu.as_slice();
            let kd = k * d;
            for (i, col) in z.as_slice().chunks_exact(kd).enumerate() {
                for c in 0..k {
                    let sq: f64 = col[c * d..(c + 1) * d]
                        .iter()
                        .zip(&lmu[c * d..(c + 1) * d])
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum();
                    logobs[(start + i, c)] =
                        -0.5 * sq - 0.5 * self.logdet[c] - c0 + self.logmass[c];
                }
            }
            start += len;
        }
    }

    /// [`Gmm::estep`] restricted to the (point, component) pairs whose responsibility in
    /// `logobs` (on entry) exceeds 1e-10; the others get log density -inf.
    fn estep_sparse(&self, data: &DMatrix<f64>, logobs: &mut DMatrix<f64>, tmp: &mut DVector<f64>) {
        let (d, n) = data.shape();
        let c0 = 0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln();
        for c in 0..self.k() {
            let linv = self.linv.view((c * d, 0), (d, d));
            let lmu = self.linv_mu.rows(c * d, d);
            for i in 0..n {
                if logobs[(i, c)] > 1e-10 {
                    tmp.gemv(1.0, &linv, &data.column(i), 0.0);
                    let sq: f64 = tmp
                        .iter()
                        .zip(lmu.iter())
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum();
                    logobs[(i, c)] = -0.5 * sq - 0.5 * self.logdet[c] - c0 + self.logmass[c];
                } else {
                    logobs[(i, c)] = f64::NEG_INFINITY;
                }
            }
        }
    }

    /// Total log-likelihood of `data` (D x N).
    pub fn log_likelihood(&self, data: &DMatrix<f64>) -> f64 {
        let n = data.ncols();
        let mut logobs = DMatrix::zeros(n, self.k());
        let mut z = DMatrix::zeros(0, 0);
        self.estep(data, &mut logobs, &mut z);
        (0..n)
            .map(|i| logsumexp((0..self.k()).map(|c| logobs[(i, c)])))
            .sum()
    }

    /// Responsibilities of every component for every point of `pts` (D x n): n x K, rows
    /// summing to 1.
    pub fn responsibilities(&self, pts: &DMatrix<f64>) -> DMatrix<f64> {
        let n = pts.ncols();
        let k = self.k();
        let mut logobs = DMatrix::zeros(n, k);
        let mut z = DMatrix::zeros(0, 0);
        self.estep(pts, &mut logobs, &mut z);
        for i in 0..n {
            let lse = logsumexp((0..k).map(|c| logobs[(i, c)]));
            for c in 0..k {
                logobs[(i, c)] = (logobs[(i, c)] - lse).exp();
            }
        }
        logobs
    }

    /// The normal-inverse-Wishart prior for component weights `w` (summing to 1):
    /// `mu0 = sum w_k mu_k`, `Phi = sum w_k (Sigma_k + (mu_k - mu0)(mu_k - mu0)^T)` written into
    /// the buffers; returns `(m0, n0)` = (1, max(0, (N - 2 - D) / N)) with N the mixture's
    /// point count (reference `GMM.moments` and `GMM.inference`).
    pub fn moments(&self, w: &[f64], mu0: &mut DVector<f64>, phi: &mut DMatrix<f64>) -> (f64, f64) {
        let d = self.dim();
        mu0.fill(0.0);
        for (c, &wc) in w.iter().enumerate() {
            mu0.axpy(wc, &self.mu[c], 1.0);
        }
        phi.fill(0.0);
        let mut diff = DVector::zeros(d);
        for (c, &wc) in w.iter().enumerate() {
            if wc < 1e-12 {
                continue;
            }
            phi.zip_apply(&self.sigma[c], |a, b| *a += wc * b);
            diff.copy_from(&self.mu[c]);
            diff -= &*mu0;
            phi.ger(wc, &diff, &diff, 1.0);
        }
        let nn = self.n_points.max(1) as f64;
        (1.0, ((nn - 2.0 - d as f64) / nn).max(0.0))
    }

    /// The prior for a set of points `pts` (D x n): [`Gmm::moments`] of their mean
    /// responsibilities (reference `GMM.inference`).
    pub fn inference(
        &self,
        pts: &DMatrix<f64>,
        mu0: &mut DVector<f64>,
        phi: &mut DMatrix<f64>,
    ) -> (f64, f64) {
        let r = self.responsibilities(pts);
        let n = r.nrows().max(1) as f64;
        let w: Vec<f64> = (0..self.k()).map(|c| r.column(c).sum() / n).collect();
        self.moments(&w, mu0, phi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed::{Purpose, SeedTree};
    use rand_distr::{Distribution, StandardNormal};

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
        // A warm start from the fit converges at once and keeps the likelihood.
        let g2 = Gmm::fit(&data, 2, Some(&g), &cfg, &mut erng);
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
}
