//! Behavioural cloning: regress controllers' mean actions at the states of their rollouts.

use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::net::{Net, Normalization, window_directions};
use super::ops::tensor;
use super::{NetKind, NnError};
use crate::control::Policy;
use crate::seed::{Purpose, SeedTree};
use crate::sim::StateLayout;

/// Path label of the validation-split stream under [`Purpose::Network`].
const TAG_SPLIT: u64 = 0x5911;
/// Path label of the minibatch-order streams under [`Purpose::Network`] (`[TAG, epoch]`).
const TAG_SHUFFLE: u64 = 0x5407;
/// Rows per chunk when evaluating losses without gradients.
const EVAL_CHUNK: usize = 256;

/// Settings of [`train_bc`] (serde, to nest as `[bc]` in a task file). The optimiser is Adam with
/// TensorFlow's defaults, as the paper's (candle's AdamW with weight decay 0; candle adds
/// epsilon to sqrt(v_hat), TensorFlow to sqrt(v) before bias correction, a difference of
/// order epsilon).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcConfig {
    /// Adam step size. Default 1e-3 (the paper's).
    pub learning_rate: f64,
    /// Adam first-moment decay. Default 0.9 (the paper's).
    pub beta1: f64,
    /// Adam second-moment decay. Default 0.999 (TensorFlow's).
    pub beta2: f64,
    /// Adam epsilon. Default 1e-7 (TensorFlow's).
    pub epsilon: f64,
    /// Samples per minibatch. Default 64.
    pub batch_size: usize,
    /// Upper bound on passes over the training split. Default 400.
    pub max_epochs: usize,
    /// Stop after this many epochs without a new best validation loss. Default 40.
    pub patience: usize,
    /// Fraction of whole rollouts held out for validation (rounded; at least one rollout
    /// when > 0 and there are two or more). 0 = no validation: early stopping then watches
    /// the training loss. Default 0.2.
    pub val_fraction: f64,
    /// Floor of every normalisation scale, in the feature's SI unit (rad, rad/s, m, m/s,
    /// N m). Default 1e-3.
    pub std_floor: f64,
    /// The regression metric: `mse` (every joint's normalised torque error alike) or
    /// `precision` (the reference's: each error weighted by its teacher's action precision
    /// at that step, see [`BcLoss`]). Default `mse`.
    pub loss: BcLoss,
    /// Learning-rate decay on a plateau: after this many epochs without a new best
    /// validation loss (counted from the best epoch or the last decay), the step size is
    /// multiplied by `lr_factor`. 0 (the default) keeps it constant, as the paper's "initial
    /// learning rate 1e-3" leaves open; it should be below `patience`.
    pub lr_plateau: usize,
    /// The factor of each decay (default 0.5), in (0, 1).
    pub lr_factor: f64,
}

/// The metric of the cloning loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum BcLoss {
    /// Mean squared error of the normalised actions.
    #[default]
    Mse,
    /// The guided policy search reference's loss (`policy_opt_tf`, its Euclidean loss with
    /// `tgt_prc`): `r^T Sigma_t^-1 r` with `r` the action error and `Sigma_t` the teacher's
    /// exploration covariance at that step ([`BcRollout::prc`]), so that the network is held
    /// closest where the teacher is most certain (iLQG narrows its covariance where the cost
    /// is steepest, at the fits), in the normalised action space and scaled, as the reference
    /// does, so that the mean diagonal weight over the training split is 1 (the loss then
    /// reads like `mse`). Every rollout must carry its precisions.
    Precision,
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig {
            learning_rate: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-7,
            batch_size: 64,
            max_epochs: 400,
            patience: 40,
            val_fraction: 0.2,
            std_floor: 1e-3,
            loss: BcLoss::Mse,
            lr_plateau: 0,
            lr_factor: 0.5,
        }
    }
}

