//! Guided-policy-search mathematics: the iLQG policy search with learned time-varying
//! linear-Gaussian dynamics of Levine & Abbeel, as the paper uses it (Sec. III-B, IV) and as
//! the reference implementation (cbfinn/gps, `python/gps/`) computes it.
//!
//! One iteration, assembled by the caller from these plain functions (or by
//! [`IlqgState::iterate`]):
//!
//! 1. [`DynamicsPrior::update`]: pool the newest trajectories, refit the Gaussian mixture by EM
//!    (seeded from [`crate::seed`] with `Purpose::Gmm`, warm-started from the previous fit).
//! 2. [`fit_dynamics`]: per step, `x_{t+1} ~ N(F_t [x_t; u_t] + f_t, Sigma_t)` from the
//!    normal-inverse-Wishart posterior whose prior is the mixture evaluated on the step's points.
//! 3. [`quadratise`]: the local quadratic model of the [`Cost`] averaged over the samples.
//! 4. [`optimise`]: the KL-constrained LQR backward pass, the forward pass of state moments,
//!    and the search for the Lagrange multiplier eta with KL(new || prev) ~ epsilon.
//! 5. [`step_mult_update`]: the step multiplier from predicted vs actual improvement
//!    (Laplace estimates, [`estimate_cost`]).
//!
//! Sample arrays are `N x T x dX` and `N x T x dU` ([`Samples`]); nothing here runs the
//! simulator, draws exploration noise, or does I/O.
//!
//! ## Quirks of the reference, and our choices
//!
//! | quirk of the reference | our choice | why |
//! |---|---|---|
//! | keeps `max_samples - 1` trajectories for the prior (start index `N - max + 1`) | keep exactly `dynamics.max_trajectories` (20) | off-by-one; the setting should mean what it says |
//! | the mixture's point count `N` (hence `n0 = (N - 2 - D)/N`) is frozen at the first, cold fit; warm starts keep it | recompute `N` from the current pool at every update; `n0` floored at 0 | the prior's confidence should follow the data it was fitted on; a tiny pool (`N < D + 2`) must not give a negative `n0` |
//! | EM stop test `abs(ll - prev) < 1e-5 prev` never fires when the log-likelihood is negative | relative test `abs(ll - prev) < tol abs(prev)`, and stop when ll decreases (as the reference) except right after a re-seed | otherwise every update runs all 100 iterations |
//! | EM's initial covariance is `diff diff^T / K` (divided by the number of clusters) | divide by the cluster's point count (the sample covariance) | `1/K` is a unit slip that makes initial clusters K-dependent |
//! | cold EM assigns every point to a uniformly random cluster | K distinct random points (stream `Purpose::Gmm`) as seeds, each point joins the nearest | random assignment starts all components at the global mean; EM then needs many iterations to break the symmetry (tested: two blobs are found) |
//! | (speed) EM runs to its tolerance on every update | warm starts stop at a looser relative tolerance (`em_warm_tolerance` 1e-3, cold 1e-5); sparse E-step (Neal & Hinton): a point is re-evaluated only under the components holding more than 1e-10 of it, one gathered matrix product per component; every point under every component at a cold start, every 10th iteration and for a re-seeded component; a warm start keeps the kept trajectories' last responsibilities, copies their last log densities instead of evaluating them again when the last fit ended on an E-step (its parameters are the warm start's), and evaluates only the new trajectories under every component; components' E- and M-steps and the per-step posterior fits run in parallel, bit-identical on any thread count | the prior is refreshed every iteration, and most of its EM iterations would otherwise be spent where nothing changes (`fitbench bench ilqg` measures it) |
//! | clusters that lose all responsibility keep a degenerate covariance | a component with fewer than `min_cluster_points` responsibility is re-seeded at a random pooled point with the pooled covariance (stream `Purpose::Gmm`) | keeps every component meaningful and the fit deterministic |
//! | the conditional dynamics use the *empirical* mean with the *posterior* covariance | posterior mean `(N m + m0 mu0)/(N + m0)` (config `posterior_mean`) | the NIW posterior is used consistently; tested to be closer with the prior |
//! | the initial-state prior adds `Phi` undivided (`Sigma0 += Phi + ...`, with `Phi = dX * var`) | NIW posterior `(N S + m0 V + N m0/(N+m0) dd^T)/(N + m0)` with `m0 = strength`, floored by `initial_state_var`; empirical mean | the reference inflates the start covariance by a factor ~dX/N |
//! | the log/l2 Hessian's outer-product term lacks its factor 2 | exact Hessian (factor 2) | the model must match the cost it claims; the KL term handles the resulting indefiniteness |
//! | step-multiplier change clipped to [0.1, 5] hard-coded | configurable (`min_mult_change`, `max_mult_change`, same defaults) | tunable like the other bounds |
//! | dynamics at the last step are zero matrices | [`LinearDynamics`] holds `T - 1` steps only | there is no transition out of the last step; a zero model would be a silent lie |
//! | steps where a point term's ramp is 0 still add the constant `0.5 l1 log(alpha)` | such steps add nothing | a constant does not change the optimum but makes reported costs misleading |
//! | `kl_step` 0.2 nats per step | 0.5 | a part jammed at the rim needs a larger change of the mean trajectory than 0.2 allows per iteration (`docs/decisions.md`, "The KL step") |
//! | step multiplier floored at 0.01 | 0.1 (`min_step_mult`) | a part jammed at the rim drives the multiplier to its floor, after which the controller hardly changes and stays jammed (`docs/decisions.md`, "The step multiplier's floor, the warm EM and the eta search") |
//! | eta found by geometric bisection in log space | secant steps, then Illinois regula falsi on ln(KL/eps) against ln eta, same bracket and tolerance ([`traj_opt`]) | fewer backward + forward rounds per optimisation (`docs/decisions.md`, "The step multiplier's floor, the warm EM and the eta search"); the result is another eta within the same 10 % of the KL step |
//! | the linear-Gaussian controller's torque, held for each control period, is all the arm gets; the warm start is a PD at the control rate | the warm start runs as a 1 kHz joint servo on the plan (`init.servo_omega`, default 25 rad/s: the `mp-pd` baseline's), the controller learns 20 Hz torques added to it, starting from none | a 20 Hz PD is limited to about 7 rad/s; the stiffer servo holds the part on its reference through torque errors and friction, and its controllers execute again more reliably (`docs/decisions.md`, "A joint servo under the learned torques (`[gps.init] servo_omega`)") |
//! | training stops at the first noise-free success | the successful controllers of up to `polish_iterations` more iterations are rehearsed on a perturbed cell and the best kept ([`polish`]) | one noise-free success is one execution; an operator means a controller that succeeds again |
//!
//! The augmented cost, the backward and forward passes, the KL formula and the
//! step-size rule follow the reference exactly.

