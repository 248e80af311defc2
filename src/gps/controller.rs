//! [`TrajDistr`]: the numbers of a time-varying linear-Gaussian controller as the trajectory
//! optimiser produces and consumes them, and the reference's initial controllers.
//!
//! `u_t ~ N(K_t x_t + k_t, Sigma_t)`, sampled as `u = K x + k + L eps` with `Sigma = L L^T`
//! (L lower). The simulator's `control::LinearGaussian` is the policy that runs these numbers
//! in a rollout; this struct is the optimiser's side of the boundary.

use nalgebra::{DMatrix, DVector};

use super::config::InitConfig;
use super::cost::QuadCost;
use super::dynamics::LinearDynamics;
use super::linalg::{cholesky_in_place, cholesky_inverse_into};
use super::traj_opt::{TrajOptWorkspace, lqr_backward};
use super::GpsError;

/// Gains, biases and action covariances of a time-varying linear-Gaussian controller over T
/// steps (torques in N m, covariances in (N m)^2).
#[derive(Debug, Clone, PartialEq)]
pub struct TrajDistr {
    /// State dimension dX.
    pub dx: usize,
    /// Action dimension dU.
    pub du: usize,
    /// K_t (dU x dX).
    pub gain: Vec<DMatrix<f64>>,
    /// k_t (dU).
    pub bias: Vec<DVector<f64>>,
    /// Sigma_t (dU x dU).
    pub cov: Vec<DMatrix<f64>>,
    /// Lower Cholesky factor L_t of Sigma_t.
    pub chol: Vec<DMatrix<f64>>,
    /// Sigma_t^-1 (the precision).
    pub inv_cov: Vec<DMatrix<f64>>,
}

impl TrajDistr {
    /// A zero controller with identity covariance (a buffer to be overwritten).
    pub fn zeros(horizon: usize, dx: usize, du: usize) -> TrajDistr {
        TrajDistr {
            dx,
            du,
            gain: vec![DMatrix::zeros(du, dx); horizon],
            bias: vec![DVector::zeros(du); horizon],
            cov: vec![DMatrix::identity(du, du); horizon],
            chol: vec![DMatrix::identity(du, du); horizon],
            inv_cov: vec![DMatrix::identity(du, du); horizon],
        }
    }

    /// Build from gains, biases and covariances, computing factors and precisions; fails if a
    /// covariance is not positive definite or sizes disagree.
    pub fn from_parts(gain: Vec<DMatrix<f64>>, bias: Vec<DVector<f64>>, cov: Vec<DMatrix<f64>>) -> Result<TrajDistr, GpsError> {
        let horizon = gain.len();
        if horizon == 0 || bias.len() != horizon || cov.len() != horizon {
            return Err(GpsError::Controller {
                why: format!(
                    "gain, bias and covariance counts differ or are zero: {}, {}, {}",
                    horizon,
                    bias.len(),
                    cov.len()
                ),
            });
        }
        let (du, dx) = gain[0].shape();
        let mut chol = Vec::with_capacity(horizon);
        let mut inv = Vec::with_capacity(horizon);
        for t in 0..horizon {
            if gain[t].shape() != (du, dx) || bias[t].len() != du || cov[t].shape() != (du, du) {
                return Err(GpsError::Controller {
                    why: format!("step {t}: sizes differ from step 0 (dU = {du}, dX = {dx})"),
                });
            }
            let mut l = cov[t].clone();
            if !cholesky_in_place(&mut l) {
                return Err(GpsError::Controller {
                    why: format!("step {t}: action covariance is not positive definite"),
                });
            }
            let mut p = DMatrix::zeros(du, du);
            cholesky_inverse_into(&l, &mut p);
            chol.push(l);
            inv.push(p);
        }
        Ok(TrajDistr {
            dx,
            du,
            gain,
            bias,
            cov,
            chol,
            inv_cov: inv,
        })
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.gain.len()
    }

    /// `u = K_t x + k_t + L_t eps` into `u` (dU); `eps` standard-normal (dU), zeros for the mean.
    pub fn act(&self, t: usize, x: &[f64], eps: &[f64], u: &mut [f64]) {
        for i in 0..self.du {
            let mut s = self.bias[t][i];
            for (j, xj) in x.iter().enumerate() {
                s += self.gain[t][(i, j)] * xj;
            }
            for (j, ej) in eps.iter().enumerate().take(i + 1) {
                s += self.chol[t][(i, j)] * ej;
            }
            u[i] = s;
        }
    }

