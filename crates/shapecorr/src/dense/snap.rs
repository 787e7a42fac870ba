//! Extrinsic refinement of a dense map by local rigid snapping (the whole pipeline's last
//! step; `correspond::CorrespondOptions::snap`).
//!
//! A spectral map's error is a smooth drift of a few edge lengths that the eigenbasis cannot
//! resolve. This step uses the shapes' positions instead. Each round, for every vertex `i` of A:
//!
//! 1. its patch `P(i)` (the vertices of A within `patch_rings` edges of `i`) is placed onto
//!    the images of its vertices by the best rigid motion (rotation `R_i`, translation `t_i`,
//!    least squares over the patch with equal weights; Horn's unit-quaternion solution, so
//!    `R_i` is a proper rotation): `x'_i = R_i x_i + t_i`;
//! 2. its new image is the vertex of B nearest to `x'_i` in space among those within
//!    `search_rings` edges of its current image (the current image wins ties).
//!
//! Both steps of a round use the images of the round before. The rounds stop early when no
//! image changes. A's positions are first scaled by `sqrt(area_B / area_A)` (a rigid motion
//! cannot absorb a difference of scale). The neighbourhoods are breadth-first searches on the
//! edge graphs, made per query, so memory is `O(V)` besides the meshes.
//!
//! Conventions: the map goes **from A to B** (`images[i]` is the 0-based vertex of B matched to
//! vertex `i` of A; length `nA`); positions are in each mesh's units; ring counts are edges
//! (graph hops), given for a mesh of [`SnapOptions::reference_vertices`] vertices and scaled by
//! `sqrt(n / reference_vertices)` on each mesh (rounded, at least 1), so that the
//! neighbourhoods keep about the same size on the surface at other resolutions.

use crate::error::{Error, Result};
use crate::geodesic::vertex_neighbors;
use crate::mesh::Mesh;
use rayon::prelude::*;

/// Options of [`snap`].
#[derive(Clone, Debug, PartialEq)]
pub struct SnapOptions {
    /// Rounds at most (0: the map is returned unchanged).
    pub rounds: usize,
    /// Radius of each vertex's patch on A, in edges (at `reference_vertices`).
    pub patch_rings: usize,
    /// Radius of the search on B around the current image, in edges (at `reference_vertices`).
    pub search_rings: usize,
    /// Vertex count at which the ring counts apply as given.
    pub reference_vertices: usize,
}

impl Default for SnapOptions {
    /// 8 rounds, patches of 2 rings, searches of 4 rings at 5,000 vertices (measured on the
    /// benchmark meshes; see the README's "Dense map", step 11).
    fn default() -> Self {
        SnapOptions { rounds: 8, patch_rings: 2, search_rings: 4, reference_vertices: 5000 }
    }
}

/// What [`snap`] returns.
#[derive(Clone, Debug)]
pub struct Snapped {
    /// The refined map from A to B (length `nA`, 0-based vertices of B).
    pub images: Vec<usize>,
    /// Images changed in each round that ran (the last is 0 when the rounds stopped early).
    pub changed: Vec<usize>,
    /// The ring counts used on A (patches) and on B (searches).
    pub rings: (usize, usize),
}

/// The ring count `rings` (given at `reference` vertices) for a mesh of `n` vertices.
pub fn scaled_rings(rings: usize, n: usize, reference: usize) -> usize {
    if rings == 0 {
        return 0;
    }
    let s = (n as f64 / reference.max(1) as f64).sqrt();
    ((rings as f64 * s).round() as usize).max(1)
}

