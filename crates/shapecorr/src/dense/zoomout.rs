//! Pointwise maps from functional maps, and ZoomOut spectral upsampling (Melzi et al. 2019).
//!
//! Conventions: `phi_a` (`nA x kA`) and `phi_b` (`nB x kB`) are mass-orthonormal eigenbases
//! (`phi^T M phi = I`), rows are vertices. `C_ba` (`ka x kb`) takes coefficients on B to
//! coefficients on A: the pull-back of functions by a map from A to B. A map from A to B is a
//! vector `images` of length `nA` with `images[i]` the vertex of B matched to vertex `i` of A.

use super::local_nn::{LocalSearch, Rings};
use super::nn::nearest_rows;
use super::transport::{transport_map, TransportOptions};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// The map from A to B that `c_ba` (`ka x kb`) encodes: vertex `i` of A goes to the vertex `j`
/// of B whose transported embedding `phi_b[j, :kb] c_ba^T` is nearest to `phi_a[i, :ka]`.
///
/// This is the adjoint form of ZoomOut and pyFM (for an orthogonal `c_ba` it equals comparing
/// `phi_a c_ba` with `phi_b`); it keeps the queries at their true scale where a noisy map's
/// `c_ba` shrinks, which measurably matters (TOSCA cat0 -> cat1: mean error x100 7.3 with
/// the other form, see the README).
pub fn pointwise_from_fmap(phi_a: MatRef<'_, f64>, phi_b: MatRef<'_, f64>, c_ba: &Mat<f64>) -> Vec<usize> {
    pointwise_from_fmap_with(phi_a, phi_b, c_ba, None, None)
}

/// [`pointwise_from_fmap`], with the nearest neighbours of [`LocalSearch`] when `local` is
/// given (`phi_a` and `phi_b` then hold every vertex of its meshes), else with the entropic
/// transport of [`transport_map`] on the same embeddings when `transport` is given.
pub fn pointwise_from_fmap_with(phi_a: MatRef<'_, f64>, phi_b: MatRef<'_, f64>, c_ba: &Mat<f64>, local: Option<&LocalSearch>, transport: Option<&TransportOptions>) -> Vec<usize> {
    let (ka, kb) = (c_ba.nrows(), c_ba.ncols());
    let mut p = Mat::<f64>::zeros(phi_b.nrows(), ka);
    matmul(p.as_mut(), Accum::Replace, phi_b.subcols(0, kb), c_ba.transpose(), 1.0, Par::Seq);
    match (local, transport) {
        (Some(l), _) => l.nearest_rows(p.as_ref(), phi_a.subcols(0, ka)),
        (None, Some(t)) => transport_map(p.as_ref(), phi_a.subcols(0, ka), t),
        (None, None) => nearest_rows(p.as_ref(), phi_a.subcols(0, ka)),
    }
}

/// Coordinates joined to both embeddings of ZoomOut's intermediate pointwise maps while the
/// basis has fewer than `until` functions: vertex `v` of A is `(phi_a[v, :k], a[v, :])` and
/// vertex `w` of B is `(phi_b[w, :kb] c_ba^T, b[w, :])` (`a`: `nA x L`, `b`: `nB x L`, both
/// already weighted). Used by the repair's anchored candidate
/// ([`super::DenseSolver::anchored_dense_map`]).
#[derive(Clone, Copy)]
pub struct Anchors<'a> {
    pub a: MatRef<'a, f64>,
    pub b: MatRef<'a, f64>,
    pub until: usize,
}

/// [`pointwise_from_fmap_with`] without a neighbourhood search, in the embeddings joined with
/// `extra_a` (a row per row of `phi_a`) and `extra_b` (a row per vertex of B).
fn pointwise_joined(phi_a: MatRef<'_, f64>, extra_a: MatRef<'_, f64>, phi_b: MatRef<'_, f64>, extra_b: MatRef<'_, f64>, c_ba: &Mat<f64>, transport: Option<&TransportOptions>) -> Vec<usize> {
    let (ka, kb, l) = (c_ba.nrows(), c_ba.ncols(), extra_b.ncols());
    let mut p = Mat::<f64>::zeros(phi_b.nrows(), ka + l);
    matmul(p.as_mut().subcols_mut(0, ka), Accum::Replace, phi_b.subcols(0, kb), c_ba.transpose(), 1.0, Par::Seq);
    p.as_mut().subcols_mut(ka, l).copy_from(extra_b);
    let q = Mat::from_fn(phi_a.nrows(), ka + l, |i, j| if j < ka { phi_a[(i, j)] } else { extra_a[(i, j - ka)] });
    match transport {
        Some(t) => transport_map(p.as_ref(), q.as_ref(), t),
        None => nearest_rows(p.as_ref(), q.as_ref()),
    }
}

