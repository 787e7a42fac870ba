//! Dense vertex-to-vertex correspondence from sparse matches: a functional map fitted in
//! reduced Laplace-Beltrami bases with the sparse matches as landmarks, its pointwise map,
//! ZoomOut upsampling ([`zoomout`]), the repair of parts sent to their symmetric twins
//! ([`repair`]) and reflection self-maps ([`symmetry`]); last, in space, an as-rigid-as-possible
//! deformation ([`arap`]) and a local rigid snap ([`snap`]).
//!
//! Map direction: everything here maps **A to B**. A [`VertexMap`] from A to B has
//! `images[i]` = the vertex of B (0-based) matched to vertex `i` of A. Functional maps are
//! stored both ways: `c_ba` (`kA x kB`) takes coefficients of a function on B to those of its
//! pull-back on A (the matrix ZoomOut works with); `c_ab = c_ba^T` (`kB x kA`) takes
//! coefficients on A to B (for an area-preserving map, the push-forward; this is the
//! `k_B x k_A` matrix of `fmap.npy`). Bases are the area-normalised eigenfunctions
//! (`phi * sqrt(area)`, orthonormal for `M / area`), so the matrices do not depend on scale.
//!
//! Memory is `O(V k)`: nearest neighbours are found blockwise, never through a `V x V` matrix.

pub mod fmap;
pub mod nn;
mod nn_screen;
pub mod operators;
pub mod local_nn;
pub mod repair;
pub mod seam;
pub mod arap;
pub mod snap;
pub mod symmetry;
pub mod transport;
pub mod zoomout;

use crate::descriptors as desc;
use crate::error::{Error, Result};
use crate::mesh::{cross, dot, sub, Mesh};
use crate::spectral::Eigenpairs;
use faer::Mat;
use std::time::Instant;
pub use zoomout::ZoomOutOptions;

/// A map from the vertices of A to the vertices of B: `images[i]` is the vertex of B matched
/// to vertex `i` of A (0-based, length `nA`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VertexMap {
    pub images: Vec<usize>,
}

/// A shape for the dense stage: its mesh, lumped mass (length `V`) and eigenpairs (as
/// computed, not area-normalised; the normalisation happens here).
pub struct DenseShape<'a> {
    pub mesh: &'a Mesh,
    pub mass: &'a [f64],
    pub pairs: &'a Eigenpairs,
}

/// Options of [`dense_map`]. Each step can be switched off to measure its effect.
#[derive(Clone, Debug)]
pub struct DenseOptions {
    /// Basis size of the initial functional map.
    pub k_fit: usize,
    /// WKS energies whose spacing sets the band width (as pyFM's `n_descr`; 0: no WKS).
    pub wks_count: usize,
    /// Every `wks_stride`-th of those energies is used (pyFM's `subsample_step`).
    pub wks_stride: usize,
    /// Heat kernel map times from each landmark, in units of the area (area-normalised
    /// shapes); empty: no landmark descriptors.
    pub landmark_times: Vec<f64>,
    /// Weight of the landmark descriptors against the WKS ones.
    pub landmark_weight: f64,
    /// Weight of the Laplacian-commutativity term.
    pub mu_lap: f64,
    /// Use the resolvent Laplacian mask (Ren et al. 2019) with term normalisation as pyFM,
    /// instead of the squared eigenvalue differences.
    pub resolvent: bool,
    /// Weight of the orientation-preserving term (commutativity with the orientation
    /// operators of WKS descriptors; Ren et al. 2018). 0: off.
    pub mu_orient: f64,
    /// Weight of the descriptor-commutativity term (multiplication operators). 0: off.
    pub mu_dcomm: f64,
    /// WKS descriptors (evenly chosen among `wks_count`) whose operators enter those terms.
    pub operator_descriptors: usize,
    /// Ask for an orientation-*reversing* map instead (B's orientation operators negated):
    /// the reflected correspondence, or with B = A an intrinsic reflection symmetry.
    pub reversing: bool,
    /// ZoomOut upsampling (None: the pointwise map of the fitted map).
    pub zoomout: Option<ZoomOutOptions>,
    /// Pairs with `nA nB` above this take their maps of every vertex from the neighbourhood
    /// search of [`local_nn`] instead of the exact one ([`nn::nearest_rows`], `O(nA nB k)`);
    /// `usize::MAX`: always exact. The default, 10^9, keeps every pair of the 5k benchmarks
    /// (and up to about 31,600 vertices each) exact.
    pub exact_nn_max: usize,
}

/// Edges of the balls on B of [`DenseSolver::extended_local`].
const TRACKED_HOPS: usize = 3;

/// Edges of the cells of A in [`local_nn::LocalSearch`].
const LOCAL_CELL_EDGES: usize = 3;

