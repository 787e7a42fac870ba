//! Pointwise maps by entropic optimal transport between spectral embeddings, restricted to
//! each query's nearest neighbours (after Pai et al., "Fast Sinkhorn Filters", CVPR 2021).
//!
//! The nearest-neighbour step of ZoomOut is many-to-one: on TOSCA cat0 -> cat1 the final map
//! reaches 57.5% of B's vertices, on FAUST tr_reg_080 -> tr_reg_081 75.8% (82.6% after the
//! transport polish of [`crate::correspond::PolishOptions`]), and a few points of B (those
//! the shrinking of a noisy functional map leaves nearest to many queries) take many images. Here each query spreads unit mass over its `neighbours` nearest points
//! with weights `exp(-|q_i - p_j|^2 / eps)`, and Sinkhorn's scaling asks every point to
//! receive its share: potentials `f` (queries) and `g` (points) with
//!   `f_i = log(1/nq) - log sum_j exp(g_j - c_ij)`,
//!   `g_j = relax * (log(1/np) - log sum_i exp(f_i - c_ij))`,
//! `c_ij = (|q_i - p_j|^2 - |q_i - p_nearest(i)|^2) / eps`. `relax = 1` is the balanced
//! problem (uniform marginals), 0 the nearest neighbour; values between relax the points'
//! marginal (a KL penalty). The map takes for each query the point of largest `g_j - c_ij`:
//! the nearest neighbour after a per-point potential that penalises points with too much mass.
//!
//! Conventions: rows are points (`np x d`, the vertices of B) and queries (`nq x d`, vertices
//! of A); the result has length `nq`, entry `i` the row of `points` matched to query `i`
//! (0-based). Memory `O((nq + np) neighbours)`; time that of [`super::nn`]'s search plus
//! `O(nq neighbours iterations)`.

use super::nn::{nearest_k_rows, nearest_rows};
use faer::MatRef;

/// Options of [`transport_map`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransportOptions {
    /// Nearest points over which each query spreads its mass.
    pub neighbours: usize,
    /// Entropy `eps`, relative to the median over queries of the spread of their neighbours'
    /// squared distances (the farthest minus the nearest).
    pub epsilon: f64,
    /// Sinkhorn iterations (each updates `f`, then `g`). 0: the nearest neighbour.
    pub iterations: usize,
    /// Weight of the points' marginal: 1 balanced, 0 none (the nearest neighbour).
    pub relax: f64,
}

impl Default for TransportOptions {
    fn default() -> Self {
        TransportOptions { neighbours: 16, epsilon: 0.03, iterations: 5, relax: 1.0 }
    }
}

/// For each row of `queries`, a row of `points` by entropic transport (see the module docs).
/// With no iterations, no neighbours or a zero `relax`, or with a coordinate that is not
/// finite, this is [`nearest_rows`] (exact).
pub fn transport_map(points: MatRef<'_, f64>, queries: MatRef<'_, f64>, o: &TransportOptions) -> Vec<usize> {
    let (np, nq) = (points.nrows(), queries.nrows());
    let finite = |m: MatRef<'_, f64>| (0..m.ncols()).all(|c| (0..m.nrows()).all(|r| m[(r, c)].is_finite()));
    if o.iterations == 0 || o.neighbours < 2 || o.relax <= 0.0 || np < 2 || nq == 0 || !finite(points) || !finite(queries) {
        return nearest_rows(points, queries);
    }
    let (idx, dis) = nearest_k_rows(points, queries, o.neighbours);
    let k = idx.len() / nq;
    let mut spread: Vec<f32> = (0..nq).map(|i| dis[i * k + k - 1] - dis[i * k]).collect();
    let mid = nq / 2;
    let eps = (o.epsilon * *spread.select_nth_unstable_by(mid, f32::total_cmp).1 as f64).max(f64::MIN_POSITIVE);
    // Rows: each query's k entries (far ones matter: the balanced problem lets a point that
    // only far queries reach raise its potential until it gets its share).
    let rj: Vec<usize> = idx.iter().map(|&j| j as usize).collect();
    let rc: Vec<f64> = (0..nq * k).map(|e| (dis[e] - dis[e / k * k]) as f64 / eps).collect();
    // Columns: for each point, its queries and costs, contiguous.
    let (cstart, entries) = crate::util::group_by_key(np, rj.iter().enumerate().map(|(e, &j)| (j, e)));
    let cq: Vec<u32> = entries.iter().map(|&e| (e / k) as u32).collect();
    let cc: Vec<f64> = entries.iter().map(|&e| rc[e]).collect();
    let (la, lb) = (-(nq as f64).ln(), -(np as f64).ln());
    let (mut f, mut g) = (vec![0.0f64; nq], vec![0.0f64; np]);
    let sk = Scaling { k, rj: &rj, rc: &rc, cstart: &cstart, cq: &cq, cc: &cc, la, lb, relax: o.relax };
    for _ in 0..o.iterations {
        sk.iterate(&mut f, &mut g);
    }
    (0..nq)
        .map(|i| {
            let mut best = (f64::NEG_INFINITY, rj[i * k]);
            for e in i * k..(i + 1) * k {
                let v = g[rj[e]] - rc[e];
                if v > best.0 {
                    best = (v, rj[e]);
                }
            }
            best.1
        })
        .collect()
}

