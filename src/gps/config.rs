//! [`GpsConfig`]: every number of the policy search, with the reference's PR2 defaults.

use serde::{Deserialize, Serialize};

use super::GpsError;
use super::cost::Ramp;

/// Configuration of one iLQG policy search (serde, defaults, unknown fields rejected).
///
/// The defaults are those of the reference implementation's PR2 example (cbfinn/gps,
/// `experiments/pr2_example`), except where the module documentation's quirk table says
/// otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpsConfig {
    /// Rollouts per iteration (default 5).
    pub samples: usize,
    /// iLQG iterations of a training run (default 10).
    pub iterations: usize,
    /// KL step per time step; the bound of an iteration is `kl_step * step_mult * T` (default
    /// 0.5, the reference's 0.2: a part jammed at the rim is freed only by a larger change of
    /// the mean trajectory than 0.2 nats a step allows per iteration).
    pub kl_step: f64,
    /// Lower bound of the step multiplier (default 0.1, the reference's 0.01: at the rim the
    /// actual improvement falls far below the predicted one, and at 0.01 the controller then
    /// hardly changes again).
    pub min_step_mult: f64,
    /// Upper bound of the step multiplier (default 10).
    pub max_step_mult: f64,
    /// Lower clip of the per-iteration step-multiplier change (default 0.1; hard-coded in the reference).
    pub min_mult_change: f64,
    /// Upper clip of the per-iteration step-multiplier change (default 5; hard-coded in the reference).
    pub max_mult_change: f64,
    /// Initial Lagrange multiplier eta of the KL constraint (default 1).
    pub eta_init: f64,
    /// Lower end of the eta bracket (default 1e-8).
    pub min_eta: f64,
    /// Upper end of the eta bracket; beyond it the optimisation gives up (default 1e16).
    pub max_eta: f64,
    /// Rounds of backward + forward pass of the eta search (default 50).
    pub eta_rounds: usize,
    /// Relative KL tolerance of the eta search: stop at |KL - eps| < tol * eps (default 0.1).
    pub kl_tolerance: f64,
    /// First eta increment when Q_uu is not positive definite; doubles on every failure (default 1e-4).
    pub eta_increment: f64,
    /// Dynamics fit and its mixture prior.
    pub dynamics: DynamicsConfig,
    /// Cost weights.
    pub cost: CostConfig,
    /// Initial controller.
    pub init: InitConfig,
    /// Iterations at most after the first noise-free success, each successful controller
    /// rehearsed on a perturbed cell and the one rehearsed best kept
    /// ([`super::Trainer::polish`]): a controller that has succeeded once often fails when
    /// executed again (default 5; 0 = stop at the first success).
    pub polish_iterations: usize,
}

impl Default for GpsConfig {
    fn default() -> Self {
        GpsConfig {
            samples: 5,
            iterations: 10,
            kl_step: 0.5,
            min_step_mult: 0.1,
            max_step_mult: 10.0,
            min_mult_change: 0.1,
            max_mult_change: 5.0,
            eta_init: 1.0,
            min_eta: 1e-8,
            max_eta: 1e16,
            eta_rounds: 50,
            kl_tolerance: 0.1,
            eta_increment: 1e-4,
            dynamics: DynamicsConfig::default(),
            cost: CostConfig::default(),
            init: InitConfig::default(),
            polish_iterations: 5,
        }
    }
}

/// Dynamics fit (normal-inverse-Wishart posterior per step) and its Gaussian-mixture prior.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicsConfig {
    /// Added to the (x, u) block of every joint covariance, and to every mixture covariance
    /// (state units squared; default 1e-6).
    pub regularization: f64,
    /// Newest trajectories kept for the mixture prior (default 20; the reference keeps 19).
    pub max_trajectories: usize,
    /// Most mixture components (default 20).
    pub max_clusters: usize,
    /// Points per mixture component: K = max(2, min(max_clusters, points / this)) (default 40).
    pub min_points_per_cluster: usize,
    /// Most EM iterations per prior update (default 100).
    pub em_iterations: usize,
    /// A cold-started EM stops when the log-likelihood changes by less than this times its
    /// magnitude (default 1e-5).
    pub em_tolerance: f64,
    /// The same for EM warm-started from the previous fit (default 1e-3: the prior is a
    /// regulariser refreshed every iteration, and an EM iteration on the full pool is a large
    /// share of an iLQG iteration; `docs/decisions.md`, "The step multiplier's floor, the warm
    /// EM and the eta search").
    pub em_warm_tolerance: f64,
    /// A component whose responsibilities sum to fewer points than this is re-seeded (default 1).
    pub min_cluster_points: f64,
    /// Prior strength: pseudo-observations of the mixture prior (default 1).
    pub prior_strength: f64,
    /// Floor of the initial-state variance per dimension (default 1e-6).
    pub initial_state_var: f64,
    /// Regress on the posterior mean (N m + m0 mu0)/(N + m0) instead of the empirical mean
    /// (default true; the reference uses the empirical mean).
    pub posterior_mean: bool,
}

