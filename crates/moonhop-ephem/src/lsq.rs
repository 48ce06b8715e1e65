//! Damped linear least squares on a sparse matrix, the step of the multiple shooting's
//! Levenberg-Marquardt restoration ([`crate::shoot`]).
//!
//! For a sparse `A` (m x n) and `c`, the step `w` minimises `|A w + c|^2 + lambda |D w|^2`
//! with `D` the diagonal of `A`'s column norms (Marquardt's scaling, floored at 1e-6 of the
//! largest). With `B = A D^-1`, `u = D w` and the residual `r = B u + c`, the minimiser solves
//! the augmented system
//!
//! ```text
//! [  I    -B       ] [r]   [c]
//! [ -B^T  -lambda I ] [u] = [0]
//! ```
//!
//! which is quasi-definite for `lambda > 0`: Clarabel's sparse LDL^T (QDLDL) factors it in
//! any symmetric order, AMD's order chosen once per matrix, each trial `lambda` a numeric
//! refactorisation only. The augmented system keeps `B`'s own conditioning (the normal
//! equations `B^T B + lambda I` would square it); two steps of iterative refinement on it
//! recover the digits the factorisation loses when `lambda` is tiny. A multiple-shooting
//! Jacobian is block-bidiagonal plus the few columns of the periapses' epochs, so the
//! factors stay sparse and a step costs a small fraction of a dense SVD.

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};

/// Iterative-refinement steps after each solve.
const REFINE: usize = 2;

/// `A` by columns (row, value), its column scales and the factorisation of the augmented
/// system at the last `lambda` asked.
pub struct DampedLsq {
    m: usize,
    n: usize,
    /// Columns of `B = A D^-1`: (row, value), rows ascending, no duplicates.
    b_cols: Vec<Vec<(usize, f64)>>,
    d: Vec<f64>,
    c: Vec<f64>,
    /// Positions, in the augmented matrix's values, of the `-lambda` diagonal.
    lambda_at: Vec<usize>,
    ldl: Option<QDLDLFactorisation<f64>>,
    lambda: f64,
}

impl DampedLsq {
    /// `A` (m x n) from (row, column, value) triplets (duplicates summed) and `c` (length m).
    pub fn new(m: usize, n: usize, triplets: impl IntoIterator<Item = (usize, usize, f64)>, c: Vec<f64>) -> Self {
        assert_eq!(c.len(), m, "c has one entry per row");
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for (r, k, v) in triplets {
            assert!(r < m && k < n, "triplet ({r}, {k}) outside {m} x {n}");
            cols[k].push((r, v));
        }
        for col in cols.iter_mut() {
            col.sort_by_key(|e| e.0);
            col.dedup_by(|next, kept| {
                let same = next.0 == kept.0;
                if same {
                    kept.1 += next.1;
                }
                same
            });
            col.retain(|e| e.1 != 0.0);
        }
        let sq: Vec<f64> = cols.iter().map(|col| col.iter().map(|e| e.1 * e.1).sum()).collect();
        let dmax = sq.iter().copied().fold(0.0, f64::max).max(1e-300);
        let d: Vec<f64> = sq.iter().map(|&q| q.max(1e-12 * dmax).sqrt()).collect();
        for (col, &dk) in cols.iter_mut().zip(&d) {
            for e in col.iter_mut() {
                e.1 /= dk;
            }
        }
        // The augmented matrix's upper triangle, by columns: I on the first m, then each of
        // B's columns (negated) above its -lambda.
        let mut colptr = Vec::with_capacity(m + n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        let mut lambda_at = Vec::with_capacity(n);
        colptr.push(0);
        for r in 0..m {
            rowval.push(r);
            nzval.push(1.0);
            colptr.push(rowval.len());
        }
        for (k, col) in cols.iter().enumerate() {
            for &(r, v) in col {
                rowval.push(r);
                nzval.push(-v);
            }
            lambda_at.push(rowval.len());
            rowval.push(m + k);
            nzval.push(-1.0);
            colptr.push(rowval.len());
        }
        let k_mat = CscMatrix::new(m + n, m + n, colptr, rowval, nzval);
        let signs: Vec<i8> = (0..m + n).map(|i| if i < m { 1 } else { -1 }).collect();
        let settings = QDLDLSettingsBuilder::default().Dsigns(signs).build().ok();
        let ldl = QDLDLFactorisation::new(&k_mat, settings).ok();
        Self { m, n, b_cols: cols, d, c, lambda_at, ldl, lambda: 1.0 }
    }

    /// `A w`.
    pub fn apply(&self, w: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.m];
        for ((col, &dk), &wk) in self.b_cols.iter().zip(&self.d).zip(w) {
            for &(r, v) in col {
                out[r] += v * dk * wk;
            }
        }
        out
    }

