//! Costs on the end-effector points and torques, their exact derivatives, and the local
//! quadratic model averaged over samples ([`quadratise`]).
//!
//! The state holds the end-effector points directly (see [`StateLayout`]), so derivatives with
//! respect to the points *are* derivatives with respect to x: no Jacobian, and no dropped
//! second-order kinematics term (the reference goes through the arm Jacobian and takes the
//! second FK derivatives as 0).
//!
//! Per step t, with `d = p(x) - y_t` (points minus targets, m), weights `w_t = w * r_t` (ramp):
//!
//! ```text
//! l_t = 0.5 sum_i wu_i u_i^2                                   torque (wu in 1/(N m)^2)
//!     + sum_terms [ 0.5 l2 sum_i w_i d_i^2 + 0.5 l1 log(alpha + sum_i (w_i d_i)^2) ]
//!     + [t = T-1] 0.5 wv |p_dot|^2                             (optional, off by default)
//! grad_d  = l2 w d + l1 w^2 d / s,                 s = alpha + sum (w d)^2
//! hess_dd = l2 diag(w) + l1 [ diag(w^2)/s - 2 (w^2 d)(w^2 d)^T / s^2 ]   (exact)
//! ```
//!
//! The exact Hessian is indefinite far from the target (the log is concave there); the KL
//! term of the trajectory optimisation keeps Q_uu positive definite (see `traj_opt`).

use crate::sim::StateLayout;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::config::CostConfig;
use super::{GpsError, Samples};

/// How the point weights ramp over the horizon (reference `get_ramp_multiplier`); the last
/// step is then multiplied by the term's final multiplier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ramp {
    /// 1 at every step.
    Constant,
    /// (t + 1) / T.
    Linear,
    /// ((t + 1) / T)^2.
    Quadratic,
    /// 0 except 1 at t = T - 1.
    FinalOnly,
}

impl Ramp {
    /// The multiplier of each step t = 0..horizon-1, the last one times `final_multiplier`.
    pub fn multipliers(self, horizon: usize, final_multiplier: f64) -> Vec<f64> {
        let tf = horizon as f64;
        let mut m: Vec<f64> = (0..horizon)
            .map(|t| {
                let s = (t as f64 + 1.0) / tf;
                match self {
                    Ramp::Constant => 1.0,
                    Ramp::Linear => s,
                    Ramp::Quadratic => s * s,
                    Ramp::FinalOnly => {
                        if t + 1 == horizon {
                            1.0
                        } else {
                            0.0
                        }
                    }
                }
            })
            .collect();
        if let Some(last) = m.last_mut() {
            *last *= final_multiplier;
        }
        m
    }
}

#[derive(Debug, Clone, PartialEq)]
struct PointTerm {
    l1: f64,
    l2: f64,
    /// Ramp multiplier per step.
    mult: Vec<f64>,
}

/// A cost over a horizon of T steps: torque + log/l2 point terms (+ optional final velocity).
/// Immutable once built; evaluate with [`Cost::value`] / [`Cost::derivatives`].
#[derive(Debug, Clone, PartialEq)]
pub struct Cost {
    layout: StateLayout,
    horizon: usize,
    torque_weights: Vec<f64>,
    point_weights: Vec<f64>,
    alpha: f64,
    terms: Vec<PointTerm>,
    final_velocity_weight: f64,
    /// Targets, T x point_dims, row-major (m).
    targets: Vec<f64>,
}

/// The derivatives of the cost of one step, as dense blocks.
#[derive(Debug, Clone, PartialEq)]
pub struct CostDerivatives {
    /// Gradient of l with respect to x (dX).
    pub lx: DVector<f64>,
    /// Gradient with respect to u (dU).
    pub lu: DVector<f64>,
    /// Hessian with respect to x (dX x dX).
    pub lxx: DMatrix<f64>,
    /// Hessian with respect to u (dU x dU).
    pub luu: DMatrix<f64>,
    /// Mixed Hessian d^2 l / du dx (dU x dX).
    pub lux: DMatrix<f64>,
}

