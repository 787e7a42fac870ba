//! Extrinsic refinement of a dense map by an as-rigid-as-possible (ARAP) deformation of A
//! onto its images on B, each image then sought near the deformed vertex (the whole
//! pipeline's step 11a, before the local rigid snap; `correspond::CorrespondOptions::arap`).
//!
//! The local rigid snap ([`super::snap`]) places every patch of A on its images on its own, so
//! a patch on a smooth, featureless part (a torso) can slide with its neighbours. Here A is
//! deformed as one surface: its positions `x'` minimise
//!
//! `E(x', R) = sum over edges (u, v) of A of |x'_u - x'_v - R_u (x_u - x_v)|^2 / 2 (for both
//! ends) + lambda * sum_i |x'_i - y_{images[i]}|^2`,
//!
//! (uniform edge weights, one rotation `R_i` per vertex), which keeps the deformation locally
//! rigid and pulls each vertex towards its current image. Each round:
//!
//! 1. the current images are the targets; `inner` alternations of the local step (each
//!    `R_i` the best rotation of the edges at `i`, Horn's solution) and the global step (the
//!    linear system `(L + lambda I) x' = b(R) + lambda y`, `L` the uniform graph Laplacian of
//!    A, factored once) move `x'`;
//! 2. each vertex's new image is the vertex `j` of B with the lowest score `|x'_i - y_j|^2 +
//!    normal_weight * area_B * |R_i n_i - n_j|^2` (unit vertex normals, as the snap's) within
//!    `search_rings` edges of its current image, which stays unless one scores strictly lower
//!    (the snap's search, [`super::snap`]).
//!
//! Before the first round, A's positions are scaled by `sqrt(area_B / area_A)` and moved onto
//! the images by the best rigid motion (least squares over all vertices), which is also
//! where the deformation starts. `lambda` is given for a mesh of `reference_vertices`
//! vertices and scaled by `reference_vertices / nA` (the Laplacian's energy per unit area
//! stays the same under refinement while the data term grows with the vertex count).
//!
//! Conventions: the map goes **from A to B** (`images[i]` is the 0-based vertex of B matched to
//! vertex `i` of A; length `nA`); positions are in each mesh's units; ring counts are edges
//! (graph hops), given for a mesh of `reference_vertices` vertices and scaled by
//! `sqrt(nB / reference_vertices)` (rounded, at least 1).

use super::snap::{add_outer, best_rotation, check_map, check_normal_weight, orient_like, rigid_fit, scaled_rings, scaled_to_area_of, unit_normals, BallSearch, Grid, SearchScratch};
use crate::error::{Error, Result};
use crate::geodesic::vertex_neighbors;
use crate::mesh::{sub, Mesh};
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};
use rayon::prelude::*;

/// Options of [`arap`].
#[derive(Clone, Debug, PartialEq)]
pub struct ArapOptions {
    /// Rounds (a deformation and a search each); 0: the map is returned unchanged.
    pub rounds: usize,
    /// Alternations of the local (rotations) and global (positions) steps per round (at
    /// least 1).
    pub inner: usize,
    /// `lambda`: weight of the pull towards the images against the rigidity, at
    /// `reference_vertices` vertices (dimensionless: both terms are squared lengths).
    pub data_weight: f64,
    /// Radius of the search on B around the current image, in edges (at `reference_vertices`).
    pub search_rings: usize,
    /// Weight of the normals in the search, in units of B's area (as
    /// [`super::snap::SnapOptions::normal_weight`]).
    pub normal_weight: f64,
    /// Vertex count at which `data_weight` and `search_rings` apply as given.
    pub reference_vertices: usize,
}

impl Default for ArapOptions {
    /// 2 rounds of 3 alternations, `lambda` 0.5, searches of 4 rings, normal weight 0.002, at
    /// 5,000 vertices (measured on the benchmark meshes; see the README's "Dense map", step
    /// 11a).
    fn default() -> Self {
        ArapOptions { rounds: 2, inner: 3, data_weight: 0.5, search_rings: 4, normal_weight: 0.002, reference_vertices: 5000 }
    }
}

/// What [`arap`] returns.
#[derive(Clone, Debug)]
pub struct Arapped {
    /// The refined map from A to B (length `nA`, 0-based vertices of B).
    pub images: Vec<usize>,
    /// Images changed in each round that ran (the last is 0 when the rounds stopped early).
    pub changed: Vec<usize>,
}

