use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use std::time::Instant;

/// c (p x b, col-major) = Q^T W ; Q n x p col-major, W n x b col-major
fn qtw(q: &[f64], w: &[f64], n: usize, p: usize, b: usize, c: &mut [f64]) {
    c.iter_mut().for_each(|x| *x = 0.0);
    const R: usize = 256;
    let mut r0 = 0;
    while r0 < n {
        let r1 = (r0 + R).min(n);
        for i in 0..p {
            let qi = &q[i * n + r0..i * n + r1];
            let mut acc = [0.0f64; 16];
            for j in 0..b {
                let wj = &w[j * n + r0..j * n + r1];
                let mut s = [0.0f64; 8];
                for (x, y) in qi.chunks_exact(8).zip(wj.chunks_exact(8)) {
                    for l in 0..8 { s[l] += x[l] * y[l]; }
                }
                let mut t: f64 = s.iter().sum();
                for l in (qi.len() / 8 * 8)..qi.len() { t += qi[l] * wj[l]; }
                acc[j] = t;
            }
            for j in 0..b { c[j * p + i] += acc[j]; }
        }
        r0 = r1;
    }
}

fn main() {
    let n = 28000;
    for &(m, b) in &[(500usize, 8usize), (500, 16)] {
        let q = Mat::<f64>::from_fn(n, m, |i, j| ((i * 7 + j * 13) % 17) as f64);
        let w = Mat::<f64>::from_fn(n, b, |i, j| ((i * 3 + j * 5) % 11) as f64);
        let mut c = Mat::<f64>::zeros(m, b);
        let t = Instant::now();
        for _ in 0..5 { matmul(c.as_mut(), Accum::Replace, q.transpose(), w.as_ref(), 1.0, Par::Seq); }
        let t1 = t.elapsed().as_secs_f64() / 5.0;
        let mut c2 = Mat::<f64>::zeros(b, m);
        let t = Instant::now();
        for _ in 0..5 { matmul(c2.as_mut(), Accum::Replace, w.transpose(), q.as_ref(), 1.0, Par::Seq); }
        let t2 = t.elapsed().as_secs_f64() / 5.0;
        let qv: Vec<f64> = (0..m).flat_map(|j| (0..n).map(move |i| ((i * 7 + j * 13) % 17) as f64)).collect();
        let wv: Vec<f64> = (0..b).flat_map(|j| (0..n).map(move |i| ((i * 3 + j * 5) % 11) as f64)).collect();
        let mut cv = vec![0.0; m * b];
        let t = Instant::now();
        for _ in 0..5 { qtw(&qv, &wv, n, m, b, &mut cv); }
        let t3 = t.elapsed().as_secs_f64() / 5.0;
        let err = (0..m).map(|i| (cv[i] - c[(i, 0)]).abs()).fold(0.0, f64::max);
        // bandwidth: sum over q
        let t = Instant::now();
        let s: f64 = qv.iter().sum();
        let t4 = t.elapsed().as_secs_f64();
        let mut w2 = w.clone();
        let t = Instant::now();
        for _ in 0..5 { matmul(w2.as_mut(), Accum::Add, q.as_ref(), c.as_ref(), -1e-9, Par::Seq); }
        let t5 = t.elapsed().as_secs_f64() / 5.0;
        let ct = c.transpose().to_owned();
        let t = Instant::now();
        for _ in 0..5 { matmul(w2.as_mut().transpose_mut(), Accum::Add, ct.as_ref(), q.transpose(), -1e-9, Par::Seq); }
        let t6 = t.elapsed().as_secs_f64() / 5.0;
        println!("update QC {:.1} ms, transposed {:.1} ms", t5*1e3, t6*1e3);
        println!("m {m} b {b}: faer QtW {:.1} ms, faer WtQ {:.1} ms, hand {:.1} ms (err {err}), stream-sum {:.1} ms {s}", t1 * 1e3, t2 * 1e3, t3 * 1e3, t4*1e3);
    }
}
