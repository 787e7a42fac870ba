//! The whole sparse matching: sampling, descriptors, coarse branch and bound, hierarchical
//! refinement, and ranked candidates with orientation labels.
//!
//! Map direction: a candidate's `pairs` are `(vertex of A, vertex of B)`, 0-based: the sparse
//! correspondence from A to B.

use super::bnb::{branch_and_bound, BnbOptions};
use super::qap::{Constraint, Qap};
use super::relaxed::{relaxed_refine, RelaxedOptions};
use crate::descriptors::signs::{sign_sequences, SignInput, SignOptions};
use crate::dense::{DenseOptions, DenseShape, DenseSolver, ZoomOutOptions};
use crate::descriptors::{self as desc, DescriptorNorm};
use crate::error::{Error, Result};
use crate::geodesic::{DistanceRows, FastMarching};
use crate::laplacian::LaplaceBeltrami;
use crate::mesh::{cross, dot, sub, Mesh};
use crate::sampling::{farthest_point_sampling, FpsOptions};
use crate::spectral::Eigenpairs;
use faer::Mat;
use std::collections::HashMap;
use std::time::Instant;

/// A shape prepared for matching: mesh, fast-marching setup, operator and eigenpairs.
pub struct MatchShape<'a> {
    pub mesh: &'a Mesh,
    pub fm: &'a FastMarching,
    /// Where distance rows come from when other stages share them (e.g. a
    /// [`crate::geodesic::CachedRows`] over `fm`); None: marched with `fm`.
    pub rows: Option<&'a dyn DistanceRows>,
    pub lb: &'a LaplaceBeltrami,
    pub pairs: &'a Eigenpairs,
}

/// Pointwise descriptor of the linear term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DescriptorKind {
    Hks,
    #[default]
    Wks,
    HistGeodesic,
    HistDiffusion,
    /// Symmetry-aware eigenfunctions with sign sequences: one coarse problem per sequence.
    EigSign,
}

/// Metric of the quadratic term.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Metric {
    #[default]
    Geodesic,
    /// Diffusion distance at `t = 0.01 * area`.
    Diffusion,
}

/// Options of [`match_shapes`].
#[derive(Clone, Debug)]
pub struct MatchOptions {
    pub descriptor: DescriptorKind,
    pub metric: Metric,
    /// Weight of the quadratic (metric) term; the linear term is normalised to mean 1 and
    /// distances are divided by `sqrt(area)`.
    pub alpha: f64,
    pub constraint: Constraint,
    /// Points of A at the coarse level (solved exactly).
    pub coarse: usize,
    /// Points of B offered at the coarse level.
    pub coarse_y: usize,
    /// Points of A at the end of the hierarchy.
    pub fine: usize,
    /// Farthest point samples of B that the finer levels choose from (default `max(4 fine, 200)`).
    pub y_samples: Option<usize>,
    /// Candidate points of B per point of A at the finer levels.
    pub candidates_per_point: usize,
    /// Vertex-level polishing passes with exact distance rows (one fast march per point each).
    pub polish_rounds: usize,
    /// Ranked correspondences to return.
    pub candidates: usize,
    /// Distinct coarse solutions refined (the best `candidates` are returned), at least
    /// `candidates`.
    pub coarse_starts: usize,
    /// Coarse solutions count as distinct correspondences when the images of the same point
    /// are this far apart on average (in units of sqrt(area) of B).
    pub distinct: f64,
    pub bnb: BnbOptions,
    pub relaxed: RelaxedOptions,
    /// Also refine a start that needs no coarse level: the samples' images under the
    /// orientation-aware functional map without landmarks (WKS, orientation and
    /// commutativity terms, see [`crate::dense`]) after a quick ZoomOut to 50 functions.
    pub spectral_start: bool,
    /// With the spectral start and the spectral polish: also polish the start's own images
    /// (the landmark-free map's at A's samples, on vertices) with a fit that keeps the
    /// orientation term, and label that candidate by its quick dense map: preserving when
    /// the map keeps the orientation of more than half of A's area. The fit without the term,
    /// which labels the other candidates, can anti-commute with the orientation operators on
    /// a map that is right but has a part turned (michael4 -> michael5: the right candidate
    /// labelled reversing, a half turn ranked first). It is repaired like the others,
    /// partial flips included (its refits keep the orientation term and the label by faces),
    /// and counts apart from them.
    pub oriented_start: bool,
    /// How candidates are labelled orientation-preserving or -reversing.
    pub orientation_test: OrientationTest,
    /// The final, vertex-level step of every candidate.
    pub polish: Polish,
    /// Run the hierarchical refinement on the spectral start too (otherwise it goes straight
    /// to the polish).
    pub refine_spectral: bool,
    /// Ranking: a preserving candidate whose dense descriptor residual is below this share of
    /// the cheapest preserving candidate's goes first (0: rank by cost alone); see
    /// [`MatchResult::candidates`].
    pub residual_switch: f64,
    /// ... provided it costs at most this many times as much.
    pub residual_cost_slack: f64,
    /// Repair rounds after the spectral polish: matches whose geodesic distances to the
    /// others disagree (mean `|d_A - d_B|` above `repair_factor` times the median, see
    /// [`crate::dense::repair::consistent_samples`]) are dropped, the functional map is refitted
    /// to the rest and the round is kept when `dis` decreases. 0: off.
    pub repair_rounds: usize,
    pub repair_factor: f64,
    /// Vertices of A (farthest points in space) that estimate the quick ZoomOut's
    /// intermediate maps in the spectral start and polish, and carry the descriptor residual.
    pub quick_subsample: usize,
    /// Partial-flip repair (spectral polish only): a preserving candidate is refitted without
    /// the samples whose images lie within this distance (units of sqrt(area) of B) of a
    /// reversing candidate's images of the same samples, and replaced by the refit when that
    /// lowers `dis`. 0: off.
    pub unflip_radius: f64,
    /// Partial-flip refits in a row (each from the previous one while `dis` decreases).
    pub unflip_rounds: usize,
    /// A second look (spectral polish only; see [`SecondLook`]); on by default, None: off.
    pub second_look: Option<SecondLook>,
}

/// A second look at a doubtful ranking ([`MatchOptions::second_look`]). After the polish,
/// the candidates are ranked once; when the cheapest of them costs less than `ratio` times the
/// first-ranked one, the ranking is doubtful: on TOSCA_r's victoria and on FAUST_r the first
/// is then often a half turn (chest onto back: it keeps the orientation and costs more),
/// while a cheaper candidate that is right is labelled reversing (an undecided agreement,
/// mostly 0.38-0.44, from a fit that has no orientation term), or was never made because the right
/// coarse solution was not among the refined ones. Then the stage
/// - refines and polishes `starts` more distinct coarse branch-and-bound solutions,
/// - polishes the `oriented` cheapest reversing candidates whose orientation agreement is at
///   least `min_agreement` again, as the oriented start is polished: their images are the
///   landmarks of a fit with the orientation term, labelled by the share of A's area whose
///   faces the quick dense map keeps ([`MatchCandidate::oriented_start`]), and
/// - polishes the `loose` cheapest reversing candidates with loose landmarks (see
///   [`SecondLook::loose`]).
///
/// The new candidates are ranked like the others, but get no partial-flip refits (with them:
/// TOSCA_r victoria 7.88 against 7.59 without, and more time), and `repair_rounds` repair
/// rounds (0 by default: on the pairs that take the look, the same first candidates on
/// FAUST_r and slightly better ones on TOSCA_r than with the stage's 2, in about 0.7 times the
/// look's time).
///
/// On by default (ratio 0.9, 2 starts, 2 oriented polishes, agreement floor 0.3, no repair
/// rounds): on the full benchmarks (`--sparse`) it took the mean error x100 of TOSCA_r from
/// 4.82 to 4.53 (victoria 8.69 -> 7.59) and of FAUST_r from 3.42 to 2.92. Pairs that take the
/// look (23% and 20%) took 1.44 and 1.46 times as long (medians, with 2 repair rounds; without
/// them the look itself takes 0.65 and 0.99 times as long); over all pairs the median ratios
/// were 0.98 and 1.09 (see the README). The loose-landmark polishes (2, diffusion time 0.05,
/// cost ratio 1.2) then took TOSCA_r to 4.42 (michael 4.06, victoria 7.25, cat 4.42) and
/// FAUST_r to 2.61, at median per-pair time ratios of 1.07 and 1.10 on the pairs that take the
/// look.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SecondLook {
    pub ratio: f64,
    pub starts: usize,
    pub oriented: usize,
    pub min_agreement: f64,
    /// Repair rounds of the look's candidates (see [`MatchOptions::repair_rounds`]).
    pub repair_rounds: usize,
    /// Loose-landmark polishes: the `loose` cheapest reversing candidates (any agreement) are
    /// polished as the oriented start is, but their images are landmarks only through heat
    /// kernel maps at the one diffusion time `loose_time` (units of the area; the default
    /// landmark times are 0.002 and 0.01), so that they fix where each part goes but not on
    /// which side of the body: the orientation term decides that. A front/back flip of a
    /// human (chest onto back, every point about 0.1 sqrt(area) off, labelled reversing and
    /// often the cheapest candidate) then becomes the direct map.
    /// [`MatchCandidate::loose_landmarks`] marks them; they count apart from the other
    /// candidates, and only the cheapest of them is kept (with both ranked, one at a lower
    /// residual but wrong took the place of a right one).
    pub loose: usize,
    pub loose_time: f64,
    /// A loose-landmark candidate is ranked first only if it costs at most this many times
    /// the first of the ranking without them (on the quadrupeds they turn clean reflections
    /// into partial flips that cost 1.2-1.5 times as much but have a lower WKS residual).
    pub loose_cost_ratio: f64,
}

