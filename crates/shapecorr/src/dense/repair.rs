//! Repair of partial flips in a dense map by metric consistency.
//!
//! ZoomOut converges to maps that are right almost everywhere but send one part to its
//! symmetric twin (a left arm onto the right arm, a front leg onto the other). Such a map
//! keeps the orientation of most faces, so orientation terms do not see it, but it breaks the
//! metric: geodesic distances from points of the swapped part to the rest change. This step
//! finds the samples whose distances disagree (outliers of the metric distortion), takes the
//! consistent ones as landmarks, builds a map by nearest neighbours in the embedding by
//! geodesic distances to those landmarks (global, so it tells the left arm from the right; or,
//! with [`RepairStart::Fit`], fits a functional map with them as landmarks), runs ZoomOut from
//! it and keeps the result when its [`score`] (distortion over orientation agreement squared)
//! is lower and, given a descriptor residual, the result does not both raise it by more than
//! [`RepairOptions::residual_ratio`] and lengthen the seam. Samples in parts that turn over
//! (a local reflection) count as inconsistent too.
//!
//! Cost per round: one fast march per sample on B and one ZoomOut; memory `O(S V)` for `S`
//! samples.
//!
//! Map direction: A to B (`images[i]` is the vertex of B matched to vertex `i` of A).
//! Distances are in units of sqrt(area) of each shape.

use super::local_nn::LocalSearch;
use super::nn::nearest_rows;
use super::{face_orientation, DenseMap, DenseSolver};
use crate::error::Result;
use crate::geodesic::DistanceRows;
use faer::Mat;

/// Options of [`repair`].
#[derive(Clone, Debug)]
pub struct RepairOptions {
    /// Rounds of repair (0: off). A round whose candidate does not lower the score ends it.
    /// The default is 1: a second round changed the mean error of the full benchmarks from
    /// 3.43 to 3.47 (TOSCA_r) and from 2.58 to 2.52 (FAUST_r), both ways on single pairs, for
    /// about 15% more time (see the README).
    pub rounds: usize,
    /// A sample is an outlier when its mean distortion against the consistent samples is above
    /// `outlier_factor` times their median (and above `min_outlier`).
    pub outlier_factor: f64,
    /// Absolute floor of the outlier threshold (units of sqrt(area)).
    pub min_outlier: f64,
    /// Basis size of the functional map of the landmark map, where ZoomOut starts.
    pub k_start: usize,
    /// Samples whose neighbourhood (faces within this geodesic radius, units of sqrt(area))
    /// mostly turns over are inconsistent too (0: orientation not used).
    pub orientation_radius: f64,
    /// How the candidate map is started from the consistent samples.
    pub start: RepairStart,
    /// Anchored second candidate ([`RepairStart::Embedding`] only; 0: off). When the first
    /// candidate keeps the orientation of more than `anchor_trigger` less of the area than the
    /// map it repairs (ZoomOut from the landmark map turned a part over), a second candidate
    /// is made from the same landmark map by a ZoomOut whose steps below `anchor_until`
    /// functions search nearest neighbours in the spectral embedding joined with
    /// `anchor_weight` times the distances to the consistent samples (units of sqrt(area)),
    /// which tell left from right; its later steps are plain ZoomOut
    /// ([`DenseSolver::anchored_dense_map`]). The candidate with the lower [`score`] is the
    /// round's candidate. Off by default: on the full benchmarks with weight 30 it mended three
    /// pairs and broke four (TOSCA_r 3.15 -> 3.20, FAUST_r 2.59 -> 2.98; see the README).
    pub anchor_weight: f64,
    /// Basis size below which the anchored candidate's ZoomOut steps use the landmark
    /// distances.
    pub anchor_until: usize,
    /// The anchored candidate is made when the first one's orientation agreement is more than
    /// this below the repaired map's.
    pub anchor_trigger: f64,
    /// A candidate that scores lower replaces the map only when its descriptor residual (the
    /// residual function given to [`repair`]) is at most this times the map's (`inf`, or no
    /// residual function: not tested), or (with `residual_seam`) its seam
    /// ([`super::seam::seam_length`]) is no longer than the map's. Default 1.25: on the full
    /// benchmarks it mended the maps onto FAUST_r's arms-raised shape, whose repair candidates
    /// tore the shoulders while lowering the sample distortion (FAUST_r 2.13 -> 2.01, TOSCA_r
    /// 2.90 -> 2.90; see the README).
    pub residual_ratio: f64,
    /// See `residual_ratio`: a candidate is rejected by its residual only when it also
    /// lengthens the seam (it tore the map rather than mending a part sent to its twin, which
    /// shortens the seam but may raise the residual, which is blind to left and right).
    pub residual_seam: bool,
}

