//! Small allocation-free dense linear-algebra helpers on nalgebra `DMatrix` buffers.
//!
//! nalgebra's dynamic `gemm` hands matrices larger than 5 x 5 to `matrixmultiply` using their
//! strides, so a transposed *view* (swapped strides, no copy) multiplies at full speed without
//! the allocation that `transpose()` makes. Below that size nalgebra 0.35's fallback
//! (`axcpy_uninit`) takes the length of a strided column from its underlying slice and writes
//! past the output: so strided views are only ever handed to `gemm` through [`gemm_at`] and
//! [`gemm_bt`], which use them only on the `matrixmultiply` path and plain loops otherwise.
//! The Cholesky routines work in place on caller buffers, blocked so that large factors do
//! most of their work in `matrixmultiply` products, and the hot loops of the trajectory
//! optimiser never allocate. The products are `matrixmultiply`'s, not the `gemm` crate's,
//! which without its `nightly` feature has AVX2 kernels only and is the slower of the two on
//! most of these shapes (`docs/decisions.md`, "The products' kernels").

use nalgebra::{DMatrix, Dyn, Matrix, MatrixView, MatrixViewMut, Storage, StorageMut};

/// nalgebra's threshold above which `gemm` on dynamic matrices uses `matrixmultiply`.
const SMALL_DIM: usize = 5;

fn big(r1: usize, c1: usize, r2: usize, c2: usize) -> bool {
    r1 > SMALL_DIM && c1 > SMALL_DIM && r2 > SMALL_DIM && c2 > SMALL_DIM
}

/// The small-size fallback of the products below: `y_ij = alpha sum_k prod(i, j, k) + beta
/// y_ij` over `inner` terms (`beta = 0` ignores the old `y`, even a NaN in it).
fn naive_gemm<SY>(
    y: &mut Matrix<f64, Dyn, Dyn, SY>,
    alpha: f64,
    beta: f64,
    inner: usize,
    prod: impl Fn(usize, usize, usize) -> f64,
) where
    SY: StorageMut<f64, Dyn, Dyn>,
{
    let (r1, c1) = y.shape();
    for j in 0..c1 {
        for i in 0..r1 {
            let mut s = 0.0;
            for k in 0..inner {
                s += prod(i, j, k);
            }
            y[(i, j)] = if beta == 0.0 {
                alpha * s
            } else {
                alpha * s + beta * y[(i, j)]
            };
        }
    }
}

/// `y = alpha A^T B + beta y` without allocating (`y`: a.ncols x b.ncols).
pub fn gemm_at<SY, SB>(
    y: &mut Matrix<f64, Dyn, Dyn, SY>,
    alpha: f64,
    a: &DMatrix<f64>,
    b: &Matrix<f64, Dyn, Dyn, SB>,
    beta: f64,
) where
    SY: StorageMut<f64, Dyn, Dyn>,
    SB: Storage<f64, Dyn, Dyn>,
{
    let (r1, c1) = y.shape();
    assert!(
        a.nrows() == b.nrows() && r1 == a.ncols() && c1 == b.ncols(),
        "gemm_at: dimension mismatch"
    );
    if big(r1, c1, a.ncols(), a.nrows()) {
        y.gemm(alpha, &tview(a), b, beta);
    } else {
        naive_gemm(y, alpha, beta, a.nrows(), |i, j, k| a[(k, i)] * b[(k, j)]);
    }
}

/// `y = alpha A B^T + beta y` without allocating (`y`: a.nrows x b.nrows).
pub fn gemm_bt<SY, SA>(
    y: &mut Matrix<f64, Dyn, Dyn, SY>,
    alpha: f64,
    a: &Matrix<f64, Dyn, Dyn, SA>,
    b: &DMatrix<f64>,
    beta: f64,
) where
    SY: StorageMut<f64, Dyn, Dyn>,
    SA: Storage<f64, Dyn, Dyn>,
{
    let (r1, c1) = y.shape();
    assert!(
        a.ncols() == b.ncols() && r1 == a.nrows() && c1 == b.nrows(),
        "gemm_bt: dimension mismatch"
    );
    if big(r1, c1, a.nrows(), a.ncols()) {
        y.gemm(alpha, a, &tview(b), beta);
    } else {
        naive_gemm(y, alpha, beta, a.ncols(), |i, j, k| a[(i, k)] * b[(j, k)]);
    }
}