impl Default for SecondLook {
    fn default() -> Self {
        SecondLook { ratio: 0.9, starts: 2, oriented: 2, min_agreement: 0.3, repair_rounds: 0, loose: 2, loose_time: 0.05, loose_cost_ratio: 1.2 }
    }
}

/// The last step of each candidate, from sample points of B to vertices of B.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Polish {
    /// A functional map is fitted with the candidate's matches as landmarks (heat kernel maps
    /// and WKS, no orientation term) and taken by a quick ZoomOut to 50 functions; the
    /// samples' images under its pointwise map are the final matches. Their `dis` is then
    /// evaluated with exact distance rows.
    #[default]
    Spectral,
    /// Each point moves to the vertex of B near its image that minimises its share of `dis`,
    /// `polish_rounds` passes with exact distance rows (the seed's criterion to the end).
    Metric,
}

/// The test behind [`MatchCandidate::orientation`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum OrientationTest {
    /// A functional map is fitted with the candidate's matches as landmarks and no
    /// orientation term; it is direct when it commutes with the orientation operators of the
    /// WKS descriptors, reversing when it anti-commutes ([`crate::dense::DenseSolver::orientation_score`]).
    #[default]
    Spectral,
    /// Local triples of matched points: their turning sense on A (against the vertex normal)
    /// against that of their images on B.
    Triples,
}

impl Default for MatchOptions {
    fn default() -> Self {
        MatchOptions {
            descriptor: DescriptorKind::Wks,
            metric: Metric::Geodesic,
            alpha: 1.0,
            constraint: Constraint::Bijective,
            coarse: 10,
            coarse_y: 20,
            fine: 64,
            y_samples: None,
            candidates_per_point: 12,
            polish_rounds: 4,
            candidates: 2,
            coarse_starts: 2,
            distinct: 0.1,
            bnb: BnbOptions::default(),
            relaxed: RelaxedOptions::default(),
            spectral_start: true,
            oriented_start: true,
            orientation_test: OrientationTest::Spectral,
            polish: Polish::Spectral,
            refine_spectral: false,
            residual_switch: 0.9,
            residual_cost_slack: 2.0,
            repair_rounds: 2,
            repair_factor: 2.0,
            quick_subsample: 1000,
            unflip_radius: 0.1,
            unflip_rounds: 1,
            second_look: Some(SecondLook::default()),
        }
    }
}

/// Whether a correspondence keeps the orientation of the (outward-oriented) surfaces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Orientation {
    Preserving,
    Reversing,
}

/// One ranked correspondence.
#[derive(Clone, Debug)]
pub struct MatchCandidate {
    /// `dis(p)` at the finest level (lower is better).
    pub cost: f64,
    pub orientation: Orientation,
    /// Evidence for the orientation in `[0, 1]` (1: direct, 0: reflected, 0.5: undecided):
    /// `(s + 1) / 2` of the commutation score `s` for [`OrientationTest::Spectral`], the
    /// weighted share of local triples that keep their orientation for
    /// [`OrientationTest::Triples`].
    pub orientation_agreement: f64,
    /// Whether the correspondence grew from the spectral start (see
    /// [`MatchOptions::spectral_start`]) rather than from a coarse branch-and-bound solution.
    pub spectral_start: bool,
    /// Whether this is the oriented start's candidate (see [`MatchOptions::oriented_start`]):
    /// then `orientation_agreement` is the share of A's area whose faces its quick dense map
    /// keeps.
    pub oriented_start: bool,
    /// Mass-weighted mean L2 distance between the WKS (32 energies) of each vertex of A and
    /// that of its image under the candidate's quick dense map (see [`Polish::Spectral`]);
    /// lower is better. None with [`Polish::Metric`].
    pub descriptor_residual: Option<f64>,
    /// Whether this is the dense stage's map sampled at farthest points of A (see
    /// [`crate::correspond::CorrespondOptions::refined_sparse`]) rather than a solution of the
    /// sparse stage. Its `descriptor_residual` is then the dense stage's WKS residual.
    pub dense_refined: bool,
    /// Whether this is a loose-landmark polish of the second look ([`SecondLook::loose`]);
    /// then `orientation_agreement` is by faces, as for the oriented start.
    pub loose_landmarks: bool,
    /// Repair rounds that were accepted (see [`MatchOptions::repair_rounds`]).
    pub repair_rounds: usize,
    /// The sign sequence used (eigsign descriptor), indexed like the eigenpairs.
    pub sign_sequence: Option<Vec<i8>>,
    /// `(vertex of A, vertex of B)`.
    pub pairs: Vec<(usize, usize)>,
}

/// Result of [`match_shapes`].
#[derive(Clone, Debug)]
pub struct MatchResult {
    /// Ranked: the direct (orientation-preserving) map first, then the reflected one, then the
    /// rest by cost (see [`MatchOptions::residual_switch`] for how the direct map is chosen).
    pub candidates: Vec<MatchCandidate>,
    /// `(stage, seconds)`.
    pub timings: Vec<(String, f64)>,
    pub bnb_nodes: usize,
    /// Whether every coarse branch and bound finished under its node limit.
    pub bnb_proven_optimal: bool,
    /// Whether the ranking was doubtful, so that the stage took a second look (see
    /// [`MatchOptions::second_look`]).
    pub second_look: bool,
}

/// Shared per-shape data: samples, their distance rows and matrix (scaled by sqrt(area)).
struct Side {
    samples: Vec<usize>,
    rows: Vec<Vec<f64>>,
    dist: Vec<f64>,
    scale: f64,
}

fn side(shape: &MatchShape<'_>, count: usize, metric: Metric) -> Result<Side> {
    let s = farthest_point_sampling(shape.fm, count, &FpsOptions::default())?.samples;
    let area: f64 = shape.lb.mass.iter().sum();
    let scale = 1.0 / area.sqrt();
    let rows: Vec<Vec<f64>> =
        shape.rows.unwrap_or(shape.fm).rows_each(&s)?.into_iter().map(|r| r.into_iter().map(|d| d * scale).collect()).collect();
    let n = s.len();
    let dist = match metric {
        Metric::Geodesic => {
            let mut d = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    d[i * n + j] = if i == j { 0.0 } else { 0.5 * (rows[i][s[j]] + rows[j][s[i]]) };
                }
            }
            d
        }
        Metric::Diffusion => desc::diffusion_distance_matrix(shape.pairs, 0.01 * area, &s)?
            .into_iter()
            .map(|d| d / scale)
            .collect(),
    };
    Ok(Side { samples: s, rows, dist, scale })
}

/// Area-normalised eigenpairs (values times area, vectors times sqrt(area)).
fn normalized(shape: &MatchShape<'_>) -> Eigenpairs {
    shape.pairs.area_normalized(shape.lb.mass.iter().sum())
}

fn rows_of(m: &Mat<f64>, rows: &[usize]) -> Mat<f64> {
    Mat::from_fn(rows.len(), m.ncols(), |i, j| m[(rows[i], j)])
}

/// Descriptors of A's samples and B's samples (and of every vertex of B when they are
/// pointwise functions, for the vertex-level polish), one set per sign sequence for eigsign.
struct DescriptorSet {
    fa: Mat<f64>,
    fb: Mat<f64>,
    fb_all: Option<Mat<f64>>,
    norm: DescriptorNorm,
    signs: Option<Vec<i8>>,
}