impl BcConfig {
    /// Check the ranges.
    pub fn validate(&self) -> Result<(), NnError> {
        let bad = |field: &str, value: String, why: &str| {
            Err(NnError::Config {
                field: format!("bc.{field}"),
                value,
                why: why.into(),
            })
        };
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                self.learning_rate.to_string(),
                "must be > 0 (e.g. 1e-3)",
            );
        }
        for (f, v) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&v) {
                return bad(f, v.to_string(), "must be in [0, 1) (e.g. 0.9, 0.999)");
            }
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad(
                "epsilon",
                self.epsilon.to_string(),
                "must be > 0 (e.g. 1e-7)",
            );
        }
        if self.batch_size == 0 {
            return bad("batch_size", "0".into(), "must be at least 1 (e.g. 64)");
        }
        if !(0.0..1.0).contains(&self.val_fraction) {
            return bad(
                "val_fraction",
                self.val_fraction.to_string(),
                "must be in [0, 1) (e.g. 0.2)",
            );
        }
        if !(self.std_floor.is_finite() && self.std_floor > 0.0) {
            return bad(
                "std_floor",
                self.std_floor.to_string(),
                "must be > 0 (e.g. 1e-3)",
            );
        }
        if !(self.lr_factor > 0.0 && self.lr_factor < 1.0) {
            return bad(
                "lr_factor",
                self.lr_factor.to_string(),
                "must be in (0, 1) (e.g. 0.5)",
            );
        }
        Ok(())
    }
}

/// One rollout's training pairs: row t is the state x_t (dX) and the target action u_t (dU,
/// N m), at step t (0-based) of reference `reference`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcRollout {
    /// Index into [`BcData::references`] of the plan this rollout followed.
    pub reference: usize,
    /// States x_0..x_{T-1}.
    pub x: Vec<Vec<f64>>,
    /// Targets u_0..u_{T-1} (the teacher's mean actions).
    pub u: Vec<Vec<f64>>,
    /// The teacher's action precisions Sigma_t^-1 (dU x dU, row-major, N^-2 m^-2), one per
    /// step, for [`BcLoss::Precision`]; empty when the teacher has none (a deterministic
    /// policy).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prc: Vec<Vec<f64>>,
}

impl BcRollout {
    /// Pairs from a teacher: the noise-free action of `teacher` (e.g. an iLQG
    /// [`crate::control::LinearGaussian`]: its mean K_t x_t + k_t) at each state of a rollout.
    pub fn from_policy(
        reference: usize,
        states: Vec<Vec<f64>>,
        teacher: &dyn Policy,
        du: usize,
    ) -> BcRollout {
        let zeros = vec![0.0; du];
        let u = states
            .iter()
            .enumerate()
            .map(|(t, x)| {
                let mut u = vec![0.0; du];
                teacher.act(t, x, &zeros, &mut u);
                u
            })
            .collect();
        BcRollout {
            reference,
            x: states,
            u,
            prc: Vec::new(),
        }
    }

    /// Pairs from a linear-Gaussian teacher: its mean action K_t x_t + k_t at each state,
    /// with its precision Sigma_t^-1 at that step (steps beyond its horizon take its last).
    pub fn from_teacher(
        reference: usize,
        states: Vec<Vec<f64>>,
        teacher: &crate::control::LinearGaussian,
    ) -> BcRollout {
        let mut r = BcRollout::from_policy(reference, states, teacher, teacher.du);
        r.prc = (0..r.x.len())
            .map(|t| {
                let p = &teacher.inv_cov[t.min(teacher.t.saturating_sub(1))];
                (0..teacher.du)
                    .flat_map(|i| (0..teacher.du).map(move |j| p[(i, j)]))
                    .collect()
            })
            .collect();
        r
    }
}

/// A cloning data set: rollouts of several conditions, each following its own reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcData {
    /// The state layout of every row.
    pub layout: StateLayout,
    /// The references (T points of 9 = the three end-effector points, m), one per condition.
    pub references: Vec<Vec<[f64; 9]>>,
    /// The rollouts.
    pub rollouts: Vec<BcRollout>,
}

impl BcData {
    /// An empty data set.
    pub fn new(layout: StateLayout) -> BcData {
        BcData {
            layout,
            references: Vec::new(),
            rollouts: Vec::new(),
        }
    }