pub mod config;
pub mod controller;
pub mod cost;
pub mod dynamics;
pub mod gmm;
pub mod ilqg;
pub mod linalg;
pub mod polish;
pub mod train;
pub mod traj_opt;

pub use config::{
    CostConfig, DEFAULT_SERVO_OMEGA, DynamicsConfig, GpsConfig, InitConfig, MAX_SERVO_OMEGA,
    PointTermConfig,
};
pub use controller::{init_lqr, init_pd, is_finite, zero_controller};
pub use cost::{Cost, CostDerivatives, QuadCost, Ramp, quadratise};
pub use dynamics::{DynamicsPrior, LinearDynamics, fit_dynamics};
pub use gmm::Gmm;
pub use ilqg::{
    Fitted, IlqgBenchReport, IlqgState, IterationInfo, SyntheticSystem, bench_ilqg, estimate_cost,
    step_mult_update,
};
pub use polish::Polish;
pub use train::{
    DEFAULT_REPEATS, Executed, Kept, MP_PD_OMEGA, Method, REHEARSALS, Repeat, Repeats,
    START_LIFT_M, TrainError, TrainIteration, Trainer, TrialSetup, mp_pd_rollout, pd_baseline,
    rehearse, repeat_executions, trial_cell, warm_start_g,
};
pub use traj_opt::{OptInfo, TrajOptWorkspace, optimise};