/// `y = A B` without allocating (`y`: a.nrows x b.ncols, already that shape); `a` may be a
/// strided view.
pub fn gemm_into<SY, SA, SB>(
    y: &mut Matrix<f64, Dyn, Dyn, SY>,
    a: &Matrix<f64, Dyn, Dyn, SA>,
    b: &Matrix<f64, Dyn, Dyn, SB>,
) where
    SY: StorageMut<f64, Dyn, Dyn>,
    SA: Storage<f64, Dyn, Dyn>,
    SB: Storage<f64, Dyn, Dyn>,
{
    let (r1, c1) = y.shape();
    assert!(
        a.ncols() == b.nrows() && r1 == a.nrows() && c1 == b.ncols(),
        "gemm_into: dimension mismatch"
    );
    if big(r1, c1, a.nrows(), a.ncols()) {
        y.gemm(1.0, a, b, 0.0);
    } else {
        naive_gemm(y, 1.0, 0.0, a.ncols(), |i, j, k| a[(i, k)] * b[(k, j)]);
    }
}

/// A strided read-only view used for transposes.
pub type TView<'a> = MatrixView<'a, f64, Dyn, Dyn, Dyn, Dyn>;

/// The transpose of `a` as a strided view (no copy). Only for `gemm` on matrices larger than
/// 5 x 5 (see the module documentation); use [`gemm_at`] / [`gemm_bt`].
fn tview(a: &DMatrix<f64>) -> TView<'_> {
    let (r, c) = a.shape();
    if r == 0 || c == 0 {
        return TView::from_slice_with_strides(&[], c, r, 1, 1);
    }
    TView::from_slice_with_strides(a.as_slice(), c, r, r, 1)
}

/// Replace `a` by `(a + a^T) / 2` in place (square `a`).
pub fn symmetrize(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    for j in 0..n {
        for i in (j + 1)..n {
            let m = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = m;
            a[(j, i)] = m;
        }
    }
}

/// Block size of [`cholesky_in_place`] and [`lower_triangular_inverse`]: matrices up to this
/// size use the unblocked loops alone (so the small factors of the trajectory optimiser have
/// the bits of the plain column loops); larger ones do most of their work in matrix products
/// (`matrixmultiply`, much faster than the column loops on the mixture's 71 x 71
/// covariances).
pub(crate) const NB: usize = 24;

/// A column-major sub-block: (slice, rows, cols, column stride); element (i, j) is
/// `slice[i + j * stride]`.
pub(crate) type Block<'a> = (&'a [f64], usize, usize, usize);

/// A read-only strided view of a block: `transposed` swaps its rows and columns.
fn block_view(b: Block<'_>, transposed: bool) -> MatrixView<'_, f64, Dyn, Dyn, Dyn, Dyn> {
    let (s, r, c, ld) = b;
    if transposed {
        TView::from_slice_with_strides(s, c, r, ld, 1)
    } else {
        TView::from_slice_with_strides(s, r, c, 1, ld)
    }
}

/// `y = alpha a op(b) + beta y` on column-major sub-blocks (see [`Block`]), `op(b)` the
/// transpose where `bt`:
/// `matrixmultiply` through nalgebra when every dimension exceeds [`SMALL_DIM`] (strided
/// views are safe there), plain loops otherwise (see the module documentation).
pub(crate) fn gemm_blocks(
    y: (&mut [f64], usize, usize, usize),
    alpha: f64,
    a: Block<'_>,
    b: Block<'_>,
    bt: bool,
    beta: f64,
) {
    let (ys, r, c, ly) = y;
    let av = block_view(a, false);
    let bv = block_view(b, bt);
    assert!(
        av.nrows() == r && bv.ncols() == c && av.ncols() == bv.nrows(),
        "block product: dimension mismatch"
    );
    if r == 0 || c == 0 {
        return;
    }
    let mut yv =
        MatrixViewMut::<f64, Dyn, Dyn, Dyn, Dyn>::from_slice_with_strides_mut(ys, r, c, 1, ly);
    if big(r, c, av.nrows(), av.ncols()) {
        yv.gemm(alpha, &av, &bv, beta);
    } else {
        naive_gemm(&mut yv, alpha, beta, av.ncols(), |i, j, k| {
            av[(i, k)] * bv[(k, j)]
        });
    }
}

/// The columns `j0..j1` of the Cholesky factor of `s` (n x n, column-major), left-looking
/// over the columns `j0..j` only (the earlier columns' contributions were already
/// subtracted): column j of L is column j of A minus L_jk times the tail of column k
/// (contiguous axpys). False if a pivot is not positive and finite.
fn cholesky_columns(s: &mut [f64], n: usize, j0: usize, j1: usize) -> bool {
    for j in j0..j1 {
        let (done, rest) = s.split_at_mut(j * n);
        let col = &mut rest[j..n];
        for k in j0..j {
            let ck = &done[k * n + j..k * n + n];
            let ljk = ck[0];
            if ljk != 0.0 {
                for (x, l) in col.iter_mut().zip(ck) {
                    *x -= ljk * l;
                }
            }
        }
        let d = col[0];
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let ljj = d.sqrt();
        col[0] = ljj;
        let inv = 1.0 / ljj;
        for x in &mut col[1..] {
            *x *= inv;
        }
    }
    true
}

/// In-place lower Cholesky factor of the symmetric matrix `a` (only the lower triangle is
/// read); on success `a = L` with zeros above the diagonal. Returns false (and leaves `a`
/// partly overwritten) if `a` is not numerically positive definite or holds non-finite values.
///
/// Right-looking by blocks of `NB` (24) columns: each block column is factored by the column
/// loops, then the lower triangle of the trailing matrix is updated by matrix products, one
/// per block column of it.
pub fn cholesky_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    let s = a.as_mut_slice();
    let mut kb = 0;
    while kb < n {
        let b = NB.min(n - kb);
        if !cholesky_columns(s, n, kb, kb + b) {
            return false;
        }
        // A22 -= L21 L21^T on and below the diagonal, block column by block column.
        let (left, right) = s.split_at_mut((kb + b) * n);
        let mut jb = kb + b;
        while jb < n {
            let w = NB.min(n - jb);
            let rows = n - jb;
            // y = A[jb.., jb..jb+w]; a = L[jb.., kb..kb+b]; b = L[jb..jb+w, kb..kb+b].
            let yoff = (jb - kb - b) * n + jb;
            let aoff = kb * n + jb;
            gemm_blocks(
                (&mut right[yoff..], rows, w, n),
                -1.0,
                (&left[aoff..], rows, b, n),
                (&left[aoff..], w, b, n),
                true,
                1.0,
            );
            jb += w;
        }
        kb += b;
    }
    for j in 1..n {
        for i in 0..j {
            s[j * n + i] = 0.0;
        }
    }
    true
}

