//! The cloning's arithmetic on flat buffers: the batched forward pass keeping what the
//! backward pass needs, the gradient of the loss in every parameter, and Adam.
//!
//! [`super::train_bc`] runs on this instead of candle's autograd: on these sizes (64 rows, a
//! few hundred units) candle spends most of a step allocating tensors and waking its worker
//! pool, not multiplying (`docs/decisions.md`, "Training without autograd"). Here every
//! buffer is allocated once, the products are the same gemm kernels on the calling thread,
//! and every sum runs in a fixed order, so a step gives the same bits on any thread count.
//! `tests/it/nn_grad.rs` checks the gradients against candle's.

use super::{Activation, NetKind};

/// The float types the networks store: f32 (training) and f64 (gradient checks).
pub(crate) trait Real:
    Copy
    + Default
    + PartialOrd
    + Send
    + Sync
    + 'static
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::AddAssign
{
    fn of(v: f64) -> Self;
    fn f64(self) -> f64;
    fn exp(self) -> Self;
    fn sqrt(self) -> Self;
    fn tanh(self) -> Self;
}

/// [`Real`] for a primitive float, by its own methods.
macro_rules! real {
    ($t:ty) => {
        impl Real for $t {
            fn of(v: f64) -> Self {
                v as $t
            }
            fn f64(self) -> f64 {
                self as f64
            }
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
        }
    };
}
real!(f32);
real!(f64);

/// A matrix operand of [`gemm`]: its values (element (r, c) at `r rs + c cs`) and strides.
#[derive(Clone, Copy)]
pub(crate) struct View<'a, T> {
    pub(crate) v: &'a [T],
    pub(crate) rs: usize,
    pub(crate) cs: usize,
}

/// dst (m x n, row-major) = [dst +] a (m x k) b (k x n), on the calling thread.
pub(crate) fn gemm<T: Real>(
    dst: &mut [T],
    a: View<T>,
    b: View<T>,
    (m, k, n): (usize, usize, usize),
    add: bool,
) {
    let reach = |v: &View<T>, r: usize, c: usize| (r - 1) * v.rs + (c - 1) * v.cs + 1;
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !add {
            dst[..m * n].fill(T::default());
        }
        return;
    }
    assert!(dst.len() >= m * n && a.v.len() >= reach(&a, m, k) && b.v.len() >= reach(&b, k, n));
    // SAFETY: dst holds m x n row-major values and every index of a and b that gemm reads lies
    // within their slices (asserted just above); Parallelism::None keeps gemm on this thread.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            add,
            a.v.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.v.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            T::of(1.0),
            T::of(1.0),
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The shapes of one MLP's layers, (in, out) each.
pub(crate) type Shapes = [(usize, usize)];

/// A network's parameters as flat buffers, in [`super::Net::vars`] order: each layer's weight
/// (out x in, row-major) then its bias, the attention MLP's layers first.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Params<T> {
    pub(crate) t: Vec<Vec<T>>,
}

/// The rows of one minibatch, already normalised: states (B x dX), window directions (B x w x
/// 9, attention only), target actions (B x dU) and the loss metric of each row (B x dU x dU,
/// the precision loss only).
pub(crate) struct Batch<'a, T> {
    pub(crate) n: usize,
    pub(crate) x: &'a [T],
    pub(crate) d: &'a [T],
    pub(crate) u: &'a [T],
    pub(crate) m: Option<&'a [T]>,
}

/// The fixed sizes of a network: its kind, activation, layer shapes, state and action sizes,
/// window and where the points' velocities start in the state.
#[derive(Debug, Clone)]
pub(crate) struct Arch {
    pub(crate) kind: NetKind,
    pub(crate) act: Activation,
    pub(crate) att: Vec<(usize, usize)>,
    pub(crate) action: Vec<(usize, usize)>,
    pub(crate) dx: usize,
    pub(crate) du: usize,
    pub(crate) w: usize,
    pub(crate) vel: usize,
}

/// What one forward pass leaves for the backward pass, sized for up to `cap` rows: each
/// layer's input (the previous layer's activated output), the softmax weights, the output.
pub(crate) struct Work<T> {
    cap: usize,
    att_in: Vec<Vec<T>>,
    act_in: Vec<Vec<T>>,
    logits: Vec<T>,
    s: Vec<T>,
    out: Vec<T>,
    g: Vec<T>,
    g2: Vec<T>,
    /// One row's action residual (dU) and its softmax weights' gradient (w).
    res: Vec<T>,
    ds: Vec<T>,
}

