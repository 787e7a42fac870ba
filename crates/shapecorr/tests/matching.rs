//! The correspondence problem, its solvers and the whole sparse matching on generated shapes.

use shapecorr::geodesic::{FastMarching, Source};
use shapecorr::laplacian::{LaplaceBeltrami, MassKind};
use shapecorr::matching::relaxed::relaxation_trace;
use shapecorr::matching::pipeline::DescriptorKind;
use shapecorr::matching::*;
use shapecorr::spectral::{smallest_eigenpairs, EigenOptions, Eigenpairs};
use shapecorr::util::Rng;
use shapecorr::{shapes, Mesh};

fn random_qap(rng: &mut Rng, n: usize, ny: usize, constraint: Constraint) -> Qap {
    let pts = |rng: &mut Rng, k: usize| -> Vec<[f64; 2]> { (0..k).map(|_| [rng.uniform(), rng.uniform()]).collect() };
    let (px, py) = (pts(rng, n), pts(rng, ny));
    let d = |p: &[[f64; 2]]| -> Vec<f64> {
        let k = p.len();
        (0..k * k).map(|t| ((p[t / k][0] - p[t % k][0]).powi(2) + (p[t / k][1] - p[t % k][1]).powi(2)).sqrt()).collect()
    };
    Qap {
        n,
        ny,
        dx: d(&px),
        dy: d(&py),
        cand: vec![(0..ny).collect(); n],
        b: (0..n).map(|_| (0..ny).map(|_| rng.uniform()).collect()).collect(),
        alpha: 0.7,
        constraint,
    }
}

#[test]
fn branch_and_bound_equals_brute_force() {
    let mut rng = Rng::new(42);
    for constraint in [Constraint::Bijective, Constraint::Surjective] {
        for &(n, ny) in &[(3, 3), (4, 5), (5, 5), (5, 7), (6, 6)] {
            for _ in 0..5 {
                let q = random_qap(&mut rng, n, ny, constraint);
                let (best, _) = brute_force(&q);
                let r = branch_and_bound(&q, &BnbOptions::default());
                assert!(r.proven_optimal);
                let (c, a) = &r.solutions[0];
                assert!((c - best).abs() < 1e-9, "{constraint:?} n={n} ny={ny}: bnb {c} vs brute {best}");
                assert!(q.feasible(a));
                assert!((q.objective(a) - c).abs() < 1e-9);
            }
        }
    }
    // A tiny node limit is reported, not hidden.
    let q = random_qap(&mut rng, 7, 9, Constraint::Bijective);
    assert!(!branch_and_bound(&q, &BnbOptions { node_limit: 5, ..Default::default() }).proven_optimal);
    // keep = 3 returns the three best, ascending.
    let r = branch_and_bound(&q, &BnbOptions { node_limit: 1_000_000, keep: 3, ..Default::default() });
    assert_eq!(r.solutions.len(), 3);
    assert!(r.solutions.windows(2).all(|w| w[0].0 <= w[1].0));
}

#[test]
fn relaxed_iterations_do_not_increase_the_objective() {
    let mut rng = Rng::new(7);
    for constraint in [Constraint::Bijective, Constraint::Surjective] {
        let q = random_qap(&mut rng, 12, 16, constraint);
        let start: Vec<usize> = (0..12).collect();
        let trace = relaxation_trace(&q, &start, &RelaxedOptions::default());
        assert!(trace.len() > 1);
        assert!(trace.windows(2).all(|w| w[1] <= w[0] + 1e-12), "{trace:?}");
        let r = relaxed_refine(&q, &start, &RelaxedOptions::default());
        assert!(r.history.windows(2).all(|w| w[1] <= w[0]), "{:?}", r.history);
        assert!(q.feasible(&r.assignment));
        assert!(*r.history.last().unwrap() <= q.objective(&start));
    }
}

struct Prepared {
    mesh: Mesh,
    fm: FastMarching,
    lb: LaplaceBeltrami,
    pairs: Eigenpairs,
}

fn prepare(mesh: Mesh) -> Prepared {
    let lb = LaplaceBeltrami::new(&mesh, MassKind::Voronoi).unwrap();
    let (pairs, _) = smallest_eigenpairs(&lb, 50, &EigenOptions::default()).unwrap();
    Prepared { fm: FastMarching::new(&mesh), mesh, lb, pairs }
}