/// The start of a repair round's candidate (see [`RepairOptions::start`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RepairStart {
    /// Nearest neighbours in the embedding by geodesic distances to the consistent samples
    /// and their images, then ZoomOut from `k_start` functions.
    #[default]
    Embedding,
    /// The functional map fitted with the consistent samples and their images as landmarks
    /// (as a sparse candidate's start: [`DenseSolver::fit`]), a quick ZoomOut to 50 functions
    /// in steps of 5, then ZoomOut to the full basis (`k_start` is not used).
    Fit,
}

impl Default for RepairOptions {
    fn default() -> Self {
        RepairOptions {
            rounds: 1,
            outlier_factor: 2.0,
            min_outlier: 0.01,
            k_start: 20,
            orientation_radius: 0.08,
            start: RepairStart::Embedding,
            anchor_weight: 0.0,
            anchor_until: 50,
            anchor_trigger: 0.1,
            residual_ratio: 1.25,
            residual_seam: true,
        }
    }
}

/// One round of [`repair`].
#[derive(Clone, Debug)]
pub struct RepairRound {
    /// Samples found inconsistent.
    pub outliers: usize,
    /// Of which found inconsistent by their orientation.
    pub turned: usize,
    /// Mean distortion of the map before and of the candidate.
    pub distortion_before: f64,
    pub distortion_after: f64,
    /// Orientation agreement (see [`super::orientation_agreement`]) before and after.
    pub orientation_before: f64,
    pub orientation_after: f64,
    /// Descriptor residual of the map before and of the candidate, when tested (see
    /// [`RepairOptions::residual_ratio`]).
    pub residual_before: Option<f64>,
    pub residual_after: Option<f64>,
    /// Seam length of the map before and of the candidate, when measured (a residual test
    /// failed with [`RepairOptions::residual_seam`]).
    pub seam_before: Option<f64>,
    pub seam_after: Option<f64>,
    /// Whether the candidate replaced the map.
    pub accepted: bool,
    /// Whether the anchored second candidate was made (see [`RepairOptions::anchor_weight`]),
    /// and whether it was the round's candidate.
    pub anchored: Option<bool>,
}

/// Samples of A and their distances, computed once for all rounds.
pub struct SampleMetric {
    pub samples: Vec<usize>,
    /// `rows[s][v]`: distance on A from sample `s` to vertex `v`, over sqrt(area of A).
    pub rows: Vec<Vec<f64>>,
}

impl SampleMetric {
    pub fn new(fm_a: &dyn DistanceRows, area_a: f64, samples: Vec<usize>) -> Result<SampleMetric> {
        let s = 1.0 / area_a.sqrt();
        let rows = fm_a.rows_each(&samples)?.into_iter().map(|r| r.into_iter().map(|d| d * s).collect()).collect();
        Ok(SampleMetric { samples, rows })
    }

    /// Distances on B (over sqrt(area of B)) from the images of the samples, and the matrix
    /// `D[i][j] = |d_A(s_i, s_j) - d_B(T s_i, T s_j)|` (symmetrised; unreachable pairs 0).
    pub fn distortion(&self, fm_b: &dyn DistanceRows, area_b: f64, images: &[usize]) -> Result<(Vec<Vec<f64>>, Vec<Vec<f64>>)> {
        let s = 1.0 / area_b.sqrt();
        let img: Vec<usize> = self.samples.iter().map(|&v| images[v]).collect();
        let rows_b: Vec<Vec<f64>> = fm_b.rows_each(&img)?.into_iter().map(|r| r.into_iter().map(|d| d * s).collect()).collect();
        let n = self.samples.len();
        let mut d = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..n {
                if i != j {
                    let (x, y) = (0.5 * (self.rows[i][self.samples[j]] + self.rows[j][self.samples[i]]), 0.5 * (rows_b[i][img[j]] + rows_b[j][img[i]]));
                    if x.is_finite() && y.is_finite() {
                        d[i][j] = (x - y).abs();
                    }
                }
            }
        }
        Ok((rows_b, d))
    }
}