impl<T: Real> Work<T> {
    /// Buffers for batches of up to `cap` rows.
    pub(crate) fn new(arch: &Arch, cap: usize) -> Work<T> {
        let ins = |s: &Shapes| {
            s.iter()
                .map(|&(i, _)| vec![T::default(); cap * i])
                .collect()
        };
        let widest = arch
            .att
            .iter()
            .chain(&arch.action)
            .map(|&(i, o)| i.max(o))
            .max()
            .unwrap_or(0);
        Work {
            cap,
            att_in: ins(&arch.att),
            act_in: ins(&arch.action),
            logits: vec![T::default(); cap * arch.w],
            s: vec![T::default(); cap * arch.w],
            out: vec![T::default(); cap * arch.du],
            g: vec![T::default(); cap * widest],
            g2: vec![T::default(); cap * widest],
            res: vec![T::default(); arch.du],
            ds: vec![T::default(); arch.w],
        }
    }
}

/// z = a W^T + b for the n rows of `a` (W is (out, in), row-major).
fn dense<T: Real>(p: &[Vec<T>], (i, o): (usize, usize), a: &[T], z: &mut [T], n: usize) {
    let (w, b) = (&p[0], &p[1]);
    let wt = View { v: w, rs: 1, cs: i };
    gemm(z, View { v: a, rs: i, cs: 1 }, wt, (n, i, o), false);
    for row in z[..n * o].chunks_exact_mut(o) {
        for (zj, bj) in row.iter_mut().zip(b) {
            *zj += *bj;
        }
    }
}

fn activate<T: Real>(z: &mut [T], act: Activation) {
    match act {
        Activation::Relu => z.iter_mut().for_each(|v| {
            if *v < T::default() {
                *v = T::default()
            }
        }),
        Activation::Tanh => z.iter_mut().for_each(|v| *v = v.tanh()),
    }
}

/// One MLP forward over `n` rows whose input is already in `ins[0]`: fills every later layer's
/// input and writes the output to `out`.
fn mlp_forward<T: Real>(
    p: &[Vec<T>],
    shapes: &Shapes,
    act: Activation,
    ins: &mut [Vec<T>],
    out: &mut [T],
    n: usize,
) {
    for (l, &sh) in shapes.iter().enumerate() {
        let lp = &p[2 * l..2 * l + 2];
        if l + 1 < shapes.len() {
            let (head, tail) = ins.split_at_mut(l + 1);
            dense(lp, sh, &head[l], &mut tail[0], n);
            activate(&mut tail[0][..n * sh.1], act);
        } else {
            dense(lp, sh, &ins[l], out, n);
        }
    }
}

/// One MLP backward over `n` rows from the output gradient in `g`: accumulates every layer's
/// weight and bias gradient into `grad`, and leaves the input's gradient in `g` when
/// `input_grad`. `g2` is scratch of the same size.
#[allow(clippy::too_many_arguments)]
fn mlp_backward<T: Real>(
    p: &[Vec<T>],
    grad: &mut [Vec<T>],
    shapes: &Shapes,
    act: Activation,
    ins: &[Vec<T>],
    g: &mut Vec<T>,
    g2: &mut Vec<T>,
    n: usize,
    input_grad: bool,
) {
    for (l, &(i, o)) in shapes.iter().enumerate().rev() {
        let a = &ins[l];
        let (gw, rest) = grad[2 * l..2 * l + 2].split_at_mut(1);
        let gv = View {
            v: &g[..n * o],
            rs: 1,
            cs: o,
        };
        gemm(&mut gw[0], gv, View { v: a, rs: i, cs: 1 }, (o, n, i), true);
        for row in g[..n * o].chunks_exact(o) {
            for (bj, gj) in rest[0].iter_mut().zip(row) {
                *bj += *gj;
            }
        }
        if l == 0 && !input_grad {
            break;
        }
        let w = View {
            v: &p[2 * l],
            rs: i,
            cs: 1,
        };
        gemm(
            g2,
            View {
                v: &g[..n * o],
                rs: o,
                cs: 1,
            },
            w,
            (n, o, i),
            false,
        );
        if l > 0 {
            for (gj, &aj) in g2[..n * i].iter_mut().zip(&a[..n * i]) {
                *gj = match act {
                    Activation::Relu if aj > T::default() => *gj,
                    Activation::Relu => T::default(),
                    Activation::Tanh => *gj * (T::of(1.0) - aj * aj),
                };
            }
        }
        std::mem::swap(g, g2);
    }
}

