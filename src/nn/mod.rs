//! The neural-network policies: the soft-attention network over the motion plan (the paper's
//! section IV-C) and the plain MLP baseline, trained by behavioural cloning of iLQG
//! controllers, stored as safetensors, and rolled out as a [`crate::control::Policy`].
//!
//! ## The attention network
//!
//! Inputs: the state x = [q (n), qd (n), p (9), pd (9)] ([`crate::sim::StateLayout`]), the
//! reference trajectory s_0..s_{T-1} (the three end-effector points of the plan,
//! [`crate::plan::Reference::ee`], 9 numbers each, m) and the 0-based step t.
//!
//! 1. Window: s^i = s_{clip(t+i, 0, T-1)} for i = -k..k (2k+1 points).
//! 2. Directions d^i = s^i - p (9 each, m): the reference relative to the current points.
//! 3. Attention MLP on (d^{-k}..d^k, pd) (9 (2k+1) + 9 inputs) -> 2k+1 logits -> softmax w.
//! 4. Attended direction d_a = sum_i w_i d^i (9, m).
//! 5. Action MLP on (q, qd, p, pd, d_a) (2n + 27 inputs) -> u (n, N m).
//!
//! The plain MLP baseline (the policy of guided policy search before the paper) is the action
//! MLP on the state alone (2n + 18 inputs); it sees neither the plan nor t.
//!
//! ## Normalisation
//!
//! The inputs span six orders of magnitude (direction components of a millimetre, torques of
//! 30 N m), so every network carries a [`Normalization`] fitted on its training data (the
//! training split of the first [`train_bc`] call, then kept so that fine-tuning does not
//! change the function the weights mean):
//!
//! * state: x_n = (x - mean_x) / std_x per feature (32 for 7 DoF);
//! * directions: d_n = d / rms_d per coordinate (9: the three points' x, y, z), the rms taken
//!   over all window offsets and samples. No mean is subtracted, so d = 0 still means "on the
//!   reference"; d_a is formed from the normalised d_n, which is the same as normalising d_a;
//! * actions: the network outputs u_n and u = mean_u + std_u u_n per joint; the cloning loss
//!   is the mean squared error in these normalised units (1.0 = always predicting the mean).
//!
//! Every std is floored at [`BcConfig::std_floor`] (in the feature's SI unit) so a feature that
//! hardly varies in the training data (a joint that does not move) cannot blow up at test time.
//!
//! ## Determinism
//!
//! Initial weights are drawn from the [`crate::seed::SeedTree`] (Glorot-uniform weights, zero
//! biases, as TensorFlow's dense layers), never from candle's unseeded initialisers; the
//! validation split and the minibatch order too. Training runs on flat buffers on the calling
//! thread (the forward and backward passes and Adam of `backprop.rs`, every sum in a fixed
//! order), and the candle forward's matrix products are fitbench's own single-threaded op. So
//! training gives bit-identical weights on any thread count (`RAYON_NUM_THREADS` or
//! `--threads`); `tests/it/nn_determinism.rs` checks it in subprocesses.
//!
//! ## Speed
//!
//! Rollouts call the policy 100 times each from rayon threads: [`NetPolicy`] runs a plain-Rust
//! f64 forward pass on weights extracted once ([`PlainNet`]), which equals the candle forward
//! to rounding and is much faster than a candle call per action. Training does not use candle's
//! autograd either, whose step on these sizes goes mostly to allocating tensors and waking its
//! worker pool (`docs/decisions.md`, "Training without autograd"; `fitbench bench nn` times
//! the step).

#![allow(clippy::needless_range_loop)]

mod backprop;
pub mod bench;
mod io;
mod net;
mod ops;
mod plain;
mod train;

pub use net::{Net, NetDType, NetForward, NetInputs, Normalization, window_directions};
pub use plain::{NetPolicy, PlainNet};
pub use train::{
    BcConfig, BcData, BcEpoch, BcLoss, BcReport, BcRollout, BcStop, NamedGradients,
    cloning_gradient, train_bc,
};

use serde::{Deserialize, Serialize};

/// Which network: the paper's attention over the reference, or the plain MLP baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum NetKind {
    /// Soft attention over the reference window, then the action MLP (section IV-C).
    #[default]
    Attention,
    /// The action MLP on the state alone (no reference, no t).
    Mlp,
}

impl NetKind {
    /// `"attention"` or `"mlp"`.
    pub fn name(self) -> &'static str {
        match self {
            NetKind::Attention => "attention",
            NetKind::Mlp => "mlp",
        }
    }
}

/// The nonlinearity between hidden layers (the output layers of both MLPs are linear).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// max(0, z).
    #[default]
    Relu,
    /// tanh(z) (smooth: finite differences and second-order checks).
    Tanh,
}

