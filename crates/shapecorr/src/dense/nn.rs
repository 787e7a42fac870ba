//! Exact nearest neighbours between point sets in a spectral embedding.
//!
//! Spectral embeddings have tens to hundreds of coordinates of similar spread, where kd-trees
//! prune little; this is an exact brute-force search through blocked matrix products
//! (`|q - p|^2 = |q|^2 + |p|^2 - 2 q.p`), parallel over blocks of queries. Memory stays
//! `O(block * points)`.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// Lanes of the branch-free minimum search (a multiple of the SIMD width).
const LANES: usize = 16;

/// The index of the smallest `norms[j] - 2 col[j]`, the first one on ties (as a plain
/// left-to-right scan with `<`). Each lane keeps its own first minimum over the indices
/// congruent to it; the lanes are then merged by value, ties to the lower index, which is the
/// first minimum overall. Written without branches so that it vectorises; on x86-64 with AVX2
/// (checked at run time) it is compiled for that instruction set.
fn argmin_shifted(norms: &[f32], col: &[f32]) -> usize {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { argmin_avx2(norms, col) };
        }
    }
    argmin_lanes(norms, col)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn argmin_avx2(norms: &[f32], col: &[f32]) -> usize {
    argmin_lanes(norms, col)
}

#[inline(always)]
fn argmin_lanes(norms: &[f32], col: &[f32]) -> usize {
    let n = norms.len().min(col.len());
    let full = n / LANES * LANES;
    let mut best = [f32::INFINITY; LANES];
    let mut arg = [0u32; LANES];
    let mut idx = [0u32; LANES];
    for (l, i) in idx.iter_mut().enumerate() {
        *i = l as u32;
    }
    for (nc, cc) in norms[..full].chunks_exact(LANES).zip(col[..full].chunks_exact(LANES)) {
        for l in 0..LANES {
            let d = nc[l] - 2.0 * cc[l];
            let better = d < best[l];
            best[l] = if better { d } else { best[l] };
            arg[l] = if better { idx[l] } else { arg[l] };
            idx[l] += LANES as u32;
        }
    }
    let mut out = (f32::INFINITY, usize::MAX);
    for l in 0..LANES {
        let a = arg[l] as usize;
        if best[l] < out.0 || (best[l] == out.0 && a < out.1) {
            out = (best[l], a);
        }
    }
    for j in full..n {
        let d = norms[j] - 2.0 * col[j];
        if d < out.0 {
            out = (d, j);
        }
    }
    // All distances NaN (or none): the first point, as the plain scan gives.
    if out.1 == usize::MAX { 0 } else { out.1 }
}

/// For each row of `queries` (`nq x d`), the index of the nearest row of `points` (`np x d`)
/// in the Euclidean norm; ties go to the lowest index. Returns a vector of length `nq` with
/// entries in `0..np` (empty when `np == 0`).
///
/// The products and distances are computed in single precision (twice the throughput of
/// double). The inputs are spectral embeddings of unit order, where single precision resolves
/// distances far below those between neighbouring vertices; only near-ties, which are
/// arbitrary anyway, can come out differently than in double precision. Fewer than 2^32 points.
///
/// Panics if the column counts differ (a programming error, not an input error).
pub fn nearest_rows(points: MatRef<'_, f64>, queries: MatRef<'_, f64>) -> Vec<usize> {
    assert_eq!(points.ncols(), queries.ncols(), "nearest_rows: dimension mismatch");
    let (np, nq, d) = (points.nrows(), queries.nrows(), points.ncols());
    if np == 0 {
        return Vec::new();
    }
    let p32 = Mat::<f32>::from_fn(np, d, |i, j| points[(i, j)] as f32);
    let norms: Vec<f32> = (0..np).map(|j| (0..d).map(|c| points[(j, c)].powi(2)).sum::<f64>() as f32).collect();
    // Blocks of queries small enough that a block of products stays around 256K entries
    // (1 MB: 32 MB blocks went to mmap and page faults every time).
    let block = (262_144 / np).clamp(16, 1024);
    let starts: Vec<usize> = (0..nq).step_by(block).collect();
    // Each worker reuses one block of products (zeroed once, overwritten by each product).
    let parts: Vec<Vec<usize>> = starts
        .par_iter()
        .map_init(
            || (Mat::<f32>::zeros(np, block.min(nq)), Mat::<f32>::zeros(block.min(nq), d)),
            |(g, qb), &s| {
                let e = (s + block).min(nq);
                for j in 0..d {
                    for i in 0..e - s {
                        qb[(i, j)] = queries[(s + i, j)] as f32;
                    }
                }
                matmul(g.subcols_mut(0, e - s), Accum::Replace, p32.as_ref(), qb.subrows(0, e - s).transpose(), 1.0f32, Par::Seq);
                (0..e - s)
                    .map(|q| {
                        let col = g.col(q).try_as_col_major().expect("an owned matrix is column-major").as_slice();
                        argmin_shifted(&norms, col)
                    })
                    .collect()
            },
        )
        .collect();
    parts.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::argmin_shifted;

    fn plain(norms: &[f32], col: &[f32]) -> usize {
        let mut best = (f32::INFINITY, 0);
        for j in 0..norms.len() {
            let d = norms[j] - 2.0 * col[j];
            if d < best.0 {
                best = (d, j);
            }
        }
        best.1
    }

    /// The lane-wise search returns what a left-to-right scan returns, ties and all: values
    /// from a small set (many ties), every length around the lane width, NaN and infinite
    /// entries.
    #[test]
    fn lane_search_equals_the_plain_scan() {
        let mut x = 12345u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 5) as f32
        };
        for n in 0..70 {
            for _ in 0..20 {
                let norms: Vec<f32> = (0..n).map(|_| next()).collect();
                let col: Vec<f32> = (0..n).map(|_| next() * 0.5).collect();
                assert_eq!(argmin_shifted(&norms, &col), plain(&norms, &col), "n = {n}");
            }
        }
        let nan = vec![f32::NAN; 11];
        assert_eq!(argmin_shifted(&nan, &nan), 0);
        let mut v = vec![f32::INFINITY; 19];
        v[13] = 1.0;
        v[5] = f32::NAN;
        assert_eq!(argmin_shifted(&v, &[0.0; 19]), plain(&v, &[0.0; 19]));
    }
}
