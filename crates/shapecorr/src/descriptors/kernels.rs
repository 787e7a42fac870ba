//! Heat kernels, diffusion distances, HKS, HKM and WKS from Laplace-Beltrami eigenpairs.

use crate::error::{Error, Result};
use crate::spectral::Eigenpairs;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

fn check_rows(pairs: &Eigenpairs, rows: &[usize]) -> Result<()> {
    let n = pairs.vectors.nrows();
    match rows.iter().find(|&&r| r >= n) {
        Some(r) => Err(Error::InvalidArgument(format!("vertex {r} out of range (mesh has {n} vertices)"))),
        None => Ok(()),
    }
}

/// Heat kernel `h_t(x, z) = sum_i exp(-lambda_i t) phi_i(x) phi_i(z)` (`t` in length^2).
pub fn heat_kernel(pairs: &Eigenpairs, t: f64, x: usize, z: usize) -> f64 {
    pairs.values.iter().enumerate().map(|(i, l)| (-l * t).exp() * pairs.vectors[(x, i)] * pairs.vectors[(z, i)]).sum()
}

/// Log-spaced HKS times of Sun et al. (as pyFM's `auto_HKS`): `count` values from
/// `4 ln 10 / lambda_max` to `4 ln 10 / lambda_1` (`lambda_1` the first non-zero eigenvalue).
pub fn default_hks_times(values: &[f64], count: usize) -> Result<Vec<f64>> {
    let lmax = values.iter().cloned().fold(0.0, f64::max);
    let l1 = values.iter().cloned().filter(|&l| l > 1e-8 * lmax).fold(f64::INFINITY, f64::min);
    if !(l1.is_finite() && lmax > 0.0) || count == 0 {
        return Err(Error::InvalidArgument("HKS times need at least one non-zero eigenvalue and count >= 1".into()));
    }
    let (a, b) = ((4.0 * 10f64.ln() / lmax).ln(), (4.0 * 10f64.ln() / l1).ln());
    Ok((0..count).map(|i| if count == 1 { a.exp() } else { (a + (b - a) * i as f64 / (count - 1) as f64).exp() }).collect())
}

/// `coefs[t][i]`-weighted sums of squared eigenvectors: `out[(v, t)] = sum_i c[t][i] phi_i(v)^2`.
fn weighted_squares(pairs: &Eigenpairs, coefs: &Mat<f64>) -> Mat<f64> {
    let n = pairs.vectors.nrows();
    let sq = Mat::from_fn(n, pairs.values.len(), |v, i| pairs.vectors[(v, i)].powi(2));
    let mut out = Mat::<f64>::zeros(n, coefs.nrows());
    matmul(out.as_mut(), Accum::Replace, sq.as_ref(), coefs.transpose(), 1.0, Par::Seq);
    out
}

/// Heat kernel signature `HKS(v, t) = h_t(v, v)`, `n x T`. With `scaled`, column `t` is divided
/// by the heat trace `sum_i exp(-lambda_i t)` (pyFM's `scaled=True`).
pub fn hks(pairs: &Eigenpairs, times: &[f64], scaled: bool) -> Mat<f64> {
    let coefs = Mat::from_fn(times.len(), pairs.values.len(), |t, i| (-pairs.values[i] * times[t]).exp());
    let mut out = weighted_squares(pairs, &coefs);
    if scaled {
        divide_by_coefficient_sums(&mut out, &coefs);
    }
    out
}

/// Divides column `c` of `out` by `sum_i coefs[(c, i)]` (the heat trace for HKS, the energy
/// normaliser for WKS).
fn divide_by_coefficient_sums(out: &mut Mat<f64>, coefs: &Mat<f64>) {
    for c in 0..coefs.nrows() {
        let s: f64 = (0..coefs.ncols()).map(|i| coefs[(c, i)]).sum();
        for v in 0..out.nrows() {
            out[(v, c)] /= s;
        }
    }
}

/// Heat kernel map from the vertex `sources`: `n x (S * T)`, column `s * T + t` is
/// `h_t(v, sources[s])` (optionally divided by the heat trace at `t`).
pub fn hkm(pairs: &Eigenpairs, sources: &[usize], times: &[f64], scaled: bool) -> Result<Mat<f64>> {
    check_rows(pairs, sources)?;
    let (n, k, nt) = (pairs.vectors.nrows(), pairs.values.len(), times.len());
    // Columns: phi_i(s) exp(-lambda_i t) (k x S*T), then Phi times that.
    let w = Mat::from_fn(k, sources.len() * nt, |i, c| {
        let (s, t) = (c / nt, c % nt);
        let mut x = pairs.vectors[(sources[s], i)] * (-pairs.values[i] * times[t]).exp();
        if scaled {
            x /= (0..k).map(|j| (-pairs.values[j] * times[t]).exp()).sum::<f64>();
        }
        x
    });
    let mut out = Mat::<f64>::zeros(n, sources.len() * nt);
    matmul(out.as_mut(), Accum::Replace, pairs.vectors.as_ref(), w.as_ref(), 1.0, Par::Seq);
    Ok(out)
}