/// The sparse kernel of [`transport_map`] in both orders, and the log marginals.
struct Scaling<'a> {
    k: usize,
    /// Row entries (query-major): point and cost.
    rj: &'a [usize],
    rc: &'a [f64],
    /// Column entries (point-major): `cstart[j]..cstart[j + 1]`, query and cost.
    cstart: &'a [usize],
    cq: &'a [u32],
    cc: &'a [f64],
    la: f64,
    lb: f64,
    relax: f64,
}

impl Scaling<'_> {
    /// One Sinkhorn iteration: `f` from `g`, then `g` from `f`. Compiled for AVX2 and FMA where
    /// the CPU has them (the same arithmetic: Rust never fuses a multiply and an add itself).
    fn iterate(&self, f: &mut [f64], g: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                return unsafe { self.iterate_avx2(f, g) };
            }
        }
        self.iterate_body(f, g)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn iterate_avx2(&self, f: &mut [f64], g: &mut [f64]) {
        self.iterate_body(f, g)
    }

    #[inline(always)]
    fn iterate_body(&self, f: &mut [f64], g: &mut [f64]) {
        let k = self.k;
        let mut buf = vec![0.0f64; k];
        for (i, fi) in f.iter_mut().enumerate() {
            for (b, e) in buf.iter_mut().zip(i * k..(i + 1) * k) {
                *b = g[self.rj[e]] - self.rc[e];
            }
            *fi = self.la - log_sum_exp(&mut buf);
        }
        for (j, gj) in g.iter_mut().enumerate() {
            let r = self.cstart[j]..self.cstart[j + 1];
            // A point no query reaches keeps 0 (it cannot be chosen anyway).
            if r.is_empty() {
                continue;
            }
            buf.clear();
            buf.extend(self.cq[r.clone()].iter().zip(&self.cc[r]).map(|(&i, &c)| f[i as usize] - c));
            *gj = self.relax * (self.lb - log_sum_exp(&mut buf));
        }
    }
}

/// `log sum exp(x)` over a non-empty slice of finite values (by its maximum); overwrites `x`.
#[inline(always)]
fn log_sum_exp(x: &mut [f64]) -> f64 {
    let m = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for v in x.iter_mut() {
        *v = fast_exp(*v - m);
    }
    // Four partial sums (independent additions).
    let mut acc = [0.0f64; 4];
    let mut it = x.chunks_exact(4);
    for c in &mut it {
        for l in 0..4 {
            acc[l] += c[l];
        }
    }
    let tail: f64 = it.remainder().iter().sum();
    m + ((acc[0] + acc[1]) + (acc[2] + acc[3]) + tail).ln()
}

