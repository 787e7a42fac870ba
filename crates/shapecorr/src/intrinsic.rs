//! Intrinsic Delaunay triangulation by edge flips (Bobenko & Springborn 2007; Fisher et al.
//! 2007): the same vertices and surface metric, with edges re-chosen so that the cotangent
//! weights are all non-negative. The result is described only by connectivity and edge lengths.

use crate::mesh::{norm, sub, Mesh};

const NONE: usize = usize::MAX;

/// A triangulation given by faces (counter-clockwise vertex triples) and, for each halfedge
/// `3 f + k` (from `faces[f][k]` to `faces[f][(k + 1) % 3]`), its length and twin halfedge
/// (`usize::MAX` on the boundary).
#[derive(Clone, Debug)]
pub struct IntrinsicTriangulation {
    pub faces: Vec<[usize; 3]>,
    pub lengths: Vec<f64>,
    twins: Vec<usize>,
    /// Number of edge flips made.
    pub flips: usize,
}

/// Cotangent of the angle opposite the side of length `c` in a triangle with sides `a, b, c`.
pub fn cot_opposite(a: f64, b: f64, c: f64) -> f64 {
    let area4 = tri_area(a, b, c) * 4.0;
    (a * a + b * b - c * c) / area4
}

/// Area from side lengths (Heron, in the numerically stable form).
pub fn tri_area(a: f64, b: f64, c: f64) -> f64 {
    let mut s = [a, b, c];
    s.sort_by(|x, y| y.total_cmp(x));
    let (a, b, c) = (s[0], s[1], s[2]);
    0.25 * ((a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c))).max(0.0).sqrt()
}

impl IntrinsicTriangulation {
    /// The mesh's own triangulation (no flips yet). Faces with a repeated index are dropped;
    /// an edge shared by more than two faces is treated as boundary for every face using it.
    pub fn from_mesh(mesh: &Mesh) -> Self {
        let faces: Vec<[usize; 3]> =
            mesh.faces.iter().copied().filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]).collect();
        let p = &mesh.positions;
        let mut lengths = Vec::with_capacity(faces.len() * 3);
        let mut by_edge: std::collections::HashMap<(usize, usize), Vec<usize>> = std::collections::HashMap::new();
        for (f, t) in faces.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                lengths.push(norm(sub(p[a], p[b])));
                by_edge.entry((a.min(b), a.max(b))).or_default().push(3 * f + k);
            }
        }
        let mut twins = vec![NONE; lengths.len()];
        for hs in by_edge.values() {
            if hs.len() == 2 {
                twins[hs[0]] = hs[1];
                twins[hs[1]] = hs[0];
            }
        }
        IntrinsicTriangulation { faces, lengths, twins, flips: 0 }
    }

    fn next(h: usize) -> usize {
        3 * (h / 3) + (h % 3 + 1) % 3
    }

    /// Sum of the cotangents of the two angles opposite interior halfedge `h`.
    fn cot_weight_sum(&self, h: usize) -> f64 {
        let g = self.twins[h];
        let side = |h: usize| {
            let (h1, h2) = (Self::next(h), Self::next(Self::next(h)));
            cot_opposite(self.lengths[h1], self.lengths[h2], self.lengths[h])
        };
        side(h) + side(g)
    }

    /// Flips edges until every interior edge is Delaunay (opposite angles sum to at most pi).
    pub fn make_delaunay(&mut self) {
        let mut stack: Vec<usize> = (0..self.lengths.len()).filter(|&h| self.twins[h] != NONE && h < self.twins[h]).collect();
        let mut in_stack = vec![false; self.lengths.len()];
        for &h in &stack {
            in_stack[h] = true;
        }
        let limit = 50 * self.lengths.len() + 1000;
        let mut steps = 0;
        while let Some(h) = stack.pop() {
            in_stack[h] = false;
            steps += 1;
            if steps > limit || self.twins[h] == NONE {
                continue;
            }
            if self.cot_weight_sum(h) >= -1e-12 {
                continue;
            }
            if let Some(outer) = self.flip(h) {
                for e in outer {
                    let e = if self.twins[e] != NONE { e.min(self.twins[e]) } else { continue };
                    if !in_stack[e] {
                        in_stack[e] = true;
                        stack.push(e);
                    }
                }
            }
        }
    }

    /// Flips interior halfedge `h`; returns the four outer halfedges of the quad.
    fn flip(&mut self, h: usize) -> Option<[usize; 4]> {
        let g = self.twins[h];
        let (f, f2) = (h / 3, g / 3);
        if f == f2 {
            return None;
        }
        let (h1, h2) = (Self::next(h), Self::next(Self::next(h)));
        let (g1, g2) = (Self::next(g), Self::next(Self::next(g)));
        let i = self.faces[f][h % 3];
        let j = self.faces[f][h1 % 3];
        let k = self.faces[f][h2 % 3];
        let l = self.faces[f2][g2 % 3];
        let (lij, ljk, lki) = (self.lengths[h], self.lengths[h1], self.lengths[h2]);
        let (lil, llj) = (self.lengths[g1], self.lengths[g2]);
        // Angles at i in both triangles; the new edge k-l by the law of cosines.
        let cos_a = ((lij * lij + lki * lki - ljk * ljk) / (2.0 * lij * lki)).clamp(-1.0, 1.0);
        let cos_b = ((lij * lij + lil * lil - llj * llj) / (2.0 * lij * lil)).clamp(-1.0, 1.0);
        let ang = cos_a.acos() + cos_b.acos();
        if ang >= std::f64::consts::PI {
            return None; // not a convex quad at i
        }
        let lkl = (lki * lki + lil * lil - 2.0 * lki * lil * ang.cos()).max(0.0).sqrt();
        if !(lkl > 0.0) || k == l {
            return None;
        }
        let (t_h1, t_h2, t_g1, t_g2) = (self.twins[h1], self.twins[h2], self.twins[g1], self.twins[g2]);
        // New faces: f = (k, i, l), f2 = (l, j, k).
        self.faces[f] = [k, i, l];
        self.faces[f2] = [l, j, k];
        let set = |s: &mut Self, he: usize, len: f64, twin: usize| {
            s.lengths[he] = len;
            s.twins[he] = twin;
            if twin != NONE {
                s.twins[twin] = he;
            }
        };
        set(self, 3 * f, lki, t_h2);
        set(self, 3 * f + 1, lil, t_g1);
        set(self, 3 * f2, llj, t_g2);
        set(self, 3 * f2 + 1, ljk, t_h1);
        self.lengths[3 * f + 2] = lkl;
        self.lengths[3 * f2 + 2] = lkl;
        self.twins[3 * f + 2] = 3 * f2 + 2;
        self.twins[3 * f2 + 2] = 3 * f + 2;
        self.flips += 1;
        Some([3 * f, 3 * f + 1, 3 * f2, 3 * f2 + 1])
    }

    /// Whether every interior edge is Delaunay (within `tol` on the cotangent sum).
    pub fn is_delaunay(&self, tol: f64) -> bool {
        (0..self.lengths.len()).all(|h| self.twins[h] == NONE || self.cot_weight_sum(h) >= -tol)
    }

    /// Side lengths of face `f`: `[|v0 v1|, |v1 v2|, |v2 v0|]`.
    pub fn face_lengths(&self, f: usize) -> [f64; 3] {
        [self.lengths[3 * f], self.lengths[3 * f + 1], self.lengths[3 * f + 2]]
    }
}
