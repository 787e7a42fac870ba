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

/// The Hessian (`ka kb x ka kb`, unknowns `vec(C)` column-major) of
/// `sum_ops ||C op_b - op_a C||_F^2` over `ops` (`op_a` `ka x ka` on A, `op_b` `kb x kb` on B):
/// with `K = (op_b^T (x) I) - (I (x) op_a)`, the sum of
/// `K^T K = (op_b op_b^T (x) I) + (I (x) op_a^T op_a) - (op_b (x) op_a) - (op_b^T (x) op_a^T)`.
pub fn operator_hessian(ka: usize, kb: usize, ops: &[(&Mat<f64>, &Mat<f64>)]) -> Result<Mat<f64>> {
    if ops.iter().any(|(a, b)| a.nrows() != ka || a.ncols() != ka || b.nrows() != kb || b.ncols() != kb) {
        return Err(Error::InvalidArgument("operator_hessian: inconsistent operator shapes".into()));
    }
    let n = ka * kb;
    let idx = |i: usize, j: usize| i + ka * j;
    let mut h = Mat::<f64>::zeros(n, n);
    for (a, b) in ops {
        let bbt = Mat::from_fn(kb, kb, |j, q| (0..kb).map(|r| b[(j, r)] * b[(q, r)]).sum::<f64>());
        let ata = Mat::from_fn(ka, ka, |i, p| (0..ka).map(|r| a[(r, i)] * a[(r, p)]).sum::<f64>());
        // Entry (idx(i, j), idx(p, q)) gets `bbt[j, q]` (when p == i), then
        // `-b[j, q] a[i, p] - b[q, j] a[p, i]` (plus `ata[i, p]` when j == q); the innermost
        // loop runs down a column of `h` (column-major), one (j, q) block at a time.
        let at = a.transpose().to_owned();
        for j in 0..kb {
            for q in 0..kb {
                let (x1, x2, x3) = (bbt[(j, q)], b[(j, q)], b[(q, j)]);
                for p in 0..ka {
                    let block = &mut h.col_as_slice_mut(idx(p, q))[idx(0, j)..idx(0, j) + ka];
                    let (a_ip, a_pi, ata_ip) = (a.col_as_slice(p), at.col_as_slice(p), ata.col_as_slice(p));
                    block[p] += x1;
                    if j == q {
                        for i in 0..ka {
                            block[i] += (-x2 * a_ip[i] - x3 * a_pi[i]) + ata_ip[i];
                        }
                    } else {
                        for i in 0..ka {
                            block[i] += -x2 * a_ip[i] - x3 * a_pi[i];
                        }
                    }
                }
            }
        }
    }
    Ok(h)
}

/// The functional map `C` (`ka x kb`, B to A coefficients) minimising
/// `w_descr ||C db - da||^2 + sum_ij mask_ij C_ij^2 + sum_t w_t x^T H_t x` (`x = vec(C)`,
/// column-major; `mask` row-major `ka x kb`, already weighted; `hessians` from
/// [`operator_hessian`]). Solved by a dense Cholesky of size `ka kb` (meant for `k <= 50`).
pub fn fit_fmap_with_operators(da: &Mat<f64>, db: &Mat<f64>, w_descr: f64, mask: &[f64], hessians: &[(f64, &Mat<f64>)]) -> Result<Mat<f64>> {
    use faer::linalg::solvers::Solve;
    let (ka, kb, d) = (da.nrows(), db.nrows(), da.ncols());
    let n = ka * kb;
    if db.ncols() != d || mask.len() != n || hessians.iter().any(|(_, h)| h.nrows() != n || h.ncols() != n) {
        return Err(Error::InvalidArgument("fit_fmap_with_operators: inconsistent shapes".into()));
    }
    let idx = |i: usize, j: usize| i + ka * j;
    let mut h = Mat::<f64>::zeros(n, n);
    for (w, ht) in hessians {
        for c in 0..n {
            for r in 0..n {
                h[(r, c)] += w * ht[(r, c)];
            }
        }
    }
    let mut rhs = Mat::<f64>::zeros(n, 1);
    // Descriptor term: ||C db - da||^2 -> (db db^T (x) I), rhs vec(da db^T).
    let gram = Mat::from_fn(kb, kb, |p, q| (0..d).map(|c| db[(p, c)] * db[(q, c)]).sum::<f64>());
    for j in 0..kb {
        for q in 0..kb {
            let g = w_descr * gram[(j, q)];
            for i in 0..ka {
                h[(idx(i, j), idx(i, q))] += g;
            }
        }
        for i in 0..ka {
            rhs[(idx(i, j), 0)] = w_descr * (0..d).map(|c| da[(i, c)] * db[(j, c)]).sum::<f64>();
        }
    }
    // Laplacian commutativity (diagonal).
    for i in 0..ka {
        for j in 0..kb {
            h[(idx(i, j), idx(i, j))] += mask[i * kb + j];
        }
    }
    for p in 0..n {
        h[(p, p)] += 1e-12 * (1.0 + h[(p, p)].abs());
    }
    let llt = h.llt(faer::Side::Lower).map_err(|_| Error::numerical("functional map fit", "normal equations not positive definite"))?;
    let x = llt.solve(&rhs);
    Ok(Mat::from_fn(ka, kb, |i, j| x[(idx(i, j), 0)]))
}