    /// Add a reference; returns its index for [`BcRollout::reference`].
    pub fn add_reference(&mut self, reference: Vec<[f64; 9]>) -> usize {
        self.references.push(reference);
        self.references.len() - 1
    }

    /// Total number of (x, u) pairs.
    pub fn n_samples(&self) -> usize {
        self.rollouts.iter().map(|r| r.x.len()).sum()
    }

    /// Check sizes, finiteness and reference indices for a network of `kind`.
    pub fn validate(&self, layout: StateLayout, kind: NetKind) -> Result<(), NnError> {
        if self.layout != layout {
            return Err(NnError::Shape {
                what: "data: degrees of freedom (the network's layout)".into(),
                expected: layout.dof,
                got: self.layout.dof,
            });
        }
        let (dx, du) = (layout.dx(), layout.du());
        for (ri, r) in self.rollouts.iter().enumerate() {
            if r.x.len() != r.u.len() {
                return Err(NnError::Shape {
                    what: format!("data: rollout {ri} actions (one per state)"),
                    expected: r.x.len(),
                    got: r.u.len(),
                });
            }
            match self.references.get(r.reference) {
                None => {
                    return Err(NnError::Data {
                        what: format!("data: rollout {ri} reference {}", r.reference),
                        why: format!(
                            "there are only {} references; add it with BcData::add_reference",
                            self.references.len()
                        ),
                    });
                }
                Some(s) if s.is_empty() && kind == NetKind::Attention => {
                    return Err(NnError::Data {
                        what: format!("data: reference {}", r.reference),
                        why: "empty; the attention network needs at least one point".into(),
                    });
                }
                Some(s) => {
                    if let Some(t) = s.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
                        return Err(NnError::Data {
                            what: format!("data: reference {} point {t}", r.reference),
                            why: "not finite".into(),
                        });
                    }
                }
            }
            for (t, (x, u)) in r.x.iter().zip(&r.u).enumerate() {
                if x.len() != dx || u.len() != du {
                    return Err(NnError::Shape {
                        what: format!("data: rollout {ri} step {t} state / action"),
                        expected: if x.len() != dx { dx } else { du },
                        got: if x.len() != dx { x.len() } else { u.len() },
                    });
                }
                if x.iter().chain(u).any(|v| !v.is_finite()) {
                    return Err(NnError::Data {
                        what: format!("data: rollout {ri} step {t}"),
                        why: "a state or action value is not finite".into(),
                    });
                }
            }
            if !r.prc.is_empty() {
                if r.prc.len() != r.x.len() {
                    return Err(NnError::Shape {
                        what: format!("data: rollout {ri} precisions (one per state)"),
                        expected: r.x.len(),
                        got: r.prc.len(),
                    });
                }
                for (t, p) in r.prc.iter().enumerate() {
                    if p.len() != du * du {
                        return Err(NnError::Shape {
                            what: format!("data: rollout {ri} step {t} precision (dU x dU)"),
                            expected: du * du,
                            got: p.len(),
                        });
                    }
                    if p.iter().any(|v| !v.is_finite()) || (0..du).any(|i| p[i * du + i] <= 0.0) {
                        return Err(NnError::Data {
                            what: format!("data: rollout {ri} step {t} precision"),
                            why: "not finite, or a diagonal entry <= 0 (a precision is positive \
                                  definite)"
                                .into(),
                        });
                    }
                }
            }
        }
        if self.n_samples() == 0 {
            return Err(NnError::Data {
                what: "data".into(),
                why: "no samples; add rollouts with at least one step".into(),
            });
        }
        Ok(())
    }
}

/// Progress of one epoch, handed to the [`train_bc`] callback.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BcEpoch {
    /// Epochs done (1-based).
    pub epoch: usize,
    /// Mean minibatch loss over the epoch (normalised units).
    pub train_loss: f64,
    /// Validation loss after the epoch (normalised units; the training loss when there is no
    /// validation split).
    pub val_loss: f64,
    /// Best validation loss so far.
    pub best_val_loss: f64,
    /// Epoch of the best (0 = the weights on entry).
    pub best_epoch: usize,
}