/// Errors of the policy search; each says what was wrong and how to fix it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpsError {
    /// A sample array does not have N x T x dim values.
    #[error("samples: {what} holds {got} values, expected N={n} x T={t} x {dim} = {}; build the arrays with matching dimensions", n * t * dim)]
    SampleShape {
        /// Which array (X or U).
        what: &'static str,
        /// Values given.
        got: usize,
        /// Samples N.
        n: usize,
        /// Horizon T.
        t: usize,
        /// Per-step dimension.
        dim: usize,
    },
    /// Too few samples for a per-step fit.
    #[error(
        "need at least 2 samples per iteration to fit dynamics, got {n}; collect more rollouts (gps.samples)"
    )]
    TooFewSamples {
        /// Samples given.
        n: usize,
    },
    /// A sample value is NaN or infinite.
    #[error(
        "non-finite value {value} in {what} of sample {sample} at step {t}, index {index}; the rollout diverged: lower the controller gains or the exploration variance"
    )]
    NonFinite {
        /// X or U.
        what: &'static str,
        /// The value.
        value: f64,
        /// Sample index.
        sample: usize,
        /// Time step.
        t: usize,
        /// Component.
        index: usize,
    },
    /// Two inputs disagree in size.
    #[error("dimension mismatch in {what}: got {got}, expected {expected}")]
    Dimension {
        /// What was measured.
        what: &'static str,
        /// Size given.
        got: usize,
        /// Size expected.
        expected: usize,
    },
    /// The state layout does not fit the state.
    #[error("cost layout: {why}; fix the offsets of the point blocks")]
    Layout {
        /// What is wrong.
        why: String,
    },
    /// The task file's `[gps]` table does not read as a [`GpsConfig`].
    #[error(
        "task '{task}', table [gps]: {message}; the fields and their defaults are those of fitbench's GpsConfig (tasks/README.md)"
    )]
    TaskTable {
        /// The task's name.
        task: String,
        /// What the TOML reader said (it names the field).
        message: String,
    },
    /// A configuration value is out of range.
    #[error("gps config field `{field}` = {value}: {why}")]
    Config {
        /// Field name.
        field: &'static str,
        /// Value given.
        value: String,
        /// Allowed range.
        why: &'static str,
    },
    /// Q_uu stayed indefinite up to the eta limit.
    #[error(
        "no positive-definite Q_uu at step {t} even with eta = {eta:e} (limit {limit:e}); the cost or the dynamics fit is badly conditioned: check the cost weights, raise dynamics.regularization, or collect more samples"
    )]
    EtaDiverged {
        /// Step where the Cholesky factorisation failed last.
        t: usize,
        /// eta reached.
        eta: f64,
        /// The limit (max_eta).
        limit: f64,
    },
    /// A joint covariance of the dynamics fit is not positive definite.
    #[error(
        "dynamics fit at step {t}: the (x, u) covariance is not positive definite; raise dynamics.regularization (now {regularization:e}) or add exploration noise"
    )]
    FitSingular {
        /// Step.
        t: usize,
        /// The regularisation used.
        regularization: f64,
    },
    /// The previous controller does not match the horizon or dimensions.
    #[error("controller mismatch: {why}")]
    Controller {
        /// What differs.
        why: String,
    },
}

/// N sampled trajectories of horizon T: states `x` (N x T x dX) and actions `u` (N x T x dU),
/// both flat and row-major (sample, then step, then component).
#[derive(Debug, Clone, PartialEq)]
pub struct Samples {
    /// Number of trajectories N.
    pub n: usize,
    /// Horizon T.
    pub t: usize,
    /// State dimension dX.
    pub dx: usize,
    /// Action dimension dU.
    pub du: usize,
    /// States, N x T x dX.
    pub x: Vec<f64>,
    /// Actions, N x T x dU.
    pub u: Vec<f64>,
}

impl Samples {
    /// Wrap sample arrays, checking their sizes and that every value is finite.
    pub fn new(
        n: usize,
        t: usize,
        dx: usize,
        du: usize,
        x: Vec<f64>,
        u: Vec<f64>,
    ) -> Result<Samples, GpsError> {
        if x.len() != n * t * dx {
            return Err(GpsError::SampleShape {
                what: "X",
                got: x.len(),
                n,
                t,
                dim: dx,
            });
        }
        if u.len() != n * t * du {
            return Err(GpsError::SampleShape {
                what: "U",
                got: u.len(),
                n,
                t,
                dim: du,
            });
        }
        for (what, arr, dim) in [("X", &x, dx), ("U", &u, du)] {
            if let Some(i) = arr.iter().position(|v| !v.is_finite()) {
                return Err(GpsError::NonFinite {
                    what,
                    value: arr[i],
                    sample: i / (t * dim),
                    t: (i / dim) % t,
                    index: i % dim,
                });
            }
        }
        Ok(Samples { n, t, dx, du, x, u })
    }

    /// State of sample `s` at step `t` (dX).
    pub fn x(&self, s: usize, t: usize) -> &[f64] {
        let o = (s * self.t + t) * self.dx;
        &self.x[o..o + self.dx]
    }

    /// Action of sample `s` at step `t` (dU).
    pub fn u(&self, s: usize, t: usize) -> &[f64] {
        let o = (s * self.t + t) * self.du;
        &self.u[o..o + self.du]
    }

    pub(crate) fn check_dims(&self, dx: usize, du: usize) -> Result<(), GpsError> {
        if self.dx != dx {
            return Err(GpsError::Dimension {
                what: "sample state dimension dX",
                got: self.dx,
                expected: dx,
            });
        }
        if self.du != du {
            return Err(GpsError::Dimension {
                what: "sample action dimension dU",
                got: self.du,
                expected: du,
            });
        }
        Ok(())
    }
}
