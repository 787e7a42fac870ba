//! Helpers shared by the tests of the extrinsic refinements (`tests/snap.rs`, `tests/arap.rs`).

use shapecorr::util::Rng;
use shapecorr::Mesh;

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
