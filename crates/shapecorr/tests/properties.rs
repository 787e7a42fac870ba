//! Property tests (proptest) of the numerical core on random valid meshes and inputs, and
//! determinism of the whole pipeline.

use proptest::prelude::*;
use shapecorr::correspond::{correspond, CorrespondOptions, Prepared};
use shapecorr::dense::zoomout::pointwise_from_fmap;
use shapecorr::geodesic::{FastMarching, Source};
use shapecorr::laplacian::{cotan_stiffness, LaplaceBeltrami, MassKind};
use shapecorr::matching::lap::assign;
use shapecorr::util::Rng;
use shapecorr::{shapes, Mesh};

/// A random valid mesh: a generated shape (grid, sphere, torus, cylinder) with every vertex
/// moved by up to `jitter` of the local spacing (small enough to keep faces non-degenerate).
fn random_mesh(kind: u8, res: usize, seed: u64, jitter: f64) -> Mesh {
    let mut m = match kind % 4 {
        0 => shapes::grid(res, res, 1.0, 1.0),
        1 => shapes::icosphere(1 + res % 2, 1.0),
        2 => shapes::torus(res.max(3) * 2, res.max(3), 1.0, 0.4),
        _ => shapes::cylinder(res.max(3) * 2, res, 1.0, 1.0),
    };
    let h = 0.2 / res as f64;
    let mut rng = Rng::new(seed);
    for p in &mut m.positions {
        for c in 0..3 {
            p[c] += jitter * h * (2.0 * rng.uniform() - 1.0);
        }
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn laplacian_is_symmetric_psd_with_zero_row_sums(kind in 0u8..4, res in 3usize..9, seed in any::<u64>(), jitter in 0.0f64..0.9) {
        let m = random_mesh(kind, res, seed, jitter);
        let l = cotan_stiffness(&m).unwrap();
        let n = m.num_vertices();
        let dense = l.to_dense();
        let scale = (0..n).map(|i| dense[(i, i)].abs()).fold(0.0, f64::max);
        for i in 0..n {
            let row: f64 = (0..n).map(|j| dense[(i, j)]).sum();
            prop_assert!(row.abs() <= 1e-10 * scale, "row {} sums to {}", i, row);
            for j in 0..n {
                prop_assert!((dense[(i, j)] - dense[(j, i)]).abs() <= 1e-12 * scale);
            }
        }
        // x^T L x >= 0 for random x (PSD), and 0 for the constant vector.
        let mut rng = Rng::new(seed ^ 1);
        for _ in 0..4 {
            let x: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            let q: f64 = (0..n).map(|i| x[i] * (0..n).map(|j| dense[(i, j)] * x[j]).sum::<f64>()).sum();
            prop_assert!(q >= -1e-9 * scale * n as f64, "x^T L x = {}", q);
        }
        let lb = LaplaceBeltrami::new(&m, MassKind::Voronoi).unwrap();
        prop_assert!((lb.mass.iter().sum::<f64>() - m.area()).abs() < 1e-9 * m.area());
    }

    #[test]
    fn geodesics_are_nonnegative_and_zero_only_at_sources(kind in 0u8..4, res in 3usize..9, seed in any::<u64>(), jitter in 0.0f64..0.9, nsrc in 1usize..4) {
        let m = random_mesh(kind, res, seed, jitter);
        let n = m.num_vertices();
        let mut rng = Rng::new(seed ^ 2);
        let src: Vec<usize> = (0..nsrc).map(|_| rng.below(n)).collect();
        let d = FastMarching::new(&m).distances(&src.iter().map(|&s| Source::Vertex(s)).collect::<Vec<_>>(), f64::INFINITY).unwrap();
        prop_assert_eq!(d.len(), n);
        for v in 0..n {
            prop_assert!(d[v] >= 0.0 && d[v].is_finite());
            prop_assert_eq!(d[v] == 0.0, src.contains(&v), "vertex {} distance {}", v, d[v]);
        }
    }

    #[test]
    fn assignments_are_injective_and_optimal_on_small_instances(n in 1usize..6, extra in 0usize..3, seed in any::<u64>()) {
        let m = n + extra;
        let mut rng = Rng::new(seed);
        let cost: Vec<f64> = (0..n * m).map(|_| rng.uniform()).collect();
        let col = assign(&cost, n, m);
        prop_assert_eq!(col.len(), n);
        let mut seen = vec![false; m];
        for &c in &col {
            prop_assert!(c < m && !seen[c]);
            seen[c] = true;
        }
        // Brute force over injections.
        fn best(cost: &[f64], n: usize, m: usize, i: usize, used: &mut Vec<bool>) -> f64 {
            if i == n { return 0.0; }
            let mut b = f64::INFINITY;
            for j in 0..m {
                if !used[j] { used[j] = true; b = b.min(cost[i * m + j] + best(cost, n, m, i + 1, used)); used[j] = false; }
            }
            b
        }
        let got: f64 = (0..n).map(|i| cost[i * m + col[i]]).sum();
        prop_assert!((got - best(&cost, n, m, 0, &mut vec![false; m])).abs() < 1e-12);
    }

    #[test]
    fn pointwise_maps_have_the_right_length_and_range(na in 1usize..60, nb in 1usize..60, k in 1usize..6, seed in any::<u64>()) {
        let mut rng = Rng::new(seed);
        let pa = faer::Mat::from_fn(na, k, |_, _| rng.normal());
        let pb = faer::Mat::from_fn(nb, k, |_, _| rng.normal());
        let c = faer::Mat::from_fn(k, k, |_, _| rng.normal());
        let map = pointwise_from_fmap(pa.as_ref(), pb.as_ref(), &c);
        prop_assert_eq!(map.len(), na);
        prop_assert!(map.iter().all(|&j| j < nb));
    }
}

#[test]
fn the_pipeline_is_deterministic() {
    // The same inputs and options give bit-identical results (sparse pairs, dense map,
    // functional map), including the parallel parts.
    let a = shapes::bumpy_sphere(3, 0.25);
    let b = a.permuted(&Rng::new(5).permutation(a.num_vertices()));
    let mut o = CorrespondOptions::default();
    o.sparse.fine = 16;
    o.sparse.y_samples = Some(100);
    o.screen_samples = 12;
    let run = || {
        let (pa, pb) = (Prepared::new(a.clone(), 60).unwrap(), Prepared::new(b.clone(), 60).unwrap());
        let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
        let d = c.dense.unwrap();
        let fm: Vec<u64> = (0..d.c_ab.nrows()).flat_map(|i| (0..d.c_ab.ncols()).map(move |j| (i, j))).map(|(i, j)| d.c_ab[(i, j)].to_bits()).collect();
        (c.sparse.candidates.iter().map(|k| k.pairs.clone()).collect::<Vec<_>>(), d.map.images, fm)
    };
    assert_eq!(run(), run());
}