fn run(a: &Prepared, b: &Prepared, opts: &MatchOptions) -> MatchResult {
    match_shapes(
        &MatchShape { mesh: &a.mesh, fm: &a.fm, rows: None, lb: &a.lb, pairs: &a.pairs },
        &MatchShape { mesh: &b.mesh, fm: &b.fm, rows: None, lb: &b.lb, pairs: &b.pairs },
        opts,
        &mut |_| {},
    )
    .unwrap()
}

/// Mean geodesic error on B (over sqrt(area)) of `pairs` against the true map `truth`.
fn error(b: &Prepared, pairs: &[(usize, usize)], truth: &dyn Fn(usize) -> usize) -> f64 {
    let area: f64 = b.lb.mass.iter().sum();
    pairs
        .iter()
        .map(|&(i, j)| b.fm.distances(&[Source::Vertex(j)], f64::INFINITY).unwrap()[truth(i)] / area.sqrt())
        .sum::<f64>()
        / pairs.len() as f64
}

/// A sphere with Gaussian bumps: intrinsically asymmetric, or (with `mirror`) symmetric under
/// y -> -y only (bumps in mirrored pairs and on the plane y = 0).
fn bumpy(mirror: bool) -> Mesh {
    let mut bumps: Vec<([f64; 3], f64)> = vec![([1.0, 0.0, 0.0], 0.6), ([0.0, 0.0, 1.0], 0.35), ([-0.6, 0.0, -0.8], 0.2)];
    if mirror {
        bumps.push(([0.3, 0.8, 0.52], 0.45));
        bumps.push(([0.3, -0.8, 0.52], 0.45));
    } else {
        bumps.push(([0.3, 0.8, 0.52], 0.45));
        bumps.push(([-0.2, -0.7, -0.69], 0.3));
    }
    let mut m = shapes::icosphere(4, 1.0);
    for p in &mut m.positions {
        let r = 1.0 + bumps.iter().map(|(c, a)| a * (-((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)) / 0.15).exp()).sum::<f64>();
        *p = [p[0] * r, p[1] * r, p[2] * r];
    }
    m
}

#[test]
fn recovers_a_vertex_permuted_copy() {
    let x = bumpy(false);
    let perm = Rng::new(3).permutation(x.num_vertices());
    let (a, b) = (prepare(x.clone()), prepare(x.permuted(&perm)));
    let r = run(&a, &b, &MatchOptions { fine: 32, ..Default::default() });
    let best = &r.candidates[0];
    assert_eq!(best.pairs.len(), 32);
    let e = error(&b, &best.pairs, &|i| perm[i]);
    assert!(e < 0.03, "mean error {e}");
    assert_eq!(best.orientation, Orientation::Preserving);
    assert!(r.bnb_proven_optimal);
}

#[test]
fn recovers_the_bent_strip_up_to_the_strip_symmetries() {
    let (nx, ny) = (48, 12);
    let a = prepare(shapes::grid(nx, ny, 4.0, 1.0));
    let b = prepare(shapes::bent_strip(nx, ny, 4.0, 1.0, 1.0));
    let r = run(&a, &b, &MatchOptions { fine: 24, coarse: 8, coarse_y: 16, ..Default::default() });
    // The rectangle's isometries: identity, the two mirrors and the half turn.
    let id = |i: usize, fx: bool, fy: bool| {
        let (u, v) = (i % (nx + 1), i / (nx + 1));
        let u = if fx { nx - u } else { u };
        let v = if fy { ny - v } else { v };
        v * (nx + 1) + u
    };
    let e = [(false, false), (true, false), (false, true), (true, true)]
        .iter()
        .map(|&(fx, fy)| error(&b, &r.candidates[0].pairs, &|i| id(i, fx, fy)))
        .fold(f64::INFINITY, f64::min);
    assert!(e < 0.05, "mean error {e}");
}

