//! Triangle meshes and their topological checks.
//!
//! Conventions: vertex positions are `f64` triples in the file's length unit; faces are
//! triples of **0-based** vertex indices, counter-clockwise seen from outside for a
//! consistently oriented mesh. Nothing here requires manifoldness: awkward meshes load and
//! the operations that cannot handle them say so.

use crate::error::{Error, Result};
use std::collections::HashMap;

/// A triangle mesh: `positions` is `V x 3`, `faces` is `F x 3` (0-based indices).
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f64; 3]>,
    pub faces: Vec<[usize; 3]>,
}

/// Summary of a mesh's geometry and topology, as printed by `shapecorr info`.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshStats {
    pub vertices: usize,
    pub faces: usize,
    /// Total surface area (sum of triangle areas), in squared length units.
    pub area: f64,
    /// Connected components of the vertex graph; a vertex used by no face is a component of its own.
    pub components: usize,
    /// Undirected edges used by exactly one face.
    pub boundary_edges: usize,
    /// Undirected edges used by three or more faces.
    pub non_manifold_edges: usize,
    /// Faces with a repeated vertex index or an area below `1e-14 * (longest edge)^2`.
    pub degenerate_faces: usize,
    /// Vertices whose position is bit-identical to that of a vertex with a smaller index.
    pub duplicate_vertices: usize,
}

/// Hash key of a position: its bits, with -0.0 normalised to +0.0 so the two zeros compare equal.
#[inline]
pub(crate) fn position_key(p: &[f64; 3]) -> [u64; 3] {
    [(p[0] + 0.0).to_bits(), (p[1] + 0.0).to_bits(), (p[2] + 0.0).to_bits()]
}

#[inline]
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline]
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