/// Descriptor matrices for the samples of A and B (one per sign sequence for eigsign).
fn descriptor_sets(
    a: &MatchShape<'_>,
    b: &MatchShape<'_>,
    sa: &Side,
    sb: &Side,
    kind: DescriptorKind,
) -> Result<Vec<DescriptorSet>> {
    let (na, nb) = (normalized(a), normalized(b));
    let l2 = DescriptorNorm::Lp(2.0);
    Ok(match kind {
        DescriptorKind::Hks => {
            let t = desc::default_hks_times(&na.values, 16)?;
            let fb = desc::hks(&nb, &t, true);
            vec![DescriptorSet { fa: rows_of(&desc::hks(&na, &t, true), &sa.samples), fb: rows_of(&fb, &sb.samples), fb_all: Some(fb), norm: l2, signs: None }]
        }
        DescriptorKind::Wks => {
            let (e, sigma) = desc::default_wks_energies(&na.values, 16)?;
            let fa = desc::wks(&na, &e, sigma, true)?;
            let fb = desc::wks(&nb, &e, sigma, true)?;
            vec![DescriptorSet { fa: rows_of(&fa, &sa.samples), fb: rows_of(&fb, &sb.samples), fb_all: Some(fb), norm: l2, signs: None }]
        }
        DescriptorKind::HistGeodesic => {
            let opts = desc::HistogramOptions { bins: 32, d_max: 1.0 };
            let ha = desc::distance_histograms(&sa.rows, &a.lb.mass, &opts)?;
            let hb = desc::distance_histograms(&sb.rows, &b.lb.mass, &opts)?;
            vec![DescriptorSet { fa: ha, fb: hb, fb_all: None, norm: DescriptorNorm::Emd, signs: None }]
        }
        DescriptorKind::HistDiffusion => {
            let ta = 0.01 * a.lb.mass.iter().sum::<f64>();
            let tb = 0.01 * b.lb.mass.iter().sum::<f64>();
            let ra: Vec<Vec<f64>> = sa.samples.iter().map(|&s| desc::diffusion_distances_from(a.pairs, ta, s)).collect::<Result<_>>()?;
            let rb: Vec<Vec<f64>> = sb.samples.iter().map(|&s| desc::diffusion_distances_from(b.pairs, tb, s)).collect::<Result<_>>()?;
            let ra: Vec<Vec<f64>> = ra.into_iter().map(|r| r.into_iter().map(|d| d / sa.scale).collect()).collect();
            let rb: Vec<Vec<f64>> = rb.into_iter().map(|r| r.into_iter().map(|d| d / sb.scale).collect()).collect();
            let dmax = ra.iter().flatten().cloned().fold(0.0, f64::max);
            let opts = desc::HistogramOptions { bins: 32, d_max: dmax };
            vec![DescriptorSet {
                fa: desc::distance_histograms(&ra, &a.lb.mass, &opts)?,
                fb: desc::distance_histograms(&rb, &b.lb.mass, &opts)?,
                fb_all: None,
                norm: DescriptorNorm::Emd,
                signs: None,
            }]
        }
        DescriptorKind::EigSign => {
            let r = sign_sequences(
                &SignInput { mesh: a.mesh, pairs: a.pairs, mass: &a.lb.mass },
                &SignInput { mesh: b.mesh, pairs: b.pairs, mass: &b.lb.mass },
                &SignOptions::default(),
            )?;
            r.candidates
                .iter()
                .map(|c| {
                    let fa = Mat::from_fn(sa.samples.len(), r.used.len(), |i, j| na.vectors[(sa.samples[i], r.used[j])]);
                    let fb_all = Mat::from_fn(nb.vectors.nrows(), r.used.len(), |v, j| c.signs[r.used[j]] as f64 * nb.vectors[(v, r.used[j])]);
                    DescriptorSet { fa, fb: rows_of(&fb_all, &sb.samples), fb_all: Some(fb_all), norm: l2, signs: Some(c.signs.clone()) }
                })
                .collect()
        }
    })
}

