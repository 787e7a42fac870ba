//! The `k` smallest eigenpairs of `L phi = lambda M phi` (cotangent stiffness `L`, lumped
//! mass `M`), by a thick-restart block Krylov method on the shift-inverted operator.
//!
//! Method. With `D = M^(1/2)` and a shift `sigma > 0` below the first non-zero eigenvalue,
//! `S = D (L + sigma M)^-1 D` is symmetric positive definite with eigenvalues
//! `theta = 1 / (lambda + sigma)`; its largest ones are the wanted smallest `lambda`.
//! `L + sigma M` is factored once (sparse Cholesky, faer). The constant vector of every
//! connected component (`lambda = 0` exactly) is deflated: it is returned as an exact
//! eigenvector and every Krylov vector is kept orthogonal to it. The Krylov basis grows by
//! blocks (one block solve per step, full two-pass block Gram-Schmidt); the Rayleigh-Ritz
//! projection is formed explicitly from stored products `S q`, Ritz pairs whose residual
//! `||S y - theta y|| / theta` is below the tolerance are locked (kept for orthogonality but
//! removed from later projections), and the basis is restarted with the best Ritz vectors plus
//! the last unexpanded block. Blocks make repeated eigenvalues (multiplicity up to the block
//! size) come out together. Small problems take a dense path.
//!
//! Output conventions: eigenvalues ascending in 1/length^2 (raw mesh units); eigenvectors as the
//! columns of a `V x k` matrix, M-orthonormal (`Phi^T M Phi = I`); the sign of each vector is
//! fixed so that its entry of largest magnitude is positive (deterministic output).

use crate::error::{Error, Result};
use crate::laplacian::LaplaceBeltrami;
use crate::util::{dot as dotv, Rng};
use faer::linalg::matmul::matmul;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use std::time::Instant;

/// Options of [`smallest_eigenpairs`].
#[derive(Clone, Debug)]
pub struct EigenOptions {
    /// Krylov block size (columns per block solve). Eigenvalues repeated more often than this
    /// may converge slowly.
    pub block_size: usize,
    /// Largest basis size, including locked vectors; `None` picks `max(5k/2, k + 8 * block)`.
    pub basis_size: Option<usize>,
    /// Convergence threshold on `||S y - theta y|| / theta` for each Ritz pair.
    pub tol: f64,
    /// The solve fails (with [`Error::Numerical`]) when the final residual
    /// `||L phi - lambda M phi|| / (||M phi|| max(lambda, lambda_1))` of some pair exceeds this.
    pub accept_residual: f64,
    /// Maximum number of restarts before giving up with an error.
    pub max_restarts: usize,
    /// Meshes with at most this many vertices use a dense eigensolver.
    pub dense_threshold: usize,
    /// Seed of the random start block.
    pub seed: u64,
}

impl Default for EigenOptions {
    fn default() -> Self {
        EigenOptions {
            block_size: 8,
            basis_size: None,
            tol: 1e-10,
            accept_residual: 1e-6,
            max_restarts: 200,
            dense_threshold: 800,
            seed: 0x5EED,
        }
    }
}

/// Which path solved the problem.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EigenMethod {
    Dense,
    BlockKrylov,
}

/// What the solve did.
#[derive(Clone, Debug)]
pub struct EigenInfo {
    pub method: EigenMethod,
    /// Number of restarts of the Krylov basis.
    pub restarts: usize,
    /// Number of vectors the shift-inverted operator was applied to.
    pub operator_applications: usize,
    /// Number of converged eigenpairs returned (always `k` on success).
    pub converged: usize,
    /// Exactly deflated null vectors (connected components).
    pub null_vectors: usize,
    /// Largest `||L phi - lambda M phi|| / (||M phi|| max(lambda, lambda_1))`.
    pub max_residual: f64,
    /// The shift `sigma` (1/length^2).
    pub shift: f64,
    pub factor_seconds: f64,
    pub total_seconds: f64,
}