/// The forward pass over a batch: the normalised actions in `work.out` (n x dU).
pub(crate) fn forward<T: Real>(arch: &Arch, p: &Params<T>, b: &Batch<T>, work: &mut Work<T>) {
    let (n, dx, w) = (b.n, arch.dx, arch.w);
    assert!(n <= work.cap);
    let n_att = 2 * arch.att.len();
    let a0 = &mut work.act_in[0];
    match arch.kind {
        NetKind::Mlp => a0[..n * dx].copy_from_slice(&b.x[..n * dx]),
        NetKind::Attention => {
            let ai = &mut work.att_in[0];
            let na = 9 * w + 9;
            for r in 0..n {
                let row = &mut ai[r * na..(r + 1) * na];
                row[..9 * w].copy_from_slice(&b.d[r * 9 * w..(r + 1) * 9 * w]);
                row[9 * w..].copy_from_slice(&b.x[r * dx + arch.vel..r * dx + arch.vel + 9]);
            }
            mlp_forward(
                &p.t[..n_att],
                &arch.att,
                arch.act,
                &mut work.att_in,
                &mut work.logits,
                n,
            );
            for r in 0..n {
                let l = &work.logits[r * w..(r + 1) * w];
                let s = &mut work.s[r * w..(r + 1) * w];
                let mx = l.iter().fold(l[0], |m, &v| if v > m { v } else { m });
                let mut sum = T::default();
                for (si, &li) in s.iter_mut().zip(l) {
                    *si = (li - mx).exp();
                    sum += *si;
                }
                s.iter_mut().for_each(|si| *si = *si / sum);
            }
            let a0 = &mut work.act_in[0];
            for r in 0..n {
                let row = &mut a0[r * (dx + 9)..(r + 1) * (dx + 9)];
                row[..dx].copy_from_slice(&b.x[r * dx..(r + 1) * dx]);
                let da = &mut row[dx..];
                da.fill(T::default());
                for i in 0..w {
                    let si = work.s[r * w + i];
                    let di = &b.d[(r * w + i) * 9..(r * w + i + 1) * 9];
                    for (a, &dc) in da.iter_mut().zip(di) {
                        *a += si * dc;
                    }
                }
            }
        }
    }
    mlp_forward(
        &p.t[n_att..],
        &arch.action,
        arch.act,
        &mut work.act_in,
        &mut work.out,
        n,
    );
}

/// The loss of the rows in `work.out` against `b.u`, summed over the rows (sum of squared
/// errors, or of r^T M r), in f64; with `grad_scale`, also d(loss)/d(out) times it into `work.g`.
fn loss<T: Real>(arch: &Arch, b: &Batch<T>, work: &mut Work<T>, grad_scale: Option<f64>) -> f64 {
    let (n, du) = (b.n, arch.du);
    let mut total = 0.0;
    for r in 0..n {
        let o = &work.out[r * du..(r + 1) * du];
        let t = &b.u[r * du..(r + 1) * du];
        let res = &mut work.res;
        for j in 0..du {
            res[j] = o[j] - t[j];
        }
        match b.m {
            None => {
                for j in 0..du {
                    total += (res[j] * res[j]).f64();
                    if let Some(s) = grad_scale {
                        work.g[r * du + j] = T::of(2.0 * s) * res[j];
                    }
                }
            }
            Some(m) => {
                let m = &m[r * du * du..(r + 1) * du * du];
                for j in 0..du {
                    let (mut rm, mut mr) = (T::default(), T::default());
                    for i in 0..du {
                        rm += res[i] * m[i * du + j];
                        mr += m[j * du + i] * res[i];
                    }
                    total += (rm * res[j]).f64();
                    if let Some(s) = grad_scale {
                        work.g[r * du + j] = T::of(s) * (rm + mr);
                    }
                }
            }
        }
    }
    total
}

/// The batch's loss summed over its rows (see [`loss`]), forward only.
pub(crate) fn loss_sum<T: Real>(
    arch: &Arch,
    p: &Params<T>,
    b: &Batch<T>,
    work: &mut Work<T>,
) -> f64 {
    forward(arch, p, b, work);
    loss(arch, b, work, None)
}

