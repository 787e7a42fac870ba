//! Exact nearest neighbours among the vertices of a mesh, pruned by clusters of those vertices.
//!
//! The points searched are the vertices of B in a spectral embedding (`phi_b C^T` in ZoomOut,
//! geodesic distances to landmarks in the repair). A smooth embedding keeps a small patch of
//! the surface in a small ball, so the vertices are grouped once into patches ([`Clusters`]:
//! farthest points in space, each vertex joined to the nearest), and for each call every
//! patch gets its centre (the mean of its points in the embedding) and its radius (the
//! farthest of its points from the centre). A query measures its distance to every centre,
//! scans the patches of its 4 nearest centres, then only the patches that could still hold a
//! nearer point (distance to the centre minus the radius below the best found). On the 5k
//! benchmark pairs this measures a tenth to a sixth of the distances of the plain search, in
//! 0.55-0.75 of its time (see the README, "Dense map", step 5).
//!
//! The answer is exactly [`super::nn::nearest_rows`]'s: the screen is single precision with a
//! rigorous error bound (every point that could be the nearest in double precision is kept,
//! and the pruning is made safe by the same bound), and the points that pass are measured
//! again with `nearest_rows`'s double-precision expression, ties to the lowest index. Non-finite
//! coordinates, or clusters that do not belong to the points, fall back to `nearest_rows`.
//!
//! Conventions: `points` (`np x d`) and `queries` (`nq x d`) have one row per point; the
//! result has one entry per query, a 0-based row of `points`.

use super::nn::nearest_rows;
use faer::MatRef;
use rayon::prelude::*;

/// Default number of points per cluster ([`Clusters::of_positions`]).
pub const CLUSTER_SIZE: usize = 16;

/// Most clusters [`Clusters::of_positions`] makes (larger meshes get larger clusters): the
/// sampling costs `O(n * clusters)` and every query measures its distance to every centre.
pub const MAX_CLUSTERS: usize = 1024;

/// Clusters scanned first by every query: those of its nearest centres.
const FIRST: usize = 4;

/// Below this many points (or queries) the plain search of [`nearest_rows`] is used.
const MIN_POINTS: usize = 256;

/// A partition of `n` points (the vertices of a mesh) into clusters, fixed once and used by
/// [`nearest_rows_clustered`] in any embedding of those points.
#[derive(Clone, Debug)]
pub struct Clusters {
    /// The points, cluster after cluster (0-based point indices).
    order: Vec<u32>,
    /// Cluster `c` holds `order[start[c]..start[c + 1]]`.
    start: Vec<usize>,
}

impl Clusters {
    /// About `n / size` clusters (at most [`MAX_CLUSTERS`]) of the `n` points `positions`:
    /// farthest point sampling in space (the first centre is point 0), each point joined to
    /// its nearest centre (ties to the earlier centre). Deterministic. `size` is clamped to at
    /// least 1.
    pub fn of_positions(positions: &[[f64; 3]], size: usize) -> Clusters {
        let n = positions.len();
        let count = n.div_ceil(size.max(1)).clamp(1, n.max(1)).min(MAX_CLUSTERS);
        let mut nearest = vec![f64::INFINITY; n];
        let mut label = vec![0u32; n];
        let mut centre = 0usize;
        for c in 0..count.min(n) {
            let p = positions[centre];
            for (v, q) in positions.iter().enumerate() {
                let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
                if d < nearest[v] {
                    nearest[v] = d;
                    label[v] = c as u32;
                }
            }
            // The next centre: the point farthest from every centre so far (lowest index on
            // ties); NaN distances never win.
            let mut far = (-1.0, 0usize);
            for (v, &d) in nearest.iter().enumerate() {
                if d > far.0 {
                    far = (d, v);
                }
            }
            if far.0 <= 0.0 {
                break;
            }
            centre = far.1;
        }
        Clusters::from_labels(&label)
    }

    /// The clusters of `labels` (one per point; cluster ids need not be contiguous, empty
    /// clusters are dropped).
    pub fn from_labels(labels: &[u32]) -> Clusters {
        let m = labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
        let mut count = vec![0usize; m];
        for &l in labels {
            count[l as usize] += 1;
        }
        let mut first = vec![0usize; m];
        let mut start = vec![0usize];
        let mut total = 0;
        for (c, &k) in count.iter().enumerate() {
            first[c] = total;
            total += k;
            if k > 0 {
                start.push(total);
            }
        }
        let mut order = vec![0u32; labels.len()];
        let mut next = first;
        for (v, &l) in labels.iter().enumerate() {
            order[next[l as usize]] = v as u32;
            next[l as usize] += 1;
        }
        Clusters { order, start }
    }

