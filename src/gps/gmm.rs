//! A Gaussian mixture fitted by EM: the prior over (x_t, u_t, x_{t+1}) triples of the dynamics
//! fit (reference `utility/gmm.py`, with the quirk decisions of the module documentation).

use nalgebra::{DMatrix, DVector};
use rand::Rng as _;
use rayon::prelude::*;

use super::config::DynamicsConfig;
use super::linalg::{
    NB, chol_logdet, cholesky_in_place, gemm_blocks, gemm_bt, lower_triangular_inverse,
};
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
    /// Floating-point operations of the last fit's E-steps, M-steps and factorisations, as
    /// executed (a matrix product of m x k by k x n counts 2 m k n): what `bench ilqg` divides
    /// by the EM's time for its achieved rate.
    pub em_flops: u64,
    /// The inverse Cholesky factors L_k^-1 stacked (K D x D).
    linv: DMatrix<f64>,
    /// L_k^-1 mu_k stacked (K D).
    linv_mu: DVector<f64>,
    logdet: Vec<f64>,
    /// The responsibilities (N x K) of the last E-step of the last fit, the starting point of
    /// a warm fit.
    resp: DMatrix<f64>,
    /// The moment table of [`Gmm::moments`], built at the end of a fit.
    table: MomentTable,
    /// Whether `resp` is of the final parameters (the fit ended on an E-step).
    resp_current: bool,
    /// The log densities plus log masses (N x K, -inf where skipped) of that last E-step:
    /// with `resp_current`, what a warm fit's first E-step would compute again for the points
    /// it keeps, so it copies them.
    logdens: DMatrix<f64>,
}

/// Each component's moments about one common centre `c` (the components' mean): `a_k = mu_k -
/// c` stacked as the D x K `dmu`, and `S_k = Sigma_k + a_k a_k^T` flattened as the columns of
/// the D^2 x K `second`. With weights w summing to 1, `b = sum w_k a_k`,
/// `mu0 = c + b` and `sum w_k (Sigma_k + (mu_k - mu0)(mu_k - mu0)^T) = sum w_k S_k - b b^T`:
/// one matrix-vector product per prior instead of K rank-one updates. Centring keeps `a_k`
/// at the scale of the components' spread, so the subtraction does not cancel digits the way
/// uncentred second moments (means of order 1, covariances of order 1e-6) would.
#[derive(Debug, Clone, PartialEq, Default)]
struct MomentTable {
    centre: DVector<f64>,
    dmu: DMatrix<f64>,
    second: DMatrix<f64>,
}

impl MomentTable {
    fn new(mu: &[DVector<f64>], sigma: &[DMatrix<f64>]) -> MomentTable {
        let k = mu.len();
        let d = mu.first().map_or(0, |m| m.len());
        let mut centre = DVector::zeros(d);
        for m in mu {
            centre += m;
        }
        centre /= k.max(1) as f64;
        let mut dmu = DMatrix::zeros(d, k);
        let mut second = DMatrix::zeros(d * d, k);
        for c in 0..k {
            let a = &mu[c] - &centre;
            dmu.set_column(c, &a);
            let mut sc = DMatrix::from_column_slice(d, d, sigma[c].as_slice());
            sc.ger(1.0, &a, &a, 1.0);
            second.column_mut(c).copy_from_slice(sc.as_slice());
        }
        MomentTable {
            centre,
            dmu,
            second,
        }
    }
}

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

/// Points per block of the E-step and M-step products: large enough that `matrixmultiply`
/// runs near its peak on the 71-dimensional products, and a D x BLOCK block (580 kB at
/// D = 71) stays in the 2 MB L2 cache (`docs/decisions.md`, "The prior's EM: what its time
/// is").
const BLOCK: usize = 1024;

