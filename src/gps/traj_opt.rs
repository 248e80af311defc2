//! KL-constrained trajectory optimisation (reference `traj_opt_lqr_python.py`).
//!
//! Backward pass with the augmented cost `C'_t = C_t/eta + [[K^T P K, -K^T P], [-P K, P]]`,
//! `c'_t = c_t/eta + [K^T P k; -P k]` (K, k, P = Sigma^-1 of the previous controller):
//! `Q = C' + F^T V'' F`, `q = c' + F^T (V' + V'' f)`, new `K = -Q_uu^-1 Q_ux`,
//! `k = -Q_uu^-1 q_u`, `Sigma = Q_uu^-1`, `V'' = Q_xx + Q_xu K`, `V' = q_x + Q_xu k`.
//! Forward pass of the state-action moments through the fitted dynamics; closed-form
//! `KL(new || prev)` under the new state marginal, summed over t (each step clipped at 0);
//! eta searched in [min_eta, max_eta] (secant / regula falsi in ln eta, see `EtaSearch`)
//! until `|KL - eps| < tol eps`.
//!
//! All per-step work runs in a preallocated [`TrajOptWorkspace`]: no allocation inside the
//! backward pass, the forward pass or the KL.

use nalgebra::{DMatrix, DVector};

use super::GpsError;
use super::config::GpsConfig;
use super::cost::QuadCost;
use super::dynamics::LinearDynamics;
use super::linalg::{
    chol_logdet, cholesky_in_place, cholesky_inverse_into, cholesky_solve_in_place, gemm_at,
    gemm_bt, symmetrize,
};
use crate::control::LinearGaussian;

/// Scratch memory of the trajectory optimiser for one (T, dX, dU); reuse across iterations.
#[derive(Debug, Clone)]
pub struct TrajOptWorkspace {
    t: usize,
    dx: usize,
    du: usize,
    qtt: DMatrix<f64>,
    qt: DVector<f64>,
    ftv: DMatrix<f64>,
    vxx: DMatrix<f64>,
    vx: DVector<f64>,
    tmp_x: DVector<f64>,
    quu_l: DMatrix<f64>,
    pk: DMatrix<f64>,
    ksx: DMatrix<f64>,
    uu: DMatrix<f64>,
    fs: DMatrix<f64>,
    kd: DMatrix<f64>,
    vu: DVector<f64>,
    pv: DVector<f64>,
    /// State-action means of the last forward pass (dX + dU each).
    pub mu: Vec<DVector<f64>>,
    /// State-action covariances of the last forward pass.
    pub sigma: Vec<DMatrix<f64>>,
    cand: LinearGaussian,
}

impl TrajOptWorkspace {
    /// Buffers for horizon T, state dimension dX and action dimension dU.
    pub fn new(t: usize, dx: usize, du: usize) -> Self {
        let n = dx + du;
        TrajOptWorkspace {
            t,
            dx,
            du,
            qtt: DMatrix::zeros(n, n),
            qt: DVector::zeros(n),
            ftv: DMatrix::zeros(n, dx),
            vxx: DMatrix::zeros(dx, dx),
            vx: DVector::zeros(dx),
            tmp_x: DVector::zeros(dx),
            quu_l: DMatrix::zeros(du, du),
            pk: DMatrix::zeros(du, dx),
            ksx: DMatrix::zeros(du, dx),
            uu: DMatrix::zeros(du, du),
            fs: DMatrix::zeros(dx, n),
            kd: DMatrix::zeros(du, dx),
            vu: DVector::zeros(du),
            pv: DVector::zeros(du),
            mu: vec![DVector::zeros(n); t],
            sigma: vec![DMatrix::zeros(n, n); t],
            cand: super::controller::zero_controller(t, dx, du),
        }
    }

    /// True when the buffers fit this problem.
    pub fn fits(&self, t: usize, dx: usize, du: usize) -> bool {
        self.t == t && self.dx == dx && self.du == du
    }
}

/// What one [`optimise`] call did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OptInfo {
    /// KL(new || prev) of the returned controller, summed over t.
    pub kl: f64,
    /// The KL bound epsilon it aimed at.
    pub kl_target: f64,
    /// The eta of the returned controller.
    pub eta: f64,
    /// Rounds of backward + forward pass.
    pub rounds: usize,
    /// Whether |KL - eps| < tol eps was reached.
    pub converged: bool,
    /// Times eta was increased because Q_uu was not positive definite.
    pub eta_increases: usize,
}

