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
//!
//! [`Rings`] is the search of the extension's steps (`zoomout::zoomout_tracked`), for meshes of
//! any size: each query is sought in balls on B around given starts (its image of the step
//! before, its cell seed's image), moving while the best lies on a ball's outer ring.

use super::nn::nearest_rows;
use crate::geodesic::{vertex_neighbors, Ball};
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
        let (seeds, cells) = cells_of(a, cell_edges);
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

/// Cells of `a`: balls of `cell_edges` edges grown greedily from the lowest unassigned vertex
/// (through unassigned vertices only). Returns each cell's seed and its vertices (the seed
/// first); every vertex lies in exactly one cell.
pub fn cells_of(a: &Mesh, cell_edges: usize) -> (Vec<usize>, Vec<Vec<usize>>) {
    let na = a.num_vertices();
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
    (seeds, cells)
}

/// The vertices of B within `hops` edges of each vertex, for [`Rings::nearest_rows`]: a
/// nearest-neighbour search that follows a map already close to its answer.
pub struct Rings {
    /// CSR of each vertex's ball, sorted by hops (the vertex itself first).
    offsets: Vec<usize>,
    members: Vec<u32>,
    /// Per vertex: how many members lie within `hops - 1` edges (the ball's interior).
    interior: Vec<u32>,
    nb: usize,
}

impl Rings {
    /// Balls of `hops` (at least 1) edges around every vertex of `b`. Memory: the total ball
    /// size, about `3 hops (hops + 1) nB` entries on a regular triangle mesh.
    pub fn new(b: &Mesh, hops: usize) -> Rings {
        let nb = b.num_vertices();
        let adj = vertex_neighbors(nb, &b.faces);
        let hops = hops.max(1);
        let balls: Vec<(Vec<u32>, u32)> = (0..nb)
            .into_par_iter()
            .map_init(
                || Ball::new(nb),
                |ball, v| {
                    let members = ball.around(&adj, v, hops).iter().map(|&w| w as u32).collect();
                    (members, ball.inner() as u32)
                },
            )
            .collect();
        let mut offsets = Vec::with_capacity(nb + 1);
        offsets.push(0);
        let mut members = Vec::with_capacity(balls.iter().map(|b| b.0.len()).sum());
        let mut interior = Vec::with_capacity(nb);
        for (ball, inner) in balls {
            members.extend_from_slice(&ball);
            offsets.push(members.len());
            interior.push(inner);
        }
        Rings { offsets, members, interior, nb }
    }

    /// For each query `i` (the first `d` entries of `queries[i * stride..]`, `nA` of them), a
    /// vertex of B whose point (`points[j * d..(j + 1) * d]`, row-major, `nB` rows) is nearest
    /// to it within the ball around `start[i]`; while the best lies on the ball's outer ring,
    /// the search moves to the ball around it (at most `max_moves` times), so the answer is a
    /// local minimum of the distance over the mesh of B, usually the nearest neighbour when
    /// `start` is close to it. Ties go to the lower vertex. `O(nA ball d)` instead of the exact
    /// search's `O(nA nB d)`. Panics when the lengths do not match (programming errors).
    pub fn nearest_rows(&self, points: &[f64], d: usize, queries: &[f64], stride: usize, start: &[usize], max_moves: usize) -> Vec<usize> {
        self.nearest_rows_from(points, d, queries, stride, start, None, max_moves)
    }

    /// [`Rings::nearest_rows`], each query searched from `start[i]` and, when given and
    /// different, from `also[i]` too; the better answer is kept (ties: the lower vertex).
    #[allow(clippy::too_many_arguments)]
    pub fn nearest_rows_from(&self, points: &[f64], d: usize, queries: &[f64], stride: usize, start: &[usize], also: Option<&[usize]>, max_moves: usize) -> Vec<usize> {
        assert_eq!(points.len(), self.nb * d, "Rings: points must be the vertices of B");
        assert!(stride >= d && queries.len() >= start.len() * stride, "Rings: one query per start");
        assert!(also.is_none_or(|x| x.len() == start.len()), "Rings: one second start per query");
        start
            .par_iter()
            .enumerate()
            .map(|(i, &s)| {
                let q = &queries[i * stride..i * stride + d];
                let first = self.walk(points, d, q, s, max_moves);
                match also {
                    Some(x) if x[i] != s => {
                        let second = self.walk(points, d, q, x[i], max_moves);
                        if second.0 < first.0 || (second.0 == first.0 && second.1 < first.1) { second.1 } else { first.1 }
                    }
                    _ => first.1,
                }
            })
            .collect()
    }

