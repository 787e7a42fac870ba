//! The dense stage (functional maps, ZoomOut), the whole pipeline and the evaluation protocol on
//! generated shapes.

use shapecorr::correspond::{correspond, CorrespondOptions, DistanceRowsMethod, ExtensionOptions, Prepared, StartChoice, WksResidual};
use shapecorr::dense::nn::nearest_rows;
use shapecorr::dense::arap::{arap, ArapOptions};
use shapecorr::dense::snap::{snap, SnapOptions};
use shapecorr::dense::{dense_map, orientation_agreement, DenseMap, DenseOptions, DenseShape, DenseSolver, VertexMap};
use shapecorr::eval::{self, ErrorStats, GroundTruth, MapFile};
use shapecorr::geodesic::FastMarching;
use shapecorr::util::Rng;
use shapecorr::matching::Orientation;
use shapecorr::{shapes, Mesh};

fn quick_options() -> CorrespondOptions {
    let mut o = CorrespondOptions::default();
    o.sparse.fine = 24;
    o.sparse.y_samples = Some(120);
    o.screen_samples = 16;
    o
}

/// Direct errors of `map` (A to B) against the truth `truth[i]` (vertex of B for vertex i).
fn errors(b: &Mesh, map: &[usize], truth: &[usize]) -> ErrorStats {
    let fm = FastMarching::new(b);
    let rows: Vec<usize> = (0..truth.len()).collect();
    let gt = GroundTruth { source_vts: &rows, target_vts: truth, target_sym: None };
    eval::evaluate_map(&fm, b.area(), &VertexMap { images: map.to_vec() }, &gt).unwrap().direct
}

/// Asserts that `map` (A to B) recovers the truth `truth` almost exactly (`what` names the run).
fn assert_recovered(b: &Mesh, map: &[usize], truth: &[usize], what: &str) {
    let e = errors(b, map, truth);
    assert!(e.mean < 0.01 && e.within_005 > 0.99, "mean {} within 0.05 {}{what}", e.mean, e.within_005);
}

#[test]
fn identity_map_has_zero_error_and_a_one_step_shift_has_the_known_error() {
    // Grid 21 x 11 over 2 x 1: spacing h = 0.1 along x, area 2.
    let m = shapes::grid(20, 10, 2.0, 1.0);
    let n = m.num_vertices();
    let fm = FastMarching::new(&m);
    let ids: Vec<usize> = (0..n).collect();
    let gt = GroundTruth { source_vts: &ids, target_vts: &ids, target_sym: None };
    let e = eval::evaluate_map(&fm, m.area(), &VertexMap { images: ids.clone() }, &gt).unwrap();
    assert_eq!(e.direct.mean, 0.0);
    assert_eq!(e.direct.within_005, 1.0);
    // Shift every vertex one step along +x (the last column stays): along grid lines fast
    // marching is exact, so the error is h / sqrt(area) on every shifted vertex.
    let x = |v: usize| v % 21;
    let shifted: Vec<usize> = (0..n).map(|v| if x(v) < 20 { v + 1 } else { v }).collect();
    let e = eval::evaluate_map(&fm, m.area(), &VertexMap { images: shifted }, &gt).unwrap();
    let expect = 0.1 / 2f64.sqrt();
    let moved: Vec<f64> = (0..n).filter(|&v| x(v) < 20).map(|v| e.errors[v]).collect();
    assert!(moved.iter().all(|d| (d - expect).abs() < 1e-9), "{:?}", &moved[..5]);
    assert!((e.direct.mean - expect * 20.0 / 21.0).abs() < 1e-9);
    // Symmetric credit can only lower the error.
    let sym: Vec<usize> = (0..n).map(|v| v - x(v) + (20 - x(v))).collect();
    let gt = GroundTruth { source_vts: &ids, target_vts: &ids, target_sym: Some(&sym) };
    let e = eval::evaluate_map(&fm, m.area(), &VertexMap { images: sym.clone() }, &gt).unwrap();
    assert!(e.symmetric.as_ref().unwrap().mean == 0.0 && e.direct.mean > 0.1);
}

#[test]
fn nearest_rows_is_exact() {
    let mut rng = Rng::new(3);
    let p = faer::Mat::from_fn(300, 7, |_, _| rng.normal());
    let q = faer::Mat::from_fn(50, 7, |_, _| rng.normal());
    let got = nearest_rows(p.as_ref(), q.as_ref());
    for (i, &g) in got.iter().enumerate() {
        let d = |j: usize| (0..7).map(|c| (p[(j, c)] - q[(i, c)]).powi(2)).sum::<f64>();
        let best = (0..300).min_by(|&a, &b| d(a).total_cmp(&d(b))).unwrap();
        assert_eq!(g, best);
    }
}

/// The search equals a plain double-precision scan (ties to the lowest index, NaN points never
/// chosen) for point and query counts around the screen's group (16 points), kernel (6
/// queries) and task (60 queries) sizes, in dimensions around the vector width, with
/// duplicated points.
#[test]
fn nearest_rows_equals_the_plain_scan_around_block_sizes() {
    let mut rng = Rng::new(11);
    for &(np, nq, d) in &[(1usize, 1usize, 1usize), (15, 5, 2), (16, 6, 8), (17, 7, 9), (33, 59, 16), (48, 60, 30), (49, 61, 33), (200, 130, 61), (97, 121, 100)] {
        let mut p = faer::Mat::from_fn(np, d, |_, _| rng.normal());
        // Duplicates (the lower index must win) and a NaN point (never chosen).
        if np > 10 {
            for c in 0..d {
                p[(np - 1, c)] = p[(3, c)];
                p[(np - 2, c)] = p[(7, c)];
            }
            p[(5, d - 1)] = f64::NAN;
        }
        let q = faer::Mat::from_fn(nq, d, |i, c| if np > 10 && i % 4 == 0 { p[((i / 4) % 2 * 4 + 3, c)] + 1e-3 } else { rng.normal() });
        let got = nearest_rows(p.as_ref(), q.as_ref());
        assert_eq!(got.len(), nq);
        for (i, &g) in got.iter().enumerate() {
            let dist = |j: usize| (0..d).map(|c| (p[(j, c)] - q[(i, c)]).powi(2)).sum::<f64>();
            let mut best = (f64::INFINITY, 0usize);
            for j in 0..np {
                if dist(j) < best.0 {
                    best = (dist(j), j);
                }
            }
            assert!(np <= 10 || g != 5, "np {np} d {d} query {i}: the NaN point was chosen");
            assert!((dist(g) - best.0).abs() <= 1e-12 * (1.0 + best.0), "np {np} nq {nq} d {d} query {i}: {g} at {} against {} at {}", dist(g), best.1, best.0);
            assert!(np <= 10 || (g != np - 1 && g != np - 2), "np {np} d {d} query {i}: a duplicate's higher index won");
        }
    }
}

/// Points far closer together than single precision resolves at their distance from the
/// origin: the double-precision check still picks the true nearest one.
#[test]
fn nearest_rows_resolves_below_single_precision() {
    let p = faer::Mat::from_fn(200, 3, |j, c| if c == 0 { 10.0 + j as f64 * 1e-4 } else { 10.0 });
    let q = faer::Mat::from_fn(200, 3, |i, c| if c == 0 { 10.0 + ((i * 37) % 200) as f64 * 1e-4 + 3e-5 } else { 10.0 });
    let got = nearest_rows(p.as_ref(), q.as_ref());
    for (i, &g) in got.iter().enumerate() {
        assert_eq!(g, (i * 37) % 200, "query {i}");
    }
}

#[test]
fn pipeline_recovers_a_vertex_permuted_copy() {
    // Vertex i of a is vertex truth[i] of b.
    let (b, truth, pa, pb) = permuted_fine_sphere(11, 100);
    let c = correspond(&pa, &pb, &quick_options(), &mut |_| {}).unwrap();
    let d = c.dense.expect("dense map");
    assert_eq!(d.map.images.len(), pa.mesh.num_vertices());
    assert_recovered(&b, &d.map.images, &truth, "");
    assert!(d.orientation_agreement > 0.95);
    assert_eq!((d.c_ab.nrows(), d.c_ab.ncols()), (100, 100));
    // The finished starts are reported; the kept one is the map returned, with the lowest score.
    assert!(!c.finals.is_empty());
    let kept: Vec<_> = c.finals.iter().filter(|f| f.kept).collect();
    assert_eq!(kept.len(), 1);
    assert_eq!(kept[0].map.images, d.map.images);
    assert_eq!(Some(kept[0].start), c.chosen);
    assert!(c.finals.iter().all(|f| f.score >= kept[0].score));
    // The WKS residual of the true map is zero (the copy has the same spectrum); a map that
    // sends each vertex to the image of another is not.
    let w = WksResidual::new(&pa, &pa.pairs, &pb, &pb.pairs).unwrap();
    assert!(w.of(&truth) < 1e-6, "residual of the true map {}", w.of(&truth));
    let n = truth.len();
    let shifted: Vec<usize> = (0..n).map(|v| truth[(v + n / 2) % n]).collect();
    assert!(w.of(&shifted) > 100.0 * w.of(&truth).max(1e-9), "residual of a wrong map {}", w.of(&shifted));
}