/// The functional map (`ka x kb`, B to A coefficients) of the pull-back by `images` (A to B):
/// `C = phi_a[:, :ka]^T M_a phi_b[images, :kb]`.
pub fn fmap_from_pointwise(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, images: &[usize], ka: usize, kb: usize) -> Mat<f64> {
    fmap_from_pointwise_par(phi_a, mass_a, phi_b, images, ka, kb, false)
}

/// [`fmap_from_pointwise`], its product split over two threads when `split`.
fn fmap_from_pointwise_par(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, images: &[usize], ka: usize, kb: usize, split: bool) -> Mat<f64> {
    let n = phi_a.nrows();
    let wa = Mat::from_fn(n, ka, |v, i| phi_a[(v, i)] * mass_a[v]);
    let pb = Mat::from_fn(n, kb, |v, j| phi_b[(images[v], j)]);
    let mut c = Mat::<f64>::zeros(ka, kb);
    if split {
        matmul_halves(c.as_mut(), wa.transpose(), pb.as_ref(), true);
    } else {
        matmul(c.as_mut(), Accum::Replace, wa.transpose(), pb.as_ref(), 1.0, Par::Seq);
    }
    c
}

/// `dst = lhs rhs` on two threads: `dst` in two halves, of its rows (`by_rows`) or of its
/// columns, each half computed sequentially (so the result does not depend on the thread
/// count).
fn matmul_halves(dst: faer::MatMut<'_, f64>, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>, by_rows: bool) {
    if by_rows {
        let mid = dst.nrows() / 2;
        let (top, bottom) = dst.split_at_row_mut(mid);
        let (lt, lb) = lhs.split_at_row(mid);
        rayon::join(|| matmul(top, Accum::Replace, lt, rhs, 1.0, Par::Seq), || matmul(bottom, Accum::Replace, lb, rhs, 1.0, Par::Seq));
    } else {
        let mid = dst.ncols() / 2;
        let (left, right) = dst.split_at_col_mut(mid);
        let (rl, rr) = rhs.split_at_col(mid);
        rayon::join(|| matmul(left, Accum::Replace, lhs, rl, 1.0, Par::Seq), || matmul(right, Accum::Replace, lhs, rr, 1.0, Par::Seq));
    }
}

/// Options of [`zoomout`].
#[derive(Clone, Debug)]
pub struct ZoomOutOptions {
    /// Basis size at the end (at most the eigenpairs available on each shape).
    pub k_end: usize,
    /// Basis growth per iteration.
    pub step: usize,
    /// Number of vertices of A (farthest points in space) whose images estimate each
    /// intermediate functional map (least squares over them, as pyFM's subsampled ZoomOut);
    /// 0: every vertex (the M-weighted projection). The final map is always computed for every
    /// vertex.
    pub subsample: usize,
    /// Pointwise maps (intermediate and final) by entropic transport on nearest neighbours
    /// ([`super::transport`]) instead of the nearest neighbour; None (the default): nearest
    /// neighbours. The final map of a pair searched in mesh neighbourhoods ([`LocalSearch`])
    /// stays the nearest neighbour. The correspondence pipeline uses it in its last step only
    /// (`correspond::PolishOptions`).
    pub transport: Option<TransportOptions>,
}

impl Default for ZoomOutOptions {
    fn default() -> Self {
        ZoomOutOptions { k_end: 100, step: 5, subsample: 1000, transport: None }
    }
}

/// What [`zoomout`] returns.
pub struct ZoomOut {
    /// Final functional map, `k_end x k_end`, B to A coefficients.
    pub c_ba: Mat<f64>,
    /// Final map from A to B (length `nA`).
    pub images: Vec<usize>,
    pub iterations: usize,
}

/// ZoomOut from `c0` (`k0 x k0`): alternately the pointwise map of the current functional map
/// and the functional map of that pointwise map in a basis `step` larger, up to `k_end`. With
/// `sample` (vertices of A), the intermediate maps are computed for those vertices only.
pub fn zoomout(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, c0: &Mat<f64>, opts: &ZoomOutOptions, sample: Option<&[usize]>) -> ZoomOut {
    zoomout_with(phi_a, mass_a, phi_b, c0, opts, sample, None, None)
}