/// Sparse correspondences from A to B, ranked.
pub fn match_shapes(
    a: &MatchShape<'_>,
    b: &MatchShape<'_>,
    opts: &MatchOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<MatchResult> {
    let (na, nb) = (a.mesh.num_vertices(), b.mesh.num_vertices());
    if opts.coarse < 2 || opts.fine < opts.coarse || opts.coarse_y < opts.coarse {
        return Err(Error::InvalidArgument(format!(
            "need 2 <= coarse ({}) <= fine ({}) and coarse_y ({}) >= coarse",
            opts.coarse, opts.fine, opts.coarse_y
        )));
    }
    let ny = opts.y_samples.unwrap_or((4 * opts.fine).max(200)).max(opts.coarse_y).max(opts.fine);
    if opts.fine > na || ny > nb {
        return Err(Error::InvalidArgument(format!(
            "the shapes are too small: {} points requested on A ({na} vertices), {ny} on B ({nb} vertices)",
            opts.fine
        )));
    }
    let mut timings = Vec::new();
    let t = Instant::now();
    progress("sampling and distances");
    let (sa, sb) = rayon::join(|| side(a, opts.fine, opts.metric), || side(b, ny, opts.metric));
    let (sa, sb) = (sa?, sb?);
    timings.push(("sampling_and_distances".to_string(), t.elapsed().as_secs_f64()));
    let t = Instant::now();
    progress("descriptors");
    let sets = descriptor_sets(a, b, &sa, &sb, opts.descriptor)?;
    timings.push(("descriptors".to_string(), t.elapsed().as_secs_f64()));

    // The spectral start and the spectral orientation test share one dense solver. It is set
    // up while the coarse problems are solved (branch and bound runs on one core).
    let (da, db) = (
        DenseShape { mesh: a.mesh, mass: &a.lb.mass, pairs: a.pairs },
        DenseShape { mesh: b.mesh, mass: &b.lb.mass, pairs: b.pairs },
    );
    let kmax = a.pairs.values.len().min(b.pairs.values.len());
    let quick = ZoomOutOptions { k_end: 50.min(kmax), step: 5, subsample: opts.quick_subsample, transport: None };
    let want_solver = opts.spectral_start || opts.orientation_test == OrientationTest::Spectral || opts.polish == Polish::Spectral;
    // The spectral start: per sample of A, the nearest sample of B to its image, and the
    // image itself (a vertex of B).
    type SpectralStart = (Vec<usize>, Vec<usize>);
    let spectral_stage = || -> Result<(Option<DenseSolver>, Option<Vec<usize>>, Option<SpectralStart>, f64)> {
        let t = Instant::now();
        let solver = if want_solver { Some(DenseSolver::new(&da, &db, &DenseOptions { zoomout: None, ..DenseOptions::default() })?) } else { None };
        let quick_sub: Option<Vec<usize>> = solver.as_ref().and_then(|s| s.subsample(quick.subsample));
        // Each sample's image under the landmark-free map, moved to the nearest sample of B.
        let spectral: Option<SpectralStart> = match (&solver, opts.spectral_start) {
            (Some(s), true) => {
                let c0 = s.fit(&[])?;
                let (_, images) = s.zoomout_at(&c0, &quick, quick_sub.as_deref(), &sa.samples);
                Some((images.iter().map(|&v| nearest_sample(&sb, v)).collect(), images))
            }
            _ => None,
        };
        Ok((solver, quick_sub, spectral, t.elapsed().as_secs_f64()))
    };
    let nf = opts.fine;
    // Whether coarse solutions are kept for a second look (spectral polish only).
    let second_look = opts.second_look.is_some() && opts.polish == Polish::Spectral && want_solver;
    // Per descriptor set: the nf x ny descriptor distances and their mean.
    let bmats: Vec<(Vec<f64>, f64)> = sets
        .iter()
        .map(|set| {
            let bmat = desc::descriptor_distance_matrix(&set.fa, &set.fb, set.norm)?;
            let mean = (bmat.iter().sum::<f64>() / bmat.len() as f64).max(1e-300);
            Ok((bmat, mean))
        })
        .collect::<Result<_>>()?;
    // Coarse level, exact: per set, the best coarse correspondence, then (without sign
    // sequences) the best ones that are distinct from those found: images of the same point
    // `distinct` apart on average. Solutions found for earlier sign sequences are excluded too,
    // so that each sequence yields its own correspondence.
    // Each coarse solution is then refined hierarchically (in parallel; no spectral input).
    // Per set: the refined coarse solutions, and those kept for a second look (unrefined).
    #[allow(clippy::type_complexity)]
    let coarse_stage = || -> (Vec<(Vec<Vec<usize>>, Vec<Vec<usize>>)>, usize, bool, f64, f64) {
        use rayon::prelude::*;
        let t = Instant::now();
        let (mut nodes, mut proven) = (0, true);
        let mut found: Vec<Vec<usize>> = Vec::new();
        let mut per_set = Vec::new();
        for (set, (bmat, mean)) in sets.iter().zip(&bmats) {
            let (c, cy) = (opts.coarse, opts.coarse_y);
            let coarse = Qap {
                n: c,
                ny: cy,
                dx: (0..c * c).map(|k| sa.dist[(k / c) * nf + k % c]).collect(),
                dy: (0..cy * cy).map(|k| sb.dist[(k / cy) * ny + k % cy]).collect(),
                cand: vec![(0..cy).collect(); c],
                b: (0..c).map(|i| (0..cy).map(|y| bmat[i * ny + y] / mean).collect()).collect(),
                alpha: opts.alpha,
                constraint: opts.constraint,
            };
            let wanted = if set.signs.is_some() { 1 } else { opts.candidates.max(opts.coarse_starts) };
            // Coarse solutions kept for a second look (found now: the branch and bound is cheap).
            let extra = if set.signs.is_none() && second_look { opts.second_look.map_or(0, |l| l.starts) } else { 0 };
            let mut starts: Vec<Vec<usize>> = Vec::new();
            while starts.len() < wanted + extra {
                let mut exclude = found.clone();
                exclude.extend(starts.iter().cloned());
                let o = BnbOptions { keep: 1, distinct: opts.distinct, exclude, ..opts.bnb.clone() };
                let r = branch_and_bound(&coarse, &o);
                nodes += r.nodes;
                proven &= r.proven_optimal;
                match r.solutions.into_iter().next() {
                    Some((_, s)) => starts.push(s),
                    None => break,
                }
            }
            let more = starts.split_off(starts.len().min(wanted));
            found.extend(starts.iter().cloned());
            per_set.push((starts, more));
        }
        let t_bnb = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let refined = per_set
            .into_iter()
            .zip(&bmats)
            .map(|((starts, more), (bmat, mean))| {
                let bcost = |i: usize, y: usize| bmat[i * ny + y] / mean;
                (starts.into_par_iter().map(|s| refine(&sa, &sb, ny, &bcost, s, opts).1).collect(), more)
            })
            .collect();
        (refined, nodes, proven, t_bnb, t.elapsed().as_secs_f64())
    };
    progress(if want_solver { "coarse branch and bound, hierarchical refinement; spectral set-up" } else { "coarse branch and bound, hierarchical refinement" });
    let ((refined_starts, nodes, proven, t_bnb, t_hier), spectral_res) = rayon::join(coarse_stage, spectral_stage);
    let (solver, quick_sub, spectral, t_spectral) = spectral_res?;
    if let Some(s) = &solver {
        timings.push(("spectral_setup".to_string(), s.setup_seconds));
    }
    timings.push(("spectral".to_string(), t_spectral));

    // Dense WKS of both shapes, to judge the quick dense map behind each candidate (only the
    // spectral polish makes one).
    let spectral_polish = opts.polish == Polish::Spectral && solver.is_some();
    let (wa, wb) = if spectral_polish {
        let (na_, nb_) = (normalized(a), normalized(b));
        let (e, sigma) = desc::default_wks_energies(&na_.values, 32)?;
        (desc::wks(&na_, &e, sigma, true)?, desc::wks(&nb_, &e, sigma, true)?)
    } else {
        (Mat::zeros(0, 0), Mat::zeros(0, 0))
    };
    // The residual is taken over ZoomOut's subsample of A (farthest points in space), mass
    // weighted; the polish maps those vertices and the samples.
    let sub: Vec<usize> = quick_sub.unwrap_or_else(|| (0..na).collect());
    let rows: Vec<usize> = sa.samples.iter().chain(&sub).copied().collect();
    let sub_mass: f64 = sub.iter().map(|&v| a.lb.mass[v]).sum::<f64>().max(1e-300);
    let residual = |images: &[usize]| -> f64 {
        sub.iter()
            .zip(images)
            .map(|(&v, &w)| a.lb.mass[v] * (0..wa.ncols()).map(|j| (wa[(v, j)] - wb[(w, j)]).powi(2)).sum::<f64>().sqrt())
            .sum::<f64>()
            / sub_mass
    };
    struct Found {
        repaired: usize,
        descriptor_residual: f64,
        cost: f64,
        /// Commutation score with the orientation operators, when the polish measured it.
        orientation_score: Option<f64>,
        images: Vec<usize>,
        signs: Option<Vec<i8>>,
        /// Indices into B's samples before the vertex polish.
        assignment: Vec<usize>,
        spectral: bool,
        /// The candidate of [`MatchOptions::oriented_start`].
        oriented: bool,
        /// Made by a second look (see [`SecondLook`]).
        looked: bool,
        /// The second look's loose-landmark polish of a reversing candidate
        /// ([`SecondLook::loose`]).
        loose: bool,
    }
    /// The fit behind a spectral polish: without the orientation term (labelled by the
    /// commutation score), with it (the oriented start's polish, labelled by faces), or with
    /// it and the landmarks at one diffusion time only ([`SecondLook::loose`]).
    #[derive(Clone, Copy, PartialEq)]
    enum Fit {
        Unoriented,
        Oriented,
        Loose(f64),
    }
    /// `found` by cost, one per correspondence: a candidate is left out when a cheaper one of
    /// the same kind (oriented start or not) has the same correspondence.
    fn cheapest_distinct<'f>(sb: &Side, distinct: f64, mut found: Vec<&'f Found>) -> Vec<&'f Found> {
        found.sort_by(|x, y| x.cost.total_cmp(&y.cost));
        let mut reps: Vec<&Found> = Vec::new();
        for f in found {
            if !reps.iter().any(|u| u.oriented == f.oriented && u.loose == f.loose && same_correspondence(sb, &u.assignment, &f.assignment, distinct)) {
                reps.push(f);
            }
        }
        reps
    }
    let mut results: Vec<Found> = Vec::new();
    // At most 64M distances (512 MB) of cached rows.
    let row_cache = RowCache::new(&sb, 1 << 26);
    let fm_b: &dyn DistanceRows = b.rows.unwrap_or(b.fm);
    let mut t_polish = 0.0;
    let mut looked = false;
    for (set_index, ((set, (bmat, mean)), (starts, more_starts))) in sets.iter().zip(&bmats).zip(refined_starts).enumerate() {
        let signs = &set.signs;
        let mean = *mean;
        let bcost = |i: usize, y: usize| bmat[i * ny + y] / mean;
        let t = Instant::now();
        // (assignment, spectral start, oriented start).
        let mut starts: Vec<(Vec<usize>, bool, bool)> = starts.into_iter().map(|s| (s, false, false)).collect();
        if set_index == 0 {
            if let Some((s, _)) = &spectral {
                starts.push((s.clone(), true, false));
                // The oriented start is polished beside the others, last.
                if spectral_polish && opts.oriented_start {
                    starts.push((s.clone(), true, true));
                }
            }
        }
        // The candidates are polished independently (in parallel); the row cache is shared.
        progress(&format!("polishing {} candidates", starts.len()));
        // The spectral polish from landmarks `(vertex of A, vertex of B)`, with up to `rounds`
        // repair rounds, by the fit `fit`.
        let polish_from = |landmarks: &[(usize, usize)], assignment: Vec<usize>, signs: Option<Vec<i8>>, is_spectral: bool, fit: Fit, rounds: usize| -> Result<Found> {
            let oriented = fit != Fit::Unoriented;
            let linear = |i: usize, v: usize| vertex_linear(set, &sb, &bcost, mean, i, v);
            let s = solver.as_ref().expect("the spectral polish has a solver");
            // The quick dense map from `landmarks`, fitted without the orientation term (so
            // that either orientation can win), with its orientation score and residual.
            // Oriented: fitted with the term, and scored by the share of A's area whose faces
            // its quick map keeps (`2 share - 1`).
            let spectral_fit = |landmarks: &[(usize, usize)]| -> Result<(Vec<usize>, Option<f64>, f64)> {
                if oriented {
                    let c0 = match fit {
                        Fit::Loose(t) => s.fit_at_times(landmarks, &[t])?,
                        _ => s.fit(landmarks)?,
                    };
                    let full = s.zoomout(&c0, &quick).images;
                    let share = crate::dense::orientation_agreement(a.mesh, b.mesh, &full);
                    let sub_images: Vec<usize> = sub.iter().map(|&v| full[v]).collect();
                    return Ok((sa.samples.iter().map(|&v| full[v]).collect(), Some(2.0 * share - 1.0), residual(&sub_images)));
                }
                let c = s.fit_unoriented(landmarks)?;
                let score = s.orientation_score(&c);
                let (_, images) = s.zoomout_at(&c, &quick, Some(&sub), &rows);
                Ok((images[..nf].to_vec(), score, residual(&images[nf..])))
            };
            let (mut images, mut orientation_score, mut dres) = spectral_fit(landmarks)?;
            let (mut cost, mut rows_b) = final_cost(&row_cache, fm_b, &sa, &images, opts.alpha, &linear)?;
            // Repair: matches whose distances disagree with the rest are dropped, the map
            // is refitted to the others, and kept when `dis` decreases.
            let mut repaired = 0usize;
            for _ in 0..rounds {
                let d: Vec<Vec<f64>> = (0..nf).map(|i| (0..nf).map(|m| if m == i { 0.0 } else { (sa.dist[i * nf + m] - rows_b[i][m]).abs() }).collect()).collect();
                let keep = crate::dense::repair::consistent_samples(&d, opts.repair_factor, 0.01);
                if keep.iter().all(|&k| k) {
                    break;
                }
                let kept: Vec<(usize, usize)> = (0..nf).filter(|&i| keep[i]).map(|i| (sa.samples[i], images[i])).collect();
                let (im, sc, r) = spectral_fit(&kept)?;
                let (c2, rows2) = final_cost(&row_cache, fm_b, &sa, &im, opts.alpha, &linear)?;
                if c2 >= cost {
                    break;
                }
                (images, orientation_score, dres, cost, rows_b) = (im, sc, r, c2, rows2);
                repaired += 1;
            }
            Ok(Found { repaired, descriptor_residual: dres, cost, orientation_score, images, signs, assignment, spectral: is_spectral, oriented, looked: false, loose: matches!(fit, Fit::Loose(_)) })
        };
        let refine_one = |(start, is_spectral, oriented): (Vec<usize>, bool, bool), rounds: usize| -> Result<Found> {
            if oriented {
                let images = &spectral.as_ref().expect("the oriented start has the spectral start's images").1;
                let landmarks: Vec<(usize, usize)> = sa.samples.iter().copied().zip(images.iter().copied()).collect();
                return polish_from(&landmarks, start, None, true, Fit::Oriented, rounds);
            }
            let assignment = if is_spectral && opts.refine_spectral { refine(&sa, &sb, ny, &bcost, start, opts).1 } else { start };
            let linear = |i: usize, v: usize| vertex_linear(set, &sb, &bcost, mean, i, v);
            let signs = if is_spectral { None } else { signs.clone() };
            if !spectral_polish {
                let images = polish(fm_b, &row_cache, &sa, &sb, ny, &assignment, opts, set, mean)?;
                let (cost, _) = final_cost(&row_cache, fm_b, &sa, &images, opts.alpha, &linear)?;
                return Ok(Found { repaired: 0, descriptor_residual: f64::NAN, cost, orientation_score: None, images, signs, assignment, spectral: is_spectral, oriented: false, looked: false, loose: false });
            }
            let landmarks: Vec<(usize, usize)> = (0..nf).map(|i| (sa.samples[i], sb.samples[assignment[i]])).collect();
            polish_from(&landmarks, assignment, signs, is_spectral, Fit::Unoriented, rounds)
        };
        use rayon::prelude::*;
        // The oriented start's candidate takes part in the partial-flip repair below like the
        // others.
        let mut polished = starts.into_par_iter().map(|s| refine_one(s, opts.repair_rounds)).collect::<Result<Vec<_>>>()?;
        // A second look when the ranking is doubtful (see [`SecondLook`]).
        // Doubtful: the cheapest candidate costs less than `ratio` times the first-ranked one.
        let doubtful = |ratio: f64| {
            let mut prov: Vec<MatchCandidate> = polished
                .iter()
                .map(|f| MatchCandidate {
                    cost: f.cost,
                    orientation: if f.orientation_score.unwrap_or(0.0) >= 0.0 { Orientation::Preserving } else { Orientation::Reversing },
                    orientation_agreement: 0.5,
                    spectral_start: false,
                    oriented_start: false,
                    descriptor_residual: f.descriptor_residual.is_finite().then_some(f.descriptor_residual),
                    dense_refined: false,
                    loose_landmarks: false,
                    repair_rounds: 0,
                    sign_sequence: None,
                    pairs: Vec::new(),
                })
                .collect();
            prov.sort_by(|x, y| x.cost.total_cmp(&y.cost));
            let cheapest = prov.first().map_or(f64::INFINITY, |c| c.cost);
            rank_candidates(&mut prov, opts.residual_switch, opts.residual_cost_slack);
            prov.first().is_some_and(|c| cheapest < ratio * c.cost)
        };
        if let Some(look) = opts.second_look.filter(|l| spectral_polish && set_index == 0 && doubtful(l.ratio)) {
            looked = true;
            let t_look = Instant::now();
            progress("second look: more coarse solutions and oriented polishes");
            let mut extra = more_starts.into_par_iter().map(|s| refine_one((refine(&sa, &sb, ny, &bcost, s, opts).1, false, false), look.repair_rounds)).collect::<Result<Vec<_>>>()?;
            extra.iter_mut().for_each(|f| f.looked = true);
            polished.extend(extra);
            // The cheapest undecided reversing candidates, one per distinct correspondence.
            let min_score = 2.0 * look.min_agreement - 1.0;
            let mut reps = cheapest_distinct(&sb, opts.distinct, polished.iter().filter(|f| !f.oriented && f.orientation_score.is_some_and(|x| x < 0.0 && x >= min_score)).collect());
            reps.truncate(look.oriented);
            // Then the loose-landmark polishes of the cheapest reversing candidates, any
            // agreement (see [`SecondLook::loose`]); both kinds are polished in one parallel batch.
            let mut loose = cheapest_distinct(&sb, opts.distinct, polished.iter().filter(|f| !f.oriented && f.orientation_score.is_some_and(|x| x < 0.0)).collect());
            loose.truncate(look.loose);
            let jobs: Vec<(&Found, Fit)> = reps.into_iter().map(|f| (f, Fit::Oriented)).chain(loose.into_iter().map(|f| (f, Fit::Loose(look.loose_time)))).collect();
            let mut oriented = jobs
                .par_iter()
                .map(|&(f, fit)| {
                    let landmarks: Vec<(usize, usize)> = sa.samples.iter().copied().zip(f.images.iter().copied()).collect();
                    polish_from(&landmarks, f.assignment.clone(), f.signs.clone(), f.spectral, fit, look.repair_rounds)
                })
                .collect::<Result<Vec<_>>>()?;
            oriented.iter_mut().for_each(|f| f.looked = true);
            polished.extend(oriented);
            timings.push(("second_look".to_string(), t_look.elapsed().as_secs_f64()));
        }
        // Partial flips: where a preserving candidate P sends samples near where a reversing
        // candidate R sends them, P has that part mirrored (or the samples lie near the plane
        // of symmetry). P is refitted without those samples; the refit shares P's
        // assignment, so it replaces P only when its `dis` is lower.
        let mut unflipped = Vec::new();
        if spectral_polish && opts.unflip_radius > 0.0 && opts.unflip_rounds > 0 {
            let score = |f: &Found| f.orientation_score.unwrap_or(0.0);
            // Candidates that will count once (see below) are repaired once, from the cheapest.
            let reps = cheapest_distinct(&sb, opts.distinct, polished.iter().collect());
            // The oriented start's candidate is refitted when it preserves the orientation,
            // but never serves as the reflection R (so the other candidates are those made
            // without it).
            let pairs: Vec<(&Found, &Found)> =
                reps.iter().filter(|p| score(p) > 0.0 && !p.looked).flat_map(|&p| reps.iter().filter(|r| score(r) < 0.0 && !r.oriented).map(move |&r| (p, r))).collect();
            // Up to `unflip_rounds` refits in a row, each from the previous one while `dis`
            // decreases; all share P's assignment, so the cheapest of them and P survives.
            let chains = pairs
                .par_iter()
                .map(|&(p, r)| -> Result<Vec<Found>> {
                    let mut out: Vec<Found> = Vec::new();
                    for _ in 0..opts.unflip_rounds {
                        let src = out.last().unwrap_or(p);
                        let both: Vec<usize> = src.images.iter().chain(&r.images).copied().collect();
                        let d = row_cache.pairwise(fm_b, &both)?;
                        let Some(near) = partial_flip(&(0..nf).map(|i| d[i][nf + i]).collect::<Vec<_>>(), opts.unflip_radius) else {
                            break;
                        };
                        let landmarks: Vec<(usize, usize)> = (0..nf).filter(|&i| !near[i]).map(|i| (sa.samples[i], src.images[i])).collect();
                        // (P is never a loose-landmark candidate: those are the look's.)
                        let fit = if p.oriented { Fit::Oriented } else { Fit::Unoriented };
                        let f = polish_from(&landmarks, p.assignment.clone(), p.signs.clone(), p.spectral, fit, opts.repair_rounds)?;
                        let better = f.cost < src.cost;
                        out.push(f);
                        if !better {
                            break;
                        }
                    }
                    Ok(out)
                })
                .collect::<Result<Vec<_>>>()?;
            unflipped = chains.into_iter().flatten().collect();
        }
        results.extend(polished);
        results.extend(unflipped);
        t_polish += t.elapsed().as_secs_f64();
    }
    timings.push(("branch_and_bound".to_string(), t_bnb));
    timings.push(("hierarchical_refinement".to_string(), t_hier));
    timings.push(("polish".to_string(), t_polish));
    results.sort_by(|x, y| x.cost.total_cmp(&y.cost));
    // Starts that converged to the same correspondence (images `distinct` apart or less on
    // average) count once, at their lowest cost. The oriented start's candidate (and its
    // partial-flip refits) count apart from the others: its map and label come from another
    // fit than those of the polished spectral start, whose assignment it shares. (Merged with
    // the cheaper of the two, it measured worse: 162 TOSCA_r pairs of dogs, michael and
    // victoria, 6.45 against 6.28.) The loose-landmark candidates count apart too, and only
    // the cheapest of them, whatever its correspondence.
    let mut unique: Vec<Found> = Vec::new();
    for r in results {
        match unique.iter_mut().find(|u| u.oriented == r.oriented && u.loose == r.loose && (r.loose || same_correspondence(&sb, &u.assignment, &r.assignment, opts.distinct))) {
            Some(u) => u.spectral |= r.spectral,
            None => unique.push(r),
        }
    }
    let t = Instant::now();
    let (nra, nrb) = (a.mesh.vertex_normals(), b.mesh.vertex_normals());
    let mut ranked = Vec::new();
    for r in unique {
        let pairs: Vec<(usize, usize)> = (0..nf).map(|i| (sa.samples[i], r.images[i])).collect();
        let share = match (opts.orientation_test, &solver) {
            // The oriented start's candidate keeps its label by faces, whatever the test.
            _ if r.oriented => 0.5 * (r.orientation_score.unwrap_or(0.0) + 1.0),
            (OrientationTest::Spectral, Some(_)) if r.orientation_score.is_some() => 0.5 * (r.orientation_score.unwrap_or(0.0) + 1.0),
            (OrientationTest::Spectral, Some(s)) => {
                let c = s.fit_unoriented(&pairs)?;
                s.orientation_score(&c).map_or(0.5, |x| 0.5 * (x + 1.0))
            }
            _ => triple_orientation(a.mesh, b.mesh, &nra, &nrb, &sa, &pairs),
        };
        ranked.push(MatchCandidate {
            cost: r.cost,
            orientation: if share >= 0.5 { Orientation::Preserving } else { Orientation::Reversing },
            orientation_agreement: share,
            spectral_start: r.spectral,
            oriented_start: r.oriented,
            descriptor_residual: r.descriptor_residual.is_finite().then_some(r.descriptor_residual),
            dense_refined: false,
            loose_landmarks: r.loose,
            repair_rounds: r.repaired,
            sign_sequence: r.signs,
            pairs,
        });
    }
    timings.push(("orientation".to_string(), t.elapsed().as_secs_f64()));
    rank_candidates(&mut ranked, opts.residual_switch, opts.residual_cost_slack);
    if let Some(look) = opts.second_look {
        loose_first_within(&mut ranked, look.loose_cost_ratio, opts.residual_switch, opts.residual_cost_slack);
    }
    ranked.truncate(opts.candidates.max(1));
    Ok(MatchResult { candidates: ranked, timings, bnb_nodes: nodes, bnb_proven_optimal: proven, second_look: looked })
}

