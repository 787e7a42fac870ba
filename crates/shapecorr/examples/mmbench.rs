use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use std::time::Instant;
fn main() {
    let n = 28000;
    for &(m, b) in &[(600usize, 8usize), (600, 16), (600, 32), (600, 64)] {
        let q = Mat::<f64>::from_fn(n, m, |i, j| ((i * 7 + j * 13) % 17) as f64);
        let mut w = Mat::<f64>::from_fn(n, b, |i, j| ((i * 3 + j * 5) % 11) as f64);
        let mut c = Mat::<f64>::zeros(m, b);
        let t = Instant::now();
        for _ in 0..5 { matmul(c.as_mut(), Accum::Replace, q.transpose(), w.as_ref(), 1.0, Par::Seq); }
        let t1 = t.elapsed().as_secs_f64() / 5.0;
        let t = Instant::now();
        for _ in 0..5 { matmul(w.as_mut(), Accum::Add, q.as_ref(), c.as_ref(), -1e-9, Par::Seq); }
        let t2 = t.elapsed().as_secs_f64() / 5.0;
        let fl = 2.0 * n as f64 * m as f64 * b as f64;
        println!("m {m} b {b}: QtW {:.1} ms ({:.1} GF/s), QC {:.1} ms ({:.1} GF/s)", t1 * 1e3, fl / t1 / 1e9, t2 * 1e3, fl / t2 / 1e9);
    }
    let m = 500; let k = 300;
    let q = Mat::<f64>::from_fn(n, m, |i, j| ((i * 7 + j * 13) % 17) as f64);
    let y = Mat::<f64>::from_fn(m, k, |i, j| ((i * 7 + j * 13) % 17) as f64);
    let mut x = Mat::<f64>::zeros(n, k);
    let t = Instant::now();
    matmul(x.as_mut(), Accum::Replace, q.as_ref(), y.as_ref(), 1.0, Par::Seq);
    let t1 = t.elapsed().as_secs_f64();
    println!("QY {:.1} ms {:.1} GF/s", t1*1e3, 2.0*(n*m*k) as f64/t1/1e9);
    let mut h = Mat::<f64>::zeros(m, m);
    let t = Instant::now();
    matmul(h.as_mut(), Accum::Replace, q.transpose(), q.as_ref(), 1.0, Par::Seq);
    let t1 = t.elapsed().as_secs_f64();
    println!("QtQ {:.1} ms {:.1} GF/s", t1*1e3, 2.0*(n*m*m) as f64/t1/1e9);
    let hs = Mat::<f64>::from_fn(m, m, |i, j| h[(i,j)] + h[(j,i)] + if i==j {1.0} else {0.0});
    let t = Instant::now();
    let e = hs.self_adjoint_eigen(faer::Side::Lower).unwrap();
    println!("eig {m}: {:.1} ms {}", t.elapsed().as_secs_f64()*1e3, e.S()[0]);
}
