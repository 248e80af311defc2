//! The candle network: parameters, seeded initialisation, normalisation, batched forward pass.

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

use super::{Activation, NetConfig, NetKind, NnError};
use crate::seed::{Purpose, SeedTree};
use crate::sim::StateLayout;

/// Path label of the initialisation streams under [`Purpose::Network`].
pub(crate) const TAG_INIT: u64 = 0x1417;

/// The number type of the network's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum NetDType {
    /// 32-bit floats: the training default (half the memory traffic of f64).
    #[default]
    F32,
    /// 64-bit floats: gradient checks against finite differences.
    F64,
}

impl NetDType {
    pub(crate) fn candle(self) -> DType {
        match self {
            NetDType::F32 => DType::F32,
            NetDType::F64 => DType::F64,
        }
    }
}

/// Per-feature input and output scaling, fitted on the training data and stored with the
/// weights (see the module doc). Lengths: dX for `x_*`, 9 for `d_rms`, dU for `u_*`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalization {
    /// False until fitted on data; [`super::train_bc`] fits it on its first call.
    pub fitted: bool,
    /// Mean of each state feature (SI units of that feature).
    pub x_mean: Vec<f64>,
    /// Standard deviation of each state feature (floored).
    pub x_std: Vec<f64>,
    /// Root mean square of each direction coordinate (m; floored).
    pub d_rms: Vec<f64>,
    /// Mean torque of each joint (N m).
    pub u_mean: Vec<f64>,
    /// Standard deviation of each joint's torque (N m; floored).
    pub u_std: Vec<f64>,
}

impl Normalization {
    /// The identity scaling (means 0, scales 1), not fitted.
    pub fn identity(layout: StateLayout) -> Normalization {
        Normalization {
            fitted: false,
            x_mean: vec![0.0; layout.dx()],
            x_std: vec![1.0; layout.dx()],
            d_rms: vec![1.0; 9],
            u_mean: vec![0.0; layout.du()],
            u_std: vec![1.0; layout.du()],
        }
    }

    /// Check lengths and that every scale is finite and positive.
    pub fn validate(&self, layout: StateLayout) -> Result<(), NnError> {
        for (name, v, n, scale) in [
            ("normalization.x_mean", &self.x_mean, layout.dx(), false),
            ("normalization.x_std", &self.x_std, layout.dx(), true),
            ("normalization.d_rms", &self.d_rms, 9, true),
            ("normalization.u_mean", &self.u_mean, layout.du(), false),
            ("normalization.u_std", &self.u_std, layout.du(), true),
        ] {
            if v.len() != n {
                return Err(NnError::Shape {
                    what: name.into(),
                    expected: n,
                    got: v.len(),
                });
            }
            if let Some(bad) = v.iter().find(|x| !x.is_finite() || (scale && **x <= 0.0)) {
                return Err(NnError::Config {
                    field: name.into(),
                    value: bad.to_string(),
                    why: if scale {
                        "scales must be finite and > 0".into()
                    } else {
                        "means must be finite".into()
                    },
                });
            }
        }
        Ok(())
    }
}

/// The normalisation as tensors of the network's dtype, shaped for broadcasting.
#[derive(Debug, Clone)]
struct NormTensors {
    x_mean: Tensor,
    x_inv: Tensor,
    d_inv: Tensor,
    u_mean: Tensor,
    u_std: Tensor,
}

impl NormTensors {
    fn new(n: &Normalization, dtype: DType) -> Result<NormTensors, NnError> {
        let dev = Device::Cpu;
        let inv = |v: &[f64]| v.iter().map(|s| 1.0 / s).collect::<Vec<f64>>();
        let t = |v: Vec<f64>, shape: &[usize]| -> Result<Tensor, NnError> {
            Ok(Tensor::from_vec(v, shape, &dev)?.to_dtype(dtype)?)
        };
        Ok(NormTensors {
            x_mean: t(n.x_mean.clone(), &[1, n.x_mean.len()])?,
            x_inv: t(inv(&n.x_std), &[1, n.x_std.len()])?,
            d_inv: t(inv(&n.d_rms), &[1, 1, 9])?,
            u_mean: t(n.u_mean.clone(), &[1, n.u_mean.len()])?,
            u_std: t(n.u_std.clone(), &[1, n.u_std.len()])?,
        })
    }
}

/// One dense layer z = W a + b: W is (out, in), b is (out).
#[derive(Debug, Clone)]
pub(crate) struct Layer {
    pub(crate) w: Var,
    pub(crate) b: Var,
}