/// The polish's extension: ZoomOut goes on from the polished map to more eigenfunctions than
/// the rest of the stage uses, which sees only its own eigenpairs (the same finished maps as
/// without the extension), and the permuted copy is still recovered.
#[test]
fn the_extension_goes_on_to_more_eigenfunctions_after_the_rest_of_the_stage() {
    let (b, perm, pa, pb) = permuted_fine_sphere(11, 90);
    let with = |extend_to: usize| {
        let mut o = quick_options();
        o.dense.as_mut().unwrap().zoomout.as_mut().unwrap().k_end = 60;
        o.extension = Some(ExtensionOptions { to: extend_to, ..Default::default() });
        correspond(&pa, &pb, &o, &mut |_| {}).unwrap()
    };
    let (off, on, beyond) = (with(60), with(90), with(500));
    let extension = |c: &shapecorr::correspond::Correspondence| c.timings.iter().any(|(s, _)| s == "extension");
    // At the stage's own basis size nothing runs; above it, up to the eigenpairs there are.
    assert!(!extension(&off) && extension(&on) && extension(&beyond));
    let size = |c: &shapecorr::correspond::Correspondence| c.dense.as_ref().map(|d| (d.c_ba.nrows(), d.c_ba.ncols()));
    assert_eq!(size(&off), Some((60, 60)));
    assert_eq!(size(&on), Some((90, 90)));
    assert_eq!(size(&beyond), Some((90, 90)));
    // Everything before it is the same: the 60 eigenpairs the stage uses without it.
    assert_eq!(off.finals.len(), on.finals.len());
    for (x, y) in off.finals.iter().zip(&on.finals) {
        assert_eq!(x.map.images, y.map.images);
        assert_eq!(x.score.to_bits(), y.score.to_bits());
    }
    // ... and the same as with shapes prepared with those 60 eigenpairs only.
    let leading = |p: &Prepared| Prepared {
        mesh: p.mesh.clone(),
        lb: p.lb.clone(),
        pairs: shapecorr::spectral::Eigenpairs { values: p.pairs.values[..60].to_vec(), vectors: p.pairs.vectors.subcols(0, 60).to_owned() },
        eigen_info: p.eigen_info.clone(),
        fm: p.fm.clone(),
        seconds: p.seconds,
    };
    let mut o = quick_options();
    o.dense.as_mut().unwrap().zoomout.as_mut().unwrap().k_end = 60;
    let short = correspond(&leading(&pa), &leading(&pb), &o, &mut |_| {}).unwrap();
    assert_eq!(short.dense.as_ref().unwrap().map.images, off.dense.as_ref().unwrap().map.images);
    assert_eq!(short.finals.len(), off.finals.len());
    for (x, y) in short.finals.iter().zip(&off.finals) {
        assert_eq!(x.score.to_bits(), y.score.to_bits());
    }
    assert_recovered(&b, &on.dense.as_ref().unwrap().map.images, &perm, "");
    // With the search in mesh neighbourhoods (as for 100k+ vertices), whose steps use the
    // final ZoomOut's subsample.
    let mut o = quick_options();
    o.dense.as_mut().unwrap().zoomout.as_mut().unwrap().k_end = 60;
    o.dense.as_mut().unwrap().exact_nn_max = 0;
    o.extension = Some(ExtensionOptions { to: 90, ..Default::default() });
    let local = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert!(extension(&local));
    assert_eq!(size(&local), Some((90, 90)));
    let e = errors(&b, &local.dense.as_ref().unwrap().map.images, &perm);
    assert!(e.mean < 0.02, "mean {} with the neighbourhood search", e.mean);
    // With the exact search over all of B (`exact`) instead of the tracked one: the same
    // finished maps before it, the same basis, and the copy is recovered as well.
    let mut o = quick_options();
    o.dense.as_mut().unwrap().zoomout.as_mut().unwrap().k_end = 60;
    o.extension = Some(ExtensionOptions { to: 90, exact: true, ..Default::default() });
    let exact = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert!(extension(&exact));
    assert_eq!(size(&exact), Some((90, 90)));
    for (x, y) in off.finals.iter().zip(&exact.finals) {
        assert_eq!(x.map.images, y.map.images);
    }
    assert_recovered(&b, &exact.dense.as_ref().unwrap().map.images, &perm, " with the exact search");
}

/// A finer bumpy sphere A (4 subdivisions) and its copy B with vertices permuted by `seed`, each
/// prepared with `k` eigenpairs: `(B, perm, A prepared, B prepared)`, vertex `i` of A being
/// vertex `perm[i]` of B.
fn permuted_fine_sphere(seed: u64, k: usize) -> (Mesh, Vec<usize>, Prepared, Prepared) {
    let a = shapes::bumpy_sphere(4, 0.25);
    let perm = Rng::new(seed).permutation(a.num_vertices());
    let b = a.permuted(&perm);
    let (pa, pb) = (Prepared::new(a, k).unwrap(), Prepared::new(b.clone(), k).unwrap());
    (b, perm, pa, pb)
}

/// A bumpy sphere and its copy with vertices permuted by `seed`, prepared with 60 eigenpairs.
fn permuted_sphere(seed: u64) -> (Prepared, Prepared) {
    perturbed_sphere(seed, 0.0)
}

/// As [`permuted_sphere`], with every coordinate of the copy moved by `jitter` times a normal
/// sample (none when 0).
fn perturbed_sphere(seed: u64, jitter: f64) -> (Prepared, Prepared) {
    let a = shapes::bumpy_sphere(3, 0.25);
    let perm = Rng::new(seed).permutation(a.num_vertices());
    let mut b = a.permuted(&perm);
    if jitter != 0.0 {
        let mut rng = Rng::new(5);
        for p in &mut b.positions {
            for x in p.iter_mut() {
                *x += jitter * rng.normal();
            }
        }
    }
    (Prepared::new(a, 60).unwrap(), Prepared::new(b, 60).unwrap())
}

/// [`quick_options`] where the retry always runs and finishes every distinct screened start
/// (no landmark-free final beside the first).
fn retry_everything() -> CorrespondOptions {
    let mut o = quick_options();
    o.free_final = false;
    o.retry_orientation = 2.0;
    o.retry_starts = 0;
    o.retry_screen_ratio = f64::INFINITY;
    o
}

#[test]
fn a_retry_replaces_the_kept_map_only_by_a_more_direct_one() {
    let (pa, pb) = permuted_sphere(7);
    // Always retry: every distinct screened start is finished.
    let mut o = retry_everything();
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let first = &c.finals[0];
    let kept = c.finals.iter().find(|f| f.kept).expect("one kept");
    assert_eq!(c.finals.iter().filter(|f| f.kept).count(), 1);
    if kept.start != first.start {
        assert!(kept.orientation_agreement > first.orientation_agreement + o.retry_margin && kept.score < first.score && kept.descriptor_residual <= first.descriptor_residual);
    }
    // Each start is finished once.
    let mut s: Vec<usize> = c.finals.iter().map(|f| f.start).collect();
    s.sort_unstable();
    s.dedup();
    assert_eq!(s.len(), c.finals.len());
    assert_eq!(c.dense.as_ref().unwrap().map.images, kept.map.images);
    // A cap on the retry finishes the first starts of the same order, with the same maps.
    assert!(c.finals.len() >= 3, "the test needs at least two retried starts, has {}", c.finals.len() - 1);
    o.retry_starts = 1;
    let capped = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert_eq!(capped.finals.len(), 2);
    for (x, y) in capped.finals.iter().zip(&c.finals) {
        assert_eq!((x.start, &x.map.images), (y.start, &y.map.images));
    }
}

#[test]
fn the_retry_finishes_only_starts_screened_below_the_kept_one() {
    // A permuted copy with its vertices moved a little: no start is exact, so every screened
    // score is positive.
    let (pa, pb) = perturbed_sphere(7, 0.01);
    let mut o = retry_everything();
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let first = &c.finals[0];
    assert!(c.finals.len() >= 3, "the test needs at least two retried starts, has {}", c.finals.len() - 1);
    // With a ratio between those of the retried starts, exactly those screened below it
    // times the first start's are finished, with the same maps.
    let screened = |i: usize| shapecorr::dense::repair::oriented_distortion(c.screening[i].distortion, c.screening[i].orientation_agreement, o.final_orientation_power);
    let mut ratios: Vec<f64> = c.finals[1..].iter().map(|f| screened(f.start) / screened(first.start)).collect();
    ratios.sort_by(f64::total_cmp);
    assert!(ratios.iter().all(|r| r.is_finite()) && ratios[0] < ratios[ratios.len() - 1], "ratios {ratios:?}");
    let ratio = 0.5 * (ratios[0] + ratios[ratios.len() - 1]);
    o.retry_screen_ratio = ratio;
    let gated = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let mut want: Vec<usize> = c.finals[1..].iter().filter(|f| screened(f.start) < ratio * screened(first.start)).map(|f| f.start).collect();
    let mut got: Vec<usize> = gated.finals[1..].iter().map(|f| f.start).collect();
    assert!(!want.is_empty() && want.len() < c.finals.len() - 1);
    assert_eq!(gated.finals[0].start, first.start);
    got.sort_unstable();
    want.sort_unstable();
    assert_eq!(got, want);
    for g in &gated.finals {
        assert_eq!(g.map.images, c.finals.iter().find(|f| f.start == g.start).unwrap().map.images);
    }
    // A ratio of 0 finishes no further start.
    o.retry_screen_ratio = 0.0;
    assert_eq!(correspond(&pa, &pb, &o, &mut |_| {}).unwrap().finals.len(), 1);
}