impl Mesh {
    /// Builds a mesh, checking that every coordinate is finite and every index is in range.
    pub fn new(positions: Vec<[f64; 3]>, faces: Vec<[usize; 3]>) -> Result<Mesh> {
        if let Some((i, p)) = positions.iter().enumerate().find(|(_, p)| !p.iter().all(|c| c.is_finite())) {
            return Err(Error::InvalidArgument(format!("vertex {i} has a non-finite coordinate {p:?}")));
        }
        let n = positions.len();
        if let Some((f, t)) = faces.iter().enumerate().find(|(_, t)| t.iter().any(|&v| v >= n)) {
            return Err(Error::InvalidArgument(format!(
                "face {f} has vertex index out of range {t:?} (mesh has {n} vertices)"
            )));
        }
        Ok(Mesh { positions, faces })
    }

    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// Area of face `f` (half the norm of the edge cross product).
    pub fn face_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.faces[f];
        let p = &self.positions;
        0.5 * norm(cross(sub(p[b], p[a]), sub(p[c], p[a])))
    }

    /// Areas of all faces, length `F`.
    pub fn face_areas(&self) -> Vec<f64> {
        (0..self.faces.len()).map(|f| self.face_area(f)).collect()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        self.face_areas().iter().sum()
    }

    /// Whether face `f` is degenerate: a repeated index, or area below `1e-14 * (longest edge)^2`.
    pub fn is_degenerate_face(&self, f: usize) -> bool {
        let [a, b, c] = self.faces[f];
        if a == b || b == c || a == c {
            return true;
        }
        let p = &self.positions;
        let l2 = dot(sub(p[a], p[b]), sub(p[a], p[b]))
            .max(dot(sub(p[b], p[c]), sub(p[b], p[c])))
            .max(dot(sub(p[c], p[a]), sub(p[c], p[a])));
        self.face_area(f) <= 1e-14 * l2
    }

    /// Index of the first degenerate face, if any.
    pub fn first_degenerate_face(&self) -> Option<usize> {
        (0..self.faces.len()).find(|&f| self.is_degenerate_face(f))
    }

    /// Undirected edges `(i, j)` with `i < j`, each with the number of faces using it, sorted.
    /// Faces with a repeated vertex index are left out.
    pub fn edge_face_counts(&self) -> Vec<((usize, usize), usize)> {
        let mut e: Vec<(usize, usize)> = Vec::with_capacity(self.faces.len() * 3);
        for t in &self.faces {
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                continue; // a face with a repeated index has no proper edges
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                e.push((a.min(b), a.max(b)));
            }
        }
        e.sort_unstable();
        let mut out: Vec<((usize, usize), usize)> = Vec::new();
        for x in e {
            match out.last_mut() {
                Some((y, c)) if *y == x => *c += 1,
                _ => out.push((x, 1)),
            }
        }
        out
    }

    /// Connected-component label of every vertex (labels `0..count`, in order of the smallest
    /// vertex of each component) and the number of components. A vertex used by no face is a
    /// component of its own.
    pub fn components(&self) -> (Vec<usize>, usize) {
        let n = self.positions.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for t in &self.faces {
            for k in 1..3 {
                let (a, b) = (find(&mut parent, t[0]), find(&mut parent, t[k]));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        let mut label = vec![usize::MAX; n];
        let mut count = 0;
        for v in 0..n {
            let r = find(&mut parent, v);
            if label[r] == usize::MAX {
                label[r] = count;
                count += 1;
            }
            label[v] = label[r];
        }
        (label, count)
    }

    /// Number of vertices that no face uses.
    pub fn unreferenced_vertices(&self) -> usize {
        let mut used = vec![false; self.positions.len()];
        for t in &self.faces {
            for &v in t {
                used[v] = true;
            }
        }
        used.iter().filter(|u| !**u).count()
    }

    /// Geometry and topology summary.
    pub fn stats(&self) -> MeshStats {
        let edges = self.edge_face_counts();
        let mut seen: HashMap<[u64; 3], usize> = HashMap::with_capacity(self.positions.len());
        let mut duplicate_vertices = 0;
        for (i, p) in self.positions.iter().enumerate() {
            if seen.insert(position_key(p), i).is_some() {
                duplicate_vertices += 1;
            }
        }
        MeshStats {
            vertices: self.positions.len(),
            faces: self.faces.len(),
            area: self.area(),
            components: self.components().1,
            boundary_edges: edges.iter().filter(|(_, c)| *c == 1).count(),
            non_manifold_edges: edges.iter().filter(|(_, c)| *c > 2).count(),
            degenerate_faces: (0..self.faces.len()).filter(|&f| self.is_degenerate_face(f)).count(),
            duplicate_vertices,
        }
    }

    /// Area-weighted vertex normals (not normalised: each is the sum of twice the areas times
    /// the unit normals of the faces around the vertex), length `V`.
    pub fn vertex_normals(&self) -> Vec<[f64; 3]> {
        let mut n = vec![[0.0; 3]; self.positions.len()];
        for t in &self.faces {
            let p = &self.positions;
            let c = cross(sub(p[t[1]], p[t[0]]), sub(p[t[2]], p[t[0]]));
            for &v in t {
                for k in 0..3 {
                    n[v][k] += c[k];
                }
            }
        }
        n
    }

    /// Axis-aligned bounding box `(min, max)`; `None` for a mesh without vertices.
    pub fn bounding_box(&self) -> Option<([f64; 3], [f64; 3])> {
        let first = *self.positions.first()?;
        let mut lo = first;
        let mut hi = first;
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Checks what the Laplace-Beltrami operator needs: at least one face, no degenerate face,
    /// every vertex used by a face. `operation` names the caller in the error.
    pub fn require_laplacian_ready(&self, operation: &'static str) -> Result<()> {
        if self.faces.is_empty() {
            return Err(Error::mesh(operation, "the mesh has no faces"));
        }
        if let Some(f) = self.first_degenerate_face() {
            let count = (0..self.faces.len()).filter(|&g| self.is_degenerate_face(g)).count();
            return Err(Error::mesh(
                operation,
                format!(
                    "{count} degenerate (zero-area or repeated-index) face(s), the first is face {f} {:?}; \
                     cotangent weights are undefined there",
                    self.faces[f]
                ),
            ));
        }
        let unref = self.unreferenced_vertices();
        if unref > 0 {
            return Err(Error::mesh(
                operation,
                format!("{unref} vertex/vertices used by no face (zero mass); remove isolated vertices first"),
            ));
        }
        Ok(())
    }

    /// Angle defect at every vertex (length `V`, radians): `2 pi - sum of incident corner angles`
    /// for interior vertices and `pi - sum` for boundary vertices. By the discrete Gauss-Bonnet
    /// theorem it sums to `2 pi * Euler characteristic`.
    pub fn angle_defects(&self) -> Vec<f64> {
        let n = self.positions.len();
        let mut on_boundary = vec![false; n];
        for ((a, b), c) in self.edge_face_counts() {
            if c == 1 {
                on_boundary[a] = true;
                on_boundary[b] = true;
            }
        }
        let mut d: Vec<f64> = on_boundary.iter().map(|&b| if b { std::f64::consts::PI } else { std::f64::consts::TAU }).collect();
        let p = &self.positions;
        for t in &self.faces {
            for k in 0..3 {
                let u = sub(p[t[(k + 1) % 3]], p[t[k]]);
                let v = sub(p[t[(k + 2) % 3]], p[t[k]]);
                d[t[k]] -= norm(cross(u, v)).atan2(dot(u, v));
            }
        }
        d
    }

    /// Euler characteristic `V - E + F`.
    pub fn euler_characteristic(&self) -> i64 {
        self.positions.len() as i64 - self.edge_face_counts().len() as i64 + self.faces.len() as i64
    }

    /// The same mesh with vertex `i` moved to index `perm[i]` (a permutation of `0..V`).
    pub fn permuted(&self, perm: &[usize]) -> Mesh {
        assert_eq!(perm.len(), self.positions.len());
        let mut positions = vec![[0.0; 3]; perm.len()];
        for (i, &p) in perm.iter().enumerate() {
            positions[p] = self.positions[i];
        }
        let faces = self.faces.iter().map(|t| [perm[t[0]], perm[t[1]], perm[t[2]]]).collect();
        Mesh { positions, faces }
    }
}