/// A mirror-symmetric bumpy shape and its mirror image through x = 0 with faces reversed
/// (outward normals), with the shape's own symmetry `sym` (vertex `i` -> its mirror partner):
/// the identity vertex map reverses orientation, the identity composed with `sym` preserves it.
fn mirrored_pair() -> (Prepared, Prepared, Vec<usize>) {
    let x = bumpy(true);
    let key = |p: &[f64; 3]| ((p[0] * 1e9).round() as i64, (p[1] * 1e9).round() as i64, (p[2] * 1e9).round() as i64);
    let index: std::collections::HashMap<_, usize> = x.positions.iter().enumerate().map(|(i, p)| (key(p), i)).collect();
    let sym: Vec<usize> = x.positions.iter().map(|p| index[&key(&[p[0], -p[1], p[2]])]).collect();
    let mut y = x.clone();
    y.positions.iter_mut().for_each(|p| p[0] = -p[0]);
    y.faces.iter_mut().for_each(|t| t.swap(1, 2));
    (prepare(x), prepare(y), sym)
}

#[test]
fn finds_direct_and_reflected_maps_of_a_mirror_symmetric_shape() {
    let (a, b, sym) = mirrored_pair();
    // The symmetry-aware descriptor: one coarse problem per sign sequence (with a lighter
    // metric term, so that the sequence's descriptor can pull the coarse solution to the
    // reflected map despite the sampling mismatch).
    // The spectral start (which has no sign sequence) is left out here; the next test covers it.
    let r = run(&a, &b, &MatchOptions { fine: 32, descriptor: DescriptorKind::EigSign, alpha: 0.2, spectral_start: false, ..Default::default() });
    assert_eq!(r.candidates.len(), 2);
    assert!(r.candidates.iter().all(|c| c.sign_sequence.is_some()));
    let pres = r.candidates.iter().find(|c| c.orientation == Orientation::Preserving).expect("a preserving candidate");
    let rev = r.candidates.iter().find(|c| c.orientation == Orientation::Reversing).expect("a reversing candidate");
    let e_pres = error(&b, &pres.pairs, &|i| sym[i]);
    let e_rev = error(&b, &rev.pairs, &|i| i);
    assert!(e_pres < 0.05 && e_rev < 0.05, "preserving {e_pres}, reversing {e_rev}");
}

/// The default pipeline (WKS, spectral start, spectral polish and orientation test) on the
/// mirrored pair: the direct map comes first and is labelled preserving, the reflected one
/// second, labelled reversing.
#[test]
fn default_pipeline_ranks_the_direct_map_first_on_a_mirrored_pair() {
    let (a, b, sym) = mirrored_pair();
    let r = run(&a, &b, &MatchOptions { fine: 32, ..Default::default() });
    assert!(r.candidates.len() >= 2);
    let (first, second) = (&r.candidates[0], &r.candidates[1]);
    assert_eq!(first.orientation, Orientation::Preserving, "agreement {}", first.orientation_agreement);
    assert_eq!(second.orientation, Orientation::Reversing, "agreement {}", second.orientation_agreement);
    let (e_first, e_second) = (error(&b, &first.pairs, &|i| sym[i]), error(&b, &second.pairs, &|i| i));
    assert!(e_first < 0.03 && e_second < 0.03, "direct {e_first}, reflected {e_second}");
    assert!(first.orientation_agreement > 0.75 && second.orientation_agreement < 0.25);
    assert!(first.descriptor_residual.is_some());
}

/// The repair after the spectral polish only accepts a refit that lowers `dis`, and repeated
/// starts count once at their lowest cost: so with the repair on, no candidate's cost rises
/// and the cheapest cost is at most that without it. Checked on a stretched (not isometric)
/// copy, where matches disagree with the distances and the repair has work to do.
#[test]
fn the_sparse_repair_never_raises_the_cost() {
    let x = bumpy(false);
    let mut y = x.clone();
    y.positions.iter_mut().for_each(|p| p[0] *= 1.25);
    let (a, b) = (prepare(x), prepare(y));
    let base = MatchOptions { fine: 32, ..Default::default() };
    let off = run(&a, &b, &MatchOptions { repair_rounds: 0, ..base.clone() });
    let on = run(&a, &b, &MatchOptions { repair_rounds: 2, repair_factor: 1.2, ..base });
    let min = |r: &MatchResult| r.candidates.iter().map(|c| c.cost).fold(f64::INFINITY, f64::min);
    assert!(min(&on) <= min(&off) + 1e-9, "with repair {} > without {}", min(&on), min(&off));
    // Each start's cost either stays or falls: the spectral start's candidates included (the
    // polished one and the oriented one).
    for oriented in [false, true] {
        let spectral = |r: &MatchResult| r.candidates.iter().find(|c| c.spectral_start && c.oriented_start == oriented).map(|c| c.cost);
        if let (Some(x), Some(y)) = (spectral(&on), spectral(&off)) {
            assert!(x <= y + 1e-9, "spectral start (oriented: {oriented}): with repair {x} > without {y}");
        }
    }
}