/// Eigenpairs of `L phi = lambda M phi`: `values` ascending (length k), `vectors` `V x k`,
/// M-orthonormal columns.
#[derive(Clone, Debug)]
pub struct Eigenpairs {
    pub values: Vec<f64>,
    pub vectors: Mat<f64>,
}

impl Eigenpairs {
    /// The eigenpairs of the same surface scaled to unit area: values times `area`, vectors
    /// times `sqrt(area)` (orthonormal for `M / area`).
    pub fn area_normalized(&self, area: f64) -> Eigenpairs {
        let r = area.sqrt();
        Eigenpairs {
            values: self.values.iter().map(|l| l * area).collect(),
            vectors: Mat::from_fn(self.vectors.nrows(), self.vectors.ncols(), |i, j| self.vectors[(i, j)] * r),
        }
    }
}


/// Component labels from the sparsity pattern of a symmetric matrix.
fn pattern_components(a: &SparseColMat<usize, f64>) -> (Vec<usize>, usize) {
    let n = a.nrows();
    let (cp, ri) = (a.symbolic().col_ptr(), a.symbolic().row_idx());
    let mut label = vec![usize::MAX; n];
    let mut count = 0;
    let mut stack = Vec::new();
    for s in 0..n {
        if label[s] != usize::MAX {
            continue;
        }
        label[s] = count;
        stack.push(s);
        while let Some(v) = stack.pop() {
            for &u in &ri[cp[v]..cp[v + 1]] {
                if label[u] == usize::MAX {
                    label[u] = count;
                    stack.push(u);
                }
            }
        }
        count += 1;
    }
    (label, count)
}

/// Orthonormalizes the block `W` = columns `[w0, w1)` of `q` (column-major, `n` rows) against
/// columns `[0, w0)` and among themselves: two passes of block classical Gram-Schmidt (one
/// pass alone was measured to lose orthogonality geometrically over the iterations), then
/// Cholesky QR twice; modified Gram-Schmidt with random replacement when the block is
/// numerically rank deficient. Returns `(C, R)` with `W_in = Q[:, ..w0] C + Q[:, w0..w1] R`,
/// `R` upper triangular (a column replaced by a random vector has `R[j][j] = 0`).
fn orthonormalize_block(q: &mut [f64], n: usize, w0: usize, w1: usize, rng: &mut Rng) -> (Mat<f64>, Mat<f64>) {
    let bw = w1 - w0;
    let norms0: Vec<f64> = (w0..w1).map(|j| norm2(&q[j * n..(j + 1) * n])).collect();
    let c = {
        let (head, tail) = q.split_at_mut(w0 * n);
        let c = super::kernels::bcgs2_project(head, &mut tail[..bw * n], n, w0, bw);
        Mat::from_fn(w0, bw, |i, j| c[i * bw + j])
    };
    let norms1: Vec<f64> = (w0..w1).map(|j| norm2(&q[j * n..(j + 1) * n])).collect();
    let deficient = (0..bw).any(|j| !(norms1[j] > 1e-10 * norms0[j]) || norms1[j] == 0.0);
    if !deficient {
        if let Some(r1) = cholesky_qr(q, n, w0, w1) {
            if let Some(r2) = cholesky_qr(q, n, w0, w1) {
                return (c, &r2 * &r1);
            }
            let (c3, r3) = mgs_block(q, n, w0, w1, rng);
            return (&c + &(&c3 * &r1), &r3 * &r1);
        }
    }
    let (c2, r) = mgs_block(q, n, w0, w1, rng);
    (&c + &c2, r)
}