impl Default for DenseOptions {
    fn default() -> Self {
        DenseOptions {
            k_fit: 30,
            wks_count: 100,
            wks_stride: 5,
            landmark_times: vec![0.002, 0.01],
            landmark_weight: 1.0,
            mu_lap: 0.01,
            resolvent: true,
            mu_orient: 1.0,
            mu_dcomm: 0.1,
            operator_descriptors: 20,
            reversing: false,
            zoomout: Some(ZoomOutOptions::default()),
            exact_nn_max: 1_000_000_000,
        }
    }
}

/// Result of [`dense_map`].
pub struct DenseMap {
    pub map: VertexMap,
    /// `kA x kB`: coefficients on B to coefficients of the pull-back on A.
    pub c_ba: Mat<f64>,
    /// `kB x kA`: coefficients on A to B (`c_ba^T`).
    pub c_ab: Mat<f64>,
    /// Area-weighted share of A's faces whose image keeps its orientation.
    pub orientation_agreement: f64,
    pub zoomout_iterations: usize,
    /// `(stage, seconds)`.
    pub timings: Vec<(String, f64)>,
}

/// Area-normalised eigenpairs and mass: values times area, vectors times sqrt(area), mass over
/// area.
fn normalized(s: &DenseShape<'_>) -> (Vec<f64>, Mat<f64>, Vec<f64>) {
    let area: f64 = s.mass.iter().sum();
    let e = s.pairs.area_normalized(area);
    (e.values, e.vectors, s.mass.iter().map(|m| m / area).collect())
}

/// The dense stage prepared once for a pair of shapes (normalised bases, WKS descriptors,
/// commutativity operators), then asked for functional maps from any set of landmarks.
pub struct DenseSolver<'a> {
    a: &'a DenseShape<'a>,
    b: &'a DenseShape<'a>,
    opts: DenseOptions,
    k: usize,
    la: Vec<f64>,
    lb: Vec<f64>,
    pa: Mat<f64>,
    pb: Mat<f64>,
    ma: Vec<f64>,
    mb: Vec<f64>,
    /// Unit-norm WKS coefficient columns (length k) on A and B.
    wks: Vec<(Vec<f64>, Vec<f64>)>,
    /// The last Euclidean farthest-point subsample of A that ZoomOut asked for (its count and
    /// vertices): every ZoomOut of a pair uses the same one.
    subsample_cache: std::sync::Mutex<Option<(usize, std::sync::Arc<Vec<usize>>)>>,
    /// The same for B (the bidirectional ZoomOut's subsample of B).
    subsample_cache_b: std::sync::Mutex<Option<(usize, std::sync::Arc<Vec<usize>>)>>,
    /// Hessians of the orientation and descriptor-commutativity terms (unweighted), with
    /// their normalising sums (`k (|op_a|^2 + |op_b|^2)`, minus `2 tr tr` for the latter).
    h_orient: Option<(Mat<f64>, f64)>,
    h_dcomm: Option<(Mat<f64>, f64)>,
    /// The orientation operators `(O_A, O_B)` (`k x k`; `O_B` negated when `reversing`).
    orient_ops: Vec<(Mat<f64>, Mat<f64>)>,
    /// The neighbourhood search for pairs above `DenseOptions::exact_nn_max` (built on
    /// first use).
    local: std::sync::OnceLock<Option<local_nn::LocalSearch>>,
    /// The balls on B and the cells of A (each vertex's cell, the seeds) of
    /// [`DenseSolver::extended_local`] (built on first use).
    rings: std::sync::OnceLock<(local_nn::Rings, Vec<usize>, Vec<usize>)>,
    /// Seconds spent in `new`.
    pub setup_seconds: f64,
}

impl<'a> DenseSolver<'a> {
    /// The quick ZoomOut of the screening and of a repair from a landmark fit: to 50
    /// functions (at most the final basis) in steps of 5, on the final ZoomOut's subsample.
    pub fn quick_zoomout(&self) -> ZoomOutOptions {
        let d = &self.opts;
        ZoomOutOptions { k_end: 50.min(d.zoomout.as_ref().map_or(d.k_fit, |z| z.k_end)), step: 5, subsample: d.zoomout.as_ref().map_or(0, |z| z.subsample), transport: None }
    }

    /// The source shape A and the target shape B.
    pub fn shapes(&self) -> (&DenseShape<'a>, &DenseShape<'a>) {
        (self.a, self.b)
    }

    /// The solver's basis sizes on A and on B (the columns of its area-normalised bases).
    pub fn basis_sizes(&self) -> (usize, usize) {
        (self.pa.ncols(), self.pb.ncols())
    }