thread_local! {
    /// Each thread's two block buffers for the E-step and the M-step, reused from call to
    /// call, so that no component or step allocates and zeroes a D x BLOCK buffer of its own
    /// (`docs/decisions.md`, "The prior's EM: what its time is").
    static SCRATCH: std::cell::RefCell<[Vec<f64>; 2]> =
        const { std::cell::RefCell::new([Vec::new(), Vec::new()]) };
}

/// Run `f` on two buffers of `len` values (contents unspecified: `f` writes before it reads),
/// this thread's reused ones unless they are already in use.
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f64], &mut [f64]) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut bufs) => {
            let [a, b] = &mut *bufs;
            for v in [&mut *a, &mut *b] {
                if v.len() < len {
                    v.resize(len, 0.0);
                }
            }
            f(&mut a[..len], &mut b[..len])
        }
        Err(_) => f(&mut vec![0.0; len], &mut vec![0.0; len]),
    })
}

/// Points whose distances [`squared_distances`] sums side by side.
const LANES: usize = 4;

/// The squared distance `|z_p - lmu|^2` of each whitened point `z_p` (`z`: points of
/// `lmu.len()` values, one after another), handed to `out` with the point's index. Each is
/// summed over the coordinates in order from -0, the bits of `Iterator::sum`; [`LANES`]
/// points at a time, so that their chains of dependent additions overlap.
fn squared_distances(z: &[f64], lmu: &[f64], mut out: impl FnMut(usize, f64)) {
    let d = lmu.len();
    let n = z.len().checked_div(d).unwrap_or(0);
    let mut p = 0;
    while p + LANES <= n {
        let pts: [&[f64]; LANES] = std::array::from_fn(|q| &z[(p + q) * d..(p + q + 1) * d]);
        let mut acc = [-0.0f64; LANES];
        for (i, &m) in lmu.iter().enumerate() {
            for (a, pt) in acc.iter_mut().zip(&pts) {
                let v = pt[i] - m;
                *a += v * v;
            }
        }
        for (q, a) in acc.into_iter().enumerate() {
            out(p + q, a);
        }
        p += LANES;
    }
    for q in p..n {
        let pt = &z[q * d..(q + 1) * d];
        out(q, pt.iter().zip(lmu).map(|(a, b)| (a - b) * (a - b)).sum());
    }
}

/// Flops of the whitening `L^-1 x` of one point: row block r of `NB` rows against the columns
/// up to its end.
fn whiten_flops_per_point(d: usize) -> u64 {
    let mut f = 0;
    let mut rb = 0;
    while rb < d {
        let h = NB.min(d - rb);
        f += 2 * h * (rb + h);
        rb += h;
    }
    f as u64
}

/// Flops of one point in one component's M-step: its share of the mean, its scaled centred
/// copy and its part of the lower-triangular block product `Y Y^T` (see `weighted_moments`).
fn mstep_flops_per_point(d: usize) -> u64 {
    let mut f = 4 * d;
    let mut jb = 0;
    while jb < d {
        let w = NB.min(d - jb);
        f += 2 * (d - jb) * w;
        jb += w;
    }
    f as u64
}

/// Flops of one component's factorisation: Cholesky (d^3 / 3), the triangular inverse
/// (d^3 / 3) and `L^-1 mu` (d^2).
fn factor_flops(d: usize) -> u64 {
    (2 * d * d * d / 3 + d * d) as u64
}

/// The whitening of one component: `(L^-1, L^-1 mu, log det Sigma)` with `Sigma = L L^T`
/// (jittered in place if it does not factor).
fn factor(sigma: &mut DMatrix<f64>, mu: &DVector<f64>) -> (DMatrix<f64>, DVector<f64>, f64) {
    let d = sigma.nrows();
    let l = robust_chol(sigma);
    let logdet = chol_logdet(&l);
    let mut inv = DMatrix::zeros(d, d);
    lower_triangular_inverse(&l, &mut inv);
    let lm = &inv * mu;
    (inv, lm, logdet)
}

