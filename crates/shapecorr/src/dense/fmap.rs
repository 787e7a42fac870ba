//! Functional map estimation from corresponding descriptors (Ovsjanikov et al. 2012) with a
//! Laplacian-commutativity regulariser.

use crate::error::{Error, Result};
use faer::Mat;

/// Fits the functional map `C` (`ka x kb`) taking coefficients on B to coefficients on A
/// (the pull-back direction of a map from A to B) that minimises
/// `||C db - da||_F^2 + mu * sum_ij w_ij C_ij^2`, with `w_ij = (la_i - lb_j)^2` divided by the
/// Frobenius norm of that matrix (so `mu` is scale free).
///
/// - `da`: `ka x d` descriptor coefficients on A (column `c` is descriptor `c` in A's basis).
/// - `db`: `kb x d` the same descriptors on B.
/// - `la`, `lb`: the eigenvalues of the two bases (lengths `ka`, `kb`, same units).
///
/// The problem separates by rows of `C`; each row is a `kb x kb` symmetric positive definite
/// solve.
pub fn fit_fmap(da: &Mat<f64>, db: &Mat<f64>, la: &[f64], lb: &[f64], mu: f64) -> Result<Mat<f64>> {
    let (ka, kb, d) = (da.nrows(), db.nrows(), da.ncols());
    if db.ncols() != d || la.len() != ka || lb.len() != kb {
        return Err(Error::InvalidArgument(format!(
            "fit_fmap: shapes da {ka}x{d}, db {kb}x{}, la {}, lb {}",
            db.ncols(),
            la.len(),
            lb.len()
        )));
    }
    let mut w = vec![0.0; ka * kb];
    for i in 0..ka {
        for j in 0..kb {
            w[i * kb + j] = (la[i] - lb[j]).powi(2);
        }
    }
    let wn = w.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
    // Gram matrix of B's descriptors and the right-hand sides.
    let gram = Mat::from_fn(kb, kb, |p, q| (0..d).map(|c| db[(p, c)] * db[(q, c)]).sum::<f64>());
    let mut c = Mat::<f64>::zeros(ka, kb);
    for i in 0..ka {
        let mut a = gram.clone();
        for j in 0..kb {
            a[(j, j)] += mu * w[i * kb + j] / wn + 1e-12 * (1.0 + gram[(j, j)]);
        }
        let rhs: Vec<f64> = (0..kb).map(|p| (0..d).map(|q| db[(p, q)] * da[(i, q)]).sum()).collect();
        let x = solve_spd(&a, &rhs).ok_or_else(|| Error::numerical("functional map fit", "singular normal equations"))?;
        for j in 0..kb {
            c[(i, j)] = x[j];
        }
    }
    Ok(c)
}

/// Solves `a x = b` for a small symmetric positive definite `a` by Cholesky; `None` when `a`
/// is not numerically positive definite.
pub(crate) fn solve_spd(a: &Mat<f64>, b: &[f64]) -> Option<Vec<f64>> {
    let n = a.nrows();
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if !(s > 0.0) {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    let mut y = b.to_vec();
    for i in 0..n {
        for k in 0..i {
            y[i] -= l[i * n + k] * y[k];
        }
        y[i] /= l[i * n + i];
    }
    for i in (0..n).rev() {
        for k in i + 1..n {
            y[i] -= l[k * n + i] * y[k];
        }
        y[i] /= l[i * n + i];
    }
    Some(y)
}