impl Activation {
    /// Apply to one value.
    #[inline]
    pub fn apply(self, z: f64) -> f64 {
        match self {
            Activation::Relu => z.max(0.0),
            Activation::Tanh => z.tanh(),
        }
    }
}

/// The architecture of a policy network (serde, to nest as `[nn]` in a task file). It does not fix
/// the number type: [`Net::new`] takes f32 (training default) or f64 (gradient checks).
///
/// Sizes, and why: the action MLP maps 41 inputs (7 DoF: q, qd 7 each, p, pd, d_a 9 each) to
/// 7 torques. The controllers it imitates are time-varying linear (u = K_t x + k_t) per
/// condition, so the function is close to piecewise-linear in the state with a gain schedule
/// set by the attended direction, for which two ReLU layers suffice (their width:
/// `action_hidden`). The attention MLP maps 108 inputs (11 directions x 9 + pd) to 11 logits; it
/// only has to rank window points by how far ahead they are along the velocity, so two layers
/// of 64 (~12k parameters) suffice. Torques of up to ~30 N m and directions of millimetres are
/// brought to unit scale by the [`Normalization`], not by the layer sizes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetConfig {
    /// `attention` (default) or `mlp` (the baseline on the state alone).
    pub kind: NetKind,
    /// Half-width k of the reference window: 2k+1 points around t. Default 5 (the paper's).
    /// At most 50.
    pub k: usize,
    /// Hidden layer widths of the attention MLP (directions and pd -> logits). Default
    /// [64, 64]; empty = linear logits. Unused by `mlp`.
    pub attention_hidden: Vec<usize>,
    /// Hidden layer widths of the action MLP (state and d_a -> torques). Default [256, 256]:
    /// [128, 128] generalized worse (`docs/decisions.md`, "The action MLP's width"); empty = a
    /// linear policy.
    pub action_hidden: Vec<usize>,
    /// Nonlinearity of the hidden layers: `relu` (default) or `tanh`.
    pub activation: Activation,
}

impl Default for NetConfig {
    fn default() -> Self {
        NetConfig {
            kind: NetKind::Attention,
            k: 5,
            attention_hidden: vec![64, 64],
            action_hidden: vec![256, 256],
            activation: Activation::Relu,
        }
    }
}

/// The widest hidden layer accepted (a typo guard: 40960 instead of 4096).
pub const MAX_WIDTH: usize = 4096;

/// The network stage's settings of a task file: the `[nn]` table holds the [`NetConfig`]
/// fields (its `kind` is only the default: `--policy` chooses the network run), and an
/// optional `[nn.bc]` sub-table the [`BcConfig`] fields, its optional `[nn.data]` sub-table
/// the [`DataConfig`] fields. Unknown fields are errors naming them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NnSettings {
    /// The architecture.
    pub net: NetConfig,
    /// Behavioural cloning.
    pub bc: BcConfig,
    /// How the cloning data is drawn from each teacher.
    pub data: DataConfig,
}

/// How the cloning data is drawn from each trained iLQG teacher (serde, to nest as
/// `[nn.data]` in a task file): its noise-free rollout and `rollouts` more with its
/// exploration noise scaled by `noise_scale`, every state labelled with the teacher's mean
/// action.
///
/// The scale is DART's knob (Laskey et al. 2017: inject noise of the size of the student's
/// own drift, so the data shows the teacher correcting the errors the student will make); the
/// default is the reference's, the teacher's own samples at scale 1 (`docs/decisions.md`,
/// "The cloning data's noise").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataConfig {
    /// Noisy rollouts per teacher, besides its noise-free one. Default 5 (an iLQG
    /// iteration's samples).
    pub rollouts: usize,
    /// Scale of the teacher's exploration noise in those rollouts (1 = its covariance as
    /// iLQG left it, the default; 0 = repeats of the noise-free rollout).
    pub noise_scale: f64,
    /// iLQG iterations a teacher may take after its first noise-free success, to become
    /// robust: after each one whose noise-free rollout still succeeds, its `rollouts` noisy
    /// rollouts are run, and the controller whose noisy rollouts succeed most is the one
    /// cloned (stopping early when they all do). Default 0: the teacher is the first
    /// controller that succeeds. A network drifts off its teacher like the noisy rollouts do,
    /// so a teacher that succeeds only noise-free cannot be cloned into one that succeeds
    /// (`docs/decisions.md`, "The cloning data's noise").
    pub polish_iterations: usize,
    /// Whether a placement whose warm start already inserts the part (with the joint servo:
    /// the plan tracked, no correction; its noise-free rollout succeeds) keeps the warm start
    /// as its teacher instead of iLQG's first success. Default true: a correction the
    /// placement does not need is one more thing the network can copy wrongly.
    pub warm_teachers: bool,
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            rollouts: 5,
            noise_scale: 1.0,
            polish_iterations: 0,
            warm_teachers: true,
        }
    }
}