/// WKS energies and width as pyFM's `auto_WKS`: with `e_min = log lambda_1`,
/// `e_max = log lambda_max`, `sigma = 7 (e_max - e_min) / count`, and `count` energies evenly
/// spaced in `[e_min + 2 sigma, e_max - 2 sigma]`.
pub fn default_wks_energies(values: &[f64], count: usize) -> Result<(Vec<f64>, f64)> {
    let lmax = values.iter().cloned().fold(0.0, f64::max);
    let l1 = values.iter().cloned().filter(|&l| l > 1e-8 * lmax).fold(f64::INFINITY, f64::min);
    if !(l1.is_finite() && lmax > l1) || count == 0 {
        return Err(Error::InvalidArgument("WKS needs two distinct non-zero eigenvalues and count >= 1".into()));
    }
    let (emin, emax) = (l1.ln(), lmax.ln());
    let sigma = 7.0 * (emax - emin) / count as f64;
    let (a, b) = (emin + 2.0 * sigma, emax - 2.0 * sigma);
    let e = (0..count).map(|i| if count == 1 { a } else { a + (b - a) * i as f64 / (count - 1) as f64 }).collect();
    Ok((e, sigma))
}

/// Wave kernel signature `WKS(v, e) = sum_i C_e(lambda_i) phi_i(v)^2`,
/// `C_e(lambda) = exp(-(e - log lambda)^2 / (2 sigma^2))`, over the non-constant pairs; `n x E`.
/// With `scaled`, column `e` is divided by `sum_i C_e(lambda_i)` (pyFM's default).
pub fn wks(pairs: &Eigenpairs, energies: &[f64], sigma: f64, scaled: bool) -> Result<Mat<f64>> {
    if !(sigma > 0.0) {
        return Err(Error::InvalidArgument(format!("WKS sigma must be positive, not {sigma}")));
    }
    let lmax = pairs.values.iter().cloned().fold(0.0, f64::max);
    let coefs = Mat::from_fn(energies.len(), pairs.values.len(), |e, i| {
        let l = pairs.values[i];
        if l > 1e-8 * lmax {
            (-(energies[e] - l.abs().ln()).powi(2) / (2.0 * sigma * sigma)).exp()
        } else {
            0.0
        }
    });
    let mut out = weighted_squares(pairs, &coefs);
    if scaled {
        divide_by_coefficient_sums(&mut out, &coefs);
    }
    Ok(out)
}

/// Diffusion distances `d_t(x, v)` from vertex `x` to every vertex (length `V`):
/// `d_t(x, y)^2 = sum_i exp(-2 lambda_i t) (phi_i(x) - phi_i(y))^2`.
pub fn diffusion_distances_from(pairs: &Eigenpairs, t: f64, x: usize) -> Result<Vec<f64>> {
    check_rows(pairs, &[x])?;
    let w: Vec<f64> = pairs.values.iter().map(|l| (-2.0 * l * t).exp()).collect();
    let n = pairs.vectors.nrows();
    let mut d = vec![0.0; n];
    for (i, wi) in w.iter().enumerate() {
        let col = pairs.vectors.col_as_slice(i);
        let cx = col[x];
        for v in 0..n {
            d[v] += wi * (cx - col[v]).powi(2);
        }
    }
    Ok(d.into_iter().map(f64::sqrt).collect())
}

/// Diffusion distance matrix between the vertex `samples` (`S x S`, row-major, exactly
/// symmetric with a zero diagonal).
pub fn diffusion_distance_matrix(pairs: &Eigenpairs, t: f64, samples: &[usize]) -> Result<Vec<f64>> {
    check_rows(pairs, samples)?;
    let k = pairs.values.len();
    let w: Vec<f64> = pairs.values.iter().map(|l| (-l * t).exp()).collect();
    // Embedding e_i(s) = exp(-lambda_i t) phi_i(s): the distance is Euclidean there.
    let emb: Vec<Vec<f64>> = samples.iter().map(|&s| (0..k).map(|i| w[i] * pairs.vectors[(s, i)]).collect()).collect();
    let n = samples.len();
    let mut out = vec![0.0; n * n];
    for a in 0..n {
        for b in a + 1..n {
            let d = emb[a].iter().zip(&emb[b]).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
            out[a * n + b] = d;
            out[b * n + a] = d;
        }
    }
    Ok(out)
}