/// Refines `images` (A to B) by ARAP deformation and search (see the module documentation).
/// Errors: `images` not of length `nA` or holding a vertex outside B; a weight that is
/// negative, infinite or NaN (`data_weight` must be positive); a factorisation that fails
/// (A's edge graph with no edges).
pub fn arap(a: &Mesh, b: &Mesh, images: &[usize], opts: &ArapOptions) -> Result<Arapped> {
    let (na, nb) = (a.num_vertices(), b.num_vertices());
    check_map("arap", images, na, nb)?;
    let mut current = images.to_vec();
    let mut changed = Vec::new();
    if opts.rounds == 0 || na == 0 {
        return Ok(Arapped { images: current, changed });
    }
    if !(opts.data_weight > 0.0 && opts.data_weight.is_finite()) {
        return Err(Error::InvalidArgument(format!("arap: data weight {} (must be a finite number > 0)", opts.data_weight)));
    }
    check_normal_weight("arap", opts.normal_weight)?;
    let lambda = opts.data_weight * opts.reference_vertices.max(1) as f64 / na as f64;
    let rings = scaled_rings(opts.search_rings, nb, opts.reference_vertices);
    let yb = &b.positions;
    let wn = opts.normal_weight * b.area();

    // A scaled to B's area and moved onto the images (the best rigid motion).
    let xs = scaled_to_area_of(a, b);
    let (rot, mx, my) = rigid_fit(xs.iter().zip(&current).map(|(x, &j)| (x, &yb[j])));
    let x0: Vec<[f64; 3]> = xs.iter().map(|x| add(&apply(&rot, &sub(*x, mx)), &my)).collect();
    let n0: Vec<[f64; 3]> = unit_normals(a).iter().map(|n| apply(&rot, n)).collect();
    let mut nb_normals = unit_normals(b);

    // Edges of A (each once, u < v) and the factored system L + lambda I.
    let edges: Vec<(usize, usize)> = a.edge_face_counts().into_iter().map(|(e, _)| e).collect();
    if edges.is_empty() {
        return Err(Error::InvalidArgument("arap: A has no edges".to_string()));
    }
    let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(2 * edges.len() + na);
    let mut degree = vec![0.0f64; na];
    for &(u, v) in &edges {
        trip.push(Triplet::new(v, u, -1.0));
        degree[u] += 1.0;
        degree[v] += 1.0;
    }
    trip.extend(degree.iter().enumerate().map(|(i, d)| Triplet::new(i, i, d + lambda)));
    let system = SparseColMat::<usize, f64>::try_new_from_triplets(na, na, &trip)
        .map_err(|e| Error::numerical("the ARAP refinement", format!("assembly: {e:?}")))?;
    let llt = system
        .sp_cholesky(Side::Lower)
        .map_err(|e| Error::numerical("the ARAP refinement", format!("Cholesky factorization failed: {e:?}")))?;
    // Each vertex's edges (indices into `edges`; edge k's vector is x_u - x_v, u < v).
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); na];
    for (k, &(u, v)) in edges.iter().enumerate() {
        incident[u].push(k);
        incident[v].push(k);
    }
    let d0: Vec<[f64; 3]> = edges.iter().map(|&(u, v)| sub(x0[u], x0[v])).collect();
    let (nb_nbrs, grid) = rayon::join(|| vertex_neighbors(nb, &b.faces), || Grid::new(yb));

    let mut xp = x0.clone();
    let mut rots = vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]; na];
    for round in 0..opts.rounds {
        for _ in 0..opts.inner.max(1) {
            // Local step: each vertex's rotation taking its edges of x0 to those of xp.
            let d1: Vec<[f64; 3]> = edges.iter().map(|&(u, v)| sub(xp[u], xp[v])).collect();
            rots = (0..na)
                .into_par_iter()
                .map(|i| {
                    let mut h = [[0.0; 3]; 3];
                    for &k in &incident[i] {
                        add_outer(&mut h, &d0[k], &d1[k]);
                    }
                    best_rotation(&h)
                })
                .collect();
            // Global step: (L + lambda I) x' = sum over edges of the mean rotation times the
            // rest edge (+ at u, - at v) + lambda y.
            let mut rhs = Mat::<f64>::zeros(na, 3);
            for (k, &(u, v)) in edges.iter().enumerate() {
                let (ru, rv) = (apply(&rots[u], &d0[k]), apply(&rots[v], &d0[k]));
                for c in 0..3 {
                    let e = 0.5 * (ru[c] + rv[c]);
                    rhs[(u, c)] += e;
                    rhs[(v, c)] -= e;
                }
            }
            for (i, &j) in current.iter().enumerate() {
                for c in 0..3 {
                    rhs[(i, c)] += lambda * yb[j][c];
                }
            }
            llt.solve_in_place(rhs.as_mut());
            for (i, x) in xp.iter_mut().enumerate() {
                *x = [rhs[(i, 0)], rhs[(i, 1)], rhs[(i, 2)]];
            }
        }
        let normals: Vec<[f64; 3]> = (0..na).map(|i| apply(&rots[i], &n0[i])).collect();
        if round == 0 && wn > 0.0 {
            orient_like(&mut nb_normals, normals.iter().zip(&current).map(|(n, &j)| (n, j)));
        }
        let prev = &current;
        let search = BallSearch { yb, nbrs: &nb_nbrs, normals: &nb_normals, grid: &grid, normal_weight: wn, rings };
        let next: Vec<usize> = (0..na).into_par_iter().map_init(|| SearchScratch::new(nb), |scratch, i| search.best(scratch, &xp[i], &normals[i], prev[i])).collect();
        let moved = next.iter().zip(&current).filter(|(x, y)| x != y).count();
        changed.push(moved);
        current = next;
        if moved == 0 {
            break;
        }
    }
    Ok(Arapped { images: current, changed })
}

fn add(p: &[f64; 3], q: &[f64; 3]) -> [f64; 3] {
    [p[0] + q[0], p[1] + q[1], p[2] + q[2]]
}

fn apply(r: &[[f64; 3]; 3], p: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|k| r[k][0] * p[0] + r[k][1] * p[1] + r[k][2] * p[2])
}

