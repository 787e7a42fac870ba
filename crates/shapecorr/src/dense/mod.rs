//! Dense vertex-to-vertex correspondence from sparse matches: a functional map fitted in
//! reduced Laplace-Beltrami bases with the sparse matches as landmarks, its pointwise map, and
//! ZoomOut upsampling.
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
    /// WKS descriptors in the fit (0: none).
    pub wks_count: usize,
    /// Heat kernel map times from each landmark, in units of the area (area-normalised
    /// shapes); empty: no landmark descriptors.
    pub landmark_times: Vec<f64>,
    /// Weight of the landmark descriptors against the WKS ones.
    pub landmark_weight: f64,
    /// Weight of the Laplacian-commutativity term.
    pub mu_lap: f64,
    /// ZoomOut upsampling (None: the pointwise map of the fitted map).
    pub zoomout: Option<ZoomOutOptions>,
}

impl Default for DenseOptions {
    fn default() -> Self {
        DenseOptions {
            k_fit: 30,
            wks_count: 32,
            landmark_times: vec![0.002, 0.01],
            landmark_weight: 1.0,
            mu_lap: 0.1,
            zoomout: Some(ZoomOutOptions::default()),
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
    let r = area.sqrt();
    (
        s.pairs.values.iter().map(|l| l * area).collect(),
        Mat::from_fn(s.pairs.vectors.nrows(), s.pairs.vectors.ncols(), |i, j| s.pairs.vectors[(i, j)] * r),
        s.mass.iter().map(|m| m / area).collect(),
    )
}

/// Dense map from A to B from sparse `landmarks` `(vertex of A, vertex of B)`.
pub fn dense_map(a: &DenseShape<'_>, b: &DenseShape<'_>, landmarks: &[(usize, usize)], opts: &DenseOptions) -> Result<DenseMap> {
    let (na, nb) = (a.mesh.num_vertices(), b.mesh.num_vertices());
    if a.mass.len() != na || b.mass.len() != nb || a.pairs.vectors.nrows() != na || b.pairs.vectors.nrows() != nb {
        return Err(Error::InvalidArgument("dense_map: mass or eigenvectors do not match the meshes".into()));
    }
    if let Some(&(i, j)) = landmarks.iter().find(|&&(i, j)| i >= na || j >= nb) {
        return Err(Error::InvalidArgument(format!("landmark ({i}, {j}) out of range ({na} and {nb} vertices)")));
    }
    let kmax = a.pairs.values.len().min(b.pairs.values.len());
    let k = opts.k_fit.min(kmax);
    if k < 2 {
        return Err(Error::InvalidArgument(format!("dense_map needs at least 2 eigenpairs per shape, have {kmax}")));
    }
    let mut timings = Vec::new();
    let t = Instant::now();
    let (la, pa, ma) = normalized(a);
    let (lb, pb, mb) = normalized(b);
    // Descriptor coefficients (k x d) on each shape.
    let mut cols_a: Vec<Vec<f64>> = Vec::new();
    let mut cols_b: Vec<Vec<f64>> = Vec::new();
    let mut push = |ca: Vec<f64>, cb: Vec<f64>, w: f64| {
        let n = ca.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 0.0 {
            cols_a.push(ca.iter().map(|x| w * x / n).collect());
            cols_b.push(cb.iter().map(|x| w * x / n).collect());
        }
    };
    if opts.wks_count > 0 {
        let (e, sigma) = desc::default_wks_energies(&la, opts.wks_count)?;
        let ea = Eigenpairs { values: la.clone(), vectors: pa.clone() };
        let eb = Eigenpairs { values: lb.clone(), vectors: pb.clone() };
        let fa = desc::wks(&ea, &e, sigma, true)?;
        let fb = desc::wks(&eb, &e, sigma, true)?;
        let proj = |f: &Mat<f64>, p: &Mat<f64>, m: &[f64], c: usize| -> Vec<f64> {
            (0..k).map(|i| (0..p.nrows()).map(|v| p[(v, i)] * m[v] * f[(v, c)]).sum()).collect()
        };
        for c in 0..fa.ncols() {
            push(proj(&fa, &pa, &ma, c), proj(&fb, &pb, &mb, c), 1.0);
        }
    }
    for &t in &opts.landmark_times {
        for &(i, j) in landmarks {
            // Coefficients of the heat kernel h_t(x, .) are exp(-lambda t) phi(x).
            let ca = (0..k).map(|c| (-la[c] * t).exp() * pa[(i, c)]).collect();
            let cb = (0..k).map(|c| (-lb[c] * t).exp() * pb[(j, c)]).collect();
            push(ca, cb, opts.landmark_weight);
        }
    }
    if cols_a.is_empty() {
        return Err(Error::InvalidArgument("dense_map: no descriptors (no WKS and no landmarks)".into()));
    }
    let d = cols_a.len();
    let da = Mat::from_fn(k, d, |i, c| cols_a[c][i]);
    let db = Mat::from_fn(k, d, |i, c| cols_b[c][i]);
    let c0 = fmap::fit_fmap(&da, &db, &la[..k], &lb[..k], opts.mu_lap)?;
    timings.push(("fmap_fit".to_string(), t.elapsed().as_secs_f64()));
    let t = Instant::now();
    let (c_ba, images, iterations) = match &opts.zoomout {
        Some(z) => {
            let r = zoomout::zoomout(pa.as_ref(), &ma, pb.as_ref(), &c0, z);
            (r.c_ba, r.images, r.iterations)
        }
        None => {
            let images = zoomout::pointwise_from_fmap(pa.as_ref(), pb.as_ref(), &c0);
            (c0, images, 0)
        }
    };
    timings.push(("zoomout".to_string(), t.elapsed().as_secs_f64()));
    let orientation_agreement = orientation_agreement(a.mesh, b.mesh, &images);
    let c_ab = c_ba.transpose().to_owned();
    Ok(DenseMap { map: VertexMap { images }, c_ba, c_ab, orientation_agreement, zoomout_iterations: iterations, timings })
}

/// Area-weighted share of the faces of A whose image triangle on B (through `images`, A to B)
/// turns the same way as B's surface there (its normal against B's vertex normals); faces
/// whose image is degenerate are left out. 1 for an orientation-preserving map, 0 for a
/// reflection; 0.5 when nothing can be told.
pub fn orientation_agreement(a: &Mesh, b: &Mesh, images: &[usize]) -> f64 {
    let mut nb = vec![[0.0; 3]; b.num_vertices()];
    for t in &b.faces {
        let c = cross(sub(b.positions[t[1]], b.positions[t[0]]), sub(b.positions[t[2]], b.positions[t[0]]));
        for &v in t {
            for k in 0..3 {
                nb[v][k] += c[k];
            }
        }
    }
    let (mut agree, mut total) = (0.0, 0.0);
    for (f, t) in a.faces.iter().enumerate() {
        let [x, y, z] = [images[t[0]], images[t[1]], images[t[2]]];
        if x == y || y == z || x == z {
            continue;
        }
        let c = cross(sub(b.positions[y], b.positions[x]), sub(b.positions[z], b.positions[x]));
        let n = [0, 1, 2].map(|k| nb[x][k] + nb[y][k] + nb[z][k]);
        let s = dot(c, n);
        let w = a.face_area(f);
        total += w;
        if s > 0.0 {
            agree += w;
        }
    }
    if total > 0.0 { agree / total } else { 0.5 }
}