/// The sample of B nearest to vertex `v` of B (an index into `sb.samples`).
fn nearest_sample(sb: &Side, v: usize) -> usize {
    (0..sb.samples.len()).min_by(|&p, &q| sb.rows[p][v].total_cmp(&sb.rows[q][v])).unwrap_or(0)
}

/// Whether two assignments (indices into B's samples, one per sample of A) are the same
/// correspondence: images of the same point less than `distinct` apart on average.
fn same_correspondence(sb: &Side, x: &[usize], y: &[usize], distinct: f64) -> bool {
    let ny = sb.samples.len();
    x.iter().zip(y).map(|(&p, &q)| sb.dist[p * ny + q]).sum::<f64>() / (x.len().max(1) as f64) < distinct
}

/// The samples of a partial flip: given, per sample, the distance between its images under
/// a preserving and a reversing candidate (length `n`), those closer than `radius`, when there
/// are at least 3 and at most half of them (fewer: nothing to repair; more: the preserving
/// candidate is mostly the reflection, and its other samples are too few to refit from).
pub(crate) fn partial_flip(distances: &[f64], radius: f64) -> Option<Vec<bool>> {
    let near: Vec<bool> = distances.iter().map(|&d| d < radius).collect();
    let count = near.iter().filter(|&&x| x).count();
    (count >= 3 && 2 * count <= distances.len()).then_some(near)
}

