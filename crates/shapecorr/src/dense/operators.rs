//! Reduced operators for functional map regularisers: the orientation operator of a descriptor
//! (Ren, Poulenard, Wonka & Ovsjanikov 2018) and the multiplication operator of a descriptor.
//!
//! Conventions: `phi` is `V x k` with mass-orthonormal columns, rows are vertices; a reduced
//! operator `X` is the `k x k` matrix of `g -> X g` on coefficients, `X_ij = <phi_i, X phi_j>_M`.

use crate::mesh::{cross, dot, sub, Mesh};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// Per-face data shared by every orientation operator of one shape.
pub struct FaceBasis {
    /// `F x k`: the sum of the three vertex values of each basis function on each face, times
    /// the face's area over 3 (the barycentric lumping).
    weights: Mat<f64>,
    /// `F x k` each: the basis functions at each face's corner 0, 1 and 2.
    corners: [Mat<f64>; 3],
    /// Unit face normals (outward for a consistently oriented mesh).
    normals: Vec<[f64; 3]>,
    /// `n x e_i / (2 area)`: the gradient of the hat function of the face's corner `i`.
    hat_grads: Vec<[[f64; 3]; 3]>,
}

impl FaceBasis {
    /// `phi`: `V x k` basis of `mesh`'s vertex functions.
    pub fn new(mesh: &Mesh, phi: MatRef<'_, f64>) -> FaceBasis {
        let nf = mesh.num_faces();
        let k = phi.ncols();
        let p = &mesh.positions;
        let mut normals = Vec::with_capacity(nf);
        let mut hat_grads = Vec::with_capacity(nf);
        let mut areas = Vec::with_capacity(nf);
        for t in &mesh.faces {
            let c = cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]]));
            let l = dot(c, c).sqrt();
            let n = if l > 0.0 { [c[0] / l, c[1] / l, c[2] / l] } else { [0.0; 3] };
            let a = 0.5 * l;
            let g = [0, 1, 2].map(|i| {
                let e = sub(p[t[(i + 2) % 3]], p[t[(i + 1) % 3]]);
                let r = cross(n, e);
                if a > 0.0 { [r[0] / (2.0 * a), r[1] / (2.0 * a), r[2] / (2.0 * a)] } else { [0.0; 3] }
            });
            normals.push(n);
            hat_grads.push(g);
            areas.push(a);
        }
        let weights = Mat::from_fn(nf, k, |f, j| mesh.faces[f].iter().map(|&v| phi[(v, j)]).sum::<f64>() * areas[f] / 3.0);
        let corners = [0, 1, 2].map(|c| Mat::from_fn(nf, k, |f, j| phi[(mesh.faces[f][c], j)]));
        FaceBasis { weights, corners, normals, hat_grads }
    }

    /// The reduced orientation operator of the vertex function `f` (length `V`):
    /// `O_ij = int phi_i <n x grad f, grad phi_j>` (`k x k`), with faces lumped
    /// barycentrically. A direct (orientation-preserving) isometry commutes with it; a
    /// reflection anti-commutes.
    pub fn orientation_operator(&self, mesh: &Mesh, phi: MatRef<'_, f64>, f: &[f64]) -> Mat<f64> {
        let nf = mesh.num_faces();
        let k = phi.ncols().min(self.weights.ncols());
        // T[f, j] = <n x grad f, grad phi_j> on face f = sum_c coef_c(f) phi_j(corner c of f).
        let mut coef = [vec![0.0; nf], vec![0.0; nf], vec![0.0; nf]];
        for (fi, tri) in mesh.faces.iter().enumerate() {
            let g = &self.hat_grads[fi];
            let mut grad = [0.0; 3];
            for i in 0..3 {
                for c in 0..3 {
                    grad[c] += f[tri[i]] * g[i][c];
                }
            }
            let u = cross(self.normals[fi], grad);
            for i in 0..3 {
                coef[i][fi] = dot(u, g[i]);
            }
        }
        let mut t = Mat::<f64>::zeros(nf, k);
        for j in 0..k {
            let (c0, c1, c2) = (self.corners[0].col_as_slice(j), self.corners[1].col_as_slice(j), self.corners[2].col_as_slice(j));
            let col = t.col_as_slice_mut(j);
            for fi in 0..nf {
                col[fi] = coef[0][fi] * c0[fi] + coef[1][fi] * c1[fi] + coef[2][fi] * c2[fi];
            }
        }
        let w = self.weights.subcols(0, k);
        let mut o = Mat::<f64>::zeros(k, k);
        matmul(o.as_mut(), Accum::Replace, w.transpose(), t.as_ref(), 1.0, Par::Seq);
        o
    }
}

/// The reduced multiplication operator of `f`: `D_ij = sum_v m_v f_v phi_i(v) phi_j(v)`.
pub fn multiplication_operator(phi: MatRef<'_, f64>, mass: &[f64], f: &[f64]) -> Mat<f64> {
    let (n, k) = (phi.nrows(), phi.ncols());
    let w = Mat::from_fn(n, k, |v, i| phi[(v, i)] * mass[v] * f[v]);
    let mut d = Mat::<f64>::zeros(k, k);
    matmul(d.as_mut(), Accum::Replace, w.transpose(), phi, 1.0, Par::Seq);
    d
}