/// `finish_all_seam`: when the kept map's seam is longer than it (and its orientation
/// agreement below `finish_all_orientation`), every distinct screened start is finished, and
/// of those that score below `finish_all_slack` times the kept map's score the one with the
/// shortest seam replaces it (`finish_all_earlier` off); with `finish_all_earlier`, the least
/// torn of those and the kept map is kept.
#[test]
fn a_torn_map_finishes_every_start_and_keeps_the_least_torn_lower_score() {
    let (pa, pb) = perturbed_sphere(7, 0.01);
    let mut o = quick_options();
    o.free_final = false;
    o.retry_orientation = 0.0;
    o.retry_seam = f64::INFINITY;
    o.retry_turned = f64::INFINITY;
    o.finish_all_seam = f64::INFINITY;
    o.finish_all_earlier = false;
    let plain = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert_eq!(plain.finals.len(), 1);
    // Always (every seam is above -1, every agreement below 2).
    o.finish_all_seam = -1.0;
    o.finish_all_orientation = 2.0;
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert!(c.finals.len() >= 3, "the test needs at least two more starts, has {}", c.finals.len() - 1);
    assert_eq!((c.finals[0].start, &c.finals[0].map.images), (plain.finals[0].start, &plain.finals[0].map.images));
    let mut s: Vec<usize> = c.finals.iter().map(|f| f.start).collect();
    s.sort_unstable();
    s.dedup();
    assert_eq!(s.len(), c.finals.len(), "each start is finished once");
    assert_eq!(c.finals.iter().filter(|f| f.kept).count(), 1);
    let kept = c.finals.iter().find(|f| f.kept).unwrap();
    assert_eq!(c.dense.as_ref().unwrap().map.images, kept.map.images);
    let bound = o.finish_all_slack * c.finals[0].score;
    let lower: Vec<_> = c.finals[1..].iter().filter(|f| f.score < bound).collect();
    match lower.iter().map(|f| f.seam).min_by(f64::total_cmp) {
        None => assert_eq!(kept.start, c.finals[0].start),
        Some(least) => assert!(kept.start != c.finals[0].start && kept.score < bound && kept.seam == least),
    }
    // With `finish_all_earlier` (only the first map was finished before): the same maps, and
    // the least torn of the first and those that score lower, the first on a tie.
    o.finish_all_earlier = true;
    let e = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert_eq!(e.finals.iter().map(|f| (f.start, &f.map.images)).collect::<Vec<_>>(), c.finals.iter().map(|f| (f.start, &f.map.images)).collect::<Vec<_>>());
    let kept = e.finals.iter().find(|f| f.kept).unwrap();
    let least = lower.iter().map(|f| f.seam).fold(e.finals[0].seam, f64::min);
    assert_eq!(kept.seam, least);
    if least == e.finals[0].seam {
        assert_eq!(kept.start, e.finals[0].start);
    }
    o.finish_all_earlier = false;
    // Not for a seam at the threshold (strictly longer only), nor for an agreement at it.
    o.finish_all_seam = plain.finals[0].seam;
    assert_eq!(correspond(&pa, &pb, &o, &mut |_| {}).unwrap().finals.len(), 1);
    o.finish_all_seam = -1.0;
    o.finish_all_orientation = plain.finals[0].orientation_agreement;
    assert_eq!(correspond(&pa, &pb, &o, &mut |_| {}).unwrap().finals.len(), 1);
}

/// `retry_turned`: the retry runs for a kept map whose repair rejected a candidate whose
/// orientation agreement fell by more than it, and only then (orientation and seam rules off).
#[test]
fn the_retry_runs_when_the_repair_rejected_a_turned_candidate() {
    let (pa, pb) = perturbed_sphere(7, 0.01);
    let mut o = retry_everything();
    o.retry_orientation = 0.0;
    o.retry_seam = f64::INFINITY;
    o.retry_turned = f64::INFINITY;
    // A repair that always finds outliers (no tolerance), with a candidate from a poor start
    // (ZoomOut from 2 functions), which it rejects.
    o.repair = Some(shapecorr::dense::repair::RepairOptions { outlier_factor: 1.0, min_outlier: 0.0, k_start: 2, ..Default::default() });
    let plain = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert_eq!(plain.finals.len(), 1);
    // Any fall at all (a threshold below every possible one): a retry exactly when the kept
    // map's repair made a candidate and rejected it.
    o.retry_turned = -2.0;
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let rejected = plain.repair.iter().any(|r| r.outliers > 0 && !r.accepted);
    assert_eq!(c.finals.len() > 1, rejected, "repair {:?}, {} finals", plain.repair, c.finals.len());
    assert_eq!(c.finals[0].map.images, plain.finals[0].map.images);
    // A threshold above the fall the repair saw: no retry.
    let fall = plain.repair.iter().filter(|r| r.outliers > 0 && !r.accepted).map(|r| r.orientation_before - r.orientation_after).fold(f64::NEG_INFINITY, f64::max);
    if fall.is_finite() {
        o.retry_turned = fall + 1e-9;
        assert_eq!(correspond(&pa, &pb, &o, &mut |_| {}).unwrap().finals.len(), 1);
    }
}

#[test]
fn the_refined_sparse_candidate_is_the_dense_map_at_farthest_points() {
    use shapecorr::matching::Orientation;
    use shapecorr::sampling::{farthest_point_sampling, FpsOptions};
    let (pa, pb) = permuted_sphere(3);
    let o = quick_options();
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let d = c.dense.as_ref().expect("dense map");
    let first = &c.sparse.candidates[0];
    assert!(first.dense_refined && c.sparse.candidates[1..].iter().all(|k| !k.dense_refined));
    // The repair samples of A (farthest points), each with its image under the dense map.
    let samples = farthest_point_sampling(&pa.fm, o.repair_samples, &FpsOptions::default()).unwrap().samples;
    assert_eq!(first.pairs, samples.iter().map(|&v| (v, d.map.images[v])).collect::<Vec<_>>());
    assert_eq!(first.orientation, Orientation::Preserving);
    assert_eq!(first.orientation_agreement, d.orientation_agreement);
    // The copy is recovered at every sample, so both terms of dis vanish: equal distances and
    // equal descriptors.
    let truth: Vec<usize> = (0..pa.mesh.num_vertices()).map(|v| (0..pb.mesh.num_vertices()).find(|&w| pb.mesh.positions[w] == pa.mesh.positions[v]).unwrap()).collect();
    assert!(first.pairs.iter().all(|&(v, w)| truth[v] == w));
    assert!(first.cost.abs() < 1e-6, "cost of the exact map {}", first.cost);
    // The reflected candidate, when there is one, comes second.
    if let Some(pos) = c.sparse.candidates.iter().position(|k| k.orientation == Orientation::Reversing) {
        assert_eq!(pos, 1);
    }
    // Off: the sparse stage's candidates alone, the dense map unchanged.
    let off = correspond(&pa, &pb, &CorrespondOptions { refined_sparse: false, ..o }, &mut |_| {}).unwrap();
    assert!(off.sparse.candidates.iter().all(|k| !k.dense_refined));
    assert_eq!(off.sparse.candidates.len() + 1, c.sparse.candidates.len());
    assert_eq!(off.dense.unwrap().map.images, d.map.images);
}

#[test]
fn start_choice_by_orientation_takes_the_most_direct_quick_map_first() {
    let (pa, pb) = permuted_sphere(5);
    let mut o = quick_options();
    o.choice = StartChoice::Orientation;
    o.final_candidates = 2;
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let best = c.screening.iter().map(|s| s.orientation_agreement).fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(c.screening[c.finals[0].start].orientation_agreement, best);
    // With several finished starts each has its residual; the kept one has the lowest score.
    let kept = c.finals.iter().find(|f| f.kept).expect("one kept");
    for f in &c.finals {
        assert!(f.score >= kept.score);
        if c.finals.len() > 1 {
            assert!(f.descriptor_residual.is_finite() && f.descriptor_residual >= 0.0);
        }
    }
}

/// The pipeline with the options `o` on a 4 x 1 strip and its bent copy (same vertex order,
/// so the truth is the identity): B, the dense map, and the mean errors against the identity
/// and against the half turn (the rectangle's other orientation-preserving isometry).
fn bent_strip_map_with(o: &CorrespondOptions) -> (Mesh, DenseMap, f64, f64) {
    let (nx, ny) = (48, 12);
    let a = shapes::grid(nx, ny, 4.0, 1.0);
    let b = shapes::bent_strip(nx, ny, 4.0, 1.0, 1.2);
    let n = a.num_vertices();
    let id: Vec<usize> = (0..n).collect();
    let half: Vec<usize> = (0..n).map(|v| n - 1 - v).collect();
    let (pa, pb) = (Prepared::new(a, 100).unwrap(), Prepared::new(b.clone(), 100).unwrap());
    let d = correspond(&pa, &pb, o, &mut |_| {}).unwrap().dense.expect("dense map");
    let (e_id, e_half) = (errors(&b, &d.map.images, &id).mean, errors(&b, &d.map.images, &half).mean);
    (b, d, e_id, e_half)
}

/// Asserts that the pipeline with `o` finds one of the bent strip's two isometries almost
/// exactly and keeps the orientation ([`bent_strip_map_with`]).
fn assert_recovers_bent_strip(o: &CorrespondOptions) {
    let (_, d, e_id, e_half) = bent_strip_map_with(o);
    assert!(e_id.min(e_half) < 0.02, "bent strip: identity {e_id}, half turn {e_half}");
    assert!(d.orientation_agreement > 0.9, "orientation {}", d.orientation_agreement);
}