/// Refines `images` (A to B) by local rigid snapping (see the module documentation).
/// Errors: `images` not of length `nA`, or holding a vertex outside B.
pub fn snap(a: &Mesh, b: &Mesh, images: &[usize], opts: &SnapOptions) -> Result<Snapped> {
    let (na, nb) = (a.num_vertices(), b.num_vertices());
    if images.len() != na {
        return Err(Error::InvalidArgument(format!("snap: the map has {} images but A has {na} vertices", images.len())));
    }
    if let Some((i, &j)) = images.iter().enumerate().find(|(_, &j)| j >= nb) {
        return Err(Error::InvalidArgument(format!("snap: vertex {i} of A is mapped to {j}, but B has {nb} vertices")));
    }
    let rings = (scaled_rings(opts.patch_rings, na, opts.reference_vertices), scaled_rings(opts.search_rings, nb, opts.reference_vertices));
    let mut current = images.to_vec();
    let mut changed = Vec::new();
    if opts.rounds == 0 || na == 0 {
        return Ok(Snapped { images: current, changed, rings });
    }
    let scale = (b.area() / a.area()).sqrt();
    let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
    let xa: Vec<[f64; 3]> = a.positions.iter().map(|p| [p[0] * scale, p[1] * scale, p[2] * scale]).collect();
    let yb = &b.positions;
    let ((na_nbrs, nb_nbrs), grid) = rayon::join(|| rayon::join(|| vertex_neighbors(na, &a.faces), || vertex_neighbors(nb, &b.faces)), || Grid::new(yb));
    let patches = Patches::new(&na_nbrs, rings.0);
    // Vertices whose patch holds an image changed in the round before (every vertex in the
    // first round): the others would find the same placement and the same image again, since
    // a patch's vertices are those within its rings (a symmetric relation).
    let mut active: Vec<usize> = (0..na).collect();
    for _ in 0..opts.rounds {
        let prev = &current;
        let moved: Vec<(usize, usize)> = active
            .par_iter()
            .map_init(
                || Ball::new(nb),
                |ball_b, &i| {
                    let target = placed(&xa, yb, prev, patches.of(i), i);
                    // The nearest vertex of B in space is the ball's nearest when the ball
                    // holds it (the usual case, found by a search that stops there);
                    // otherwise the whole ball is scanned.
                    let nearest = grid.nearest(yb, &target);
                    if nearest == prev[i] || ball_b.reaches(&nb_nbrs, prev[i], rings.1, nearest) {
                        return (i, nearest);
                    }
                    let mut best = (dist2(&target, &yb[prev[i]]), prev[i]);
                    for &j in ball_b.order() {
                        let d = dist2(&target, &yb[j]);
                        if d < best.0 {
                            best = (d, j);
                        }
                    }
                    (i, best.1)
                },
            )
            .filter(|&(i, j)| j != prev[i])
            .collect();
        changed.push(moved.len());
        if moved.is_empty() {
            break;
        }
        let mut flag = vec![false; na];
        for &(i, j) in &moved {
            current[i] = j;
            for &v in patches.of(i) {
                flag[v as usize] = true;
            }
        }
        active = (0..na).filter(|&i| flag[i]).collect();
    }
    Ok(Snapped { images: current, changed, rings })
}

/// Every vertex's patch (the vertices within `rings` edges, itself first, in breadth-first
/// order), kept for all rounds: `O(V p)` memory for patches of `p` vertices (19 on average
/// for 2 rings at 5,000 vertices, about 270 for the 9 rings of 111,500 vertices).
struct Patches {
    starts: Vec<usize>,
    members: Vec<u32>,
}

impl Patches {
    fn new(nbrs: &[Vec<usize>], rings: usize) -> Patches {
        let n = nbrs.len();
        // Two passes (the sizes, then the members written in place), so that the members are
        // held once.
        let lens: Vec<usize> = (0..n).into_par_iter().map_init(|| Ball::new(n), |ball, v| ball.around(nbrs, v, rings).len()).collect();
        let mut starts = Vec::with_capacity(n + 1);
        starts.push(0);
        for l in &lens {
            starts.push(starts.last().unwrap() + l);
        }
        let mut members = vec![0u32; starts[n]];
        let chunk = 1024;
        let mut slices = Vec::with_capacity(n.div_ceil(chunk));
        let mut rest = members.as_mut_slice();
        for c in 0..n.div_ceil(chunk) {
            let (lo, hi) = (c * chunk, ((c + 1) * chunk).min(n));
            let (head, tail) = rest.split_at_mut(starts[hi] - starts[lo]);
            slices.push((lo..hi, head));
            rest = tail;
        }
        slices.into_par_iter().for_each_init(
            || Ball::new(n),
            |ball, (range, out)| {
                let mut k = 0;
                for v in range {
                    for &w in ball.around(nbrs, v, rings) {
                        out[k] = w as u32;
                        k += 1;
                    }
                }
            },
        );
        Patches { starts, members }
    }

    fn of(&self, v: usize) -> &[u32] {
        &self.members[self.starts[v]..self.starts[v + 1]]
    }
}