/// [`zoomout`] whose final map (every vertex of A) uses `local` (see
/// [`pointwise_from_fmap_with`]); the intermediate maps, on the subsample, keep the exact
/// search (or `opts.transport`), in embeddings joined with `anchors` below its basis size.
#[allow(clippy::too_many_arguments)]
pub fn zoomout_with(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, c0: &Mat<f64>, opts: &ZoomOutOptions, sample: Option<&[usize]>, local: Option<&LocalSearch>, anchors: Option<Anchors<'_>>) -> ZoomOut {
    let (c, iterations) = zoomout_fmap(phi_a, mass_a, phi_b, c0, opts, sample, anchors);
    let images = pointwise_from_fmap_with(phi_a, phi_b, &c, local, opts.transport.as_ref());
    ZoomOut { c_ba: c, images, iterations }
}

/// Bidirectional ZoomOut from `c0` (`k0 x k0`, B to A coefficients): each iteration takes the
/// pointwise maps of the current functional map both ways, A to B from `c_ba` (as
/// [`pointwise_from_fmap`]) and B to A from `c_ba^T` (its inverse for an isometry), fits the
/// functional map of each in a basis `step` larger (`C1`, B to A coefficients, of the map
/// from A to B; `C2`, A to B coefficients, of the map from B to A; both square), and goes on
/// with their mean `(C1 + C2^T) / 2`. A map that
/// piles many vertices of A onto few of B is pulled back by the map the other way, which
/// covers B. With `sample_a` (vertices of A) and `sample_b` (of B), the intermediate maps are
/// computed for those vertices only (least squares over them), otherwise for every vertex
/// (mass-weighted projections with `mass_a`, `mass_b`, for bases orthonormal in them).
/// `opts.transport` (when given) makes every pointwise map one by entropic transport; the
/// final map (every vertex of A, from A to B) uses `local` when given, as [`zoomout_with`].
/// Returns `c_ba` of `k_end x k_end` (at most the columns of `phi_a` and `phi_b`).
#[allow(clippy::too_many_arguments)]
pub fn zoomout_bidirectional(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, mass_b: &[f64], c0: &Mat<f64>, opts: &ZoomOutOptions, sample_a: Option<&[usize]>, sample_b: Option<&[usize]>, local: Option<&LocalSearch>) -> ZoomOut {
    let k_end = opts.k_end.min(phi_a.ncols()).min(phi_b.ncols());
    let mut c = c0.clone();
    let mut k = c.nrows().min(c.ncols());
    let mut iterations = 0;
    let step = opts.step.max(1);
    let t = opts.transport.as_ref();
    let (sub_a, sub_b) = (proper_sample(sample_a, phi_a.nrows()).map(|s| rows_at(phi_a, s)), proper_sample(sample_b, phi_b.nrows()).map(|s| rows_at(phi_b, s)));
    while k < k_end {
        let knext = (k + step).min(k_end);
        let ct = c.transpose().to_owned();
        let (c1, c2) = rayon::join(|| next_fmap(phi_a, sub_a.as_ref(), mass_a, phi_b, &c, knext, t), || next_fmap(phi_b, sub_b.as_ref(), mass_b, phi_a, &ct, knext, t));
        c = Mat::from_fn(knext, knext, |i, j| 0.5 * (c1[(i, j)] + c2[(j, i)]));
        k = knext;
        iterations += 1;
    }
    let images = pointwise_from_fmap_with(phi_a, phi_b, &c, local, t);
    ZoomOut { c_ba: c, images, iterations }
}

