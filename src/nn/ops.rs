//! The network's matrix product: a single-threaded candle custom op with its own backward.
//!
//! candle's CPU matmul asks for the thread count on every call, and without
//! `RAYON_NUM_THREADS` in the environment that lookup reads `/proc/cpuinfo`, which on these
//! small products costs far more than the product itself (`docs/decisions.md`, "The
//! products' kernels").
//! This op calls the same gemm kernels directly with `Parallelism::None`: no lookup, never a
//! thread, so products are bit-identical on any thread count and under any environment.

use candle_core::{CpuStorage, CustomOp2, DType, Device, Layout, Result, Shape, Tensor};

use super::backprop::{Real, View, gemm};

struct MatMul;

fn dims2(l: &Layout, which: &str) -> Result<(usize, usize)> {
    match l.dims() {
        &[r, c] => Ok((r, c)),
        d => Err(candle_core::Error::Msg(format!(
            "fitbench matmul: {which} must be 2-D, got shape {d:?}"
        ))),
    }
}

/// The largest storage index a 2-D layout reaches, plus one.
fn extent(l: &Layout, rows: usize, cols: usize) -> usize {
    if rows == 0 || cols == 0 {
        return l.start_offset();
    }
    l.start_offset() + (rows - 1) * l.stride()[0] + (cols - 1) * l.stride()[1] + 1
}

/// A 2-D operand's values from its start and its strides.
fn view<'a, T>(v: &'a [T], l: &Layout) -> View<'a, T> {
    View {
        v: &v[l.start_offset().min(v.len())..],
        rs: l.stride()[0],
        cs: l.stride()[1],
    }
}

/// C (m x n) = A (m x k) B (k x n) with A, B at any strides, by gemm on the calling thread.
fn kernel<T: Real>(
    a: &[T],
    la: &Layout,
    b: &[T],
    lb: &Layout,
    (m, k, n): (usize, usize, usize),
) -> Result<Vec<T>> {
    if extent(la, m, k) > a.len() || extent(lb, k, n) > b.len() {
        return Err(candle_core::Error::Msg(
            "fitbench matmul: a layout reaches past its storage".into(),
        ));
    }
    let mut c = vec![T::default(); m * n];
    gemm(&mut c, view(a, la), view(b, lb), (m, k, n), false);
    Ok(c)
}

impl CustomOp2 for MatMul {
    fn name(&self) -> &'static str {
        "fitbench-matmul"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (m, k) = dims2(l1, "lhs")?;
        let (k2, n) = dims2(l2, "rhs")?;
        if k != k2 {
            return Err(candle_core::Error::Msg(format!(
                "fitbench matmul: inner sizes differ ({m}x{k} by {k2}x{n})"
            )));
        }
        let out = match (s1, s2) {
            (CpuStorage::F32(a), CpuStorage::F32(b)) => {
                CpuStorage::F32(kernel(a, l1, b, l2, (m, k, n))?)
            }
            (CpuStorage::F64(a), CpuStorage::F64(b)) => {
                CpuStorage::F64(kernel(a, l1, b, l2, (m, k, n))?)
            }
            _ => {
                return Err(candle_core::Error::Msg(
                    "fitbench matmul: operands must both be f32 or both f64".into(),
                ));
            }
        };
        Ok((out, Shape::from((m, n))))
    }

    fn bwd(
        &self,
        a: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        g: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        // dL/dA = G B^T, dL/dB = A^T G.
        Ok((Some(matmul(g, &b.t()?)?), Some(matmul(&a.t()?, g)?)))
    }
}

/// A B for 2-D tensors (differentiable in both).
pub(crate) fn matmul(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    a.apply_op2(b, MatMul)
}

/// A tensor of `dtype` from f64 values, converted element by element here (candle's
/// conversion of large tensors goes through its spinning worker pool).
pub(crate) fn tensor(values: &[f64], shape: &[usize], dtype: DType) -> Result<Tensor> {
    match dtype {
        DType::F32 => Tensor::from_vec(
            values.iter().map(|v| *v as f32).collect::<Vec<f32>>(),
            shape,
            &Device::Cpu,
        ),
        _ => Tensor::from_slice(values, shape, &Device::Cpu)?.to_dtype(dtype),
    }
}