/// One backward pass into `out`. `prev = Some((controller, eta))` adds the KL term with
/// multiplier eta; `None` is plain LQR on the cost (the Riccati recursion). `Err(t)` names the
/// step where Q_uu was not positive definite.
pub fn lqr_backward(
    quad: &QuadCost,
    dynamics: &LinearDynamics,
    prev: Option<(&LinearGaussian, f64)>,
    out: &mut LinearGaussian,
    ws: &mut TrajOptWorkspace,
) -> Result<(), usize> {
    let (dx, du) = (ws.dx, ws.du);
    let horizon = ws.t;
    for t in (0..horizon).rev() {
        match prev {
            Some((p, eta)) => {
                let inv_eta = 1.0 / eta;
                ws.qtt.copy_from(&quad.c_mat[t]);
                ws.qtt *= inv_eta;
                ws.qt.copy_from(&quad.c_vec[t]);
                ws.qt *= inv_eta;
                let (k, kb, pm) = (&p.k_mat[t], &p.k_vec[t], &p.inv_cov[t]);
                ws.pk.gemm(1.0, pm, k, 0.0); // P K
                gemm_at(&mut ws.qtt.view_mut((0, 0), (dx, dx)), 1.0, k, &ws.pk, 1.0);
                for i in 0..du {
                    for j in 0..dx {
                        let v = ws.pk[(i, j)];
                        ws.qtt[(dx + i, j)] -= v;
                        ws.qtt[(j, dx + i)] -= v;
                    }
                    for j in 0..du {
                        ws.qtt[(dx + i, dx + j)] += pm[(i, j)];
                    }
                }
                ws.qt.rows_mut(0, dx).gemv_tr(1.0, &ws.pk, kb, 1.0);
                ws.qt.rows_mut(dx, du).gemv(-1.0, pm, kb, 1.0);
            }
            None => {
                ws.qtt.copy_from(&quad.c_mat[t]);
                ws.qt.copy_from(&quad.c_vec[t]);
            }
        }
        if t + 1 < horizon {
            let f = &dynamics.f_mat[t];
            gemm_at(&mut ws.ftv, 1.0, f, &ws.vxx, 0.0);
            ws.qtt.gemm(1.0, &ws.ftv, f, 1.0);
            ws.tmp_x.copy_from(&ws.vx);
            ws.tmp_x.gemv(1.0, &ws.vxx, &dynamics.f_vec[t], 1.0);
            ws.qt.gemv_tr(1.0, f, &ws.tmp_x, 1.0);
        }
        symmetrize(&mut ws.qtt);
        ws.quu_l.copy_from(&ws.qtt.view((dx, dx), (du, du)));
        if !cholesky_in_place(&mut ws.quu_l) {
            return Err(t);
        }
        out.inv_cov[t].copy_from(&ws.qtt.view((dx, dx), (du, du)));
        cholesky_inverse_into(&ws.quu_l, &mut out.cov[t]);
        out.chol[t].copy_from(&out.cov[t]);
        if !cholesky_in_place(&mut out.chol[t]) {
            return Err(t);
        }
        let gain = &mut out.k_mat[t];
        gain.copy_from(&ws.qtt.view((dx, 0), (du, dx)));
        cholesky_solve_in_place(&ws.quu_l, gain);
        gain.neg_mut();
        let bias = &mut out.k_vec[t];
        bias.copy_from(&ws.qt.rows(dx, du));
        ws.quu_l.solve_lower_triangular_mut(bias);
        ws.quu_l.tr_solve_lower_triangular_mut(bias);
        bias.neg_mut();
        ws.vxx.copy_from(&ws.qtt.view((0, 0), (dx, dx)));
        ws.vxx
            .gemm(1.0, &ws.qtt.view((0, dx), (dx, du)), &out.k_mat[t], 1.0);
        symmetrize(&mut ws.vxx);
        ws.vx.copy_from(&ws.qt.rows(0, dx));
        ws.vx
            .gemv(1.0, &ws.qtt.view((0, dx), (dx, du)), &out.k_vec[t], 1.0);
        if !ws.vx.iter().all(|v| v.is_finite()) || !ws.vxx.iter().all(|v| v.is_finite()) {
            return Err(t);
        }
    }
    Ok(())
}