/// Why training stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BcStop {
    /// `patience` epochs without a new best validation loss.
    Patience,
    /// `max_epochs` reached.
    MaxEpochs,
}

/// What [`train_bc`] did. Losses are per joint and row, in the normalised actions: mean
/// squared errors (1.0 = predicting each joint's mean torque), or with [`BcLoss::Precision`]
/// the precision-weighted errors, scaled to read alike.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BcReport {
    /// Epochs run.
    pub epochs: usize,
    /// Epoch whose weights were kept (0 = the weights on entry).
    pub best_epoch: usize,
    /// Why it stopped.
    pub stop: BcStop,
    /// Optimiser steps taken.
    pub steps: usize,
    /// Training-split loss of the weights on entry.
    pub initial_train_loss: f64,
    /// Validation loss of the weights on entry (the training loss without a split).
    pub initial_val_loss: f64,
    /// Validation loss of the kept weights.
    pub best_val_loss: f64,
    /// Training-split loss of the kept weights.
    pub final_train_loss: f64,
    /// Mean minibatch loss per epoch.
    pub train_loss: Vec<f64>,
    /// Validation loss per epoch.
    pub val_loss: Vec<f64>,
    /// Rollouts in the training split.
    pub train_rollouts: usize,
    /// Samples in the training split.
    pub train_samples: usize,
    /// Rollouts in the validation split.
    pub val_rollouts: usize,
    /// Samples in the validation split.
    pub val_samples: usize,
    /// True if this call fitted the normalisation (the network's first training).
    pub fitted_normalization: bool,
    /// Wall-clock time (s); the only figure that differs between identical runs.
    pub wall_s: f64,
}

/// Rows of one split, flattened.
struct Table {
    n: usize,
    x: Vec<f64>,
    d: Vec<f64>,
    u: Vec<f64>,
    /// Raw precisions (n dU dU) when the loss weights by them, else empty.
    p: Vec<f64>,
}

fn table(data: &BcData, rollouts: &[usize], k: usize, attention: bool, prc: bool) -> Table {
    let l = data.layout;
    let w = 2 * k + 1;
    let mut tb = Table {
        n: 0,
        x: Vec::new(),
        d: Vec::new(),
        u: Vec::new(),
        p: Vec::new(),
    };
    let mut dir = vec![0.0; 9 * w];
    for &ri in rollouts {
        let r = &data.rollouts[ri];
        let reference = &data.references[r.reference];
        for (t, (x, u)) in r.x.iter().zip(&r.u).enumerate() {
            tb.x.extend_from_slice(x);
            tb.u.extend_from_slice(u);
            if prc {
                tb.p.extend_from_slice(&r.prc[t]);
            }
            if attention {
                window_directions(reference, t, &x[l.points()..l.points() + 9], k, &mut dir);
                tb.d.extend_from_slice(&dir);
            }
            tb.n += 1;
        }
    }
    tb
}