/// Orders candidates (given sorted by cost): the direct map first, then the reflected one,
/// then the rest by cost.
///
/// The direct map is the cheapest orientation-preserving candidate (the cheapest of all when
/// none preserves the orientation), unless other preserving candidates cost at most `slack`
/// times as much and have a dense descriptor residual below `switch` times the cheapest
/// one's: then the one of those with the lowest residual. (On human shapes, a half turn about the
/// body's axis, front to back and left to right, keeps the orientation and can cost less
/// than the true map; its dense map sends chest onto back, which the residual sees.) The
/// reflected map is the cheapest candidate of the other orientation.
pub(crate) fn rank_candidates(c: &mut Vec<MatchCandidate>, switch: f64, slack: f64) {
    if c.is_empty() {
        return;
    }
    let pool: Vec<usize> = {
        let p: Vec<usize> = (0..c.len()).filter(|&i| c[i].orientation == Orientation::Preserving).collect();
        if p.is_empty() { (0..c.len()).collect() } else { p }
    };
    let cheapest = pool[0];
    let mut first = cheapest;
    if let Some(r0) = c[cheapest].descriptor_residual {
        let better = pool.iter().copied().filter(|&q| q != cheapest && c[q].cost <= slack * c[cheapest].cost && c[q].descriptor_residual.is_some_and(|r| r < switch * r0));
        if let Some(q) = better.min_by(|&x, &y| c[x].descriptor_residual.unwrap_or(f64::INFINITY).total_cmp(&c[y].descriptor_residual.unwrap_or(f64::INFINITY))) {
            first = q;
        }
    }
    let head = c.remove(first);
    c.insert(0, head);
    reflected_second(c);
}

/// After [`rank_candidates`]: when the head is a loose-landmark candidate
/// ([`SecondLook::loose`]) that costs more than `ratio` times the head of the ranking without
/// them, that ranking is used instead, the loose-landmark candidates after it by cost.
pub(crate) fn loose_first_within(c: &mut Vec<MatchCandidate>, ratio: f64, switch: f64, slack: f64) {
    let Some(head) = c.first().filter(|h| h.loose_landmarks) else { return };
    let head_cost = head.cost;
    let (mut rest, mut loose): (Vec<MatchCandidate>, Vec<MatchCandidate>) = c.iter().cloned().partition(|x| !x.loose_landmarks);
    rest.sort_by(|x, y| x.cost.total_cmp(&y.cost));
    rank_candidates(&mut rest, switch, slack);
    if rest.first().is_some_and(|f| head_cost > ratio * f.cost) {
        loose.sort_by(|x, y| x.cost.total_cmp(&y.cost));
        rest.extend(loose);
        *c = rest;
    }
}

/// Moves the first candidate (after the head) whose orientation differs from the head's to
/// rank 2; the others keep their order.
pub(crate) fn reflected_second(c: &mut Vec<MatchCandidate>) {
    let Some(orientation) = c.first().map(|h| h.orientation) else { return };
    if let Some(pos) = c.iter().skip(1).position(|x| x.orientation != orientation) {
        let other = c.remove(pos + 1);
        c.insert(1, other);
    }
}