/// The quality score of a map (lower is better): its mean sample distortion over its
/// orientation agreement squared.
pub fn score(distortion: f64, orientation_agreement: f64) -> f64 {
    oriented_distortion(distortion, orientation_agreement, 2)
}

/// Mean sample distortion over orientation agreement (floored at 1e-3) to `power`: [`score`]
/// with power 2, and the final score's first terms in [`crate::correspond`].
pub fn oriented_distortion(distortion: f64, orientation_agreement: f64, power: i32) -> f64 {
    distortion / orientation_agreement.max(1e-3).powi(power)
}

/// Mean of `d[i][j]` over `i != j` (0 below two samples).
pub(crate) fn mean_distortion(d: &[Vec<f64>]) -> f64 {
    let n = d.len();
    if n < 2 {
        return 0.0;
    }
    d.iter().flatten().sum::<f64>() / (n * (n - 1)) as f64
}

/// Consistent samples: repeatedly drop the sample whose mean distortion against the kept ones
/// is largest while it is above the threshold (`factor` times the kept ones' median, at least
/// `floor`), keeping at least half.
pub fn consistent_samples(d: &[Vec<f64>], factor: f64, floor: f64) -> Vec<bool> {
    let n = d.len();
    let mut keep = vec![true; n];
    let mut kept = n;
    while kept > n / 2 + 1 {
        let score = |i: usize, keep: &[bool]| (0..n).filter(|&j| j != i && keep[j]).map(|j| d[i][j]).sum::<f64>() / (kept - 1) as f64;
        let mut scores: Vec<(f64, usize)> = (0..n).filter(|&i| keep[i]).map(|i| (score(i, &keep), i)).collect();
        scores.sort_by(|a, b| a.0.total_cmp(&b.0));
        let median = scores[scores.len() / 2].0;
        let (worst, wi) = *scores.last().unwrap();
        if worst <= (factor * median).max(floor) {
            break;
        }
        keep[wi] = false;
        kept -= 1;
    }
    keep
}

/// For each sample, the area-weighted share of the faces of A within `radius` of it (by their
/// first vertex) whose image keeps its orientation (0.5 where none can be told).
pub fn local_orientation(a: &crate::mesh::Mesh, b: &crate::mesh::Mesh, metric: &SampleMetric, images: &[usize], radius: f64) -> Vec<f64> {
    let fo = face_orientation(a, b, images);
    let area: Vec<f64> = (0..a.faces.len()).map(|f| a.face_area(f)).collect();
    metric
        .rows
        .iter()
        .map(|row| {
            let (mut agree, mut total) = (0.0, 0.0);
            for (f, t) in a.faces.iter().enumerate() {
                if let (Some(o), true) = (fo[f], row[t[0]] < radius) {
                    total += area[f];
                    if o {
                        agree += area[f];
                    }
                }
            }
            if total > 0.0 { agree / total } else { 0.5 }
        })
        .collect()
}

/// The map by nearest neighbours in the embedding by distances to landmarks: vertex `v` of A
/// as `(d_A(v, a_l))_l`, vertex `w` of B as `(d_B(w, b_l))_l` (both over sqrt(area)); with
/// `local`, by its neighbourhood search (see [`super::local_nn`]).
pub fn landmark_distance_map(rows_a: &[&[f64]], rows_b: &[&[f64]], local: Option<&LocalSearch>) -> Vec<usize> {
    let l = rows_a.len();
    let (na, nb) = (rows_a.first().map_or(0, |r| r.len()), rows_b.first().map_or(0, |r| r.len()));
    let fin = |x: f64| if x.is_finite() { x } else { 10.0 };
    let ea = Mat::from_fn(na, l, |v, c| fin(rows_a[c][v]));
    let eb = Mat::from_fn(nb, l, |w, c| fin(rows_b[c][w]));
    match local {
        Some(l) => l.nearest_rows(eb.as_ref(), ea.as_ref()),
        None => nearest_rows(eb.as_ref(), ea.as_ref()),
    }
}