/// Second projection plus modified Gram-Schmidt (twice) within the block, replacing
/// numerically dependent columns by random ones. Returns `(C, R)` as [`orthonormalize_block`].
fn mgs_block(q: &mut [f64], n: usize, w0: usize, w1: usize, rng: &mut Rng) -> (Mat<f64>, Mat<f64>) {
    let bw = w1 - w0;
    let norms0: Vec<f64> = (w0..w1).map(|j| norm2(&q[j * n..(j + 1) * n])).collect();
    let c = project_once(q, n, w0, w0, w1);
    let c = &c + &project_once(q, n, w0, w0, w1);
    let mut r = Mat::<f64>::zeros(bw, bw);
    for j in 0..bw {
        let col = w0 + j;
        for _ in 0..2 {
            for i in w0..col {
                let (head, tail) = q.split_at_mut(col * n);
                let (qi, qj) = (&head[i * n..(i + 1) * n], &mut tail[..n]);
                let a = dotv(qi, qj);
                axpy(-a, qi, qj);
                r[(i - w0, j)] += a;
            }
        }
        let nrm = norm2(&q[col * n..(col + 1) * n]);
        if nrm > 1e-10 * norms0[j] && nrm > 0.0 {
            q[col * n..(col + 1) * n].iter_mut().for_each(|x| *x /= nrm);
            r[(j, j)] = nrm;
            continue;
        }
        // Numerically dependent: continue the basis with a random direction instead.
        let mut ok = false;
        for _ in 0..8 {
            q[col * n..(col + 1) * n].iter_mut().for_each(|x| *x = rng.normal());
            project_once(q, n, col, col, col + 1);
            project_once(q, n, col, col, col + 1);
            let nrm = norm2(&q[col * n..(col + 1) * n]);
            if nrm > 1e-3 {
                q[col * n..(col + 1) * n].iter_mut().for_each(|x| *x /= nrm);
                ok = true;
                break;
            }
        }
        assert!(ok, "cannot extend an orthonormal basis of {col} vectors in dimension {n}");
    }
    (c, r)
}

/// One pass of `W -= Q (Q^T W)` for `W` = columns `[w0, w1)` of `q`, `Q` = columns `[0, c0)`.
/// Returns the coefficients `Q^T W` (`c0 x (w1 - w0)`).
fn project_once(q: &mut [f64], n: usize, c0: usize, w0: usize, w1: usize) -> Mat<f64> {
    let bw = w1 - w0;
    let mut c = Mat::<f64>::zeros(c0, bw);
    if c0 == 0 {
        return c;
    }
    let (head, tail) = q.split_at_mut(w0 * n);
    let basis = MatRef::from_column_major_slice(&head[..c0 * n], n, c0);
    let mut w = MatMut::from_column_major_slice_mut(&mut tail[..bw * n], n, bw);
    let mut scratch = Mat::<f64>::zeros(c0, bw);
    par_gemm_tn(c.as_mut(), scratch.as_mut(), basis, w.as_ref());
    par_gemm_sub(w.as_mut(), basis, c.as_ref());
    c
}

/// One Cholesky QR of columns `[w0, w1)` of `q` in place: `W = W_out R`. Returns `R` (upper
/// triangular), or `None` when the block is too ill-conditioned for it.
fn cholesky_qr(q: &mut [f64], n: usize, w0: usize, w1: usize) -> Option<Mat<f64>> {
    let bw = w1 - w0;
    let w = MatRef::from_column_major_slice(&q[w0 * n..w1 * n], n, bw);
    let mut g = Mat::<f64>::zeros(bw, bw);
    let mut scratch = Mat::<f64>::zeros(bw, bw);
    par_gemm_tn(g.as_mut(), scratch.as_mut(), w, w);
    let ev = g.self_adjoint_eigenvalues(Side::Lower).ok()?;
    let (emin, emax) = (ev[0], ev[bw - 1]);
    if !(emin > 1e-12 * emax) {
        return None;
    }
    let llt = g.llt(Side::Lower).ok()?;
    let l = llt.L();
    let mut uinv = Mat::<f64>::zeros(bw, bw);
    for j in 0..bw {
        // Solve U x = e_j by back substitution, U = L^T.
        for i in (0..=j).rev() {
            let mut s = if i == j { 1.0 } else { 0.0 };
            for kk in i + 1..=j {
                s -= l[(kk, i)] * uinv[(kk, j)];
            }
            uinv[(i, j)] = s / l[(i, i)];
        }
    }
    let mut out = Mat::<f64>::zeros(n, bw);
    par_gemm_nn(out.as_mut(), Accum::Replace, w, uinv.as_ref(), 1.0);
    for j in 0..bw {
        q[(w0 + j) * n..(w0 + j + 1) * n].copy_from_slice(out.col_as_slice(j));
    }
    let u = Mat::from_fn(bw, bw, |i, j| if i <= j { l[(j, i)] } else { 0.0 });
    Some(u)
}

