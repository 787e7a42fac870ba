//! The whole correspondence pipeline: sparse matching (Dubrovina & Kimmel) on a small basis,
//! then the dense map (functional map + ZoomOut) from each ranked sparse candidate.
//!
//! Map direction: A to B throughout (see [`crate::dense`]).

use crate::dense::{dense_map, DenseMap, DenseOptions, DenseShape};
use crate::error::{Error, Result};
use crate::geodesic::FastMarching;
use crate::laplacian::{LaplaceBeltrami, MassKind};
use crate::matching::{match_shapes, MatchOptions, MatchResult, MatchShape};
use crate::mesh::Mesh;
use crate::spectral::{smallest_eigenpairs, EigenInfo, EigenOptions, Eigenpairs};
use faer::Mat;
use std::time::Instant;

/// A shape prepared once for any number of matches: operator, eigenpairs and fast marching.
pub struct Prepared {
    pub mesh: Mesh,
    pub lb: LaplaceBeltrami,
    /// The `k` smallest eigenpairs (`V x k` vectors, M-orthonormal).
    pub pairs: Eigenpairs,
    pub eigen_info: EigenInfo,
    pub fm: FastMarching,
    pub seconds: f64,
}

impl Prepared {
    /// Builds the Laplace-Beltrami operator (cotangent stiffness, mixed Voronoi mass), its `k`
    /// smallest eigenpairs and the fast-marching set-up.
    pub fn new(mesh: Mesh, k: usize) -> Result<Prepared> {
        let t = Instant::now();
        let lb = LaplaceBeltrami::new(&mesh, MassKind::Voronoi)?;
        let (pairs, eigen_info) = smallest_eigenpairs(&lb, k, &EigenOptions::default())?;
        let fm = FastMarching::new(&mesh);
        Ok(Prepared { mesh, lb, pairs, eigen_info, fm, seconds: t.elapsed().as_secs_f64() })
    }

    /// Area (sum of the lumped mass).
    pub fn area(&self) -> f64 {
        self.lb.mass.iter().sum()
    }
}

/// Options of [`correspond`].
#[derive(Clone, Debug)]
pub struct CorrespondOptions {
    pub sparse: MatchOptions,
    /// Eigenpairs the sparse stage uses (its descriptors); the dense stage uses all.
    pub k_sparse: usize,
    /// The dense stage (None: sparse matching only).
    pub dense: Option<DenseOptions>,
}

impl Default for CorrespondOptions {
    fn default() -> Self {
        CorrespondOptions { sparse: MatchOptions::default(), k_sparse: 50, dense: Some(DenseOptions::default()) }
    }
}

/// What [`correspond`] returns.
pub struct Correspondence {
    pub sparse: MatchResult,
    /// Dense map of each sparse candidate, in the candidates' order.
    pub dense: Vec<DenseMap>,
    /// Index (into the candidates) of the chosen dense map: the one whose dense map keeps the
    /// orientation best (a direct map before a reflected one).
    pub chosen: Option<usize>,
    /// `(stage, seconds)`.
    pub timings: Vec<(String, f64)>,
}

fn leading(p: &Eigenpairs, k: usize) -> Eigenpairs {
    let k = k.min(p.values.len());
    Eigenpairs { values: p.values[..k].to_vec(), vectors: Mat::from_fn(p.vectors.nrows(), k, |i, j| p.vectors[(i, j)]) }
}

/// Sparse candidates from A to B, then (with `opts.dense`) a dense map from each.
pub fn correspond(a: &Prepared, b: &Prepared, opts: &CorrespondOptions, progress: &mut dyn FnMut(&str)) -> Result<Correspondence> {
    if opts.k_sparse < 2 {
        return Err(Error::InvalidArgument("k_sparse must be at least 2".into()));
    }
    let (pa, pb) = (leading(&a.pairs, opts.k_sparse), leading(&b.pairs, opts.k_sparse));
    let sparse = match_shapes(
        &MatchShape { mesh: &a.mesh, fm: &a.fm, lb: &a.lb, pairs: &pa },
        &MatchShape { mesh: &b.mesh, fm: &b.fm, lb: &b.lb, pairs: &pb },
        &opts.sparse,
        progress,
    )?;
    let mut timings = sparse.timings.clone();
    let mut dense = Vec::new();
    let mut chosen = None;
    if let Some(d) = &opts.dense {
        let t = Instant::now();
        for (ci, c) in sparse.candidates.iter().enumerate() {
            progress(&format!("dense map from candidate {}", ci + 1));
            dense.push(dense_map(
                &DenseShape { mesh: &a.mesh, mass: &a.lb.mass, pairs: &a.pairs },
                &DenseShape { mesh: &b.mesh, mass: &b.lb.mass, pairs: &b.pairs },
                &c.pairs,
                d,
            )?);
        }
        chosen = (0..dense.len()).max_by(|&x, &y| dense[x].orientation_agreement.total_cmp(&dense[y].orientation_agreement).then(y.cmp(&x)));
        timings.push(("dense".to_string(), t.elapsed().as_secs_f64()));
    }
    Ok(Correspondence { sparse, dense, chosen, timings })
}