/// Linear (descriptor) term of matching sample `i` of A to vertex `v` of B: at the vertex
/// itself where the descriptor is defined at every vertex, else at the sample of B nearest to
/// `v`.
fn vertex_linear(set: &DescriptorSet, sb: &Side, bcost: &dyn Fn(usize, usize) -> f64, mean: f64, i: usize, v: usize) -> f64 {
    match &set.fb_all {
        Some(fb) => {
            let ra: Vec<f64> = (0..set.fa.ncols()).map(|j| set.fa[(i, j)]).collect();
            let rb: Vec<f64> = (0..fb.ncols()).map(|j| fb[(v, j)]).collect();
            set.norm.distance(&ra, &rb) / mean
        }
        None => {
            let y = (0..sb.samples.len()).min_by(|&p, &q| sb.rows[p][v].total_cmp(&sb.rows[q][v])).unwrap_or(0);
            bcost(i, y)
        }
    }
}

/// Geodesic distance rows on B (scaled by `1 / sqrt(area)`, length `V_B`) from the vertices
/// that final costs ask for. Successive candidates and repair rounds share most of their
/// images, so each vertex is marched from once; B's samples reuse their rows. Rows are kept up
/// to `limit` entries in all (then marched afresh each time).
struct RowCache<'s> {
    sb: &'s Side,
    sample_of: HashMap<usize, usize>,
    rows: std::sync::Mutex<HashMap<usize, std::sync::Arc<Vec<f64>>>>,
    limit: usize,
}

impl<'s> RowCache<'s> {
    fn new(sb: &'s Side, limit: usize) -> Self {
        let sample_of = sb.samples.iter().enumerate().map(|(p, &v)| (v, p)).collect();
        RowCache { sb, sample_of, rows: Default::default(), limit }
    }

    /// `d[i][m]`: the scaled geodesic distance on B from `images[i]` to `images[m]`
    /// (`n x n`, from `images[i]`'s row). The cache is locked only to look up and insert rows,
    /// never while marching.
    fn pairwise(&self, fm: &dyn DistanceRows, images: &[usize]) -> Result<Vec<Vec<f64>>> {
        let rows = self.rows(fm, images)?;
        Ok(images.iter().map(|&v| images.iter().map(|&w| rows.get(v)[w]).collect()).collect())
    }

    /// The scaled distance rows on B from each of `vertices` (B's samples and cached rows
    /// reused, the others marched in parallel and cached).
    fn rows(&self, fm: &dyn DistanceRows, vertices: &[usize]) -> Result<Rows<'_>> {
        use std::sync::Arc;
        let mut known: HashMap<usize, Arc<Vec<f64>>> = HashMap::new();
        let mut missing = Vec::new();
        {
            let rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
            for &v in vertices {
                if self.sample_of.contains_key(&v) || known.contains_key(&v) {
                    continue;
                }
                match rows.get(&v) {
                    Some(r) => {
                        known.insert(v, Arc::clone(r));
                    }
                    None => missing.push(v),
                }
            }
        }
        missing.sort_unstable();
        missing.dedup();
        let scale = self.sb.scale;
        let fresh = fm.rows_each(&missing)?;
        {
            let mut rows = self.rows.lock().unwrap_or_else(|e| e.into_inner());
            for (&v, r) in missing.iter().zip(fresh) {
                let r = Arc::new(r.into_iter().map(|d| d * scale).collect::<Vec<f64>>());
                if (rows.len() + 1) * r.len() <= self.limit {
                    rows.insert(v, Arc::clone(&r));
                }
                known.insert(v, r);
            }
        }
        Ok(Rows { cache: self, known })
    }
}

/// Distance rows that [`RowCache::rows`] gathered.
struct Rows<'c> {
    cache: &'c RowCache<'c>,
    known: HashMap<usize, std::sync::Arc<Vec<f64>>>,
}

impl Rows<'_> {
    /// The row of `v` (one of the vertices asked for).
    fn get(&self, v: usize) -> &[f64] {
        match self.cache.sample_of.get(&v) {
            Some(&p) => &self.cache.sb.rows[p],
            None => &self.known[&v],
        }
    }
}

/// `dis` of final matches `images` (vertices of B for A's samples), with exact geodesic
/// distances between the images: `sum_i linear(i, images[i]) + alpha sum_{i != m} |d_A(i, m)
/// - d_B(images[i], images[m])|`. Also returns those distances (`n x n`, scaled as `d_A`).
fn final_cost(cache: &RowCache<'_>, fm: &dyn DistanceRows, sa: &Side, images: &[usize], alpha: f64, linear: &dyn Fn(usize, usize) -> f64) -> Result<(f64, Vec<Vec<f64>>)> {
    let n = images.len();
    let d = cache.pairwise(fm, images)?;
    let mut cost: f64 = (0..n).map(|i| linear(i, images[i])).sum();
    for i in 0..n {
        for m in 0..n {
            if m != i {
                cost += alpha * (sa.dist[i * n + m] - d[i][m]).abs();
            }
        }
    }
    Ok((cost, d))
}

/// Orientation evidence of a sparse correspondence from local triples: for each point, the
/// best-conditioned triple among its 4 nearest matched neighbours, its turning sense on A
/// (against the vertex normal) compared with that of the images on B. Returns the weighted
/// share of triples that agree (0.5 when none is usable).
fn triple_orientation(ma: &Mesh, mb: &Mesh, nra: &[[f64; 3]], nrb: &[[f64; 3]], sa: &Side, pairs: &[(usize, usize)]) -> f64 {
    let nf = pairs.len();
    let orient = |m: &Mesh, n: &[[f64; 3]], x: usize, y: usize, z: usize| {
        let c = cross(sub(m.positions[y], m.positions[x]), sub(m.positions[z], m.positions[x]));
        let e1 = sub(m.positions[y], m.positions[x]);
        let e2 = sub(m.positions[z], m.positions[x]);
        let scale = (dot(e1, e1) * dot(e2, e2)).sqrt() * dot(n[x], n[x]).sqrt();
        if scale > 0.0 { dot(n[x], c) / scale } else { 0.0 }
    };
    let (mut agree, mut total) = (0.0, 0.0);
    for i in 0..nf {
        let mut near: Vec<usize> = (0..nf).filter(|&m| m != i).collect();
        near.sort_by(|&p, &q| sa.dist[i * nf + p].total_cmp(&sa.dist[i * nf + q]));
        near.truncate(4);
        let mut best = (0.0, 0, 0);
        for (u, &j) in near.iter().enumerate() {
            for &k in &near[u + 1..] {
                let o = orient(ma, nra, pairs[i].0, pairs[j].0, pairs[k].0);
                if o.abs() > best.0 {
                    best = (o.abs(), j, k);
                }
            }
        }
        let (_, j, k) = best;
        if j == k {
            continue;
        }
        let oa = orient(ma, nra, pairs[i].0, pairs[j].0, pairs[k].0);
        let ob = orient(mb, nrb, pairs[i].1, pairs[j].1, pairs[k].1);
        let w = oa.abs().min(ob.abs());
        total += w;
        if oa.signum() == ob.signum() {
            agree += w;
        }
    }
    if total > 0.0 { agree / total } else { 0.5 }
}

/// Vertex-level polish of the final level. First each point of A moves to the vertex of B,
/// within the spacing of B's samples around its image, that minimises its share of `dis`
/// (descriptor term where the descriptor is defined at every vertex, plus distances to the
/// other matched points) (their images held at their sample points, whose distance rows to
/// every vertex are known). Then `rounds` more passes use exact distance rows from the current
/// images (one fast march per point, through `cache`: points that did not move reuse their
/// rows). Returns vertices of B.
#[allow(clippy::too_many_arguments)]
fn polish(fm: &dyn DistanceRows, cache: &RowCache<'_>, sa: &Side, sb: &Side, ny: usize, a: &[usize], opts: &MatchOptions, set: &DescriptorSet, mean: f64) -> Result<Vec<usize>> {
    let (nf, rounds) = (opts.fine, opts.polish_rounds);
    // Without a descriptor at every vertex, only the distances count.
    let no_b = |_: usize, _: usize| 0.0;
    let linear = |i: usize, v: usize| if set.fb_all.is_some() { vertex_linear(set, sb, &no_b, mean, i, v) } else { 0.0 };
    let mut spacing = f64::INFINITY;
    for y in 0..ny {
        for z in 0..y {
            spacing = spacing.min(sb.dist[y * ny + z]);
        }
    }
    let step = |rows: &[&[f64]], center: &[usize]| -> Vec<usize> {
        (0..nf)
            .map(|i| {
                let fit = |v: usize| {
                    linear(i, v) + 2.0 * opts.alpha * (0..nf).filter(|&m| m != i).map(|m| (sa.dist[i * nf + m] - rows[m][v]).abs()).sum::<f64>()
                };
                let mut best = (fit(center[i]), center[i]);
                for (v, &d) in rows[i].iter().enumerate() {
                    if d <= spacing {
                        let f = fit(v);
                        if f < best.0 {
                            best = (f, v);
                        }
                    }
                }
                best.1
            })
            .collect()
    };
    let sample_rows: Vec<&[f64]> = a.iter().map(|&y| sb.rows[y].as_slice()).collect();
    let centers: Vec<usize> = a.iter().map(|&y| sb.samples[y]).collect();
    let mut images = step(&sample_rows, &centers);
    for _ in 0..rounds {
        let rows = cache.rows(fm, &images)?;
        let refs: Vec<&[f64]> = images.iter().map(|&v| rows.get(v)).collect();
        let next = step(&refs, &images);
        if next == images {
            break;
        }
        images = next;
    }
    Ok(images)
}