    pub fn new(a: &'a DenseShape<'a>, b: &'a DenseShape<'a>, opts: &DenseOptions) -> Result<DenseSolver<'a>> {
        let t = Instant::now();
        let (na, nb) = (a.mesh.num_vertices(), b.mesh.num_vertices());
        if a.mass.len() != na || b.mass.len() != nb || a.pairs.vectors.nrows() != na || b.pairs.vectors.nrows() != nb {
            return Err(Error::InvalidArgument("dense map: mass or eigenvectors do not match the meshes".into()));
        }
        let kmax = a.pairs.values.len().min(b.pairs.values.len());
        let k = opts.k_fit.min(kmax);
        if k < 2 {
            return Err(Error::InvalidArgument(format!("dense map needs at least 2 eigenpairs per shape, have {kmax}")));
        }
        let (la, pa, ma) = normalized(a);
        let (lb, pb, mb) = normalized(b);
        let mut wks = Vec::new();
        let mut ops: Vec<(bool, Mat<f64>, Mat<f64>)> = Vec::new();
        if opts.wks_count > 0 {
            let (e, sigma) = desc::default_wks_energies(&la, opts.wks_count)?;
            let e: Vec<f64> = e.into_iter().step_by(opts.wks_stride.max(1)).collect();
            let ea = Eigenpairs { values: la.clone(), vectors: pa.clone() };
            let eb = Eigenpairs { values: lb.clone(), vectors: pb.clone() };
            let fa = desc::wks(&ea, &e, sigma, true)?;
            let fb = desc::wks(&eb, &e, sigma, true)?;
            let proj = |f: &Mat<f64>, p: &Mat<f64>, m: &[f64], c: usize| -> Vec<f64> {
                (0..k).map(|i| (0..p.nrows()).map(|v| p[(v, i)] * m[v] * f[(v, c)]).sum()).collect()
            };
            for c in 0..fa.ncols() {
                let (ca, cb) = (proj(&fa, &pa, &ma, c), proj(&fb, &pb, &mb, c));
                let n = ca.iter().map(|x| x * x).sum::<f64>().sqrt();
                if n > 0.0 {
                    wks.push((ca.iter().map(|x| x / n).collect(), cb.iter().map(|x| x / n).collect()));
                }
            }
            let nops = opts.operator_descriptors.min(fa.ncols());
            if nops > 0 && (opts.mu_orient > 0.0 || opts.mu_dcomm > 0.0) {
                let (sa, sb) = (pa.subcols(0, k), pb.subcols(0, k));
                let (fba, fbb) = (operators::FaceBasis::new(a.mesh, sa), operators::FaceBasis::new(b.mesh, sb));
                use rayon::prelude::*;
                let per: Vec<Vec<(bool, Mat<f64>, Mat<f64>)>> = (0..nops).into_par_iter().map(|o| {
                    let mut ops = Vec::new();
                    let c = if nops == 1 { fa.ncols() / 2 } else { o * (fa.ncols() - 1) / (nops - 1) };
                    let (va, vb): (Vec<f64>, Vec<f64>) = ((0..na).map(|v| fa[(v, c)]).collect(), (0..nb).map(|v| fb[(v, c)]).collect());
                    // Unit M-norm descriptors, as in the fit.
                    let (na2, nb2) = (
                        (0..na).map(|v| ma[v] * va[v] * va[v]).sum::<f64>().sqrt().max(1e-300),
                        (0..nb).map(|v| mb[v] * vb[v] * vb[v]).sum::<f64>().sqrt().max(1e-300),
                    );
                    let va: Vec<f64> = va.iter().map(|x| x / na2).collect();
                    let vb: Vec<f64> = vb.iter().map(|x| x / nb2).collect();
                    if opts.mu_orient > 0.0 {
                        let mut ob = fbb.orientation_operator(b.mesh, sb, &vb);
                        if opts.reversing {
                            ob = -ob;
                        }
                        ops.push((true, fba.orientation_operator(a.mesh, sa, &va), ob));
                    }
                    if opts.mu_dcomm > 0.0 {
                        ops.push((false, operators::multiplication_operator(sa, &ma, &va), operators::multiplication_operator(sb, &mb, &vb)));
                    }
                    ops
                }).collect();
                ops = per.into_iter().flatten().collect();
            }
        }
        let hess = |orient: bool| -> Result<Option<(Mat<f64>, f64)>> {
            let sel: Vec<(&Mat<f64>, &Mat<f64>)> = ops.iter().filter(|o: &&(bool, Mat<f64>, Mat<f64>)| o.0 == orient).map(|o| (&o.1, &o.2)).collect();
            if sel.is_empty() {
                return Ok(None);
            }
            let kf = k as f64;
            let t: f64 = sel
                .iter()
                .map(|(a, b)| {
                    let fro = kf * (a.norm_l2().powi(2) + b.norm_l2().powi(2));
                    let tr = (0..k).map(|i| a[(i, i)]).sum::<f64>() * (0..k).map(|i| b[(i, i)]).sum::<f64>();
                    if orient { fro } else { fro - 2.0 * tr }
                })
                .sum();
            Ok(Some((fmap::operator_hessian(k, k, &sel)?, t)))
        };
        let (h_orient, h_dcomm) = rayon::join(|| hess(true), || hess(false));
        let (h_orient, h_dcomm) = (h_orient?, h_dcomm?);
        let orient_ops = ops.into_iter().filter(|o| o.0).map(|o| (o.1, o.2)).collect();
        Ok(DenseSolver { a, b, opts: opts.clone(), k, la, lb, pa, pb, ma, mb, wks, subsample_cache: Default::default(), subsample_cache_b: Default::default(), h_orient, h_dcomm, orient_ops, local: Default::default(), rings: Default::default(), setup_seconds: t.elapsed().as_secs_f64() })
    }

    /// The initial functional map (`k_fit x k_fit`, B to A coefficients) from `landmarks`
    /// `(vertex of A, vertex of B)` plus the landmark-free terms.
    pub fn fit(&self, landmarks: &[(usize, usize)]) -> Result<Mat<f64>> {
        self.fit_weighted(landmarks, self.opts.mu_orient)
    }

    /// As [`DenseSolver::fit`] without the orientation term: the map that the descriptors and
    /// landmarks alone ask for, direct or reflected (for [`DenseSolver::orientation_score`]).
    pub fn fit_unoriented(&self, landmarks: &[(usize, usize)]) -> Result<Mat<f64>> {
        self.fit_weighted(landmarks, 0.0)
    }

    /// As [`DenseSolver::fit`] with the landmarks' heat kernel maps at `times` instead of the
    /// options' (units of A's and B's area, as [`DenseOptions::landmark_times`]).
    pub fn fit_at_times(&self, landmarks: &[(usize, usize)], times: &[f64]) -> Result<Mat<f64>> {
        self.fit_weighted_at(landmarks, self.opts.mu_orient, times)
    }

    /// How a functional map `c_ba` (`kA x kB`, B to A; its leading `k_fit x k_fit` block is
    /// used) treats the orientation operators `O` of the WKS descriptors:
    /// `s = sum <C O_B, O_A C>_F / sum (|C O_B|^2 + |O_A C|^2) / 2`, in `[-1, 1]`. A direct
    /// (orientation-preserving) map commutes with them (`s` near 1), a reflection
    /// anti-commutes (`s` near -1). None when the solver has no orientation operators
    /// (`mu_orient = 0` or no WKS).
    pub fn orientation_score(&self, c_ba: &Mat<f64>) -> Option<f64> {
        let k = self.k.min(c_ba.nrows()).min(c_ba.ncols());
        if self.orient_ops.is_empty() || k < 2 {
            return None;
        }
        let c = c_ba.submatrix(0, 0, k, k).to_owned();
        let (mut cross_sum, mut norm_sum) = (0.0, 0.0);
        for (oa, ob) in &self.orient_ops {
            let (oa, ob) = (oa.submatrix(0, 0, k, k), ob.submatrix(0, 0, k, k));
            let left = &c * ob;
            let right = oa * &c;
            for j in 0..k {
                for i in 0..k {
                    cross_sum += left[(i, j)] * right[(i, j)];
                    norm_sum += 0.5 * (left[(i, j)].powi(2) + right[(i, j)].powi(2));
                }
            }
        }
        (norm_sum > 0.0).then(|| cross_sum / norm_sum)
    }

    fn fit_weighted(&self, landmarks: &[(usize, usize)], mu_orient: f64) -> Result<Mat<f64>> {
        self.fit_weighted_at(landmarks, mu_orient, &self.opts.landmark_times)
    }

    fn fit_weighted_at(&self, landmarks: &[(usize, usize)], mu_orient: f64, times: &[f64]) -> Result<Mat<f64>> {
        let (na, nb, k) = (self.pa.nrows(), self.pb.nrows(), self.k);
        if let Some(&(i, j)) = landmarks.iter().find(|&&(i, j)| i >= na || j >= nb) {
            return Err(Error::InvalidArgument(format!("landmark ({i}, {j}) out of range ({na} and {nb} vertices)")));
        }
        let mut cols: Vec<(Vec<f64>, Vec<f64>)> = self.wks.clone();
        for &t in times {
            for &(i, j) in landmarks {
                // Coefficients of the heat kernel h_t(x, .) are exp(-lambda t) phi(x).
                let ca: Vec<f64> = (0..k).map(|c| (-self.la[c] * t).exp() * self.pa[(i, c)]).collect();
                let cb: Vec<f64> = (0..k).map(|c| (-self.lb[c] * t).exp() * self.pb[(j, c)]).collect();
                let n = ca.iter().map(|x| x * x).sum::<f64>().sqrt();
                if n > 0.0 {
                    let w = self.opts.landmark_weight / n;
                    cols.push((ca.iter().map(|x| w * x).collect(), cb.iter().map(|x| w * x).collect()));
                }
            }
        }
        if cols.is_empty() {
            return Err(Error::InvalidArgument("dense map: no descriptors (no WKS and no landmarks)".into()));
        }
        let d = cols.len();
        let da = Mat::from_fn(k, d, |i, c| cols[c].0[i]);
        let db = Mat::from_fn(k, d, |i, c| cols[c].1[i]);
        let o = &self.opts;
        if (self.h_orient.is_none() || mu_orient == 0.0) && self.h_dcomm.is_none() && !o.resolvent {
            return fmap::fit_fmap(&da, &db, &self.la[..k], &self.lb[..k], o.mu_lap);
        }
        // Term normalisers as pyFM's `canonical_taus`: each term is scaled to be comparable
        // at its typical size, so that the weights are ratios.
        let p_eff = (0.5 * (fmap::effective_count(&da) + fmap::effective_count(&db))).max(1e-12);
        let kf = k as f64;
        let tau_d = (kf * (1..k).flat_map(|r| (0..d).map(move |c| (r, c))).map(|(r, c)| da[(r, c)].powi(2)).sum::<f64>() / kf / p_eff).max(1e-300);
        let mask = if o.resolvent {
            fmap::resolvent_mask(&self.la[..k], &self.lb[..k], 0.5)
        } else {
            let m: Vec<f64> = (0..k * k).map(|x| (self.la[x / k] - self.lb[x % k]).powi(2)).collect();
            let n = m.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
            m.into_iter().map(|x| x / n).collect()
        };
        let tau_l = (kf * mask.iter().sum::<f64>() / (kf * kf)).max(1e-300);
        let mask: Vec<f64> = mask.into_iter().map(|x| o.mu_lap * x / tau_l).collect();
        let mut hs: Vec<(f64, &Mat<f64>)> = Vec::new();
        for (h, w) in [(self.h_orient.as_ref(), mu_orient), (self.h_dcomm.as_ref(), o.mu_dcomm)] {
            if let Some((h, t)) = h.filter(|_| w > 0.0) {
                let tau = (t * kf / (kf * kf) / p_eff).max(1e-300);
                hs.push((w / tau, h));
            }
        }
        fmap::fit_fmap_with_operators(&da, &db, 1.0 / tau_d, &mask, &hs)
    }

    /// The neighbourhood search of [`local_nn`] when `nA nB` is above
    /// [`DenseOptions::exact_nn_max`] (None: maps of every vertex use the exact search).
    pub fn local_search(&self) -> Option<&local_nn::LocalSearch> {
        let (na, nb) = (self.a.mesh.num_vertices(), self.b.mesh.num_vertices());
        self.local
            .get_or_init(|| (na.saturating_mul(nb) > self.opts.exact_nn_max).then(|| local_nn::LocalSearch::new(self.a.mesh, self.b.mesh, LOCAL_CELL_EDGES)))
            .as_ref()
    }

    /// The map from A to B that `c_ba` encodes (see [`zoomout::pointwise_from_fmap`]).
    pub fn pointwise(&self, c_ba: &Mat<f64>) -> Vec<usize> {
        zoomout::pointwise_from_fmap_with(self.pa.as_ref(), self.pb.as_ref(), c_ba, self.local_search(), None)
    }

    /// ZoomOut from `c0` with `z`.
    pub fn zoomout(&self, c0: &Mat<f64>, z: &ZoomOutOptions) -> zoomout::ZoomOut {
        self.zoomout_anchored(c0, z, None)
    }

    /// [`DenseSolver::zoomout`] with `anchors` joined to the embeddings of its intermediate
    /// maps (see [`zoomout::Anchors`]).
    fn zoomout_anchored(&self, c0: &Mat<f64>, z: &ZoomOutOptions, anchors: Option<zoomout::Anchors<'_>>) -> zoomout::ZoomOut {
        let sample = self.cached_subsample(z.subsample);
        zoomout::zoomout_with(self.pa.as_ref(), &self.ma, self.pb.as_ref(), c0, z, sample.as_ref().map(|s| s.as_slice()), self.local_search(), anchors)
    }

    /// ZoomOut from `c0` with `z`, the final pointwise map only at the vertices `rows` of A
    /// (see [`zoomout::zoomout_at`]); `subsample` is the Euclidean farthest-point subsample of
    /// A that estimates the intermediate maps ([`DenseSolver::subsample`]).
    pub fn zoomout_at(&self, c0: &Mat<f64>, z: &ZoomOutOptions, subsample: Option<&[usize]>, rows: &[usize]) -> (Mat<f64>, Vec<usize>) {
        zoomout::zoomout_at(self.pa.as_ref(), &self.ma, self.pb.as_ref(), c0, z, subsample, rows)
    }

    /// The `count` farthest vertices of A in space (None when `count` is 0 or not below the
    /// vertex count): ZoomOut's subsample.
    pub fn subsample(&self, count: usize) -> Option<Vec<usize>> {
        self.cached_subsample(count).map(|s| s.to_vec())
    }

    /// [`DenseSolver::subsample`], computed once per count in a row.
    fn cached_subsample(&self, count: usize) -> Option<std::sync::Arc<Vec<usize>>> {
        Self::cached_fps(&self.subsample_cache, self.a.mesh, count)
    }

    /// The `count` farthest vertices of `mesh` in space through `cache` (None when `count` is
    /// 0 or not below the vertex count).
    fn cached_fps(cache: &std::sync::Mutex<Option<(usize, std::sync::Arc<Vec<usize>>)>>, mesh: &Mesh, count: usize) -> Option<std::sync::Arc<Vec<usize>>> {
        if count == 0 || count >= mesh.num_vertices() {
            return None;
        }
        let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
        match cache.as_ref() {
            Some((c, s)) if *c == count => Some(s.clone()),
            _ => {
                let s = std::sync::Arc::new(euclidean_fps(&mesh.positions, count));
                *cache = Some((count, s.clone()));
                Some(s)
            }
        }
    }

    /// The whole dense stage from `landmarks`: fit, then ZoomOut (if enabled).
    pub fn dense_map(&self, landmarks: &[(usize, usize)]) -> Result<DenseMap> {
        let t = Instant::now();
        let c0 = self.fit(landmarks)?;
        let fit = t.elapsed().as_secs_f64();
        let mut d = self.dense_map_from(c0);
        d.timings.insert(0, ("fmap_fit".to_string(), fit));
        Ok(d)
    }

    /// ZoomOut (if enabled) from the functional map `c0` (B to A coefficients, any size up to
    /// the basis), e.g. one that a quick ZoomOut already upsampled.
    pub fn dense_map_from(&self, c0: Mat<f64>) -> DenseMap {
        self.dense_map_from_zoomout(c0, self.opts.zoomout.as_ref(), None)
    }

    /// ZoomOut from `c0` (`k0 x k0`, B to A coefficients) with `z`, in the bases of `pairs_a`
    /// and `pairs_b` (eigenpairs of A and B whose leading ones are the solver's, so that `c0`
    /// means the same there; typically more of them, area-normalised here as the solver's):
    /// intermediate maps on the solver's farthest-point subsample of `z.subsample` vertices,
    /// the final one with its neighbourhood search when it has one. Returns the map of every
    /// vertex of A and `c_ba` of `z.k_end x z.k_end` (at most the eigenpairs given).
    pub fn extended(&self, c0: &Mat<f64>, pairs_a: &Eigenpairs, pairs_b: &Eigenpairs, z: &ZoomOutOptions) -> DenseMap {
        let t = Instant::now();
        let (ea, eb) = (pairs_a.area_normalized(self.a.mass.iter().sum()), pairs_b.area_normalized(self.b.mass.iter().sum()));
        let sample = self.cached_subsample(z.subsample);
        let r = zoomout::zoomout_with(ea.vectors.as_ref(), &self.ma, eb.vectors.as_ref(), c0, z, sample.as_ref().map(|s| s.as_slice()), self.local_search(), None);
        self.dense_map_of(r.c_ba, r.images, r.iterations, t.elapsed().as_secs_f64())
    }

    /// As [`DenseSolver::extended`] for every vertex of A (no subsample), from `c0` and its
    /// map `images` (A to B) up to `k_end` in steps of `step`, with every pointwise map sought
    /// near the images of the step before and near the exact images of the seeds of A's cells
    /// ([`zoomout::zoomout_tracked`]: balls of [`TRACKED_HOPS`] edges on B, cells of
    /// [`LOCAL_CELL_EDGES`] edges on A) instead of among all of B.
    #[allow(clippy::too_many_arguments)]
    pub fn extended_local(&self, c0: &Mat<f64>, images: &[usize], pairs_a: &Eigenpairs, pairs_b: &Eigenpairs, k_end: usize, step: usize) -> DenseMap {
        let t = Instant::now();
        let (ea, eb) = (pairs_a.area_normalized(self.a.mass.iter().sum()), pairs_b.area_normalized(self.b.mass.iter().sum()));
        let (rings, cell_of, seeds) = self.rings.get_or_init(|| {
            let (seeds, cells) = local_nn::cells_of(self.a.mesh, LOCAL_CELL_EDGES);
            let mut cell_of = vec![0; self.a.mesh.num_vertices()];
            for (c, cell) in cells.iter().enumerate() {
                for &v in cell {
                    cell_of[v] = c;
                }
            }
            (local_nn::Rings::new(self.b.mesh, TRACKED_HOPS), cell_of, seeds)
        });
        let tracker = zoomout::Tracker { rings, cell_of, seeds };
        let r = zoomout::zoomout_tracked(ea.vectors.as_ref(), &self.ma, eb.vectors.as_ref(), c0, images, k_end, step, &tracker);
        self.dense_map_of(r.c_ba, r.images, r.iterations, t.elapsed().as_secs_f64())
    }

    /// [`zoomout::zoomout_bidirectional`] from `c0` with `z`: intermediate maps on `z.subsample`
    /// farthest vertices (in space) of each shape, the final map of every vertex of A with the
    /// solver's neighbourhood search when it has one.
    pub fn dense_map_bidirectional(&self, c0: Mat<f64>, z: &ZoomOutOptions) -> DenseMap {
        let t = Instant::now();
        let (sa, sb) = (self.cached_subsample(z.subsample), Self::cached_fps(&self.subsample_cache_b, self.b.mesh, z.subsample));
        let r = zoomout::zoomout_bidirectional(self.pa.as_ref(), &self.ma, self.pb.as_ref(), &self.mb, &c0, z, sa.as_ref().map(|s| s.as_slice()), sb.as_ref().map(|s| s.as_slice()), self.local_search());
        self.dense_map_of(r.c_ba, r.images, r.iterations, t.elapsed().as_secs_f64())
    }

    /// [`DenseSolver::dense_map_from`] with the ZoomOut options `z` instead of the solver's.
    pub fn dense_map_from_with(&self, c0: Mat<f64>, z: &ZoomOutOptions) -> DenseMap {
        self.dense_map_from_zoomout(c0, Some(z), None)
    }

    /// ZoomOut (with `anchors`, when given) or the pointwise map of `c0` (without ZoomOut),
    /// its orientation agreement and timing.
    fn dense_map_from_zoomout(&self, c0: Mat<f64>, zoomout: Option<&ZoomOutOptions>, anchors: Option<zoomout::Anchors<'_>>) -> DenseMap {
        let t = Instant::now();
        let (c_ba, images, iterations) = match zoomout {
            Some(z) => {
                let r = self.zoomout_anchored(&c0, z, anchors);
                (r.c_ba, r.images, r.iterations)
            }
            None => {
                let images = self.pointwise(&c0);
                (c0, images, 0)
            }
        };
        self.dense_map_of(c_ba, images, iterations, t.elapsed().as_secs_f64())
    }

    /// One re-projection of a snapped map `images` (A to B; the whole pipeline's step 12, see
    /// `correspond::CorrespondOptions::snap_reprojections`): its functional map in the solver's
    /// bases ([`DenseSolver::pullback_fmap`], `k x k` with `k` the smaller basis), that map's
    /// pointwise map ([`DenseSolver::pointwise`]), snapped again with `opts`. None when
    /// `images` is not a map of A's vertices into B's; errors as [`snap::snap`].
    pub fn reproject_snapped(&self, images: &[usize], opts: &snap::SnapOptions) -> Result<Option<Vec<usize>>> {
        let Some(map) = self.reproject(images) else { return Ok(None) };
        Ok(Some(snap::snap(self.a.mesh, self.b.mesh, &map, opts)?.images))
    }

    /// The re-projection of a map `images` (A to B) without the snap: its functional map in
    /// the solver's bases ([`DenseSolver::pullback_fmap`], `k x k` with `k` the smaller
    /// basis) and that map's pointwise map ([`DenseSolver::pointwise`]; A to B, length `nA`).
    /// None when `images` is not a map of A's vertices into B's.
    pub fn reproject(&self, images: &[usize]) -> Option<Vec<usize>> {
        let k = self.pa.ncols().min(self.pb.ncols());
        let c = self.pullback_fmap(images, k, k)?;
        Some(self.pointwise(&c))
    }

    /// The functional map (`ka x kb`, B to A coefficients) of the pull-back by `images` (A to
    /// B) in the solver's area-normalised bases: the M-weighted projection
    /// `phi_a[:, :ka]^T (M_a / area) phi_b[images, :kb]`. None when `ka` or `kb` exceeds the
    /// solver's basis, or `images` is not a map of A's vertices into B's.
    pub fn pullback_fmap(&self, images: &[usize], ka: usize, kb: usize) -> Option<Mat<f64>> {
        let ok = ka <= self.pa.ncols() && kb <= self.pb.ncols() && images.len() == self.pa.nrows() && images.iter().all(|&j| j < self.pb.nrows());
        if !ok {
            return None;
        }
        // [`zoomout::fmap_from_pointwise`] in blocks of rows, accumulated in place, so that no
        // `nA x k` copy is made. (Summing that function's per-block results instead rounds
        // differently: fmap.npy changed in its last bits on cat4 -> cat7, so it is not reused.)
        let block = 4096;
        let n = images.len();
        let mut c = Mat::<f64>::zeros(ka, kb);
        for lo in (0..n).step_by(block) {
            let hi = (lo + block).min(n);
            let wa = Mat::from_fn(hi - lo, ka, |r, i| self.pa[(lo + r, i)] * self.ma[lo + r]);
            let pb = Mat::from_fn(hi - lo, kb, |r, j| self.pb[(images[lo + r], j)]);
            faer::linalg::matmul::matmul(c.as_mut(), faer::Accum::Add, wa.transpose(), pb.as_ref(), 1.0, faer::Par::Seq);
        }
        Some(c)
    }

    /// The dense map of `images` (A to B) and `c_ba` after `iterations` ZoomOut steps that
    /// took `seconds`: with its orientation agreement and `c_ab = c_ba^T`.
    fn dense_map_of(&self, c_ba: Mat<f64>, images: Vec<usize>, iterations: usize, seconds: f64) -> DenseMap {
        let orientation_agreement = orientation_agreement(self.a.mesh, self.b.mesh, &images);
        let c_ab = c_ba.transpose().to_owned();
        DenseMap { map: VertexMap { images }, c_ba, c_ab, orientation_agreement, zoomout_iterations: iterations, timings: vec![("zoomout".to_string(), seconds)] }
    }
}