impl CostDerivatives {
    /// Zeroed buffers for a layout.
    pub fn new(layout: &StateLayout) -> Self {
        CostDerivatives {
            lx: DVector::zeros(layout.dx()),
            lu: DVector::zeros(layout.du()),
            lxx: DMatrix::zeros(layout.dx(), layout.dx()),
            luu: DMatrix::zeros(layout.du(), layout.du()),
            lux: DMatrix::zeros(layout.du(), layout.dx()),
        }
    }
}

impl Cost {
    /// The standard cost `sum_t l(x_t, x_goal)`: every step's target is `goal` (point_dims, m).
    pub fn standard(
        layout: StateLayout,
        cfg: &CostConfig,
        goal: &[f64],
        horizon: usize,
    ) -> Result<Cost, GpsError> {
        if goal.len() != layout.point_dims() {
            return Err(GpsError::Dimension {
                what: "goal points",
                got: goal.len(),
                expected: layout.point_dims(),
            });
        }
        let targets: Vec<f64> = (0..horizon).flat_map(|_| goal.iter().copied()).collect();
        Cost::build(layout, cfg, targets, horizon)
    }

    /// The motion-plan cost `sum_t l(x_t, x_ref_t)`: `refs` holds T rows of point_dims target
    /// coordinates (m), row-major.
    pub fn motion_plan(
        layout: StateLayout,
        cfg: &CostConfig,
        refs: &[f64],
        horizon: usize,
    ) -> Result<Cost, GpsError> {
        if refs.len() != horizon * layout.point_dims() {
            return Err(GpsError::Dimension {
                what: "reference points (T x point_dims)",
                got: refs.len(),
                expected: horizon * layout.point_dims(),
            });
        }
        Cost::build(layout, cfg, refs.to_vec(), horizon)
    }

    fn build(
        layout: StateLayout,
        cfg: &CostConfig,
        targets: Vec<f64>,
        horizon: usize,
    ) -> Result<Cost, GpsError> {
        if horizon == 0 {
            return Err(GpsError::Dimension {
                what: "horizon T",
                got: 0,
                expected: 1,
            });
        }
        if cfg.torque_weights.len() != layout.du() {
            return Err(GpsError::Dimension {
                what: "cost.torque_weights",
                got: cfg.torque_weights.len(),
                expected: layout.du(),
            });
        }
        if cfg.point_weights.len() != layout.point_dims() {
            return Err(GpsError::Dimension {
                what: "cost.point_weights",
                got: cfg.point_weights.len(),
                expected: layout.point_dims(),
            });
        }
        if let Some(bad) = targets.iter().find(|v| !v.is_finite()) {
            return Err(GpsError::Layout {
                why: format!("non-finite target coordinate {bad}"),
            });
        }
        if cfg.alpha.is_nan() || cfg.alpha <= 0.0 {
            return Err(GpsError::Config {
                field: "cost.alpha",
                value: cfg.alpha.to_string(),
                why: "must be positive",
            });
        }
        Ok(Cost {
            layout,
            horizon,
            torque_weights: cfg.torque_weights.clone(),
            point_weights: cfg.point_weights.clone(),
            alpha: cfg.alpha,
            terms: cfg
                .point_terms
                .iter()
                .map(|p| PointTerm {
                    l1: p.l1,
                    l2: p.l2,
                    mult: p.ramp.multipliers(horizon, p.final_multiplier),
                })
                .collect(),
            final_velocity_weight: cfg.final_velocity_weight,
            targets,
        })
    }

