//! The single-precision screen of [`super::nn::nearest_rows`]: for each query `q` and each
//! group of [`GROUP`] consecutive points `p`, the smallest `|p|^2 - 2 q.p` (the squared
//! distance less `|q|^2`), computed by a fused product-and-minimum kernel that never stores
//! the matrix of products.
//!
//! The points are packed once into tiles (a group's coordinates, coordinate by coordinate:
//! `GROUP` values per coordinate), and each kernel call takes six queries against one group:
//! twelve 8-lane accumulators (with the two point vectors and a broadcast, 15 of the 16
//! registers), so that on x86-64 with AVX2 and FMA (checked at run time) the loop is bound
//! by the multiply-adds, not by memory. With AVX-512F (checked first) a group is one 16-lane
//! vector and each call takes six queries against four groups (24 accumulators of the 32
//! registers): each multiply-add covers 16 points instead of 8 (0.52 of the AVX2 kernel's
//! samples under `perf` on dog2 -> dog3, an AMD EPYC with AVX-512). Groups are visited in
//! blocks small enough to stay in the core's cache while every query of a block passes over
//! them. Elsewhere a portable loop computes the same minima (up to the rounding of the sums'
//! order, which the callers' tolerance covers).
//!
//! Conventions: points and queries are rows (`np x d`, `nq x d`); indices are 0-based; a NaN
//! value never counts as a minimum (a group whose values are all NaN or padding gives
//! `+inf`).

use faer::MatRef;

/// Points per group (two 8-lane vectors, one 16-lane vector).
pub(crate) const GROUP: usize = 16;
const _: () = assert!(GROUP == 16, "the AVX2 and AVX-512 kernels hold a group in 16 lanes");

/// Queries per kernel call; the query rows given to [`Tiles::screen`] are a multiple of it.
pub(crate) const BATCH: usize = 6;

/// Consecutive groups per call of the AVX-512 kernel.
#[cfg(target_arch = "x86_64")]
const WIDE: usize = 4;

/// The points in tiles of [`GROUP`], in single precision, with their squared norms.
pub(crate) struct Tiles {
    /// Coordinates per point.
    pub d: usize,
    /// Groups, `np.div_ceil(GROUP)`.
    pub groups: usize,
    /// Group `g`, coordinate `c`, lane `l` (point `g * GROUP + l`) at `(g * d + c) * GROUP + l`;
    /// 0 for padding.
    data: Vec<f32>,
    /// Squared norms in double precision (summed over the coordinates in order), `np` values.
    pub norms: Vec<f64>,
    /// The same in single precision, `groups * GROUP` values (`+inf` for padding).
    norms32: Vec<f32>,
}

impl Tiles {
    /// Packs the rows of `points` (`np x d`).
    pub fn new(points: MatRef<'_, f64>) -> Tiles {
        let (np, d) = (points.nrows(), points.ncols());
        let groups = np.div_ceil(GROUP);
        let mut data = vec![0.0f32; groups * d * GROUP];
        let mut norms = vec![0.0f64; np];
        // Column by column (a column-major matrix's rows are a page per coordinate apart).
        for c in 0..d {
            for (j, n) in norms.iter_mut().enumerate() {
                let x = points[(j, c)];
                *n += x * x;
                data[((j / GROUP) * d + c) * GROUP + j % GROUP] = x as f32;
            }
        }
        let mut norms32 = vec![f32::INFINITY; groups * GROUP];
        for (o, &n) in norms32.iter_mut().zip(&norms) {
            *o = n as f32;
        }
        Tiles { d, groups, data, norms, norms32 }
    }