/// Hierarchical refinement from a coarse assignment (indices into B's samples); returns the
/// final cost and the assignment of all `fine` points.
fn refine(sa: &Side, sb: &Side, ny: usize, bcost: &dyn Fn(usize, usize) -> f64, start: Vec<usize>, opts: &MatchOptions) -> (f64, Vec<usize>) {
    let nf = opts.fine;
    let mut a = start;
    let mut n = a.len();
    let mut last_cost: f64;
    loop {
        let next = if n >= nf { nf } else { (2 * n).min(nf) };
        // Images implied for the new points by their nearest matched neighbours.
        for i in n..next {
            let mut near: Vec<usize> = (0..n).collect();
            near.sort_by(|&p, &q| sa.dist[i * nf + p].total_cmp(&sa.dist[i * nf + q]));
            near.truncate(6);
            let best = (0..ny)
                .min_by(|&y, &z| {
                    let f = |y: usize| near.iter().map(|&m| (sa.dist[i * nf + m] - sb.dist[y * ny + a[m]]).abs()).sum::<f64>();
                    f(y).total_cmp(&f(z))
                })
                .unwrap();
            a.push(best);
        }
        // Neighbourhood radius from the sampling density of this level.
        let mut packing = f64::INFINITY;
        for i in 0..next {
            for m in 0..i {
                packing = packing.min(sa.dist[i * nf + m]);
            }
        }
        let radius = 2.0 * packing;
        let cand: Vec<Vec<usize>> = (0..next)
            .map(|i| {
                let c = a[i];
                let mut ys: Vec<usize> = (0..ny).filter(|&y| sb.dist[c * ny + y] <= radius).collect();
                ys.sort_by(|&p, &q| sb.dist[c * ny + p].total_cmp(&sb.dist[c * ny + q]));
                ys.truncate(opts.candidates_per_point.max(1));
                if !ys.contains(&c) {
                    ys.insert(0, c);
                }
                ys
            })
            .collect();
        let qap = Qap {
            n: next,
            ny,
            dx: (0..next * next).map(|k| sa.dist[(k / next) * nf + k % next]).collect(),
            dy: sb.dist.clone(),
            b: (0..next).map(|i| cand[i].iter().map(|&y| bcost(i, y)).collect()).collect(),
            cand,
            alpha: opts.alpha,
            constraint: opts.constraint,
        };
        // A feasible start: for the bijective constraint, resolve collisions by assignment.
        if !qap.feasible(&a) {
            let big = 1e9;
            let mut cost = vec![big; next * ny];
            for i in 0..next {
                for &y in &qap.cand[i] {
                    cost[i * ny + y] = sb.dist[a[i] * ny + y];
                }
            }
            a = super::lap::assign(&cost, next, ny);
        }
        let r = relaxed_refine(&qap, &a, &opts.relaxed);
        a = r.assignment;
        last_cost = *r.history.last().unwrap();
        n = next;
        if n >= nf {
            break;
        }
    }
    (last_cost, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(cost: f64, orientation: Orientation, residual: f64) -> MatchCandidate {
        MatchCandidate { cost, orientation, orientation_agreement: 0.5, spectral_start: false, oriented_start: false, descriptor_residual: Some(residual), dense_refined: false, loose_landmarks: false, repair_rounds: 0, sign_sequence: None, pairs: vec![(cost as usize, 0)] }
    }

    /// Given by cost: a cheap reflection, a cheap preserving half turn with a high residual,
    /// the true map (costlier, low residual), another preserving map.
    fn fixture() -> Vec<MatchCandidate> {
        vec![cand(100.0, Orientation::Reversing, 0.3), cand(110.0, Orientation::Preserving, 0.4), cand(130.0, Orientation::Preserving, 0.28), cand(140.0, Orientation::Preserving, 0.5)]
    }

    #[test]
    fn the_direct_map_goes_first_and_the_reflection_second() {
        let mut c = fixture();
        rank_candidates(&mut c, 0.0, 1.5);
        let costs: Vec<f64> = c.iter().map(|x| x.cost).collect();
        assert_eq!(costs, vec![110.0, 100.0, 130.0, 140.0]);
    }

    #[test]
    fn a_much_lower_residual_within_the_cost_slack_wins() {
        let mut c = fixture();
        rank_candidates(&mut c, 0.8, 1.5);
        let costs: Vec<f64> = c.iter().map(|x| x.cost).collect();
        assert_eq!(costs, vec![130.0, 100.0, 110.0, 140.0]);
        // Outside the cost slack, or not low enough, the cheapest stays first.
        let mut c = fixture();
        rank_candidates(&mut c, 0.8, 1.1);
        assert_eq!(c[0].cost, 110.0);
        let mut c = fixture();
        rank_candidates(&mut c, 0.6, 1.5);
        assert_eq!(c[0].cost, 110.0);
        // Among several qualifying candidates the lowest residual wins, not the cheapest.
        let mut c = fixture();
        c.push(cand(150.0, Orientation::Preserving, 0.2));
        rank_candidates(&mut c, 0.8, 1.5);
        assert_eq!(c[0].cost, 150.0);
    }

    /// A loose-landmark candidate with the lowest residual goes first only while it costs at
    /// most `ratio` times the first of the ranking without it; otherwise that ranking stands
    /// and the loose-landmark candidates follow it.
    #[test]
    fn a_loose_landmark_candidate_goes_first_only_within_its_cost_ratio() {
        let loose = |cost: f64| MatchCandidate { loose_landmarks: true, ..cand(cost, Orientation::Preserving, 0.2) };
        // Without it the true map (130, residual 0.28) would be first.
        for (cost, first) in [(150.0, 150.0), (160.0, 130.0)] {
            let mut c = fixture();
            c.push(loose(cost));
            rank_candidates(&mut c, 0.8, 1.5);
            assert_eq!(c[0].cost, cost, "rank_candidates alone takes the lowest residual");
            loose_first_within(&mut c, 1.2, 0.8, 1.5);
            assert_eq!(c[0].cost, first);
            assert_eq!(c.len(), 5);
            if first != cost {
                let costs: Vec<f64> = c.iter().map(|x| x.cost).collect();
                assert_eq!(costs, vec![130.0, 100.0, 110.0, 140.0, cost]);
            }
        }
        // A head that is not a loose-landmark candidate is left alone.
        let mut c = fixture();
        rank_candidates(&mut c, 0.8, 1.5);
        let before: Vec<f64> = c.iter().map(|x| x.cost).collect();
        loose_first_within(&mut c, 1.2, 0.8, 1.5);
        assert_eq!(c.iter().map(|x| x.cost).collect::<Vec<_>>(), before);
    }

    #[test]
    fn a_partial_flip_is_a_minority_of_at_least_three_samples() {
        // 10 samples: 4 sent near the reflection's images, the rest far from them.
        let d = [0.01, 0.5, 0.02, 0.6, 0.7, 0.03, 0.8, 0.09, 0.4, 0.3];
        assert_eq!(partial_flip(&d, 0.1), Some(vec![true, false, true, false, false, true, false, true, false, false]));
        // Two near samples are not a part (points near the plane of symmetry).
        assert_eq!(partial_flip(&d, 0.025), None);
        // Most samples near the reflection: nothing left to refit from.
        assert_eq!(partial_flip(&d, 0.65), None);
        // Exactly half still counts.
        assert!(partial_flip(&d, 0.35).is_some_and(|m| m.iter().filter(|&&x| x).count() == 5));
    }
}