/// Repairs `dense` (A to B) in up to `opts.rounds` rounds (see the module docs); returns the
/// map kept, what each round did and the kept map's mean distortion at the samples.
/// `residual` gives a map's descriptor residual (`images[v]`: the vertex of B for vertex `v`
/// of A; lower is better), for [`RepairOptions::residual_ratio`]; None: not tested.
pub fn repair(
    solver: &DenseSolver<'_>,
    fm_b: &dyn DistanceRows,
    area_b: f64,
    metric: &SampleMetric,
    mut dense: DenseMap,
    opts: &RepairOptions,
    residual: Option<&dyn Fn(&[usize]) -> f64>,
) -> Result<(DenseMap, Vec<RepairRound>, f64)> {
    let mut report = Vec::new();
    let (am, bm) = (solver.a.mesh, solver.b.mesh);
    let (mut rows_b, mut d) = metric.distortion(fm_b, area_b, &dense.map.images)?;
    let mut current = mean_distortion(&d);
    for _ in 0..opts.rounds {
        let mut keep = consistent_samples(&d, opts.outlier_factor, opts.min_outlier);
        let mut turned = 0;
        if opts.orientation_radius > 0.0 {
            let local = local_orientation(am, bm, metric, &dense.map.images, opts.orientation_radius);
            let k2: Vec<bool> = keep.iter().zip(&local).map(|(k, o)| *k && *o >= 0.5).collect();
            // Turned samples are dropped unless too few would be left to place the rest.
            if k2.iter().filter(|k| **k).count() * 4 >= keep.len() {
                turned = keep.iter().zip(&k2).filter(|(a, b)| **a && !**b).count();
                keep = k2;
            }
        }
        let outliers = keep.iter().filter(|k| !**k).count();
        let before = mean_distortion(&d);
        let o_before = dense.orientation_agreement;
        if outliers == 0 {
            report.push(RepairRound { outliers, turned, distortion_before: before, distortion_after: before, orientation_before: o_before, orientation_after: o_before, residual_before: None, residual_after: None, seam_before: None, seam_after: None, accepted: false, anchored: None });
            break;
        }
        let ra: Vec<&[f64]> = (0..keep.len()).filter(|&i| keep[i]).map(|i| metric.rows[i].as_slice()).collect();
        let rb: Vec<&[f64]> = (0..keep.len()).filter(|&i| keep[i]).map(|i| rows_b[i].as_slice()).collect();
        let (mut cand, landmark_map) = match opts.start {
            RepairStart::Embedding => {
                let t1 = landmark_distance_map(&ra, &rb, solver.local_search());
                (solver.dense_map_from_pointwise(&t1, opts.k_start), Some(t1))
            }
            RepairStart::Fit => {
                let landmarks: Vec<(usize, usize)> = (0..keep.len()).filter(|&i| keep[i]).map(|i| (metric.samples[i], dense.map.images[metric.samples[i]])).collect();
                let c0 = solver.fit(&landmarks)?;
                let z = solver.zoomout(&c0, &solver.quick_zoomout());
                (solver.dense_map_from(z.c_ba), None)
            }
        };
        let (mut rows_b2, mut d2) = metric.distortion(fm_b, area_b, &cand.map.images)?;
        let mut anchored = None;
        if let Some(t1) = landmark_map.filter(|_| opts.anchor_weight > 0.0 && cand.orientation_agreement < o_before - opts.anchor_trigger) {
            let alt = solver.anchored_dense_map(&t1, opts.k_start, &ra, &rb, opts.anchor_weight, opts.anchor_until);
            let (rows_b3, d3) = metric.distortion(fm_b, area_b, &alt.map.images)?;
            let better = score(mean_distortion(&d3), alt.orientation_agreement) < score(mean_distortion(&d2), cand.orientation_agreement);
            anchored = Some(better);
            if better {
                (cand, rows_b2, d2) = (alt, rows_b3, d3);
            }
        }
        let after = mean_distortion(&d2);
        let o_after = cand.orientation_agreement;
        // Better: less distortion over orientation agreement squared (a part turned over, or a
        // whole reflection, pays for it).
        let mut accepted = score(after, o_after) < score(before, o_before);
        // ... and does not raise the descriptor residual much: a candidate that tears a part
        // off (a stretched region of B matched by a jump) can lower the sample distortion.
        let (mut r_before, mut r_after, mut s_before, mut s_after) = (None, None, None, None);
        if let Some(res) = residual.filter(|_| accepted && opts.residual_ratio.is_finite()) {
            let (rb, ra) = (res(&dense.map.images), res(&cand.map.images));
            accepted = !(ra > opts.residual_ratio * rb);
            (r_before, r_after) = (Some(rb), Some(ra));
            if !accepted && opts.residual_seam {
                let seam = |m: &[usize]| super::seam::seam_length(am, bm, m, super::seam::SEAM_STRETCH);
                let (sb, sa) = (seam(&dense.map.images), seam(&cand.map.images));
                accepted = sa <= sb;
                (s_before, s_after) = (Some(sb), Some(sa));
            }
        }
        report.push(RepairRound { outliers, turned, distortion_before: before, distortion_after: after, orientation_before: o_before, orientation_after: o_after, residual_before: r_before, residual_after: r_after, seam_before: s_before, seam_after: s_after, accepted, anchored });
        if !accepted {
            break;
        }
        dense = cand;
        rows_b = rows_b2;
        d = d2;
        current = after;
    }
    Ok((dense, report, current))
}

