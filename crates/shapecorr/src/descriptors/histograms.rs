//! Distance histograms: for each query point x, the area-weighted distribution of the distances
//! from x to the rest of the surface.

use crate::error::{Error, Result};
use faer::Mat;

/// Options of [`distance_histograms`].
#[derive(Clone, Debug)]
pub struct HistogramOptions {
    /// Number of equally spaced bins on `[0, d_max]`.
    pub bins: usize,
    /// Largest distance counted (same unit as the distances); larger ones are left out.
    pub d_max: f64,
}

/// One histogram per row of `distances` (row `q`: distances from query point `q` to every
/// vertex, length `V`), each vertex counted with its weight (`weights`, length `V`, e.g. the
/// lumped mass, so that different samplings of one surface give the same histogram), then
/// L1-normalised. Infinite distances are left out. Returns `Q x bins`.
pub fn distance_histograms(distances: &[Vec<f64>], weights: &[f64], opts: &HistogramOptions) -> Result<Mat<f64>> {
    if opts.bins == 0 || !(opts.d_max > 0.0) {
        return Err(Error::InvalidArgument(format!("histograms need bins >= 1 and d_max > 0 (got {} and {})", opts.bins, opts.d_max)));
    }
    let mut out = Mat::<f64>::zeros(distances.len(), opts.bins);
    for (q, row) in distances.iter().enumerate() {
        if row.len() != weights.len() {
            return Err(Error::InvalidArgument(format!("{} distances for {} weights", row.len(), weights.len())));
        }
        let mut total = 0.0;
        for (d, w) in row.iter().zip(weights) {
            if *d <= opts.d_max && d.is_finite() {
                let b = ((d / opts.d_max) * opts.bins as f64).floor() as usize;
                out[(q, b.min(opts.bins - 1))] += w;
                total += w;
            }
        }
        if total > 0.0 {
            for b in 0..opts.bins {
                out[(q, b)] /= total;
            }
        }
    }
    Ok(out)
}