/// The weighted mean and covariance (+ `reg` I) of the points of `data` (D x N) with
/// responsibilities `resp` (N), their log share of the N points and how many points were
/// used. Points with a negligible
/// responsibility (< 1e-10 of the largest) are skipped: they change the moments by less than
/// rounding.
fn weighted_moments(
    data: &DMatrix<f64>,
    resp: &[f64],
    reg: f64,
    sigma: &mut DMatrix<f64>,
) -> (DVector<f64>, f64, usize) {
    let (d, n) = data.shape();
    let rmax = resp.iter().copied().fold(0.0, f64::max);
    let idx: Vec<usize> = (0..n).filter(|&i| resp[i] > 1e-10 * rmax).collect();
    let nk: f64 = idx.iter().map(|&i| resp[i]).sum();
    let mut m = DVector::zeros(d);
    let xs = data.as_slice();
    let ms = m.as_mut_slice();
    for &i in &idx {
        let w = resp[i] / nk;
        for (mr, xr) in ms.iter_mut().zip(&xs[i * d..(i + 1) * d]) {
            *mr += w * xr;
        }
    }
    // Sigma = Y Y^T over the weighted, centred points, accumulated by blocks of BLOCK: on
    // and below the diagonal only, a block column of NB at a time (two thirds of the full
    // product at D = 71), then mirrored.
    sigma.fill(0.0);
    with_scratch(d * BLOCK.min(idx.len()), |scratch, _| {
        for chunk in idx.chunks(BLOCK.max(1)) {
            let len = chunk.len();
            for (y, &i) in scratch.chunks_exact_mut(d).zip(chunk) {
                let w = (resp[i] / nk).sqrt();
                for ((y, xr), mr) in y.iter_mut().zip(&xs[i * d..(i + 1) * d]).zip(ms.iter()) {
                    *y = (xr - mr) * w;
                }
            }
            let ys = &*scratch;
            let ss = sigma.as_mut_slice();
            let mut jb = 0;
            while jb < d {
                let w = NB.min(d - jb);
                gemm_blocks(
                    (&mut ss[jb * d + jb..], d - jb, w, d),
                    1.0,
                    (&ys[jb..], d - jb, len, d),
                    (&ys[jb..], w, len, d),
                    true,
                    1.0,
                );
                jb += w;
            }
        }
    });
    for j in 0..d {
        for i in j + 1..d {
            sigma[(j, i)] = sigma[(i, j)];
        }
    }
    for r in 0..d {
        sigma[(r, r)] += reg;
    }
    (m, (nk / n as f64).ln(), idx.len())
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

    /// Factor every component's covariance (in parallel; each component's result is the same
    /// on any thread count) and stack the whitening factors for [`Gmm::estep`].
    fn refactor_all(&mut self) {
        let d = self.dim();
        self.em_flops += self.k() as u64 * factor_flops(d);
        let factors: Vec<(DMatrix<f64>, DVector<f64>, f64)> = self
            .sigma
            .par_iter_mut()
            .zip(self.mu.par_iter())
            .map(|(sigma, mu)| factor(sigma, mu))
            .collect();
        for (k, (inv, lm, logdet)) in factors.into_iter().enumerate() {
            self.logdet[k] = logdet;
            self.linv.view_mut((k * d, 0), (d, d)).copy_from(&inv);
            self.linv_mu.rows_mut(k * d, d).copy_from(&lm);
        }
    }

    /// Fit K components to `data` (D x N, one point per column) by EM. `warm` (same K and D)
    /// is the starting point, with the number of its data's leading points that `data` no
    /// longer holds: the next ones are taken to be `data`'s first columns, in order, and
    /// start from their last responsibilities (a point is re-evaluated under the components
    /// that held it, and every point after them under every component). Otherwise K distinct
    /// points drawn from `rng` seed the components, every point joins its nearest seed, and
    /// each component starts at its points' mean and covariance.
    /// A cold fit stops at a relative log-likelihood change below `em_tolerance`, a warm one
    /// below `em_warm_tolerance`.
    pub fn fit(
        data: &DMatrix<f64>,
        k: usize,
        warm: Option<(&Gmm, usize)>,
        cfg: &DynamicsConfig,
        rng: &mut Rng,
    ) -> Gmm {
        let dropped = warm.map_or(0, |w| w.1);
        let warm = warm.map(|w| w.0);
        let warm_ok = warm.is_some_and(|w| w.k() == k.max(1) && w.dim() == data.nrows());
        let tol = if warm_ok {
            cfg.em_warm_tolerance
        } else {
            cfg.em_tolerance
        };
        let (d, n) = data.shape();
        let k = k.max(1);
        let reg = cfg.regularization;
        // Pooled moments, for a cold start and for re-seeded components (computed on first
        // use: a fit that re-seeds nothing does not need the D x D x N product).
        let mean = data.column_mean();
        let pooled_cell = std::cell::OnceCell::new();
        let pooled = || {
            pooled_cell.get_or_init(|| {
                let mut centred = data.clone();
                for mut c in centred.column_iter_mut() {
                    c -= &mean;
                }
                let mut pooled = DMatrix::zeros(d, d);
                gemm_bt(&mut pooled, 1.0 / n.max(1) as f64, &centred, &centred, 0.0);
                for i in 0..d {
                    pooled[(i, i)] += reg;
                }
                pooled
            })
        };
        let mut g = match warm {
            Some(w) if w.k() == k && w.dim() == d => {
                let mut g = w.clone();
                g.n_points = n;
                g
            }
            _ => {
                let mut g = Gmm::seeded(data, k, (&mean, pooled()), reg, rng);
                g.refactor_all();
                g
            }
        };
        // (A warm start's factors are its parameters' already: every fit ends factored.)
        g.reseeded = 0;
        g.em_flops = 0;
        let mut logobs = DMatrix::zeros(n, k);
        // Points known from the warm fit keep their responsibilities for the first E-step,
        // and their log densities too when these are of the warm start's parameters.
        let mut full = vec![true; k];
        let mut full_from = n;
        let mut logdens = std::mem::take(&mut g.logdens);
        let mut reuse = None;
        if warm_ok && g.resp.ncols() == k && g.resp.nrows() > dropped {
            let known = (g.resp.nrows() - dropped).min(n);
            logobs
                .rows_mut(0, known)
                .copy_from(&g.resp.rows(dropped, known));
            full.fill(false);
            full_from = known;
            if g.resp_current && logdens.shape() == g.resp.shape() {
                reuse = Some(dropped);
            }
        }
        let mut prev_ll = f64::NEG_INFINITY;
        let mut just_reseeded = false;
        let mut iters = 0;
        let mut ended_on_estep = false;
        // `full`: components to evaluate on every point at the next E-step (all of them at a
        // cold start, the re-seeded ones after an M-step: their responsibilities are unknown);
        // points from `full_from` on are evaluated under every component.
        for _ in 0..cfg.em_iterations {
            iters += 1;
            // Sparse E-step (Neal & Hinton): once responsibilities are known, a point is only
            // re-evaluated under the components that held more than 1e-10 of it; every
            // component is evaluated on every point at the first and every 10th iteration,
            // and a re-seeded component on every point at the iteration after its re-seed.
            if iters % 10 == 0 {
                full.fill(true);
            }
            let known = reuse.take().map(|offset| (&logdens, offset));
            let (pairs, whitened) = g.estep_sparse(data, &mut logobs, &full, full_from, known);
            g.em_flops += (3 * d * pairs) as u64 + whitened as u64 * whiten_flops_per_point(d);
            full.fill(false);
            full_from = n;
            let (lse, ll) = row_log_sums(&logobs);
            let done =
                (!just_reseeded && ll < prev_ll) || (ll - prev_ll).abs() < tol * prev_ll.abs();
            if done {
                // The final parameters' log densities, for the next warm fit's first E-step.
                logdens = logobs.clone();
            }
            normalise_rows(&mut logobs, &lse);
            if done {
                ended_on_estep = true;
                break;
            }
            prev_ll = ll;
            just_reseeded = g.mstep(data, &logobs, cfg, pooled, &mut full, rng);
        }
        g.em_iterations = iters;
        g.resp = logobs;
        g.logdens = logdens;
        g.table = MomentTable::new(&g.mu, &g.sigma);
        g.resp_current = ended_on_estep;
        g
    }

    /// A cold start of K components on `data` (D x N): every component at the pooled moments
    /// `(mean, pooled)`, then re-estimated from the points nearest each of K distinct random
    /// points (Euclidean).
    fn seeded(
        data: &DMatrix<f64>,
        k: usize,
        (mean, pooled): (&DVector<f64>, &DMatrix<f64>),
        reg: f64,
        rng: &mut Rng,
    ) -> Gmm {
        let (d, n) = data.shape();
        let mut g = Gmm {
            mu: vec![mean.clone(); k],
            sigma: vec![pooled.clone(); k],
            logmass: vec![-(k as f64).ln(); k],
            n_points: n,
            em_iterations: 0,
            reseeded: 0,
            em_flops: 0,
            linv: DMatrix::zeros(k * d, d),
            linv_mu: DVector::zeros(k * d),
            logdet: vec![0.0; k],
            resp: DMatrix::zeros(0, 0),
            table: MomentTable::default(),
            resp_current: false,
            logdens: DMatrix::zeros(0, 0),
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

    /// One M-step from the responsibilities `resp` (N x K): a component holding less than
    /// `cfg.min_cluster_points` is re-seeded at a random point with the `pooled` covariance
    /// (in component order: they draw from `rng`) and marked in `full`; the others' moments
    /// are refitted in parallel. Returns whether any was re-seeded.
    fn mstep<'a>(
        &mut self,
        data: &DMatrix<f64>,
        resp: &DMatrix<f64>,
        cfg: &DynamicsConfig,
        pooled: impl Fn() -> &'a DMatrix<f64>,
        full: &mut [bool],
        rng: &mut Rng,
    ) -> bool {
        let (k, n, reg) = (self.k(), data.ncols(), cfg.regularization);
        let mut reseeded = false;
        let mut refit = vec![false; k];
        for c in 0..k {
            let nk: f64 = resp.column(c).sum();
            if nk < cfg.min_cluster_points.max(1e-12) {
                let i = rng.random_range(0..n.max(1));
                if n > 0 {
                    self.mu[c] = data.column(i).into_owned();
                }
                self.sigma[c].copy_from(pooled());
                self.logmass[c] = -(k as f64).ln();
                self.reseeded += 1;
                full[c] = true;
                reseeded = true;
            } else {
                refit[c] = true;
            }
        }
        let resp = resp.as_slice();
        let d = self.dim();
        let moment_points: usize = self
            .sigma
            .par_iter_mut()
            .zip(self.mu.par_iter_mut())
            .zip(self.logmass.par_iter_mut())
            .enumerate()
            .filter(|(c, _)| refit[*c])
            .map(|(c, ((sigma, mu), logmass))| {
                let (m, lm, used) = weighted_moments(data, &resp[c * n..(c + 1) * n], reg, sigma);
                *mu = m;
                *logmass = lm;
                used
            })
            .sum();
        self.em_flops += moment_points as u64 * mstep_flops_per_point(d);
        self.refactor_all();
        let lse = logsumexp(self.logmass.iter().copied());
        for lm in &mut self.logmass {
            *lm -= lse;
        }
        reseeded
    }

    /// Log density of each point (column of `data`) under each component, plus its log mass,
    /// into `logobs` (N x K).
    fn estep(&self, data: &DMatrix<f64>, logobs: &mut DMatrix<f64>) {
        debug_assert_eq!(data.nrows(), self.dim());
        self.estep_sparse(data, logobs, &vec![true; self.k()], data.ncols(), None);
    }

    /// [`Gmm::estep`] restricted to the (point, component) pairs whose responsibility in
    /// `logobs` (on entry) exceeds 1e-10, to every point for the components marked in
    /// `full`, and to every component for the points from `full_from` on; the other pairs get
    /// log density -inf. Components run in parallel (each one's column is the same on any
    /// thread count); a component's points are gathered so that their whitening is one matrix
    /// product per block, and components in `full` with the same factor (those re-seeded
    /// together at the pooled covariance) share one whitening of every point. `known`: log
    /// densities (and the row of point 0 in them) of the points before `full_from` under
    /// these very parameters, copied instead of evaluated for the components not in `full`.
    /// Returns the number of (point, component) pairs evaluated and of points whitened.
    fn estep_sparse(
        &self,
        data: &DMatrix<f64>,
        logobs: &mut DMatrix<f64>,
        full: &[bool],
        full_from: usize,
        known: Option<(&DMatrix<f64>, usize)>,
    ) -> (usize, usize) {
        let (d, n) = data.shape();
        let c0 = 0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln();
        let xs = data.as_slice();
        let (group, shared) = self.shared_whitenings(data, full);
        let (pairs, whitened) = logobs
            .as_mut_slice()
            .par_chunks_mut(n)
            .enumerate()
            .map(|(c, col)| {
                let lmu = &self.linv_mu.as_slice()[c * d..(c + 1) * d];
                let base = |sq: f64| -0.5 * sq - 0.5 * self.logdet[c] - c0 + self.logmass[c];
                if let Some(g) = group[c] {
                    squared_distances(&shared[g], lmu, |p, sq| col[p] = base(sq));
                    return (n, 0);
                }
                let idx: Vec<usize> = if full[c] {
                    (0..n).collect()
                } else if known.is_some() {
                    (full_from..n).collect()
                } else {
                    (0..n)
                        .filter(|&i| i >= full_from || col[i] > 1e-10)
                        .collect()
                };
                let copied = known.filter(|_| !full[c]).map(|(prev, offset)| {
                    let p = prev.nrows();
                    &prev.as_slice()[c * p + offset..c * p + offset + full_from]
                });
                match copied {
                    Some(prev) => {
                        for (x, &p) in col[..full_from].iter_mut().zip(prev) {
                            *x = if *x > 1e-10 { p } else { f64::NEG_INFINITY };
                        }
                        col[full_from..].fill(f64::NEG_INFINITY);
                    }
                    None => col.fill(f64::NEG_INFINITY),
                }
                // Blocks of points (see BLOCK).
                with_scratch(d * BLOCK.min(idx.len()), |gathered, z| {
                    for chunk in idx.chunks(BLOCK) {
                        let m = chunk.len();
                        // Consecutive points (new trajectories, a whole component) are read
                        // where they are; others are gathered.
                        let points: &[f64] = if chunk[m - 1] - chunk[0] == m - 1 {
                            &xs[chunk[0] * d..(chunk[0] + m) * d]
                        } else {
                            for (g, &i) in gathered.chunks_exact_mut(d).zip(chunk) {
                                g.copy_from_slice(&xs[i * d..(i + 1) * d]);
                            }
                            &gathered[..m * d]
                        };
                        self.whiten(c, points, &mut z[..m * d]);
                        squared_distances(&z[..m * d], lmu, |p, sq| col[chunk[p]] = base(sq));
                    }
                });
                (idx.len(), idx.len())
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        (pairs, whitened + shared.len() * n)
    }

    /// `z = L_c^-1 x` for the points `points` (D each, one after another) into `z`, a row
    /// block of NB at a time: L^-1 is lower triangular, so row block r needs only the columns
    /// up to its end.
    fn whiten(&self, c: usize, points: &[f64], z: &mut [f64]) {
        let d = self.dim();
        let m = points.len() / d.max(1);
        let (linv_all, k_d) = (self.linv.as_slice(), self.linv.nrows());
        let loff = c * d;
        let mut rb = 0;
        while rb < d {
            let h = NB.min(d - rb);
            let cols = rb + h;
            gemm_blocks(
                (&mut z[rb..], h, m, d),
                1.0,
                (&linv_all[loff + rb..], h, cols, k_d),
                (points, cols, m, d),
                false,
                0.0,
            );
            rb += h;
        }
    }

    /// The components marked in `full` whose factor is another full component's to the bit
    /// (same log determinant, same `L^-1`): for each component, the index of its group's
    /// whitening of every point of `data` (None: not shared), and those whitenings, each
    /// computed once in the same blocks of BLOCK consecutive points as
    /// [`Gmm::estep_sparse`] computes a component's own.
    fn shared_whitenings(
        &self,
        data: &DMatrix<f64>,
        full: &[bool],
    ) -> (Vec<Option<usize>>, Vec<Vec<f64>>) {
        let (d, k) = (self.dim(), self.k());
        let bits = |c: usize| self.linv.view((c * d, 0), (d, d));
        let same = |a: usize, b: usize| {
            self.logdet[a].to_bits() == self.logdet[b].to_bits()
                && bits(a)
                    .iter()
                    .zip(bits(b).iter())
                    .all(|(x, y)| x.to_bits() == y.to_bits())
        };
        let mut group: Vec<Option<usize>> = vec![None; k];
        let mut leads: Vec<usize> = Vec::new();
        for c in (0..k).filter(|&c| full[c]) {
            // The first equal component is its group's first: equality is transitive.
            if let Some(lead) = (0..c).find(|&p| full[p] && same(p, c)) {
                let g = group[lead].unwrap_or_else(|| {
                    leads.push(lead);
                    leads.len() - 1
                });
                group[lead] = Some(g);
                group[c] = Some(g);
            }
        }
        let xs = data.as_slice();
        let whitened = leads
            .iter()
            .map(|&lead| {
                let mut z = vec![0.0; xs.len()];
                z.par_chunks_mut(d * BLOCK)
                    .zip(xs.par_chunks(d * BLOCK))
                    .for_each(|(zc, xc)| self.whiten(lead, xc, zc));
                z
            })
            .collect();
        (group, whitened)
    }

    /// Total log-likelihood of `data` (D x N).
    pub fn log_likelihood(&self, data: &DMatrix<f64>) -> f64 {
        let n = data.ncols();
        let mut logobs = DMatrix::zeros(n, self.k());
        self.estep(data, &mut logobs);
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
        self.estep(pts, &mut logobs);
        to_responsibilities(&mut logobs);
        logobs
    }

    /// The normal-inverse-Wishart prior for component weights `w` (normalised to sum to 1):
    /// `mu0 = sum w_k mu_k`, `Phi = sum w_k (Sigma_k + (mu_k - mu0)(mu_k - mu0)^T)` written into
    /// the buffers; returns `(m0, n0)` = (1, max(0, (N - 2 - D) / N)) with N the mixture's
    /// point count (reference `GMM.moments` and `GMM.inference`). [`Gmm::moments_many`] for
    /// one weight vector.
    pub fn moments(&self, w: &[f64], mu0: &mut DVector<f64>, phi: &mut DMatrix<f64>) -> (f64, f64) {
        let (mus, phis, m0, n0) = self.moments_many(&DMatrix::from_column_slice(w.len(), 1, w));
        mu0.copy_from_slice(mus.as_slice());
        phi.copy_from_slice(phis.as_slice());
        (m0, n0)
    }

    /// [`Gmm::moments`] for m weight vectors at once, the columns of `w` (K x m): the means
    /// (D x m) and the Phi matrices flattened column-major as the columns of a D^2 x m matrix,
    /// and `(m0, n0)`. Two matrix products over the fit's moment table (see `MomentTable`),
    /// so the table is read once for all m, not once per weight vector.
    pub fn moments_many(&self, w: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>, f64, f64) {
        let d = self.dim();
        let m = w.ncols();
        let t = &self.table;
        let mut wn = w.clone();
        for mut c in wn.column_iter_mut() {
            let sw = c.sum();
            c *= if sw > 0.0 { 1.0 / sw } else { 0.0 };
        }
        // b_j = sum_k w_kj a_k; Phi_j = sum_k w_kj S_k - b_j b_j^T; mu0_j = c + b_j.
        let mut mus = DMatrix::zeros(d, m);
        super::linalg::gemm_into(&mut mus, &t.dmu, &wn);
        let mut phis = DMatrix::zeros(d * d, m);
        super::linalg::gemm_into(&mut phis, &t.second, &wn);
        for j in 0..m {
            let b = mus.column(j).into_owned();
            let flat = &mut phis.as_mut_slice()[j * d * d..(j + 1) * d * d];
            let mut phi = nalgebra::DMatrixViewMut::from_slice(flat, d, d);
            phi.ger(-1.0, &b, &b, 1.0);
            mus.column_mut(j).copy_from(&(b + &t.centre));
        }
        let nn = self.n_points.max(1) as f64;
        (mus, phis, 1.0, ((nn - 2.0 - d as f64) / nn).max(0.0))
    }

    /// The responsibilities (N x K, rows summing to 1) of the points of the last fit's data,
    /// in its column order, when they are those of the final mixture: the fit stopped right
    /// after an E-step (converged), not at the iteration limit after an M-step. Pairs the
    /// sparse E-step skipped (below 1e-10 at the step before) are 0.
    pub fn last_responsibilities(&self) -> Option<&DMatrix<f64>> {
        self.resp_current.then_some(&self.resp)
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

/// Each row of `logobs` (N x K: a point's log density under each component plus its log
/// mass) turned into the point's responsibilities; returns the data's log-likelihood. The
/// matrix is walked column by column with a running maximum and sum per point, each point's
/// terms taken in component order as [`logsumexp`] takes them; a pair the sparse E-step
/// skipped (-inf) would add exp(-inf) = 0 and is passed over, its responsibility 0.
fn to_responsibilities(logobs: &mut DMatrix<f64>) -> f64 {
    let (lse, ll) = row_log_sums(logobs);
    normalise_rows(logobs, &lse);
    ll
}

/// Each row's log-sum-exp of `logobs` (N x K) and their sum, the data's log-likelihood (see
/// [`to_responsibilities`]).
fn row_log_sums(logobs: &DMatrix<f64>) -> (Vec<f64>, f64) {
    let n = logobs.nrows();
    if n == 0 {
        return (Vec::new(), 0.0);
    }
    let mut top = vec![f64::NEG_INFINITY; n];
    for col in logobs.as_slice().chunks_exact(n) {
        for (m, &x) in top.iter_mut().zip(col) {
            *m = m.max(x);
        }
    }
    let mut sum = vec![-0.0f64; n];
    for col in logobs.as_slice().chunks_exact(n) {
        for ((s, &m), &x) in sum.iter_mut().zip(&top).zip(col) {
            if x != f64::NEG_INFINITY {
                *s += (x - m).exp();
            }
        }
    }
    let lse: Vec<f64> = top
        .iter()
        .zip(&sum)
        .map(|(&m, &s)| if m.is_finite() { m + s.ln() } else { m })
        .collect();
    let mut ll = 0.0;
    for &l in &lse {
        ll += l;
    }
    (lse, ll)
}

/// `logobs` turned into responsibilities, row by row, with the rows' log-sum-exp `lse`.
fn normalise_rows(logobs: &mut DMatrix<f64>, lse: &[f64]) {
    let n = logobs.nrows();
    if n == 0 {
        return;
    }
    for col in logobs.as_mut_slice().chunks_exact_mut(n) {
        for (x, &l) in col.iter_mut().zip(lse) {
            *x = if *x == f64::NEG_INFINITY && l.is_finite() {
                0.0
            } else {
                (*x - l).exp()
            };
        }
    }
}