/// Rows are split in two halves computed on two threads (the products here are bound by memory
/// bandwidth, which two cores share better than one).
const PAR_ROWS: usize = 4096;

/// `c = a^T b` (`a`: `n x p`, `b`: `n x q`), using `scratch` (`p x q`) for the second half.
/// Computed as `(b^T a)^T`: with a wide `a` and a narrow `b`, faer runs that form at about twice
/// the speed (measured: 8 ms against 18 ms for 28k x 500 times 28k x 8).
fn par_gemm_tn(c: MatMut<'_, f64>, scratch: MatMut<'_, f64>, a: MatRef<'_, f64>, b: MatRef<'_, f64>) {
    let n = a.nrows();
    let mut ct = c.transpose_mut();
    if n < PAR_ROWS {
        matmul(ct, Accum::Replace, b.transpose(), a, 1.0, Par::Seq);
        return;
    }
    let h = n / 2;
    let mut st = scratch.transpose_mut();
    rayon::join(
        || matmul(ct.as_mut(), Accum::Replace, b.subrows(0, h).transpose(), a.subrows(0, h), 1.0, Par::Seq),
        || matmul(st.as_mut(), Accum::Replace, b.subrows(h, n - h).transpose(), a.subrows(h, n - h), 1.0, Par::Seq),
    );
    ct += st.as_ref();
}

/// `w -= a c` (`w`: `n x q`, `a`: `n x p`, `c`: `p x q`), rows split over two threads.
fn par_gemm_sub(w: MatMut<'_, f64>, a: MatRef<'_, f64>, c: MatRef<'_, f64>) {
    par_gemm_nn(w, Accum::Add, a, c, -1.0)
}

/// `w (+)= alpha a c`, rows split over two threads.
fn par_gemm_nn(w: MatMut<'_, f64>, accum: Accum, a: MatRef<'_, f64>, c: MatRef<'_, f64>, alpha: f64) {
    let n = a.nrows();
    if n < PAR_ROWS {
        matmul(w, accum, a, c, alpha, Par::Seq);
        return;
    }
    let h = n / 2;
    let (top, bottom) = w.split_at_row_mut(h);
    rayon::join(
        || matmul(top, accum, a.subrows(0, h), c, alpha, Par::Seq),
        || matmul(bottom, accum, a.subrows(h, n - h), c, alpha, Par::Seq),
    );
}

fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (yy, xx) in y.iter_mut().zip(x) {
        *yy += a * xx;
    }
}

fn norm2(a: &[f64]) -> f64 {
    dotv(a, a).sqrt()
}

/// The `k` smallest eigenpairs of `L phi = lambda M phi` for the operator `lb`.
///
/// Fails with [`Error::InvalidArgument`] when `k` is 0 or exceeds what the mesh allows, and
/// with [`Error::Numerical`] when the factorization fails or the iteration does not converge.
pub fn smallest_eigenpairs(lb: &LaplaceBeltrami, k: usize, opts: &EigenOptions) -> Result<(Eigenpairs, EigenInfo)> {
    let start = Instant::now();
    let n = lb.num_vertices();
    if k == 0 {
        return Err(Error::InvalidArgument("the number of eigenpairs k must be at least 1".into()));
    }
    if k > n {
        return Err(Error::InvalidArgument(format!("k = {k} eigenpairs requested but the mesh has only {n} vertices")));
    }
    if let Some(i) = lb.mass.iter().position(|&m| !(m > 0.0) || !m.is_finite()) {
        return Err(Error::mesh("the eigensolver", format!("vertex {i} has non-positive mass {}", lb.mass[i])));
    }
    let b = opts.block_size.max(1);
    let m_default = (5 * k / 2).max(k + 8 * b);
    let m = opts.basis_size.unwrap_or(m_default).max(k + 3 * b);
    let (mut pairs, mut info) = if n <= opts.dense_threshold || m + 4 * b >= n {
        if n > 6000 {
            return Err(Error::InvalidArgument(format!(
                "k = {k} is too large for the iterative solver on {n} vertices (basis {m}); ask for fewer eigenpairs"
            )));
        }
        dense(lb)?
    } else {
        krylov(lb, k, b, m, opts)?
    };
    pairs.values.truncate(k);
    pairs.vectors = pairs.vectors.subcols(0, k).to_owned();
    normalize_signs(&mut pairs.vectors);
    info.converged = k;
    info.max_residual = max_relative_residual(lb, &pairs);
    info.total_seconds = start.elapsed().as_secs_f64();
    if !(info.max_residual <= opts.accept_residual) {
        return Err(Error::numerical(
            "the eigensolver",
            format!("largest relative residual {:.3e} exceeds {:.1e} ({info:?})", info.max_residual, opts.accept_residual),
        ));
    }
    Ok((pairs, info))
}