    /// Number of points partitioned.
    pub fn num_points(&self) -> usize {
        self.order.len()
    }

    /// Number of (non-empty) clusters.
    pub fn num_clusters(&self) -> usize {
        self.start.len() - 1
    }
}

/// Lanes of the single-precision product loops (points of a cluster are padded to a multiple).
const LANES: usize = 16;

/// Whether every entry of `m` is finite (a product with 0 is NaN exactly for the others).
fn all_finite(m: MatRef<'_, f64>) -> bool {
    (0..m.ncols()).all(|c| (0..m.nrows()).fold(0.0f64, |a, r| a + m[(r, c)] * 0.0).is_finite())
}

/// The smallest of `v` (length a multiple of [`LANES`]; NaN never counts), lane by lane.
fn lane_min(v: &[f32]) -> f32 {
    let mut m = [f32::INFINITY; LANES];
    for c in v.chunks_exact(LANES) {
        for l in 0..LANES {
            m[l] = if c[l] < m[l] { c[l] } else { m[l] };
        }
    }
    m.iter().fold(f32::INFINITY, |a, &b| if b < a { b } else { a })
}

/// `n` rounded up to a multiple of [`LANES`].
fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// `out[i] = norms[i] - 2 q . p_i` for the points `p_i` stored by coordinate (`cols[k * m + i]`
/// is coordinate `k` of point `i`, `m = out.len()`, a multiple of [`LANES`]).
fn shifted(q: &[f32], cols: &[f32], norms: &[f32], out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F, checked just above.
            return unsafe { shifted_avx512(q, cols, norms, out) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { shifted_avx2(q, cols, norms, out) };
        }
    }
    shifted_plain(q, cols, norms, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn shifted_avx2(q: &[f32], cols: &[f32], norms: &[f32], out: &mut [f32]) {
    shifted_plain(q, cols, norms, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn shifted_avx512(q: &[f32], cols: &[f32], norms: &[f32], out: &mut [f32]) {
    shifted_plain(q, cols, norms, out)
}

#[inline(always)]
fn shifted_plain(q: &[f32], cols: &[f32], norms: &[f32], out: &mut [f32]) {
    let m = out.len();
    let mut c0 = 0;
    while c0 < m {
        // Up to 64 points at a time, their sums held in registers over all coordinates.
        match m - c0 {
            w if w >= 64 => shifted_block::<64>(q, cols, norms, out, c0),
            48 => shifted_block::<48>(q, cols, norms, out, c0),
            32 => shifted_block::<32>(q, cols, norms, out, c0),
            _ => shifted_block::<16>(q, cols, norms, out, c0),
        }
        c0 += (m - c0).min(64);
    }
}

/// [`shifted`] for the `W` points from `c0` (`W` a multiple of [`LANES`], `c0 + W <= m`).
#[inline(always)]
fn shifted_block<const W: usize>(q: &[f32], cols: &[f32], norms: &[f32], out: &mut [f32], c0: usize) {
    let m = out.len();
    let mut acc = [0.0f32; W];
    for (k, &qk) in q.iter().enumerate() {
        let col = &cols[k * m + c0..k * m + c0 + W];
        for l in 0..W {
            acc[l] += qk * col[l];
        }
    }
    for l in 0..W {
        out[c0 + l] = norms[c0 + l] - 2.0 * acc[l];
    }
}

/// [`nearest_rows`] (same answer), searching the rows of `points` cluster by cluster
/// (`clusters` partitions those rows; see the module docs). Falls back to `nearest_rows` when
/// `clusters` has another point count, there are few points or queries, or a coordinate is
/// not finite.
///
/// Panics if the column counts differ (a programming error, not an input error).
pub fn nearest_rows_clustered(points: MatRef<'_, f64>, queries: MatRef<'_, f64>, clusters: &Clusters) -> Vec<usize> {
    assert_eq!(points.ncols(), queries.ncols(), "nearest_rows_clustered: dimension mismatch");
    let (np, nq, d) = (points.nrows(), queries.nrows(), points.ncols());
    let nc = clusters.num_clusters();
    if clusters.num_points() != np || np < MIN_POINTS || nq < 2 * nc.min(MIN_POINTS) || d == 0 || !all_finite(queries) {
        return nearest_rows(points, queries);
    }
    // The exact side, as `nearest_rows` computes it: double-precision squared norms summed
    // coordinate by coordinate (a non-finite one means a non-finite or huge coordinate: the
    // plain search then).
    let mut norms = vec![0.0f64; np];
    for c in 0..d {
        for (j, n) in norms.iter_mut().enumerate() {
            *n += points[(j, c)].powi(2);
        }
    }
    if !norms.iter().fold(0.0f64, |a, &x| a + x * 0.0).is_finite() {
        return nearest_rows(points, queries);
    }
    // The large buffer is kept per thread between calls (up to SCRATCH_LIMIT bytes): a fresh
    // one page-faults on every first write.
    let mut cols = SCRATCH.with(|s| std::mem::take(&mut *s.borrow_mut()));
    // The screen's side, in single precision: each cluster's points stored by coordinate
    // (padded to a multiple of LANES with points at an infinite norm, which never pass), its
    // centre (the mean) and radius (the farthest point from the centre, in double precision,
    // widened by the rounding of the centre's single-precision copy). Built coordinate by
    // coordinate, reading the columns of `points`.
    let mut offset = vec![0usize; nc + 1];
    for c in 0..nc {
        offset[c + 1] = offset[c] + padded(clusters.start[c + 1] - clusters.start[c]);
    }
    let total = offset[nc];
    cols.clear();
    cols.resize(total * d, 0.0);
    let mut pnorm = vec![f32::INFINITY; total];
    let mut index = vec![u32::MAX; total];
    for c in 0..nc {
        for (i, s) in (clusters.start[c]..clusters.start[c + 1]).enumerate() {
            let v = clusters.order[s] as usize;
            pnorm[offset[c] + i] = norms[v] as f32;
            index[offset[c] + i] = v as u32;
        }
    }
    let ncp = padded(nc);
    let mut ccols = vec![0.0f32; ncp * d];
    let mut cnorm = vec![f32::INFINITY; ncp];
    let mut radius = vec![0.0f32; nc];
    let (mut r2, mut shift, mut cn) = (vec![0.0f64; np], vec![0.0f64; nc], vec![0.0f64; nc]);
    for k in 0..d {
        let col = points.col(k);
        for c in 0..nc {
            let members = &clusters.order[clusters.start[c]..clusters.start[c + 1]];
            let (o, m) = (offset[c], offset[c + 1] - offset[c]);
            let out = &mut cols[o * d + k * m..o * d + k * m + members.len()];
            let mut sum = 0.0f64;
            for (x, &v) in out.iter_mut().zip(members) {
                let y = col[v as usize];
                *x = y as f32;
                sum += y;
            }
            let centre = sum / members.len() as f64;
            for &v in members {
                r2[v as usize] += (col[v as usize] - centre).powi(2);
            }
            let x = centre as f32;
            ccols[k * ncp + c] = x;
            shift[c] += (x as f64 - centre).powi(2);
            cn[c] += (x as f64).powi(2);
        }
    }
    for c in 0..nc {
        let far = clusters.order[clusters.start[c]..clusters.start[c + 1]].iter().map(|&v| r2[v as usize]).fold(0.0f64, f64::max);
        cnorm[c] = cn[c] as f32;
        radius[c] = ((far.sqrt() + shift[c].sqrt()) * (1.0 + 1e-6)) as f32;
    }
    let max_norm = norms.iter().copied().fold(0.0f64, f64::max).max(cnorm[..nc].iter().map(|&x| x as f64).fold(0.0, f64::max));
    // Twice the worst-case rounding error of a screened value, relative to |q|^2 + max |p|^2
    // (as in `nearest_rows`).
    let rel = super::nn::screen_tol(d) as f64;
    let block = 64;
    let starts: Vec<usize> = (0..nq).step_by(block).collect();
    let parts: Vec<Vec<usize>> = starts
        .par_iter()
        .map_init(
            || (vec![0.0f32; block * d], vec![0.0f32; ncp], vec![0.0f32; total], Vec::<u32>::new(), vec![0.0f64; block * d], Vec::<usize>::with_capacity(nc)),
            |(qb32, cv, val, cand, qb64, visited), &s| {
                let e = (s + block).min(nq);
                // The block of queries, row-major (read down the columns).
                for k in 0..d {
                    for i in 0..e - s {
                        let x = queries[(s + i, k)];
                        qb64[i * d + k] = x;
                        qb32[i * d + k] = x as f32;
                    }
                }
                (s..e)
                    .map(|qi| {
                        let (q64, q32) = (&qb64[(qi - s) * d..(qi - s + 1) * d], &qb32[(qi - s) * d..(qi - s + 1) * d]);
                        let qn: f64 = q64.iter().map(|x| x * x).sum();
                        // A screened value (|p|^2 - 2 q.p) is within tol / 2 of the exact one.
                        let tol = (rel * (qn + max_norm)) as f32 + f32::MIN_POSITIVE;
                        let qn32 = qn as f32;
                        shifted(q32, &ccols, &cnorm, cv);
                        // The clusters of the FIRST nearest centres are scanned first (a good
                        // best early prunes the most), then every other that could hold a nearer
                        // point.
                        let mut near = [(f32::INFINITY, usize::MAX); FIRST];
                        for (c, &v) in cv[..nc].iter().enumerate() {
                            if v < near[FIRST - 1].0 {
                                let mut i = FIRST - 1;
                                while i > 0 && v < near[i - 1].0 {
                                    near[i] = near[i - 1];
                                    i -= 1;
                                }
                                near[i] = (v, c);
                            }
                        }
                        let mut best = f32::INFINITY;
                        let mut scan = |c: usize, best: &mut f32| {
                            let (a, b) = (offset[c], offset[c + 1]);
                            shifted(q32, &cols[a * d..b * d], &pnorm[a..b], &mut val[a..b]);
                            *best = best.min(lane_min(&val[a..b]));
                        };
                        visited.clear();
                        for &(_, c) in near.iter().filter(|x| x.1 != usize::MAX) {
                            scan(c, &mut best);
                            visited.push(c);
                        }
                        // From below: the distance from q to each centre (its squared value
                        // less the screen's error), less the radius; a point of cluster c then
                        // screens at no less than lo^2 - |q|^2 - tol / 2 (stored in cv).
                        for (v, &r) in cv[..nc].iter_mut().zip(&radius) {
                            let lo = ((*v + qn32 - 0.5 * tol).max(0.0)).sqrt() - r;
                            *v = if lo > 0.0 { lo * lo * (1.0 - 1e-5) - qn32 - tol } else { f32::NEG_INFINITY };
                        }
                        for &(_, c) in near.iter().filter(|x| x.1 != usize::MAX) {
                            cv[c] = f32::INFINITY;
                        }
                        for c in 0..nc {
                            if cv[c] > best + tol {
                                continue;
                            }
                            scan(c, &mut best);
                            visited.push(c);
                        }
                        // Every point that screens within tol of the best is measured exactly,
                        // as `nearest_rows` does; the lowest value wins, ties to the lowest
                        // index.
                        let limit = best + tol;
                        cand.clear();
                        for &c in visited.iter() {
                            for s in offset[c]..offset[c + 1] {
                                if val[s] <= limit {
                                    cand.push(index[s]);
                                }
                            }
                        }
                        // (A single candidate is the nearest point: no need to measure it.)
                        if cand.len() == 1 {
                            return cand[0] as usize;
                        }
                        let mut out = (f64::INFINITY, usize::MAX);
                        for &j in cand.iter() {
                            let j = j as usize;
                            // The products and their sum in `nearest_rows`'s order.
                            let dot: f64 = (0..d).map(|k| points[(j, k)] * q64[k]).sum();
                            let dj = norms[j] - 2.0 * dot;
                            if dj < out.0 || (dj == out.0 && j < out.1) {
                                out = (dj, j);
                            }
                        }
                        out.1
                    })
                    .collect()
            },
        )
        .collect();
    if cols.len() * 4 <= SCRATCH_LIMIT {
        SCRATCH.with(|s| *s.borrow_mut() = cols);
    }
    parts.into_iter().flatten().collect()
}

/// Bytes of [`nearest_rows_clustered`]'s buffer kept per thread (a 5k mesh in 100
/// dimensions needs 2.6 MB).
const SCRATCH_LIMIT: usize = 16 << 20;

thread_local! {
    /// The clusters' single-precision coordinates of the last call on this thread.
    static SCRATCH: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut x = seed;
        move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 1_000_000) as f64 / 1_000_000.0
        }
    }

    /// Points on a curved sheet (a smooth embedding of a grid, as a spectral embedding is of a
    /// surface), clustered by their grid positions; queries near the sheet and far from it,
    /// duplicates and exact ties: the same answers as the plain search.
    #[test]
    fn clustered_search_equals_the_plain_search() {
        let mut r = rng(7);
        for &(side, d, size) in &[(40usize, 3usize, 25usize), (50, 20, 25), (30, 50, 10), (60, 17, 40), (20, 100, 25)] {
            let n = side * side;
            let pos: Vec<[f64; 3]> = (0..n).map(|i| [(i % side) as f64, (i / side) as f64, 0.0]).collect();
            let cl = Clusters::of_positions(&pos, size);
            assert_eq!(cl.num_points(), n);
            let freq: Vec<(f64, f64, f64)> = (0..d).map(|_| (r() * 0.3, r() * 0.3, r() * 6.0)).collect();
            let mut points = Mat::<f64>::from_fn(n, d, |i, k| {
                let (u, v) = ((i % side) as f64, (i / side) as f64);
                let (a, b, ph) = freq[k];
                (a * u + b * v + ph).sin() * (1.0 + k as f64 * 0.1)
            });
            // A duplicated point (exact tie, lower index wins).
            for k in 0..d {
                points[(n - 1, k)] = points[(3, k)];
            }
            let nq = 700;
            let queries = Mat::<f64>::from_fn(nq, d, |i, k| {
                let j = (i * 7919) % n;
                let noise = if i % 5 == 0 { 2.0 } else { 0.05 };
                if i == 0 { points[(3, k)] } else { points[(j, k)] + noise * (r() - 0.5) }
            });
            let plain = nearest_rows(points.as_ref(), queries.as_ref());
            let fast = nearest_rows_clustered(points.as_ref(), queries.as_ref(), &cl);
            assert_eq!(fast, plain, "side {side}, d {d}");
            assert_eq!(fast[0], 3, "tie to the lowest index");
            // Random labels (clusters scattered over the sheet) are slow but still exact.
            let labels: Vec<u32> = (0..n).map(|i| ((i * 2654435761) % 37) as u32).collect();
            assert_eq!(nearest_rows_clustered(points.as_ref(), queries.as_ref(), &Clusters::from_labels(&labels)), plain);
        }
    }

    /// Clusters that do not fit the points, and non-finite coordinates, fall back to the plain
    /// search.
    #[test]
    fn clustered_search_falls_back_when_it_cannot_prune() {
        let n = 400;
        let pos: Vec<[f64; 3]> = (0..n).map(|i| [(i % 20) as f64, (i / 20) as f64, 0.0]).collect();
        let cl = Clusters::of_positions(&pos, 25);
        let mut points = Mat::<f64>::from_fn(n, 4, |i, k| ((i * (k + 3)) as f64 * 0.01).sin());
        let queries = Mat::<f64>::from_fn(600, 4, |i, k| ((i * (k + 5)) as f64 * 0.013).cos());
        let other = Clusters::of_positions(&pos[..n - 1], 25);
        assert_eq!(nearest_rows_clustered(points.as_ref(), queries.as_ref(), &other), nearest_rows(points.as_ref(), queries.as_ref()));
        points[(17, 2)] = f64::NAN;
        assert_eq!(nearest_rows_clustered(points.as_ref(), queries.as_ref(), &cl), nearest_rows(points.as_ref(), queries.as_ref()));
    }

    /// Farthest-point clusters cover every point once and have about the asked size.
    #[test]
    fn farthest_point_clusters_partition_the_points() {
        let pos: Vec<[f64; 3]> = (0..1000).map(|i| [(i % 10) as f64, ((i / 10) % 10) as f64, (i / 100) as f64]).collect();
        let cl = Clusters::of_positions(&pos, 25);
        assert_eq!(cl.num_clusters(), 40);
        let mut seen = cl.order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..1000u32).collect::<Vec<_>>());
        // Identical points: one cluster.
        assert_eq!(Clusters::of_positions(&[[1.0, 2.0, 3.0]; 50], 10).num_clusters(), 1);
    }
}