/// ZoomOut of every vertex of A from `c0` (`k0 x k0`, B to A coefficients) and its map
/// `images` (A to B, length `nA`), up to `k_end` in steps of `step`, each pointwise map
/// (intermediate and final) by the search of [`Tracker`]: each vertex's image is sought in
/// the balls of [`Rings`] around its image of the step before and, with cells, around the
/// exact image of its cell's seed (no subsample, no transport). About `O(nA ball k + seeds nB
/// k)` a step instead of the exact search's `O(nA nB k)`. Meant for steps from a map that is
/// already right almost everywhere, which move most images only locally (the extension of
/// `correspond`); not the exact nearest neighbours. Returns `c_ba` of `k_end x k_end` (at most
/// the columns of `phi_a` and `phi_b`).
#[allow(clippy::too_many_arguments)]
pub fn zoomout_tracked(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, c0: &Mat<f64>, images: &[usize], k_end: usize, step: usize, tracker: &Tracker<'_>) -> ZoomOut {
    let k_end = k_end.min(phi_a.ncols()).min(phi_b.ncols());
    let mut c = c0.clone();
    let mut k = c.nrows().min(c.ncols());
    // A's embedding row-major (the first k_end functions of each vertex), for the queries.
    let qa: Vec<f64> = (0..phi_a.nrows()).flat_map(|v| (0..k_end).map(move |j| phi_a[(v, j)])).collect();
    let mut images = tracked_pointwise(phi_a, &qa, k_end, phi_b, &c, images, tracker);
    let mut iterations = 0;
    while k < k_end {
        let knext = (k + step.max(1)).min(k_end);
        c = fmap_from_pointwise_par(phi_a, mass_a, phi_b, &images, knext, knext, true);
        images = tracked_pointwise(phi_a, &qa, k_end, phi_b, &c, &images, tracker);
        k = knext;
        iterations += 1;
    }
    ZoomOut { c_ba: c, images, iterations }
}

/// What [`zoomout_tracked`] searches with: the balls on B, and cells of A (`cell_of[v]`: the
/// cell of vertex `v`; `seeds[c]`: the seed of cell `c`), whose seeds' images are found
/// exactly among all of B at each step so that every vertex is also sought near its seed's
/// image (a cell can then move as a whole to where the exact search sends its seed).
pub struct Tracker<'a> {
    pub rings: &'a Rings,
    pub cell_of: &'a [usize],
    pub seeds: &'a [usize],
}

/// The pointwise map of `c_ba` (`ka x kb`, as [`pointwise_from_fmap`]) by the search of
/// [`Tracker`] from `start`; `qa` holds A's embedding row-major, `stride` functions a vertex.
fn tracked_pointwise(phi_a: MatRef<'_, f64>, qa: &[f64], stride: usize, phi_b: MatRef<'_, f64>, c_ba: &Mat<f64>, start: &[usize], tracker: &Tracker<'_>) -> Vec<usize> {
    let (ka, kb) = (c_ba.nrows(), c_ba.ncols());
    // `phi_b C^T` transposed (`ka x nB`): column j is the point of vertex j, contiguous.
    let mut pt = Mat::<f64>::zeros(ka, phi_b.nrows());
    matmul_halves(pt.as_mut(), c_ba.as_ref(), phi_b.subcols(0, kb).transpose(), false);
    let mut points = Vec::with_capacity(ka * phi_b.nrows());
    for j in 0..phi_b.nrows() {
        points.extend_from_slice(pt.col(j).try_as_col_major().expect("a column of an owned matrix is contiguous").as_slice());
    }
    let rows = Mat::from_fn(tracker.seeds.len(), ka, |i, c| phi_a[(tracker.seeds[i], c)]);
    let seed_images = nearest_rows(pt.transpose(), rows.as_ref());
    let also: Vec<usize> = tracker.cell_of.iter().map(|&c| seed_images[c]).collect();
    tracker.rings.nearest_rows_from(&points, ka, qa, stride, start, Some(&also), TRACKED_MOVES)
}

/// Moves of the search of [`tracked_pointwise`] per query.
const TRACKED_MOVES: usize = 8;

/// As [`zoomout`], but the final pointwise map only for the vertices `rows` of A: returns the
/// final functional map and `images[r]` = the vertex of B matched to `rows[r]`.
pub fn zoomout_at(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, c0: &Mat<f64>, opts: &ZoomOutOptions, sample: Option<&[usize]>, rows: &[usize]) -> (Mat<f64>, Vec<usize>) {
    let (c, _) = zoomout_fmap(phi_a, mass_a, phi_b, c0, opts, sample, None);
    let images = pointwise_from_fmap_with(rows_at(phi_a, rows).as_ref(), phi_b, &c, None, opts.transport.as_ref());
    (c, images)
}

