//! Controllers: the [`Policy`] trait every rollout is driven by, the time-varying
//! linear-Gaussian controller of iLQG ([`LinearGaussian`]), the PD tracking warm start
//! ([`pd_warm_start`]) and the smoothed exploration noise ([`Noise`]).

#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};

use crate::seed::{Purpose, SeedTree};
use crate::sim::StateLayout;

/// A controller: maps the state x_t (see [`StateLayout`]) and the pre-drawn standard-normal
/// noise eps_t of step t to joint torques u (N m). Must be deterministic given its inputs.
pub trait Policy: Send + Sync {
    /// Write the action of step `t` into `u` (length dU). `eps` has length dU (zeros for a
    /// noise-free action).
    fn act(&self, t: usize, x: &[f64], eps: &[f64], u: &mut [f64]);

    /// The joint servo whose torques the actions are added to at every physics step (None:
    /// the actions are the joint torques).
    fn servo(&self) -> Option<&JointServo> {
        None
    }

    /// Joint angle `j` as this controller's sensors read it (rad) from the true `q`: the
    /// servo reads through the same encoders.
    fn read_joint(&self, _j: usize, q: f64) -> f64 {
        q
    }
}

/// A joint PD closed at the physics rate around a reference trajectory: the servo of a
/// position-controlled arm. A controller that carries one commands torque corrections on top
/// of it at the control rate, and the servo gives the arm the stiffness a 20 Hz loop cannot.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointServo {
    /// Reference joint angles per control step (rad), T rows of n, interpolated linearly
    /// within a period (the last row held).
    pub q: Vec<Vec<f64>>,
    /// Control period of the reference (s).
    pub dt: f64,
    /// Position gains per joint (N m/rad).
    pub kp: Vec<f64>,
    /// Velocity gains per joint (N m s/rad).
    pub kd: Vec<f64>,
}

impl JointServo {
    /// The servo of natural frequency `omega` (rad/s) on each joint's inertia `g` (kg m^2):
    /// Kp = omega^2 G, Kd = 2 omega G, so each joint alone is critically damped.
    pub fn on_inertia(q: Vec<Vec<f64>>, dt: f64, g: &[f64], omega: f64) -> JointServo {
        JointServo {
            q,
            dt,
            kp: g.iter().map(|g| omega * omega * g).collect(),
            kd: g.iter().map(|g| 2.0 * omega * g).collect(),
        }
    }

    /// Whether the servo drives `n` joints at control step `s`: n gains each, and the two
    /// reference rows that step interpolates between of n angles (what [`JointServo::torque`]
    /// indexes; checked per step, so a servo read from a file cannot index past its rows).
    pub fn fits(&self, n: usize, s: usize) -> bool {
        let t = self.q.len();
        let row = |k: usize| self.q.get(k.min(t.saturating_sub(1))).map(Vec::len);
        self.kp.len() == n
            && self.kd.len() == n
            && (t == 0 || (row(s) == Some(n) && row(s + 1) == Some(n)))
    }

    /// The error of a servo that does not [`JointServo::fits`] `n` joints at step `s`.
    pub fn misfit(&self, n: usize, s: usize) -> String {
        let row = self.q.get(s.min(self.q.len().saturating_sub(1)));
        format!(
            "the joint servo has {} position gains, {} velocity gains and {} reference rows \
             ({} angles in control step {s}'s), the arm {n} joints: build it from a plan of \
             this arm (JointServo::on_inertia)",
            self.kp.len(),
            self.kd.len(),
            self.q.len(),
            row.map_or(0, Vec::len)
        )
    }

