//! Nearest neighbours between point sets in a spectral embedding: the exact nearest one
//! ([`nearest_rows`]) and the `k` nearest in single precision ([`nearest_k_rows`], for the
//! weights of [`super::transport`]).
//!
//! Spectral embeddings have tens to hundreds of coordinates of similar spread, where kd-trees
//! prune little; both are brute-force searches (`|q - p|^2 = |q|^2 + |p|^2 - 2 q.p`),
//! parallel over blocks of queries. The exact search screens the points with a fused
//! product-and-minimum kernel ([`super::nn_screen`]; memory `O(points + block * points /
//! 16)`); the `k`-nearest search goes through blocked matrix products (memory
//! `O(block * points)`).

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use super::nn_screen::{Tiles, GROUP, BATCH};

/// Lanes of the branch-free group minima of [`nearest_k_rows`] (a multiple of the SIMD width).
const LANES: usize = 16;

/// Points per chunk of those lane groups (a multiple of `LANES`; see `group_minima`).
const CHUNK: usize = 128;

/// The single-precision screen's tolerance in `d` dimensions, relative to `|q|^2 + max |p|^2`
/// (see [`nearest_rows`]): twice the worst-case rounding error of `|p|^2 - 2 q.p` in `f32`
/// (the inputs' rounding and a `d`-term sum, `(4 + d)` units of `f32::EPSILON`).
fn screen_tol(d: usize) -> f32 {
    2.0 * (4 + d) as f32 * f32::EPSILON
}

/// For each row of `queries` (`nq x d`), the index of the nearest row of `points` (`np x d`)
/// in the Euclidean norm; ties go to the lowest index. Returns a vector of length `nq` with
/// entries in `0..np` (empty when `np == 0`).
///
/// Two passes per query: single-precision products (twice the throughput of double) screen
/// the points by groups of 16 (the smallest value of each group, see [`super::nn_screen`]),
/// and in every group whose smallest value is within a tolerance of the overall smallest
/// (twice the worst-case rounding error of the screen, see `screen_tol`), each point whose
/// own single-precision value is within it too is measured again in double precision, which
/// decides. So the answer is the double-precision nearest neighbour even where neighbours
/// are closer than single precision resolves (fine meshes in few dimensions).
///
/// Panics if the column counts differ (a programming error, not an input error).
pub fn nearest_rows(points: MatRef<'_, f64>, queries: MatRef<'_, f64>) -> Vec<usize> {
    assert_eq!(points.ncols(), queries.ncols(), "nearest_rows: dimension mismatch");
    let (np, nq, d) = (points.nrows(), queries.nrows(), points.ncols());
    if np == 0 {
        return Vec::new();
    }
    if d == 0 {
        return vec![0; nq];
    }
    // The single-precision tiles of the points with their squared norms, and a row-major copy
    // of the points for the double-precision checks.
    let (tiles, rows) = rayon::join(|| Tiles::new(points), || row_major(points));
    let max_norm = tiles.norms.iter().copied().fold(0.0f64, f64::max) as f32;
    let rel_tol = screen_tol(d);
    let groups = tiles.groups;
    let starts: Vec<usize> = (0..nq).step_by(QUERY_BLOCK).collect();
    // Each worker reuses its buffers: the block's queries in single precision (row-major,
    // padded with zero rows to a multiple of BATCH) and in double precision, and the minima.
    let parts: Vec<Vec<usize>> = starts
        .par_iter()
        .map_init(
            || (vec![0.0f32; QUERY_BLOCK * d], vec![0.0f64; QUERY_BLOCK * d], vec![0.0f32; QUERY_BLOCK * groups]),
            |(q32, qrows, mins), &s| {
                let e = (s + QUERY_BLOCK).min(nq);
                let padded = (e - s).div_ceil(BATCH) * BATCH;
                for j in 0..d {
                    for i in 0..e - s {
                        let x = queries[(s + i, j)];
                        q32[i * d + j] = x as f32;
                        qrows[i * d + j] = x;
                    }
                }
                q32[(e - s) * d..padded * d].fill(0.0);
                tiles.screen(&q32[..padded * d], &mut mins[..padded * groups]);
                (0..e - s)
                    .map(|q| {
                        let gm = &mins[q * groups..(q + 1) * groups];
                        let lo = gm.iter().fold(f32::INFINITY, |m, &x| if x < m { x } else { m });
                        let qv = &qrows[q * d..(q + 1) * d];
                        let qn: f64 = qv.iter().map(|x| x * x).sum();
                        let tol = rel_tol * (qn as f32 + max_norm) + f32::MIN_POSITIVE;
                        let mut best = (f64::INFINITY, 0usize);
                        // Only groups whose minimum passes hold candidates: the points whose
                        // single-precision value passes (NaN never does, as in a plain `<`
                        // scan) are measured in double precision, in index order.
                        let passing = gm.iter().enumerate().filter(|(_, &m)| m <= lo + tol).map(|(g, _)| g);
                        for g in passing {
                            let values = tiles.group_values(g, &q32[q * d..(q + 1) * d]);
                            for (l, &v) in values.iter().enumerate() {
                                let j = g * GROUP + l;
                                if j < np && v <= lo + tol {
                                    let dot: f64 = rows[j * d..(j + 1) * d].iter().zip(qv.iter()).map(|(a, b)| a * b).sum();
                                    let dj = tiles.norms[j] - 2.0 * dot;
                                    if dj < best.0 {
                                        best = (dj, j);
                                    }
                                }
                            }
                        }
                        best.1
                    })
                    .collect()
            },
        )
        .collect();
    parts.into_iter().flatten().collect()
}