/// The resolvent Laplacian mask of Ren et al. (SGP 2019), row-major `ka x kb`: bounded in `k`,
/// zero where eigenvalues agree. Both spectra are divided by the largest eigenvalue of either.
pub fn resolvent_mask(la: &[f64], lb: &[f64], gamma: f64) -> Vec<f64> {
    let scale = la.iter().chain(lb).fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
    let f = |l: f64| {
        let g = (l.abs() / scale).powf(gamma);
        (g / (g * g + 1.0), 1.0 / (g * g + 1.0))
    };
    let mut m = Vec::with_capacity(la.len() * lb.len());
    for &x in la {
        let (r1, i1) = f(x);
        for &y in lb {
            let (r2, i2) = f(y);
            m.push((r1 - r2).powi(2) + (i1 - i2).powi(2));
        }
    }
    m
}

/// Effective number of independent descriptors, `(tr G)^2 / ||G||_F^2` with `G = F^T F` over
/// the non-constant coefficients (rows 1..) of `f` (`k x p`).
pub fn effective_count(f: &Mat<f64>) -> f64 {
    let (k, p) = (f.nrows(), f.ncols());
    let g = Mat::from_fn(p, p, |a, b| (1..k).map(|r| f[(r, a)] * f[(r, b)]).sum::<f64>());
    let tr: f64 = (0..p).map(|a| g[(a, a)]).sum();
    let fro: f64 = (0..p).flat_map(|a| (0..p).map(move |b| (a, b))).map(|(a, b)| g[(a, b)].powi(2)).sum();
    if fro > 0.0 { tr * tr / fro } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::operator_hessian;
    use crate::util::Rng;
    use faer::Mat;

    /// The Hessian equals `sum K^T K` with `K` built entry by entry from its definition:
    /// `(K x)` is `vec(C op_b - op_a C)` for `x = vec(C)` (column-major), on non-square maps.
    #[test]
    fn operator_hessian_is_the_sum_of_k_transpose_k() {
        let mut rng = Rng::new(11);
        let (ka, kb) = (3, 4);
        let ops: Vec<(Mat<f64>, Mat<f64>)> = (0..2).map(|_| (Mat::from_fn(ka, ka, |_, _| rng.normal()), Mat::from_fn(kb, kb, |_, _| rng.normal()))).collect();
        let refs: Vec<(&Mat<f64>, &Mat<f64>)> = ops.iter().map(|(a, b)| (a, b)).collect();
        let h = operator_hessian(ka, kb, &refs).unwrap();
        let n = ka * kb;
        let mut expect = Mat::<f64>::zeros(n, n);
        for (a, b) in &ops {
            // Column x of K: K e_x, with e_x = vec(E_ip) for x = i + ka p.
            let k = Mat::from_fn(n, n, |row, x| {
                let (r, s) = (row % ka, row / ka);
                let (i, p) = (x % ka, x / ka);
                // (E_ip op_b)[r, s] = [r == i] op_b[p, s]; (op_a E_ip)[r, s] = op_a[r, i] [s == p].
                (if r == i { b[(p, s)] } else { 0.0 }) - (if s == p { a[(r, i)] } else { 0.0 })
            });
            for x in 0..n {
                for y in 0..n {
                    expect[(x, y)] += (0..n).map(|r| k[(r, x)] * k[(r, y)]).sum::<f64>();
                }
            }
        }
        for x in 0..n {
            for y in 0..n {
                assert!((h[(x, y)] - expect[(x, y)]).abs() < 1e-12, "entry ({x}, {y}): {} against {}", h[(x, y)], expect[(x, y)]);
            }
        }
        assert!(operator_hessian(ka, kb + 1, &refs).is_err());
    }
}