fn normalize_signs(v: &mut Mat<f64>) {
    for j in 0..v.ncols() {
        let c = v.col_as_slice_mut(j);
        let mut best = 0.0f64;
        let mut sign = 1.0;
        for &x in c.iter() {
            if x.abs() > best.abs() * (1.0 + 1e-12) {
                best = x;
                sign = x.signum();
            }
        }
        if sign < 0.0 {
            for x in c.iter_mut() {
                *x = -*x;
            }
        }
    }
}

/// Largest `||L phi - lambda M phi|| / (||M phi|| * max(lambda, lambda_1))` over the pairs,
/// where `lambda_1` is the smallest eigenvalue above `1e-12 * lambda_max` (or 1 if none).
pub fn max_relative_residual(lb: &LaplaceBeltrami, pairs: &Eigenpairs) -> f64 {
    let n = lb.num_vertices();
    let k = pairs.values.len();
    let lmax = pairs.values.iter().cloned().fold(0.0f64, f64::max);
    let floor = pairs.values.iter().cloned().find(|&l| l > 1e-12 * lmax).unwrap_or(1.0);
    let mut lphi = Mat::<f64>::zeros(n, k);
    lb.apply_stiffness(pairs.vectors.as_ref(), lphi.as_mut());
    let mut worst = 0.0f64;
    for j in 0..k {
        let lam = pairs.values[j];
        let phi = pairs.vectors.col_as_slice(j);
        let lp = lphi.col_as_slice(j);
        let mut r2 = 0.0;
        let mut m2 = 0.0;
        for i in 0..n {
            let mp = lb.mass[i] * phi[i];
            r2 += (lp[i] - lam * mp).powi(2);
            m2 += mp * mp;
        }
        let rel = r2.sqrt() / (m2.sqrt() * lam.abs().max(floor));
        worst = worst.max(if rel.is_nan() { f64::INFINITY } else { rel });
    }
    worst
}

fn dense(lb: &LaplaceBeltrami) -> Result<(Eigenpairs, EigenInfo)> {
    let n = lb.num_vertices();
    let dinv: Vec<f64> = lb.mass.iter().map(|m| 1.0 / m.sqrt()).collect();
    let mut a = Mat::<f64>::zeros(n, n);
    let s = lb.stiffness.as_ref();
    let (cp, ri, val) = (s.symbolic().col_ptr(), s.symbolic().row_idx(), s.val());
    for j in 0..n {
        for idx in cp[j]..cp[j + 1] {
            let i = ri[idx];
            a[(i, j)] += val[idx] * dinv[i] * dinv[j];
        }
    }
    let evd = a
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::numerical("the dense eigensolver", format!("{e:?}")))?;
    let values: Vec<f64> = (0..n).map(|i| evd.S()[i]).collect();
    let u = evd.U();
    let vectors = Mat::from_fn(n, n, |i, j| u[(i, j)] * dinv[i]);
    let info = EigenInfo {
        method: EigenMethod::Dense,
        restarts: 0,
        operator_applications: 0,
        converged: n,
        null_vectors: 0,
        max_residual: 0.0,
        shift: 0.0,
        factor_seconds: 0.0,
        total_seconds: 0.0,
    };
    Ok((Eigenpairs { values, vectors }, info))
}

