//! Heat-method geodesic distances (Crane, Weischedel & Wardetzky 2013).
//!
//! [`HeatDistanceSolver::new`] factors `M + t L` (heat step) and `L + eps M` (Poisson step) once;
//! each [`HeatDistanceSolver::distance`] call then costs two sparse solves plus linear work.
//! [`HeatDistanceSolver::distances_each`] solves one problem per source at once (a row per
//! source), and the solver is a [`crate::geodesic::DistanceRows`] source for the pipeline's
//! row caches (`correspond`'s `--rows heat`).
//! `L` is the weak-form cotangent stiffness (positive semi-definite, the sign convention of
//! [`crate::laplacian`]) and `M` a lumped mass. By default both are built on the intrinsic
//! Delaunay triangulation of the mesh (same vertices and metric, edges flipped until every
//! cotangent weight is non-negative), which keeps the heat step monotone on meshes with obtuse
//! triangles; `HeatOptions::intrinsic_delaunay = false` uses the mesh's own triangles.
//!
//! The time step `t` is in squared length units: `t = time_factor * h^2`, `h` the mean edge
//! length of the mesh (the paper's recommendation is `time_factor = 1`). Distances are in mesh
//! units, shifted so that the mean over the sources of each component is 0; vertices in
//! components without a source are `f64::INFINITY`.

use crate::error::{Error, Result};
use crate::geodesic::check_vertex;
use crate::intrinsic::{cot_opposite, tri_area, IntrinsicTriangulation};
use crate::laplacian::MassKind;
use crate::mesh::{norm, sub, Mesh};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};

/// Options of [`HeatDistanceSolver`].
#[derive(Clone, Debug)]
pub struct HeatOptions {
    /// Time step `t = time_factor * h^2`, `h` the mean edge length.
    pub time_factor: f64,
    /// Lumped mass used in the heat step.
    pub mass: MassKind,
    /// Build the operators on the intrinsic Delaunay triangulation.
    pub intrinsic_delaunay: bool,
}

impl Default for HeatOptions {
    fn default() -> Self {
        HeatOptions { time_factor: 1.0, mass: MassKind::Voronoi, intrinsic_delaunay: true }
    }
}

/// Per-face geometry in a planar layout of the triangle: corner positions and cotangents.
#[derive(Clone, Copy)]
struct FaceGeom {
    pos: [[f64; 2]; 3],
    cot: [f64; 3],
    area: f64,
}

/// Factors once, answers many distance queries.
pub struct HeatDistanceSolver {
    n: usize,
    faces: Vec<[usize; 3]>,
    geom: Vec<FaceGeom>,
    heat: Llt<usize, f64>,
    poisson: Llt<usize, f64>,
    label: Vec<usize>,
    /// The time step, in squared length units.
    pub time_step: f64,
    /// Edge flips made by the intrinsic Delaunay triangulation.
    pub flips: usize,
}

fn factor(n: usize, trip: &[Triplet<usize, usize, f64>]) -> Result<Llt<usize, f64>> {
    let m = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, trip)
        .map_err(|e| Error::numerical("the heat method", format!("assembly: {e:?}")))?;
    m.sp_cholesky(Side::Lower)
        .map_err(|e| Error::numerical("the heat method", format!("Cholesky factorization failed: {e:?}")))
}