    /// For the queries `q` (`q.len() / d` rows of `d` values, row-major, a multiple of
    /// [`BATCH`] rows), writes `out[i * groups + g]` = the smallest `|p_j|^2 - 2 q_i . p_j`
    /// over the points `j` of group `g` (NaN values ignored; `+inf` when none). `out` holds
    /// `rows * groups` values.
    ///
    /// Panics if the lengths do not fit (a programming error).
    pub fn screen(&self, q: &[f32], out: &mut [f32]) {
        let d = self.d;
        assert!(d > 0 && q.len() % (d * BATCH) == 0, "Tiles::screen: query rows are not a multiple of {BATCH}");
        assert_eq!(out.len(), q.len() / d * self.groups, "Tiles::screen: output length");
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F (checked just above), and the lengths were
                // checked against the tiles' layout.
                return unsafe { self.screen_avx512(q, out) };
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX2 and FMA (checked just above), and the lengths
                // were checked against the tiles' layout.
                return unsafe { self.screen_avx2(q, out) };
            }
        }
        self.screen_portable(q, out)
    }

    /// The values `|p_j|^2 - 2 q.p_j` of the points of group `g` (lane `l`: point
    /// `g * GROUP + l`; padding gives `+inf`), for the query `q` (`d` values), in single
    /// precision (products summed coordinate by coordinate, as the screen does up to the
    /// rounding of fused multiply-adds).
    pub fn group_values(&self, g: usize, q: &[f32]) -> [f32; GROUP] {
        let d = self.d;
        let tile = &self.data[g * d * GROUP..(g + 1) * d * GROUP];
        let mut dots = [0.0f32; GROUP];
        for (c, &x) in q[..d].iter().enumerate() {
            for (acc, &p) in dots.iter_mut().zip(&tile[c * GROUP..(c + 1) * GROUP]) {
                *acc += x * p;
            }
        }
        let mut out = [0.0f32; GROUP];
        for ((o, &n), &dot) in out.iter_mut().zip(&self.norms32[g * GROUP..(g + 1) * GROUP]).zip(&dots) {
            *o = n - 2.0 * dot;
        }
        out
    }

    /// Groups per block of the screen's loop: about 128 KiB of tiles.
    fn block_groups(&self) -> usize {
        (131_072 / (GROUP * self.d * 4)).max(1)
    }

    /// [`Tiles::screen`] without SIMD intrinsics: the smallest of each group's
    /// [`Tiles::group_values`].
    pub(crate) fn screen_portable(&self, q: &[f32], out: &mut [f32]) {
        let (d, groups) = (self.d, self.groups);
        for (i, qi) in q.chunks_exact(d).enumerate() {
            for g in 0..groups {
                out[i * groups + g] = self.group_values(g, qi).iter().fold(f32::INFINITY, |m, &v| if v < m { v } else { m });
            }
        }
    }

    /// [`Tiles::screen`] with AVX2 and FMA.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA, and `q` and `out` must have the lengths that
    /// [`Tiles::screen`] checks.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn screen_avx2(&self, q: &[f32], out: &mut [f32]) {
        use std::arch::x86_64::*;
        let (d, groups) = (self.d, self.groups);
        let batches = q.len() / d / BATCH;
        let block = self.block_groups();
        let two = _mm256_set1_ps(-2.0);
        let inf = _mm256_set1_ps(f32::INFINITY);
        for g0 in (0..groups).step_by(block) {
            let g1 = (g0 + block).min(groups);
            for batch in 0..batches {
                // SAFETY (all pointer reads below): `batch < batches` blocks of `BATCH * d` values
                // in `q`; tile `g < groups` spans `d * GROUP` values of `data` and `GROUP`
                // of `norms32`; `out` holds `batches * BATCH * groups` values.
                let qp = q.as_ptr().add(batch * BATCH * d);
                for g in g0..g1 {
                    let t = self.data.as_ptr().add(g * d * GROUP);
                    let mut acc = [[_mm256_setzero_ps(); 2]; BATCH];
                    for c in 0..d {
                        let p = [_mm256_loadu_ps(t.add(c * GROUP)), _mm256_loadu_ps(t.add(c * GROUP + 8))];
                        for (i, a) in acc.iter_mut().enumerate() {
                            let b = _mm256_broadcast_ss(&*qp.add(i * d + c));
                            a[0] = _mm256_fmadd_ps(b, p[0], a[0]);
                            a[1] = _mm256_fmadd_ps(b, p[1], a[1]);
                        }
                    }
                    let np = self.norms32.as_ptr().add(g * GROUP);
                    let n = [_mm256_loadu_ps(np), _mm256_loadu_ps(np.add(8))];
                    for (i, a) in acc.iter().enumerate() {
                        // norm - 2 dot, NaN lanes replaced by +inf, then the smallest lane.
                        let mut m = inf;
                        for k in 0..2 {
                            let v = _mm256_fmadd_ps(two, a[k], n[k]);
                            let v = _mm256_blendv_ps(v, inf, _mm256_cmp_ps::<_CMP_UNORD_Q>(v, v));
                            m = _mm256_min_ps(m, v);
                        }
                        let h = _mm_min_ps(_mm256_castps256_ps128(m), _mm256_extractf128_ps::<1>(m));
                        let h = _mm_min_ps(h, _mm_movehl_ps(h, h));
                        let h = _mm_min_ss(h, _mm_shuffle_ps::<1>(h, h));
                        *out.get_unchecked_mut((batch * BATCH + i) * groups + g) = _mm_cvtss_f32(h);
                    }
                }
            }
        }
    }

    /// [`Tiles::screen`] with AVX-512F: a group is one 16-lane vector, and each kernel call
    /// takes [`BATCH`] queries against [`WIDE`] consecutive groups (24 accumulators, with the
    /// group vectors and a broadcast 29 of the 32 registers), then against the block's last
    /// groups one at a time.
    ///
    /// # Safety
    /// The CPU must support AVX-512F, and `q` and `out` must have the lengths that
    /// [`Tiles::screen`] checks.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn screen_avx512(&self, q: &[f32], out: &mut [f32]) {
        use std::arch::x86_64::*;
        let (d, groups) = (self.d, self.groups);
        let batches = q.len() / d / BATCH;
        let block = self.block_groups();
        let two = _mm512_set1_ps(-2.0);
        let inf = _mm512_set1_ps(f32::INFINITY);
        // norm - 2 dot, NaN lanes replaced by +inf, then the smallest lane.
        let finish = |acc: __m512, n: __m512| -> f32 {
            let v = _mm512_fmadd_ps(two, acc, n);
            let v = _mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_UNORD_Q>(v, v), v, inf);
            _mm512_reduce_min_ps(v)
        };
        for g0 in (0..groups).step_by(block) {
            let g1 = (g0 + block).min(groups);
            for batch in 0..batches {
                // SAFETY (all pointer reads below): `batch < batches` blocks of `BATCH * d` values
                // in `q`; tile `g < groups` spans `d * GROUP` values of `data` and `GROUP`
                // of `norms32`; `out` holds `batches * BATCH * groups` values.
                let qp = q.as_ptr().add(batch * BATCH * d);
                let o = out.as_mut_ptr().add(batch * BATCH * groups);
                let mut g = g0;
                while g + WIDE <= g1 {
                    let t = self.data.as_ptr().add(g * d * GROUP);
                    let mut acc = [[_mm512_setzero_ps(); WIDE]; BATCH];
                    for c in 0..d {
                        let mut p = [_mm512_setzero_ps(); WIDE];
                        for (w, pw) in p.iter_mut().enumerate() {
                            *pw = _mm512_loadu_ps(t.add((w * d + c) * GROUP));
                        }
                        for (i, a) in acc.iter_mut().enumerate() {
                            let b = _mm512_set1_ps(*qp.add(i * d + c));
                            for (aw, &pw) in a.iter_mut().zip(&p) {
                                *aw = _mm512_fmadd_ps(b, pw, *aw);
                            }
                        }
                    }
                    for w in 0..WIDE {
                        let n = _mm512_loadu_ps(self.norms32.as_ptr().add((g + w) * GROUP));
                        for (i, a) in acc.iter().enumerate() {
                            *o.add(i * groups + g + w) = finish(a[w], n);
                        }
                    }
                    g += WIDE;
                }
                while g < g1 {
                    let t = self.data.as_ptr().add(g * d * GROUP);
                    let mut acc = [_mm512_setzero_ps(); BATCH];
                    for c in 0..d {
                        let p = _mm512_loadu_ps(t.add(c * GROUP));
                        for (i, a) in acc.iter_mut().enumerate() {
                            *a = _mm512_fmadd_ps(_mm512_set1_ps(*qp.add(i * d + c)), p, *a);
                        }
                    }
                    let n = _mm512_loadu_ps(self.norms32.as_ptr().add(g * GROUP));
                    for (i, &a) in acc.iter().enumerate() {
                        *o.add(i * groups + g) = finish(a, n);
                    }
                    g += 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Tiles, GROUP, BATCH};

    /// The screen's minima match a plain double-precision scan to single-precision rounding,
    /// and the portable loop's, for point counts around the group size and dimensions around
    /// the vector width; NaN points never count and padding gives nothing.
    #[test]
    fn screen_minima_match_the_plain_scan() {
        let mut x = 987654321u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 2000) as f64 * 0.001 - 1.0
        };
        for &(np, d) in &[(1usize, 1usize), (23, 3), (24, 8), (25, 9), (47, 17), (48, 30), (100, 61), (130, 100), (200, 300), (700, 64)] {
            let mut p = faer::Mat::<f64>::from_fn(np, d, |_, _| next());
            if np > 5 {
                p[(5, 0)] = f64::NAN;
            }
            let rows = 2 * BATCH;
            let q: Vec<f32> = (0..rows * d).map(|_| next() as f32).collect();
            let tiles = Tiles::new(p.as_ref());
            assert_eq!(tiles.groups, np.div_ceil(GROUP));
            let mut results: Vec<(&str, Vec<f32>)> = Vec::new();
            let mut run = |name, f: &dyn Fn(&[f32], &mut [f32])| {
                let mut v = vec![0.0f32; rows * tiles.groups];
                f(&q, &mut v);
                results.push((name, v));
            };
            run("screen", &|q, o| tiles.screen(q, o));
            run("portable", &|q, o| tiles.screen_portable(q, o));
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: the features were checked just above; the lengths are the screen's.
                    run("avx2", &|q, o| unsafe { tiles.screen_avx2(q, o) });
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: as above.
                    run("avx512", &|q, o| unsafe { tiles.screen_avx512(q, o) });
                }
            }
            for i in 0..rows {
                for g in 0..tiles.groups {
                    let plain = (g * GROUP..((g + 1) * GROUP).min(np))
                        .map(|j| (0..d).map(|c| p[(j, c)] * p[(j, c)] - 2.0 * q[i * d + c] as f64 * p[(j, c)]).sum::<f64>())
                        .filter(|v| !v.is_nan())
                        .fold(f64::INFINITY, f64::min);
                    let tol = 1e-4 * (1.0 + d as f64);
                    for (name, v) in results.iter().map(|(n, r)| (*n, r[i * tiles.groups + g])) {
                        assert!(v.is_finite() == plain.is_finite(), "{name}: np {np} d {d} query {i} group {g}: {v} against {plain}");
                        if plain.is_finite() {
                            assert!((v as f64 - plain).abs() <= tol, "{name}: np {np} d {d} query {i} group {g}: {v} against {plain}");
                        }
                    }
                }
            }
        }
    }
}