    /// The torque of joint `i` (N m) at fraction `f` (0 to 1) of control step `s`, at the
    /// read angle `q` (rad) and velocity `qd` (rad/s).
    pub fn torque(&self, s: usize, f: f64, i: usize, q: f64, qd: f64) -> f64 {
        let t = self.q.len();
        if t == 0 {
            return 0.0;
        }
        let a = &self.q[s.min(t - 1)];
        let b = &self.q[(s + 1).min(t - 1)];
        let q_ref = a[i] + (b[i] - a[i]) * f;
        let qd_ref = (b[i] - a[i]) / self.dt;
        self.kp[i] * (q_ref - q) + self.kd[i] * (qd_ref - qd)
    }
}

/// Errors of building controllers.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ControlError {
    /// Dimensions disagree.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        /// Which input.
        what: String,
        /// Expected size.
        expected: usize,
        /// Given size.
        got: usize,
    },
    /// A covariance is not symmetric positive definite.
    #[error(
        "covariance of step {t} is not positive definite; add a diagonal regulariser (e.g. 1e-6 I)"
    )]
    NotPositiveDefinite {
        /// The step.
        t: usize,
    },
    /// A value out of range.
    #[error("{what} = {value}: {why}")]
    Value {
        /// Which input.
        what: String,
        /// The value.
        value: f64,
        /// Why it is wrong.
        why: String,
    },
}

/// A time-varying linear-Gaussian controller u_t ~ N(K_t x_t + k_t, Sigma_t).
///
/// The action is u = K_t x + k_t + L_t eps with L_t the lower Cholesky factor (Sigma_t = L_t
/// L_t^T), which is the reference's `chol(Sigma)^T eps` with its upper factor. The inverse
/// covariance is kept per step for the KL terms of policy search.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinearGaussian {
    /// Horizon T.
    pub t: usize,
    /// dX.
    pub dx: usize,
    /// dU.
    pub du: usize,
    /// Gains K_t (dU x dX each).
    pub k_mat: Vec<DMatrix<f64>>,
    /// Offsets k_t (dU each).
    pub k_vec: Vec<DVector<f64>>,
    /// Covariances Sigma_t (dU x dU).
    pub cov: Vec<DMatrix<f64>>,
    /// Lower Cholesky factors L_t of Sigma_t.
    pub chol: Vec<DMatrix<f64>>,
    /// Inverse covariances Sigma_t^-1.
    pub inv_cov: Vec<DMatrix<f64>>,
    /// The joint servo the actions are added to (None: the actions are the joint torques).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo: Option<JointServo>,
}

impl LinearGaussian {
    /// Build from gains, offsets and covariances (all of length T), factorising each
    /// covariance.
    pub fn new(
        k_mat: Vec<DMatrix<f64>>,
        k_vec: Vec<DVector<f64>>,
        cov: Vec<DMatrix<f64>>,
    ) -> Result<LinearGaussian, ControlError> {
        let t = k_mat.len();
        let (du, dx) = k_mat.first().map(|m| m.shape()).unwrap_or((0, 0));
        for (what, got) in [("offsets k_t", k_vec.len()), ("covariances", cov.len())] {
            if got != t {
                return Err(ControlError::Shape {
                    what: what.into(),
                    expected: t,
                    got,
                });
            }
        }
        let mut chol = Vec::with_capacity(t);
        let mut inv_cov = Vec::with_capacity(t);
        for s in 0..t {
            if k_mat[s].shape() != (du, dx) {
                return Err(ControlError::Shape {
                    what: format!("K_{s} columns"),
                    expected: dx,
                    got: k_mat[s].ncols(),
                });
            }
            if k_vec[s].len() != du || cov[s].shape() != (du, du) {
                return Err(ControlError::Shape {
                    what: format!("k_{s} / Sigma_{s} size"),
                    expected: du,
                    got: k_vec[s].len().min(cov[s].nrows()),
                });
            }
            let c = nalgebra::Cholesky::new(cov[s].clone())
                .ok_or(ControlError::NotPositiveDefinite { t: s })?;
            inv_cov.push(c.inverse());
            chol.push(c.l());
        }
        Ok(LinearGaussian {
            t,
            dx,
            du,
            k_mat,
            k_vec,
            cov,
            chol,
            inv_cov,
            servo: None,
        })
    }
}