/// The inverse of the lower-triangular `l` (non-zero diagonal) written into `out` (same
/// shape, lower triangular). Each diagonal block of `NB` (24) is inverted by forward
/// substitution on its unit columns; the blocks below the diagonal follow from the rows
/// above by matrix products: `X_ij = -X_ii (sum_{j<=k<i} L_ik X_kj)`, a row block at a time.
pub fn lower_triangular_inverse(l: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    let n = l.nrows();
    out.fill(0.0);
    let ls = l.as_slice();
    let os = out.as_mut_slice();
    // Scratch for the row block's product (NB x n at most), on the stack.
    let mut scratch = [0.0f64; NB * 128];
    let mut heap = Vec::new();
    let t: &mut [f64] = if NB * n <= scratch.len() {
        &mut scratch[..NB * n]
    } else {
        heap.resize(NB * n, 0.0);
        &mut heap
    };
    let mut rb = 0;
    while rb < n {
        let b = NB.min(n - rb);
        // Diagonal block: forward substitution on each unit column.
        for j in rb..rb + b {
            let x = &mut os[j * n..(j + 1) * n];
            x[j] = 1.0;
            for k in j..rb + b {
                let xk = x[k] / ls[k * n + k];
                x[k] = xk;
                if xk != 0.0 {
                    for (xi, lik) in x[k + 1..rb + b]
                        .iter_mut()
                        .zip(&ls[k * n + k + 1..k * n + rb + b])
                    {
                        *xi -= lik * xk;
                    }
                }
            }
        }
        if rb > 0 {
            // T = L[rb.., 0..rb] X[0..rb, 0..rb] (b x rb), then X[rb.., 0..rb] = -X_ii T.
            let tt = &mut t[..b * rb];
            gemm_blocks(
                (tt, b, rb, b),
                1.0,
                (&ls[rb..], b, rb, n),
                (os, rb, rb, n),
                false,
                0.0,
            );
            let (head, diag) = os.split_at_mut(rb * n);
            let xii: &[f64] = &diag[rb..];
            // X_ii is read from columns rb.. (after `head`), written block: columns 0..rb.
            gemm_blocks(
                (&mut head[rb..], b, rb, n),
                -1.0,
                (xii, b, b, n),
                (tt, b, rb, b),
                false,
                0.0,
            );
        }
        rb += b;
    }
}