/// `e^x` for `x <= 0`, relative error below 1e-6 (0 at `x <= -700`): `2^n` times a degree-7
/// Taylor polynomial of `2^f`, `f = x log2(e) - n` in `[0, 1)`. The library's `exp` had 35%
/// of a match's CPU samples (perf) in a prototype with transport in every ZoomOut.
#[inline(always)]
fn fast_exp(x: f64) -> f64 {
    let t = x.max(-700.0) * std::f64::consts::LOG2_E;
    // floor(t) by truncation (`f64::floor` is a library call on baseline x86-64); t fits i32.
    let n = t as i32 - (t < (t as i32) as f64) as i32;
    let f = t - n as f64;
    // The Taylor series of 2^f = exp(f ln 2): coefficients ln(2)^k / k!.
    let p = 1.0 + f * (std::f64::consts::LN_2 + f * (0.240_226_506_959_100_7 + f * (0.055_504_108_664_821_58 + f * (0.009_618_129_107_628_477 + f * (0.001_333_355_814_642_844_3 + f * (0.000_154_035_303_933_816_06 + f * 1.525_273_380_405_984e-5))))));
    p * f64::from_bits(((n + 1023) as i64 as u64) << 52)
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    /// A permuted copy of random points, with noise far below their spacing: the transport
    /// finds the permutation, as the nearest neighbour does.
    #[test]
    fn transport_recovers_a_noisy_permutation() {
        let (n, d) = (400usize, 12usize);
        let mut x = 987_654_321u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 100_000) as f64 / 100_000.0 - 0.5
        };
        let p = Mat::from_fn(n, d, |_, _| next());
        let perm: Vec<usize> = (0..n).map(|i| (i * 7 + 3) % n).collect();
        let q = Mat::from_fn(n, d, |i, j| p[(perm[i], j)] + 1e-4 * next());
        assert_eq!(nearest_rows(p.as_ref(), q.as_ref()), perm);
        assert_eq!(transport_map(p.as_ref(), q.as_ref(), &TransportOptions::default()), perm);
    }

    /// Points evenly spread on a line, and queries at the points but each odd one pulled 60%
    /// of the way towards its even neighbour (a hub, as a noisy functional map makes them):
    /// the nearest neighbour sends both to the even point and leaves the odd ones unmatched;
    /// the balanced transport gives each point its query back. (On a line the 16 nearest
    /// points spread over 64 squared spacings, so `epsilon` is set for a kernel about one
    /// spacing wide; in the 50-100 dimensions of an embedding the neighbours' distances
    /// crowd together and the default is that sharp.)
    #[test]
    fn transport_spreads_the_images_of_a_hub() {
        let n = 400usize;
        let p = Mat::from_fn(n, 1, |i, _| i as f64 / n as f64);
        let q = Mat::from_fn(n, 1, |i, _| (i - i % 2) as f64 / n as f64 + 0.4 * (i % 2) as f64 / n as f64);
        let distinct = |m: &[usize]| m.iter().collect::<std::collections::BTreeSet<_>>().len();
        let nn = nearest_rows(p.as_ref(), q.as_ref());
        assert!((0..n).all(|i| nn[i] == i - i % 2));
        let o = TransportOptions { epsilon: 0.005, ..Default::default() };
        let tr = transport_map(p.as_ref(), q.as_ref(), &o);
        let right = (0..n).filter(|&i| tr[i] == i).count();
        assert!(right >= n * 95 / 100, "{right} of {n} queries on their own point; {} distinct images", distinct(&tr));
        // relax = 0 (or no iterations) is the nearest neighbour.
        for o in [TransportOptions { relax: 0.0, ..o }, TransportOptions { iterations: 0, ..o }] {
            assert_eq!(transport_map(p.as_ref(), q.as_ref(), &o), nn);
        }
    }

    /// The k nearest rows equal a sort of all distances (ties to the lower index), for k
    /// around the chunk size and for k above the point count.
    #[test]
    fn nearest_k_rows_equal_a_full_sort() {
        let (np, nq, d) = (333usize, 40usize, 7usize);
        let mut x = 42u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 1000) as f64 / 100.0
        };
        let p = Mat::from_fn(np, d, |_, _| next());
        let q = Mat::from_fn(nq, d, |_, _| next());
        for k in [1usize, 5, 16, 17, 40, 400] {
            let (idx, dis) = nearest_k_rows(p.as_ref(), q.as_ref(), k);
            let kk = k.min(np);
            assert_eq!(idx.len(), nq * kk);
            for i in 0..nq {
                let mut all: Vec<(f64, usize)> = (0..np).map(|j| ((0..d).map(|c| (p[(j, c)] - q[(i, c)]).powi(2)).sum::<f64>(), j)).collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                for r in 0..kk {
                    let (dt, jt) = all[r];
                    // Single precision may swap neighbours whose distances agree to its rounding.
                    let (j, dj) = (idx[i * kk + r] as usize, dis[i * kk + r] as f64);
                    assert!(j == jt || (dj - dt).abs() <= 1e-4 * (1.0 + dt), "query {i}, rank {r}: {j} ({dj}) against {jt} ({dt})");
                    assert!((dj - dt).abs() <= 1e-4 * (1.0 + dt), "query {i}, rank {r}: distance {dj} against {dt}");
                }
            }
        }
    }

    #[test]
    fn fast_exp_is_close_to_exp() {
        for i in 0..70_000 {
            let x = -(i as f64) / 100.0;
            let (a, b) = (fast_exp(x), x.exp());
            assert!((a / b - 1.0).abs() < 1e-6, "x = {x}: {a} against {b}");
        }
        assert_eq!(fast_exp(0.0), 1.0);
        assert!(fast_exp(-1e9) >= 0.0 && fast_exp(-1e9) < 1e-300);
    }
}