impl Policy for LinearGaussian {
    fn act(&self, t: usize, x: &[f64], eps: &[f64], u: &mut [f64]) {
        let s = t.min(self.t.saturating_sub(1));
        let (km, kv, l) = (&self.k_mat[s], &self.k_vec[s], &self.chol[s]);
        for i in 0..self.du {
            let mut a = kv[i];
            for j in 0..self.dx {
                a += km[(i, j)] * x[j];
            }
            for j in 0..=i {
                a += l[(i, j)] * eps[j];
            }
            u[i] = a;
        }
    }

    fn servo(&self) -> Option<&JointServo> {
        self.servo.as_ref()
    }
}

/// The PD tracking warm start as a linear-Gaussian controller:
/// u_t = G [Kp (q*_t - q) + Kd (qd*_t - qd)] + noise, i.e. K_t = -G [Kp I, Kd I, 0] and
/// k_t = G (Kp q*_t + Kd qd*_t), with covariance `variance` I (N^2 m^2).
///
/// `q_ref` and `qd_ref` are T rows of n (rad, rad/s); `g` is the diagonal of G (kg m^2);
/// kp (1/s^2) and kd (1/s) are the gains after G.
pub fn pd_warm_start(
    q_ref: &[Vec<f64>],
    qd_ref: &[Vec<f64>],
    kp: f64,
    kd: f64,
    g: &[f64],
    layout: StateLayout,
    variance: f64,
) -> Result<LinearGaussian, ControlError> {
    let n = layout.dof;
    if g.len() != n {
        return Err(ControlError::Shape {
            what: "G diagonal".into(),
            expected: n,
            got: g.len(),
        });
    }
    if qd_ref.len() != q_ref.len() {
        return Err(ControlError::Shape {
            what: "qd_ref rows".into(),
            expected: q_ref.len(),
            got: qd_ref.len(),
        });
    }
    if !(variance.is_finite() && variance > 0.0) {
        return Err(ControlError::Value {
            what: "variance".into(),
            value: variance,
            why: "must be > 0 (N^2 m^2); use a tiny value such as 1e-8 for a noise-free PD".into(),
        });
    }
    let (mut km, mut kv, mut cov) = (Vec::new(), Vec::new(), Vec::new());
    for (s, (q, qd)) in q_ref.iter().zip(qd_ref).enumerate() {
        if q.len() != n || qd.len() != n {
            return Err(ControlError::Shape {
                what: format!("reference row {s}"),
                expected: n,
                got: q.len().min(qd.len()),
            });
        }
        let mut k = DMatrix::zeros(n, layout.dx());
        let mut o = DVector::zeros(n);
        for i in 0..n {
            k[(i, layout.q() + i)] = -g[i] * kp;
            k[(i, layout.qd() + i)] = -g[i] * kd;
            o[i] = g[i] * (kp * q[i] + kd * qd[i]);
        }
        km.push(k);
        kv.push(o);
        cov.push(DMatrix::identity(n, n) * variance);
    }
    LinearGaussian::new(km, kv, cov)
}