impl HeatDistanceSolver {
    /// Builds and factors the two operators. Fails on meshes the Laplacian cannot handle.
    pub fn new(mesh: &Mesh, opts: &HeatOptions) -> Result<Self> {
        mesh.require_laplacian_ready("the heat method")?;
        let n = mesh.num_vertices();
        let edges = mesh.edge_face_counts();
        let h = edges.iter().map(|((a, b), _)| norm(sub(mesh.positions[*a], mesh.positions[*b]))).sum::<f64>()
            / edges.len() as f64;
        let t = opts.time_factor * h * h;
        if !(t > 0.0) || !t.is_finite() {
            return Err(Error::InvalidArgument(format!("heat method time step {t} must be positive")));
        }
        let mut tri = IntrinsicTriangulation::from_mesh(mesh);
        if opts.intrinsic_delaunay {
            tri.make_delaunay();
        }
        let mut geom = Vec::with_capacity(tri.faces.len());
        let mut mass = vec![0.0; n];
        let mut stiff: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(tri.faces.len() * 9);
        for (f, fv) in tri.faces.iter().enumerate() {
            let l = tri.face_lengths(f); // l[k] = |v_k v_{k+1}|
            let area = tri_area(l[0], l[1], l[2]);
            // Corner k is opposite the edge (k+1, k+2), of length l[(k + 1) % 3].
            let cot = [0, 1, 2].map(|k| cot_opposite(l[k], l[(k + 2) % 3], l[(k + 1) % 3]));
            let x = (l[0] * l[0] + l[2] * l[2] - l[1] * l[1]) / (2.0 * l[0]);
            let y = (l[2] * l[2] - x * x).max(0.0).sqrt();
            geom.push(FaceGeom { pos: [[0.0, 0.0], [l[0], 0.0], [x, y]], cot, area });
            for k in 0..3 {
                let (i, j) = (fv[(k + 1) % 3], fv[(k + 2) % 3]);
                let w = 0.5 * cot[k];
                stiff.push(Triplet::new(i.max(j), i.min(j), -w));
                stiff.push(Triplet::new(i, i, w));
                stiff.push(Triplet::new(j, j, w));
            }
            match opts.mass {
                MassKind::Barycentric => fv.iter().for_each(|&v| mass[v] += area / 3.0),
                MassKind::Voronoi => {
                    if let Some(ob) = (0..3).find(|&k| cot[k] < 0.0) {
                        for k in 0..3 {
                            mass[fv[k]] += if k == ob { 0.5 * area } else { 0.25 * area };
                        }
                    } else {
                        for k in 0..3 {
                            // Edges at corner k: to k+1 (opposite corner k+2), to k+2 (opposite k+1).
                            let (a, b) = (l[k], l[(k + 2) % 3]);
                            mass[fv[k]] += (a * a * cot[(k + 2) % 3] + b * b * cot[(k + 1) % 3]) / 8.0;
                        }
                    }
                }
            }
        }
        let area: f64 = mass.iter().sum();
        let with_mass = |a: f64, b: f64| -> Vec<Triplet<usize, usize, f64>> {
            let mut v: Vec<_> = stiff.iter().map(|e| Triplet::new(e.row, e.col, a * e.val)).collect();
            v.extend((0..n).map(|i| Triplet::new(i, i, b * mass[i])));
            v
        };
        let heat = factor(n, &with_mass(t, 1.0))?;
        // L is singular (constants); a tiny multiple of M makes it definite without changing
        // the gradient of the solution noticeably.
        let poisson = factor(n, &with_mass(1.0, 1e-10 / area))?;
        let (label, _) = mesh.components();
        Ok(HeatDistanceSolver { n, faces: tri.faces, geom, heat, poisson, label, time_step: t, flips: tri.flips })
    }

    /// Distances from each of `sources` separately (`S` rows of length `V`), the heat and
    /// Poisson steps solved for all of them at once: as [`HeatDistanceSolver::distance`] of
    /// each source alone.
    pub fn distances_each(&self, sources: &[usize]) -> Result<Vec<Vec<f64>>> {
        let n = self.n;
        for &s in sources {
            check_vertex(s, n)?;
        }
        let mut u = Mat::<f64>::zeros(n, sources.len());
        for (j, &s) in sources.iter().enumerate() {
            u[(s, j)] = 1.0;
        }
        let phi = self.solve(u);
        Ok(sources
            .iter()
            .enumerate()
            .map(|(j, &s)| {
                let (c, at) = (self.label[s], phi[(s, j)]);
                (0..n).map(|v| if self.label[v] == c { phi[(v, j)] - at } else { f64::INFINITY }).collect()
            })
            .collect())
    }

    /// Approximate geodesic distance from the vertex `sources` (to the nearest), length `V`.
    pub fn distance(&self, sources: &[usize]) -> Result<Vec<f64>> {
        let n = self.n;
        if sources.is_empty() {
            return Err(Error::InvalidArgument("at least one source is needed".into()));
        }
        for &s in sources {
            check_vertex(s, n)?;
        }
        let mut u = Mat::<f64>::zeros(n, 1);
        for &s in sources {
            u[(s, 0)] = 1.0;
        }
        let phi = self.solve(u);
        // Each component's solution is defined up to a constant: shift it so that the mean over
        // that component's sources is 0.
        let ncomp = self.label.iter().max().map_or(0, |m| m + 1);
        let (mut sum, mut cnt) = (vec![0.0; ncomp], vec![0usize; ncomp]);
        for &s in sources {
            sum[self.label[s]] += phi[(s, 0)];
            cnt[self.label[s]] += 1;
        }
        Ok((0..n)
            .map(|v| {
                let c = self.label[v];
                if cnt[c] > 0 {
                    phi[(v, 0)] - sum[c] / cnt[c] as f64
                } else {
                    f64::INFINITY
                }
            })
            .collect())
    }