/// Dense map from A to B from sparse `landmarks` `(vertex of A, vertex of B)` (one-shot
/// [`DenseSolver`]).
pub fn dense_map(a: &DenseShape<'_>, b: &DenseShape<'_>, landmarks: &[(usize, usize)], opts: &DenseOptions) -> Result<DenseMap> {
    DenseSolver::new(a, b, opts)?.dense_map(landmarks)
}

/// Area-weighted share of the faces of A whose image triangle on B (through `images`, A to B)
/// turns the same way as B's surface there (its normal against B's vertex normals); faces
/// whose image is degenerate are left out. 1 for an orientation-preserving map, 0 for a
/// reflection; 0.5 when nothing can be told.
pub fn orientation_agreement(a: &Mesh, b: &Mesh, images: &[usize]) -> f64 {
    let (mut agree, mut total) = (0.0, 0.0);
    for (f, s) in face_orientation(a, b, images).into_iter().enumerate() {
        if let Some(s) = s {
            let w = a.face_area(f);
            total += w;
            if s {
                agree += w;
            }
        }
    }
    if total > 0.0 { agree / total } else { 0.5 }
}

/// For each face of A, whether its image triangle on B (through `images`, A to B) turns the
/// same way as B's surface there; None where the image is degenerate (length `F_A`).
pub fn face_orientation(a: &Mesh, b: &Mesh, images: &[usize]) -> Vec<Option<bool>> {
    let nb = b.vertex_normals();
    a.faces
        .iter()
        .map(|t| {
            let [x, y, z] = [images[t[0]], images[t[1]], images[t[2]]];
            if x == y || y == z || x == z {
                return None;
            }
            let c = cross(sub(b.positions[y], b.positions[x]), sub(b.positions[z], b.positions[x]));
            let n = [0, 1, 2].map(|k| nb[x][k] + nb[y][k] + nb[z][k]);
            Some(dot(c, n) > 0.0)
        })
        .collect()
}

/// `count` vertices by farthest point sampling in space (Euclidean), from vertex 0;
/// deterministic.
pub fn euclidean_fps(positions: &[[f64; 3]], count: usize) -> Vec<usize> {
    let n = positions.len();
    let mut best = vec![f64::INFINITY; n];
    let mut out = Vec::with_capacity(count.min(n));
    let mut cur = 0;
    for _ in 0..count.min(n) {
        out.push(cur);
        let mut far = (-1.0, cur);
        for v in 0..n {
            let d: f64 = (0..3).map(|c| (positions[cur][c] - positions[v][c]).powi(2)).sum();
            if d < best[v] {
                best[v] = d;
            }
            if best[v] > far.0 {
                far = (best[v], v);
            }
        }
        cur = far.1;
    }
    out
}