/// Add the feed-forward of the joints' viscous damping to a tracking controller:
/// k_t += D qd*_t, so that u_t = G [Kp (q*_t - q) + Kd (qd*_t - qd)] + D qd*_t.
///
/// Why: the arm's joints have viscous damping (the PR2's URDF: 10 N m s/rad on the shoulder
/// pan and lift), and the 20 Hz PD alone then lags by D qd* / (G Kp), mostly sideways because
/// the lag is in the two shoulder joints, so the part reaches the hole off the line. The robot
/// knows its damping from its model as it knows gravity (which the inner loop compensates), so
/// it feeds it forward (`docs/decisions.md`, "The damping feed-forward"). `damping` is one value
/// per joint (N m s/rad).
pub fn add_damping_feedforward(
    c: &mut LinearGaussian,
    qd_ref: &[Vec<f64>],
    damping: &[f64],
) -> Result<(), ControlError> {
    if damping.len() != c.du {
        return Err(ControlError::Shape {
            what: "damping".into(),
            expected: c.du,
            got: damping.len(),
        });
    }
    if qd_ref.len() != c.t {
        return Err(ControlError::Shape {
            what: "qd_ref rows".into(),
            expected: c.t,
            got: qd_ref.len(),
        });
    }
    for (kv, qd) in c.k_vec.iter_mut().zip(qd_ref) {
        for (i, d) in damping.iter().enumerate() {
            kv[i] += d * qd.get(i).copied().unwrap_or(0.0);
        }
    }
    Ok(())
}

/// Exploration noise of one rollout: T x dU numbers, row t is eps_t.
#[derive(Debug, Clone, PartialEq)]
pub struct Noise {
    /// Horizon T.
    pub t: usize,
    /// dU.
    pub du: usize,
    /// Row-major T x dU.
    pub data: Vec<f64>,
}

impl Noise {
    /// No noise (all zeros).
    pub fn zeros(t: usize, du: usize) -> Noise {
        Noise {
            t,
            du,
            data: vec![0.0; t * du],
        }
    }

    /// eps_t.
    pub fn row(&self, t: usize) -> &[f64] {
        &self.data[t * self.du..(t + 1) * self.du]
    }

    /// Draw the noise of one rollout from the stream `Exploration` at `path` of `tree`: T x dU
    /// standard normals, each action dimension smoothed by a Gaussian filter of std
    /// `smooth_std` steps (reflecting borders, kernel truncated at 4 std, as scipy's
    /// `gaussian_filter1d`), then rescaled to unit sample std (population variance) per
    /// dimension, as in the reference implementation. `smooth_std = 0` skips the smoothing.
    pub fn draw(tree: &SeedTree, path: &[u64], t: usize, du: usize, smooth_std: f64) -> Noise {
        let mut rng = tree.rng(Purpose::Exploration, path);
        let mut data = vec![0.0; t * du];
        for v in data.iter_mut() {
            *v = StandardNormal.sample(&mut rng);
        }
        if t > 1 {
            let mut col = vec![0.0; t];
            let mut out = vec![0.0; t];
            let kernel = gaussian_kernel(smooth_std);
            let r = (kernel.len() / 2) as isize;
            for j in 0..du {
                for s in 0..t {
                    col[s] = data[s * du + j];
                }
                for s in 0..t as isize {
                    let mut a = 0.0;
                    for (k, w) in kernel.iter().enumerate() {
                        a += w * col[reflect(s + k as isize - r, t)];
                    }
                    out[s as usize] = a;
                }
                let mean = out.iter().sum::<f64>() / t as f64;
                let var = out.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / t as f64;
                let scale = if var > 0.0 { 1.0 / var.sqrt() } else { 1.0 };
                for s in 0..t {
                    data[s * du + j] = out[s] * scale;
                }
            }
        }
        Noise { t, du, data }
    }
}

/// Normalised Gaussian kernel of std `sd` (steps), radius round(4 sd); [1] for sd <= 0.
fn gaussian_kernel(sd: f64) -> Vec<f64> {
    if sd.is_nan() || sd <= 0.0 {
        return vec![1.0];
    }
    let r = (4.0 * sd + 0.5) as isize;
    let mut k: Vec<f64> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / sd).powi(2)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// scipy's `reflect` border: (d c b a | a b c d | d c b a). Public for the tests in
/// tests/it only.
#[doc(hidden)]
pub fn reflect(mut i: isize, n: usize) -> usize {
    let n = n as isize;
    loop {
        if i < 0 {
            i = -i - 1;
        } else if i >= n {
            i = 2 * n - i - 1;
        } else {
            return i as usize;
        }
    }
}
