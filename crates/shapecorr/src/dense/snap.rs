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
//! 2. its new image is the vertex `j` of B with the lowest score `|x'_i - y_j|^2 +
//!    normal_weight * area_B * |R_i n_i - n_j|^2` (unit vertex normals; B's are flipped when
//!    they face away from A's turned normals over the first round's placements) among those
//!    within `search_rings` edges of its current image, which stays when none scores lower.
//!
//! Both steps of a round use the images of the round before. The rounds stop early when no
//! image changes. A's positions are first scaled by `sqrt(area_B / area_A)` (a rigid motion
//! cannot absorb a difference of scale).
//!
//! Cost: the patches are kept (`O(V p)` memory for patches of `p` vertices; patches of more
//! than `max_patch` vertices are thinned to that many, evenly spaced in breadth-first order,
//! which large meshes need: 3 rings become 14 at 111,500 vertices, about 630 vertices); a round
//! recomputes only the vertices whose patch holds an image that changed in the round before;
//! the search takes the vertices of B within the current image's score of `x'_i` in space (a
//! uniform grid), best first, and the first that a breadth-first search from the image
//! reaches within `search_rings` edges is the answer (the ball's best, up to exact ties of
//! score), so a ball is rarely searched whole.
//!
//! Conventions: the map goes **from A to B** (`images[i]` is the 0-based vertex of B matched to
//! vertex `i` of A; length `nA`); positions are in each mesh's units; ring counts are edges
//! (graph hops), given for a mesh of [`SnapOptions::reference_vertices`] vertices and scaled by
//! `sqrt(n / reference_vertices)` on each mesh (rounded, at least 1), so that the
//! neighbourhoods keep about the same size on the surface at other resolutions.

use crate::error::{Error, Result};
use crate::geodesic::{vertex_neighbors, Ball};
use crate::mesh::{dot, sub, Mesh};
use crate::util::group_by_key;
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
    /// Weight of the normals in the search, in units of B's area: a vertex `j` of B scores
    /// `|x'_i - y_j|^2 + normal_weight * area_B * |R_i n_i - n_j|^2` (unit vertex normals,
    /// `n_i` of A turned by its patch's rotation). 0: positions only.
    pub normal_weight: f64,
    /// Vertex count at which the ring counts apply as given.
    pub reference_vertices: usize,
    /// Patches of more vertices are thinned to this many, evenly spaced in breadth-first
    /// order (the vertex itself first), which keeps their spread over the rings (at least 4).
    pub max_patch: usize,
}

