//! Spectral descriptors, distance histograms and sign sequences on generated shapes.

use shapecorr::descriptors::signs::{sign_sequences, SignInput, SignOptions};
use shapecorr::descriptors::*;
use shapecorr::geodesic::FastMarching;
use shapecorr::laplacian::{LaplaceBeltrami, MassKind};
use shapecorr::spectral::{smallest_eigenpairs, EigenOptions, Eigenpairs};
use shapecorr::{shapes, Mesh};

fn spectrum(mesh: &Mesh, k: usize) -> (LaplaceBeltrami, Eigenpairs) {
    let lb = LaplaceBeltrami::new(mesh, MassKind::Voronoi).unwrap();
    let (p, _) = smallest_eigenpairs(&lb, k, &EigenOptions::default()).unwrap();
    (lb, p)
}

#[test]
fn hks_is_constant_on_the_sphere_and_integrates_to_the_heat_trace() {
    let m = shapes::icosphere(3, 1.0);
    let (lb, p) = spectrum(&m, 36); // l = 0..5 complete, so the sum is rotation invariant
    let times = [0.05, 0.2, 1.0];
    let h = hks(&p, &times, false);
    for (t, &tt) in times.iter().enumerate() {
        let col: Vec<f64> = (0..m.num_vertices()).map(|v| h[(v, t)]).collect();
        let mean = col.iter().sum::<f64>() / col.len() as f64;
        let spread = col.iter().map(|x| (x - mean).abs()).fold(0.0, f64::max);
        assert!(spread < 0.02 * mean, "t = {tt}: spread {spread} vs mean {mean}");
        let integral: f64 = col.iter().zip(&lb.mass).map(|(x, w)| x * w).sum();
        let trace: f64 = p.values.iter().map(|l| (-l * tt).exp()).sum();
        assert!((integral - trace).abs() < 1e-9 * trace, "{integral} vs {trace}");
    }
    // Scaled HKS divides by the trace; HKM at the source equals HKS.
    let hs = hks(&p, &times, true);
    let trace: f64 = p.values.iter().map(|l| (-l * 0.2f64).exp()).sum();
    assert!((hs[(5, 1)] * trace - h[(5, 1)]).abs() < 1e-12);
    let m2 = hkm(&p, &[5, 9], &times, false).unwrap();
    assert!((m2[(5, 1)] - h[(5, 1)]).abs() < 1e-12 && (m2[(9, 3 + 2)] - h[(9, 2)]).abs() < 1e-12);
    assert!((heat_kernel(&p, 0.2, 5, 9) - m2[(9, 1)]).abs() < 1e-12);
    let times = default_hks_times(&p.values, 5).unwrap();
    assert!(times.windows(2).all(|w| w[0] < w[1]));
}

#[test]
fn diffusion_distance_is_a_metric_that_vanishes_with_time() {
    let m = shapes::torus(40, 20, 1.0, 0.4);
    let (_, p) = spectrum(&m, 40);
    let s: Vec<usize> = (0..m.num_vertices()).step_by(97).collect();
    let n = s.len();
    let mut prev = f64::INFINITY;
    for t in [0.01, 0.1, 1.0, 10.0] {
        let d = diffusion_distance_matrix(&p, t, &s).unwrap();
        for a in 0..n {
            assert_eq!(d[a * n + a], 0.0);
            for b in 0..n {
                assert_eq!(d[a * n + b], d[b * n + a]);
                for c in 0..n {
                    assert!(d[a * n + c] <= d[a * n + b] + d[b * n + c] + 1e-12);
                }
            }
        }
        let from = diffusion_distances_from(&p, t, s[1]).unwrap();
        assert!((from[s[2]] - d[n + 2]).abs() < 1e-12);
        let max = d.iter().cloned().fold(0.0, f64::max);
        assert!(max < prev, "not decreasing in t");
        prev = max;
    }
    assert!(prev < 1e-3, "diffusion distance at t = 10 is {prev}");
}

