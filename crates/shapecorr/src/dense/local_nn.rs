//! Nearest neighbours in a spectral embedding restricted to mesh neighbourhoods, for pairs of
//! meshes too large for the exact search of [`super::nn`] (`O(nA nB d)`: about 16 s for one
//! map between two 111,500-vertex meshes at `d = 100` on two cores).
//!
//! A pointwise map from a functional map is smooth almost everywhere: neighbouring vertices of
//! A go to neighbouring vertices of B. So A is covered by small cells (balls of a few edges
//! around seed vertices); each seed's image is found exactly among all of B, and every vertex
//! of the seed's cell is matched among the vertices of B within a ball around that image. A
//! vertex whose best candidate lies on the ball's outer ring (its true nearest neighbour may be
//! beyond) is searched again among all of B. The result is not guaranteed to be the exact
//! nearest neighbour: a vertex whose nearest neighbour jumps far from its cell's image (at the
//! seam of a flipped part) keeps the best one near it. The README reports the effect on the
//! full-resolution TOSCA cats split to 111,500 vertices.
//!
//! Conventions: rows are vertices; queries are the vertices of A (`nA x d`), points those of B
//! (`nB x d`); the result has length `nA`, entry `i` the row of B nearest to row `i` of A.
//! Memory `O((nA + nB) d)` plus the adjacency of both meshes.

use super::nn::nearest_rows;
use crate::geodesic::vertex_neighbors;
use crate::mesh::Mesh;
use faer::{Mat, MatRef};
use rayon::prelude::*;

/// The cells of A and the adjacency of B, built once per pair of meshes.
pub struct LocalSearch {
    /// Seed vertex of each cell of A.
    seeds: Vec<usize>,
    /// Vertices of A in each cell (the seed first).
    cells: Vec<Vec<usize>>,
    /// Edge neighbours of each vertex of B.
    adj_b: Vec<Vec<usize>>,
    /// Radius of the candidate balls on B, in edges.
    radius_b: usize,
    na: usize,
    nb: usize,
}

impl LocalSearch {
    /// Cells of A: balls of `cell_edges` edges grown greedily from the lowest unassigned
    /// vertex (through unassigned vertices only). Candidate balls on B have
    /// `2 cell_edges + 4` edges, scaled by the ratio of the meshes' edge lengths
    /// (`sqrt(nB / nA)` at equal areas).
    pub fn new(a: &Mesh, b: &Mesh, cell_edges: usize) -> LocalSearch {
        let (na, nb) = (a.num_vertices(), b.num_vertices());
        let adj_a = vertex_neighbors(na, &a.faces);
        let mut owner = vec![usize::MAX; na];
        let (mut seeds, mut cells) = (Vec::new(), Vec::new());
        let mut frontier = Vec::new();
        for s in 0..na {
            if owner[s] != usize::MAX {
                continue;
            }
            let c = seeds.len();
            owner[s] = c;
            let mut cell = vec![s];
            frontier.clear();
            frontier.push(s);
            for _ in 0..cell_edges {
                let mut next = Vec::new();
                for &u in &frontier {
                    for &v in &adj_a[u] {
                        if owner[v] == usize::MAX {
                            owner[v] = c;
                            cell.push(v);
                            next.push(v);
                        }
                    }
                }
                frontier = next;
            }
            seeds.push(s);
            cells.push(cell);
        }
        let scale = if na > 0 { (nb as f64 / na as f64).sqrt() } else { 1.0 };
        let radius_b = (((2 * cell_edges + 4) as f64) * scale).ceil().max(2.0) as usize;
        LocalSearch { seeds, cells, adj_b: vertex_neighbors(nb, &b.faces), radius_b, na, nb }
    }

    /// Number of cells of A.
    pub fn num_cells(&self) -> usize {
        self.seeds.len()
    }