/// The functional-map iterations of ZoomOut (with `anchors` joined to the embeddings below
/// their basis size); returns the final map and the iteration count.
fn zoomout_fmap(phi_a: MatRef<'_, f64>, mass_a: &[f64], phi_b: MatRef<'_, f64>, c0: &Mat<f64>, opts: &ZoomOutOptions, sample: Option<&[usize]>, anchors: Option<Anchors<'_>>) -> (Mat<f64>, usize) {
    let k_end = opts.k_end.min(phi_a.ncols()).min(phi_b.ncols());
    let mut c = c0.clone();
    let mut k = c.nrows().min(c.ncols());
    let mut iterations = 0;
    let step = opts.step.max(1);
    let sample = proper_sample(sample, phi_a.nrows());
    let sub_a = sample.map(|s| rows_at(phi_a, s));
    // The anchors' rows of the subsample.
    let sub_anchors = anchors.and_then(|an| sample.map(|s| rows_at(an.a, s)));
    while k < k_end {
        let knext = (k + step).min(k_end);
        let anchored = anchors.filter(|an| k < an.until);
        c = match (&sub_a, anchored, &sub_anchors) {
            (Some(sa), Some(an), Some(ea)) => {
                let images = pointwise_joined(sa.as_ref(), ea.as_ref(), phi_b, an.b, &c, opts.transport.as_ref());
                least_squares_fmap(sa.as_ref(), phi_b, &images, knext, knext).unwrap_or_else(|| {
                    let full = pointwise_from_fmap_with(phi_a, phi_b, &c, None, opts.transport.as_ref());
                    fmap_from_pointwise(phi_a, mass_a, phi_b, &full, knext, knext)
                })
            }
            (None, Some(an), _) => fmap_from_pointwise(phi_a, mass_a, phi_b, &pointwise_joined(phi_a, an.a, phi_b, an.b, &c, opts.transport.as_ref()), knext, knext),
            _ => next_fmap(phi_a, sub_a.as_ref(), mass_a, phi_b, &c, knext, opts.transport.as_ref()),
        };
        k = knext;
        iterations += 1;
    }
    (c, iterations)
}

/// `sample` when it is a proper subsample of `n` vertices (not empty, fewer than `n`, every
/// index below `n`); None (every vertex) otherwise.
fn proper_sample(sample: Option<&[usize]>, n: usize) -> Option<&[usize]> {
    sample.filter(|s| !s.is_empty() && s.len() < n && s.iter().all(|&v| v < n))
}

/// The rows `rows` of `m` (`rows.len() x m.ncols()`).
fn rows_at(m: MatRef<'_, f64>, rows: &[usize]) -> Mat<f64> {
    Mat::from_fn(rows.len(), m.ncols(), |i, j| m[(rows[i], j)])
}

/// One ZoomOut step of the map from the query shape Q to the point shape P: the pointwise map
/// of `c` (`kq x kp`, P to Q coefficients, as [`pointwise_from_fmap_with`] with `transport`)
/// and its functional map in a basis of `knext` on each side. With `sub_q` (the rows of
/// `phi_q` at a subsample of Q), the map of the subsample and a least-squares fit (the mass
/// projection of every vertex's map when the subsample is rank deficient); otherwise the map
/// of every vertex and its mass projection with `mass_q`.
fn next_fmap(phi_q: MatRef<'_, f64>, sub_q: Option<&Mat<f64>>, mass_q: &[f64], phi_p: MatRef<'_, f64>, c: &Mat<f64>, knext: usize, transport: Option<&TransportOptions>) -> Mat<f64> {
    let full = || fmap_from_pointwise(phi_q, mass_q, phi_p, &pointwise_from_fmap_with(phi_q, phi_p, c, None, transport), knext, knext);
    match sub_q {
        Some(sq) => {
            let images = pointwise_from_fmap_with(sq.as_ref(), phi_p, c, None, transport);
            least_squares_fmap(sq.as_ref(), phi_p, &images, knext, knext).unwrap_or_else(full)
        }
        None => full(),
    }
}

/// `C = argmin ||phi_s[:, :ka] C - phi_b[images, :kb]||_F` (`ka x kb`) by the normal equations;
/// None when `phi_s` is rank deficient.
fn least_squares_fmap(phi_s: MatRef<'_, f64>, phi_b: MatRef<'_, f64>, images: &[usize], ka: usize, kb: usize) -> Option<Mat<f64>> {
    use faer::linalg::solvers::Solve;
    let n = phi_s.nrows();
    let pa = phi_s.subcols(0, ka);
    let pb = Mat::from_fn(n, kb, |v, j| phi_b[(images[v], j)]);
    let mut g = Mat::<f64>::zeros(ka, ka);
    matmul(g.as_mut(), Accum::Replace, pa.transpose(), pa, 1.0, Par::Seq);
    let mut r = Mat::<f64>::zeros(ka, kb);
    matmul(r.as_mut(), Accum::Replace, pa.transpose(), pb.as_ref(), 1.0, Par::Seq);
    let llt = g.llt(faer::Side::Lower).ok()?;
    Some(llt.solve(&r))
}