impl Default for SnapOptions {
    /// 8 rounds, patches of 3 rings (about 37 vertices at 5,000 vertices; 0.27% of TOSCA_r's
    /// vertices have more than 64, at most 92), searches of 4 rings at 5,000 vertices, normal
    /// weight 0.002, patches of at most 64 vertices (measured on the benchmark meshes; see the
    /// README's "Dense map", step 11).
    fn default() -> Self {
        SnapOptions { rounds: 8, patch_rings: 3, search_rings: 4, normal_weight: 0.002, reference_vertices: 5000, max_patch: 64 }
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
/// Errors: `images` not of length `nA`, or holding a vertex outside B; a normal weight that is
/// negative, infinite or NaN.
pub fn snap(a: &Mesh, b: &Mesh, images: &[usize], opts: &SnapOptions) -> Result<Snapped> {
    let (na, nb) = (a.num_vertices(), b.num_vertices());
    check_map("snap", images, na, nb)?;
    let rings = (scaled_rings(opts.patch_rings, na, opts.reference_vertices), scaled_rings(opts.search_rings, nb, opts.reference_vertices));
    let mut current = images.to_vec();
    let mut changed = Vec::new();
    if opts.rounds == 0 || na == 0 {
        return Ok(Snapped { images: current, changed, rings });
    }
    check_normal_weight("snap", opts.normal_weight)?;
    let xa = scaled_to_area_of(a, b);
    let yb = &b.positions;
    let (na_normals, mut nb_normals) = (unit_normals(a), unit_normals(b));
    let wn = opts.normal_weight * b.area();
    let ((na_nbrs, nb_nbrs), grid) = rayon::join(|| rayon::join(|| vertex_neighbors(na, &a.faces), || vertex_neighbors(nb, &b.faces)), || Grid::new(yb));
    let patches = Patches::new(&na_nbrs, rings.0, opts.max_patch.max(4));
    let owners = patches.owners();
    // Vertices whose patch holds an image changed in the round before (every vertex in the
    // first round): the others would find the same placement and the same image again.
    let mut active: Vec<usize> = (0..na).collect();
    for round in 0..opts.rounds {
        let prev = &current;
        let placements: Vec<([f64; 3], [f64; 3])> = active.par_iter().map(|&i| placed(&xa, &na_normals, yb, prev, patches.of(i), i)).collect();
        if round == 0 && wn > 0.0 {
            orient_like(&mut nb_normals, active.iter().zip(&placements).map(|(&i, (_, n))| (n, prev[i])));
        }
        let search = BallSearch { yb, nbrs: &nb_nbrs, normals: &nb_normals, grid: &grid, normal_weight: wn, rings: rings.1 };
        let moved: Vec<(usize, usize)> = active
            .par_iter()
            .zip(placements.par_iter())
            .map_init(|| SearchScratch::new(nb), |scratch, (&i, (x, n))| (i, search.best(scratch, x, n, prev[i])))
            .filter(|&(i, j)| j != prev[i])
            .collect();
        changed.push(moved.len());
        if moved.is_empty() {
            break;
        }
        let mut flag = vec![false; na];
        for &(i, j) in &moved {
            current[i] = j;
            for &v in owners.of(i) {
                flag[v as usize] = true;
            }
        }
        active = (0..na).filter(|&i| flag[i]).collect();
    }
    Ok(Snapped { images: current, changed, rings })
}

/// The search on B of the snap and of the ARAP step ([`super::arap`]): for a placed point `x`
/// with normal `n`, the vertex `j` of B with the lowest score `|x - y_j|^2 + normal_weight *
/// |n - n_j|^2` within `rings` edges of the current image, which stays unless one scores
/// strictly lower (ties: the lower vertex).
pub(crate) struct BallSearch<'m> {
    pub yb: &'m [[f64; 3]],
    pub nbrs: &'m [Vec<usize>],
    pub normals: &'m [[f64; 3]],
    pub grid: &'m Grid,
    /// Already in B's squared length units.
    pub normal_weight: f64,
    pub rings: usize,
}

/// Per-thread buffers of [`BallSearch::best`].
pub(crate) struct SearchScratch {
    ball: Ball,
    near: Vec<usize>,
    scored: Vec<(f64, usize)>,
}

impl SearchScratch {
    pub(crate) fn new(nb: usize) -> SearchScratch {
        SearchScratch { ball: Ball::new(nb), near: Vec::new(), scored: Vec::new() }
    }
}

impl BallSearch<'_> {
    /// The new image of a vertex placed at `x` with normal `n` whose current image is `image`.
    pub(crate) fn best(&self, s: &mut SearchScratch, x: &[f64; 3], n: &[f64; 3], image: usize) -> usize {
        let score = |j: usize| dist2(x, &self.yb[j]) + self.normal_weight * dist2(n, &self.normals[j]);
        // The ball's best vertex scores below the current image, so it lies within that score
        // of the placed point in space (a grid query). The best of those is the answer when
        // the ball holds it (a search from the image that stops there); otherwise that search
        // has covered the whole ball, and the best of those it marked is.
        let here = score(image);
        s.near.clear();
        self.grid.within(self.yb, x, here, &mut s.near);
        s.scored.clear();
        s.scored.extend(s.near.iter().map(|&j| (score(j), j)).filter(|&(f, _)| f < here));
        let Some(first) = lowest(s.scored.iter().copied()) else {
            return image;
        };
        if s.ball.reaches(self.nbrs, image, self.rings, first) {
            return first;
        }
        let ball = &s.ball;
        lowest(s.scored.iter().copied().filter(|&(_, j)| ball.holds(j))).unwrap_or(image)
    }
}

