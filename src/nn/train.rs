//! Behavioural cloning: regress controllers' mean actions at the states of their rollouts.

use std::time::Instant;

use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::backprop::{Adam, Arch, Batch, Params, Real, Work, gradient, loss_sum};
use super::net::{Net, Normalization, window_directions};
use super::{NetDType, NetKind, NnError};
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
/// TensorFlow's defaults, as the paper's (epsilon added to sqrt(v_hat), where TensorFlow adds
/// it to sqrt(v) before bias correction: a difference of order epsilon).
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

/// A split's rows in the network's number type, normalised as the network normalises its
/// inputs: states (n x dX), window directions (n x w x 9, attention only), target actions (n x
/// dU), and each row's loss metric in the normalised action space (n x dU x dU,
/// [`BcLoss::Precision`] only).
struct Split<T> {
    n: usize,
    x: Vec<T>,
    d: Vec<T>,
    u: Vec<T>,
    m: Option<Vec<T>>,
}

impl<T: Real> Split<T> {
    /// Rows `start..start + len` as a batch.
    fn batch(&self, a: &Arch, start: usize, len: usize) -> Batch<'_, T> {
        let (dx, dw, du) = (a.dx, 9 * a.w, a.du);
        let d: &[T] = if self.d.is_empty() {
            &[]
        } else {
            &self.d[start * dw..(start + len) * dw]
        };
        Batch {
            n: len,
            x: &self.x[start * dx..(start + len) * dx],
            d,
            u: &self.u[start * du..(start + len) * du],
            m: self
                .m
                .as_ref()
                .map(|m| &m[start * du * du..(start + len) * du * du]),
        }
    }

    /// Rows `idx` copied into `out`, in that order.
    fn gather(&self, a: &Arch, idx: &[u32], out: &mut Split<T>) {
        let copy = |src: &[T], dst: &mut Vec<T>, width: usize| {
            dst.clear();
            for &i in idx {
                let i = i as usize;
                dst.extend_from_slice(&src[i * width..(i + 1) * width]);
            }
        };
        copy(&self.x, &mut out.x, a.dx);
        if !self.d.is_empty() {
            copy(&self.d, &mut out.d, 9 * a.w);
        }
        copy(&self.u, &mut out.u, a.du);
        if let (Some(m), Some(om)) = (&self.m, &mut out.m) {
            copy(m, om, a.du * a.du);
        }
        out.n = idx.len();
    }

    /// An empty split shaped like this one (for [`Split::gather`]).
    fn empty_like(&self) -> Split<T> {
        Split {
            n: 0,
            x: Vec::new(),
            d: Vec::new(),
            u: Vec::new(),
            m: self.m.as_ref().map(|_| Vec::new()),
        }
    }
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