/// `K = L + sigma M` (lower triangle) and its sparse Cholesky factor.
fn factor_shifted(lb: &LaplaceBeltrami, sigma: f64) -> Result<Llt<usize, f64>> {
    let n = lb.num_vertices();
    let s = lb.stiffness.as_ref();
    let (cp, ri, val) = (s.symbolic().col_ptr(), s.symbolic().row_idx(), s.val());
    let mut trip = Vec::with_capacity(val.len() / 2 + n);
    for j in 0..n {
        for idx in cp[j]..cp[j + 1] {
            if ri[idx] >= j {
                trip.push(Triplet::new(ri[idx], j, val[idx]));
            }
        }
        trip.push(Triplet::new(j, j, sigma * lb.mass[j]));
    }
    let kmat = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &trip)
        .map_err(|e| Error::numerical("the eigensolver", format!("assembling L + sigma M: {e:?}")))?;
    kmat.sp_cholesky(Side::Lower)
        .map_err(|e| Error::numerical("the eigensolver", format!("Cholesky factorization of L + sigma M failed: {e:?}")))
}

/// `out_j = scale_j * D K^-1 D q_j` for the `bw` columns of `q` starting at column `c0`,
/// written to the columns of `q` starting at `dst` (which may equal `c0`), through `tmp`.
/// (Splitting the solve's columns over two threads was measured slower: the triangular solves
/// are bound by memory bandwidth.)
fn apply_shift_invert(
    llt: &Llt<usize, f64>,
    d: &[f64],
    q: &mut [f64],
    n: usize,
    c0: usize,
    dst: usize,
    bw: usize,
    scale: impl Fn(usize) -> f64,
    tmp: &mut Mat<f64>,
) {
    for j in 0..bw {
        let p = &q[(c0 + j) * n..(c0 + j + 1) * n];
        for (t, (pp, dd)) in tmp.col_as_slice_mut(j).iter_mut().zip(p.iter().zip(d)) {
            *t = dd * pp;
        }
    }
    llt.solve_in_place(tmp.as_mut().subcols_mut(0, bw));
    for j in 0..bw {
        let sc = scale(j);
        let out = &mut q[(dst + j) * n..(dst + j + 1) * n];
        for (o, (t, dd)) in out.iter_mut().zip(tmp.col_as_slice(j).iter().zip(d)) {
            *o = dd * t * sc;
        }
    }
}

