//! Exact nearest neighbours between point sets in a spectral embedding.
//!
//! Spectral embeddings have tens to hundreds of coordinates of similar spread, where kd-trees
//! prune little; this is an exact brute-force search through blocked matrix products
//! (`|q - p|^2 = |q|^2 + |p|^2 - 2 q.p`), parallel over blocks of queries. Memory stays
//! `O(block * points)`.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// For each row of `queries` (`nq x d`), the index of the nearest row of `points` (`np x d`)
/// in the Euclidean norm; ties go to the lowest index. Returns a vector of length `nq` with
/// entries in `0..np` (empty when `np == 0`... then every query has no answer and this
/// returns an empty vector).
///
/// Panics if the column counts differ (a programming error, not an input error).
pub fn nearest_rows(points: MatRef<'_, f64>, queries: MatRef<'_, f64>) -> Vec<usize> {
    assert_eq!(points.ncols(), queries.ncols(), "nearest_rows: dimension mismatch");
    let (np, nq) = (points.nrows(), queries.nrows());
    if np == 0 {
        return Vec::new();
    }
    let norms: Vec<f64> = (0..np).map(|j| (0..points.ncols()).map(|c| points[(j, c)].powi(2)).sum()).collect();
    // Blocks of queries small enough that a block of products stays around 256K entries
    // (2 MB: reused by the allocator; 32 MB blocks went to mmap and page faults every time).
    let block = (262_144 / np).clamp(16, 1024);
    let starts: Vec<usize> = (0..nq).step_by(block).collect();
    let parts: Vec<Vec<usize>> = starts
        .par_iter()
        .map(|&s| {
            let e = (s + block).min(nq);
            let mut g = Mat::<f64>::zeros(np, e - s);
            matmul(g.as_mut(), Accum::Replace, points, queries.subrows(s, e - s).transpose(), 1.0, Par::Seq);
            (0..e - s)
                .map(|q| {
                    let col = g.col(q);
                    let mut best = (f64::INFINITY, 0);
                    for j in 0..np {
                        let d = norms[j] - 2.0 * col[j];
                        if d < best.0 {
                            best = (d, j);
                        }
                    }
                    best.1
                })
                .collect()
        })
        .collect();
    parts.into_iter().flatten().collect()
}