impl Layer {
    fn forward(&self, a: &Tensor) -> Result<Tensor, NnError> {
        Ok(super::ops::matmul(a, &self.w.as_tensor().t()?)?.broadcast_add(self.b.as_tensor())?)
    }
}

fn mlp(layers: &[Layer], a: &Tensor, act: Activation) -> Result<Tensor, NnError> {
    let mut h = a.clone();
    for (i, l) in layers.iter().enumerate() {
        h = l.forward(&h)?;
        if i + 1 < layers.len() {
            h = match act {
                Activation::Relu => h.relu()?,
                Activation::Tanh => h.tanh()?,
            };
        }
    }
    Ok(h)
}

/// A batch of network inputs as tensors of the network's dtype.
#[derive(Debug, Clone)]
pub struct NetInputs {
    /// States, (B, dX), raw SI units.
    pub x: Tensor,
    /// Window directions d^i = s^i - p, (B, 2k+1, 9), m; None for the MLP.
    pub d: Option<Tensor>,
}

/// The result of a batched forward pass.
#[derive(Debug, Clone)]
pub struct NetForward {
    /// Torques u (B, dU), N m.
    pub u: Tensor,
    /// Normalised outputs u_n = (u - mean_u) / std_u, (B, dU): what the loss compares.
    pub u_norm: Tensor,
    /// Attention weights w (B, 2k+1), rows sum to 1; None for the MLP.
    pub w: Option<Tensor>,
}

/// Write the 2k+1 window directions d^i = s_{clip(t+i, 0, T-1)} - p (i = -k..k) into `out`
/// (length 9 (2k+1), direction-major). `points` are the current end-effector points p (9, m),
/// `reference` the T points of the plan; t is 0-based and may lie beyond the reference.
/// An empty reference gives zero directions.
pub fn window_directions(
    reference: &[[f64; 9]],
    t: usize,
    points: &[f64],
    k: usize,
    out: &mut [f64],
) {
    let tt = reference.len();
    for (slot, i) in (0..=2 * k).enumerate() {
        let d = &mut out[slot * 9..slot * 9 + 9];
        if tt == 0 {
            d.fill(0.0);
            continue;
        }
        let idx = (t + i).saturating_sub(k).min(tt - 1);
        for c in 0..9 {
            d[c] = reference[idx][c] - points[c];
        }
    }
}

/// A policy network (attention or plain MLP) with candle parameters.
///
/// Built by [`Net::new`] (seeded initial weights), trained by [`super::train_bc`] (in place,
/// continuing from the current weights), stored by [`Net::to_safetensors`], and turned into
/// a fast [`super::NetPolicy`] by [`Net::policy`]. `clone()` shares the parameters (candle
/// variables are reference counted); [`Net::deep_clone`] copies them, e.g. to fine-tune a
/// pre-trained network while keeping the original.
#[derive(Debug, Clone)]
pub struct Net {
    pub(crate) config: NetConfig,
    pub(crate) layout: StateLayout,
    pub(crate) dtype: NetDType,
    pub(crate) norm: Normalization,
    norm_t: NormTensors,
    pub(crate) attention: Vec<Layer>,
    pub(crate) action: Vec<Layer>,
}

/// (in, out) sizes of the layers of one MLP.
pub(crate) type Shapes = Vec<(usize, usize)>;

/// The (in, out) sizes of each layer of both MLPs (attention, action).
pub(crate) fn layer_shapes(config: &NetConfig, layout: StateLayout) -> (Shapes, Shapes) {
    let chain = |n_in: usize, hidden: &[usize], n_out: usize| {
        let mut sizes = vec![n_in];
        sizes.extend_from_slice(hidden);
        sizes.push(n_out);
        sizes.windows(2).map(|w| (w[0], w[1])).collect::<Vec<_>>()
    };
    match config.kind {
        NetKind::Attention => (
            chain(
                9 * config.window() + 9,
                &config.attention_hidden,
                config.window(),
            ),
            chain(layout.dx() + 9, &config.action_hidden, layout.du()),
        ),
        NetKind::Mlp => (
            Vec::new(),
            chain(layout.dx(), &config.action_hidden, layout.du()),
        ),
    }
}

