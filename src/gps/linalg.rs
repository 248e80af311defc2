//! Small allocation-free dense linear-algebra helpers on nalgebra `DMatrix` buffers.
//!
//! nalgebra's dynamic `gemm` hands matrices larger than 5 x 5 to `matrixmultiply` using their
//! strides, so a transposed *view* (swapped strides, no copy) multiplies at full speed without
//! the allocation that `transpose()` makes. The Cholesky routines work in place on caller
//! buffers so the hot loops of the trajectory optimiser never allocate.

use nalgebra::{DMatrix, Dyn, MatrixView};

/// A strided read-only view used for transposes.
pub type TView<'a> = MatrixView<'a, f64, Dyn, Dyn, Dyn, Dyn>;

/// The transpose of `a` as a strided view (no copy).
pub fn tview(a: &DMatrix<f64>) -> TView<'_> {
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

/// In-place lower Cholesky factor of the symmetric matrix `a` (only the lower triangle is
/// read); on success `a = L` with zeros above the diagonal. Returns false (and leaves `a`
/// partly overwritten) if `a` is not numerically positive definite or holds non-finite values.
pub fn cholesky_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let ljj = d.sqrt();
        a[(j, j)] = ljj;
        for i in (j + 1)..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / ljj;
        }
    }
    for j in 1..n {
        for i in 0..j {
            a[(i, j)] = 0.0;
        }
    }
    true
}

/// Solve `L L^T X = B` in place (`b` becomes `X`), `l` a lower Cholesky factor.
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    l.solve_lower_triangular_mut(b);
    l.tr_solve_lower_triangular_mut(b);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transposed_view_multiplies_like_transpose() {
        let a = DMatrix::from_fn(7, 9, |i, j| (i as f64 + 1.0) * 0.3 - (j as f64) * 0.7);
        let b = DMatrix::from_fn(7, 8, |i, j| ((i * j) as f64).sin());
        let mut c = DMatrix::zeros(9, 8);
        c.gemm(1.0, &tview(&a), &b, 0.0);
        let want = a.transpose() * &b;
        assert!((c - want).amax() < 1e-12);
    }

    #[test]
    fn cholesky_matches_and_rejects_indefinite() {
        let m = DMatrix::from_fn(6, 6, |i, j| ((i + 2 * j) as f64).cos());
        let spd = &m * m.transpose() + DMatrix::identity(6, 6);
        let mut l = spd.clone();
        assert!(cholesky_in_place(&mut l));
        assert!((&l * l.transpose() - &spd).amax() < 1e-12);
        let mut inv = DMatrix::zeros(6, 6);
        cholesky_inverse_into(&l, &mut inv);
        assert!((&inv * &spd - DMatrix::<f64>::identity(6, 6)).amax() < 1e-10);
        assert!((chol_logdet(&l) - spd.determinant().ln()).abs() < 1e-10);
        let mut bad = spd.clone();
        bad[(3, 3)] = -5.0;
        assert!(!cholesky_in_place(&mut bad));
    }
}