/// Block Krylov-Schur on `S = D (L + sigma M)^-1 D`.
///
/// Layout of the basis `q` (`n x m`, column-major): `[0, nl)` locked (the null vectors first),
/// `[nl, ne)` active and expanded, `[ne, nq)` the last, unexpanded block `B`. `h` holds
/// `q_i^T S q_j` for expanded `j`: filled from the Gram-Schmidt coefficients as the basis
/// grows, and set to `diag(theta)` plus the coupling row block `B^T S X` at each restart.
fn krylov(lb: &LaplaceBeltrami, k: usize, b: usize, m: usize, opts: &EigenOptions) -> Result<(Eigenpairs, EigenInfo)> {
    let n = lb.num_vertices();
    let debug = std::env::var_os("SHAPECORR_EIGDEBUG").is_some();
    let t0 = Instant::now();
    let d: Vec<f64> = lb.mass.iter().map(|m| m.sqrt()).collect();
    // The shift is tiny against the scale of the spectrum (trace L / area ~ the largest
    // eigenvalues), so it barely affects the separation of the smallest eigenvalues, yet makes
    // L + sigma M positive definite. The null vectors, where the shift matters, are deflated.
    let trace_l: f64 = {
        let s = lb.stiffness.as_ref();
        let (cp, ri, val) = (s.symbolic().col_ptr(), s.symbolic().row_idx(), s.val());
        (0..n).map(|j| (cp[j]..cp[j + 1]).filter(|&x| ri[x] == j).map(|x| val[x]).sum::<f64>()).sum()
    };
    let area: f64 = lb.mass.iter().sum();
    let sigma = 1e-8 * trace_l / area;
    let llt = factor_shifted(lb, sigma)?;
    let factor_seconds = t0.elapsed().as_secs_f64();

    let (label, nnull) = pattern_components(&lb.stiffness);
    let mut q = vec![0.0f64; n * m];
    for c in 0..nnull {
        let col = &mut q[c * n..(c + 1) * n];
        for i in 0..n {
            if label[i] == c {
                col[i] = d[i];
            }
        }
        let nr = norm2(col);
        col.iter_mut().for_each(|x| *x /= nr);
    }
    let mut info = EigenInfo {
        method: EigenMethod::BlockKrylov,
        restarts: 0,
        operator_applications: 0,
        converged: 0,
        null_vectors: nnull,
        max_residual: 0.0,
        shift: sigma,
        factor_seconds,
        total_seconds: 0.0,
    };
    let assemble = |q: &[f64], thetas: &[f64]| -> Eigenpairs {
        // Null vectors (lambda = 0), then the locked pairs by ascending lambda.
        let mut order: Vec<usize> = (0..thetas.len()).collect();
        order.sort_by(|&a, &b| thetas[b].total_cmp(&thetas[a]));
        let mut values = vec![0.0; nnull];
        let mut src: Vec<usize> = (0..nnull).collect();
        for &o in &order {
            values.push(1.0 / thetas[o] - sigma);
            src.push(nnull + o);
        }
        let vectors = Mat::from_fn(n, values.len(), |i, j| q[src[j] * n + i] / d[i]);
        Eigenpairs { values, vectors }
    };
    if nnull >= k {
        return Ok((assemble(&q, &[]), info));
    }
    if nnull + 3 * b > m || m > n {
        return Err(Error::InvalidArgument(format!("a basis of {m} vectors does not fit {n} vertices")));
    }
    let wanted = k - nnull;
    let mut rng = Rng::new(opts.seed);
    let mut thetas: Vec<f64> = Vec::new();
    let mut nl = nnull;
    for x in &mut q[nl * n..(nl + b) * n] {
        *x = rng.normal();
    }
    orthonormalize_block(&mut q, n, nl, nl + b, &mut rng);
    let mut ne = nl;
    let mut nq = nl + b;
    let mut h = Mat::<f64>::zeros(m, m);
    let mut tmp = Mat::<f64>::zeros(n, b);
    let (mut t_solve, mut t_orth, mut t_rr) = (0.0, 0.0, 0.0);
    loop {
        // Expand block by block while the next block fits.
        while nq + (nq - ne) <= m {
            let bw = nq - ne;
            let ts = Instant::now();
            apply_shift_invert(&llt, &d, &mut q, n, ne, nq, bw, |_| 1.0, &mut tmp);
            t_solve += ts.elapsed().as_secs_f64();
            info.operator_applications += bw;
            let ts = Instant::now();
            let (c, r) = orthonormalize_block(&mut q, n, nq, nq + bw, &mut rng);
            t_orth += ts.elapsed().as_secs_f64();
            for j in 0..bw {
                for i in nl..nq {
                    h[(i, ne + j)] = c[(i, j)];
                }
                for i in 0..bw {
                    h[(nq + i, ne + j)] = r[(i, j)];
                }
            }
            ne = nq;
            nq += bw;
        }
        let ts = Instant::now();
        // Rayleigh-Ritz on the active expanded columns.
        let na = ne - nl;
        let bw = nq - ne;
        let hs = Mat::from_fn(na, na, |i, j| 0.5 * (h[(nl + i, nl + j)] + h[(nl + j, nl + i)]));
        let evd = hs
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| Error::numerical("the eigensolver", format!("Rayleigh-Ritz eigendecomposition: {e:?}")))?;
        let theta: Vec<f64> = (0..na).rev().map(|i| evd.S()[i]).collect();
        let y = Mat::from_fn(na, na, |i, j| evd.U()[(i, na - 1 - j)]);
        // Residual of Ritz pair j: || B^T S Q_a y_j || = || H[B, A] y_j ||.
        let coupling = Mat::from_fn(bw, na, |i, j| h[(ne + i, nl + j)]);
        let mut by = Mat::<f64>::zeros(bw, na);
        matmul(by.as_mut(), Accum::Replace, coupling.as_ref(), y.as_ref(), 1.0, Par::Seq);
        let res: Vec<f64> = (0..na).map(|j| norm2(by.col_as_slice(j)) / theta[j].abs()).collect();
        let remaining = wanted - thetas.len();
        let mut c = 0;
        while c < na.min(remaining) && res[c] <= opts.tol {
            c += 1;
        }
        if debug {
            eprintln!(
                "restart {} locked {} active {na} new {c} res[c..c+4] {:?}",
                info.restarts,
                nl + c,
                &res[c..(c + 4).min(na)]
            );
        }
        let done = c == remaining;
        let cap = m - nl - c; // room for kept vectors, the last block and new blocks
        let keep_target = if done { 0 } else { (remaining - c) + (cap.saturating_sub(2 * bw + remaining - c)) / 2 };
        let keep = keep_target.min(na - c).min(cap.saturating_sub(2 * bw));
        let nx = c + keep;
        let qa = MatRef::from_column_major_slice(&q[nl * n..ne * n], n, na);
        let mut x = Mat::<f64>::zeros(n, nx);
        par_gemm_nn(x.as_mut(), Accum::Replace, qa, y.as_ref().subcols(0, nx), 1.0);
        let last_block: Vec<f64> = q[ne * n..nq * n].to_vec();
        for j in 0..nx {
            q[(nl + j) * n..(nl + j + 1) * n].copy_from_slice(x.col_as_slice(j));
        }
        thetas.extend_from_slice(&theta[..c]);
        t_rr += ts.elapsed().as_secs_f64();
        if done {
            break;
        }
        info.restarts += 1;
        if info.restarts > opts.max_restarts {
            return Err(Error::numerical(
                "the eigensolver",
                format!(
                    "no convergence after {} restarts: {} of {k} eigenpairs converged (tolerance {:.1e})",
                    opts.max_restarts,
                    thetas.len() + nnull,
                    opts.tol
                ),
            ));
        }
        if keep == 0 {
            return Err(Error::numerical("the eigensolver", "the Krylov basis has no room left; increase basis_size".to_string()));
        }
        // New layout: [locked | kept Ritz | last block]; H = diag(theta_kept) with the coupling
        // of the last block to the kept Ritz vectors below it.
        nl += c;
        ne = nl + keep;
        q[ne * n..(ne + bw) * n].copy_from_slice(&last_block);
        nq = ne + bw;
        h.fill(0.0);
        for j in 0..keep {
            h[(nl + j, nl + j)] = theta[c + j];
            for i in 0..bw {
                h[(ne + i, nl + j)] = by[(i, c + j)];
            }
        }
    }
    if debug {
        eprintln!("solve {t_solve:.3}s orth {t_orth:.3}s rayleigh-ritz {t_rr:.3}s");
        let qm = MatRef::from_column_major_slice(&q[..(nl + thetas.len() - (nl - nnull)) * n], n, nnull + thetas.len());
        let mut g = Mat::<f64>::zeros(qm.ncols(), qm.ncols());
        matmul(g.as_mut(), Accum::Replace, qm.transpose(), qm, 1.0, Par::Seq);
        let mut worst = 0.0f64;
        for i in 0..g.nrows() { for j in 0..g.ncols() { worst = worst.max((g[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs()); } }
        eprintln!("orthogonality loss {worst:.3e}");
    }
    // Purify the locked Ritz vectors: y <- S y / theta damps the high-frequency rounding
    // noise that the residual of the original problem is most sensitive to.
    let nlock = thetas.len();
    for c0 in (0..nlock).step_by(b) {
        let bw = b.min(nlock - c0);
        let col = nnull + c0;
        apply_shift_invert(&llt, &d, &mut q, n, col, col, bw, |j| 1.0 / thetas[c0 + j], &mut tmp);
    }
    Ok((assemble(&q, &thetas), info))
}