impl Net {
    /// A network of `config` for an arm of `layout.dof` joints, parameters of `dtype`,
    /// initialised from `tree` (stream [`Purpose::Network`] at `[TAG_INIT, mlp, layer]`):
    /// weights Glorot-uniform, U(-a, a) with a = sqrt(6 / (in + out)), biases zero (the
    /// TensorFlow dense-layer defaults). The draws are f64 then rounded to `dtype`, so the
    /// same seed gives bit-identical weights. The normalisation starts as the identity.
    pub fn new(
        config: &NetConfig,
        layout: StateLayout,
        dtype: NetDType,
        tree: &SeedTree,
    ) -> Result<Net, NnError> {
        config.validate()?;
        if layout.dof == 0 {
            return Err(NnError::Config {
                field: "layout.dof".into(),
                value: "0".into(),
                why: "the arm needs at least one joint".into(),
            });
        }
        let (att, act) = layer_shapes(config, layout);
        let build = |shapes: &[(usize, usize)], which: u64| -> Result<Vec<Layer>, NnError> {
            let mut out = Vec::new();
            for (li, &(n_in, n_out)) in shapes.iter().enumerate() {
                let mut rng = tree.rng(Purpose::Network, &[TAG_INIT, which, li as u64]);
                let a = (6.0 / (n_in + n_out) as f64).sqrt();
                let w: Vec<f64> = (0..n_in * n_out)
                    .map(|_| (2.0 * rng.random::<f64>() - 1.0) * a)
                    .collect();
                let wt =
                    Tensor::from_vec(w, (n_out, n_in), &Device::Cpu)?.to_dtype(dtype.candle())?;
                let bt = Tensor::zeros(n_out, dtype.candle(), &Device::Cpu)?;
                out.push(Layer {
                    w: Var::from_tensor(&wt)?,
                    b: Var::from_tensor(&bt)?,
                });
            }
            Ok(out)
        };
        let norm = Normalization::identity(layout);
        Ok(Net {
            config: config.clone(),
            layout,
            dtype,
            norm_t: NormTensors::new(&norm, dtype.candle())?,
            norm,
            attention: build(&att, 0)?,
            action: build(&act, 1)?,
        })
    }

    /// Assemble from loaded parts (shapes checked by the caller).
    pub(crate) fn from_parts(
        config: NetConfig,
        layout: StateLayout,
        dtype: NetDType,
        norm: Normalization,
        attention: Vec<Layer>,
        action: Vec<Layer>,
    ) -> Result<Net, NnError> {
        Ok(Net {
            norm_t: NormTensors::new(&norm, dtype.candle())?,
            config,
            layout,
            dtype,
            norm,
            attention,
            action,
        })
    }

    /// The architecture.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// The state layout (dX, dU) the network was built for.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }

    /// The parameters' number type.
    pub fn dtype(&self) -> NetDType {
        self.dtype
    }

    /// The input/output scaling.
    pub fn normalization(&self) -> &Normalization {
        &self.norm
    }

    /// Replace the input/output scaling (validated). The weights are not changed, so the
    /// network computes a different function unless it is retrained.
    pub fn set_normalization(&mut self, norm: Normalization) -> Result<(), NnError> {
        norm.validate(self.layout)?;
        self.norm_t = NormTensors::new(&norm, self.dtype.candle())?;
        self.norm = norm;
        Ok(())
    }

    /// Every parameter with its name, in a fixed order: `attention.{i}.weight` (out, in),
    /// `attention.{i}.bias`, then `action.{i}.weight`, `action.{i}.bias`. The variables are
    /// shared with the network: setting one changes it (finite-difference checks do).
    pub fn vars(&self) -> Vec<(String, Var)> {
        let mut out = Vec::new();
        for (prefix, layers) in [("attention", &self.attention), ("action", &self.action)] {
            for (i, l) in layers.iter().enumerate() {
                out.push((format!("{prefix}.{i}.weight"), l.w.clone()));
                out.push((format!("{prefix}.{i}.bias"), l.b.clone()));
            }
        }
        out
    }

    /// The parameters in a candle [`VarMap`] (names as [`Net::vars`]), sharing storage.
    pub fn varmap(&self) -> Result<VarMap, NnError> {
        let vm = VarMap::new();
        {
            let mut data = vm.data().lock().map_err(|_| NnError::Data {
                what: "varmap".into(),
                why: "lock poisoned".into(),
            })?;
            for (name, v) in self.vars() {
                data.insert(name, v);
            }
        }
        Ok(vm)
    }

