//! The Laplace-Beltrami operator of a triangle mesh: cotangent stiffness and lumped mass.
//!
//! Conventions (used everywhere in shapecorr):
//! - **Weak form.** `L` is the cotangent *stiffness* matrix, `V x V`, symmetric positive
//!   semi-definite, `L_ij = -(cot a_ij + cot b_ij) / 2` for an edge `ij` with opposite angles
//!   `a_ij, b_ij`, and `L_ii = -sum_j L_ij` (zero row sums). It is the **negative** of libigl's
//!   `cotmatrix`. It is dimensionless (cotangents); `u^T L u` is the Dirichlet energy.
//! - **Lumped mass.** `M` is diagonal, `M_ii` the area attributed to vertex `i` (squared length
//!   units); the entries sum to the surface area.
//! - The strong-form Laplacian is `M^-1 L` (units 1/length^2); the generalized eigenproblem
//!   `L phi = lambda M phi` has eigenvalues `lambda >= 0` in 1/length^2, with `lambda = l(l+1)`
//!   on the unit sphere in the continuum limit.

use crate::error::Result;
use crate::mesh::{cross, dot, norm, sub, Mesh};
use faer::sparse::{SparseColMat, Triplet};

/// How the lumped mass distributes each triangle's area over its corners.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MassKind {
    /// Mixed Voronoi areas (Meyer et al. 2003): the Voronoi region inside non-obtuse triangles;
    /// for an obtuse triangle, half its area to the obtuse corner and a quarter to each other.
    /// Identical to libigl's `massmatrix(.., MASSMATRIX_TYPE_VORONOI)`.
    #[default]
    Voronoi,
    /// One third of each triangle's area to each corner.
    Barycentric,
}

/// Cotangents of the three corner angles of face `t` (corner k is vertex `t[k]`).
fn corner_cotangents(p: &[[f64; 3]], t: [usize; 3]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for k in 0..3 {
        let a = p[t[k]];
        let u = sub(p[t[(k + 1) % 3]], a);
        let v = sub(p[t[(k + 2) % 3]], a);
        c[k] = dot(u, v) / norm(cross(u, v));
    }
    c
}

/// Cotangent stiffness matrix `L` (`V x V`, weak form, positive semi-definite, zero row sums:
/// the negative of libigl's `cotmatrix`). Fails on a mesh that has no faces, a degenerate face
/// or a vertex used by no face.
pub fn cotan_stiffness(mesh: &Mesh) -> Result<SparseColMat<usize, f64>> {
    mesh.require_laplacian_ready("the cotangent Laplacian")?;
    let n = mesh.num_vertices();
    let p = &mesh.positions;
    let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(mesh.faces.len() * 12);
    for &t in &mesh.faces {
        let cot = corner_cotangents(p, t);
        for k in 0..3 {
            // The corner k is opposite the edge (t[k+1], t[k+2]).
            let (i, j) = (t[(k + 1) % 3], t[(k + 2) % 3]);
            let w = 0.5 * cot[k];
            trip.push(Triplet::new(i, j, -w));
            trip.push(Triplet::new(j, i, -w));
            trip.push(Triplet::new(i, i, w));
            trip.push(Triplet::new(j, j, w));
        }
    }
    SparseColMat::try_new_from_triplets(n, n, &trip)
        .map_err(|e| crate::error::Error::numerical("the cotangent Laplacian", format!("sparse assembly failed: {e:?}")))
}

/// Lumped mass, one entry per vertex (length `V`, squared length units, sum = surface area).
/// Fails like [`cotan_stiffness`].
pub fn lumped_mass(mesh: &Mesh, kind: MassKind) -> Result<Vec<f64>> {
    mesh.require_laplacian_ready("the mass matrix")?;
    let p = &mesh.positions;
    let mut m = vec![0.0; mesh.num_vertices()];
    for (f, &t) in mesh.faces.iter().enumerate() {
        let area = mesh.face_area(f);
        match kind {
            MassKind::Barycentric => {
                for &v in &t {
                    m[v] += area / 3.0;
                }
            }
            MassKind::Voronoi => {
                let cot = corner_cotangents(p, t);
                if let Some(obtuse) = (0..3).find(|&k| cot[k] < 0.0) {
                    for k in 0..3 {
                        m[t[k]] += if k == obtuse { 0.5 * area } else { 0.25 * area };
                    }
                } else {
                    for k in 0..3 {
                        let (j, l) = ((k + 1) % 3, (k + 2) % 3);
                        let e_kj = sub(p[t[j]], p[t[k]]);
                        let e_kl = sub(p[t[l]], p[t[k]]);
                        // The edge k-j is opposite corner l, the edge k-l opposite corner j.
                        m[t[k]] += (dot(e_kj, e_kj) * cot[l] + dot(e_kl, e_kl) * cot[j]) / 8.0;
                    }
                }
            }
        }
    }
    Ok(m)
}

/// The discrete Laplace-Beltrami operator: stiffness `L` and lumped mass `M` (see the module
/// documentation for conventions).
#[derive(Clone, Debug)]
pub struct LaplaceBeltrami {
    /// `V x V` cotangent stiffness (weak form, PSD).
    pub stiffness: SparseColMat<usize, f64>,
    /// Diagonal of the lumped mass, length `V`.
    pub mass: Vec<f64>,
}

impl LaplaceBeltrami {
    /// Builds `L` and `M` for `mesh`.
    pub fn new(mesh: &Mesh, mass: MassKind) -> Result<Self> {
        Ok(LaplaceBeltrami { stiffness: cotan_stiffness(mesh)?, mass: lumped_mass(mesh, mass)? })
    }

    pub fn num_vertices(&self) -> usize {
        self.mass.len()
    }

    /// `y = L x` for a block `x` (`V x c`, column-major, `x[col * V + row]`).
    pub fn apply_stiffness(&self, x: faer::MatRef<'_, f64>, mut y: faer::MatMut<'_, f64>) {
        let a = self.stiffness.as_ref();
        let (cp, ri, val) = (a.symbolic().col_ptr(), a.symbolic().row_idx(), a.val());
        y.fill(0.0);
        for c in 0..x.ncols() {
            let xc = x.col(c);
            let mut yc = y.as_mut().col_mut(c);
            // L is symmetric, so the CSC columns are its rows.
            for j in 0..a.ncols() {
                let mut s = 0.0;
                for idx in cp[j]..cp[j + 1] {
                    s += val[idx] * xc[ri[idx]];
                }
                yc[j] = s;
            }
        }
    }
}