impl DataConfig {
    /// Check the ranges (rollouts at most 1000, the scale finite and >= 0).
    pub fn validate(&self) -> Result<(), NnError> {
        if self.rollouts > 1000 {
            return Err(NnError::Config {
                field: "nn.data.rollouts".into(),
                value: self.rollouts.to_string(),
                why: "at most 1000 noisy rollouts per teacher (e.g. 5)".into(),
            });
        }
        if self.polish_iterations > 100 {
            return Err(NnError::Config {
                field: "nn.data.polish_iterations".into(),
                value: self.polish_iterations.to_string(),
                why: "at most 100 iLQG iterations after a teacher's first success (e.g. 5)".into(),
            });
        }
        if !(self.noise_scale.is_finite() && self.noise_scale >= 0.0) {
            return Err(NnError::Config {
                field: "nn.data.noise_scale".into(),
                value: self.noise_scale.to_string(),
                why: "must be finite and >= 0 (0 = noise-free repeats, 1 = the teacher's own \
                      exploration; e.g. 0.3)"
                    .into(),
            });
        }
        Ok(())
    }
}

impl NnSettings {
    /// The task's `[nn]` table over the defaults, checked.
    pub fn from_task(spec: &crate::task::TaskSpec) -> Result<NnSettings, NnError> {
        let Some(table) = &spec.nn else {
            return Ok(NnSettings::default());
        };
        let bad = |field: &str, e: toml::de::Error| NnError::Config {
            field: field.into(),
            value: format!("the [{field}] table of task '{}'", spec.name),
            why: e.to_string(),
        };
        let mut net_table = table.clone();
        let bc = match net_table.remove("bc") {
            None => BcConfig::default(),
            Some(v) => BcConfig::deserialize(v).map_err(|e| bad("nn.bc", e))?,
        };
        let data = match net_table.remove("data") {
            None => DataConfig::default(),
            Some(v) => DataConfig::deserialize(v).map_err(|e| bad("nn.data", e))?,
        };
        let net =
            NetConfig::deserialize(toml::Value::Table(net_table)).map_err(|e| bad("nn", e))?;
        net.validate()?;
        bc.validate()?;
        data.validate()?;
        Ok(NnSettings { net, bc, data })
    }
}

impl NetConfig {
    /// The default architecture of `kind`.
    pub fn of_kind(kind: NetKind) -> NetConfig {
        NetConfig {
            kind,
            ..NetConfig::default()
        }
    }

    /// Number of window points 2k+1.
    pub fn window(&self) -> usize {
        2 * self.k + 1
    }

    /// Check the ranges (k <= 50, every width 1..=[`MAX_WIDTH`]).
    pub fn validate(&self) -> Result<(), NnError> {
        if self.k > 50 {
            return Err(NnError::Config {
                field: "nn.k".into(),
                value: self.k.to_string(),
                why: "the window half-width must be at most 50 steps (the paper uses 5)".into(),
            });
        }
        for (name, widths) in [
            ("nn.attention_hidden", &self.attention_hidden),
            ("nn.action_hidden", &self.action_hidden),
        ] {
            if let Some(w) = widths.iter().find(|w| **w == 0 || **w > MAX_WIDTH) {
                return Err(NnError::Config {
                    field: name.into(),
                    value: format!("{widths:?}"),
                    why: format!(
                        "width {w}: every hidden layer needs 1..={MAX_WIDTH} units (e.g. [64, 64])"
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Errors of the network stage.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// A configuration value out of range.
    #[error("{field} = {value}: {why}")]
    Config {
        /// The field (e.g. `nn.k`, `bc.batch_size`).
        field: String,
        /// The value given.
        value: String,
        /// Why it is wrong and what would fix it.
        why: String,
    },
    /// Sizes disagree.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        /// Which input.
        what: String,
        /// Expected size.
        expected: usize,
        /// Given size.
        got: usize,
    },
    /// Training or input data unusable.
    #[error("{what}: {why}")]
    Data {
        /// Which data (e.g. `rollout 3 step 7`).
        what: String,
        /// What is wrong and how to fix it.
        why: String,
    },
    /// Weights bytes that cannot be read back.
    #[error("network weights: {field}: {why}")]
    Weights {
        /// The header, metadata field or tensor at fault.
        field: String,
        /// What is wrong.
        why: String,
    },
    /// Training was cancelled by the progress callback; the network is as before the call.
    #[error("training cancelled after epoch {epoch}; the network was left unchanged")]
    Cancelled {
        /// Epochs completed when cancelled.
        epoch: usize,
    },
    /// A tensor computation failed (an internal error: shapes are checked before).
    #[error("network computation: {0}")]
    Candle(#[from] candle_core::Error),
}