/// A table's rows normalised by `norm` (in f64, then rounded to `T`); precisions scaled by
/// 1 / `scale`.
fn split_rows<T: Real>(tb: &Table, norm: &Normalization, scale: f64) -> Split<T> {
    let (dx, du) = (norm.x_mean.len(), norm.u_mean.len());
    let x_inv: Vec<f64> = norm.x_std.iter().map(|s| 1.0 / s).collect();
    let d_inv: Vec<f64> = norm.d_rms.iter().map(|s| 1.0 / s).collect();
    let x = tb.x.chunks_exact(dx).flat_map(|row| {
        row.iter()
            .enumerate()
            .map(|(j, v)| T::of((v - norm.x_mean[j]) * x_inv[j]))
    });
    let d =
        tb.d.iter()
            .enumerate()
            .map(|(i, v)| T::of(v * d_inv[i % 9]));
    let u = tb.u.chunks_exact(du).flat_map(|row| {
        row.iter()
            .enumerate()
            .map(|(j, v)| T::of((v - norm.u_mean[j]) / norm.u_std[j]))
    });
    let m = (!tb.p.is_empty()).then(|| {
        let sd = &norm.u_std;
        tb.p.chunks_exact(du * du)
            .flat_map(|p| {
                (0..du * du).map(move |ij| {
                    let (i, j) = (ij / du, ij % du);
                    T::of(p[ij] * sd[i] * sd[j] / scale)
                })
            })
            .collect()
    });
    Split {
        n: tb.n,
        x: x.collect(),
        d: d.collect(),
        u: u.collect(),
        m,
    }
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

/// Minibatches of at least this many rows are computed as two halves whose gradients are
/// summed, the second's onto the first's (the arithmetic the documented networks were trained
/// with; `docs/decisions.md`, "Training without autograd").
const SPLIT_ROWS: usize = 32;

/// The optimiser's state and the buffers of one training run (a gradient for each half).
struct Fit<T> {
    arch: Arch,
    p: Params<T>,
    grad: [Params<T>; 2],
    adam: Adam<T>,
    work: Work<T>,
    scratch: Split<T>,
}

impl<T: Real> Fit<T> {
    /// Adam from `net`'s current weights, buffers for `cfg`'s batches of `train`'s rows.
    fn new(net: &Net, cfg: &BcConfig, train: &Split<T>) -> Result<Fit<T>, NnError> {
        let arch = Arch::of(net);
        let p = Params::<T>::of(net)?;
        Ok(Fit {
            grad: [p.clone(), p.clone()],
            adam: Adam::new(&p, cfg.learning_rate, cfg.beta1, cfg.beta2, cfg.epsilon),
            work: Work::new(&arch, cfg.batch_size.max(EVAL_CHUNK)),
            scratch: train.empty_like(),
            p,
            arch,
        })
    }

    /// One epoch over `train` in the order `perm`, `batch_size` samples a step: the sum over
    /// the samples of their batch's mean loss.
    fn epoch(&mut self, train: &Split<T>, perm: &[u32], batch_size: usize) -> f64 {
        let mut sum = 0.0;
        for batch in perm.chunks(batch_size) {
            train.gather(&self.arch, batch, &mut self.scratch);
            let loss = self.gradient(batch.len());
            self.adam.step(&mut self.p, &self.grad[0]);
            sum += loss * batch.len() as f64;
        }
        sum
    }

    /// The mean loss of the `n` rows in `scratch` and its gradient, into `grad[0]`.
    fn gradient(&mut self, n: usize) -> f64 {
        let Fit {
            arch,
            p,
            grad: [g0, g1],
            work,
            scratch,
            ..
        } = self;
        if n < SPLIT_ROWS {
            return gradient(arch, p, &scratch.batch(arch, 0, n), work, g0, n);
        }
        let h = n / 2;
        let l0 = gradient(arch, p, &scratch.batch(arch, 0, h), work, g0, n);
        let l1 = gradient(arch, p, &scratch.batch(arch, h, n - h), work, g1, n);
        for (a, b) in g0.t.iter_mut().zip(&g1.t) {
            for (x, &y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        l0 + l1
    }

    /// Mean loss per joint and row over a split, in chunks of [`EVAL_CHUNK`] rows.
    fn loss(&mut self, s: &Split<T>) -> f64 {
        let mut total = 0.0;
        for c in (0..s.n).step_by(EVAL_CHUNK) {
            let b = s.batch(&self.arch, c, EVAL_CHUNK.min(s.n - c));
            total += loss_sum(&self.arch, &self.p, &b, &mut self.work);
        }
        total / (s.n * self.arch.du).max(1) as f64
    }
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
    if prc {
        check_precisions(data, &order)?;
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
    let run = match net.dtype {
        NetDType::F32 => fit_loop::<f32>(net, &train_tb, &val_tb, scale, cfg, tree, progress),
        NetDType::F64 => fit_loop::<f64>(net, &train_tb, &val_tb, scale, cfg, tree, progress),
    };
    let run = match run {
        Err(e) => {
            net.set_normalization(entry_norm)?;
            return Err(e);
        }
        Ok(run) => run,
    };
    Ok(BcReport {
        epochs: run.train_loss.len(),
        best_epoch: run.best_epoch,
        stop: run.stop,
        steps: run.steps,
        initial_train_loss: run.initial_train_loss,
        initial_val_loss: run.initial_val_loss,
        best_val_loss: run.best_val_loss,
        final_train_loss: run.final_train_loss,
        train_loss: run.train_loss,
        val_loss: run.val_loss,
        train_rollouts: train_ids.len(),
        train_samples: train_tb.n,
        val_rollouts: val_ids.len(),
        val_samples: val_tb.n,
        fitted_normalization,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// What [`fit_loop`] measured.
struct LoopReport {
    best_epoch: usize,
    stop: BcStop,
    steps: usize,
    initial_train_loss: f64,
    initial_val_loss: f64,
    best_val_loss: f64,
    final_train_loss: f64,
    train_loss: Vec<f64>,
    val_loss: Vec<f64>,
}

/// The epochs of [`train_bc`] in the number type `T` of `net`'s parameters: Adam on the
/// training split until early stopping, then the best weights written into `net` (on
/// cancellation, or an error, `net`'s weights are left as they were on entry).
fn fit_loop<T: Real>(
    net: &Net,
    train_tb: &Table,
    val_tb: &Table,
    scale: f64,
    cfg: &BcConfig,
    tree: &SeedTree,
    progress: &mut dyn FnMut(&BcEpoch) -> bool,
) -> Result<LoopReport, NnError> {
    let train = split_rows::<T>(train_tb, &net.norm, scale);
    let val = split_rows::<T>(val_tb, &net.norm, scale);
    let mut fit = Fit::new(net, cfg, &train)?;
    let initial_train_loss = fit.loss(&train);
    let initial_val_loss = if val.n > 0 {
        fit.loss(&val)
    } else {
        initial_train_loss
    };
    let (mut best, mut best_epoch, mut best_p) = (initial_val_loss, 0, None);
    let (mut train_curve, mut val_curve) = (Vec::new(), Vec::new());
    let mut steps = 0;
    let mut last_decay = 0;
    let mut stop = BcStop::MaxEpochs;
    let mut perm: Vec<u32> = (0..train.n as u32).collect();
    for epoch in 1..=cfg.max_epochs {
        perm.sort_unstable();
        perm.shuffle(&mut tree.rng(Purpose::Network, &[TAG_SHUFFLE, epoch as u64]));
        let sum = fit.epoch(&train, &perm, cfg.batch_size);
        steps += perm.chunks(cfg.batch_size).count();
        let train_loss = sum / train.n.max(1) as f64;
        let val_loss = if val.n > 0 {
            fit.loss(&val)
        } else {
            train_loss
        };
        train_curve.push(train_loss);
        val_curve.push(val_loss);
        if val_loss < best {
            best = val_loss;
            best_epoch = epoch;
            best_p = Some(fit.p.clone());
        } else if cfg.lr_plateau > 0 && epoch - best_epoch.max(last_decay) >= cfg.lr_plateau {
            last_decay = epoch;
            fit.adam.lr *= cfg.lr_factor;
        }
        let info = BcEpoch {
            epoch,
            train_loss,
            val_loss,
            best_val_loss: best,
            best_epoch,
        };
        if !progress(&info) {
            return Err(NnError::Cancelled { epoch });
        }
        if epoch - best_epoch >= cfg.patience.max(1) {
            stop = BcStop::Patience;
            break;
        }
    }
    if let Some(bp) = best_p {
        fit.p = bp;
        fit.p.store(net)?;
    }
    let final_train_loss = if best_epoch == 0 {
        initial_train_loss
    } else {
        fit.loss(&train)
    };
    Ok(LoopReport {
        best_epoch,
        stop,
        steps,
        initial_train_loss,
        initial_val_loss,
        best_val_loss: best,
        final_train_loss,
        train_loss: train_curve,
        val_loss: val_curve,
    })
}

/// Under the precision loss every one of the rollouts `ids` must carry its precisions.
fn check_precisions(data: &BcData, ids: &[usize]) -> Result<(), NnError> {
    match ids.iter().find(|&&i| data.rollouts[i].prc.is_empty()) {
        None => Ok(()),
        Some(ri) => Err(NnError::Data {
            what: format!("data: rollout {ri} precisions"),
            why: "none, and bc.loss = \"precision\" weights every step by its teacher's \
                  precision; build the rollouts with BcRollout::from_teacher, or set bc.loss = \
                  \"mse\""
                .into(),
        }),
    }
}

/// Every sample of `data` (its rollouts with steps) as one table for `net`, with the
/// precisions when `prc`; an error when there is none, or a rollout lacks its precisions.
fn all_samples(net: &Net, data: &BcData, prc: bool) -> Result<Table, NnError> {
    data.validate(net.layout, net.config.kind)?;
    let ids: Vec<usize> = (0..data.rollouts.len())
        .filter(|&i| !data.rollouts[i].x.is_empty())
        .collect();
    if prc {
        check_precisions(data, &ids)?;
    }
    let attention = net.config.kind == NetKind::Attention;
    let tb = table(data, &ids, net.config.k, attention, prc);
    if tb.n == 0 {
        return Err(NnError::Data {
            what: "data".into(),
            why: "no samples: every rollout is empty".into(),
        });
    }
    Ok(tb)
}

/// Every parameter's gradient, named as [`Net::vars`].
pub type NamedGradients = Vec<(String, Vec<f64>)>;

/// The cloning loss of `net` over every sample of `data` (the mean over samples and joints
/// that [`train_bc`] minimises, with the metric `loss`, in `net`'s normalisation) and its
/// gradient in every parameter, named and ordered as [`Net::vars`]: the training's own
/// backward pass, exposed so that it can be checked against autograd and finite differences.
pub fn cloning_gradient(
    net: &Net,
    data: &BcData,
    loss: BcLoss,
) -> Result<(f64, NamedGradients), NnError> {
    let tb = all_samples(net, data, loss == BcLoss::Precision)?;
    let scale = precision_scale(&tb, &net.norm);
    let (l, g) = match net.dtype {
        NetDType::F32 => gradient_of::<f32>(net, &tb, scale)?,
        NetDType::F64 => gradient_of::<f64>(net, &tb, scale)?,
    };
    let names = net.vars().into_iter().map(|(n, _)| n);
    Ok((l, names.zip(g).collect()))
}

fn gradient_of<T: Real>(
    net: &Net,
    tb: &Table,
    scale: f64,
) -> Result<(f64, Vec<Vec<f64>>), NnError> {
    let arch = Arch::of(net);
    let s = split_rows::<T>(tb, &net.norm, scale);
    let p = Params::<T>::of(net)?;
    let mut grad = p.clone();
    let mut work = Work::new(&arch, s.n);
    let l = gradient(
        &arch,
        &p,
        &s.batch(&arch, 0, s.n),
        &mut work,
        &mut grad,
        s.n,
    );
    let g = grad.t.iter().map(|v| v.iter().map(|x| x.f64()).collect());
    Ok((l, g.collect()))
}

/// One optimiser step of [`train_bc`] (f32) on the first `cfg.batch_size` samples of a data
/// set, repeated: what `fitbench bench nn` times.
pub(crate) struct StepBench {
    fit: Fit<f32>,
    rows: Split<f32>,
    idx: Vec<u32>,
    batch_size: usize,
}

impl StepBench {
    /// From `net`'s weights and normalisation, on `data`'s samples (an error when it has none).
    pub(crate) fn new(net: &Net, data: &BcData, cfg: &BcConfig) -> Result<StepBench, NnError> {
        let tb = all_samples(net, data, false)?;
        let rows = split_rows::<f32>(&tb, &net.norm, 1.0);
        let batch_size = cfg.batch_size.min(rows.n);
        Ok(StepBench {
            fit: Fit::new(net, cfg, &rows)?,
            idx: (0..batch_size as u32).collect(),
            rows,
            batch_size,
        })
    }

    /// Forward, loss, backward, Adam update; the batch's mean loss.
    pub(crate) fn step(&mut self) -> f64 {
        self.fit.epoch(&self.rows, &self.idx, self.batch_size) / self.batch_size as f64
    }
}
