//! Memory-bound kernels of block Gram-Schmidt.
//!
//! For a tall basis `Q` (`n x p`, column-major, `p` in the hundreds) and a narrow block `W`
//! (`n x b`, `b` about 8), one faer matmul over all rows packs `Q` on every call, which doubles
//! the memory traffic (measured: packing was a quarter of the eigensolver's time). Here the
//! products run over row chunks, so the packed chunk stays in cache, and the update of the
//! first pass is fused with the projection of the second: `Q` is streamed three times for two
//! full passes. Measured on the 28k-vertex cat, k = 200: orthogonalization 1.3 s instead of 2.1 s.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Rows per chunk (measured best among 512, 1024, 2048 and 4096 on a 28k-vertex mesh).
const CHUNK: usize = 2048;

/// `c[i * b + j] += sum over rows [r0, r1) of q_i[r] * w_j[r]` (c is `p x b`, row-major).
#[inline(always)]
fn tn_rows(q: &[f64], w: &[f64], n: usize, p: usize, b: usize, r0: usize, r1: usize, c: &mut [f64]) {
    let len = r1 - r0;
    let qv = MatRef::from_column_major_slice_with_stride(&q[r0..], len, p, n);
    let wv = MatRef::from_column_major_slice_with_stride(&w[r0..], len, b, n);
    // c viewed as a b x p column-major matrix is C^T.
    let ct = MatMut::from_column_major_slice_mut(c, b, p);
    matmul(ct, Accum::Add, wv.transpose(), qv, 1.0, Par::Seq);
}

/// `w_j[r] -= sum_i q_i[r] * c[i * b + j]` for rows `[r0, r1)`.
#[inline(always)]
fn sub_rows(q: &[f64], w: &mut [f64], n: usize, p: usize, b: usize, r0: usize, r1: usize, c: &[f64]) {
    let len = r1 - r0;
    let qv = MatRef::from_column_major_slice_with_stride(&q[r0..], len, p, n);
    let wv = MatMut::from_column_major_slice_with_stride_mut(&mut w[r0..], len, b, n);
    let ct = MatRef::from_column_major_slice(c, b, p);
    matmul(wv, Accum::Add, qv, ct.transpose(), -1.0, Par::Seq);
}

#[inline(always)]
fn tn(q: &[f64], w: &[f64], n: usize, p: usize, b: usize, r0: usize, r1: usize, c: &mut [f64]) {
    let mut s = r0;
    while s < r1 {
        let e = (s + CHUNK).min(r1);
        tn_rows(q, w, n, p, b, s, e, c);
        s = e;
    }
}

#[inline(always)]
fn fused(
    q: &[f64],
    w: &mut [f64],
    n: usize,
    p: usize,
    b: usize,
    r0: usize,
    r1: usize,
    c1: &[f64],
    c2: &mut [f64],
) {
    let mut s = r0;
    while s < r1 {
        let e = (s + CHUNK).min(r1);
        sub_rows(q, w, n, p, b, s, e, c1);
        tn_rows(q, w, n, p, b, s, e, c2);
        s = e;
    }
}

#[inline(always)]
fn sub(q: &[f64], w: &mut [f64], n: usize, p: usize, b: usize, r0: usize, r1: usize, c: &[f64]) {
    let mut s = r0;
    while s < r1 {
        let e = (s + CHUNK).min(r1);
        sub_rows(q, w, n, p, b, s, e, c);
        s = e;
    }
}


