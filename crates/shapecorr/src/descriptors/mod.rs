//! Pointwise surface descriptors and the distances between them.
//!
//! Conventions: a descriptor is an `n x d` column-major matrix (`faer::Mat<f64>`), one row per
//! point (a vertex, or a sample in sampling order), one column per feature. Spectral
//! descriptors take the eigenpairs of [`crate::spectral`] (eigenvalues in 1/length^2,
//! M-orthonormal eigenvectors), so times `t` are in length^2 and energies are `log(lambda)`.
//! Eigenpairs with `lambda <= 1e-8 * lambda_max` (the constant vectors) are left out of WKS,
//! as in pyFM; HKS and heat kernels use every pair given.

mod histograms;
mod kernels;
pub mod signs;

pub use histograms::{distance_histograms, HistogramOptions};
pub use kernels::{
    default_hks_times, default_wks_energies, diffusion_distance_matrix, heat_kernel, hkm, hks, wks,
    diffusion_distances_from,
};

use crate::error::{Error, Result};
use faer::Mat;

/// How two descriptor rows are compared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DescriptorNorm {
    /// `(sum |a - b|^p)^(1/p)`, `p >= 1`; `p = inf` for the maximum.
    Lp(f64),
    /// Earth mover's distance between two 1-D histograms on the same equally spaced bins:
    /// the L1 distance between their cumulative sums, times the bin width (1 here: in bins).
    Emd,
}

impl DescriptorNorm {
    /// Distance between rows `a` and `b` (same length).
    pub fn distance(&self, a: &[f64], b: &[f64]) -> f64 {
        match *self {
            DescriptorNorm::Lp(p) if p.is_infinite() => a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max),
            DescriptorNorm::Lp(1.0) => a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum(),
            DescriptorNorm::Lp(2.0) => a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt(),
            DescriptorNorm::Lp(p) => a.iter().zip(b).map(|(x, y)| (x - y).abs().powf(p)).sum::<f64>().powf(1.0 / p),
            DescriptorNorm::Emd => {
                let (mut ca, mut cb, mut s) = (0.0, 0.0, 0.0);
                for (x, y) in a.iter().zip(b) {
                    ca += x;
                    cb += y;
                    s += (ca - cb).abs();
                }
                s
            }
        }
    }

    /// Parses `l1`, `l2`, `linf`, `lp:P` or `emd`.
    pub fn parse(s: &str) -> Result<Self> {
        Ok(match s {
            "l1" => DescriptorNorm::Lp(1.0),
            "l2" => DescriptorNorm::Lp(2.0),
            "linf" => DescriptorNorm::Lp(f64::INFINITY),
            "emd" => DescriptorNorm::Emd,
            _ => match s.strip_prefix("lp:").and_then(|p| p.parse::<f64>().ok()) {
                Some(p) if p >= 1.0 => DescriptorNorm::Lp(p),
                _ => return Err(Error::InvalidArgument(format!("unknown norm '{s}': l1, l2, linf, lp:P (P >= 1) or emd"))),
            },
        })
    }
}

/// Descriptor distance matrix `b` (`nx x ny`, row-major: `b[i * ny + j]` = distance between
/// row `i` of `fx` and row `j` of `fy`), the linear term of the matching.
pub fn descriptor_distance_matrix(fx: &Mat<f64>, fy: &Mat<f64>, norm: DescriptorNorm) -> Result<Vec<f64>> {
    use rayon::prelude::*;
    if fx.ncols() != fy.ncols() {
        return Err(Error::InvalidArgument(format!(
            "descriptors have {} and {} columns; they must match",
            fx.ncols(),
            fy.ncols()
        )));
    }
    let rows = |m: &Mat<f64>| -> Vec<Vec<f64>> { (0..m.nrows()).map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect()).collect() };
    let (rx, ry) = (rows(fx), rows(fy));
    Ok(rx.par_iter().flat_map_iter(|a| ry.iter().map(move |b| norm.distance(a, b))).collect())
}

/// Writes a descriptor matrix as row-major data (`n * d`), for `.npy` output.
pub fn to_row_major(m: &Mat<f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(m.nrows() * m.ncols());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            out.push(m[(i, j)]);
        }
    }
    out
}
