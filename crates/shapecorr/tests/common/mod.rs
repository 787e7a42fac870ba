//! Helpers shared by the tests of the extrinsic refinements (`tests/snap.rs`, `tests/arap.rs`).

use shapecorr::util::Rng;
use shapecorr::{shapes, Mesh};

/// `mesh` rotated about a tilted axis, scaled by `scale` and moved.
pub fn moved(mesh: &Mesh, scale: f64) -> Mesh {
    let (c, s) = (0.6f64.cos(), 0.6f64.sin());
    let (c2, s2) = (1.1f64.cos(), 1.1f64.sin());
    let mut m = mesh.clone();
    for p in &mut m.positions {
        let q = [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]];
        let r = [q[0], c2 * q[1] - s2 * q[2], s2 * q[1] + c2 * q[2]];
        *p = [scale * r[0] + 3.0, scale * r[1] - 1.0, scale * r[2] + 0.5];
    }
    m
}

/// `truth` with a share `p` of its entries moved to a random edge neighbour on `b`.
pub fn perturbed(b: &Mesh, truth: &[usize], p: f64, seed: u64) -> Vec<usize> {
    let mut nbrs = vec![Vec::new(); b.num_vertices()];
    for t in &b.faces {
        for k in 0..3 {
            nbrs[t[k]].push(t[(k + 1) % 3]);
            nbrs[t[(k + 1) % 3]].push(t[k]);
        }
    }
    let mut rng = Rng::new(seed);
    truth
        .iter()
        .map(|&j| if rng.uniform() < p { nbrs[j][rng.below(nbrs[j].len())] } else { j })
        .collect()
}

pub fn exact_share(map: &[usize], truth: &[usize]) -> f64 {
    map.iter().zip(truth).filter(|(x, y)| x == y).count() as f64 / truth.len() as f64
}

pub fn d2(p: &[f64; 3], q: &[f64; 3]) -> f64 {
    (0..3).map(|c| (p[c] - q[c]) * (p[c] - q[c])).sum()
}

/// A bumpy sphere and B, its copy with the vertices permuted (the truth: vertex i of A is vertex
/// `perm[i]` of B), rotated, moved and twice as large; `flipped` is B with its faces turned the
/// other way (normals inward).
pub struct MovedCopy {
    pub a: Mesh,
    pub perm: Vec<usize>,
    pub b: Mesh,
    pub flipped: Mesh,
}

impl MovedCopy {
    pub fn new() -> Self {
        let a = shapes::bumpy_sphere(3, 0.25);
        let perm = Rng::new(3).permutation(a.num_vertices());
        let b = moved(&a.permuted(&perm), 2.0);
        let mut flipped = b.clone();
        flipped.faces.iter_mut().for_each(|f| f.swap(1, 2));
        MovedCopy { a, perm, b, flipped }
    }
}

/// The flat 4 x 1 strip (A) and its isometric bending onto a cylinder of radius 1, moved (B),
/// same vertex order, so the truth is the identity; `start` has 40% of the true images moved
/// to an edge neighbour, and `before` is its share of exact images (checked below 0.7). The
/// bending (229 degrees) is far from any rigid motion.
pub struct PerturbedBentStrip {
    pub a: Mesh,
    pub b: Mesh,
    pub truth: Vec<usize>,
    pub start: Vec<usize>,
    pub before: f64,
}

impl PerturbedBentStrip {
    pub fn new() -> Self {
        let a = shapes::grid(60, 15, 4.0, 1.0);
        let b = moved(&shapes::bent_strip(60, 15, 4.0, 1.0, 1.0), 1.0);
        let truth: Vec<usize> = (0..a.num_vertices()).collect();
        let start = perturbed(&b, &truth, 0.4, 7);
        let before = exact_share(&start, &truth);
        assert!(before < 0.7, "{before}");
        PerturbedBentStrip { a, b, truth, start, before }
    }
}

/// Two spheres of different vertex counts: A of 642 vertices, B of 2,562, moved. The truth of
/// A's vertex i is the vertex of B nearest to i's moved position; `start` has half of those
/// images moved to an edge neighbour.
pub struct SpheresOfTwoSizes {
    pub a: Mesh,
    pub b: Mesh,
    pub a_moved: Mesh,
    pub truth: Vec<usize>,
    pub start: Vec<usize>,
}

impl SpheresOfTwoSizes {
    pub fn new() -> Self {
        let a = shapes::icosphere(3, 1.0);
        let b = moved(&shapes::icosphere(4, 1.0), 1.0);
        let a_moved = moved(&a, 1.0);
        let near = |p: &[f64; 3]| (0..b.num_vertices()).min_by(|&x, &y| d2(&b.positions[x], p).total_cmp(&d2(&b.positions[y], p))).unwrap();
        let truth: Vec<usize> = a_moved.positions.iter().map(near).collect();
        let start = perturbed(&b, &truth, 0.5, 9);
        SpheresOfTwoSizes { a, b, a_moved, truth, start }
    }

    /// The mean distance in space between the images of `map` (A to B) and A's moved vertices.
    pub fn mean_distance(&self, map: &[usize]) -> f64 {
        map.iter().enumerate().map(|(i, &j)| d2(&self.b.positions[j], &self.a_moved.positions[i]).sqrt()).sum::<f64>() / map.len() as f64
    }

    /// Checks a refined `map`: a vertex of B for each vertex of A, much nearer A's moved
    /// vertices than the start and about as near as the truth.
    pub fn check(&self, map: &[usize]) {
        assert_eq!(map.len(), self.a.num_vertices());
        assert!(map.iter().all(|&j| j < self.b.num_vertices()));
        let (e0, e1, et) = (self.mean_distance(&self.start), self.mean_distance(map), self.mean_distance(&self.truth));
        assert!(e1 < 0.5 * e0 && e1 < 1.2 * et, "mean distance {e0} -> {e1} (truth {et})");
    }
}

/// Checks that `run` (a refinement of a map from a mesh of `n` vertices onto itself) refuses a
/// map one image short and one with an image out of range, saying what is wrong.
pub fn refuses_bad_maps<T: std::fmt::Debug>(n: usize, run: impl Fn(&[usize]) -> shapecorr::Result<T>) {
    let id: Vec<usize> = (0..n).collect();
    let short = run(&id[..n - 1]).unwrap_err().to_string();
    assert!(short.contains("images") && short.contains(&n.to_string()), "{short}");
    let mut out = id.clone();
    out[5] = n + 3;
    let range = run(&out).unwrap_err().to_string();
    assert!(range.contains("vertex 5") && range.contains(&(n + 3).to_string()), "{range}");
}