/// The vertex of the lowest score among `(score, vertex)` (ties: the lower vertex).
fn lowest(scored: impl Iterator<Item = (f64, usize)>) -> Option<usize> {
    scored.reduce(|p, q| if q.0 < p.0 || (q.0 == p.0 && q.1 < p.1) { q } else { p }).map(|(_, j)| j)
}

/// Every vertex's patch (the vertices within `rings` edges, itself first, in breadth-first
/// order; thinned to `max` evenly spaced ones when larger), kept for all rounds: `O(V p)`
/// memory for patches of `p` vertices (37 on average for 3 rings at 5,000 vertices; at most
/// `max`).
struct Patches {
    starts: Vec<usize>,
    members: Vec<u32>,
}

impl Patches {
    fn new(nbrs: &[Vec<usize>], rings: usize, max: usize) -> Patches {
        let n = nbrs.len();
        // Two passes (the sizes, then the members written in place), so that the members are
        // held once.
        let lens: Vec<usize> = (0..n).into_par_iter().map_init(|| Ball::new(n), |ball, v| ball.around(nbrs, v, rings).len().min(max)).collect();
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
                    let all = ball.around(nbrs, v, rings);
                    let m = all.len().min(max);
                    for t in 0..m {
                        out[k] = all[t * all.len() / m] as u32;
                        k += 1;
                    }
                }
            },
        );
        Patches { starts, members }
    }

    /// The transposed relation: for each vertex, the vertices whose patch holds it.
    fn owners(&self) -> Patches {
        let n = self.starts.len() - 1;
        let (starts, members) = group_by_key(n, (0..n).flat_map(|v| self.of(v).iter().map(move |&m| (m as usize, v as u32))));
        Patches { starts, members }
    }

    fn of(&self, v: usize) -> &[u32] {
        &self.members[self.starts[v]..self.starts[v + 1]]
    }
}

/// The position of vertex `i` of A (positions `xa`, unit normals `na`) after the best rigid
/// motion of its patch onto the patch's images (`yb[images[v]]`), and its normal turned by it.
/// Checks that `images` is a map from A (`na` vertices) to B (`nb`): one image per vertex of A,
/// each a vertex of B. `step` names the caller in the error.
pub(crate) fn check_map(step: &str, images: &[usize], na: usize, nb: usize) -> Result<()> {
    if images.len() != na {
        return Err(Error::InvalidArgument(format!("{step}: the map has {} images but A has {na} vertices", images.len())));
    }
    if let Some((i, &j)) = images.iter().enumerate().find(|(_, &j)| j >= nb) {
        return Err(Error::InvalidArgument(format!("{step}: vertex {i} of A is mapped to {j}, but B has {nb} vertices")));
    }
    Ok(())
}

/// Checks a weight of the normals in the search (finite, at least 0).
pub(crate) fn check_normal_weight(step: &str, w: f64) -> Result<()> {
    if !(w >= 0.0 && w.is_finite()) {
        return Err(Error::InvalidArgument(format!("{step}: normal weight {w} (must be a finite number >= 0)")));
    }
    Ok(())
}

/// A's positions scaled by sqrt(area of B / area of A) (unscaled when that is not a finite
/// positive number), so that distances on A compare with those on B.
pub(crate) fn scaled_to_area_of(a: &Mesh, b: &Mesh) -> Vec<[f64; 3]> {
    let scale = (b.area() / a.area()).sqrt();
    let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
    a.positions.iter().map(|p| [p[0] * scale, p[1] * scale, p[2] * scale]).collect()
}