    /// The search of [`Rings::nearest_rows`] for one query `q` from `start`: (squared
    /// distance, vertex).
    fn walk(&self, points: &[f64], d: usize, q: &[f64], start: usize, max_moves: usize) -> (f64, usize) {
        let mut centre = start;
        let mut best = (f64::INFINITY, centre);
        for _ in 0..=max_moves {
            let ball = &self.members[self.offsets[centre]..self.offsets[centre + 1]];
            let mut at = 0;
            for (m, &w) in ball.iter().enumerate() {
                let row = &points[w as usize * d..(w as usize + 1) * d];
                let dist = squared_distance(row, q);
                if dist < best.0 || (dist == best.0 && (w as usize) < best.1) {
                    best = (dist, w as usize);
                    at = m;
                }
            }
            if best.1 == centre || at < self.interior[centre] as usize {
                break;
            }
            centre = best.1;
        }
        best
    }
}

/// `|a - b|^2`, in four independent sums (so that the loop vectorises).
fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            let t = x[l] - y[l];
            acc[l] += t * t;
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += (x - y) * (x - y);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::{LocalSearch, Rings};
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

    /// The ring search finds the exact nearest neighbour of a smooth embedding from starts
    /// inside its ball and, by moving, from starts several balls away; a start at the answer
    /// stays there.
    #[test]
    fn ring_search_follows_a_smooth_embedding_to_the_nearest_neighbour() {
        let m = shapes::icosphere(3, 1.0);
        let n = m.num_vertices();
        let rings = Rings::new(&m, 2);
        // Each ball holds the vertex first, then its 1-ring, then the 2-ring.
        for v in [0, n / 3, n - 1] {
            let ball = &rings.members[rings.offsets[v]..rings.offsets[v + 1]];
            assert_eq!(ball[0] as usize, v);
            assert!(ball.len() >= 13 && (rings.interior[v] as usize) < ball.len(), "ball {} interior {}", ball.len(), rings.interior[v]);
        }
        let (c, s) = (0.05f64.cos(), 0.05f64.sin());
        let p = Mat::from_fn(n, 3, |i, j| {
            let x = m.positions[i];
            [c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]][j]
        });
        let q = Mat::from_fn(n, 3, |i, j| m.positions[i][j]);
        let exact = nearest_rows(p.as_ref(), q.as_ref());
        let points: Vec<f64> = (0..n).flat_map(|i| (0..3).map(move |j| (i, j))).map(|(i, j)| p[(i, j)]).collect();
        let queries: Vec<f64> = (0..n).flat_map(|i| m.positions[i]).collect();
        // Starts at the answer, at the identity (a few edges off: the rotation is 0.05 rad on
        // the unit sphere, edges about 0.08) and at a far vertex (moves needed).
        assert_eq!(rings.nearest_rows(&points, 3, &queries, 3, &exact, 0), exact);
        let identity: Vec<usize> = (0..n).collect();
        assert_eq!(rings.nearest_rows(&points, 3, &queries, 3, &identity, 8), exact);
        // A start 4 edges from the answer, each edge to the 1-ring vertex farthest from it.
        let dist = |a: usize, b: usize| (0..3).map(|k| (m.positions[a][k] - m.positions[b][k]).powi(2)).sum::<f64>();
        let far: Vec<usize> = exact
            .iter()
            .map(|&j| {
                let mut v = j;
                for _ in 0..4 {
                    let ring = &rings.members[rings.offsets[v] + 1..rings.offsets[v] + rings.interior[v] as usize];
                    v = ring.iter().map(|&w| w as usize).max_by(|&x, &y| dist(x, j).total_cmp(&dist(y, j))).unwrap();
                }
                v
            })
            .collect();
        let found = rings.nearest_rows(&points, 3, &queries, 3, &far, 8);
        assert_eq!(found, exact);
        // Without moves, a start outside the ball cannot reach the answer.
        assert_ne!(rings.nearest_rows(&points, 3, &queries, 3, &far, 0), exact);
        // The query's stride may exceed its dimension (the leading coordinates are used).
        let padded: Vec<f64> = (0..n).flat_map(|i| [m.positions[i][0], m.positions[i][1], m.positions[i][2], 7.0]).collect();
        assert_eq!(rings.nearest_rows(&points, 3, &padded, 4, &identity, 8), exact);
    }
}