/// Propagate the state-action moments of `ctrl` through `dynamics` from the initial-state
/// distribution; results in `ws.mu` and `ws.sigma` (reference `forward`).
pub fn forward_pass(ctrl: &LinearGaussian, dynamics: &LinearDynamics, ws: &mut TrajOptWorkspace) {
    let (dx, du) = (ws.dx, ws.du);
    ws.mu[0].rows_mut(0, dx).copy_from(&dynamics.x0_mean);
    ws.sigma[0]
        .view_mut((0, 0), (dx, dx))
        .copy_from(&dynamics.x0_cov);
    for t in 0..ws.t {
        let k = &ctrl.k_mat[t];
        {
            let s = &mut ws.sigma[t];
            ws.ksx.gemm(1.0, k, &s.view((0, 0), (dx, dx)), 0.0);
            s.view_mut((dx, 0), (du, dx)).copy_from(&ws.ksx);
            s.view_mut((0, dx), (dx, du)).tr_copy_from(&ws.ksx);
            ws.uu.copy_from(&ctrl.cov[t]);
            gemm_bt(&mut ws.uu, 1.0, &ws.ksx, k, 1.0);
            s.view_mut((dx, dx), (du, du)).copy_from(&ws.uu);
            symmetrize(s);
        }
        {
            let m = &mut ws.mu[t];
            ws.vu.copy_from(&ctrl.k_vec[t]);
            ws.vu.gemv(1.0, k, &m.rows(0, dx), 1.0);
            m.rows_mut(dx, du).copy_from(&ws.vu);
        }
        if t + 1 < ws.t {
            let f = &dynamics.f_mat[t];
            let (head, tail) = ws.sigma.split_at_mut(t + 1);
            ws.fs.gemm(1.0, f, &head[t], 0.0);
            let next = &mut tail[0];
            next.view_mut((0, 0), (dx, dx)).copy_from(&dynamics.cov[t]);
            gemm_bt(&mut next.view_mut((0, 0), (dx, dx)), 1.0, &ws.fs, f, 1.0);
            let (mh, mt) = ws.mu.split_at_mut(t + 1);
            ws.tmp_x.copy_from(&dynamics.f_vec[t]);
            ws.tmp_x.gemv(1.0, f, &mh[t], 1.0);
            mt[0].rows_mut(0, dx).copy_from(&ws.tmp_x);
        }
    }
}

/// `sum_t max(0, E_{x ~ new}[KL(new(u|x) || prev(u|x))])` using the moments of the last
/// [`forward_pass`] of `new` in `ws` (reference `traj_distr_kl`).
pub fn kl_divergence(
    new: &LinearGaussian,
    prev: &LinearGaussian,
    ws: &mut TrajOptWorkspace,
) -> f64 {
    let (dx, du) = (ws.dx, ws.du);
    let mut total = 0.0;
    for t in 0..ws.t {
        let p = &prev.inv_cov[t];
        let ld_prev = chol_logdet(&prev.chol[t]);
        let ld_new = chol_logdet(&new.chol[t]);
        ws.kd.copy_from(&prev.k_mat[t]);
        ws.kd -= &new.k_mat[t];
        // v = Kd mu_x + kd
        ws.vu.copy_from(&prev.k_vec[t]);
        ws.vu -= &new.k_vec[t];
        ws.vu.gemv(1.0, &ws.kd, &ws.mu[t].rows(0, dx), 1.0);
        ws.pv.gemv(1.0, p, &ws.vu, 0.0);
        let quad = ws.vu.dot(&ws.pv);
        // tr(P Kd Sxx Kd^T)
        ws.ksx
            .gemm(1.0, &ws.kd, &ws.sigma[t].view((0, 0), (dx, dx)), 0.0);
        gemm_bt(&mut ws.uu, 1.0, &ws.ksx, &ws.kd, 0.0);
        let mut tr = 0.0;
        for i in 0..du {
            for j in 0..du {
                tr += p[(i, j)] * (ws.uu[(j, i)] + new.cov[t][(j, i)]);
            }
        }
        let kl = 0.5 * (ld_prev - ld_new - du as f64 + tr + quad);
        total += kl.max(0.0);
    }
    total
}