/// The oriented start (the spectral start's own images polished with the orientation term)
/// is a candidate of its own, labelled by the faces of its quick dense map: on the mirrored
/// pair it is the direct map, labelled preserving. With the option off there is none.
#[test]
fn the_oriented_start_is_a_candidate_of_its_own() {
    let (a, b, sym) = mirrored_pair();
    let base = MatchOptions { fine: 32, candidates: 8, ..Default::default() };
    let on = run(&a, &b, &base);
    let oriented: Vec<&MatchCandidate> = on.candidates.iter().filter(|c| c.oriented_start).collect();
    assert_eq!(oriented.len(), 1, "{} candidates", on.candidates.len());
    let c = oriented[0];
    assert!(c.spectral_start && c.descriptor_residual.is_some());
    assert_eq!(c.orientation, Orientation::Preserving, "agreement {}", c.orientation_agreement);
    assert!(c.orientation_agreement > 0.75, "agreement {}", c.orientation_agreement);
    let e = error(&b, &c.pairs, &|i| sym[i]);
    assert!(e < 0.03, "direct error {e}");
    let off = run(&a, &b, &MatchOptions { oriented_start: false, ..base });
    assert!(!off.candidates.is_empty() && off.candidates.iter().all(|c| !c.oriented_start));
    // The others are the same candidates: the oriented one is added, never merged.
    let costs = |r: &MatchResult| {
        let mut v: Vec<f64> = r.candidates.iter().filter(|c| !c.oriented_start).map(|c| c.cost).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    assert_eq!(costs(&on), costs(&off));
}

/// A second look (see [`SecondLook`]) only adds candidates. Never taken (ratio 0), the
/// candidates are those without the option (the coarse solutions it keeps aside change
/// nothing). Forced (any cost ratio is doubtful), it is reported, the cheapest candidate
/// costs no more than before, and on the mirrored pair the first candidate is still the
/// direct map.
#[test]
fn a_second_look_only_adds_candidates() {
    let (a, b, sym) = mirrored_pair();
    let base = MatchOptions { fine: 32, candidates: 16, second_look: None, ..Default::default() };
    let off = run(&a, &b, &base);
    assert!(!off.second_look);
    let key = |r: &MatchResult| r.candidates.iter().map(|c| (c.cost.to_bits(), c.pairs.clone(), c.orientation)).collect::<Vec<_>>();
    let never = run(&a, &b, &MatchOptions { second_look: Some(SecondLook { ratio: 0.0, ..Default::default() }), ..base.clone() });
    assert!(!never.second_look);
    assert_eq!(key(&never), key(&off));
    // With and without repair rounds for the look's candidates (0 is the default), with and
    // without loose-landmark polishes (2 by default; the cheapest one is kept).
    for (repair_rounds, loose) in [(0, 2), (1, 0)] {
        let look = SecondLook { ratio: f64::INFINITY, starts: 2, oriented: 2, min_agreement: 0.0, repair_rounds, loose, ..Default::default() };
        let forced = run(&a, &b, &MatchOptions { second_look: Some(look), ..base.clone() });
        assert!(forced.second_look);
        assert_eq!(forced.candidates.iter().filter(|c| c.loose_landmarks).count(), loose.min(1));
        assert!(forced.timings.iter().any(|(k, _)| k == "second_look"));
        let cheapest = |r: &MatchResult| r.candidates.iter().map(|c| c.cost).fold(f64::INFINITY, f64::min);
        assert!(cheapest(&forced) <= cheapest(&off), "{} against {}", cheapest(&forced), cheapest(&off));
        let first = &forced.candidates[0];
        assert_eq!(first.orientation, Orientation::Preserving);
        let e = error(&b, &first.pairs, &|i| sym[i]);
        assert!(e < 0.03, "direct error {e} (repair rounds {repair_rounds})");
    }
}
