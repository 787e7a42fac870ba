//! Awkward and hostile inputs to the whole pipeline: each gets a correct result or a clear
//! error, never a panic.

use shapecorr::correspond::{correspond, CorrespondOptions, Prepared};
use shapecorr::eval::{self, GroundTruth};
use shapecorr::geodesic::FastMarching;
use shapecorr::dense::VertexMap;
use shapecorr::util::Rng;
use shapecorr::{shapes, Mesh};

fn small_options() -> CorrespondOptions {
    let mut o = CorrespondOptions::default();
    o.sparse.fine = 16;
    o.sparse.y_samples = Some(100);
    o.screen_samples = 12;
    o
}

fn err_of<T>(r: shapecorr::Result<T>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn too_small_for_k_or_for_the_samples() {
    let tri = Mesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![[0, 1, 2]]).unwrap();
    assert!(err_of(Prepared::new(tri, 100)).contains("only 3 vertices"));
    let s = shapes::icosphere(2, 1.0); // 162 vertices
    let (a, b) = (Prepared::new(s.clone(), 40).unwrap(), Prepared::new(s, 40).unwrap());
    let mut o = small_options();
    o.sparse.fine = 200;
    assert!(err_of(correspond(&a, &b, &o, &mut |_| {})).contains("too small"));
}

#[test]
fn isolated_vertices_and_zero_area_faces_are_refused() {
    let mut m = shapes::icosphere(2, 1.0);
    m.positions.push([5.0, 5.0, 5.0]);
    let e = err_of(Prepared::new(m, 10));
    assert!(e.contains("isolated") || e.contains("unreferenced"), "{e}");
    let mut m = shapes::icosphere(2, 1.0);
    let f = m.faces[0];
    m.positions[f[1]] = m.positions[f[0]];
    let e = err_of(Prepared::new(m, 10));
    assert!(e.contains("degenerate") || e.contains("zero"), "{e}");
}

#[test]
fn several_components_and_non_manifold_edges_do_not_panic() {
    // Two spheres far apart in one mesh.
    let s = shapes::icosphere(3, 1.0);
    let mut two = s.clone();
    let off = two.positions.len();
    two.positions.extend(s.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    two.faces.extend(s.faces.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    let p = Prepared::new(two.clone(), 40).unwrap();
    assert!(p.pairs.values[0].abs() < 1e-9 && p.pairs.values[1].abs() < 1e-9, "two zero eigenvalues");
    let q = Prepared::new(two, 40).unwrap();
    match correspond(&p, &q, &small_options(), &mut |_| {}) {
        Ok(c) => assert!(c.dense.unwrap().map.images.len() == 2 * off),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
    // A fin: a third triangle on an edge of a strip (non-manifold edge).
    let mut m = shapes::grid(20, 5, 4.0, 1.0);
    let ((a, b), _) = *m.edge_face_counts().iter().find(|(_, c)| *c == 2).unwrap();
    let top = m.positions.len();
    m.positions.push([0.1, 0.0, 0.5]);
    m.faces.push([a, b, top]);
    assert_eq!(m.stats().non_manifold_edges, 1);
    if let Ok(p) = Prepared::new(m.clone(), 20) {
        let q = Prepared::new(m, 20).unwrap();
        let _ = correspond(&p, &q, &small_options(), &mut |_| {});
    }
}

#[test]
fn shapes_of_very_different_sizes_match_like_equal_ones() {
    // B is A scaled by 1000 and permuted: everything is normalised by the area.
    let a = shapes::bumpy_sphere(3, 0.25);
    let perm = Rng::new(9).permutation(a.num_vertices());
    let mut b = a.permuted(&perm);
    for p in &mut b.positions {
        for c in p.iter_mut() {
            *c *= 1000.0;
        }
    }
    let (pa, pb) = (Prepared::new(a, 60).unwrap(), Prepared::new(b.clone(), 60).unwrap());
    let c = correspond(&pa, &pb, &small_options(), &mut |_| {}).unwrap();
    let d = c.dense.unwrap();
    let rows: Vec<usize> = (0..perm.len()).collect();
    let e = eval::evaluate_map(&FastMarching::new(&b), b.area(), &VertexMap { images: d.map.images }, &GroundTruth { source_vts: &rows, target_vts: &perm, target_sym: None }).unwrap();
    assert!(e.direct.mean < 0.01, "mean error {}", e.direct.mean);
}

#[test]
fn evaluation_refuses_inconsistent_ground_truth() {
    let m = shapes::grid(4, 4, 1.0, 1.0);
    let fm = FastMarching::new(&m);
    let map = VertexMap { images: (0..m.num_vertices()).collect() };
    let e = eval::evaluate_map(&fm, m.area(), &map, &GroundTruth { source_vts: &[0, 1], target_vts: &[0], target_sym: None }).unwrap_err().to_string();
    assert!(e.contains("row counts"), "{e}");
    let e = eval::evaluate_map(&fm, m.area(), &map, &GroundTruth { source_vts: &[0], target_vts: &[99], target_sym: None }).unwrap_err().to_string();
    assert!(e.contains("out of range"), "{e}");
    let bad = VertexMap { images: vec![0; 3] };
    let e = eval::evaluate_map(&fm, m.area(), &bad, &GroundTruth { source_vts: &[5], target_vts: &[0], target_sym: None }).unwrap_err().to_string();
    assert!(e.contains("out of range"), "{e}");
}