    /// The state layout the cost reads.
    pub fn layout(&self) -> &StateLayout {
        &self.layout
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The target points of step t (m).
    pub fn target(&self, t: usize) -> &[f64] {
        let pd = self.layout.point_dims();
        &self.targets[t * pd..(t + 1) * pd]
    }

    /// The cost l(x, u) of step t (x: dX, u: dU).
    pub fn value(&self, t: usize, x: &[f64], u: &[f64]) -> f64 {
        self.eval(t, x, u, None)
    }

    /// The cost of step t and its exact derivatives, written into `d` (no allocation).
    pub fn derivatives(&self, t: usize, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> f64 {
        d.lx.fill(0.0);
        d.lu.fill(0.0);
        d.lxx.fill(0.0);
        d.luu.fill(0.0);
        d.lux.fill(0.0);
        self.eval(t, x, u, Some(d))
    }

    fn eval(&self, t: usize, x: &[f64], u: &[f64], mut der: Option<&mut CostDerivatives>) -> f64 {
        let lay = &self.layout;
        let mut l = 0.0;
        for (i, (&wu, &ui)) in self.torque_weights.iter().zip(u).enumerate() {
            l += 0.5 * wu * ui * ui;
            if let Some(d) = der.as_deref_mut() {
                d.lu[i] += wu * ui;
                d.luu[(i, i)] += wu;
            }
        }
        let tgt = self.target(t);
        let p0 = lay.points();
        for term in &self.terms {
            let m = term.mult[t];
            if m == 0.0 {
                continue;
            }
            // s = alpha + sum (w d)^2
            let mut s = self.alpha;
            let mut sq = 0.0;
            for i in 0..lay.point_dims() {
                let w = self.point_weights[i] * m;
                let di = x[p0 + i] - tgt[i];
                s += (w * di) * (w * di);
                sq += w * di * di;
            }
            l += 0.5 * term.l2 * sq + 0.5 * term.l1 * s.ln();
            if let Some(d) = der.as_deref_mut() {
                for i in 0..lay.point_dims() {
                    let wi = self.point_weights[i] * m;
                    let di = x[p0 + i] - tgt[i];
                    let gi = wi * wi * di;
                    d.lx[p0 + i] += term.l2 * wi * di + term.l1 * gi / s;
                    d.lxx[(p0 + i, p0 + i)] += term.l2 * wi + term.l1 * wi * wi / s;
                    for j in 0..lay.point_dims() {
                        let wj = self.point_weights[j] * m;
                        let gj = wj * wj * (x[p0 + j] - tgt[j]);
                        d.lxx[(p0 + i, p0 + j)] -= 2.0 * term.l1 * gi * gj / (s * s);
                    }
                }
            }
        }
        if self.final_velocity_weight != 0.0 && t + 1 == self.horizon {
            let v0 = lay.point_vels();
            let wv = self.final_velocity_weight;
            for i in 0..lay.point_dims() {
                let v = x[v0 + i];
                l += 0.5 * wv * v * v;
                if let Some(d) = der.as_deref_mut() {
                    d.lx[v0 + i] += wv * v;
                    d.lxx[(v0 + i, v0 + i)] += wv;
                }
            }
        }
        l
    }
}

/// The local quadratic model of the cost, averaged over the samples:
/// `l_t(y) ~ 0.5 y^T C_t y + y^T c_t + cc_t` with `y = [x; u]` (dX + dU).
#[derive(Debug, Clone, PartialEq)]
pub struct QuadCost {
    /// Hessians C_t ((dX+dU) x (dX+dU)), one per step.
    pub c_mat: Vec<DMatrix<f64>>,
    /// Linear terms c_t (dX+dU).
    pub c_vec: Vec<DVector<f64>>,
    /// Constants cc_t.
    pub cc: Vec<f64>,
    /// Total cost sum_t l_t of each sample (the Monte-Carlo objective).
    pub sample_costs: Vec<f64>,
}

impl QuadCost {
    /// Add `weight/2 (u - K_t x - k_t)^T P_t (u - K_t x - k_t)` to every step's model, with
    /// `K_t`, `k_t` and `P_t` (its `inv_cov`) from `policy`: the policy term of the BADMM
    /// variant of guided policy search (the reference's `algorithm_badmm`, cost augmented
    /// with `pol_wt` times the linearised policy's negative log-likelihood, up to its
    /// constant), which draws the trajectory toward what the policy does without giving up
    /// the cost. With `A = [-K, I]`: `C += weight A^T P A`, `c -= weight A^T P k`, `cc +=
    /// weight/2 k^T P k`. `sample_costs` (the task's own objective) are left as they are.
    pub fn add_policy_penalty(
        &mut self,
        policy: &crate::control::LinearGaussian,
        weight: f64,
    ) -> Result<(), GpsError> {
        let (dx, du) = (policy.dx, policy.du);
        if policy.t != self.c_mat.len() {
            return Err(GpsError::Dimension {
                what: "policy-penalty horizon T against the cost model's",
                got: policy.t,
                expected: self.c_mat.len(),
            });
        }
        if let Some(c) = self.c_mat.first().filter(|c| c.nrows() != dx + du) {
            return Err(GpsError::Dimension {
                what: "policy-penalty dX + dU against the cost model's",
                got: dx + du,
                expected: c.nrows(),
            });
        }
        for t in 0..policy.t {
            let (k, kv, p) = (&policy.k_mat[t], &policy.k_vec[t], &policy.inv_cov[t]);
            let pk = p * k; // P K (dU x dX)
            let pkv = p * kv; // P k (dU)
            let c = &mut self.c_mat[t];
            let ktpk = k.transpose() * &pk;
            for i in 0..dx {
                for j in 0..dx {
                    c[(i, j)] += weight * ktpk[(i, j)];
                }
            }
            for i in 0..du {
                for j in 0..dx {
                    c[(dx + i, j)] -= weight * pk[(i, j)];
                    c[(j, dx + i)] -= weight * pk[(i, j)];
                }
                for j in 0..du {
                    c[(dx + i, dx + j)] += weight * p[(i, j)];
                }
            }
            let ktpkv = k.transpose() * &pkv;
            let cv = &mut self.c_vec[t];
            for i in 0..dx {
                cv[i] += weight * ktpkv[i];
            }
            for i in 0..du {
                cv[dx + i] -= weight * pkv[i];
            }
            self.cc[t] += 0.5 * weight * kv.dot(&pkv);
        }
        Ok(())
    }

    /// Mean over samples of the total cost.
    pub fn mean_cost(&self) -> f64 {
        self.sample_costs.iter().sum::<f64>() / self.sample_costs.len().max(1) as f64
    }
}

/// Quadratise `cost` around every sample and average (reference `compute_costs`): per sample,
/// `C = H`, `c = g - H y`, `cc = l - g.y + 0.5 y.H.y` with `y` the sample's (x_t, u_t).
pub fn quadratise(cost: &Cost, samples: &Samples) -> Result<QuadCost, GpsError> {
    let lay = cost.layout();
    samples.check_dims(lay.dx(), lay.du())?;
    if samples.t != cost.horizon() {
        return Err(GpsError::Dimension {
            what: "sample horizon T vs cost horizon",
            got: samples.t,
            expected: cost.horizon(),
        });
    }
    let (dx, du) = (lay.dx(), lay.du());
    let n = dx + du;
    let inv_n = 1.0 / samples.n as f64;
    let mut out = QuadCost {
        c_mat: vec![DMatrix::zeros(n, n); samples.t],
        c_vec: vec![DVector::zeros(n); samples.t],
        cc: vec![0.0; samples.t],
        sample_costs: vec![0.0; samples.n],
    };
    let mut d = CostDerivatives::new(lay);
    let mut h = DMatrix::zeros(n, n);
    let mut g = DVector::zeros(n);
    let mut y = DVector::zeros(n);
    let mut hy = DVector::zeros(n);
    for s in 0..samples.n {
        for t in 0..samples.t {
            let x = samples.x(s, t);
            let u = samples.u(s, t);
            let l = cost.derivatives(t, x, u, &mut d);
            out.sample_costs[s] += l;
            h.view_mut((0, 0), (dx, dx)).copy_from(&d.lxx);
            h.view_mut((dx, dx), (du, du)).copy_from(&d.luu);
            h.view_mut((dx, 0), (du, dx)).copy_from(&d.lux);
            h.view_mut((0, dx), (dx, du)).tr_copy_from(&d.lux);
            g.rows_mut(0, dx).copy_from(&d.lx);
            g.rows_mut(dx, du).copy_from(&d.lu);
            y.as_mut_slice()[..dx].copy_from_slice(x);
            y.as_mut_slice()[dx..].copy_from_slice(u);
            hy.gemv(1.0, &h, &y, 0.0);
            out.c_mat[t].zip_apply(&h, |a, b| *a += inv_n * b);
            out.c_vec[t].axpy(inv_n, &g, 1.0);
            out.c_vec[t].axpy(-inv_n, &hy, 1.0);
            out.cc[t] += inv_n * (l - g.dot(&y) + 0.5 * y.dot(&hy));
        }
    }
    Ok(out)
}