fn fit_normalization(tb: &Table, layout: StateLayout, w: usize, floor: f64) -> Normalization {
    let (dx, du, n) = (layout.dx(), layout.du(), tb.n as f64);
    let mean_std = |v: &[f64], dim: usize| {
        let mut mean = vec![0.0; dim];
        for row in v.chunks_exact(dim) {
            for (m, x) in mean.iter_mut().zip(row) {
                *m += x;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut var = vec![0.0; dim];
        for row in v.chunks_exact(dim) {
            for ((s, x), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (x - m) * (x - m);
            }
        }
        let std = var.iter().map(|s| (s / n).sqrt().max(floor)).collect();
        (mean, std)
    };
    let (x_mean, x_std) = mean_std(&tb.x, dx);
    let (u_mean, u_std) = mean_std(&tb.u, du);
    let d_rms = if tb.d.is_empty() {
        vec![1.0; 9]
    } else {
        let mut ss = [0.0; 9];
        for dir in tb.d.chunks_exact(9) {
            for c in 0..9 {
                ss[c] += dir[c] * dir[c];
            }
        }
        ss.iter()
            .map(|s| (s / (n * w as f64)).sqrt().max(floor))
            .collect()
    };
    Normalization {
        fitted: true,
        x_mean,
        x_std,
        d_rms,
        u_mean,
        u_std,
    }
}

/// A split as tensors: raw states, raw directions, normalised targets.
struct Split {
    n: usize,
    x: Tensor,
    d: Option<Tensor>,
    un: Tensor,
    /// The loss metric of each row in the normalised action space (n, dU, dU), for
    /// [`BcLoss::Precision`].
    m: Option<Tensor>,
}

/// The mean diagonal entry of D P D over a table's precisions, D = diag(u_std): what
/// [`BcLoss::Precision`] divides by (the reference normalises its precisions the same way).
fn precision_scale(tb: &Table, norm: &Normalization) -> f64 {
    let du = norm.u_std.len();
    if tb.n == 0 || tb.p.is_empty() {
        return 1.0;
    }
    let sum: f64 =
        tb.p.chunks_exact(du * du)
            .map(|p| {
                (0..du)
                    .map(|i| p[i * du + i] * norm.u_std[i] * norm.u_std[i])
                    .sum::<f64>()
            })
            .sum();
    let s = sum / (tb.n * du) as f64;
    if s.is_finite() && s > 0.0 { s } else { 1.0 }
}

fn split_tensors(tb: &Table, net: &Net, scale: f64) -> Result<Split, NnError> {
    let l = net.layout;
    let dt = net.dtype.candle();
    let w = net.config.window();
    let norm = &net.norm;
    let un: Vec<f64> =
        tb.u.chunks_exact(l.du())
            .flat_map(|row| {
                row.iter()
                    .enumerate()
                    .map(|(j, u)| (u - norm.u_mean[j]) / norm.u_std[j])
            })
            .collect();
    Ok(Split {
        n: tb.n,
        x: tensor(&tb.x, &[tb.n, l.dx()], dt)?,
        d: if tb.d.is_empty() {
            None
        } else {
            Some(tensor(&tb.d, &[tb.n, w, 9], dt)?)
        },
        un: tensor(&un, &[tb.n, l.du()], dt)?,
        m: if tb.p.is_empty() {
            None
        } else {
            let du = l.du();
            let sd = &norm.u_std;
            let m: Vec<f64> =
                tb.p.chunks_exact(du * du)
                    .flat_map(|p| {
                        (0..du * du).map(move |ij| {
                            let (i, j) = (ij / du, ij % du);
                            p[ij] * sd[i] * sd[j] / scale
                        })
                    })
                    .collect();
            Some(tensor(&m, &[tb.n, du, du], dt)?)
        },
    })
}

/// The loss of a batch (summed over rows, not averaged): sum of squared normalised errors,
/// or of `r^T M r` with the rows' metrics `m` (B, dU, dU).
fn batch_loss_sum(diff: &Tensor, m: Option<&Tensor>) -> Result<Tensor, NnError> {
    Ok(match m {
        None => diff.sqr()?.sum_all()?,
        Some(m) => {
            // (r^T M)_j = sum_i r_i M_ij, then times r_j.
            let rm = diff.unsqueeze(2)?.broadcast_mul(m)?.sum(1)?;
            (rm * diff)?.sum_all()?
        }
    })
}

fn rows(s: &Split, start: usize, len: usize) -> Result<super::NetInputs, NnError> {
    Ok(super::NetInputs {
        x: s.x.narrow(0, start, len)?,
        d: s.d.as_ref().map(|d| d.narrow(0, start, len)).transpose()?,
    })
}

/// Mean squared normalised error over a split (chunked, no optimiser).
fn eval_loss(net: &Net, s: &Split) -> Result<f64, NnError> {
    let mut total = 0.0;
    let mut start = 0;
    while start < s.n {
        let len = EVAL_CHUNK.min(s.n - start);
        let f = net.forward(&rows(s, start, len)?)?;
        let diff = (f.u_norm - s.un.narrow(0, start, len)?)?;
        let m = s.m.as_ref().map(|m| m.narrow(0, start, len)).transpose()?;
        total += batch_loss_sum(&diff, m.as_ref())?
            .to_dtype(DType::F64)?
            .to_scalar::<f64>()?;
        start += len;
    }
    Ok(total / (s.n * net.layout.du()).max(1) as f64)
}

/// The rollouts with steps (indices into `data`), shuffled by the split stream, and the
/// training and validation rollouts they are split into (each ascending): whole rollouts, a
/// `val_fraction` of them validation (at least one of each when there are two or more).
fn split_rollouts(
    data: &BcData,
    cfg: &BcConfig,
    tree: &SeedTree,
) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..data.rollouts.len())
        .filter(|&i| !data.rollouts[i].x.is_empty())
        .collect();
    order.shuffle(&mut tree.rng(Purpose::Network, &[TAG_SPLIT]));
    let n_roll = order.len();
    let n_val = if cfg.val_fraction > 0.0 && n_roll >= 2 {
        ((cfg.val_fraction * n_roll as f64).round() as usize).clamp(1, n_roll - 1)
    } else {
        0
    };
    let mut val_ids = order[..n_val].to_vec();
    let mut train_ids = order[n_val..].to_vec();
    val_ids.sort_unstable();
    train_ids.sort_unstable();
    (order, train_ids, val_ids)
}