impl Default for DynamicsConfig {
    fn default() -> Self {
        DynamicsConfig {
            regularization: 1e-6,
            max_trajectories: 20,
            max_clusters: 20,
            min_points_per_cluster: 40,
            em_iterations: 100,
            em_tolerance: 1e-5,
            em_warm_tolerance: 1e-3,
            min_cluster_points: 1.0,
            prior_strength: 1.0,
            initial_state_var: 1e-6,
            posterior_mean: true,
        }
    }
}

/// One log/l2 term on the end-effector points: `0.5 l2 sum w d^2 + 0.5 l1 log(alpha + sum (w d)^2)`
/// times the ramp multiplier of the step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointTermConfig {
    /// Weight of the log term (1).
    pub l1: f64,
    /// Weight of the squared term (1/m^2).
    pub l2: f64,
    /// Ramp of the weights over t.
    pub ramp: Ramp,
    /// Multiplier of the last step's weights (default 1).
    pub final_multiplier: f64,
}

impl Default for PointTermConfig {
    fn default() -> Self {
        PointTermConfig {
            l1: 1.0,
            l2: 0.0,
            ramp: Ramp::Constant,
            final_multiplier: 1.0,
        }
    }
}

/// Cost weights. Defaults: the reference PR2 example, torque + FK(l1 0.1, l2 1e-4, linear ramp)
/// + FK(l1 1, l2 0, final only, x10), alpha 1e-5, unit point weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CostConfig {
    /// Torque weights wu per joint (1/(N m)^2); default 5e-3 / [3.09, 1.08, 0.393, 0.674, 0.111, 0.152, 0.098].
    pub torque_weights: Vec<f64>,
    /// Per-dimension weights w of the end-effector point coordinates (default all 1).
    pub point_weights: Vec<f64>,
    /// The alpha of the log term (m^2; default 1e-5).
    pub alpha: f64,
    /// The point terms, summed.
    pub point_terms: Vec<PointTermConfig>,
    /// Weight of `0.5 wv |p_dot|^2` on the end-effector point velocities at the last step only
    /// ((s/m)^2; default 0, as the reference).
    pub final_velocity_weight: f64,
}

/// The reference's PR2 torque weights: 5e-3 divided by these per-joint numbers.
pub const PR2_TORQUE_SCALE: [f64; 7] = [3.09, 1.08, 0.393, 0.674, 0.111, 0.152, 0.098];

impl Default for CostConfig {
    fn default() -> Self {
        CostConfig {
            torque_weights: PR2_TORQUE_SCALE.iter().map(|s| 5e-3 / s).collect(),
            point_weights: vec![1.0; 9],
            alpha: 1e-5,
            point_terms: vec![
                PointTermConfig {
                    l1: 0.1,
                    l2: 1e-4,
                    ramp: Ramp::Linear,
                    final_multiplier: 1.0,
                },
                PointTermConfig {
                    l1: 1.0,
                    l2: 0.0,
                    ramp: Ramp::FinalOnly,
                    final_multiplier: 10.0,
                },
            ],
            final_velocity_weight: 0.0,
        }
    }
}

/// Initial controller of the vanilla method (reference `init_pd`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitConfig {
    /// Position gain g of `K = -g [I, c I, 0]` (N m/rad; default 10).
    pub pd_gain: f64,
    /// Velocity multiplier c (s; default 0.01).
    pub velocity_multiplier: f64,
    /// Initial action variance (N m)^2 of the heaviest joint (default 1; the reference's 10 is
    /// for the PR2's torque scale, and jams the peg's first update at the rim:
    /// `docs/decisions.md`, "The initial exploration variance"). The training loop scales it
    /// per joint by (G_j / max G)^2 (see `gps::train`).
    pub initial_variance: f64,
    /// `init_lqr` position stiffness s (default 0.5, the PR2 example).
    pub lqr_stiffness: f64,
    /// `init_lqr` velocity stiffness multiplier sv (default 0.25).
    pub lqr_stiffness_vel: f64,
    /// `init_lqr` weight of the last step (default 50).
    pub lqr_final_weight: f64,
    /// `init_lqr` cost divisor, i.e. the action variance scale (default 1).
    pub lqr_variance: f64,
    /// Natural frequency (rad/s) of the joint servo the PD warm start runs as: a 1 kHz PD on
    /// G tracking the plan (Kp = omega^2 G, Kd = 2 omega G), under which the learned 20 Hz
    /// controller commands torque corrections, starting from none. Default
    /// [`DEFAULT_SERVO_OMEGA`] (25); 0: no servo, the warm start is the 20 Hz PD itself. At
    /// most [`MAX_SERVO_OMEGA`].
    pub servo_omega: f64,
}

/// The stiffest joint servo `init.servo_omega` allows (rad/s): 100, a tenth of where a
/// critically damped PD on one joint stops being stable at the 1 kHz physics step (about
/// 1 / dt), the rest a margin for the arm's coupled joints and its contacts.
pub const MAX_SERVO_OMEGA: f64 = 100.0;