/// The position of vertex `i` of A (positions `xa`) after the best rigid motion of its patch
/// onto the patch's images (`yb[images[v]]`).
fn placed(xa: &[[f64; 3]], yb: &[[f64; 3]], images: &[usize], patch: &[u32], i: usize) -> [f64; 3] {
    let n = patch.len() as f64;
    let (mut mx, mut my) = ([0.0; 3], [0.0; 3]);
    for &v in patch {
        let (x, y) = (&xa[v as usize], &yb[images[v as usize]]);
        for c in 0..3 {
            mx[c] += x[c];
            my[c] += y[c];
        }
    }
    for c in 0..3 {
        mx[c] /= n;
        my[c] /= n;
    }
    // Cross-covariance H[r][c] = sum (x - mx)_r (y - my)_c.
    let mut h = [[0.0; 3]; 3];
    for &v in patch {
        let (x, y) = (&xa[v as usize], &yb[images[v as usize]]);
        let dx = [x[0] - mx[0], x[1] - mx[1], x[2] - mx[2]];
        let dy = [y[0] - my[0], y[1] - my[1], y[2] - my[2]];
        for r in 0..3 {
            for c in 0..3 {
                h[r][c] += dx[r] * dy[c];
            }
        }
    }
    let rot = best_rotation(&h);
    let d = [xa[i][0] - mx[0], xa[i][1] - mx[1], xa[i][2] - mx[2]];
    let mut out = my;
    for r in 0..3 {
        for c in 0..3 {
            out[r] += rot[r][c] * d[c];
        }
    }
    out
}

/// The rotation `R` maximising `sum (y - my) . R (x - mx)` for the cross-covariance
/// `h[r][c] = sum (x - mx)_r (y - my)_c` (Horn 1987: the unit quaternion is the eigenvector of
/// the largest eigenvalue of a symmetric 4 x 4 matrix). Always a proper rotation; the identity
/// when `h` vanishes.
pub fn best_rotation(h: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let (sxx, sxy, sxz) = (h[0][0], h[0][1], h[0][2]);
    let (syx, syy, syz) = (h[1][0], h[1][1], h[1][2]);
    let (szx, szy, szz) = (h[2][0], h[2][1], h[2][2]);
    let mut n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (values, vectors) = jacobi4(&mut n);
    let top = (0..4).fold(0, |b, k| if values[k] > values[b] { k } else { b });
    let q = [vectors[0][top], vectors[1][top], vectors[2][top], vectors[3][top]];
    let norm = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    if !(norm > 0.0) || !norm.is_finite() {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let (w, x, y, z) = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm);
    [
        [w * w + x * x - y * y - z * z, 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), w * w - x * x + y * y - z * z, 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ]
}