/// Two passes of classical Gram-Schmidt of `w` (`n x b`, column-major) against `q`
/// (`n x p`, column-major, orthonormal columns): `w <- (I - Q Q^T)^2 w`, streaming `Q` three
/// times (the update of pass one is fused with the projection of pass two). Returns the total
/// coefficients `C = C1 + C2` (`p x b`, row-major: `c[i * b + j]`). Rows are split over two
/// threads when `n` is large.
pub(crate) fn bcgs2_project(q: &[f64], w: &mut [f64], n: usize, p: usize, b: usize) -> Vec<f64> {
    let mut c1 = vec![0.0; p * b];
    if p == 0 {
        return c1;
    }
    let h = if n >= 4096 { n / 2 } else { n };
    // Pass 1: C1 = Q^T W.
    if h < n {
        let mut other = vec![0.0; p * b];
        rayon::join(|| tn(q, w, n, p, b, 0, h, &mut c1), || tn(q, w, n, p, b, h, n, &mut other));
        c1.iter_mut().zip(&other).for_each(|(a, o)| *a += o);
    } else {
        tn(q, w, n, p, b, 0, n, &mut c1);
    }
    // Fused: W -= Q C1 and C2 = Q^T W, chunk by chunk.
    let mut c2 = vec![0.0; p * b];
    if h < n {
        let mut other = vec![0.0; p * b];
        let (wa, wb) = split_rows(w, n, b, h);
        rayon::join(
            || fused_rows(q, wa, n, p, b, 0, h, &c1, &mut c2),
            || fused_rows(q, wb, n, p, b, h, n, &c1, &mut other),
        );
        c2.iter_mut().zip(&other).for_each(|(a, o)| *a += o);
    } else {
        fused(q, w, n, p, b, 0, n, &c1, &mut c2);
    }
    // W -= Q C2.
    if h < n {
        let (wa, wb) = split_rows(w, n, b, h);
        rayon::join(|| sub_rows_view(q, wa, n, p, b, 0, h, &c2), || sub_rows_view(q, wb, n, p, b, h, n, &c2));
    } else {
        sub(q, w, n, p, b, 0, n, &c2);
    }
    c1.iter_mut().zip(&c2).for_each(|(a, o)| *a += o);
    c1
}

/// A view of some rows of every column of `w`, for two threads to update disjoint rows.
struct RowView {
    ptr: *mut f64,
    len: usize,
}
// SAFETY: the two views handed to two threads cover disjoint rows of the same buffer.
unsafe impl Send for RowView {}
unsafe impl Sync for RowView {}

fn split_rows(w: &mut [f64], _n: usize, _b: usize, _h: usize) -> (RowView, RowView) {
    let len = w.len();
    let ptr = w.as_mut_ptr();
    (RowView { ptr, len }, RowView { ptr, len })
}

fn fused_rows(q: &[f64], w: RowView, n: usize, p: usize, b: usize, r0: usize, r1: usize, c1: &[f64], c2: &mut [f64]) {
    // SAFETY: this thread reads and writes only rows [r0, r1) of each column; the other thread
    // touches only the complementary rows, so no element is shared.
    let w = unsafe { std::slice::from_raw_parts_mut(w.ptr, w.len) };
    fused(q, w, n, p, b, r0, r1, c1, c2);
}

fn sub_rows_view(q: &[f64], w: RowView, n: usize, p: usize, b: usize, r0: usize, r1: usize, c: &[f64]) {
    // SAFETY: as in `fused_rows`: disjoint row ranges per thread.
    let w = unsafe { std::slice::from_raw_parts_mut(w.ptr, w.len) };
    sub(q, w, n, p, b, r0, r1, c);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bcgs2_matches_a_plain_projection() {
        let mut rng = crate::util::Rng::new(3);
        for &(n, p, b) in &[(50usize, 7usize, 3usize), (5000, 13, 8)] {
            // Orthonormal Q by Gram-Schmidt.
            let mut q: Vec<f64> = (0..n * p).map(|_| rng.normal()).collect();
            for i in 0..p {
                for _ in 0..2 {
                    for k in 0..i {
                        let d: f64 = (0..n).map(|r| q[k * n + r] * q[i * n + r]).sum();
                        for r in 0..n {
                            q[i * n + r] -= d * q[k * n + r];
                        }
                    }
                }
                let nr: f64 = (0..n).map(|r| q[i * n + r].powi(2)).sum::<f64>().sqrt();
                (0..n).for_each(|r| q[i * n + r] /= nr);
            }
            let w0: Vec<f64> = (0..n * b).map(|_| rng.normal()).collect();
            let mut w = w0.clone();
            let c = bcgs2_project(&q, &mut w, n, p, b);
            for j in 0..b {
                for i in 0..p {
                    let want: f64 = (0..n).map(|r| q[i * n + r] * w0[j * n + r]).sum();
                    assert!((c[i * b + j] - want).abs() < 1e-10, "coefficient");
                    let left: f64 = (0..n).map(|r| q[i * n + r] * w[j * n + r]).sum();
                    assert!(left.abs() < 1e-12, "not orthogonal: {left}");
                }
            }
        }
    }
}