    /// The step at damping `lambda` (> 0), or `None` where the factorisation fails.
    pub fn step(&mut self, lambda: f64) -> Option<Vec<f64>> {
        let (m, n) = (self.m, self.n);
        let ldl = self.ldl.as_mut()?;
        if lambda != self.lambda {
            ldl.update_values(&self.lambda_at, &vec![-lambda; n]);
            ldl.refactor().ok()?;
            self.lambda = lambda;
        }
        let rhs: Vec<f64> = self.c.iter().copied().chain(std::iter::repeat_n(0.0, n)).collect();
        let mut x = rhs.clone();
        ldl.solve(&mut x);
        for _ in 0..REFINE {
            // The residual of the augmented system: rhs - K x.
            let (r, u) = x.split_at(m);
            let mut res = rhs.clone();
            for i in 0..m {
                res[i] -= r[i];
            }
            for (k, col) in self.b_cols.iter().enumerate() {
                let mut bt_r = 0.0;
                for &(row, v) in col {
                    res[row] += v * u[k];
                    bt_r += v * r[row];
                }
                res[m + k] += bt_r + lambda * u[k];
            }
            ldl.solve(&mut res);
            for (xi, di) in x.iter_mut().zip(&res) {
                *xi += di;
            }
        }
        let w: Vec<f64> = x[m..].iter().zip(&self.d).map(|(u, dk)| u / dk).collect();
        w.iter().all(|v| v.is_finite()).then_some(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// The same step by the dense SVD of `B` (filter factors `s / (s^2 + lambda)`).
    fn by_svd(a: &DMatrix<f64>, c: &DVector<f64>, lambda: f64) -> DVector<f64> {
        let n = a.ncols();
        let sq: Vec<f64> = (0..n).map(|k| a.column(k).norm_squared()).collect();
        let dmax = sq.iter().copied().fold(0.0, f64::max);
        let d: Vec<f64> = sq.iter().map(|&q| q.max(1e-12 * dmax).sqrt()).collect();
        let mut b = a.clone();
        for (k, &dk) in d.iter().enumerate() {
            b.column_mut(k).unscale_mut(dk);
        }
        let svd = b.svd(true, true);
        let utc = svd.u.as_ref().unwrap().tr_mul(c);
        let y = DVector::from_iterator(svd.singular_values.len(), svd.singular_values.iter().zip(utc.iter()).map(|(&s, &q)| -s / (s * s + lambda) * q));
        let u = svd.v_t.as_ref().unwrap().tr_mul(&y);
        DVector::from_iterator(n, u.iter().zip(&d).map(|(x, dk)| x / dk))
    }

    /// A block-bidiagonal matrix like a shooting Jacobian (blocks of badly scaled columns,
    /// more columns than rows, one dense column) from a fixed linear congruential sequence.
    fn shooting_like(blocks: usize) -> (usize, usize, Vec<(usize, usize, f64)>) {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (m, n) = (6 * blocks, 6 * (blocks + 1) + 1);
        let mut t = Vec::new();
        for b in 0..blocks {
            for i in 0..6 {
                for q in 0..6 {
                    let scale = 10f64.powi((q as i32) - 2);
                    t.push((6 * b + i, 6 * b + q, scale * rnd() * 10f64.powf(3.0 * rnd())));
                }
                t.push((6 * b + i, 6 * (b + 1) + i, -1.0));
                t.push((6 * b + i, n - 1, 1e3 * rnd()));
            }
        }
        (m, n, t)
    }

    #[test]
    fn steps_match_the_dense_svd() {
        let (m, n, t) = shooting_like(12);
        let mut a = DMatrix::zeros(m, n);
        for &(r, k, v) in &t {
            a[(r, k)] += v;
        }
        let c = DVector::from_iterator(m, (0..m).map(|i| ((i * 37 % 11) as f64 - 5.0) * 10f64.powi((i % 3) as i32)));
        let mut lsq = DampedLsq::new(m, n, t.iter().copied(), c.iter().copied().collect());
        for lambda in [1e-12, 1e-8, 1e-4, 1.0, 1e3] {
            let w = DVector::from_vec(lsq.step(lambda).unwrap());
            let reference = by_svd(&a, &c, lambda);
            let err = (&w - &reference).norm() / reference.norm();
            assert!(err < 1e-8, "lambda {lambda}: relative difference {err:e}");
            // A w as the matrix-vector product.
            let aw = DVector::from_vec(lsq.apply(w.as_slice()));
            assert!((&aw - &a * &w).norm() <= 1e-12 * (&a * &w).norm().max(1.0));
        }
        // Stronger damping never lengthens the scaled step.
        let d = lsq.d.clone();
        let lens: Vec<f64> = [1e-6, 1e-3, 1.0].iter().map(|&l| lsq.step(l).unwrap().iter().zip(&d).map(|(w, dk)| (w * dk).powi(2)).sum::<f64>()).collect();
        assert!(lens[0] >= lens[1] && lens[1] >= lens[2], "{lens:?}");
    }

    #[test]
    fn duplicates_are_summed() {
        let t = [(0, 0, 1.0), (0, 0, 1.0), (1, 1, 3.0)];
        let mut lsq = DampedLsq::new(2, 2, t, vec![-2.0, -3.0]);
        let w = lsq.step(1e-14).unwrap();
        assert!((w[0] - 1.0).abs() < 1e-10 && (w[1] - 1.0).abs() < 1e-10, "{w:?}");
    }
}