/// The default of `init.servo_omega` (rad/s): the `mp-pd` baseline's servo
/// ([`super::train::MP_PD_OMEGA`], 25), so the untrained controller executes as the baseline
/// does and learning starts from it.
pub const DEFAULT_SERVO_OMEGA: f64 = super::train::MP_PD_OMEGA;

impl Default for InitConfig {
    fn default() -> Self {
        InitConfig {
            pd_gain: 10.0,
            velocity_multiplier: 0.01,
            initial_variance: 1.0,
            lqr_stiffness: 0.5,
            lqr_stiffness_vel: 0.25,
            lqr_final_weight: 50.0,
            lqr_variance: 1.0,
            servo_omega: DEFAULT_SERVO_OMEGA,
        }
    }
}

fn check(ok: bool, field: &'static str, value: f64, why: &'static str) -> Result<(), GpsError> {
    if ok {
        Ok(())
    } else {
        Err(GpsError::Config {
            field,
            value: value.to_string(),
            why,
        })
    }
}

impl GpsConfig {
    /// The task's `[gps]` table over the defaults, checked ([`GpsConfig::validate`]). Unknown
    /// fields are errors that name the field (a misspelt `kl_stepp` must not be ignored).
    pub fn from_task(spec: &crate::task::TaskSpec) -> Result<GpsConfig, GpsError> {
        let cfg: GpsConfig = match &spec.gps {
            None => GpsConfig::default(),
            Some(table) => {
                GpsConfig::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
                    GpsError::TaskTable {
                        task: spec.name.clone(),
                        message: e.to_string(),
                    }
                })?
            }
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check ranges; the error names the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), GpsError> {
        check(
            self.samples >= 2,
            "samples",
            self.samples as f64,
            "need at least 2 rollouts per iteration",
        )?;
        check(
            self.kl_step > 0.0 && self.kl_step.is_finite(),
            "kl_step",
            self.kl_step,
            "must be a positive number",
        )?;
        check(
            self.min_step_mult > 0.0 && self.min_step_mult <= self.max_step_mult,
            "min_step_mult",
            self.min_step_mult,
            "must be positive and at most max_step_mult",
        )?;
        check(
            self.min_mult_change > 0.0 && self.min_mult_change <= self.max_mult_change,
            "min_mult_change",
            self.min_mult_change,
            "must be positive and at most max_mult_change",
        )?;
        check(
            self.min_eta > 0.0 && self.min_eta < self.max_eta && self.max_eta.is_finite(),
            "min_eta",
            self.min_eta,
            "need 0 < min_eta < max_eta < inf",
        )?;
        check(
            self.eta_init > 0.0 && self.eta_init.is_finite(),
            "eta_init",
            self.eta_init,
            "must be a positive number",
        )?;
        check(
            self.kl_tolerance > 0.0 && self.kl_tolerance < 1.0,
            "kl_tolerance",
            self.kl_tolerance,
            "must be in (0, 1)",
        )?;
        check(
            self.eta_increment > 0.0,
            "eta_increment",
            self.eta_increment,
            "must be positive",
        )?;
        let d = &self.dynamics;
        check(
            d.regularization >= 0.0,
            "dynamics.regularization",
            d.regularization,
            "must be >= 0",
        )?;
        check(
            d.max_trajectories >= 2,
            "dynamics.max_trajectories",
            d.max_trajectories as f64,
            "must be at least 2",
        )?;
        check(
            d.max_clusters >= 1,
            "dynamics.max_clusters",
            d.max_clusters as f64,
            "must be at least 1",
        )?;
        check(
            d.min_points_per_cluster >= 1,
            "dynamics.min_points_per_cluster",
            d.min_points_per_cluster as f64,
            "must be at least 1",
        )?;
        check(
            d.prior_strength >= 0.0,
            "dynamics.prior_strength",
            d.prior_strength,
            "must be >= 0",
        )?;
        check(
            d.initial_state_var > 0.0,
            "dynamics.initial_state_var",
            d.initial_state_var,
            "must be positive",
        )?;
        let c = &self.cost;
        check(
            c.alpha > 0.0,
            "cost.alpha",
            c.alpha,
            "must be positive (it keeps the log finite at d = 0)",
        )?;
        for w in c.torque_weights.iter().chain(&c.point_weights) {
            check(
                *w >= 0.0 && w.is_finite(),
                "cost weights",
                *w,
                "weights must be finite and >= 0",
            )?;
        }
        check(
            self.init.initial_variance > 0.0,
            "init.initial_variance",
            self.init.initial_variance,
            "must be positive",
        )?;
        check(
            (0.0..=MAX_SERVO_OMEGA).contains(&self.init.servo_omega),
            "init.servo_omega",
            self.init.servo_omega,
            "must be from 0 (no servo) to 100 rad/s",
        )?;
        Ok(())
    }
}
