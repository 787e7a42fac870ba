//! Invariants of the Laplace-Beltrami operator on every generated fixture mesh.

use shapecorr::laplacian::{cotan_stiffness, lumped_mass, LaplaceBeltrami, MassKind};
use shapecorr::shapes;
use shapecorr::Mesh;

fn fixtures() -> Vec<(&'static str, Mesh)> {
    vec![
        ("icosphere", shapes::icosphere(3, 1.0)),
        ("uv-sphere", shapes::uv_sphere(24, 12)),
        ("torus", shapes::torus(40, 20, 1.0, 0.4)),
        ("grid", shapes::grid(12, 7, 2.0, 1.0)),
        ("cube", shapes::cube(6, 1.5)),
        ("cylinder", shapes::cylinder(24, 10, 1.0, 2.0)),
        ("bent-strip", shapes::bent_strip(40, 10, 4.0, 1.0, 1.0)),
    ]
}

#[test]
fn stiffness_is_symmetric_with_zero_row_sums_and_psd() {
    for (name, mesh) in fixtures() {
        let l = cotan_stiffness(&mesh).unwrap();
        let n = mesh.num_vertices();
        let dense = l.to_dense();
        let scale = (0..n).map(|i| dense[(i, i)].abs()).fold(0.0, f64::max);
        for i in 0..n {
            let mut row = 0.0;
            for j in 0..n {
                assert!((dense[(i, j)] - dense[(j, i)]).abs() <= 1e-12 * scale, "{name}: L not symmetric at ({i},{j})");
                row += dense[(i, j)];
            }
            assert!(row.abs() <= 1e-10 * scale, "{name}: row {i} sums to {row}");
            assert!(dense[(i, i)] > 0.0, "{name}: diagonal {i} not positive");
        }
        // Positive semi-definite: the Dirichlet energy of random vectors is non-negative.
        let mut rng = shapecorr::util::Rng::new(7);
        for _ in 0..5 {
            let x: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            let mut e = 0.0;
            for i in 0..n {
                for j in 0..n {
                    e += x[i] * dense[(i, j)] * x[j];
                }
            }
            assert!(e >= -1e-10 * scale, "{name}: negative energy {e}");
        }
    }
}

#[test]
fn stiffness_is_the_negative_of_the_textbook_cotmatrix_on_a_right_triangle() {
    // One right isosceles triangle: the right angle at vertex 0 has cot = 0 and the two
    // 45-degree angles have cot = 1, so L_12 = 0 and L_01 = L_02 = -1/2.
    let mesh = Mesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]).unwrap();
    let l = cotan_stiffness(&mesh).unwrap().to_dense();
    assert!((l[(0, 1)] + 0.5).abs() < 1e-15 && (l[(0, 2)] + 0.5).abs() < 1e-15);
    assert!(l[(1, 2)].abs() < 1e-15);
    assert!((l[(0, 0)] - 1.0).abs() < 1e-15 && (l[(1, 1)] - 0.5).abs() < 1e-15);
}

#[test]
fn mass_sums_to_area_for_both_kinds() {
    for (name, mesh) in fixtures() {
        let area = mesh.area();
        for kind in [MassKind::Voronoi, MassKind::Barycentric] {
            let m = lumped_mass(&mesh, kind).unwrap();
            let s: f64 = m.iter().sum();
            assert!((s - area).abs() <= 1e-12 * area, "{name} {kind:?}: mass {s} vs area {area}");
            assert!(m.iter().all(|&x| x > 0.0), "{name} {kind:?}: non-positive mass");
        }
    }
}

#[test]
fn voronoi_mass_of_an_obtuse_triangle_follows_meyer() {
    // Obtuse at vertex 0: it gets half the area, the others a quarter each.
    let mesh = Mesh::new(vec![[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [-2.0, 0.5, 0.0]], vec![[0, 1, 2]]).unwrap();
    let a = mesh.area();
    let m = lumped_mass(&mesh, MassKind::Voronoi).unwrap();
    assert!((m[0] - a / 2.0).abs() < 1e-14 && (m[1] - a / 4.0).abs() < 1e-14 && (m[2] - a / 4.0).abs() < 1e-14);
    // Equilateral: Voronoi = barycentric = a / 3.
    let h = 3f64.sqrt() / 2.0;
    let eq = Mesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, h, 0.0]], vec![[0, 1, 2]]).unwrap();
    let m = lumped_mass(&eq, MassKind::Voronoi).unwrap();
    for x in m {
        assert!((x - eq.area() / 3.0).abs() < 1e-14);
    }
}

#[test]
fn gauss_bonnet_holds_on_every_fixture() {
    for (name, mesh) in fixtures() {
        let total: f64 = mesh.angle_defects().iter().sum();
        let chi = mesh.euler_characteristic() as f64;
        assert!((total - 2.0 * std::f64::consts::PI * chi).abs() < 1e-9, "{name}: defects {total} vs 2 pi chi {chi}");
    }
    assert_eq!(shapes::icosphere(2, 1.0).euler_characteristic(), 2);
    assert_eq!(shapes::torus(20, 10, 1.0, 0.3).euler_characteristic(), 0);
    assert_eq!(shapes::cube(4, 1.0).euler_characteristic(), 2);
    assert_eq!(shapes::cylinder(16, 4, 1.0, 1.0).euler_characteristic(), 0);
    assert_eq!(shapes::grid(5, 5, 1.0, 1.0).euler_characteristic(), 1);
}

#[test]
fn laplacian_refuses_degenerate_and_isolated_input() {
    let degenerate = Mesh::new(
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2], [0, 1, 3]],
    )
    .unwrap();
    let e = LaplaceBeltrami::new(&degenerate, MassKind::Voronoi).unwrap_err().to_string();
    assert!(e.contains("degenerate") && e.contains("face 0"), "{e}");
    let isolated = Mesh::new(
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [5.0, 5.0, 5.0]],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let e = LaplaceBeltrami::new(&isolated, MassKind::Voronoi).unwrap_err().to_string();
    assert!(e.contains("used by no face"), "{e}");
    let empty = Mesh::new(vec![[0.0; 3]], vec![]).unwrap();
    assert!(LaplaceBeltrami::new(&empty, MassKind::Voronoi).unwrap_err().to_string().contains("no faces"));
}