/// With fast-marching distance rows in every stage (`--rows fmm`; the default is the heat
/// method, which the other tests run), the pipeline still recovers the permuted copy and the
/// bent strip's isometry.
#[test]
fn fast_marching_distance_rows_keep_the_recoveries() {
    let mut o = quick_options();
    o.rows = DistanceRowsMethod::FastMarching;
    let (b, perm, pa, pb) = permuted_fine_sphere(11, 100);
    let d = correspond(&pa, &pb, &o, &mut |_| {}).unwrap().dense.expect("dense map");
    assert_recovered(&b, &d.map.images, &perm, "");
    assert_recovers_bent_strip(&o);
}

#[test]
fn pipeline_recovers_the_bent_strip_isometry() {
    // The pipeline must find one of the two isometries almost exactly and keep the orientation.
    assert_recovers_bent_strip(&quick_options());
}

/// A coarse and a fine copy of the same bumpy sphere, mapped from known landmarks (the nearest
/// fine vertex of each of 30 coarse vertices) with `exact_nn_max`: A, B, the dense map and the
/// truth (the nearest vertex of B in space to each vertex of A).
fn coarse_to_fine_map(exact_nn_max: usize) -> (Mesh, Mesh, DenseMap, Vec<usize>) {
    let a = shapes::bumpy_sphere(3, 0.25);
    let b = shapes::bumpy_sphere(4, 0.25);
    let d2 = |p: [f64; 3], q: [f64; 3]| (0..3).map(|c| (p[c] - q[c]).powi(2)).sum::<f64>();
    let near = |p: [f64; 3]| (0..b.num_vertices()).min_by(|&x, &y| d2(b.positions[x], p).total_cmp(&d2(b.positions[y], p))).unwrap();
    let landmarks: Vec<(usize, usize)> = (0..30).map(|i| i * a.num_vertices() / 30).map(|v| (v, near(a.positions[v]))).collect();
    let (pa, pb) = (Prepared::new(a.clone(), 80).unwrap(), Prepared::new(b.clone(), 80).unwrap());
    let opts = DenseOptions { zoomout: Some(shapecorr::dense::ZoomOutOptions { k_end: 80, step: 5, subsample: 0, transport: Some(Default::default()) }), exact_nn_max, ..Default::default() };
    let d = dense_map(
        &DenseShape { mesh: &pa.mesh, mass: &pa.lb.mass, pairs: &pa.pairs },
        &DenseShape { mesh: &pb.mesh, mass: &pb.lb.mass, pairs: &pb.pairs },
        &landmarks,
        &opts,
    )
    .unwrap();
    let truth: Vec<usize> = a.positions.iter().map(|&p| near(p)).collect();
    (a, b, d, truth)
}

/// The extension's tracked search (each map sought near the images of the step before and
/// of its cell's seed) follows the exact ZoomOut: from a coarse map between two shapes that
/// are not isometric (12 functions, no ZoomOut) to 80 functions, the exact steps move many
/// images, and the tracked ones land where they do on nearly every vertex, as close to the
/// truth.
#[test]
fn the_tracked_extension_follows_the_exact_one() {
    use shapecorr::dense::{DenseSolver, ZoomOutOptions};
    // Not an isometry: the same sphere with bumps of another height (the truth: the same vertex).
    let a = shapes::bumpy_sphere(4, 0.15);
    let b = shapes::bumpy_sphere(4, 0.45);
    let landmarks: Vec<(usize, usize)> = (0..30).map(|i| i * a.num_vertices() / 30).map(|v| (v, v)).collect();
    let (pa, pb) = (Prepared::new(a.clone(), 80).unwrap(), Prepared::new(b.clone(), 80).unwrap());
    let (da, db) = (
        DenseShape { mesh: &pa.mesh, mass: &pa.lb.mass, pairs: &pa.pairs },
        DenseShape { mesh: &pb.mesh, mass: &pb.lb.mass, pairs: &pb.pairs },
    );
    // The start: the landmark fit at 12 functions, without ZoomOut (a coarse map).
    let opts = DenseOptions { k_fit: 12, zoomout: None, ..Default::default() };
    let solver = DenseSolver::new(&da, &db, &opts).unwrap();
    let start = solver.dense_map(&landmarks).unwrap();
    let exact = solver.extended(&start.c_ba, &pa.pairs, &pb.pairs, &ZoomOutOptions { k_end: 80, step: 10, subsample: 0, transport: None });
    let tracked = solver.extended_local(&start.c_ba, &start.map.images, &pa.pairs, &pb.pairs, 80, 10);
    assert_eq!((tracked.c_ba.nrows(), tracked.c_ba.ncols()), (80, 80));
    assert_eq!(tracked.zoomout_iterations, exact.zoomout_iterations);
    let differ = |x: &[usize], y: &[usize]| x.iter().zip(y).filter(|(p, q)| p != q).count();
    let n = a.num_vertices();
    let moved = differ(&start.map.images, &exact.map.images);
    assert!(moved > n / 10, "the exact extension moved {moved} of {n} images");
    let apart = differ(&tracked.map.images, &exact.map.images);
    assert!(apart * 50 < n, "the tracked extension differs from the exact one on {apart} of {n} vertices");
    let truth: Vec<usize> = (0..n).collect();
    let (ex, et) = (errors(&b, &exact.map.images, &truth).mean, errors(&b, &tracked.map.images, &truth).mean);
    assert!(et <= 1.05 * ex + 1e-4, "errors: exact {ex}, tracked {et}");
}

/// The bidirectional ZoomOut (the transport polish's): from a coarse landmark fit (12
/// functions) between a bumpy sphere and its vertex-permuted copy it recovers the permutation,
/// on subsamples and on every vertex; and it treats its two shapes alike: from B to A with
/// `c0^T` its functional map is exactly the transpose of the one from A to B (each iteration
/// goes on with the mean of the two directions' fits), and its map inverts the permutation.
#[test]
fn bidirectional_zoomout_recovers_a_permuted_copy_and_treats_both_shapes_alike() {
    use shapecorr::dense::{DenseSolver, ZoomOutOptions};
    let (b, perm, pa, pb) = permuted_fine_sphere(5, 60);
    let n = pa.mesh.num_vertices();
    let landmarks: Vec<(usize, usize)> = (0..30).map(|i| i * n / 30).map(|v| (v, perm[v])).collect();
    let (da, db) = (
        DenseShape { mesh: &pa.mesh, mass: &pa.lb.mass, pairs: &pa.pairs },
        DenseShape { mesh: &pb.mesh, mass: &pb.lb.mass, pairs: &pb.pairs },
    );
    let opts = DenseOptions { k_fit: 12, zoomout: None, ..Default::default() };
    let (solver, reverse) = (DenseSolver::new(&da, &db, &opts).unwrap(), DenseSolver::new(&db, &da, &opts).unwrap());
    let c0 = solver.fit(&landmarks).unwrap();
    let mut inverse = vec![0; n];
    for (i, &j) in perm.iter().enumerate() {
        inverse[j] = i;
    }
    for subsample in [0, 400] {
        let z = ZoomOutOptions { k_end: 60, step: 10, subsample, transport: None };
        let there = solver.dense_map_bidirectional(c0.clone(), &z);
        assert_eq!((there.c_ba.nrows(), there.c_ba.ncols(), there.zoomout_iterations), (60, 60, 5));
        assert_recovered(&b, &there.map.images, &perm, &format!(" (subsample {subsample})"));
        let back = reverse.dense_map_bidirectional(c0.transpose().to_owned(), &z);
        let worst = (0..60).flat_map(|i| (0..60).map(move |j| (i, j))).map(|(i, j)| (back.c_ba[(i, j)] - there.c_ba[(j, i)]).abs()).fold(0.0, f64::max);
        assert_eq!(worst, 0.0, "B to A is not the transpose of A to B (subsample {subsample})");
        assert_recovered(&pa.mesh, &back.map.images, &inverse, &format!(" (B to A, subsample {subsample})"));
    }
}

#[test]
fn map_direction_with_different_vertex_counts() {
    // The map must have one entry per vertex of A, point into B, and send each vertex of A
    // near the same point in space.
    let (a, b, d, truth) = coarse_to_fine_map(DenseOptions::default().exact_nn_max);
    assert_eq!(d.map.images.len(), a.num_vertices());
    assert!(d.map.images.iter().all(|&j| j < b.num_vertices()));
    assert_eq!((d.c_ab.nrows(), d.c_ab.ncols()), (80, 80));
    let e = errors(&b, &d.map.images, &truth);
    assert!(e.mean < 0.02, "mean error {}", e.mean);
    assert!(orientation_agreement(&a, &b, &d.map.images) > 0.95);
}

/// The neighbourhood search that large pairs use (forced here with `exact_nn_max: 0`) keeps the
/// pipeline's exact recoveries: the bent strip, and a map between different vertex counts.
#[test]
fn neighbourhood_search_keeps_the_recoveries() {
    let mut o = quick_options();
    o.dense.as_mut().unwrap().exact_nn_max = 0;
    assert_recovers_bent_strip(&o);

    let (a, b, d, truth) = coarse_to_fine_map(0);
    assert!(d.map.images.len() == a.num_vertices() && d.map.images.iter().all(|&j| j < b.num_vertices()));
    let e = errors(&b, &d.map.images, &truth);
    assert!(e.mean < 0.02, "mean error {}", e.mean);
}