/// `sum a_i b_i` over the shorter length, in four interleaved partial sums (a fixed order, so
/// the same bits on every run; the compiler can keep the four in one vector register, which a
/// single running sum forbids).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ar.iter().zip(br) {
        tail += x * y;
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// Solve `L L^T X = B` in place (`b` becomes `X`), `l` a lower Cholesky factor.
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    assert!(
        l.ncols() == n && b.nrows() == n,
        "cholesky_solve: dimension mismatch"
    );
    let ls = l.as_slice();
    for x in b.as_mut_slice().chunks_exact_mut(n.max(1)) {
        // L y = b: column-oriented forward substitution (contiguous axpys).
        for k in 0..n {
            let xk = x[k] / ls[k * n + k];
            x[k] = xk;
            for (xi, lik) in x[k + 1..].iter_mut().zip(&ls[k * n + k + 1..(k + 1) * n]) {
                *xi -= lik * xk;
            }
        }
        // L^T x = y: backward substitution (contiguous dot products down L's columns).
        for k in (0..n).rev() {
            let d = dot(&x[k + 1..], &ls[k * n + k + 1..(k + 1) * n]);
            x[k] = (x[k] - d) / ls[k * n + k];
        }
    }
}

/// Solve `X L L^T = B` in place (`b`, m x n, becomes `X = B (L L^T)^-1`), `l` an n x n lower
/// Cholesky factor: for a symmetric `A = L L^T` this is `(A^-1 B^T)^T`, the transposed
/// solve, without a transpose. Column-oriented on both triangles, so every inner loop is an
/// axpy along one contiguous column of `b` (m long): much faster than column-by-column
/// substitution when `b` has many rows (`cholesky_solve_in_place` on 32 columns of 39 spends
/// its time in 39-long dependent loops).
pub fn cholesky_solve_right_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    let m = b.nrows();
    assert!(
        l.ncols() == n && b.ncols() == n,
        "cholesky_solve_right: dimension mismatch"
    );
    if m == 0 || n == 0 {
        return;
    }
    let ls = l.as_slice();
    let bs = b.as_mut_slice();
    // Y L^T = B: column j of Y = (B_j - sum_{k<j} L_jk Y_k) / L_jj, forward in j.
    for j in 0..n {
        let (done, rest) = bs.split_at_mut(j * m);
        let terms = (0..j).map(|k| (ls[k * n + j], &done[k * m..(k + 1) * m]));
        subtract_scaled(&mut rest[..m], terms, 1.0 / ls[j * n + j]);
    }
    // Z L = Y: column j of Z = (Y_j - sum_{k>j} L_kj Z_k) / L_jj, backward in j.
    for j in (0..n).rev() {
        let (head, later) = bs.split_at_mut((j + 1) * m);
        let terms = (j + 1..n).map(|k| (ls[j * n + k], &later[(k - j - 1) * m..(k - j) * m]));
        subtract_scaled(&mut head[j * m..], terms, 1.0 / ls[j * n + j]);
    }
}

/// Rows that [`subtract_scaled`] keeps in registers at once.
const ROWS: usize = 8;

/// `x_i = (x_i - c_1 s_1i - c_2 s_2i - ...) * scale` over the terms `(c, s)` in their order,
/// each subtracted on its own and a term with `c = 0` skipped: the same bits as one
/// `x -= c s` pass over `x` per term then `x *= scale`, with [`ROWS`] elements of `x` held
/// in registers across the terms instead of loaded and stored once per term.
fn subtract_scaled<'a>(
    x: &mut [f64],
    terms: impl Iterator<Item = (f64, &'a [f64])> + Clone,
    scale: f64,
) {
    let mut chunks = x.chunks_exact_mut(ROWS);
    let mut i0 = 0;
    for chunk in &mut chunks {
        let mut acc = [0.0; ROWS];
        acc.copy_from_slice(chunk);
        for (c, s) in terms.clone() {
            if c != 0.0 {
                for (a, v) in acc.iter_mut().zip(&s[i0..i0 + ROWS]) {
                    *a -= c * v;
                }
            }
        }
        for (y, a) in chunk.iter_mut().zip(acc) {
            *y = a * scale;
        }
        i0 += ROWS;
    }
    for (r, y) in chunks.into_remainder().iter_mut().enumerate() {
        let mut a = *y;
        for (c, s) in terms.clone() {
            if c != 0.0 {
                a -= c * s[i0 + r];
            }
        }
        *y = a * scale;
    }
}

/// `log det(L L^T)` from a lower Cholesky factor.
pub fn chol_logdet(l: &DMatrix<f64>) -> f64 {
    2.0 * (0..l.nrows()).map(|i| l[(i, i)].ln()).sum::<f64>()
}

/// The inverse of `L L^T` written into `out` (no allocation), `l` a lower Cholesky factor.
pub fn cholesky_inverse_into(l: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    out.fill(0.0);
    out.fill_diagonal(1.0);
    cholesky_solve_in_place(l, out);
    symmetrize(out);
}
