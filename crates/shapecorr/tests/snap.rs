//! The local rigid snap (`dense::snap`) on generated shapes: the true map is a fixed point,
//! perturbed maps are mended, the map goes from A to B whatever the vertex counts, and bad
//! input is refused.

mod common;

use common::{exact_share, refuses_bad_maps, MovedCopy, PerturbedBentStrip, SpheresOfTwoSizes};
use shapecorr::dense::snap::{snap, SnapOptions};
use shapecorr::shapes;

/// Options whose ring counts apply as given on a mesh of `n` vertices.
fn rings_at(n: usize, patch: usize, search: usize) -> SnapOptions {
    SnapOptions { patch_rings: patch, search_rings: search, reference_vertices: n, ..SnapOptions::default() }
}

#[test]
fn the_true_map_of_a_moved_scaled_permuted_copy_is_a_fixed_point() {
    // B: A's copy with its vertices permuted, rotated, moved and twice as large.
    let MovedCopy { a, perm, b, flipped } = MovedCopy::new();
    let s = snap(&a, &b, &perm, &rings_at(a.num_vertices(), 3, 4)).unwrap();
    assert_eq!(s.images, perm);
    assert_eq!(s.changed, vec![0]);
    // The same with B's faces turned the other way (its normals inward): the normal term
    // follows B's orientation.
    let s = snap(&a, &flipped, &perm, &SnapOptions { normal_weight: 0.05, ..rings_at(a.num_vertices(), 3, 4) }).unwrap();
    assert_eq!(s.images, perm);
}

#[test]
fn a_perturbed_map_of_the_bent_strip_is_mended() {
    // The flat strip and its isometric bending onto a cylinder of radius 1, same vertex order:
    // the true map is the identity.
    let PerturbedBentStrip { a, b, truth, start, before } = PerturbedBentStrip::new();
    let s = snap(&a, &b, &start, &rings_at(a.num_vertices(), 2, 4)).unwrap();
    let after = exact_share(&s.images, &truth);
    assert!(after > 0.97, "exact images {before} -> {after}");
    assert!(s.changed[0] > 0 && s.changed.len() <= SnapOptions::default().rounds);
}

#[test]
fn the_map_goes_from_a_to_b_when_the_vertex_counts_differ() {
    // A: a sphere of 642 vertices; B: one of 2,562, rotated. The truth of A's vertex i is the
    // vertex of B nearest to its rotated position.
    let t = SpheresOfTwoSizes::new();
    let s = snap(&t.a, &t.b, &t.start, &rings_at(t.b.num_vertices(), 2, 4)).unwrap();
    t.check(&s.images);
}

#[test]
fn bad_maps_are_refused() {
    let a = shapes::icosphere(2, 1.0);
    let n = a.num_vertices();
    refuses_bad_maps(n, |m| snap(&a, &a, m, &SnapOptions::default()));
    let id: Vec<usize> = (0..n).collect();
    for w in [f64::NAN, -1.0, f64::INFINITY] {
        let e = snap(&a, &a, &id, &SnapOptions { normal_weight: w, ..SnapOptions::default() }).unwrap_err().to_string();
        assert!(e.contains("normal weight"), "{e}");
    }
    // 0 rounds: unchanged.
    let s = snap(&a, &a, &id, &SnapOptions { rounds: 0, ..SnapOptions::default() }).unwrap();
    assert_eq!((s.images, s.changed.len()), (id, 0));
}