/// The batch's loss summed over its rows and joints and divided by `rows` dU (`rows` = b.n
/// gives its mean; a batch split in parts passes the whole batch's rows), and its gradient in
/// every parameter, written into `grad` (same shapes as `p`).
pub(crate) fn gradient<T: Real>(
    arch: &Arch,
    p: &Params<T>,
    b: &Batch<T>,
    work: &mut Work<T>,
    grad: &mut Params<T>,
    rows: usize,
) -> f64 {
    let (n, dx, w) = (b.n, arch.dx, arch.w);
    forward(arch, p, b, work);
    let scale = 1.0 / (rows * arch.du) as f64;
    let total = loss(arch, b, work, Some(scale));
    grad.t.iter_mut().for_each(|g| g.fill(T::default()));
    let n_att = 2 * arch.att.len();
    let (g_att, g_act) = grad.t.split_at_mut(n_att);
    let attention = arch.kind == NetKind::Attention;
    mlp_backward(
        &p.t[n_att..],
        g_act,
        &arch.action,
        arch.act,
        &work.act_in,
        &mut work.g,
        &mut work.g2,
        n,
        attention,
    );
    if !attention {
        return total * scale;
    }
    // The action MLP's input gradient: its last 9 columns are d(loss)/d(attended direction).
    // Through the weighted sum and the softmax to the logits, into g2 (n x w).
    for r in 0..n {
        let dda = &work.g[r * (dx + 9) + dx..(r + 1) * (dx + 9)];
        let s = &work.s[r * w..(r + 1) * w];
        let ds = &mut work.ds;
        let mut dot = T::default();
        for i in 0..w {
            let di = &b.d[(r * w + i) * 9..(r * w + i + 1) * 9];
            let mut acc = T::default();
            for c in 0..9 {
                acc += dda[c] * di[c];
            }
            ds[i] = acc;
            dot += s[i] * acc;
        }
        for i in 0..w {
            work.g2[r * w + i] = s[i] * (ds[i] - dot);
        }
    }
    std::mem::swap(&mut work.g, &mut work.g2);
    mlp_backward(
        &p.t[..n_att],
        g_att,
        &arch.att,
        arch.act,
        &work.att_in,
        &mut work.g,
        &mut work.g2,
        n,
        false,
    );
    total * scale
}

/// Adam's state: the moments of every parameter and the step count.
pub(crate) struct Adam<T> {
    m: Params<T>,
    v: Params<T>,
    t: i32,
    /// Step size (changed by the learning-rate schedule).
    pub(crate) lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl<T: Real> Adam<T> {
    /// Zero moments of `p`'s shapes.
    pub(crate) fn new(p: &Params<T>, lr: f64, beta1: f64, beta2: f64, eps: f64) -> Adam<T> {
        let zeros = || Params {
            t: p.t.iter().map(|v| vec![T::default(); v.len()]).collect(),
        };
        Adam {
            m: zeros(),
            v: zeros(),
            t: 0,
            lr,
            beta1,
            beta2,
            eps,
        }
    }

    /// One update of `p` by `grad`: m and v the moving averages of the gradient and its
    /// square, theta -= lr m_hat / (sqrt(v_hat) + eps) with the bias-corrected moments.
    pub(crate) fn step(&mut self, p: &mut Params<T>, grad: &Params<T>) {
        self.t += 1;
        let (b1, b2) = (T::of(self.beta1), T::of(self.beta2));
        let (c1, c2) = (T::of(1.0 - self.beta1), T::of(1.0 - self.beta2));
        let sm = T::of(1.0 / (1.0 - self.beta1.powi(self.t)));
        let sv = T::of(1.0 / (1.0 - self.beta2.powi(self.t)));
        let (lr, eps) = (T::of(self.lr), T::of(self.eps));
        for (((th, g), m), v) in
            p.t.iter_mut()
                .zip(&grad.t)
                .zip(&mut self.m.t)
                .zip(&mut self.v.t)
        {
            for (((th, &g), m), v) in th.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = b1 * *m + c1 * g;
                *v = b2 * *v + c2 * (g * g);
                let step = (*m * sm) / ((*v * sv).sqrt() + eps);
                *th = *th - lr * step;
            }
        }
    }
}

impl Arch {
    /// The sizes of `net`.
    pub(crate) fn of(net: &super::Net) -> Arch {
        let (att, action) = super::net::layer_shapes(&net.config, net.layout);
        Arch {
            kind: net.config.kind,
            act: net.config.activation,
            att,
            action,
            dx: net.layout.dx(),
            du: net.layout.du(),
            w: net.config.window(),
            vel: net.layout.point_vels(),
        }
    }
}

impl<T: Real> Params<T> {
    /// A copy of `net`'s parameters (exact: f32 and f64 values pass through f64 unchanged).
    pub(crate) fn of(net: &super::Net) -> Result<Params<T>, super::NnError> {
        let mut t = Vec::new();
        for (_, v) in net.vars() {
            let flat = v
                .as_tensor()
                .flatten_all()?
                .to_dtype(candle_core::DType::F64)?;
            t.push(flat.to_vec1::<f64>()?.into_iter().map(T::of).collect());
        }
        Ok(Params { t })
    }

    /// Write these values into `net`'s parameters (shapes as [`Params::of`] gave them).
    pub(crate) fn store(&self, net: &super::Net) -> Result<(), super::NnError> {
        let dtype = net.dtype.candle();
        for ((_, v), vals) in net.vars().iter().zip(&self.t) {
            let f: Vec<f64> = vals.iter().map(|x| x.f64()).collect();
            let t = candle_core::Tensor::from_vec(f, v.shape(), &candle_core::Device::Cpu)?
                .to_dtype(dtype)?;
            v.set(&t)?;
        }
        Ok(())
    }
}