    /// True when every number is finite.
    pub fn is_finite(&self) -> bool {
        let f = |m: &DMatrix<f64>| m.iter().all(|v| v.is_finite());
        self.gain.iter().all(f)
            && self.cov.iter().all(f)
            && self.chol.iter().all(f)
            && self.inv_cov.iter().all(f)
            && self.bias.iter().all(|b| b.iter().all(|v| v.is_finite()))
    }
}

/// The reference's `init_pd`: `K = -g [I, c I, 0]` on the joint angles (first dU entries of x)
/// and velocities (next dU), `k = -K x0`, constant over T steps, so the mean action holds the
/// start state; covariance `initial_variance I`.
pub fn init_pd(x0: &[f64], du: usize, horizon: usize, cfg: &InitConfig) -> Result<TrajDistr, GpsError> {
    let dx = x0.len();
    if dx < 2 * du {
        return Err(GpsError::Dimension {
            what: "state dimension for init_pd (needs q and qd of dU each)",
            got: dx,
            expected: 2 * du,
        });
    }
    let mut k = DMatrix::zeros(du, dx);
    for i in 0..du {
        k[(i, i)] = -cfg.pd_gain;
        k[(i, du + i)] = -cfg.pd_gain * cfg.velocity_multiplier;
    }
    let bias = -(&k * DVector::from_column_slice(x0));
    TrajDistr::from_parts(
        vec![k; horizon],
        vec![bias; horizon],
        vec![DMatrix::identity(du, du) * cfg.initial_variance; horizon],
    )
}

/// The reference's `init_lqr`: LQR on guessed double-integrator dynamics (`qdd = acc_i u_i`
/// with `acc` the inverse effective inertias, e.g. 1 / [3.09, 1.08, ...]) for the cost
/// `0.5 [q - q0; qd - qd0; u]^T diag(s, s sv, u-weight 1) [..] / variance` (x `final_weight`
/// at the last step), holding the start state. Action covariance = Q_uu^-1.
pub fn init_lqr(x0: &[f64], acc: &[f64], horizon: usize, dt: f64, cfg: &InitConfig) -> Result<TrajDistr, GpsError> {
    let dx = x0.len();
    let du = acc.len();
    if dx < 2 * du || horizon == 0 {
        return Err(GpsError::Dimension {
            what: "state dimension for init_lqr (needs q and qd of dU each)",
            got: dx,
            expected: 2 * du,
        });
    }
    let n = dx + du;
    let mut f = DMatrix::zeros(dx, n);
    for i in 0..du {
        f[(i, i)] = 1.0;
        f[(i, du + i)] = dt;
        f[(i, dx + i)] = dt * dt * acc[i];
        f[(du + i, du + i)] = 1.0;
        f[(du + i, dx + i)] = dt * acc[i];
    }
    let dyn_ = LinearDynamics {
        dx,
        du,
        f_mat: vec![f; horizon.saturating_sub(1)],
        f_vec: vec![DVector::zeros(dx); horizon.saturating_sub(1)],
        cov: vec![DMatrix::zeros(dx, dx); horizon.saturating_sub(1)],
        x0_mean: DVector::from_column_slice(x0),
        x0_cov: DMatrix::zeros(dx, dx),
    };
    let mut diag = DVector::zeros(n);
    for i in 0..du {
        diag[i] = cfg.lqr_stiffness;
        diag[du + i] = cfg.lqr_stiffness * cfg.lqr_stiffness_vel;
        diag[dx + i] = 1.0;
    }
    let c = DMatrix::from_diagonal(&diag) / cfg.lqr_variance;
    let mut y0 = DVector::zeros(n);
    y0.rows_mut(0, dx).copy_from_slice(x0);
    let cv = -(&c * &y0);
    let mut quad = QuadCost {
        c_mat: vec![c.clone(); horizon],
        c_vec: vec![cv.clone(); horizon],
        cc: vec![0.0; horizon],
        sample_costs: vec![],
    };
    if let (Some(cm), Some(cvl)) = (quad.c_mat.last_mut(), quad.c_vec.last_mut()) {
        *cm *= cfg.lqr_final_weight;
        *cvl *= cfg.lqr_final_weight;
    }
    let mut out = TrajDistr::zeros(horizon, dx, du);
    let mut ws = TrajOptWorkspace::new(horizon, dx, du);
    lqr_backward(&quad, &dyn_, None, &mut out, &mut ws)
        .map_err(|t| GpsError::Controller { why: format!("init_lqr: Q_uu not positive definite at step {t}") })?;
    Ok(out)
}
