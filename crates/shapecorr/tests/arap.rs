//! The ARAP step before the snap (`dense::arap`) on generated shapes: the true map is a fixed
//! point, perturbed maps are mended, the map goes from A to B whatever the vertex counts, and
//! bad input is refused.

mod common;

use common::{exact_share, refuses_bad_maps, MovedCopy, PerturbedBentStrip, SpheresOfTwoSizes};
use shapecorr::dense::arap::{arap, ArapOptions};
use shapecorr::shapes;

/// Options whose weight and ring count apply as given on a mesh of `n` vertices.
fn at(n: usize, search: usize) -> ArapOptions {
    ArapOptions { search_rings: search, reference_vertices: n, ..ArapOptions::default() }
}

#[test]
fn the_true_map_of_a_moved_scaled_permuted_copy_is_a_fixed_point() {
    // B: A's copy with its vertices permuted, rotated, moved and twice as large.
    let MovedCopy { a, perm, b, flipped } = MovedCopy::new();
    let r = arap(&a, &b, &perm, &at(a.num_vertices(), 4)).unwrap();
    assert_eq!(r.images, perm);
    assert_eq!(r.changed, vec![0]);
    // B's faces turned the other way (its normals inward): the normal term follows B.
    let r = arap(&a, &flipped, &perm, &ArapOptions { normal_weight: 0.05, ..at(a.num_vertices(), 4) }).unwrap();
    assert_eq!(r.images, perm);
}

#[test]
fn a_perturbed_map_of_the_bent_strip_is_mended() {
    // The flat strip and its isometric bending onto a cylinder of radius 1, same vertex order:
    // the true map is the identity. The deformation is far from the rigid start (the strip is
    // bent by 229 degrees), so the rotations must follow the bending.
    let PerturbedBentStrip { a, b, truth, start, before } = PerturbedBentStrip::new();
    let r = arap(&a, &b, &start, &at(a.num_vertices(), 4)).unwrap();
    let after = exact_share(&r.images, &truth);
    assert!(after > 0.97, "exact images {before} -> {after}");
    assert!(r.changed[0] > 0 && r.changed.len() <= ArapOptions::default().rounds);
    // One round with a single alternation does less: the rotations start at the identity.
    let one = arap(&a, &b, &start, &ArapOptions { rounds: 1, inner: 1, ..at(a.num_vertices(), 4) }).unwrap();
    assert!(exact_share(&one.images, &truth) < after, "{} vs {after}", exact_share(&one.images, &truth));
}

#[test]
fn the_map_goes_from_a_to_b_when_the_vertex_counts_differ() {
    // A: a sphere of 642 vertices; B: one of 2,562, rotated. The truth of A's vertex i is the
    // vertex of B nearest to its rotated position.
    let t = SpheresOfTwoSizes::new();
    let r = arap(&t.a, &t.b, &t.start, &at(t.b.num_vertices(), 4)).unwrap();
    t.check(&r.images);
}

#[test]
fn bad_maps_and_weights_are_refused() {
    let a = shapes::icosphere(2, 1.0);
    let n = a.num_vertices();
    refuses_bad_maps(n, |m| arap(&a, &a, m, &ArapOptions::default()));
    let id: Vec<usize> = (0..n).collect();
    for w in [f64::NAN, -1.0, f64::INFINITY] {
        let e = arap(&a, &a, &id, &ArapOptions { normal_weight: w, ..ArapOptions::default() }).unwrap_err().to_string();
        assert!(e.contains("normal weight"), "{e}");
    }
    for w in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
        let e = arap(&a, &a, &id, &ArapOptions { data_weight: w, ..ArapOptions::default() }).unwrap_err().to_string();
        assert!(e.contains("data weight"), "{e}");
    }
    // 0 rounds: unchanged.
    let r = arap(&a, &a, &id, &ArapOptions { rounds: 0, ..ArapOptions::default() }).unwrap();
    assert_eq!((r.images, r.changed.len()), (id, 0));
}