/// Queries per parallel task of [`nearest_rows`] (a multiple of [`BATCH`]).
const QUERY_BLOCK: usize = 60;

/// Lane groups of `n` points: `LANES` per chunk of `CHUNK` (fewer in a short last chunk).
fn group_count(n: usize) -> usize {
    (n / CHUNK) * LANES + (n % CHUNK).min(LANES)
}

/// The minima of `norms[j] - 2 col[j]` over lane groups (`out`: [`group_count`] entries): group
/// `g = c * LANES + l` holds the points `c * CHUNK + l + LANES t` (`t` in `0..CHUNK / LANES`)
/// of chunk `c`. NaN values never count (infinity when a group has no other). Written
/// without branches (vertical minima over lanes) so that it vectorises; on x86-64 with AVX2
/// (checked at run time) it is compiled for that instruction set.
fn group_minima(norms: &[f32], col: &[f32], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { group_minima_avx2(norms, col, out) };
        }
    }
    group_minima_lanes(norms, col, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn group_minima_avx2(norms: &[f32], col: &[f32], out: &mut [f32]) {
    group_minima_lanes(norms, col, out)
}

#[inline(always)]
fn group_minima_lanes(norms: &[f32], col: &[f32], out: &mut [f32]) {
    let n = norms.len().min(col.len());
    for ((nc, cc), o) in norms[..n].chunks(CHUNK).zip(col[..n].chunks(CHUNK)).zip(out.chunks_mut(LANES)) {
        let mut best = [f32::INFINITY; LANES];
        let full = nc.len() / LANES * LANES;
        for (nl, cl) in nc[..full].chunks_exact(LANES).zip(cc[..full].chunks_exact(LANES)) {
            for l in 0..LANES {
                let d = nl[l] - 2.0 * cl[l];
                best[l] = if d < best[l] { d } else { best[l] };
            }
        }
        for j in full..nc.len() {
            let d = nc[j] - 2.0 * cc[j];
            let l = j - full;
            best[l] = if d < best[l] { d } else { best[l] };
        }
        o.copy_from_slice(&best[..o.len()]);
    }
}

/// For each row of `queries` (`nq x d`), its `k` nearest rows of `points` (`np x d`) by
/// single-precision products, nearest first (ties to the lower index). Returns `(index,
/// squared distance)` as two vectors of `nq * min(k, np)` entries, query by query; distances
/// are clamped at 0, and points at a NaN distance come last (at infinity). Not exact to double
/// precision (unlike [`nearest_rows`]): the weights of [`super::transport`] do not need it.
///
/// Per query, a first pass takes the minimum of each group of points (`group_minima`);
/// the `k`-th smallest of those minima bounds the `k`-th nearest distance, so only the groups
/// at or below it are scanned.
pub fn nearest_k_rows(points: MatRef<'_, f64>, queries: MatRef<'_, f64>, k: usize) -> (Vec<u32>, Vec<f32>) {
    assert_eq!(points.ncols(), queries.ncols(), "nearest_k_rows: dimension mismatch");
    assert!(points.nrows() < u32::MAX as usize, "nearest_k_rows: too many points for u32 indices");
    let (np, nq, d) = (points.nrows(), queries.nrows(), points.ncols());
    let k = k.min(np);
    if k == 0 || nq == 0 {
        return (Vec::new(), Vec::new());
    }
    let p32 = Mat::<f32>::from_fn(np, d, |i, j| points[(i, j)] as f32);
    let mut norms = vec![0.0f32; np];
    for c in 0..d {
        for (j, n) in norms.iter_mut().enumerate() {
            *n += p32[(j, c)] * p32[(j, c)];
        }
    }
    let ngroups = group_count(np);
    let members = |g: usize| {
        let (c, l) = (g / LANES, g % LANES);
        (c * CHUNK + l..((c + 1) * CHUNK).min(np)).step_by(LANES)
    };
    let block = (262_144 / np).clamp(16, 1024);
    let starts: Vec<usize> = (0..nq).step_by(block).collect();
    let parts: Vec<(Vec<u32>, Vec<f32>)> = starts
        .par_iter()
        .map_init(
            || (Mat::<f32>::zeros(np, block.min(nq)), Mat::<f32>::zeros(block.min(nq), d), vec![0.0f32; ngroups]),
            |(g, qb, gmin), &s| {
                let e = (s + block).min(nq);
                for j in 0..d {
                    for i in 0..e - s {
                        qb[(i, j)] = queries[(s + i, j)] as f32;
                    }
                }
                matmul(g.subcols_mut(0, e - s), Accum::Replace, p32.as_ref(), qb.subrows(0, e - s).transpose(), 1.0f32, Par::Seq);
                let (mut idx, mut dis) = (Vec::with_capacity((e - s) * k), Vec::with_capacity((e - s) * k));
                let mut top: Vec<(f32, u32)> = Vec::with_capacity(k + 1);
                let mut lows: Vec<f32> = Vec::with_capacity(k + 1);
                for q in 0..e - s {
                    let qn: f32 = (0..d).map(|j| qb[(q, j)] * qb[(q, j)]).sum();
                    let col = g.col(q).try_as_col_major().expect("an owned matrix is column-major").as_slice();
                    group_minima(&norms, col, gmin);
                    // The k-th smallest group minimum (k smallest kept in order).
                    lows.clear();
                    for &m in gmin.iter() {
                        if lows.len() < k || m < lows[lows.len() - 1] {
                            let pos = lows.partition_point(|&x| x <= m);
                            lows.insert(pos, m);
                            lows.truncate(k);
                        }
                    }
                    let bound = lows.last().copied().unwrap_or(f32::INFINITY);
                    top.clear();
                    for (gi, &m) in gmin.iter().enumerate() {
                        if m > bound {
                            continue;
                        }
                        for j in members(gi) {
                            let v = norms[j] - 2.0 * col[j];
                            if v.is_nan() {
                                continue;
                            }
                            if top.len() < k || v < top[top.len() - 1].0 || (v == top[top.len() - 1].0 && (j as u32) < top[top.len() - 1].1) {
                                let pos = top.partition_point(|x| x.0 < v || (x.0 == v && x.1 < j as u32));
                                top.insert(pos, (v, j as u32));
                                top.truncate(k);
                            }
                        }
                    }
                    // Fewer than k points at a number distance: the rest at infinity.
                    for j in 0..np {
                        if top.len() >= k {
                            break;
                        }
                        if !top.iter().any(|t| t.1 as usize == j) {
                            top.push((f32::INFINITY, j as u32));
                        }
                    }
                    for &(v, j) in &top {
                        idx.push(j);
                        dis.push((v + qn).max(0.0));
                    }
                }
                (idx, dis)
            },
        )
        .collect();
    let (mut idx, mut dis) = (Vec::with_capacity(nq * k), Vec::with_capacity(nq * k));
    for (a, b) in parts {
        idx.extend(a);
        dis.extend(b);
    }
    (idx, dis)
}

/// The rows of `m` (`n x d`) one after the other (`n * d` values), copied by blocks of rows so
/// that both the reads down the columns and the writes along the rows stay in cache.
fn row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    const BLOCK: usize = 64;
    let (n, d) = (m.nrows(), m.ncols());
    let mut rows = vec![0.0f64; n * d];
    for j0 in (0..n).step_by(BLOCK) {
        let j1 = (j0 + BLOCK).min(n);
        for c in 0..d {
            for j in j0..j1 {
                rows[j * d + c] = m[(j, c)];
            }
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::{group_count, group_minima, CHUNK, LANES};

    /// Each lane group's minimum equals a plain scan of its points (`c * CHUNK + l + LANES t`),
    /// for every length around the lane width and the chunk size, with NaN and infinite
    /// entries (NaN never counts; a group of NaN alone gives infinity).
    #[test]
    fn group_minima_equal_the_plain_scan() {
        let mut x = 12345u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 1000) as f32 * 0.01 - 3.0
        };
        for n in (0..70).chain([127, 128, 129, 300, 383, 384, 385]) {
            let mut norms: Vec<f32> = (0..n).map(|_| next()).collect();
            let col: Vec<f32> = (0..n).map(|_| next()).collect();
            if n > 20 {
                norms[3] = f32::NAN;
                norms[19] = f32::INFINITY;
            }
            let mut out = vec![0.0f32; group_count(n)];
            group_minima(&norms, &col, &mut out);
            for (g, &m) in out.iter().enumerate() {
                let (c, l) = (g / LANES, g % LANES);
                let plain = (c * CHUNK + l..((c + 1) * CHUNK).min(n)).step_by(LANES).map(|j| norms[j] - 2.0 * col[j]).fold(f32::INFINITY, |a, b| if b < a { b } else { a });
                assert_eq!(m, plain, "n = {n}, group {g}");
            }
        }
        let mut out = vec![0.0f32; group_count(11)];
        group_minima(&[f32::NAN; 11], &[0.0; 11], &mut out);
        assert!(out.iter().all(|&m| m == f32::INFINITY));
    }

    /// The blocked copy equals a plain walk along the rows, for row counts around the block size.
    #[test]
    fn row_major_copy_equals_the_plain_walk() {
        for n in [0usize, 1, 63, 64, 65, 130] {
            let m = faer::Mat::from_fn(n, 7, |i, j| (i * 31 + j * 7) as f64 * 0.5 - 3.0);
            let plain: Vec<f64> = (0..n).flat_map(|i| (0..7).map(move |j| (i * 31 + j * 7) as f64 * 0.5 - 3.0)).collect();
            assert_eq!(super::row_major(m.as_ref()), plain, "n = {n}");
        }
    }
}