fn placed(xa: &[[f64; 3]], na: &[[f64; 3]], yb: &[[f64; 3]], images: &[usize], patch: &[u32], i: usize) -> ([f64; 3], [f64; 3]) {
    let (rot, mx, my) = rigid_fit(patch.iter().map(|&v| (&xa[v as usize], &yb[images[v as usize]])));
    let d = [xa[i][0] - mx[0], xa[i][1] - mx[1], xa[i][2] - mx[2]];
    let (mut out, mut normal) = (my, [0.0; 3]);
    for r in 0..3 {
        for c in 0..3 {
            out[r] += rot[r][c] * d[c];
            normal[r] += rot[r][c] * na[i][c];
        }
    }
    (out, normal)
}

/// The best rigid motion taking the points `x` onto the points `y` (paired, in order; least
/// squares with equal weights): the rotation `R` of [`best_rotation`] and the means `mx`, `my`,
/// so that `x` goes to `R (x - mx) + my`. The identity rotation for fewer than 2 points.
pub(crate) fn rigid_fit<'p>(pairs: impl Iterator<Item = (&'p [f64; 3], &'p [f64; 3])> + Clone) -> ([[f64; 3]; 3], [f64; 3], [f64; 3]) {
    let (mut mx, mut my, mut n) = ([0.0; 3], [0.0; 3], 0usize);
    for (x, y) in pairs.clone() {
        for c in 0..3 {
            mx[c] += x[c];
            my[c] += y[c];
        }
        n += 1;
    }
    let n = n.max(1) as f64;
    for c in 0..3 {
        mx[c] /= n;
        my[c] /= n;
    }
    // Cross-covariance H[r][c] = sum (x - mx)_r (y - my)_c.
    let mut h = [[0.0; 3]; 3];
    for (x, y) in pairs {
        add_outer(&mut h, &[x[0] - mx[0], x[1] - mx[1], x[2] - mx[2]], &[y[0] - my[0], y[1] - my[1], y[2] - my[2]]);
    }
    (best_rotation(&h), mx, my)
}

/// `h += p q^T`.
pub(crate) fn add_outer(h: &mut [[f64; 3]; 3], p: &[f64; 3], q: &[f64; 3]) {
    for r in 0..3 {
        for c in 0..3 {
            h[r][c] += p[r] * q[c];
        }
    }
}

/// Flips `normals_b` (B's unit vertex normals) when they face away from A's turned normals
/// where the map puts them: `turned` yields each (turned normal of A, its image on B), and the
/// normals are flipped when the sum of their dot products is negative (a mesh oriented the
/// other way).
pub(crate) fn orient_like<'n>(normals_b: &mut [[f64; 3]], turned: impl Iterator<Item = (&'n [f64; 3], usize)>) {
    let agreement: f64 = turned.map(|(n, j)| dot(*n, normals_b[j])).sum();
    if agreement < 0.0 {
        normals_b.iter_mut().for_each(|n| *n = [-n[0], -n[1], -n[2]]);
    }
}

/// Unit vertex normals (area-weighted face normals; zero where they vanish).
pub(crate) fn unit_normals(m: &Mesh) -> Vec<[f64; 3]> {
    m.vertex_normals()
        .into_iter()
        .map(|n| {
            let l = dot(n, n).sqrt();
            if l > 0.0 && l.is_finite() { [n[0] / l, n[1] / l, n[2] / l] } else { [0.0; 3] }
        })
        .collect()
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
    let d = sub(*p, *q);
    dot(d, d)
}

/// A uniform grid of points in space for exact nearest-neighbour queries (about one point per
/// cell; `O(n)` memory).
pub(crate) struct Grid {
    origin: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    /// Start of each cell's points in `points` (length cells + 1).
    starts: Vec<usize>,
    points: Vec<usize>,
}

