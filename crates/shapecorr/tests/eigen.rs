//! The eigensolver against analytic spectra, the dense path, and its own invariants.

use shapecorr::laplacian::{LaplaceBeltrami, MassKind};
use shapecorr::mesh::Mesh;
use shapecorr::shapes;
use shapecorr::spectral::{smallest_eigenpairs, EigenMethod, EigenOptions, Eigenpairs};
use std::f64::consts::PI;

fn solve(mesh: &Mesh, k: usize, opts: &EigenOptions) -> (LaplaceBeltrami, Eigenpairs, shapecorr::spectral::EigenInfo) {
    let lb = LaplaceBeltrami::new(mesh, MassKind::Voronoi).unwrap();
    let (p, info) = smallest_eigenpairs(&lb, k, opts).unwrap();
    (lb, p, info)
}

fn krylov() -> EigenOptions {
    EigenOptions { dense_threshold: 0, ..Default::default() }
}

fn dense() -> EigenOptions {
    EigenOptions { dense_threshold: usize::MAX, ..Default::default() }
}

/// l(l+1) repeated 2l+1 times: the first `k` eigenvalues of the unit sphere.
fn sphere_spectrum(k: usize) -> Vec<f64> {
    let mut v = Vec::new();
    let mut l = 0;
    while v.len() < k {
        for _ in 0..(2 * l + 1) {
            v.push((l * (l + 1)) as f64);
        }
        l += 1;
    }
    v.truncate(k);
    v
}

fn max_rel_error(got: &[f64], want: &[f64]) -> f64 {
    got.iter().zip(want).skip(1).map(|(g, w)| (g - w).abs() / w).fold(0.0, f64::max)
}

#[test]
fn unit_sphere_spectrum_converges_with_multiplicities() {
    // 36 eigenpairs = l = 0..5 exactly (multiplicities 1, 3, 5, 7, 9, 11).
    let want = sphere_spectrum(36);
    let (_, coarse, _) = solve(&shapes::icosphere(3, 1.0), 36, &krylov());
    let (_, fine, info) = solve(&shapes::icosphere(4, 1.0), 36, &krylov());
    assert_eq!(info.method, EigenMethod::BlockKrylov);
    let (e3, e4) = (max_rel_error(&coarse.values, &want), max_rel_error(&fine.values, &want));
    assert!(e4 < 0.02, "level 4 relative error {e4}");
    assert!(e4 < 0.5 * e3, "no convergence under refinement: {e3} -> {e4}");
    assert!(fine.values[0].abs() < 1e-12);
    // Multiplicity: within each l-group the values agree far better than they differ between groups.
    let mut start = 0;
    for l in 0..6usize {
        let group = &fine.values[start..start + 2 * l + 1];
        let spread = group.iter().cloned().fold(f64::MIN, f64::max) - group.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread < 0.02 * (l * (l + 1)).max(1) as f64, "l = {l}: spread {spread} in {group:?}");
        start += 2 * l + 1;
    }
}

#[test]
fn krylov_and_dense_paths_agree() {
    let mesh = shapes::torus(36, 18, 1.0, 0.4);
    let (_, a, ia) = solve(&mesh, 30, &krylov());
    let (_, b, ib) = solve(&mesh, 30, &dense());
    assert_eq!((ia.method, ib.method), (EigenMethod::BlockKrylov, EigenMethod::Dense));
    for (x, y) in a.values.iter().zip(&b.values).skip(1) {
        assert!((x - y).abs() <= 1e-9 * y, "{x} vs {y}");
    }
}

#[test]
fn neumann_rectangle_matches_pi_squared_formula() {
    // [0, 2] x [0, 1]: lambda = pi^2 (m^2 / 4 + n^2).
    let (a, b) = (2.0, 1.0);
    let mut want: Vec<f64> = Vec::new();
    for m in 0..8 {
        for n in 0..5 {
            want.push(PI * PI * ((m * m) as f64 / (a * a) + (n * n) as f64 / (b * b)));
        }
    }
    want.sort_by(f64::total_cmp);
    want.truncate(12);
    let (_, got, _) = solve(&shapes::grid(60, 30, a, b), 12, &krylov());
    let err = max_rel_error(&got.values, &want);
    assert!(err < 0.01, "Neumann rectangle error {err}: {:?} vs {want:?}", got.values);
}

#[test]
fn vectors_are_m_orthonormal_and_residuals_small() {
    for opts in [krylov(), dense()] {
        let (lb, p, info) = solve(&shapes::cube(10, 1.0), 40, &opts);
        let k = p.values.len();
        for i in 0..k {
            for j in 0..k {
                let g: f64 = (0..lb.num_vertices()).map(|v| p.vectors[(v, i)] * lb.mass[v] * p.vectors[(v, j)]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 1e-8, "{:?}: Phi^T M Phi [{i},{j}] = {g}", info.method);
            }
        }
        assert!(info.max_residual < 1e-7, "{:?} residual {}", info.method, info.max_residual);
        assert!(p.values.windows(2).all(|w| w[0] <= w[1] + 1e-12), "not ascending");
    }
}

#[test]
fn each_component_contributes_an_exact_null_vector() {
    let a = shapes::icosphere(3, 1.0);
    let mut b = shapes::icosphere(3, 0.5);
    let off = a.positions.len();
    b.positions.iter_mut().for_each(|p| p[0] += 5.0);
    let mut positions = a.positions.clone();
    positions.extend(b.positions);
    let mut faces = a.faces.clone();
    faces.extend(b.faces.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    let mesh = Mesh::new(positions, faces).unwrap();
    let (_, p, info) = solve(&mesh, 6, &krylov());
    assert_eq!(info.null_vectors, 2);
    assert_eq!(&p.values[..2], &[0.0, 0.0]);
    // Next: l = 1 of the unit sphere (about 2), before l = 1 of the half sphere (about 8).
    for v in &p.values[2..5] {
        assert!((v - 2.0).abs() < 0.05, "{v}");
    }
}

#[test]
fn bad_requests_are_errors_not_panics() {
    let lb = LaplaceBeltrami::new(&shapes::icosphere(1, 1.0), MassKind::Voronoi).unwrap();
    assert!(smallest_eigenpairs(&lb, 0, &krylov()).is_err());
    let e = smallest_eigenpairs(&lb, 1000, &krylov()).unwrap_err().to_string();
    assert!(e.contains("only 42 vertices"), "{e}");
    // k = n works through the dense path.
    let (p, _) = smallest_eigenpairs(&lb, 42, &krylov()).unwrap();
    assert_eq!(p.values.len(), 42);
}

#[test]
fn same_input_same_bits() {
    let mesh = shapes::torus(30, 15, 1.0, 0.3);
    let (_, a, _) = solve(&mesh, 20, &krylov());
    let (_, b, _) = solve(&mesh, 20, &krylov());
    assert_eq!(a.values, b.values);
    assert!(a.vectors == b.vectors);
}