    /// The method's two steps for each column of `u` (`V x S`, the initial heat of each
    /// problem): the heat step `(M + t L) u = u0`, the normalized negative gradient of `u` per
    /// face (in its planar layout) and its integrated divergence, then the Poisson step
    /// `L phi = -div` (PSD stiffness). Returns `phi` (`V x S`), each column up to a constant per
    /// component.
    fn solve(&self, mut u: Mat<f64>) -> Mat<f64> {
        let m = u.ncols();
        self.heat.solve_in_place(u.as_mut());
        // The face loop works on the problems of a vertex together, in lanes of `LANES`:
        // row-major copies padded to `mp` columns (vertex `v`, problem `j` at `v * mp + j`;
        // padding is 0, whose gradient is 0 and adds nothing), so that a face reads and
        // writes three short runs and the lanes' arithmetic vectorises. Each entry's sums are
        // the same, in the same order, as one problem at a time.
        const LANES: usize = 8;
        let n = self.n;
        let mp = m.div_ceil(LANES) * LANES;
        let mut ut = vec![0.0f64; n * mp];
        for j in 0..m {
            for (v, &x) in u.col(j).iter().enumerate() {
                ut[v * mp + j] = x;
            }
        }
        let mut pt = vec![0.0f64; n * mp];
        for (fv, g) in self.faces.iter().zip(&self.geom) {
            // The face's gradient operator: grad u = sum_k u_k w_k (edge opposite corner k,
            // counter-clockwise, turned by +90 degrees, over twice the area).
            let w = [0, 1, 2].map(|k| {
                let (a, b) = (g.pos[(k + 1) % 3], g.pos[(k + 2) % 3]);
                [-(b[1] - a[1]) / (2.0 * g.area), (b[0] - a[0]) / (2.0 * g.area)]
            });
            // Corner k's edges to corners k + 1 and k + 2.
            let e = [0, 1, 2].map(|k| {
                let (pi, pj, pl) = (g.pos[k], g.pos[(k + 1) % 3], g.pos[(k + 2) % 3]);
                ([pj[0] - pi[0], pj[1] - pi[1]], [pl[0] - pi[0], pl[1] - pi[1]])
            });
            for j0 in (0..mp).step_by(LANES) {
                let (mut gx, mut gy) = ([0.0f64; LANES], [0.0f64; LANES]);
                for k in 0..3 {
                    let row = &ut[fv[k] * mp + j0..fv[k] * mp + j0 + LANES];
                    for l in 0..LANES {
                        gx[l] += row[l] * w[k][0];
                        gy[l] += row[l] * w[k][1];
                    }
                }
                // The unit negative gradient; 0 where the gradient vanishes (or is NaN),
                // which then adds nothing (the face's edges and cotangents are finite: `new`
                // refuses degenerate faces).
                let (mut x0, mut x1) = ([0.0f64; LANES], [0.0f64; LANES]);
                for l in 0..LANES {
                    let gl = (gx[l] * gx[l] + gy[l] * gy[l]).sqrt();
                    let ok = gl > 0.0;
                    let d = if ok { gl } else { 1.0 };
                    x0[l] = if ok { -gx[l] / d } else { 0.0 };
                    x1[l] = if ok { -gy[l] / d } else { 0.0 };
                }
                for k in 0..3 {
                    // cot of the angle opposite edge (i, j) is at corner l, and vice versa.
                    // Poisson step: Delta phi = div X, i.e. L phi = -div with the PSD stiffness L.
                    let (ci, cl) = (g.cot[(k + 2) % 3], g.cot[(k + 1) % 3]);
                    let out = &mut pt[fv[k] * mp + j0..fv[k] * mp + j0 + LANES];
                    for l in 0..LANES {
                        let (eij, eil) = (e[k].0[0] * x0[l] + e[k].0[1] * x1[l], e[k].1[0] * x0[l] + e[k].1[1] * x1[l]);
                        out[l] -= 0.5 * (ci * eij + cl * eil);
                    }
                }
            }
        }
        let mut phi = Mat::from_fn(n, m, |v, j| pt[v * mp + j]);
        self.poisson.solve_in_place(phi.as_mut());
        phi
    }
}

/// Rows from single sources by the heat method ([`HeatDistanceSolver::distances_each`]), in
/// blocks of 16 sources solved in parallel; values below 0 (near the source) are set to 0.
impl crate::geodesic::DistanceRows for HeatDistanceSolver {
    fn rows_each(&self, sources: &[usize]) -> Result<Vec<Vec<f64>>> {
        use rayon::prelude::*;
        let blocks: Vec<Vec<Vec<f64>>> = sources.par_chunks(16).map(|c| self.distances_each(c)).collect::<Result<_>>()?;
        Ok(blocks.into_iter().flatten().map(|r| r.into_iter().map(|d| d.max(0.0)).collect()).collect())
    }

    fn num_vertices(&self) -> usize {
        self.n
    }
}