    /// Number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        self.vars().iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// A copy with its own parameter storage.
    pub fn deep_clone(&self) -> Result<Net, NnError> {
        let copy = |ls: &[Layer]| -> Result<Vec<Layer>, NnError> {
            ls.iter()
                .map(|l| {
                    Ok(Layer {
                        w: Var::from_tensor(&l.w.as_tensor().copy()?)?,
                        b: Var::from_tensor(&l.b.as_tensor().copy()?)?,
                    })
                })
                .collect()
        };
        Ok(Net {
            config: self.config.clone(),
            layout: self.layout,
            dtype: self.dtype,
            norm: self.norm.clone(),
            norm_t: self.norm_t.clone(),
            attention: copy(&self.attention)?,
            action: copy(&self.action)?,
        })
    }

    /// Build the input tensors of a batch: row j is the state `xs[j]` (dX) at step `ts[j]`
    /// following `references[j]` (T points; ignored by the MLP, required non-empty by the
    /// attention network).
    pub fn inputs(
        &self,
        xs: &[&[f64]],
        ts: &[usize],
        references: &[&[[f64; 9]]],
    ) -> Result<NetInputs, NnError> {
        let (dx, b) = (self.layout.dx(), xs.len());
        if ts.len() != b || references.len() != b {
            return Err(NnError::Shape {
                what: "inputs: steps and references per state".into(),
                expected: b,
                got: ts.len().min(references.len()),
            });
        }
        let mut xf = Vec::with_capacity(b * dx);
        for (j, x) in xs.iter().enumerate() {
            if x.len() != dx {
                return Err(NnError::Shape {
                    what: format!("inputs: state {j}"),
                    expected: dx,
                    got: x.len(),
                });
            }
            xf.extend_from_slice(x);
        }
        let dt = self.dtype.candle();
        let x = super::ops::tensor(&xf, &[b, dx], dt)?;
        let d = match self.config.kind {
            NetKind::Mlp => None,
            NetKind::Attention => {
                let w = self.config.window();
                let mut df = vec![0.0; b * w * 9];
                for j in 0..b {
                    if references[j].is_empty() {
                        return Err(NnError::Data {
                            what: format!("inputs: reference of state {j}"),
                            why: "the attention network needs a reference of at least one point"
                                .into(),
                        });
                    }
                    let p = &xs[j][self.layout.points()..self.layout.points() + 9];
                    window_directions(
                        references[j],
                        ts[j],
                        p,
                        self.config.k,
                        &mut df[j * w * 9..(j + 1) * w * 9],
                    );
                }
                Some(super::ops::tensor(&df, &[b, w, 9], dt)?)
            }
        };
        Ok(NetInputs { x, d })
    }

    /// The batched forward pass on raw inputs (differentiable in the parameters and in the
    /// inputs): normalise, attend (attention kind), action MLP, de-normalise.
    pub fn forward(&self, inp: &NetInputs) -> Result<NetForward, NnError> {
        let n = &self.norm_t;
        let xn = inp.x.broadcast_sub(&n.x_mean)?.broadcast_mul(&n.x_inv)?;
        let (a_in, w) = match (self.config.kind, &inp.d) {
            (NetKind::Mlp, _) => (xn, None),
            (NetKind::Attention, None) => {
                return Err(NnError::Data {
                    what: "forward".into(),
                    why: "the attention network needs the window directions (NetInputs::d)".into(),
                });
            }
            (NetKind::Attention, Some(d)) => {
                let dn = d.broadcast_mul(&n.d_inv)?;
                let vel = xn.narrow(1, self.layout.point_vels(), 9)?;
                let att_in = Tensor::cat(&[&dn.flatten_from(1)?, &vel], 1)?;
                let logits = mlp(&self.attention, &att_in, self.config.activation)?;
                let m = logits.max_keepdim(D::Minus1)?.detach();
                let e = logits.broadcast_sub(&m)?.exp()?;
                let w = e.broadcast_div(&e.sum_keepdim(D::Minus1)?)?;
                let da = w.unsqueeze(2)?.broadcast_mul(&dn)?.sum(1)?;
                (Tensor::cat(&[&xn, &da], 1)?, Some(w))
            }
        };
        let u_norm = mlp(&self.action, &a_in, self.config.activation)?;
        let u = u_norm.broadcast_mul(&n.u_std)?.broadcast_add(&n.u_mean)?;
        Ok(NetForward { u, u_norm, w })
    }

    /// Torques of a batch as f64 rows (a convenience over [`Net::inputs`] + [`Net::forward`]).
    pub fn predict(
        &self,
        xs: &[&[f64]],
        ts: &[usize],
        references: &[&[[f64; 9]]],
    ) -> Result<Vec<Vec<f64>>, NnError> {
        let f = self.forward(&self.inputs(xs, ts, references)?)?;
        Ok(f.u.to_dtype(DType::F64)?.to_vec2::<f64>()?)
    }
}