/// One epoch of `net` over `train` in the order `perm`, `batch_size` samples a step: the
/// optimiser's steps, and the sum over the samples of their batch's mean loss.
fn run_epoch(
    net: &mut Net,
    train: &Split,
    opt: &mut AdamW,
    perm: &[u32],
    batch_size: usize,
) -> Result<f64, NnError> {
    let mut sum = 0.0;
    for batch in perm.chunks(batch_size) {
        let idx = Tensor::from_slice(batch, batch.len(), &Device::Cpu)?;
        let inp = super::NetInputs {
            x: train.x.index_select(&idx, 0)?,
            d: train
                .d
                .as_ref()
                .map(|d| d.index_select(&idx, 0))
                .transpose()?,
        };
        let target = train.un.index_select(&idx, 0)?;
        let m = train
            .m
            .as_ref()
            .map(|m| m.index_select(&idx, 0))
            .transpose()?;
        let f = net.forward(&inp)?;
        let loss = (batch_loss_sum(&(f.u_norm - target)?, m.as_ref())?
            / (batch.len() * net.layout.du()) as f64)?;
        opt.backward_step(&loss)?;
        sum += loss.to_dtype(DType::F64)?.to_scalar::<f64>()? * batch.len() as f64;
    }
    Ok(sum)
}

