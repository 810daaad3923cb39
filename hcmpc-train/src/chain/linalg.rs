//! Fixed-size dense linear algebra for at most [`MAX_LINKS`] unknowns: the Cholesky
//! factorisation of the mass matrix and of the constraint rows' Delassus matrix.

use super::description::MAX_LINKS;

/// A vector of up to `MAX_LINKS` entries; the first `n` are used.
pub(crate) type Vector = [f64; MAX_LINKS];
/// A square matrix of up to `MAX_LINKS` rows; the leading `n x n` block is used.
pub(crate) type Matrix = [[f64; MAX_LINKS]; MAX_LINKS];

/// `L` with `A = L L^T`, `L` lower triangular.
pub(crate) struct Cholesky {
    l: Matrix,
    n: usize,
}

impl Cholesky {
    /// Factors the leading `n x n` block of the symmetric `a` (its lower triangle is read);
    /// `None` unless it is positive definite.
    pub(crate) fn factor(a: &Matrix, n: usize) -> Option<Self> {
        let mut l = [[0.0; MAX_LINKS]; MAX_LINKS];
        for i in 0..n {
            for j in 0..=i {
                let mut s = a[i][j];
                for k in 0..j {
                    s -= l[i][k] * l[j][k];
                }
                if i == j {
                    if !(s > 0.0 && s.is_finite()) {
                        return None;
                    }
                    l[i][i] = s.sqrt();
                } else {
                    l[i][j] = s / l[j][j];
                }
            }
        }
        Some(Self { l, n })
    }

    /// `A^-1 b`.
    pub(crate) fn solve(&self, b: &Vector) -> Vector {
        let (l, n) = (&self.l, self.n);
        let mut x = *b;
        for i in 0..n {
            for k in 0..i {
                x[i] -= l[i][k] * x[k];
            }
            x[i] /= l[i][i];
        }
        for i in (0..n).rev() {
            for k in i + 1..n {
                x[i] -= l[k][i] * x[k];
            }
            x[i] /= l[i][i];
        }
        x
    }

    /// Column `j` of `A^-1`.
    pub(crate) fn inverse_column(&self, j: usize) -> Vector {
        let mut e = [0.0; MAX_LINKS];
        e[j] = 1.0;
        self.solve(&e)
    }
}