/// Eigen-decomposition of a symmetric 4 x 4 matrix by cyclic Jacobi rotations (destroys `a`):
/// the eigenvalues and the eigenvectors as columns.
fn jacobi4(a: &mut [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0; 4]; 4];
    for (k, row) in v.iter_mut().enumerate() {
        row[k] = 1.0;
    }
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _sweep in 0..50 {
        let off: f64 = (0..4).flat_map(|p| ((p + 1)..4).map(move |q| (p, q))).map(|(p, q)| a[p][q] * a[p][q]).sum();
        if off.sqrt() <= 1e-15 * scale || off == 0.0 {
            break;
        }
        for p in 0..4 {
            for q in (p + 1)..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..4 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vp, vq) = (row[p], row[q]);
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

fn dist2(p: &[f64; 3], q: &[f64; 3]) -> f64 {
    let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// A uniform grid of points in space for exact nearest-neighbour queries (about one point per
/// cell; `O(n)` memory).
struct Grid {
    origin: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    /// Start of each cell's points in `points` (length cells + 1).
    starts: Vec<usize>,
    points: Vec<usize>,
}

impl Grid {
    fn new(p: &[[f64; 3]]) -> Grid {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for q in p {
            for c in 0..3 {
                lo[c] = lo[c].min(q[c]);
                hi[c] = hi[c].max(q[c]);
            }
        }
        if p.is_empty() {
            return Grid { origin: [0.0; 3], cell: 1.0, dims: [1; 3], starts: vec![0, 0], points: Vec::new() };
        }
        let extent: Vec<f64> = (0..3).map(|c| (hi[c] - lo[c]).max(0.0)).collect();
        let volume = extent.iter().map(|e| e.max(1e-12)).product::<f64>();
        // About one point per cell, at least 1e-12 of the largest extent.
        let largest = extent.iter().cloned().fold(0.0, f64::max);
        let cell = (volume / p.len() as f64).cbrt().max(largest * 1e-6).max(f64::MIN_POSITIVE);
        let dims = [0, 1, 2].map(|c| ((extent[c] / cell).floor() as usize + 1).min(1 << 10));
        let mut g = Grid { origin: lo, cell, dims, starts: Vec::new(), points: Vec::new() };
        let cells = dims[0] * dims[1] * dims[2];
        let of: Vec<usize> = p.iter().map(|q| g.index(g.cell_of(q))).collect();
        let mut starts = vec![0usize; cells + 1];
        for &c in &of {
            starts[c + 1] += 1;
        }
        for c in 0..cells {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut points = vec![0; p.len()];
        for (v, &c) in of.iter().enumerate() {
            points[fill[c]] = v;
            fill[c] += 1;
        }
        (g.starts, g.points) = (starts, points);
        g
    }

    fn cell_of(&self, q: &[f64; 3]) -> [usize; 3] {
        [0, 1, 2].map(|c| {
            let x = ((q[c] - self.origin[c]) / self.cell).floor();
            if x.is_nan() || x < 0.0 { 0 } else { (x as usize).min(self.dims[c] - 1) }
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The point of `p` (the points the grid was built from) nearest to `q` (the first in the
    /// grid's order among equals). Shells of cells around `q`'s cell are searched until no
    /// further cell can hold a nearer point: a cell `r + 1` cells away along an axis is at
    /// least `r` cell sizes away, also for `q` outside the grid.
    fn nearest(&self, p: &[[f64; 3]], q: &[f64; 3]) -> usize {
        let c = self.cell_of(q);
        let mut best = (f64::INFINITY, usize::MAX);
        let max_r = self.dims.iter().copied().max().unwrap_or(1);
        for r in 0..=max_r {
            let (x0, x1) = (c[0].saturating_sub(r), (c[0] + r).min(self.dims[0] - 1));
            let (y0, y1) = (c[1].saturating_sub(r), (c[1] + r).min(self.dims[1] - 1));
            let (z0, z1) = (c[2].saturating_sub(r), (c[2] + r).min(self.dims[2] - 1));
            for z in z0..=z1 {
                for y in y0..=y1 {
                    let on_shell_yz = z.abs_diff(c[2]) == r || y.abs_diff(c[1]) == r;
                    let mut x = x0;
                    while x <= x1 {
                        if on_shell_yz || x.abs_diff(c[0]) == r {
                            let cell = self.index([x, y, z]);
                            for &v in &self.points[self.starts[cell]..self.starts[cell + 1]] {
                                let d = dist2(q, &p[v]);
                                if d < best.0 || (d == best.0 && v < best.1) {
                                    best = (d, v);
                                }
                            }
                            x += 1;
                        } else {
                            // Inside the shell: jump to its far side.
                            x = c[0] + r;
                        }
                    }
                }
            }
            let reach = r as f64 * self.cell;
            if best.1 != usize::MAX && best.0 <= reach * reach {
                break;
            }
        }
        best.1
    }
}

/// Breadth-first balls on an edge graph, reusing one visit stamp per vertex.
struct Ball {
    stamp: Vec<u32>,
    current: u32,
    order: Vec<usize>,
}

impl Ball {
    fn new(n: usize) -> Ball {
        Ball { stamp: vec![0; n], current: 0, order: Vec::new() }
    }

    /// Whether `goal` lies within `rings` edges of `start`, by a breadth-first search that
    /// stops there; when it does not, [`Ball::order`] is then the whole ball.
    fn reaches(&mut self, nbrs: &[Vec<usize>], start: usize, rings: usize, goal: usize) -> bool {
        self.search(nbrs, start, rings, Some(goal))
    }

    /// The vertices of the last complete search, in breadth-first order.
    fn order(&self) -> &[usize] {
        &self.order
    }

    /// The vertices within `rings` edges of `start` (itself first), in breadth-first order.
    fn around(&mut self, nbrs: &[Vec<usize>], start: usize, rings: usize) -> &[usize] {
        self.search(nbrs, start, rings, None);
        &self.order
    }

    /// Breadth-first search from `start` to `rings` edges; true (stopping at once) when it
    /// meets `goal`.
    fn search(&mut self, nbrs: &[Vec<usize>], start: usize, rings: usize, goal: Option<usize>) -> bool {
        self.current = self.current.wrapping_add(1);
        if self.current == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.current = 1;
        }
        self.order.clear();
        self.order.push(start);
        self.stamp[start] = self.current;
        let (mut lo, mut hi) = (0, 1);
        for _ in 0..rings {
            for k in lo..hi {
                let v = self.order[k];
                for &w in &nbrs[v] {
                    if self.stamp[w] != self.current {
                        if Some(w) == goal {
                            return true;
                        }
                        self.stamp[w] = self.current;
                        self.order.push(w);
                    }
                }
            }
            (lo, hi) = (hi, self.order.len());
            if lo == hi {
                break;
            }
        }
        Some(start) == goal
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_z(t: f64) -> [[f64; 3]; 3] {
        [[t.cos(), -t.sin(), 0.0], [t.sin(), t.cos(), 0.0], [0.0, 0.0, 1.0]]
    }

    fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
        let mut m = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] = (0..3).map(|k| a[r][k] * b[k][c]).sum();
            }
        }
        m
    }

    #[test]
    fn best_rotation_recovers_a_rotation_of_a_point_set() {
        let rx = |t: f64| [[1.0, 0.0, 0.0], [0.0, t.cos(), -t.sin()], [0.0, t.sin(), t.cos()]];
        let truth = mul(&rot_z(0.7), &rx(-1.9));
        // A planar-ish patch (as a surface patch is) and a general one.
        for pts in [vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.01], [0.0, 1.0, -0.02], [0.7, 0.6, 0.0], [-0.4, 0.3, 0.02]], vec![[0.3, -1.0, 2.0], [1.0, 0.5, -0.5], [-1.0, 2.0, 0.25], [0.0, 0.0, 1.0]]] {
            let m = pts.iter().fold([0.0; 3], |s, p| [s[0] + p[0], s[1] + p[1], s[2] + p[2]]).map(|s| s / pts.len() as f64);
            let mut h = [[0.0; 3]; 3];
            for p in &pts {
                let d = [p[0] - m[0], p[1] - m[1], p[2] - m[2]];
                let y: Vec<f64> = (0..3).map(|r| (0..3).map(|c| truth[r][c] * d[c]).sum()).collect();
                for r in 0..3 {
                    for c in 0..3 {
                        h[r][c] += d[r] * y[c];
                    }
                }
            }
            let got = best_rotation(&h);
            for r in 0..3 {
                for c in 0..3 {
                    assert!((got[r][c] - truth[r][c]).abs() < 1e-9, "{got:?} against {truth:?}");
                }
            }
        }
        assert_eq!(best_rotation(&[[0.0; 3]; 3]), [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    }

    #[test]
    fn grid_nearest_is_the_plain_scan_inside_and_outside_the_points_box() {
        let mut rng = crate::util::Rng::new(4);
        // Points on a sphere (a surface, as the grid is used for) and on a flat square (a box
        // of zero depth).
        let sphere: Vec<[f64; 3]> = (0..3000).map(|_| {
            let v = [rng.normal(), rng.normal(), rng.normal()];
            let n = dist2(&v, &[0.0; 3]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        }).collect();
        let flat: Vec<[f64; 3]> = (0..500).map(|_| [rng.uniform(), rng.uniform(), 0.0]).collect();
        for pts in [sphere, flat] {
            let g = Grid::new(&pts);
            for k in 0..400 {
                let s = if k % 4 == 0 { 3.0 } else { 1.1 };
                let q = [s * (rng.uniform() - 0.5) * 2.0, s * (rng.uniform() - 0.5) * 2.0, s * (rng.uniform() - 0.5) * 2.0];
                let plain = (0..pts.len()).min_by(|&x, &y| dist2(&q, &pts[x]).total_cmp(&dist2(&q, &pts[y]))).unwrap();
                assert_eq!(g.nearest(&pts, &q), plain, "query {q:?}");
            }
        }
    }

    #[test]
    fn ball_search_reaches_exactly_the_vertices_within_its_rings() {
        // A path graph 0 - 1 - ... - 9.
        let nbrs: Vec<Vec<usize>> = (0..10).map(|v: usize| [v.checked_sub(1), (v + 1 < 10).then_some(v + 1)].into_iter().flatten().collect()).collect();
        let mut ball = Ball::new(10);
        assert_eq!(ball.around(&nbrs, 4, 2), &[4, 3, 5, 2, 6]);
        assert!(ball.reaches(&nbrs, 4, 2, 6) && ball.reaches(&nbrs, 4, 0, 4));
        assert!(!ball.reaches(&nbrs, 4, 2, 7));
        assert_eq!(ball.order(), &[4, 3, 5, 2, 6]);
    }

    #[test]
    fn ring_counts_scale_with_the_square_root_of_the_vertex_count() {
        assert_eq!(scaled_rings(2, 5000, 5000), 2);
        assert_eq!(scaled_rings(2, 111_500, 5000), 9);
        assert_eq!(scaled_rings(4, 300, 5000), 1);
        assert_eq!(scaled_rings(0, 5000, 5000), 0);
    }
}