#[test]
fn map_files_and_vts_are_checked() {
    let dir = std::env::temp_dir().join(format!("shapecorr-dense-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let w = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    assert_eq!(eval::read_map(&w("d.txt", "2\n0\n1\n"), Some(3), 3).unwrap(), MapFile::Dense(VertexMap { images: vec![2, 0, 1] }));
    assert_eq!(eval::read_map(&w("s.txt", "0 2\n5 1\n"), None, 3).unwrap(), MapFile::Sparse(vec![(0, 2), (5, 1)]));
    for (name, text, needle) in [
        ("r.txt", "0\n3\n", "out of range"),
        ("m.txt", "0\n1 2\n", "mixes"),
        ("n.txt", "x\n", "not a non-negative integer"),
        ("e.txt", "", "empty"),
        ("c.txt", "0\n1\n", "lines"),
    ] {
        let e = eval::read_map(&w(name, text), Some(3), 3).unwrap_err().to_string();
        assert!(e.contains(needle) && e.contains(name), "{name}: {e}");
    }
    assert_eq!(eval::read_vts(&w("a.vts", "1\n3\n"), 3).unwrap(), vec![0, 2]);
    let e = eval::read_vts(&w("b.vts", "0\n"), 3).unwrap_err().to_string();
    assert!(e.contains("1-based") && e.contains("b.vts"), "{e}");
    let e = eval::read_vts(&w("c.vts", "4\n"), 3).unwrap_err().to_string();
    assert!(e.contains("out of range"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}


#[test]
fn consistent_samples_drops_exactly_the_inconsistent_ones() {
    // 20 samples with small distortion among themselves; samples 3 and 11 disagree with all.
    let n = 20;
    let mut rng = Rng::new(5);
    let mut d = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in i + 1..n {
            let bad = [3, 11].contains(&i) || [3, 11].contains(&j);
            let v = if bad { 0.2 + 0.05 * rng.uniform() } else { 0.01 * rng.uniform() };
            d[i][j] = v;
            d[j][i] = v;
        }
    }
    let keep = shapecorr::dense::repair::consistent_samples(&d, 2.0, 0.01);
    let dropped: Vec<usize> = (0..n).filter(|&i| !keep[i]).collect();
    assert_eq!(dropped, vec![3, 11]);
    // A consistent set loses nothing.
    let ok: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| if i == j { 0.0 } else { 0.005 }).collect()).collect();
    assert!(shapecorr::dense::repair::consistent_samples(&ok, 2.0, 0.01).iter().all(|k| *k));
}

/// The L-shaped sheet (no self-isometry) flat and bent: exact isometry, truth = identity.
fn l_pair() -> (Prepared, Prepared) {
    let flat = shapes::l_sheet(10);
    let a = shapes::bend(&flat, 0, 1.1);
    let b = shapes::bend(&flat, 1, 0.8);
    (Prepared::new(a, 40).unwrap(), Prepared::new(b, 40).unwrap())
}

#[test]
fn repair_restores_a_map_with_a_part_sent_elsewhere() {
    use shapecorr::dense::repair::{repair, RepairOptions, RepairStart, SampleMetric};
    use shapecorr::dense::{DenseMap, DenseSolver, ZoomOutOptions};
    use shapecorr::sampling::{farthest_point_sampling, FpsOptions};
    let (a, b) = l_pair();
    let n = a.mesh.num_vertices();
    let truth: Vec<usize> = (0..n).collect();
    // The tip of the long arm (x > 3 in the flat sheet, 4 long) is sent onto the tip of the
    // short arm: the identity elsewhere.
    let flat = shapes::l_sheet(10);
    let tip: Vec<usize> = (0..n).filter(|&v| flat.positions[v][0] > 3.0).collect();
    let short_tip: Vec<usize> = (0..n).filter(|&v| flat.positions[v][1] > 1.5).collect();
    assert!(!tip.is_empty() && !short_tip.is_empty());
    let mut images = truth.clone();
    for (k, &v) in tip.iter().enumerate() {
        images[v] = short_tip[k % short_tip.len()];
    }
    let before = errors(&b.mesh, &images, &truth).mean;
    assert!(before > 0.05, "corruption too small: {before}");
    let (da, db) = (
        DenseShape { mesh: &a.mesh, mass: &a.lb.mass, pairs: &a.pairs },
        DenseShape { mesh: &b.mesh, mass: &b.lb.mass, pairs: &b.pairs },
    );
    let opts = DenseOptions { zoomout: Some(ZoomOutOptions { k_end: 40, step: 5, subsample: 0, transport: Some(Default::default()) }), ..Default::default() };
    let solver = DenseSolver::new(&da, &db, &opts).unwrap();
    let samples = farthest_point_sampling(&a.fm, 32, &FpsOptions::default()).unwrap().samples;
    let metric = SampleMetric::new(&a.fm, a.area(), samples).unwrap();
    // Both ways of starting the candidate (the embedding by distances to the consistent
    // samples, and a landmark fit) restore it.
    let start = || DenseMap {
        orientation_agreement: orientation_agreement(&a.mesh, &b.mesh, &images),
        map: VertexMap { images: images.clone() },
        c_ba: faer::Mat::zeros(1, 1),
        c_ab: faer::Mat::zeros(1, 1),
        zoomout_iterations: 0,
        timings: Vec::new(),
    };
    for kind in [RepairStart::Embedding, RepairStart::Fit] {
        // The embedding start also with its anchored second candidate made whatever the first
        // one's orientation (a trigger of -1): either of the two restores the map.
        let anchor_triggers: &[f64] = if kind == RepairStart::Embedding { &[0.1, -1.0] } else { &[0.1] };
        for &anchor_trigger in anchor_triggers {
            let (fixed, rounds, distortion) = repair(&solver, &b.fm, b.area(), &metric, start(), &RepairOptions { start: kind, anchor_weight: 30.0, anchor_trigger, ..Default::default() }, None).unwrap();
            assert!(rounds[0].outliers > 0 && rounds[0].accepted, "{kind:?}: {rounds:?}");
            assert_eq!(rounds[0].anchored.is_some(), anchor_trigger < 0.0, "{kind:?}, trigger {anchor_trigger}: {rounds:?}");
            assert!(distortion < rounds[0].distortion_before, "{kind:?}");
            let after = errors(&b.mesh, &fixed.map.images, &truth).mean;
            assert!(after < 0.02, "{kind:?}, trigger {anchor_trigger}: repaired map error {after} (before {before})");
        }
    }
    // The residual test: a residual that doubles with the candidate (1 for the corrupted map,
    // 2 for any other) stops the repair at a ratio of 1.25 and keeps the map as it was; at 2.5
    // or inf (not tested) the candidate replaces it. With the seam condition (the default) the
    // candidate replaces it anyway, since it mends the tear at the tip's border.
    let rises = |m: &[usize]| if m == images.as_slice() { 1.0 } else { 2.0 };
    for (ratio, residual_seam, replaced) in [(1.25, false, false), (2.5, false, true), (f64::INFINITY, false, true), (1.25, true, true)] {
        let (kept, rounds, _) = repair(&solver, &b.fm, b.area(), &metric, start(), &RepairOptions { residual_ratio: ratio, residual_seam, ..Default::default() }, Some(&rises)).unwrap();
        assert_eq!(rounds[0].accepted, replaced, "ratio {ratio}, seam {residual_seam}: {rounds:?}");
        assert_eq!(kept.map.images == images, !replaced, "ratio {ratio}");
        assert_eq!(rounds[0].seam_after.is_some(), ratio == 1.25 && residual_seam, "ratio {ratio}, seam {residual_seam}: {rounds:?}");
        if let (Some(sb), Some(sa)) = (rounds[0].seam_before, rounds[0].seam_after) {
            assert!(sa < sb && sb > 0.0, "the corrupted map is torn, the repaired one less: {sb} -> {sa}");
        }
        assert_eq!(rounds[0].residual_after, ratio.is_finite().then_some(2.0), "ratio {ratio}");
    }
}

/// The anchored ZoomOut of the repair with a weight of 0 is plain ZoomOut from the same
/// pointwise map (the landmark columns are then zero), with and without a subsample of A.
#[test]
fn anchored_zoomout_with_zero_weight_is_plain_zoomout() {
    use shapecorr::dense::{DenseSolver, ZoomOutOptions};
    let (a, b) = l_pair();
    let n = a.mesh.num_vertices();
    // A map from A to B that is off by one vertex index in a band (not an isometry).
    let images: Vec<usize> = (0..n).map(|v| if v % 7 == 0 { (v + 1) % n } else { v }).collect();
    let landmarks = [0usize, n / 5, n / 2, 3 * n / 4, n - 1];
    let rows_a = a.fm.distances_each(&landmarks).unwrap();
    let rows_b = b.fm.distances_each(&landmarks).unwrap();
    let (ra, rb): (Vec<&[f64]>, Vec<&[f64]>) = (rows_a.iter().map(|r| r.as_slice()).collect(), rows_b.iter().map(|r| r.as_slice()).collect());
    let (da, db) = (
        DenseShape { mesh: &a.mesh, mass: &a.lb.mass, pairs: &a.pairs },
        DenseShape { mesh: &b.mesh, mass: &b.lb.mass, pairs: &b.pairs },
    );
    for subsample in [0, n / 2] {
        let opts = DenseOptions { zoomout: Some(ZoomOutOptions { k_end: 40, step: 5, subsample, transport: None }), ..Default::default() };
        let solver = DenseSolver::new(&da, &db, &opts).unwrap();
        let plain = solver.dense_map_from_pointwise(&images, 10);
        let anchored = solver.anchored_dense_map(&images, 10, &ra, &rb, 0.0, 30);
        assert_eq!(plain.map.images, anchored.map.images, "subsample {subsample}");
        // With a weight, right landmarks on an exact isometry keep the map near the truth.
        let weighted = solver.anchored_dense_map(&images, 10, &ra, &rb, 30.0, 30);
        let e = errors(&b.mesh, &weighted.map.images, &(0..n).collect::<Vec<_>>()).mean;
        assert!(e < 0.02, "subsample {subsample}: error {e}");
    }
}

#[test]
fn repair_leaves_an_exact_map_alone() {
    use shapecorr::dense::repair::{repair, RepairOptions, SampleMetric};
    use shapecorr::dense::{DenseMap, DenseSolver};
    use shapecorr::sampling::{farthest_point_sampling, FpsOptions};
    let (a, b) = l_pair();
    let n = a.mesh.num_vertices();
    let (da, db) = (
        DenseShape { mesh: &a.mesh, mass: &a.lb.mass, pairs: &a.pairs },
        DenseShape { mesh: &b.mesh, mass: &b.lb.mass, pairs: &b.pairs },
    );
    let solver = DenseSolver::new(&da, &db, &DenseOptions::default()).unwrap();
    let samples = farthest_point_sampling(&a.fm, 32, &FpsOptions::default()).unwrap().samples;
    let metric = SampleMetric::new(&a.fm, a.area(), samples).unwrap();
    let ids: Vec<usize> = (0..n).collect();
    let start = DenseMap {
        orientation_agreement: 1.0,
        map: VertexMap { images: ids.clone() },
        c_ba: faer::Mat::zeros(1, 1),
        c_ab: faer::Mat::zeros(1, 1),
        zoomout_iterations: 0,
        timings: Vec::new(),
    };
    let (kept, rounds, distortion) = repair(&solver, &b.fm, b.area(), &metric, start, &RepairOptions::default(), None).unwrap();
    assert_eq!(kept.map.images, ids);
    assert!(rounds.iter().all(|r| !r.accepted), "{rounds:?}");
    assert!(distortion < 0.01, "distortion of an exact isometry {distortion}");
}

#[test]
fn reflection_symmetry_of_a_mirror_symmetric_shape() {
    use shapecorr::dense::symmetry::{involution_share, reflection_symmetry};
    // An L-sheet mirrored about x = 0 (welded): a T-like sheet whose one intrinsic reflection
    // is x -> -x; bent out of plane so the sheet is not flat.
    let half = shapes::l_sheet(8);
    let mut m = half.clone();
    let off = m.positions.len();
    m.positions.extend(half.positions.iter().map(|p| [-p[0], p[1], p[2]]));
    m.faces.extend(half.faces.iter().map(|f| [f[0] + off, f[2] + off, f[1] + off]));
    let m = shapes::weld(&m);
    assert_eq!(m.num_vertices(), 2 * half.num_vertices() - half.positions.iter().filter(|p| p[0] == 0.0).count(), "welded along x = 0");
    let m = shapes::bend(&m, 1, 1.5);
    let p = Prepared::new(m, 40).unwrap();
    let n = p.mesh.num_vertices();
    // The true reflection: the vertex at (-x, y, z).
    let pos = &p.mesh.positions;
    let truth: Vec<usize> = (0..n)
        .map(|v| (0..n).min_by(|&i, &j| {
            let d = |w: usize| (pos[w][0] + pos[v][0]).powi(2) + (pos[w][1] - pos[v][1]).powi(2) + (pos[w][2] - pos[v][2]).powi(2);
            d(i).total_cmp(&d(j))
        }).unwrap())
        .collect();
    let s = DenseShape { mesh: &p.mesh, mass: &p.lb.mass, pairs: &p.pairs };
    let opts = DenseOptions { zoomout: Some(shapecorr::dense::ZoomOutOptions { k_end: 40, step: 5, subsample: 0, transport: Some(Default::default()) }), ..Default::default() };
    let d = reflection_symmetry(&s, &opts).unwrap();
    assert!(d.orientation_agreement < 0.2, "a reflection turns faces over: {}", d.orientation_agreement);
    let e = errors(&p.mesh, &d.map.images, &truth).mean;
    assert!(e < 0.02, "symmetry error {e}");
    assert!(involution_share(&d.map.images) > 0.8);
}

#[test]
fn recovered_maps_have_no_seam_and_a_swap_of_halves_tears() {
    // The bent strip's recovered map follows the surface: no edge of A is torn apart on B, and
    // each finished map's reported seam is its seam (so are the polish's). The same map with
    // the two halves of the strip exchanged (columns shifted by half the length) is torn
    // between them.
    use shapecorr::dense::seam::{seam_length, SEAM_STRETCH};
    let (nx, ny) = (48, 12);
    let a = shapes::grid(nx, ny, 4.0, 1.0);
    let b = shapes::bent_strip(nx, ny, 4.0, 1.0, 1.2);
    let (pa, pb) = (Prepared::new(a.clone(), 100).unwrap(), Prepared::new(b.clone(), 100).unwrap());
    let c = correspond(&pa, &pb, &quick_options(), &mut |_| {}).unwrap();
    let d = c.dense.expect("dense map");
    let s = seam_length(&a, &b, &d.map.images, SEAM_STRETCH);
    assert!(s < 0.05, "seam of the recovered map {s}");
    assert!(!c.finals.is_empty());
    for f in &c.finals {
        assert_eq!(f.seam, seam_length(&a, &b, &f.map.images, SEAM_STRETCH));
    }
    // The transport polish reports the seams of the kept map before it and of its own map
    // (the dense map when accepted).
    let p = c.polish.expect("the polish runs by default");
    let kept = c.finals.iter().find(|f| f.kept).expect("a kept final");
    assert_eq!(p.seam_before, kept.seam);
    if p.accepted {
        assert_eq!(p.seam_after, s);
    } else {
        assert_eq!(kept.map.images, d.map.images);
    }
    assert!(p.seam_after >= 0.0 && p.seam_after < 0.05, "seam after the polish {}", p.seam_after);
    let cols = nx + 1;
    let half = cols / 2;
    let swapped: Vec<usize> = (0..a.num_vertices()).map(|v| {
        let (i, j) = (v % cols, v / cols);
        d.map.images[j * cols + (i + half) % cols]
    }).collect();
    let t = seam_length(&a, &b, &swapped, SEAM_STRETCH);
    assert!(t > 0.5 && t > 20.0 * s, "seam of the swapped map {t} (recovered {s})");
}

/// A thin bumpy slab, mirror-symmetric through z = 0 (a "front" and a "back" close to each
/// other, as a body's chest and back), and its vertex-permuted copy: vertex `i` of the slab is
/// `perm[i]` of the copy.
fn thin_slab() -> (Prepared, Prepared, Vec<usize>) {
    let bumps: [([f64; 2], f64); 3] = [([1.0, 0.0], 0.5), ([0.0, 1.0], 0.3), ([-0.7, -0.7], 0.2)];
    let mut m = shapes::icosphere(3, 1.0);
    for p in &mut m.positions {
        let r = 1.0 + bumps.iter().map(|(c, a)| a * (-((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)) / 0.2).exp()).sum::<f64>();
        *p = [1.6 * p[0] * r, p[1] * r, 0.25 * p[2]];
    }
    let perm = Rng::new(7).permutation(m.num_vertices());
    let b = m.permuted(&perm);
    (Prepared::new(m, 60).unwrap(), Prepared::new(b, 60).unwrap(), perm)
}

/// Loose starts only add screened starts: one per reversing sparse candidate (the cheapest
/// `loose_starts`), after the plain ones, which keep their figures; when none may be finished,
/// the map is the one without them. On the thin slab the
/// front/back reflection is a reversing candidate whose plain quick map turns the faces over;
/// with loose landmarks (heat kernel maps at t = 0.05 of the area only) the orientation term
/// turns it into the direct map: every face kept, no distortion.
#[test]
fn loose_starts_screen_reversing_candidates_again_as_direct_maps() {
    let (pa, pb, perm) = thin_slab();
    let mut o = quick_options();
    // (The sparse candidates as the screening saw them: no refined candidate put first.)
    o.refined_sparse = false;
    o.loose_starts = 0;
    let plain = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert!(plain.screening.iter().all(|s| !s.loose));
    o.loose_starts = 2;
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let cands = &c.sparse.candidates;
    let mut reversing: Vec<usize> = (0..cands.len()).filter(|&i| cands[i].orientation == Orientation::Reversing).collect();
    reversing.sort_by(|&x, &y| cands[x].cost.total_cmp(&cands[y].cost));
    reversing.truncate(2);
    assert!(!reversing.is_empty(), "the slab's reflection is among the sparse candidates");
    let n = plain.screening.len();
    assert_eq!(c.screening.len(), n + reversing.len());
    for (p, s) in plain.screening.iter().zip(&c.screening) {
        assert_eq!((p.source, p.loose, p.orientation_agreement.to_bits(), p.distortion.to_bits()), (s.source, s.loose, s.orientation_agreement.to_bits(), s.distortion.to_bits()));
    }
    for (s, &ci) in c.screening[n..].iter().zip(&reversing) {
        assert!(s.loose);
        assert_eq!(s.source, Some(ci));
        let twin = c.screening[..n].iter().find(|t| t.source == Some(ci)).expect("its plain start");
        assert!(twin.orientation_agreement < 0.5, "the plain start of a reversing candidate: agreement {}", twin.orientation_agreement);
        assert!(s.orientation_agreement > 0.95 && s.distortion < 1e-3, "the loose start: agreement {}, distortion {}", s.orientation_agreement, s.distortion);
    }
    let d = c.dense.expect("dense map");
    let e = errors(&pb.mesh, &d.map.images, &perm).mean;
    assert!(e < 0.01, "mean error {e}");
    // Loose starts take no part in the choice: when none may be finished, the kept start and
    // its map are those without loose starts.
    o.loose_screen_ratio = 0.0;
    let never = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert_eq!(never.chosen, plain.chosen);
    assert_eq!(never.finals.len(), plain.finals.len());
    assert_eq!(never.dense.expect("dense map").map.images, plain.dense.expect("dense map").map.images);
}

#[test]
fn invert_map_of_a_permutation_is_its_inverse() {
    use shapecorr::correspond::invert_map;
    // A of `permuted_sphere(3)`; its copy B needs no spectrum here.
    let pa = Prepared::new(shapes::bumpy_sphere(3, 0.25), 60).unwrap();
    let n = pa.mesh.num_vertices();
    // Vertex i of A is vertex perm[i] of B (as in `permuted_sphere`), so B to A sends perm[i]
    // to i.
    let perm = Rng::new(3).permutation(n);
    let mut ba = vec![0; n];
    for (i, &j) in perm.iter().enumerate() {
        ba[j] = i;
    }
    assert_eq!(invert_map(&pa.pairs, &ba, 30), perm);
    // A map from a coarser B (every other vertex of B's numbering dropped): one image per
    // vertex of A, each a vertex of that B, and a vertex of A that is some image is sent to
    // a vertex whose image it is.
    let coarse: Vec<usize> = ba.iter().copied().step_by(2).collect();
    let inv = invert_map(&pa.pairs, &coarse, 30);
    assert_eq!(inv.len(), n);
    assert!(inv.iter().all(|&w| w < coarse.len()));
    assert!(coarse.iter().all(|&v| coarse[inv[v]] == v));
}

#[test]
fn the_reverse_check_matches_b_to_a_and_keeps_the_better_map() {
    let (pa, pb) = perturbed_sphere(8, 0.002);
    let perm = Rng::new(8).permutation(pa.mesh.num_vertices());
    // (The seam trigger is off here: see the next test.)
    let quick = CorrespondOptions { reverse_seam: f64::INFINITY, ..quick_options() };
    // Off (inf), or at the default threshold with the small residual of a near copy: no report.
    assert!(correspond(&pa, &pb, &CorrespondOptions { reverse_residual: f64::INFINITY, ..quick.clone() }, &mut |_| {}).unwrap().reverse.is_none());
    assert!(correspond(&pa, &pb, &quick, &mut |_| {}).unwrap().reverse.is_none());
    // Always run (a threshold of 0): B is matched to A and the inverted map is right too.
    let o = CorrespondOptions { reverse_residual: 0.0, ..quick };
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let r = c.reverse.as_ref().expect("reverse report");
    let d = c.dense.as_ref().expect("dense map");
    let e = errors(&pb.mesh, &r.map.images, &perm);
    assert!(e.mean < 0.01, "inverted reverse map error {}", e.mean);
    assert!(r.residual_kept.is_finite() && r.residual_reversed.is_finite());
    assert!(r.by_residual && !r.by_seam);
    assert_eq!(r.accepted, r.residual_reversed < r.residual_kept && r.orientation_reversed >= r.orientation_kept - 0.1, "{r:?}");
    if r.accepted {
        assert_eq!(d.map.images, r.map.images, "an accepted inverted map is the kept map");
        assert!((d.orientation_agreement - r.orientation_reversed).abs() < 1e-12);
    }
    // Either way the functional maps go from A to B (k_B x k_A) and are each other's transpose.
    assert_eq!(d.c_ab.transpose().to_owned(), d.c_ba);
    assert!(errors(&pb.mesh, &d.map.images, &perm).mean < 0.01);
    // The sparse candidates stay those of A to B.
    assert!(c.sparse.candidates.iter().all(|k| k.pairs.iter().all(|&(i, j)| i < pa.mesh.num_vertices() && j < pb.mesh.num_vertices())));
}

/// `reverse_seam`: a kept map whose seam is longer than it runs the reverse check (strictly
/// longer only), and the inverted map replaces it exactly when its final score is lower; the
/// reported terms are those of the two maps and the scores are the final score of those terms.
#[test]
fn the_reverse_check_for_torn_maps_keeps_the_lower_final_score() {
    let (pa, pb) = perturbed_sphere(8, 0.002);
    let perm = Rng::new(8).permutation(pa.mesh.num_vertices());
    let base = CorrespondOptions { reverse_residual: f64::INFINITY, ..quick_options() };
    let plain = correspond(&pa, &pb, &CorrespondOptions { reverse_seam: f64::INFINITY, ..base.clone() }, &mut |_| {}).unwrap();
    assert!(plain.reverse.is_none());
    let plain_map = plain.dense.as_ref().expect("dense map").map.images.clone();
    // Every seam is longer than -1.
    let o = CorrespondOptions { reverse_seam: -1.0, ..base.clone() };
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    let r = c.reverse.as_ref().expect("reverse report");
    assert!(r.by_seam && !r.by_residual);
    let seam = |images: &[usize]| shapecorr::dense::seam::seam_length(&pa.mesh, &pb.mesh, images, shapecorr::dense::seam::SEAM_STRETCH);
    assert_eq!(r.seam_kept, seam(&plain_map));
    assert_eq!(r.seam_reversed, seam(&r.map.images));
    assert!((r.orientation_kept - orientation_agreement(&pa.mesh, &pb.mesh, &plain_map)).abs() < 1e-12);
    let score = |d: f64, a: f64, res: f64, s: f64| d / a.max(1e-3).powi(o.final_orientation_power) * res.powf(o.final_residual_power) * s.max(o.final_seam_floor).powf(o.final_seam_power);
    for (got, want) in [(r.score_kept, score(r.distortion_kept, r.orientation_kept, r.residual_kept, r.seam_kept)), (r.score_reversed, score(r.distortion_reversed, r.orientation_reversed, r.residual_reversed, r.seam_reversed))] {
        assert!(got.is_finite() && got > 0.0 && (got - want).abs() <= 1e-12 * want, "{got} against {want}");
    }
    assert_eq!(r.accepted, r.score_reversed < r.score_kept && r.seam_reversed <= r.seam_kept, "{r:?}");
    let kept = &c.dense.as_ref().unwrap().map.images;
    assert_eq!(kept, if r.accepted { &r.map.images } else { &plain_map });
    assert!(errors(&pb.mesh, &r.map.images, &perm).mean < 0.01);
    // A threshold equal to the kept map's seam: no check.
    let at = CorrespondOptions { reverse_seam: r.seam_kept, ..base.clone() };
    assert!(correspond(&pa, &pb, &at, &mut |_| {}).unwrap().reverse.is_none());
    // Without the repair, the polish and the refined candidate nothing else measures the kept
    // map's distortion: the check does, so both scores are finite.
    let bare = CorrespondOptions { reverse_seam: -1.0, repair: None, polish: None, refined_sparse: false, free_final: false, ..base };
    let r = correspond(&pa, &pb, &bare, &mut |_| {}).unwrap().reverse.expect("reverse report");
    assert!(r.distortion_kept.is_finite() && r.score_kept.is_finite() && r.score_reversed.is_finite(), "{r:?}");
}

/// The residual retry (`residual_gap`), forced on every pair (a gap of 0, every distinct
/// start): it adds final maps, never keeps a map with a higher WKS residual than the
/// one kept without it, and the pipeline still recovers the permuted copy and the bent strip.
#[test]
fn residual_retry_only_lowers_the_kept_residual_and_keeps_the_recoveries() {
    let (b, perm, pa, pb) = permuted_fine_sphere(5, 100);
    let plain = quick_options();
    let forced = CorrespondOptions { residual_gap: 0.0, residual_gap_starts: 0, ..quick_options() };
    let c0 = correspond(&pa, &pb, &plain, &mut |_| {}).unwrap();
    let c1 = correspond(&pa, &pb, &forced, &mut |_| {}).unwrap();
    let kept = |c: &shapecorr::correspond::Correspondence| c.finals.iter().find(|f| f.kept).expect("a kept final").descriptor_residual;
    // (On this pair the screened starts land on distinct maps: 1 final without it, 5 with it.)
    assert!(c1.finals.len() > c0.finals.len(), "finals {} -> {}", c0.finals.len(), c1.finals.len());
    assert!(kept(&c1) <= kept(&c0) + 1e-12, "kept residual {} -> {}", kept(&c0), kept(&c1));
    assert_recovered(&b, &c1.dense.expect("dense map").map.images, &perm, "");
    assert_recovers_bent_strip(&forced);
}

/// The kept map's further repair round (`kept_repair_rounds`) is the second round that
/// `RepairOptions::rounds = 2` would give it: with a single start finished (the landmark-free
/// one), both give the same rounds and the same map. It runs only after an accepted round, and
/// an accepted further round lowers the repair's score (distortion over orientation agreement
/// squared).
#[test]
fn the_kept_maps_further_repair_round_is_its_second_round() {
    use shapecorr::correspond::{Correspondence, Start};
    use shapecorr::dense::repair::{score, RepairOptions};
    let mut exercised = 0;
    // (Both jittered spheres accept their first round; the L-shaped sheet finds no outlier.)
    for (pa, pb) in [perturbed_sphere(7, 0.03), perturbed_sphere(3, 0.05), l_pair()] {
        let mut one = quick_options();
        one.start = Start::LandmarkFree;
        (one.reverse_residual, one.reverse_seam) = (f64::INFINITY, f64::INFINITY);
        let rounds_2 = CorrespondOptions { repair: Some(RepairOptions { rounds: 2, ..Default::default() }), kept_repair_rounds: 0, ..one.clone() };
        let kept_1 = CorrespondOptions { repair: Some(RepairOptions { rounds: 1, ..Default::default() }), kept_repair_rounds: 1, ..one.clone() };
        let none = CorrespondOptions { kept_repair_rounds: 0, ..kept_1.clone() };
        let run = |o: &CorrespondOptions| correspond(&pa, &pb, o, &mut |_| {}).unwrap();
        let (x, y, z) = (run(&rounds_2), run(&kept_1), run(&none));
        assert!(x.finals.len() == 1 && y.finals.len() == 1, "one start finished");
        let summary = |c: &Correspondence| c.repair.iter().map(|r| (r.outliers, r.turned, r.accepted, r.distortion_after.to_bits(), r.orientation_after.to_bits())).collect::<Vec<_>>();
        assert_eq!(summary(&x), summary(&y));
        let maps = |c: &Correspondence| c.dense.as_ref().expect("dense map").map.images.clone();
        assert_eq!(maps(&x), maps(&y));
        // Without it, the first round alone; the further round only after an accepted one.
        assert!(z.repair.len() == 1 && summary(&y)[..1] == summary(&z)[..]);
        assert_eq!(y.repair.len() == 2, z.repair[0].accepted, "{:?}", y.repair);
        if let Some(r) = y.repair.get(1) {
            exercised += 1;
            if r.accepted {
                assert!(score(r.distortion_after, r.orientation_after) < score(r.distortion_before, r.orientation_before), "{r:?}");
            } else {
                assert_eq!(maps(&y), maps(&z));
            }
        }
    }
    assert!(exercised > 0, "no fixture accepted its first repair round");
}

/// The snap (`CorrespondOptions::snap`) is the pipeline's last step: its map is the library's
/// snap of the map the pipeline keeps without it (nothing before it changes), it is reported,
/// and the functional maps are refitted to the snapped map (`c_ab = c_ba^T`, `k x k`).
#[test]
fn the_snap_is_the_last_step_of_the_pipeline() {
    // A bumpy sphere and its permuted copy with every coordinate jittered: the spectral map is
    // close to the truth but not exact.
    let (pa, pb) = perturbed_sphere(3, 0.05);
    let with = correspond(&pa, &pb, &CorrespondOptions { arap: None, ..quick_options() }, &mut |_| {}).unwrap();
    let alone = correspond(&pa, &pb, &CorrespondOptions { snap_reprojections: 0, arap: None, ..quick_options() }, &mut |_| {}).unwrap();
    let without = correspond(&pa, &pb, &CorrespondOptions { snap: None, ..quick_options() }, &mut |_| {}).unwrap();
    assert!(without.snap.is_none());
    let (dw, da, d0) = (with.dense.as_ref().unwrap(), alone.dense.as_ref().unwrap(), without.dense.as_ref().unwrap());
    // The snap alone, from the map without it.
    let expected = snap(&pa.mesh, &pb.mesh, &d0.map.images, &SnapOptions::default()).unwrap();
    let report = alone.snap.as_ref().expect("the snap ran");
    assert_eq!(da.map.images, expected.images);
    assert_eq!(report.changed, expected.changed);
    assert!(report.reprojected.is_empty());
    assert!(report.changed[0] > 0, "the jittered copy's map moved: {:?}", report.changed);
    // The default re-projection: the snapped map's functional map in the solver's bases (all
    // 60 eigenpairs here), its pointwise map, snapped again.
    let (sa, sb) = (
        DenseShape { mesh: &pa.mesh, mass: &pa.lb.mass, pairs: &pa.pairs },
        DenseShape { mesh: &pb.mesh, mass: &pb.lb.mass, pairs: &pb.pairs },
    );
    let solver = DenseSolver::new(&sa, &sb, &DenseOptions::default()).unwrap();
    assert_eq!(solver.basis_sizes(), (60, 60));
    let c = solver.pullback_fmap(&expected.images, 60, 60).unwrap();
    let again = snap(&pa.mesh, &pb.mesh, &solver.pointwise(&c), &SnapOptions::default()).unwrap().images;
    let report = with.snap.as_ref().expect("the snap ran");
    assert_eq!(dw.map.images, again);
    assert_eq!(report.changed, expected.changed);
    assert_eq!(report.reprojected, vec![again.iter().zip(&expected.images).filter(|(x, y)| x != y).count()]);
    assert!(report.reprojected[0] > 0, "the re-projection moved images here");
    // The same finished maps before it.
    assert_eq!(with.finals.iter().map(|f| &f.map.images).collect::<Vec<_>>(), without.finals.iter().map(|f| &f.map.images).collect::<Vec<_>>());
    let k = d0.c_ba.nrows();
    assert_eq!((dw.c_ba.nrows(), dw.c_ba.ncols()), (k, k));
    assert!((0..k).all(|i| (0..k).all(|j| dw.c_ab[(j, i)] == dw.c_ba[(i, j)])));
    assert!(dw.c_ba != d0.c_ba, "the functional map is refitted to the snapped map");
    assert_eq!(Some(&dw.c_ba), solver.pullback_fmap(&dw.map.images, k, k).as_ref());
    assert!(report.arap_changed.is_empty());
    // By default the ARAP step comes before each snap: snap(arap(map)), re-projected, then
    // snap(arap(re-projection)).
    let full = correspond(&pa, &pb, &quick_options(), &mut |_| {}).unwrap();
    let ao = ArapOptions::default();
    let first = arap(&pa.mesh, &pb.mesh, &d0.map.images, &ao).unwrap().images;
    let snapped = snap(&pa.mesh, &pb.mesh, &first, &SnapOptions::default()).unwrap();
    let c = solver.pullback_fmap(&snapped.images, 60, 60).unwrap();
    let projected = solver.pointwise(&c);
    let second = arap(&pa.mesh, &pb.mesh, &projected, &ao).unwrap().images;
    let last = snap(&pa.mesh, &pb.mesh, &second, &SnapOptions::default()).unwrap().images;
    let report = full.snap.as_ref().expect("the snap ran");
    assert_eq!(full.dense.as_ref().unwrap().map.images, last);
    assert_eq!(report.changed, snapped.changed);
    let moved = |x: &[usize], y: &[usize]| x.iter().zip(y).filter(|(p, q)| p != q).count();
    assert_eq!(report.arap_changed, vec![moved(&first, &d0.map.images), moved(&second, &projected)]);
    assert!(report.arap_changed[0] > 0, "the ARAP step moved images here");
}

/// Given matches ([`CorrespondOptions::landmarks`]) are the only start and decide between the
/// bent strip's two orientation-preserving isometries: matches from the half turn give the
/// half-turn map, matches from the identity the identity; the sparse stage does not run.
#[test]
fn given_matches_choose_between_the_bent_strips_two_isometries() {
    let n = 49 * 13; // the (48 + 1) x (12 + 1) vertices of bent_strip_map_with's grid
    for half_turn in [true, false] {
        let image = |v: usize| if half_turn { n - 1 - v } else { v };
        let given: Vec<(usize, usize)> = (0..n).step_by(n / 16).map(|v| (v, image(v))).collect();
        let o = CorrespondOptions { landmarks: Some(given.clone()), ..quick_options() };
        let (_, d, e_id, e_half) = bent_strip_map_with(&o);
        let (e_wanted, e_other) = if half_turn { (e_half, e_id) } else { (e_id, e_half) };
        assert!(e_wanted < 0.02 && e_other > 0.2, "half turn {half_turn}: wanted {e_wanted}, other {e_other}");
        assert!(d.orientation_agreement > 0.9, "orientation {}", d.orientation_agreement);
    }
}

/// The given start is reported as the one sparse candidate of cost 0 (after the refined one),
/// with a single screened start; bad matches are refused with an error, not a panic.
#[test]
fn given_matches_are_the_single_start_and_are_checked() {
    let (b, truth, pa, pb) = permuted_fine_sphere(5, 60);
    let given: Vec<(usize, usize)> = (0..truth.len()).step_by(97).map(|v| (v, truth[v])).collect();
    let o = CorrespondOptions { landmarks: Some(given.clone()), ..quick_options() };
    let c = correspond(&pa, &pb, &o, &mut |_| {}).unwrap();
    assert_eq!(c.screening.len(), 1, "only the given start is screened");
    assert!(c.sparse.candidates.iter().any(|k| k.cost == 0.0 && k.pairs == given && k.orientation == Orientation::Preserving));
    assert_eq!(c.sparse.bnb_nodes, 0, "no branch and bound ran");
    assert_recovered(&b, &c.dense.expect("dense map").map.images, &truth, " from given matches");
    let (na, nb) = (pa.mesh.num_vertices(), pb.mesh.num_vertices());
    for bad in [vec![], vec![(0, 0), (na, 0)], vec![(0, nb)]] {
        let o = CorrespondOptions { landmarks: Some(bad.clone()), ..quick_options() };
        match correspond(&pa, &pb, &o, &mut |_| {}) {
            Err(shapecorr::Error::InvalidArgument(m)) => assert!(m.contains("landmarks"), "{m}"),
            other => panic!("{bad:?}: expected an invalid-argument error, got {:?}", other.map(|_| ())),
        }
    }
}