impl Grid {
    pub(crate) fn new(p: &[[f64; 3]]) -> Grid {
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
        let mut extent: Vec<f64> = (0..3).map(|c| (hi[c] - lo[c]).max(0.0)).collect();
        let n = p.len() as f64;
        // About one point per cell for points filling the box or a face of it (a surface can
        // be flat), and at most 1,024 cells along an axis.
        let volume = extent.iter().product::<f64>();
        extent.sort_by(f64::total_cmp);
        let cell = (volume / n).cbrt().max((extent[1] * extent[2] / n).sqrt()).max(extent[2] / 1024.0).max(f64::MIN_POSITIVE);
        let dims = [0, 1, 2].map(|c| ((hi[c] - lo[c]).max(0.0) / cell).floor() as usize + 1);
        let mut g = Grid { origin: lo, cell, dims, starts: Vec::new(), points: Vec::new() };
        let of: Vec<usize> = p.iter().map(|q| g.index(g.cell_of(q))).collect();
        (g.starts, g.points) = group_by_key(dims[0] * dims[1] * dims[2], of.iter().enumerate().map(|(v, &c)| (c, v)));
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

    /// Appends to `out` the points of `p` (the points the grid was built from) closer to `q`
    /// than `sqrt(r2)`, in the grid's order: the cells that the cube of that half-width
    /// around `q` overlaps are scanned.
    fn within(&self, p: &[[f64; 3]], q: &[f64; 3], r2: f64, out: &mut Vec<usize>) {
        if !(r2 > 0.0) {
            return;
        }
        let r = r2.sqrt();
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for c in 0..3 {
            let a = ((q[c] - r - self.origin[c]) / self.cell).floor();
            let b = ((q[c] + r - self.origin[c]) / self.cell).floor();
            if !(b >= 0.0) || !(a <= (self.dims[c] - 1) as f64) {
                return;
            }
            lo[c] = if a > 0.0 { a as usize } else { 0 };
            hi[c] = (b as usize).min(self.dims[c] - 1);
        }
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let cell = self.index([x, y, z]);
                    out.extend(self.points[self.starts[cell]..self.starts[cell + 1]].iter().filter(|&&v| dist2(q, &p[v]) < r2));
                }
            }
        }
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
    fn grid_query_is_the_plain_scan_inside_and_outside_the_points_box() {
        let mut rng = crate::util::Rng::new(4);
        // Points on a sphere (a surface, as the grid is used for) and on a flat square (a box
        // of zero depth).
        let sphere: Vec<[f64; 3]> = (0..3000).map(|_| {
            let v = [rng.normal(), rng.normal(), rng.normal()];
            let n = dist2(&v, &[0.0; 3]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        }).collect();
        let flat: Vec<[f64; 3]> = (0..500).map(|_| [rng.uniform(), rng.uniform(), 0.0]).collect();
        let mut out = Vec::new();
        for pts in [sphere, flat] {
            let g = Grid::new(&pts);
            let mut found = 0;
            for k in 0..400 {
                let s = if k % 4 == 0 { 3.0 } else { 1.1 };
                let q = [s * (rng.uniform() - 0.5) * 2.0, s * (rng.uniform() - 0.5) * 2.0, s * (rng.uniform() - 0.5) * 2.0];
                let r2 = [0.0001, 0.01, 0.3, 4.0][k % 4];
                out.clear();
                g.within(&pts, &q, r2, &mut out);
                out.sort_unstable();
                let plain: Vec<usize> = (0..pts.len()).filter(|&v| dist2(&q, &pts[v]) < r2).collect();
                assert_eq!(out, plain, "query {q:?}, r2 {r2}");
                found += plain.len();
            }
            assert!(found > 1000, "the queries found points: {found}");
        }
    }

    /// The snap without its shortcuts: every vertex every round, every ball scanned whole.
    fn snap_plain(a: &Mesh, b: &Mesh, images: &[usize], opts: &SnapOptions) -> Vec<usize> {
        let (na, nb) = (a.num_vertices(), b.num_vertices());
        let rings = (scaled_rings(opts.patch_rings, na, opts.reference_vertices), scaled_rings(opts.search_rings, nb, opts.reference_vertices));
        let scale = (b.area() / a.area()).sqrt();
        let xa: Vec<[f64; 3]> = a.positions.iter().map(|p| [p[0] * scale, p[1] * scale, p[2] * scale]).collect();
        let (nan, mut nbn) = (unit_normals(a), unit_normals(b));
        let (an, bn) = (vertex_neighbors(na, &a.faces), vertex_neighbors(nb, &b.faces));
        let (mut ball_a, mut ball_b) = (Ball::new(na), Ball::new(nb));
        let wn = opts.normal_weight * b.area();
        let mut cur = images.to_vec();
        for round in 0..opts.rounds {
            let pl: Vec<_> = (0..na).map(|i| {
                let all = ball_a.around(&an, i, rings.0);
                let m = all.len().min(opts.max_patch.max(4));
                let p: Vec<u32> = (0..m).map(|t| all[t * all.len() / m] as u32).collect();
                placed(&xa, &nan, &b.positions, &cur, &p, i)
            }).collect();
            if round == 0 && (0..na).map(|i| dot(pl[i].1, nbn[cur[i]])).sum::<f64>() < 0.0 {
                nbn.iter_mut().for_each(|n| *n = [-n[0], -n[1], -n[2]]);
            }
            let next: Vec<usize> = (0..na).map(|i| {
                let score = |j: usize| dist2(&pl[i].0, &b.positions[j]) + wn * dist2(&pl[i].1, &nbn[j]);
                let mut best = (score(cur[i]), cur[i]);
                for &j in ball_b.around(&bn, cur[i], rings.1) {
                    if score(j) < best.0 {
                        best = (score(j), j);
                    }
                }
                best.1
            }).collect();
            if next == cur {
                break;
            }
            cur = next;
        }
        cur
    }

    #[test]
    fn snap_equals_its_plain_form() {
        // A bumpy sphere against a rotated, stretched copy with its faces turned the other way
        // (normals inward), from a map with a third of its images moved two edges away.
        let a = crate::shapes::bumpy_sphere(3, 0.25);
        let mut b = a.clone();
        for p in &mut b.positions {
            *p = [1.3 * p[1] + 0.2, -p[0], 0.8 * p[2]];
        }
        b.faces.iter_mut().for_each(|f| f.swap(1, 2));
        let nbrs = vertex_neighbors(b.num_vertices(), &b.faces);
        let mut rng = crate::util::Rng::new(12);
        let start: Vec<usize> = (0..a.num_vertices()).map(|i| if rng.uniform() < 0.33 { let j = nbrs[i][rng.below(nbrs[i].len())]; nbrs[j][rng.below(nbrs[j].len())] } else { i }).collect();
        for (normal_weight, max_patch) in [(0.0, 64), (0.002, 64), (0.05, 64), (0.002, 12), (0.0, 5)] {
            let opts = SnapOptions { normal_weight, max_patch, reference_vertices: a.num_vertices(), ..SnapOptions::default() };
            let fast = snap(&a, &b, &start, &opts).unwrap();
            assert_eq!(fast.images, snap_plain(&a, &b, &start, &opts), "normal weight {normal_weight}, patches of at most {max_patch}");
            assert!(fast.changed[0] > 100, "{:?}", fast.changed);
        }
    }

    #[test]
    fn ring_counts_scale_with_the_square_root_of_the_vertex_count() {
        assert_eq!(scaled_rings(2, 5000, 5000), 2);
        assert_eq!(scaled_rings(2, 111_500, 5000), 9);
        assert_eq!(scaled_rings(4, 300, 5000), 1);
        assert_eq!(scaled_rings(0, 5000, 5000), 0);
    }
}