/// Behavioural cloning of `data` into `net`, in place, continuing from its current weights.
///
/// * Split: whole rollouts, `cfg.val_fraction` of them held out for validation, drawn from
///   `tree` (stream [`Purpose::Network`] `[0x5911]`).
/// * Normalisation: fitted on the training split if the network has none yet (its first
///   training), else kept (fine-tuning must not change what the weights mean).
/// * Minibatches of `cfg.batch_size`, order reshuffled each epoch from `tree`
///   (`[0x5407, epoch]`); Adam as [`BcConfig`]; loss ([`BcConfig::loss`]) = mean squared
///   error of the normalised actions, or their teacher-precision-weighted error.
/// * Early stopping: after `cfg.patience` epochs without a new best validation loss, or at
///   `cfg.max_epochs`; the best weights (possibly those on entry) are kept.
/// * `progress` is called after every epoch; returning false cancels: the network is
///   restored to its state on entry and [`NnError::Cancelled`] is returned.
///
/// Single-threaded (see [`super`] on determinism): the weights do not depend on the caller's
/// thread count.
/// A second call with the same `tree` reuses the same shuffles: give pre-training and
/// fine-tuning different children (`tree.child(..)`).
pub fn train_bc(
    net: &mut Net,
    data: &BcData,
    cfg: &BcConfig,
    tree: &SeedTree,
    progress: &mut dyn FnMut(&BcEpoch) -> bool,
) -> Result<BcReport, NnError> {
    cfg.validate()?;
    data.validate(net.layout, net.config.kind)?;
    let started = Instant::now();
    let (order, train_ids, val_ids) = split_rollouts(data, cfg, tree);

    let attention = net.config.kind == NetKind::Attention;
    let prc = cfg.loss == BcLoss::Precision;
    if prc && let Some(ri) = order.iter().find(|&&i| data.rollouts[i].prc.is_empty()) {
        return Err(NnError::Data {
            what: format!("data: rollout {ri} precisions"),
            why: "none, and bc.loss = \"precision\" weights every step by its teacher's \
                  precision; build the rollouts with BcRollout::from_teacher, or set bc.loss = \
                  \"mse\""
                .into(),
        });
    }
    let (k, w) = (net.config.k, net.config.window());
    let train_tb = table(data, &train_ids, k, attention, prc);
    let val_tb = table(data, &val_ids, k, attention, prc);

    let entry_norm = net.norm.clone();
    let fitted_normalization = !net.norm.fitted;
    if fitted_normalization {
        net.set_normalization(fit_normalization(&train_tb, net.layout, w, cfg.std_floor))?;
    }
    let scale = precision_scale(&train_tb, &net.norm);
    let train = split_tensors(&train_tb, net, scale)?;
    let val = split_tensors(&val_tb, net, scale)?;
    drop((train_tb, val_tb));

    let entry = net.snapshot()?;
    let vars: Vec<_> = net.vars().into_iter().map(|(_, v)| v).collect();
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: cfg.learning_rate,
            beta1: cfg.beta1,
            beta2: cfg.beta2,
            eps: cfg.epsilon,
            weight_decay: 0.0,
        },
    )?;

    let initial_train_loss = eval_loss(net, &train)?;
    let initial_val_loss = if val.n > 0 {
        eval_loss(net, &val)?
    } else {
        initial_train_loss
    };
    let (mut best, mut best_epoch, mut best_snap) = (initial_val_loss, 0, None);
    let (mut train_curve, mut val_curve) = (Vec::new(), Vec::new());
    let mut steps = 0;
    let mut last_decay = 0;
    let mut stop = BcStop::MaxEpochs;
    let mut perm: Vec<u32> = (0..train.n as u32).collect();
    for epoch in 1..=cfg.max_epochs {
        perm.sort_unstable();
        perm.shuffle(&mut tree.rng(Purpose::Network, &[TAG_SHUFFLE, epoch as u64]));
        let sum = run_epoch(net, &train, &mut opt, &perm, cfg.batch_size)?;
        steps += perm.chunks(cfg.batch_size).count();
        let train_loss = sum / train.n.max(1) as f64;
        let val_loss = if val.n > 0 {
            eval_loss(net, &val)?
        } else {
            train_loss
        };
        train_curve.push(train_loss);
        val_curve.push(val_loss);
        if val_loss < best {
            best = val_loss;
            best_epoch = epoch;
            best_snap = Some(net.snapshot()?);
        } else if cfg.lr_plateau > 0 && epoch - best_epoch.max(last_decay) >= cfg.lr_plateau {
            last_decay = epoch;
            opt.set_learning_rate(opt.learning_rate() * cfg.lr_factor);
        }
        let info = BcEpoch {
            epoch,
            train_loss,
            val_loss,
            best_val_loss: best,
            best_epoch,
        };
        if !progress(&info) {
            net.restore(&entry)?;
            net.set_normalization(entry_norm)?;
            return Err(NnError::Cancelled { epoch });
        }
        if epoch - best_epoch >= cfg.patience.max(1) {
            stop = BcStop::Patience;
            break;
        }
    }
    net.restore(best_snap.as_deref().unwrap_or(&entry))?;
    let final_train_loss = eval_loss(net, &train)?;
    Ok(BcReport {
        epochs: train_curve.len(),
        best_epoch,
        stop,
        steps,
        initial_train_loss,
        initial_val_loss,
        best_val_loss: best,
        final_train_loss,
        train_loss: train_curve,
        val_loss: val_curve,
        train_rollouts: train_ids.len(),
        train_samples: train.n,
        val_rollouts: val_ids.len(),
        val_samples: val.n,
        fitted_normalization,
        wall_s: started.elapsed().as_secs_f64(),
    })
}