impl DenseSolver<'_> {
    /// ZoomOut (if enabled) from the pointwise map `images` (A to B), through its functional
    /// map in `k0` functions.
    pub fn dense_map_from_pointwise(&self, images: &[usize], k0: usize) -> DenseMap {
        let k0 = k0.clamp(1, self.pa.ncols().min(self.pb.ncols()));
        let c0 = super::zoomout::fmap_from_pointwise(self.pa.as_ref(), &self.ma, self.pb.as_ref(), images, k0, k0);
        self.dense_map_from(c0)
    }

    /// ZoomOut from the pointwise map `images` (A to B, through its functional map in `k0`
    /// functions) whose intermediate maps below `k_until` functions search nearest neighbours
    /// in the spectral embedding joined with `weight` times the distances to `L` landmarks:
    /// vertex `v` of A as `(phi_A[v, :k], weight * rows_a[l][v])`, vertex `w` of B as
    /// `(phi_B[w, :k] C^T, weight * rows_b[l][w])` (`rows_*`: `L` rows of length `nA` / `nB`,
    /// units of sqrt(area), unreachable as 10; see [`super::zoomout::Anchors`]). Otherwise it
    /// is the solver's ZoomOut (subsample, transport, the final map of every vertex); with
    /// `weight` 0 it is [`DenseSolver::dense_map_from_pointwise`] (without transport: the same
    /// map), and without ZoomOut in the solver's options the pointwise map of `images`'
    /// functional map.
    pub fn anchored_dense_map(&self, images: &[usize], k0: usize, rows_a: &[&[f64]], rows_b: &[&[f64]], weight: f64, k_until: usize) -> DenseMap {
        let k0 = k0.clamp(1, self.pa.ncols().min(self.pb.ncols()));
        let c0 = super::zoomout::fmap_from_pointwise(self.pa.as_ref(), &self.ma, self.pb.as_ref(), images, k0, k0);
        let fin = |x: f64| if x.is_finite() { x } else { 10.0 };
        let ea = Mat::from_fn(self.pa.nrows(), rows_a.len(), |v, l| weight * fin(rows_a[l][v]));
        let eb = Mat::from_fn(self.pb.nrows(), rows_b.len(), |w, l| weight * fin(rows_b[l][w]));
        let anchors = super::zoomout::Anchors { a: ea.as_ref(), b: eb.as_ref(), until: k_until };
        self.dense_map_from_zoomout(c0, self.opts.zoomout.as_ref(), Some(anchors))
    }
}