fn check_inputs(
    quad: &QuadCost,
    dynamics: &LinearDynamics,
    prev: &LinearGaussian,
) -> Result<(), GpsError> {
    let t = prev.t;
    if quad.c_mat.len() != t || dynamics.horizon() != t {
        return Err(GpsError::Controller {
            why: format!(
                "horizons differ: controller {t}, cost {}, dynamics {}",
                quad.c_mat.len(),
                dynamics.horizon()
            ),
        });
    }
    if prev.dx != dynamics.dx || prev.du != dynamics.du {
        return Err(GpsError::Controller {
            why: format!(
                "controller is dX={} dU={}, dynamics dX={} dU={}",
                prev.dx, prev.du, dynamics.dx, dynamics.du
            ),
        });
    }
    Ok(())
}

/// The root finder of the eta search on `g(eta) = ln(KL(eta) / eps)`, decreasing in eta, in
/// `x = ln eta`. Until both signs of g have been seen it steps from the last point by a
/// secant slope of the last two points (slope -1 before there are two, i.e. eta * KL / eps),
/// at most a factor 10 (the reference's geometric search also moves by at most 10x); once
/// the root is bracketed it takes Illinois regula-falsi steps, kept 1% of the bracket width
/// inside it. Same stopping test as the reference (|KL - eps| < tol eps), same warm start
/// (the previous iteration's eta): only the choice of the next eta differs, and it takes
/// fewer rounds (`docs/decisions.md`, "The step multiplier's floor, the warm EM and the eta
/// search").
#[derive(Debug, Clone, Copy)]
struct EtaSearch {
    x_min: f64,
    x_max: f64,
    /// Largest evaluated x with KL > eps (g > 0), and its g (halved by Illinois steps).
    lo: Option<(f64, f64)>,
    /// Smallest evaluated x with KL < eps (g < 0), and its g.
    hi: Option<(f64, f64)>,
    /// The previous evaluation (x, g), for the one-sided secant slope.
    last: Option<(f64, f64)>,
    /// +1 when the last update moved `lo`, -1 for `hi`.
    side: i8,
}

impl EtaSearch {
    fn new(min_eta: f64, max_eta: f64) -> Self {
        EtaSearch {
            x_min: min_eta.ln(),
            x_max: max_eta.ln(),
            lo: None,
            hi: None,
            last: None,
            side: 0,
        }
    }

    /// Record `KL / eps = ratio` at `eta` and return the next eta to try.
    fn next(&mut self, eta: f64, ratio: f64) -> f64 {
        let x = eta.ln();
        // NaN KL: treat as "too large" (raise eta), as the reference's comparison does.
        let g = if ratio.is_nan() {
            f64::INFINITY
        } else {
            ratio.max(1e-300).ln()
        };
        let prev = self.last.replace((x, g));
        if g > 0.0 {
            if self.side == 1
                && let Some(h) = self.hi.as_mut()
            {
                h.1 *= 0.5;
            }
            self.lo = Some((x, g));
            self.side = 1;
        } else {
            if self.side == -1
                && let Some(l) = self.lo.as_mut()
            {
                l.1 *= 0.5;
            }
            self.hi = Some((x, g));
            self.side = -1;
        }
        let ln10 = std::f64::consts::LN_10;
        let nx = match (self.lo, self.hi) {
            (Some((xl, gl)), Some((xh, gh))) => {
                let w = xh - xl;
                let t = gl / (gl - gh);
                let t = if t.is_finite() {
                    t.clamp(0.01, 0.99)
                } else {
                    0.5
                };
                xl + w * t
            }
            _ => {
                let slope = prev
                    .filter(|(px, pg)| *px != x && pg.is_finite() && g.is_finite())
                    .map(|(px, pg)| (g - pg) / (x - px))
                    .filter(|s| *s < -0.05)
                    .unwrap_or(-1.0);
                let step = if g.is_finite() {
                    (-g / slope).clamp(-ln10, ln10)
                } else {
                    ln10
                };
                x + step
            }
        };
        nx.clamp(self.x_min, self.x_max).exp()
    }
}