    /// For each row of `queries` (the vertices of A, `nA x d`), a nearby-best row of `points`
    /// (the vertices of B, `nB x d`); see the module docs. Panics when the row counts do not
    /// match the meshes or the column counts differ (programming errors).
    pub fn nearest_rows(&self, points: MatRef<'_, f64>, queries: MatRef<'_, f64>) -> Vec<usize> {
        let na = self.na;
        assert_eq!(queries.nrows(), na, "LocalSearch: queries must be the vertices of A");
        assert_eq!(points.nrows(), self.nb, "LocalSearch: points must be the vertices of B");
        assert_eq!(points.ncols(), queries.ncols(), "LocalSearch: dimension mismatch");
        let d = queries.ncols();
        if self.nb == 0 {
            return Vec::new();
        }
        let seed_rows = Mat::from_fn(self.seeds.len(), d, |i, c| queries[(self.seeds[i], c)]);
        let seed_images = nearest_rows(points, seed_rows.as_ref());
        let r = self.radius_b;
        // Per cell: (vertex of A, candidate found, whether it lies on the ball's outer ring).
        let found: Vec<Vec<(usize, usize, bool)>> = self
            .cells
            .par_iter()
            .zip(seed_images.par_iter())
            .map_init(
                || vec![u32::MAX; self.nb],
                |hops, (cell, &centre)| {
                    // The ball of radius r around the seed's image, by breadth-first search.
                    let mut ball = vec![centre];
                    hops[centre] = 0;
                    let mut start = 0;
                    for h in 1..=r as u32 {
                        let end = ball.len();
                        for i in start..end {
                            for &w in &self.adj_b[ball[i]] {
                                if hops[w] == u32::MAX {
                                    hops[w] = h;
                                    ball.push(w);
                                }
                            }
                        }
                        start = end;
                    }
                    let sub_p = Mat::from_fn(ball.len(), d, |i, c| points[(ball[i], c)]);
                    let sub_q = Mat::from_fn(cell.len(), d, |i, c| queries[(cell[i], c)]);
                    let best = nearest_rows(sub_p.as_ref(), sub_q.as_ref());
                    let out = cell.iter().zip(&best).map(|(&v, &j)| (v, ball[j], hops[ball[j]] as usize == r)).collect();
                    for &w in &ball {
                        hops[w] = u32::MAX;
                    }
                    out
                },
            )
            .collect();
        let mut images = vec![0usize; na];
        let mut again = Vec::new();
        for (v, j, edge) in found.into_iter().flatten() {
            images[v] = j;
            if edge {
                again.push(v);
            }
        }
        if !again.is_empty() {
            let rows = Mat::from_fn(again.len(), d, |i, c| queries[(again[i], c)]);
            for (&v, j) in again.iter().zip(nearest_rows(points, rows.as_ref())) {
                images[v] = j;
            }
        }
        images
    }
}

#[cfg(test)]
mod tests {
    use super::LocalSearch;
    use crate::dense::nn::nearest_rows;
    use crate::shapes;
    use faer::Mat;

    /// On a smooth embedding (the coordinates themselves, a map that is the identity of a
    /// sphere), the local search equals the exact one; every vertex of A is in one cell.
    #[test]
    fn local_search_equals_the_exact_search_on_a_smooth_map() {
        let m = shapes::icosphere(3, 1.0);
        let n = m.num_vertices();
        let ls = LocalSearch::new(&m, &m, 2);
        let mut seen = vec![0; n];
        for c in &ls.cells {
            for &v in c {
                seen[v] += 1;
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
        assert!(ls.num_cells() > 10 && ls.num_cells() < n / 4, "{} cells", ls.num_cells());
        // Points: the positions, slightly rotated; queries: the positions.
        let (c, s) = (0.02f64.cos(), 0.02f64.sin());
        let p = Mat::from_fn(n, 3, |i, j| {
            let x = m.positions[i];
            [c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]][j]
        });
        let q = Mat::from_fn(n, 3, |i, j| m.positions[i][j]);
        assert_eq!(ls.nearest_rows(p.as_ref(), q.as_ref()), nearest_rows(p.as_ref(), q.as_ref()));
        // A smooth map far from the identity (the antipodal map): each cell's image is found
        // among all of B, so the cells follow it.
        let q = Mat::from_fn(n, 3, |i, j| -m.positions[i][j]);
        let exact = nearest_rows(p.as_ref(), q.as_ref());
        assert!(exact.iter().enumerate().filter(|&(i, &j)| i == j).count() == 0);
        assert_eq!(ls.nearest_rows(p.as_ref(), q.as_ref()), exact);
    }
}
