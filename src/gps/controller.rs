//! The reference's initial controllers for the vanilla method (`init_pd`, `init_lqr`) as
//! [`LinearGaussian`] controllers, and small helpers on that type.
//!
//! `u_t ~ N(K_t x_t + k_t, Sigma_t)`, sampled as `u = K x + k + L eps` with `Sigma = L L^T`
//! (L lower); see [`crate::control::LinearGaussian`].

use nalgebra::{DMatrix, DVector};

use super::GpsError;
use super::config::InitConfig;
use super::cost::QuadCost;
use super::dynamics::LinearDynamics;
use super::traj_opt::{TrajOptWorkspace, lqr_backward};
use crate::control::LinearGaussian;

/// A zero controller with identity covariance over T steps (a buffer to be overwritten by
/// the backward pass).
pub fn zero_controller(horizon: usize, dx: usize, du: usize) -> LinearGaussian {
    LinearGaussian {
        t: horizon,
        dx,
        du,
        k_mat: vec![DMatrix::zeros(du, dx); horizon],
        k_vec: vec![DVector::zeros(du); horizon],
        cov: vec![DMatrix::identity(du, du); horizon],
        chol: vec![DMatrix::identity(du, du); horizon],
        inv_cov: vec![DMatrix::identity(du, du); horizon],
        servo: None,
    }
}

/// True when every number of the controller is finite.
pub fn is_finite(c: &LinearGaussian) -> bool {
    let f = |m: &DMatrix<f64>| m.iter().all(|v| v.is_finite());
    c.k_mat.iter().all(f)
        && c.cov.iter().all(f)
        && c.chol.iter().all(f)
        && c.inv_cov.iter().all(f)
        && c.k_vec.iter().all(|b| b.iter().all(|v| v.is_finite()))
}

fn build(
    k_mat: Vec<DMatrix<f64>>,
    k_vec: Vec<DVector<f64>>,
    cov: Vec<DMatrix<f64>>,
) -> Result<LinearGaussian, GpsError> {
    LinearGaussian::new(k_mat, k_vec, cov).map_err(|e| GpsError::Controller { why: e.to_string() })
}

/// The reference's `init_pd`: `K = -g [I, c I, 0]` on the joint angles (first dU entries of x)
/// and velocities (next dU), `k = -K x0`, constant over T steps, so the mean action holds the
/// start state; covariance `initial_variance I`.
pub fn init_pd(
    x0: &[f64],
    du: usize,
    horizon: usize,
    cfg: &InitConfig,
) -> Result<LinearGaussian, GpsError> {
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
    build(
        vec![k; horizon],
        vec![bias; horizon],
        vec![DMatrix::identity(du, du) * cfg.initial_variance; horizon],
    )
}

/// The reference's `init_lqr`: LQR on guessed double-integrator dynamics (`qdd = acc_i u_i`
/// with `acc` the inverse effective inertias, e.g. 1 / [3.09, 1.08, ...]) for the cost
/// `0.5 [q - q0; qd - qd0; u]^T diag(s, s sv, u-weight 1) [..] / variance` (x `final_weight`
/// at the last step), holding the start state. Action covariance = Q_uu^-1.
pub fn init_lqr(
    x0: &[f64],
    acc: &[f64],
    horizon: usize,
    dt: f64,
    cfg: &InitConfig,
) -> Result<LinearGaussian, GpsError> {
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
    let mut out = zero_controller(horizon, dx, du);
    let mut ws = TrajOptWorkspace::new(horizon, dx, du);
    lqr_backward(&quad, &dyn_, None, &mut out, &mut ws).map_err(|t| GpsError::Controller {
        why: format!("init_lqr: Q_uu not positive definite at step {t}"),
    })?;
    Ok(out)
}