/// The KL-constrained update: search eta so that the new controller's KL from `prev` is
/// within `cfg.kl_tolerance` of `kl_target` (epsilon, total over t); `eta` is the start and
/// receives the final value. Q_uu not positive definite: eta is raised by
/// `eta_increment`, doubling per failure, and the call fails past `max_eta` (never a NaN
/// controller).
pub fn optimise(
    quad: &QuadCost,
    dynamics: &LinearDynamics,
    prev: &LinearGaussian,
    eta: &mut f64,
    kl_target: f64,
    cfg: &GpsConfig,
    ws: &mut TrajOptWorkspace,
) -> Result<(LinearGaussian, OptInfo), GpsError> {
    optimise_overlapped(quad, dynamics, prev, eta, || (kl_target, ()), cfg, ws)
        .map(|(c, info, ())| (c, info))
}

/// [`optimise`] with the KL bound computed by `target` (returning the bound and a value
/// handed back) while the first round runs: that round's backward and forward pass at the
/// starting eta do not depend on the bound, so the two run in parallel and the result is the
/// same as computing the bound first.
pub fn optimise_overlapped<R: Send>(
    quad: &QuadCost,
    dynamics: &LinearDynamics,
    prev: &LinearGaussian,
    eta: &mut f64,
    target: impl FnOnce() -> (f64, R) + Send,
    cfg: &GpsConfig,
    ws: &mut TrajOptWorkspace,
) -> Result<(LinearGaussian, OptInfo, R), GpsError> {
    check_inputs(quad, dynamics, prev)?;
    if !ws.fits(prev.t, prev.dx, prev.du) {
        *ws = TrajOptWorkspace::new(prev.t, prev.dx, prev.du);
    }
    let mut cur = eta.clamp(cfg.min_eta, cfg.max_eta);
    let mut search = EtaSearch::new(cfg.min_eta, cfg.max_eta);
    let mut cand = std::mem::replace(&mut ws.cand, super::controller::zero_controller(0, 0, 0));
    let mut info = OptInfo {
        kl: f64::NAN,
        kl_target: f64::NAN,
        eta: cur,
        rounds: 0,
        converged: false,
        eta_increases: 0,
    };
    // One round: the backward pass at `cur` (raising it until Q_uu is positive definite),
    // the forward pass, and the KL of the candidate.
    let round = |cur: &mut f64,
                 increases: &mut usize,
                 cand: &mut LinearGaussian,
                 ws: &mut TrajOptWorkspace|
     -> Result<f64, GpsError> {
        let eta0 = *cur;
        let mut del = cfg.eta_increment;
        loop {
            match lqr_backward(quad, dynamics, Some((prev, *cur)), cand, ws) {
                Ok(()) => break,
                Err(t) => {
                    *cur = eta0 + del;
                    del *= 2.0;
                    *increases += 1;
                    if cur.is_nan() || *cur >= cfg.max_eta {
                        return Err(GpsError::EtaDiverged {
                            t,
                            eta: *cur,
                            limit: cfg.max_eta,
                        });
                    }
                }
            }
        }
        forward_pass(cand, dynamics, ws);
        Ok(kl_divergence(cand, prev, ws))
    };
    let (mut first, (kl_target, extra)) = if cfg.eta_rounds > 0 {
        let (r, t) = rayon::join(
            || round(&mut cur, &mut info.eta_increases, &mut cand, ws),
            target,
        );
        (Some(r), t)
    } else {
        (None, target())
    };
    info.kl_target = kl_target;
    let result = (|| {
        for _ in 0..cfg.eta_rounds {
            info.rounds += 1;
            let kl = match first.take() {
                Some(k) => k?,
                None => round(&mut cur, &mut info.eta_increases, &mut cand, ws)?,
            };
            info.kl = kl;
            info.eta = cur;
            let con = kl - kl_target;
            if con.abs() < cfg.kl_tolerance * kl_target {
                info.converged = true;
                break;
            }
            let next = search.next(cur, kl / kl_target);
            if next == cur {
                // Pinned at a bound of the bracket: another round would repeat this one.
                break;
            }
            cur = next;
        }
        Ok(())
    })();
    let out = cand.clone();
    ws.cand = cand;
    result?;
    if !super::controller::is_finite(&out) || !info.kl.is_finite() {
        return Err(GpsError::EtaDiverged {
            t: 0,
            eta: info.eta,
            limit: cfg.max_eta,
        });
    }
    *eta = info.eta;
    Ok((out, info, extra))
}
