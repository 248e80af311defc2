//! The plain-Rust forward pass used in rollouts: f64 weights extracted once from a [`Net`].

use std::cell::RefCell;
use std::sync::Arc;

use candle_core::DType;

use super::net::{Layer, Net, window_directions};
use super::{Activation, NetConfig, NetKind, NnError};
use crate::control::Policy;
use crate::sim::StateLayout;

/// One dense layer, weights stored transposed (in x out, row j = input j's column of W) so
/// the product is a sequence of vectorisable axpys; in f32 for an f32 network (half the
/// memory traffic: the weights, not the arithmetic, bound a single action), else f64.
/// Activations and sums are f64 either way.
#[derive(Debug, Clone, PartialEq)]
struct Dense {
    n_in: usize,
    n_out: usize,
    wt32: Vec<f32>,
    wt64: Vec<f64>,
    b: Vec<f64>,
}

/// y += W^T a over the transposed weights, input by input. Every y[o] sums its inputs in the
/// same order whatever the instruction set (vector lanes run over outputs, and Rust never fuses
/// a multiply and an add), so the AVX2 build below gives the same bits as the generic one.
#[inline(always)]
fn axpys<W: Copy + Into<f64>>(wt: &[W], a: &[f64], y: &mut [f64]) {
    let n_out = y.len();
    for (j, &aj) in a.iter().enumerate() {
        if aj == 0.0 {
            continue;
        }
        let col = &wt[j * n_out..(j + 1) * n_out];
        for (yo, &w) in y.iter_mut().zip(col) {
            *yo += w.into() * aj;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn axpys_avx2<W: Copy + Into<f64>>(wt: &[W], a: &[f64], y: &mut [f64]) {
    axpys(wt, a, y)
}

/// [`axpys`] with AVX2 where the CPU has it (the default x86-64 target compiles for SSE2
/// only; the bits are the same, see [`axpys`]).
#[inline]
fn axpys_best<W: Copy + Into<f64>>(wt: &[W], a: &[f64], y: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        unsafe { axpys_avx2(wt, a, y) };
        return;
    }
    axpys(wt, a, y)
}

impl Dense {
    fn from_layer(l: &Layer, f32_weights: bool) -> Result<Dense, NnError> {
        let w = l.w.as_tensor().to_dtype(DType::F64)?.to_vec2::<f64>()?;
        let b = l.b.as_tensor().to_dtype(DType::F64)?.to_vec1::<f64>()?;
        let (n_out, n_in) = (w.len(), w.first().map_or(0, Vec::len));
        let mut wt = vec![0.0; n_in * n_out];
        for o in 0..n_out {
            for j in 0..n_in {
                wt[j * n_out + o] = w[o][j];
            }
        }
        let (wt32, wt64) = if f32_weights {
            // Exact: the values came from f32.
            (wt.iter().map(|v| *v as f32).collect(), Vec::new())
        } else {
            (Vec::new(), wt)
        };
        Ok(Dense {
            n_in,
            n_out,
            wt32,
            wt64,
            b,
        })
    }

    /// y = act(W a + b) (no activation on output layers).
    #[inline]
    fn apply(&self, a: &[f64], y: &mut [f64], act: Option<Activation>) {
        let y = &mut y[..self.n_out];
        y.copy_from_slice(&self.b);
        let a = &a[..self.n_in];
        if self.wt64.is_empty() {
            axpys_best(&self.wt32, a, y);
        } else {
            axpys_best(&self.wt64, a, y);
        }
        match act {
            Some(Activation::Relu) => y.iter_mut().for_each(|v| *v = v.max(0.0)),
            Some(Activation::Tanh) => y.iter_mut().for_each(|v| *v = v.tanh()),
            None => {}
        }
    }
}

/// The network in plain Rust for single actions: the same function as [`Net::forward`]
/// (to rounding: 1e-12 relative from f64 parameters; from f32 ones, f64 sums of the f32
/// weights, within 1e-5 of candle's f32 arithmetic), without tensor allocations. Immutable,
/// `Send + Sync`; scratch memory is per thread.
#[derive(Debug, Clone, PartialEq)]
pub struct PlainNet {
    config: NetConfig,
    layout: StateLayout,
    attention: Vec<Dense>,
    action: Vec<Dense>,
    x_mean: Vec<f64>,
    x_inv: Vec<f64>,
    d_inv: Vec<f64>,
    u_mean: Vec<f64>,
    u_std: Vec<f64>,
    width: usize,
}

thread_local! {
    static SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

fn run_mlp(layers: &[Dense], a: &[f64], act: Activation, buf: &mut [f64], width: usize) {
    // buf holds two ping-pong halves of `width`; the result ends in the first n_out of half 0.
    let (h0, h1) = buf.split_at_mut(width);
    let n = layers.len();
    if n == 0 {
        return;
    }
    layers[0].apply(a, h0, (n > 1).then_some(act));
    for (i, l) in layers.iter().enumerate().skip(1) {
        let last = i + 1 == n;
        if i % 2 == 1 {
            l.apply(h0, h1, (!last).then_some(act));
        } else {
            l.apply(h1, h0, (!last).then_some(act));
        }
    }
    if n.is_multiple_of(2) {
        let m = layers[n - 1].n_out;
        h0[..m].copy_from_slice(&h1[..m]);
    }
}

impl PlainNet {
    /// Extract the weights and scaling of `net` (f64 copies).
    pub fn from_net(net: &Net) -> Result<PlainNet, NnError> {
        let f32_weights = net.dtype == super::NetDType::F32;
        let conv = |ls: &[Layer]| {
            ls.iter()
                .map(|l| Dense::from_layer(l, f32_weights))
                .collect::<Result<Vec<_>, _>>()
        };
        let attention = conv(&net.attention)?;
        let action = conv(&net.action)?;
        let n = &net.norm;
        let inv = |v: &[f64]| v.iter().map(|s| 1.0 / s).collect::<Vec<f64>>();
        let width = attention
            .iter()
            .chain(&action)
            .map(|d| d.n_in.max(d.n_out))
            .max()
            .unwrap_or(0);
        Ok(PlainNet {
            config: net.config.clone(),
            layout: net.layout,
            attention,
            action,
            x_mean: n.x_mean.clone(),
            x_inv: inv(&n.x_std),
            d_inv: inv(&n.d_rms),
            u_mean: n.u_mean.clone(),
            u_std: n.u_std.clone(),
            width,
        })
    }

    /// The architecture.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// The state layout.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }

    /// Torques u (dU, N m) at state `x` (dX) and step `t` following `reference`; the attention
    /// weights (2k+1) go to `w` when given (attention kind; left untouched by the MLP).
    /// An empty reference gives zero directions.
    pub fn forward_one(
        &self,
        t: usize,
        x: &[f64],
        reference: &[[f64; 9]],
        u: &mut [f64],
        w: Option<&mut [f64]>,
    ) {
        let l = self.layout;
        let (dx, win) = (l.dx(), self.config.window());
        let width = self.width.max(dx + 18 + 9 * win);
        SCRATCH.with(|cell| {
            let mut buf = cell.borrow_mut();
            // [input (width) | mlp ping (width) | mlp pong (width) | directions (9 win)]
            let need = 3 * width + 9 * win;
            if buf.len() < need {
                buf.resize(need, 0.0);
            }
            let (input, rest) = buf.split_at_mut(width);
            let (mlp_buf, dirs) = rest.split_at_mut(2 * width);
            // Normalised state in input[..dx].
            for i in 0..dx {
                input[i] = (x[i] - self.x_mean[i]) * self.x_inv[i];
            }
            if self.config.kind == NetKind::Attention {
                let p = &x[l.points()..l.points() + 9];
                window_directions(reference, t, p, self.config.k, &mut dirs[..9 * win]);
                for s in 0..win {
                    for c in 0..9 {
                        dirs[s * 9 + c] *= self.d_inv[c];
                    }
                }
                // Attention input: normalised directions then normalised velocities; built
                // after the state in `input` (offset dx + 9) to keep the state intact.
                let att_in_off = dx + 9;
                input[att_in_off..att_in_off + 9 * win].copy_from_slice(&dirs[..9 * win]);
                let vel_off = l.point_vels();
                for c in 0..9 {
                    input[att_in_off + 9 * win + c] = input[vel_off + c];
                }
                run_mlp(
                    &self.attention,
                    &input[att_in_off..att_in_off + 9 * win + 9],
                    self.config.activation,
                    mlp_buf,
                    width,
                );
                let logits = &mlp_buf[..win];
                let m = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mut e = [0.0f64; 101];
                let mut sum = 0.0;
                for s in 0..win {
                    e[s] = (logits[s] - m).exp();
                    sum += e[s];
                }
                for s in 0..win {
                    e[s] /= sum;
                }
                for c in 0..9 {
                    let mut a = 0.0;
                    for s in 0..win {
                        a += e[s] * dirs[s * 9 + c];
                    }
                    input[dx + c] = a;
                }
                if let Some(w) = w {
                    w[..win].copy_from_slice(&e[..win]);
                }
                run_mlp(
                    &self.action,
                    &input[..dx + 9],
                    self.config.activation,
                    mlp_buf,
                    width,
                );
            } else {
                run_mlp(
                    &self.action,
                    &input[..dx],
                    self.config.activation,
                    mlp_buf,
                    width,
                );
            }
            for j in 0..l.du() {
                u[j] = self.u_mean[j] + self.u_std[j] * mlp_buf[j];
            }
        });
    }
}

/// The network as a rollout controller: u = net(x, t, reference) + noise_std ⊙ eps.
///
/// `eps` is the pre-drawn standard-normal exploration noise of the step (zeros for a
/// noise-free rollout); `noise_std` (N m per joint, default 1) scales it.
#[derive(Debug, Clone)]
pub struct NetPolicy {
    /// The extracted network (shared between policies of different references).
    pub net: Arc<PlainNet>,
    /// The reference the attention follows (T points of 9, m); may be empty for the MLP.
    pub reference: Vec<[f64; 9]>,
    /// Scale of the exploration noise per joint (N m).
    pub noise_std: Vec<f64>,
    /// The joint servo the actions are added to, as its teachers' were (None: the actions
    /// are the joint torques).
    pub servo: Option<crate::control::JointServo>,
}

impl NetPolicy {
    /// A policy of `net` following `reference`, noise scale 1 N m per joint.
    pub fn new(net: Arc<PlainNet>, reference: Vec<[f64; 9]>) -> Result<NetPolicy, NnError> {
        if net.config.kind == NetKind::Attention && reference.is_empty() {
            return Err(NnError::Data {
                what: "policy reference".into(),
                why: "the attention network needs the plan's reference (at least one point)".into(),
            });
        }
        let du = net.layout.du();
        Ok(NetPolicy {
            net,
            reference,
            noise_std: vec![1.0; du],
            servo: None,
        })
    }

    /// Set the exploration-noise scale (dU values, N m, each finite and >= 0).
    pub fn with_noise_std(mut self, noise_std: Vec<f64>) -> Result<NetPolicy, NnError> {
        if noise_std.len() != self.net.layout.du() {
            return Err(NnError::Shape {
                what: "noise_std".into(),
                expected: self.net.layout.du(),
                got: noise_std.len(),
            });
        }
        if let Some(v) = noise_std.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(NnError::Config {
                field: "noise_std".into(),
                value: v.to_string(),
                why: "noise scales must be finite and >= 0 (N m)".into(),
            });
        }
        self.noise_std = noise_std;
        Ok(self)
    }
}

impl Policy for NetPolicy {
    fn act(&self, t: usize, x: &[f64], eps: &[f64], u: &mut [f64]) {
        self.net.forward_one(t, x, &self.reference, u, None);
        for ((ui, e), s) in u.iter_mut().zip(eps).zip(&self.noise_std) {
            *ui += s * e;
        }
    }

    fn servo(&self) -> Option<&crate::control::JointServo> {
        self.servo.as_ref()
    }
}

impl Net {
    /// The plain-Rust copy of this network (weights extracted now).
    pub fn plain(&self) -> Result<PlainNet, NnError> {
        PlainNet::from_net(self)
    }

    /// A rollout policy following `reference` (see [`NetPolicy`]).
    pub fn policy(&self, reference: Vec<[f64; 9]>) -> Result<NetPolicy, NnError> {
        NetPolicy::new(Arc::new(self.plain()?), reference)
    }
}