#[test]
fn geodesic_histograms_agree_on_a_subdivided_copy() {
    let a = shapes::cube(10, 1.0);
    let b = shapes::subdivide(&a);
    let hist = |m: &Mesh, q: &[usize]| {
        let lb = LaplaceBeltrami::new(m, MassKind::Voronoi).unwrap();
        let fm = FastMarching::new(m);
        let rows = fm.distances_each(q).unwrap();
        distance_histograms(&rows, &lb.mass, &HistogramOptions { bins: 8, d_max: 2.0 }).unwrap()
    };
    let q = [0, 60, 5]; // a corner, a face centre, an edge midpoint
    let (ha, hb) = (hist(&a, &q), hist(&b, &q));
    for r in 0..q.len() {
        let ra: Vec<f64> = (0..8).map(|j| ha[(r, j)]).collect();
        let rb: Vec<f64> = (0..8).map(|j| hb[(r, j)]).collect();
        assert!((ra.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // The two fast-marching discretizations differ by a few percent, which moves some
        // area across bin edges; a histogram of another point differs by far more.
        let l1 = DescriptorNorm::Lp(1.0).distance(&ra, &rb);
        let emd = DescriptorNorm::Emd.distance(&ra, &rb);
        assert!(l1 < 0.15 && emd < 0.1, "row {r}: L1 {l1}, EMD {emd}\n{ra:?}\n{rb:?}");
        let other: Vec<f64> = (0..8).map(|j| hb[((r + 1) % q.len(), j)]).collect();
        assert!(DescriptorNorm::Emd.distance(&ra, &other) > 2.0 * emd, "histograms do not tell points apart");
    }
}

#[test]
fn norms_and_distance_matrix() {
    let a = [0.5, 0.5, 0.0];
    let b = [0.0, 0.5, 0.5];
    assert_eq!(DescriptorNorm::Lp(1.0).distance(&a, &b), 1.0);
    assert!((DescriptorNorm::Lp(2.0).distance(&a, &b) - 0.5f64.sqrt()).abs() < 1e-15);
    assert_eq!(DescriptorNorm::Lp(f64::INFINITY).distance(&a, &b), 0.5);
    // Moving half the mass by two bins and... EMD = sum |CDF_a - CDF_b| = 0.5 + 0.5 = 1.
    assert_eq!(DescriptorNorm::Emd.distance(&a, &b), 1.0);
    assert!(DescriptorNorm::parse("lp:3").is_ok() && DescriptorNorm::parse("lp:0.5").is_err());
    let fx = faer::Mat::from_fn(2, 3, |i, j| (i + j) as f64);
    let fy = faer::Mat::from_fn(3, 3, |i, j| (i * j) as f64);
    let b = descriptor_distance_matrix(&fx, &fy, DescriptorNorm::Lp(1.0)).unwrap();
    assert_eq!(b.len(), 6);
    assert_eq!(b[1 * 3 + 2], (1f64 - 0.0).abs() + (2f64 - 2.0).abs() + (3f64 - 4.0).abs());
}

/// A smooth blob with a single mirror symmetry (y -> -y) and well separated eigenvalues.
fn blob() -> Mesh {
    let mut m = shapes::icosphere(4, 1.0);
    for p in &mut m.positions {
        let [x, y, z] = *p;
        *p = [1.6 * x + 0.3 * z * z, 1.0 * y, 0.6 * z + 0.25 * x * x];
    }
    m
}

/// Signs of `phi^Y o map = s phi^X`, from a known vertex map X -> Y.
fn true_signs(px: &Eigenpairs, py: &Eigenpairs, mass: &[f64], map: &[usize], used: &[usize]) -> Vec<i8> {
    let mut s = vec![0i8; px.values.len()];
    for &i in used {
        let c: f64 = (0..map.len()).map(|v| mass[v] * px.vectors[(v, i)] * py.vectors[(map[v], i)]).sum();
        s[i] = if c > 0.0 { 1 } else { -1 };
    }
    s
}

#[test]
fn sign_sequences_of_a_mirror_image_and_a_permuted_copy() {
    let x = blob();
    let n = x.num_vertices();
    // The mirror symmetry of X as a vertex map: v -> the vertex at (x, -y, z).
    let key = |p: &[f64; 3]| ((p[0] * 1e9).round() as i64, (p[1] * 1e9).round() as i64, (p[2] * 1e9).round() as i64);
    let index: std::collections::HashMap<_, usize> = x.positions.iter().enumerate().map(|(i, p)| (key(p), i)).collect();
    let sym: Vec<usize> = x.positions.iter().map(|p| index[&key(&[p[0], -p[1], p[2]])]).collect();
    // Y: the mirror image through the plane x = 0, faces reversed to keep outward normals.
    let mut y = x.clone();
    y.positions.iter_mut().for_each(|p| p[0] = -p[0]);
    y.faces.iter_mut().for_each(|t| t.swap(1, 2));
    let (lx, px) = spectrum(&x, 16);
    let (ly, py) = spectrum(&y, 16);
    let inx = SignInput { mesh: &x, pairs: &px, mass: &lx.mass };
    let iny = SignInput { mesh: &y, pairs: &py, mass: &ly.mass };
    let r = sign_sequences(&inx, &iny, &SignOptions::default()).unwrap();
    assert!(r.used.len() >= 6, "used {:?}", r.used);
    assert!(!r.ambiguous.is_empty() && !r.fixed.is_empty(), "{r:?}");
    // The identity map X -> Y reverses orientation; composed with the symmetry it preserves it.
    let identity: Vec<usize> = (0..n).collect();
    let preserving: Vec<usize> = sym.clone();
    let want_first = true_signs(&px, &py, &lx.mass, &preserving, &r.used);
    let want_second = true_signs(&px, &py, &lx.mass, &identity, &r.used);
    assert_ne!(want_first, want_second);
    assert_eq!(r.candidates[0].signs, want_first, "{r:?}");
    assert!(r.candidates[0].preserving);
    assert_eq!(r.candidates[1].signs, want_second, "{r:?}");
    assert!(!r.candidates[1].preserving);
    // A vertex-permuted copy (same orientation): the direct map is the permutation itself.
    let perm = shapecorr::util::Rng::new(11).permutation(n);
    let z = x.permuted(&perm);
    let (lz, pz) = spectrum(&z, 16);
    let inz = SignInput { mesh: &z, pairs: &pz, mass: &lz.mass };
    let r = sign_sequences(&inx, &inz, &SignOptions::default()).unwrap();
    let direct = true_signs(&px, &pz, &lx.mass, &perm, &r.used);
    let reflected: Vec<usize> = sym.iter().map(|&v| perm[v]).collect();
    assert_eq!(r.candidates[0].signs, direct, "{r:?}");
    assert!(r.candidates[0].preserving);
    assert_eq!(r.candidates[1].signs, true_signs(&px, &pz, &lx.mass, &reflected, &r.used));
}
