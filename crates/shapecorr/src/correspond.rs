//! The whole correspondence pipeline: sparse matching (Dubrovina & Kimmel) on a small basis;
//! quick dense maps (functional map + short ZoomOut) from no landmarks and from each ranked
//! sparse candidate, screened; ZoomOut to the full basis from the chosen start; then the
//! metric-consistency repair of [`crate::dense::repair`].
//!
//! Map direction: A to B throughout (see [`crate::dense`]).

use crate::dense::repair::{mean_distortion, oriented_distortion, repair, RepairOptions, RepairRound, SampleMetric};
use crate::dense::arap::ArapOptions;
use crate::dense::snap::SnapOptions;
use crate::dense::transport::TransportOptions;
use crate::dense::{orientation_agreement, DenseMap, DenseOptions, DenseShape, DenseSolver, VertexMap, ZoomOutOptions};
use crate::sampling::{farthest_point_sampling, FpsOptions};
use crate::error::{Error, Result};
use crate::geodesic::{CachedRows, DistanceRows, FastMarching};
use crate::laplacian::{LaplaceBeltrami, MassKind};
use crate::matching::pipeline::reflected_second;
use crate::matching::{match_shapes, MatchCandidate, MatchOptions, MatchResult, MatchShape, Orientation};
use crate::mesh::Mesh;
use crate::spectral::{smallest_eigenpairs, EigenInfo, EigenOptions, Eigenpairs};
use faer::Mat;
use std::time::Instant;

/// A shape prepared once for any number of matches: operator, eigenpairs and fast marching.
pub struct Prepared {
    pub mesh: Mesh,
    pub lb: LaplaceBeltrami,
    /// The `k` smallest eigenpairs (`V x k` vectors, M-orthonormal).
    pub pairs: Eigenpairs,
    pub eigen_info: EigenInfo,
    pub fm: FastMarching,
    pub seconds: f64,
}

impl Prepared {
    /// Builds the Laplace-Beltrami operator (cotangent stiffness, mixed Voronoi mass), its `k`
    /// smallest eigenpairs and the fast-marching set-up.
    pub fn new(mesh: Mesh, k: usize) -> Result<Prepared> {
        let t = Instant::now();
        let lb = LaplaceBeltrami::new(&mesh, MassKind::Voronoi)?;
        let (pairs, eigen_info) = smallest_eigenpairs(&lb, k, &EigenOptions::default())?;
        let fm = FastMarching::new(&mesh);
        Ok(Prepared { mesh, lb, pairs, eigen_info, fm, seconds: t.elapsed().as_secs_f64() })
    }

    /// Area (sum of the lumped mass).
    pub fn area(&self) -> f64 {
        self.lb.mass.iter().sum()
    }
}

/// Options of [`correspond`].
#[derive(Clone, Debug)]
pub struct CorrespondOptions {
    /// The sparse stage. By default [`MatchOptions::default`] without the second look: with
    /// the dense stage it keeps the seed's candidates (metric polish), where the look does not
    /// apply, and `spectral_sparse` was measured without it.
    pub sparse: MatchOptions,
    /// Eigenpairs the sparse stage uses (its descriptors); the dense stage uses those of its
    /// fit and final ZoomOut (see [`CorrespondOptions::extension`] for the rest).
    pub k_sparse: usize,
    /// The dense stage (None: sparse matching only).
    pub dense: Option<DenseOptions>,
    /// Sparse candidates screened by the dense stage (at least `sparse.candidates`).
    pub screen_candidates: usize,
    /// Samples of A for the screening's metric distortion.
    pub screen_samples: usize,
    /// Which start the dense map grows from.
    pub start: Start,
    /// With [`Start::Auto`]: a start with landmarks replaces the landmark-free one only when
    /// its distortion is below this share of the landmark-free map's (0: always the
    /// landmark-free start when it keeps the orientation; large: the rank rule alone).
    pub landmark_ratio: f64,
    /// Repair of partial flips after the dense map (None: off).
    pub repair: Option<RepairOptions>,
    /// Samples of A (farthest points) for the repair's metric consistency and the final choice.
    pub repair_samples: usize,
    /// Further repair rounds for the kept map alone, after the final choice and before the
    /// transport polish, when its last round was accepted (its repair may not be done yet):
    /// the rounds [`RepairOptions::rounds`] would add there, without their cost on every
    /// finished start (0: none). The scores that chose the kept map, and its entry in
    /// [`Correspondence::finals`], are those before these rounds; [`Correspondence::repair`]
    /// lists them after the first rounds.
    pub kept_repair_rounds: usize,
    /// Screened starts taken to the full dense map (with repair); the one with the least
    /// distortion at the samples, over its orientation agreement squared, is kept.
    pub final_candidates: usize,
    /// When a start with landmarks is chosen, also take the landmark-free start to the full map
    /// and keep the better score.
    pub free_final: bool,
    /// How the first start is chosen among the screened ones (see [`StartChoice`]).
    pub choice: StartChoice,
    /// The final maps are compared by mean sample distortion over orientation agreement to
    /// this power, times the WKS residual to [`CorrespondOptions::final_residual_power`] and
    /// the seam to [`CorrespondOptions::final_seam_power`] (lowest wins).
    pub final_orientation_power: i32,
    /// Power of the descriptor residual (see [`FinalMap::descriptor_residual`]) in the final
    /// score (0: not used).
    pub final_residual_power: f64,
    /// The final score is also multiplied by the map's seam length (see [`FinalMap::seam`]),
    /// floored at `final_seam_floor`, to this power (0: not used).
    pub final_seam_power: f64,
    /// See [`CorrespondOptions::final_seam_power`] (units of sqrt(area of A)).
    pub final_seam_floor: f64,
    /// When the kept final map's orientation agreement is below this, up to `retry_starts`
    /// more screened starts (those that pass `retry_screen_ratio`) are finished too (0:
    /// never); one replaces the kept map when its orientation agreement is above the kept
    /// one's by more than `retry_margin`, its WKS residual is at most `retry_residual_ratio`
    /// times the kept one's and its score is lower.
    pub retry_orientation: f64,
    /// See [`CorrespondOptions::retry_orientation`] (a share of the area, like the agreement).
    pub retry_margin: f64,
    /// The retry also runs when the kept map's seam (see [`FinalMap::seam`]) is longer than
    /// this (`f64::INFINITY`: never for its seam).
    pub retry_seam: f64,
    /// The retry also runs when the kept map's repair rejected a candidate whose orientation
    /// agreement had fallen by more than this below the map's (the repair found a part it
    /// could not mend: its ZoomOut turned it over); `f64::INFINITY`: never for that.
    pub retry_turned: f64,
    /// A retried map replaces the kept one only when its WKS residual is at most this times
    /// the kept map's (1: not higher).
    pub retry_residual_ratio: f64,
    /// The most starts the retry finishes, in parallel: of the distinct screened starts not
    /// finished yet, those with the lowest screened score (distortion at the screening samples
    /// over orientation agreement to `final_orientation_power`). 0: all of them.
    pub retry_starts: usize,
    /// A further start is finished only when its screened score is below this times the
    /// screened score of the kept map's start (`f64::INFINITY`: no such test). A start whose
    /// quick map was more distorted or less direct than the kept one's seldom ends better.
    pub retry_screen_ratio: f64,
    /// Residual retry: when the kept map's WKS residual (see [`FinalMap::descriptor_residual`])
    /// is above this times the lowest residual of the maps finished so far, up to
    /// `residual_gap_starts` more distinct screened starts (loose starts that keep the
    /// orientation among them; none that landed where another finished or chosen start did)
    /// are finished, in parallel, by their screened score; one replaces the kept map when both
    /// its residual and its score are lower (`f64::INFINITY`: never). Runs after the retry of
    /// partial flips ([`CorrespondOptions::retry_orientation`]) and before the last resort for
    /// torn maps ([`CorrespondOptions::finish_all_seam`]).
    pub residual_gap: f64,
    /// See [`CorrespondOptions::residual_gap`] (0: all of them).
    pub residual_gap_starts: usize,
    /// Last resort for a torn map: when the map kept after the retry has a seam (see
    /// [`FinalMap::seam`]) longer than this and an orientation agreement below
    /// `finish_all_orientation`, every distinct screened start not finished yet (among those
    /// the runners-up are drawn from) is finished too, in parallel; of those that score below
    /// `finish_all_slack` times the kept map's score, the one with the shortest seam replaces
    /// it (`f64::INFINITY`: never).
    /// A limb sent to its twin by a translation (a left leg onto the right one, front onto
    /// front) keeps the orientation and the geodesics about as well as the right map, but its
    /// map tears where the limb joins the body; the right map is often among the screened
    /// starts. Default [`FINISH_ALL_SEAM`] (`shapecorr match --sparse` uses
    /// [`SPARSE_FINISH_ALL_SEAM`]).
    pub finish_all_seam: f64,
    /// See [`CorrespondOptions::finish_all_seam`] (a share of the area, like the agreement).
    /// Default [`FINISH_ALL_ORIENTATION`]: without it, on FAUST_r, maps with the upper body
    /// turned half round (which keep more than 0.92 of the orientation there) replaced right
    /// maps whose seams were long.
    pub finish_all_orientation: f64,
    /// See [`CorrespondOptions::finish_all_seam`] (1: only maps that score lower). Default
    /// [`FINISH_ALL_SLACK`], 1.05: near ties go to the less torn map (michael16 -> michael8:
    /// its right map, seam 0.055 against 0.61, scored 1.04 times the kept one; see the README).
    pub finish_all_slack: f64,
    /// See [`CorrespondOptions::finish_all_seam`]: at most this many of the starts not
    /// finished yet, the lowest by their screened score (0: all of them). Default
    /// [`FINISH_ALL_STARTS`].
    pub finish_all_starts: usize,
    /// See [`CorrespondOptions::finish_all_seam`]: the last resort keeps the least torn of
    /// every finished map that scores below `finish_all_slack` times the kept map's score: the
    /// kept map itself (so a replacing map is always less torn), the new maps, and the maps
    /// finished before whose WKS residual is at most `retry_residual_ratio` times the kept
    /// one's. Otherwise the least torn of the new maps that score so replaces the kept one,
    /// however torn. Default [`FINISH_ALL_EARLIER`].
    pub finish_all_earlier: bool,
    /// Let the sparse stage use its spectral start, spectral polish, repair and residual
    /// ranking (`sparse` as given); otherwise its candidates are the seed's (metric polish).
    pub spectral_sparse: bool,
    /// Put the kept dense map, sampled at the repair samples, first among the sparse
    /// candidates (see [`MatchCandidate::dense_refined`]): the sparse output then has the
    /// dense stage's accuracy. Off: the sparse candidates are the sparse stage's alone.
    pub refined_sparse: bool,
    /// The last step: ZoomOut again from the kept map with entropic-transport pointwise maps
    /// (see [`PolishOptions`]); None: off.
    pub polish: Option<PolishOptions>,
    /// After the reverse check, ZoomOut on to a larger basis ([`ExtensionOptions`]); None
    /// (the default): off. It needs the final ZoomOut ([`DenseOptions::zoomout`]).
    pub extension: Option<ExtensionOptions>,
    /// The very last step: the kept map refined by local rigid snapping in space
    /// ([`crate::dense::snap`]: each vertex's patch of A placed rigidly onto its images, the
    /// vertex moved to the vertex of B near its image that best fits that placement, in
    /// position and normal), after the reverse check and the
    /// extension, which compare and grow the maps without it. The dense map's functional maps
    /// are then refitted to the snapped map (the M-weighted projection onto the solver's
    /// bases; kept as they are after the extension, whose bases are larger). None: off.
    /// Default: [`SnapOptions::default`].
    pub snap: Option<SnapOptions>,
    /// Re-projections after the snap (with [`CorrespondOptions::snap`] only): each takes the
    /// snapped map's functional map in the solver's bases (the M-weighted projection, `k x k`
    /// with `k` the smaller basis, 100 by default), its pointwise map (nearest neighbours in
    /// the spectral embedding, as ZoomOut's) and snaps that again with the same options. The
    /// spectral map undoes part of the snap's drift along the surface (the snap moves even the
    /// ground truth's own map; see the README's "Dense map", step 12), and the second snap
    /// restores the local fit. 0: the snap alone. Default [`SNAP_REPROJECTIONS`].
    pub snap_reprojections: usize,
    /// Before each snap (the first and the one after each re-projection): an
    /// as-rigid-as-possible deformation of A onto its images, each image then sought near
    /// its deformed vertex ([`crate::dense::arap::arap`]; the README's "Dense map", step 11a).
    /// None: off. Default: [`ArapOptions::default`].
    pub arap: Option<ArapOptions>,
    /// Loose starts: the `loose_starts` cheapest sparse candidates labelled reversing are also
    /// screened with their matches as landmarks only through heat kernel maps at
    /// `loose_time` (units of area; the fit's orientation term then decides front from back).
    /// A front/back flip of a body (chest onto back) is labelled reversing; with loose
    /// landmarks its fit becomes the direct map. Loose starts take no part in the choice of
    /// the first start: the one with the lowest screened score (distortion over orientation
    /// agreement to `final_orientation_power`) among those that keep the orientation is
    /// taken to the full map beside the chosen start (see `loose_screen_ratio`). 0: none.
    pub loose_starts: usize,
    /// See [`CorrespondOptions::loose_starts`].
    pub loose_time: f64,
    /// The best loose start is finished only when its screened score is below this times the
    /// chosen start's (`f64::INFINITY`: always); its map is kept only when it also scores
    /// lower than the maps finished before it and its WKS residual is at most
    /// `retry_residual_ratio` times theirs.
    pub loose_screen_ratio: f64,
    /// Reverse check: when the kept map's WKS residual (after the transport polish) is above
    /// this, the whole pipeline also matches B to A, and that map, inverted (each vertex of A
    /// takes the vertex of B whose image is nearest in A's first [`REVERSE_BASIS`]
    /// eigenfunctions), replaces the kept map when its WKS residual (A to B) is lower and its
    /// orientation agreement at most 0.1 lower. `f64::INFINITY`: off. Skipped for meshes whose
    /// vertex counts multiply to more than the dense stage's `exact_nn_max`. Default
    /// [`REVERSE_RESIDUAL`], 0.5: it runs on 8 of the benchmarks' 474 pairs and mended 7 of
    /// them (maps onto FAUST_r's arms-raised shape, cats and dogs); lower thresholds run it on
    /// many more TOSCA_r pairs for no gain there (see the README). The sparse candidates stay
    /// those of A to B; the refined candidate is taken from the kept map.
    pub reverse_residual: f64,
    /// Reverse check for torn maps: when the kept map's seam ([`crate::dense::seam::seam_length`],
    /// after the transport polish) is longer than this, B is matched to A too, and the inverted
    /// map replaces the kept one when its final score (the score of [`CorrespondOptions::final_orientation_power`]:
    /// distortion at the repair samples, orientation agreement, WKS residual and seam, all A to
    /// B) is lower and its seam is no longer than the kept map's (the check ran because that
    /// map was torn). `f64::INFINITY`: off. Either trigger runs the check once; the inverted
    /// map is taken when the rule of its trigger accepts it. Default [`REVERSE_SEAM`], 0.5: on
    /// the full benchmarks it ran on 31 of the 284 TOSCA_r pairs and 26 of the 190 FAUST_r
    /// pairs and lowered the means by 0.064 and 0.037 (TOSCA_r pairs above 5: 17 -> 14), as
    /// replayed on runs that matched every pair with a seam above 0.3 both ways (see the
    /// README). The seam condition came later: on the pipeline with the snap it refuses 2 of
    /// the 16 TOSCA_r maps the score alone took (cat3 -> cat4 6.00 -> 3.04, dog2 -> dog7
    /// 2.15 -> 2.21) and none on FAUST_r.
    pub reverse_seam: f64,
    /// How the stages' geodesic distance rows are computed ([`DistanceRowsMethod`]; farthest
    /// point sampling always marches). Default: the heat method with [`HEAT_TIME_FACTOR`],
    /// which with the residual retry ([`CorrespondOptions::residual_gap`]) measured better and
    /// faster than fast marching for the whole pipeline; with `dense: None` (the sparse stage
    /// alone) fast marching measured more accurate, and the CLI's `--sparse` uses it.
    pub rows: DistanceRowsMethod,
    /// Matches given by the caller, `(vertex of A, vertex of B)`, 0-based, A to B: when set,
    /// the sparse stage does not run and the dense map starts from these matches alone, as
    /// with [`Start::Sparse`] (`start` is then not read; no landmark-free start is screened).
    /// The rest of the pipeline is unchanged: the repair may drop matches that disagree with
    /// the others, and the reverse check, when it runs, starts B to A from the same matches
    /// swapped. The single sparse candidate reported has cost 0 and the orientation
    /// "preserving" (with `dense: None` it is the whole result). Checked: at least one match,
    /// each vertex in range ([`Error::InvalidArgument`] otherwise). None (the default): the
    /// sparse stage finds the starts.
    pub landmarks: Option<Vec<(usize, usize)>>,
}

/// What the reverse check did ([`CorrespondOptions::reverse_residual`],
/// [`CorrespondOptions::reverse_seam`]).
#[derive(Clone, Debug)]
pub struct ReverseReport {
    /// WKS residual (A to B, see [`WksResidual`]) of the kept map and of the inverted map.
    pub residual_kept: f64,
    pub residual_reversed: f64,
    /// Orientation agreement of the kept map and of the inverted map.
    pub orientation_kept: f64,
    pub orientation_reversed: f64,
    /// Mean geodesic distortion at the repair's samples (units of sqrt(area)) of the kept map
    /// and of the inverted map.
    pub distortion_kept: f64,
    pub distortion_reversed: f64,
    /// Seam ([`crate::dense::seam::seam_length`]) of the kept map and of the inverted map.
    pub seam_kept: f64,
    pub seam_reversed: f64,
    /// Which triggers ran the check: the kept map's residual, its seam.
    pub by_residual: bool,
    pub by_seam: bool,
    /// Final scores (see [`CorrespondOptions::reverse_seam`]) of the kept map and of the
    /// inverted map.
    pub score_kept: f64,
    pub score_reversed: f64,
    /// Whether the inverted map replaced the kept one.
    pub accepted: bool,
    /// The inverted map (A to B), for diagnostics and benchmarks.
    pub map: VertexMap,
    /// Time of the reverse match and the inversion.
    pub seconds: f64,
}

/// Eigenfunctions of A in which [`CorrespondOptions::reverse_residual`]'s inversion finds each
/// vertex's nearest image.
pub const REVERSE_BASIS: usize = 30;
/// How much lower than the kept map's the inverted map's orientation agreement may be (as the
/// transport polish's [`PolishOptions::max_orientation_drop`]).
pub const REVERSE_ORIENTATION_DROP: f64 = 0.1;

/// The transport polish of the kept dense map ([`CorrespondOptions::polish`]): its functional
/// map cut to the first `from` functions (on each side) is taken again through ZoomOut to the
/// full basis (`step` functions more per iteration; both ways when `bidirectional`), with
/// pointwise maps by entropic transport ([`crate::dense::transport`]) instead of nearest
/// neighbours. The polished map replaces the kept one unless its mean distortion at
/// the repair samples exceeds `max_distortion_ratio` times the kept map's, or its orientation
/// agreement is more than `max_orientation_drop` below it (a part turned over or sent to its
/// twin). The rest of the pipeline (screening, repair, final choice) keeps nearest
/// neighbours, whose maps it was measured with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolishOptions {
    pub from: usize,
    /// Functions added per iteration (0: the final ZoomOut's step); 10 by default.
    pub step: usize,
    /// ZoomOut both ways ([`crate::dense::zoomout::zoomout_bidirectional`], intermediate maps on
    /// the final ZoomOut's subsample count of each shape) instead of from A to B only; on by
    /// default (see "Dense map", step 8, in the README for what it gained).
    pub bidirectional: bool,
    pub transport: TransportOptions,
    pub max_distortion_ratio: f64,
    pub max_orientation_drop: f64,
}

impl Default for PolishOptions {
    fn default() -> Self {
        PolishOptions { from: 50, step: 10, bidirectional: true, transport: TransportOptions::default(), max_distortion_ratio: 1.25, max_orientation_drop: 0.1 }
    }
}

/// The extension ([`CorrespondOptions::extension`]): after the reverse check (which compares
/// the maps without it, and matches B to A without it), ZoomOut goes on from the kept map's
/// functional map and its map with nearest-neighbour pointwise maps up to `to`
/// eigenfunctions on each side (at most the eigenpairs of the [`Prepared`] shapes; at or below
/// the kept map's basis it does nothing), `step` more per iteration. By default each map of
/// every vertex is sought near its image of the step before and its cell seed's exact image
/// (`exact`), each intermediate functional map the mass-weighted projection of the map of
/// every vertex. With `exact`, the exact nearest neighbours, each intermediate functional map
/// estimated from `subsample` farthest vertices of A (0: every vertex). Pairs searched in mesh
/// neighbourhoods (see [`DenseOptions::exact_nn_max`]) take exact steps on the final
/// ZoomOut's subsample. The rest of the dense stage uses only the
/// eigenpairs of its fit and final ZoomOut ([`DenseOptions::k_fit`], `k_end`), so shapes
/// prepared with more eigenpairs for the extension get the same maps up to it (given the same
/// leading eigenpairs: an eigensolve for more of them finds those only to its tolerance).
/// Conventions as [`crate::dense::zoomout`]: the kept `c_ba` (`k x k`) grows to `to x to`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtensionOptions {
    pub to: usize,
    pub step: usize,
    pub subsample: usize,
    /// false (the default): every pointwise map of the extension (each step's and the last,
    /// for every vertex of A; `subsample` is then unused) is sought near the vertex's image of
    /// the step before and near the exact image of its cell's seed
    /// ([`crate::dense::DenseSolver::extended_local`]). true: the exact nearest neighbour among
    /// all of B, the steps estimated from `subsample` vertices of A (0: every vertex). Pairs
    /// searched in mesh neighbourhoods (above `DenseOptions::exact_nn_max`) always take exact
    /// steps on the final ZoomOut's subsample.
    pub exact: bool,
}

impl Default for ExtensionOptions {
    fn default() -> Self {
        ExtensionOptions { to: 200, step: 10, subsample: 0, exact: false }
    }
}

/// The usual `time_factor` of [`DistanceRowsMethod::Heat`] (the CLI's default): the heat
/// method's usual 1. In full runs 1 was
/// the better factor for the whole pipeline (TOSCA_r 2.505 and FAUST_r 2.690, against 2.692
/// and 2.782 with 4), 4 for `--sparse` (4.56 and 2.66, against 4.82 and 3.11; fast marching
/// 4.42 and 2.61).
pub const HEAT_TIME_FACTOR: f64 = 1.0;

/// Where [`correspond`] takes its geodesic distance rows from (single-source distances, mesh
/// units, `V` per row; each source computed once per shape and kept).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DistanceRowsMethod {
    /// Fast marching ([`crate::geodesic::FastMarching`]) in every stage.
    FastMarching,
    /// The heat method ([`crate::heat::HeatDistanceSolver`] with the heat step's time
    /// `t = time_factor h^2`, `h` the mean edge length, [`crate::heat::HeatOptions::time_factor`];
    /// larger: smoother distances; the other options default; values below 0,
    /// near the source, set to 0) in every stage: the sparse stage's sample distances, polish
    /// and costs, and the dense stage's screening, repair and scores. About half the CPU time
    /// of fast marching a row on 5k-vertex meshes, at about the same accuracy against exact
    /// geodesics ("Geodesics and sampling" in the README), but the pipeline's choices were
    /// tuned with fast marching: see "Heat-method distance rows" in the README for the
    /// measured effect (faster; TOSCA_r a little better, FAUST_r worse).
    Heat { time_factor: f64 },
}

/// What the transport polish did ([`Correspondence::polish`]).
#[derive(Clone, Copy, Debug)]
pub struct PolishReport {
    pub accepted: bool,
    pub distortion_before: f64,
    pub distortion_after: f64,
    pub orientation_before: f64,
    pub orientation_after: f64,
    /// Seam of the map before and after ([`crate::dense::seam::seam_length`], units of
    /// sqrt(area of A)).
    pub seam_before: f64,
    pub seam_after: f64,
}

/// How [`correspond`] chooses the start of the dense map among the screened quick maps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum StartChoice {
    /// The quick map with the highest orientation agreement (ties: the lower distortion).
    Orientation,
    /// Among the quick maps that keep the orientation: one with less than half the distortion
    /// of every other, else the best sum of ranks by support and by distortion; then the
    /// landmark-free start unless the chosen one's distortion is below
    /// [`CorrespondOptions::landmark_ratio`] times its own.
    #[default]
    Ranks,
}

/// Default of [`CorrespondOptions::landmark_ratio`] (see the README for the measurements).
pub const LANDMARK_RATIO: f64 = 0.6;

/// Defaults of [`CorrespondOptions::retry_orientation`], [`CorrespondOptions::retry_margin`]
/// and [`CorrespondOptions::retry_starts`] (see the README for the measurements).
pub const RETRY_ORIENTATION: f64 = 0.85;
pub const RETRY_MARGIN: f64 = 0.0;
pub const RETRY_STARTS: usize = 2;
/// Defaults of [`CorrespondOptions::final_seam_power`], [`CorrespondOptions::final_seam_floor`],
/// [`CorrespondOptions::retry_seam`] and [`CorrespondOptions::retry_residual_ratio`] (see the
/// README for the measurements).
pub const FINAL_SEAM_POWER: f64 = 0.5;
pub const FINAL_SEAM_FLOOR: f64 = 0.5;
pub const RETRY_SEAM: f64 = f64::INFINITY;
/// Default of [`CorrespondOptions::residual_gap`]. With heat-method rows it ran on 4 of the 190
/// FAUST_r pairs, whose half turns (errors 48.8-55.3) it mended (FAUST_r 2.690 -> 1.921); the
/// turns' residuals were 1.19-1.29 times the other finished map's (see the README).
pub const RESIDUAL_GAP: f64 = 1.15;
/// Default of [`CorrespondOptions::residual_gap_starts`].
pub const RESIDUAL_GAP_STARTS: usize = 3;
/// Default of [`CorrespondOptions::retry_turned`] (see the README for the measurements).
pub const RETRY_TURNED: f64 = 0.1;
pub const RETRY_RESIDUAL_RATIO: f64 = 1.05;
/// Defaults of [`CorrespondOptions::loose_starts`], [`CorrespondOptions::loose_time`] and
/// [`CorrespondOptions::loose_screen_ratio`] (see the README for the measurements).
pub const LOOSE_STARTS: usize = 2;
pub const LOOSE_TIME: f64 = 0.05;
pub const LOOSE_SCREEN_RATIO: f64 = 1.0;
/// Default of [`CorrespondOptions::reverse_residual`] (see the README for the measurements).
pub const REVERSE_RESIDUAL: f64 = 0.5;
/// Default of [`CorrespondOptions::reverse_seam`] (see the README for the measurements).
pub const REVERSE_SEAM: f64 = 0.5;
/// Default of [`CorrespondOptions::snap_reprojections`]: one (on every 14th TOSCA_r pair and
/// every 10th FAUST_r pair, mean error x100 1.934 -> 1.884 and 1.482 -> 1.448 with one, 1.867
/// and 1.451 with two, at about 0.05 s each; see the README).
pub const SNAP_REPROJECTIONS: usize = 1;
/// Default of [`CorrespondOptions::kept_repair_rounds`] (see the README for the measurements).
pub const KEPT_REPAIR_ROUNDS: usize = 1;
/// Default of [`CorrespondOptions::retry_screen_ratio`].
pub const RETRY_SCREEN_RATIO: f64 = 1.0;
/// Defaults of [`CorrespondOptions::finish_all_seam`], [`CorrespondOptions::finish_all_orientation`]
/// and [`CorrespondOptions::finish_all_slack`] (see the README for the measurements).
/// [`FINISH_ALL_SEAM`] was 0.5 until the third sitting of 2026-12-25. At 0.25, on the pairs
/// where it can change anything (the 94 TOSCA_r and 69 FAUST_r pairs with a finished map of
/// seam above 0.25 and agreement below 0.92, or a reverse check), TOSCA_r 1.942 -> 1.922
/// (horse10 -> horse5, a pair of legs sent to their twins, 6.73 -> 1.48; horse15 -> horse17
/// 1.46 -> 1.69) and FAUST_r 1.607 -> 1.607; 0.15 and below sent right maps of other pairs
/// to their twins in a replay of all finished starts (see the README).
pub const FINISH_ALL_SEAM: f64 = 0.25;
/// [`CorrespondOptions::finish_all_seam`] of `shapecorr match --sparse` (its light dense map;
/// not measured at 0.25 there).
pub const SPARSE_FINISH_ALL_SEAM: f64 = 0.5;
pub const FINISH_ALL_ORIENTATION: f64 = 0.92;
pub const FINISH_ALL_SLACK: f64 = 1.05;

/// Default of [`CorrespondOptions::finish_all_starts`] (the whole pipeline and `shapecorr
/// match --sparse`). With `--sparse`, on the 50 TOSCA_r pairs that finish 3 or more maps, 2
/// starts kept the sparse error (4.882 -> 4.881 x100) with 3.48 maps finished a pair instead
/// of 3.84; on the 17 FAUST_r pairs that finish 4 or more, 3.830 -> 3.868 with 4.00 instead of
/// 4.76. In the whole pipeline, on the 58 TOSCA_r and 42 FAUST_r pairs that finish 3 or more
/// maps or run the reverse check, 3.692 -> 3.693 and 2.270 -> 2.271 with 3.22 and 3.02 maps
/// a pair instead of 3.53 and 3.33. One start: 4.882 -> 4.978 with `--sparse` (michael16 ->
/// michael8 2.96 -> 31.84) and 3.692 -> 4.311 in the whole pipeline (michael16 -> michael8
/// 2.36 -> 30.68). See the README.
pub const FINISH_ALL_STARTS: usize = 2;

/// Default of [`CorrespondOptions::finish_all_earlier`] (new in the third sitting of
/// 2026-12-25). On the 94 TOSCA_r and 69 FAUST_r pairs where the last resort can run: TOSCA_r
/// 1.922 -> 1.920, pairs above 5 6 -> 5 (cat2 -> cat9 5.08 -> 4.88, whose kept map had been
/// replaced by a more torn one; cat3 -> cat8 3.38 -> 2.88; worse: cat4 -> cat5 1.97 -> 2.11),
/// FAUST_r 1.607 -> 1.607, with the same maps finished (see the README). Off with
/// `shapecorr match --sparse` (not measured there).
pub const FINISH_ALL_EARLIER: bool = true;

/// The start of the dense map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Start {
    /// Screen the landmark-free fit and every sparse candidate's, and choose (see
    /// [`Correspondence::chosen`]).
    #[default]
    Auto,
    /// The landmark-free fit (WKS, orientation and commutativity terms only).
    LandmarkFree,
    /// The fit with the first sparse candidate's matches as landmarks.
    Sparse,
}

impl Default for CorrespondOptions {
    fn default() -> Self {
        CorrespondOptions { sparse: MatchOptions { second_look: None, ..MatchOptions::default() }, k_sparse: 50, dense: Some(DenseOptions::default()), screen_candidates: 4, screen_samples: 32, start: Start::Auto, landmark_ratio: LANDMARK_RATIO, repair: Some(RepairOptions::default()), repair_samples: 64, kept_repair_rounds: KEPT_REPAIR_ROUNDS, final_candidates: 1, free_final: true, choice: StartChoice::Ranks, final_orientation_power: 4, final_residual_power: 3.0, final_seam_power: FINAL_SEAM_POWER, final_seam_floor: FINAL_SEAM_FLOOR, retry_orientation: RETRY_ORIENTATION, retry_margin: RETRY_MARGIN, retry_seam: RETRY_SEAM, retry_turned: RETRY_TURNED, retry_residual_ratio: RETRY_RESIDUAL_RATIO, retry_starts: RETRY_STARTS, retry_screen_ratio: RETRY_SCREEN_RATIO, residual_gap: RESIDUAL_GAP, residual_gap_starts: RESIDUAL_GAP_STARTS, finish_all_seam: FINISH_ALL_SEAM, finish_all_orientation: FINISH_ALL_ORIENTATION, finish_all_slack: FINISH_ALL_SLACK, finish_all_starts: FINISH_ALL_STARTS, finish_all_earlier: FINISH_ALL_EARLIER, spectral_sparse: false, refined_sparse: true, polish: Some(PolishOptions::default()), extension: None, snap: Some(SnapOptions::default()), snap_reprojections: SNAP_REPROJECTIONS, arap: Some(ArapOptions::default()), loose_starts: LOOSE_STARTS, loose_time: LOOSE_TIME, loose_screen_ratio: LOOSE_SCREEN_RATIO, reverse_residual: REVERSE_RESIDUAL, reverse_seam: REVERSE_SEAM, rows: DistanceRowsMethod::Heat { time_factor: HEAT_TIME_FACTOR }, landmarks: None }
    }
}

/// How the dense stage judged one sparse candidate: a quick dense map (the fit, then ZoomOut to
/// 50 functions in steps of 5) and its quality.
#[derive(Clone, Debug)]
pub struct Screening {
    /// The sparse candidate whose matches were the landmarks (None: no landmarks).
    pub source: Option<usize>,
    /// The landmarks were loose (see [`CorrespondOptions::loose_starts`]).
    pub loose: bool,
    /// Area-weighted share of faces whose orientation the quick map keeps (1: direct map).
    pub orientation_agreement: f64,
    /// Mean `|d_A(s_i, s_j) - d_B(T s_i, T s_j)|` over pairs of farthest-point samples of A,
    /// geodesic distances in units of sqrt(area) of each shape.
    pub distortion: f64,
    /// Mean disagreement (geodesic on B over sqrt(area)) with the closest other screened map
    /// that keeps the orientation.
    pub support: f64,
}

/// What [`correspond`] returns.
pub struct Correspondence {
    pub sparse: MatchResult,
    /// Screening of the landmark-free map, then of each sparse candidate, then the loose starts
    /// ([`Screening::loose`], [`CorrespondOptions::loose_starts`]); empty without dense.
    pub screening: Vec<Screening>,
    /// The dense map (ZoomOut to the full basis) from the chosen candidate.
    pub dense: Option<DenseMap>,
    /// Index into `screening` of the start whose full map was kept. The first start is chosen
    /// by [`CorrespondOptions::choice`]; with `free_final`, the landmark-free start (index 0)
    /// is finished too; then the best loose start (see `loose_screen_ratio`); runners-up by the
    /// same rule (among the quick maps without loose landmarks that keep the orientation,
    /// agreement at least 0.5, or all if none does), up to `final_candidates` starts without
    /// loose landmarks, follow. Each is taken to the full map and repaired; the final map with the least
    /// sample distortion over orientation agreement to the power
    /// `final_orientation_power`, times the WKS residual to `final_residual_power`, times its
    /// seam length (floored at `final_seam_floor`) to `final_seam_power`, is kept.
    /// When that map's orientation agreement is below `retry_orientation` (or its seam is
    /// longer than `retry_seam`, or its repair rejected a candidate that turned a part over,
    /// `retry_turned`), up to `retry_starts` of the remaining screened starts are
    /// finished too (those screened below `retry_screen_ratio` times its start), and one
    /// replaces it if it is more direct by more than `retry_margin`, has a WKS residual at
    /// most `retry_residual_ratio` times its own and scores lower. Then, when the kept map's
    /// WKS residual is above `residual_gap` times the lowest of the finished maps, up to
    /// `residual_gap_starts` more starts (loose ones too) are finished, and one with a lower
    /// residual and score replaces it. Last, a kept map that is still torn is compared with
    /// every remaining start (`finish_all_seam`).
    pub chosen: Option<usize>,
    /// What each round of the kept map's repair did, its further rounds
    /// ([`CorrespondOptions::kept_repair_rounds`]) last (empty when off).
    pub repair: Vec<RepairRound>,
    /// Every start taken to the full map, in the order tried (the kept one among them): its
    /// final map and score, for diagnostics and benchmarks.
    pub finals: Vec<FinalMap>,
    /// What the transport polish did (None when off or without a dense map).
    pub polish: Option<PolishReport>,
    /// What the reverse check did (None when it did not run).
    pub reverse: Option<ReverseReport>,
    /// What the snap did ([`CorrespondOptions::snap`]; None when off or without a dense map).
    pub snap: Option<SnapReport>,
    /// `(stage, seconds)`.
    pub timings: Vec<(String, f64)>,
}

/// What the snap did ([`CorrespondOptions::snap`], [`crate::dense::snap::snap`]).
#[derive(Clone, Debug)]
pub struct SnapReport {
    /// Images changed in each round that ran.
    pub changed: Vec<usize>,
    /// The ring counts used: patches on A, searches on B.
    pub rings: (usize, usize),
    /// Images changed by each re-projection ([`CorrespondOptions::snap_reprojections`]),
    /// against the map before it.
    pub reprojected: Vec<usize>,
    /// Images the ARAP step changed before each snap (the first snap, then one per
    /// re-projection; against the step's input; empty when [`CorrespondOptions::arap`] is
    /// off).
    pub arap_changed: Vec<usize>,
    pub seconds: f64,
}

/// One start taken to the full dense map (see [`Correspondence::finals`]).
#[derive(Clone, Debug)]
pub struct FinalMap {
    /// Index into [`Correspondence::screening`].
    pub start: usize,
    /// The map from A to B after ZoomOut and the repair.
    pub map: VertexMap,
    /// Mean sample distortion (units of sqrt(area)) and orientation agreement of that map.
    pub distortion: f64,
    pub orientation_agreement: f64,
    /// Mass-weighted mean over the vertices of A of `|WKS_A(v) - WKS_B(T v)|` (32 energies
    /// from A's spectrum, all eigenpairs, area-normalised, columns scaled as pyFM). WKS is
    /// intrinsic but not exactly symmetric front to back, so a half turn of a body that
    /// keeps the orientation and nearly the metric still raises it. NaN when not computed
    /// (`final_residual_power` 0).
    pub descriptor_residual: f64,
    /// Length of the map's tears (see [`crate::dense::seam`]; units of sqrt(area of A)).
    pub seam: f64,
    /// `distortion / orientation^p * residual^q * max(seam, floor)^r` (see
    /// [`CorrespondOptions`]): the lowest is kept.
    pub score: f64,
    pub kept: bool,
}

/// The descriptor residual of maps from A to B: the mass-weighted mean over the vertices of A
/// of `|WKS_A(v) - WKS_B(T v)|`, with 32 WKS energies from A's area-normalised spectrum (the
/// same energies on B), every eigenpair of the [`Prepared`] shapes, columns scaled as pyFM's.
/// Set up once per pair (`V x 32` per shape); each [`WksResidual::of`] is `O(V)`.
pub struct WksResidual<'a> {
    mass_a: &'a [f64],
    area_a: f64,
    wa: Mat<f64>,
    wb: Mat<f64>,
}

impl<'a> WksResidual<'a> {
    /// With `pairs_a` and `pairs_b` the eigenpairs of `a` and `b` it uses (their leading ones).
    pub fn new(a: &'a Prepared, pairs_a: &Eigenpairs, b: &Prepared, pairs_b: &Eigenpairs) -> Result<WksResidual<'a>> {
        let (ea, eb) = (pairs_a.area_normalized(a.area()), pairs_b.area_normalized(b.area()));
        let (en, sigma) = crate::descriptors::default_wks_energies(&ea.values, 32)?;
        Ok(WksResidual { mass_a: &a.lb.mass, area_a: a.area(), wa: crate::descriptors::wks(&ea, &en, sigma, true)?, wb: crate::descriptors::wks(&eb, &en, sigma, true)? })
    }

    /// The residual of `images` (`images[v]`: the vertex of B matched to vertex `v` of A; one
    /// per vertex of A, each below B's vertex count).
    pub fn of(&self, images: &[usize]) -> f64 {
        let (wa, wb) = (&self.wa, &self.wb);
        let total: f64 = images.iter().enumerate().map(|(v, &w)| self.mass_a[v] * (0..wa.ncols()).map(|j| (wa[(v, j)] - wb[(w, j)]).powi(2)).sum::<f64>().sqrt()).sum();
        total / self.area_a
    }
}

/// The map from A to B that inverts `images_ba` (`images_ba[w]`: the vertex of A matched to
/// vertex `w` of B; one per vertex of B): each vertex `v` of A takes the vertex `w` of B whose
/// image is nearest to `v` in A's first `k` eigenfunctions (an intrinsic embedding, so parts
/// that touch in space are not confused). Length: A's vertex count. Cost `O(nA nB k)`.
pub fn invert_map(pairs_a: &Eigenpairs, images_ba: &[usize], k: usize) -> Vec<usize> {
    let phi = &pairs_a.vectors;
    let k = k.clamp(1, phi.ncols());
    let points = Mat::from_fn(images_ba.len(), k, |w, j| phi[(images_ba[w], j)]);
    let queries = phi.as_ref().subcols(0, k);
    crate::dense::nn::nearest_rows(points.as_ref(), queries)
}

fn leading(p: &Eigenpairs, k: usize) -> Eigenpairs {
    let k = k.min(p.values.len());
    Eigenpairs { values: p.values[..k].to_vec(), vectors: Mat::from_fn(p.vectors.nrows(), k, |i, j| p.vectors[(i, j)]) }
}

/// Among `pool` (indices into `screening`), the best sum of the ranks by support and by
/// distortion; ties go to the lower distortion, then the lower index.
fn best_by_ranks(pool: &[usize], screening: &[Screening]) -> Option<usize> {
    let rank = |key: &dyn Fn(usize) -> f64, i: usize| pool.iter().filter(|&&j| key(j) < key(i)).count();
    let score = |i: usize| rank(&|j| screening[j].support, i) + rank(&|j| screening[j].distortion, i);
    pool.iter().copied().min_by(|&x, &y| score(x).cmp(&score(y)).then(screening[x].distortion.total_cmp(&screening[y].distortion)).then(x.cmp(&y)))
}

/// Sparse candidates from A to B, then (with `opts.dense`) a dense map from the best one.
pub fn correspond(a: &Prepared, b: &Prepared, opts: &CorrespondOptions, progress: &mut dyn FnMut(&str)) -> Result<Correspondence> {
    // Each source vertex's row is computed once for all stages (rows of up to 2^24 distances
    // per shape are kept: 128 MB, about 670 rows of a 25k-vertex mesh).
    let time_factor = match opts.rows {
        DistanceRowsMethod::FastMarching => {
            let (rows_a, rows_b) = (CachedRows::new(&a.fm, ROW_CACHE_LIMIT), CachedRows::new(&b.fm, ROW_CACHE_LIMIT));
            return correspond_with(a, b, opts, progress, &rows_a, &rows_b);
        }
        DistanceRowsMethod::Heat { time_factor } => time_factor,
    };
    // The heat method: both operators factored once per shape.
    let h = crate::heat::HeatOptions { time_factor, ..Default::default() };
    let (ha, hb) = rayon::join(|| crate::heat::HeatDistanceSolver::new(&a.mesh, &h), || crate::heat::HeatDistanceSolver::new(&b.mesh, &h));
    let (ha, hb) = (ha?, hb?);
    let (heat_a, heat_b) = (CachedRows::new(&ha, ROW_CACHE_LIMIT), CachedRows::new(&hb, ROW_CACHE_LIMIT));
    correspond_with(a, b, opts, progress, &heat_a, &heat_b)
}

/// [`correspond`] with the distance rows of A and B kept in `rows_a` and `rows_b` (caches over
/// fast marching or the heat method, [`CorrespondOptions::rows`]), which may hold rows
/// already: the reverse check matches B to A with the same caches swapped, so no row is
/// computed twice.
fn correspond_with(a: &Prepared, b: &Prepared, opts: &CorrespondOptions, progress: &mut dyn FnMut(&str), rows_a: &CachedRows<'_>, rows_b: &CachedRows<'_>) -> Result<Correspondence> {
    if opts.k_sparse < 2 {
        return Err(Error::InvalidArgument("k_sparse must be at least 2".into()));
    }
    let (pa, pb) = (leading(&a.pairs, opts.k_sparse), leading(&b.pairs, opts.k_sparse));
    if let Some(l) = &opts.landmarks {
        check_landmarks(l, a.mesh.num_vertices(), b.mesh.num_vertices())?;
    }
    // Given matches are the only start.
    let start = if opts.landmarks.is_some() { Start::Sparse } else { opts.start };
    let mut sopts = opts.sparse.clone();
    if opts.dense.is_some() {
        sopts.candidates = sopts.candidates.max(opts.screen_candidates);
        sopts.coarse_starts = sopts.coarse_starts.max(sopts.candidates);
        // The dense stage screens its own landmark-free start and fits every candidate's
        // functional map, so the sparse stage's spectral start, spectral polish and residual
        // ranking would repeat that work: the candidates here are the seed's (metric polish).
        if !opts.spectral_sparse {
            sopts.spectral_start = false;
            sopts.polish = crate::matching::Polish::Metric;
            sopts.orientation_test = crate::matching::OrientationTest::Triples;
            sopts.residual_switch = 0.0;
        }
    }
    // The dense stage's eigenpairs: those of its fit and its final ZoomOut (the extension
    // alone goes further).
    let k_dense = opts.dense.as_ref().map_or(0, |d| d.k_fit.max(d.zoomout.as_ref().map_or(0, |z| z.k_end))).max(opts.k_sparse);
    let (ka_all, kb_all) = (a.pairs.values.len(), b.pairs.values.len());
    let (qa, qb) = (
        (ka_all > k_dense).then(|| leading(&a.pairs, k_dense)),
        (kb_all > k_dense).then(|| leading(&b.pairs, k_dense)),
    );
    let (pairs_a, pairs_b) = (qa.as_ref().unwrap_or(&a.pairs), qb.as_ref().unwrap_or(&b.pairs));
    let (da, db) = (
        DenseShape { mesh: &a.mesh, mass: &a.lb.mass, pairs: pairs_a },
        DenseShape { mesh: &b.mesh, mass: &b.lb.mass, pairs: pairs_b },
    );
    let nv = a.mesh.num_vertices();
    let (ns, nr) = (opts.screen_samples.clamp(2, nv), opts.repair_samples.clamp(2, nv));
    // The dense solver and the screening's samples of A are set up while the sparse stage runs;
    // then the landmark-free start, which needs no sparse candidate, is screened there too.
    let repair_opts = opts.repair.clone().unwrap_or(RepairOptions { rounds: 0, ..Default::default() });
    let (sparse, dense_setup) = std::thread::scope(|scope| {
        let setup = opts.dense.as_ref().map(|d| {
            let (da, db, rows_a, rows_b) = (&da, &db, rows_a, rows_b);
            scope.spawn(move || -> Result<Setup> {
                let t = Instant::now();
                let solver = DenseSolver::new(da, db, d)?;
                // One farthest point sampling of A serves the screening (its first `ns` points)
                // and the repair (its first `nr`): the sampling is greedy, so a shorter one is a
                // prefix.
                let all = SampleMetric::new(rows_a, a.area(), farthest_point_sampling(&a.fm, ns.max(nr), &FpsOptions::default())?.samples)?;
                let seconds = t.elapsed().as_secs_f64();
                let wks = if opts.final_residual_power != 0.0 { Some(WksResidual::new(a, pairs_a, b, pairs_b)?) } else { None };
                let quick = solver.quick_zoomout();
                let free = match start {
                    Start::Auto | Start::LandmarkFree => Some(screen_start(&solver, a, b, rows_b, &all, ns, &quick, &[], None, None)?),
                    Start::Sparse => None,
                };
                Ok(Setup { solver, all, seconds, wks, free })
            })
        });
        let sparse = match &opts.landmarks {
            Some(l) => Ok(given_matches(l)),
            None => match_shapes(
                &MatchShape { mesh: &a.mesh, fm: &a.fm, rows: Some(rows_a), lb: &a.lb, pairs: &pa },
                &MatchShape { mesh: &b.mesh, fm: &b.fm, rows: Some(rows_b), lb: &b.lb, pairs: &pb },
                &sopts,
                progress,
            ),
        };
        let setup = setup.map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        (sparse, setup)
    });
    let mut sparse = sparse?;
    let mut timings = sparse.timings.clone();
    let mut screening = Vec::new();
    let mut dense = None;
    let mut chosen = None;
    let mut polish = None;
    let mut reverse = None;
    let mut snap_report = None;
    let mut repair_rounds = Vec::new();
    let mut finals: Vec<FinalMap> = Vec::new();
    if let Some(d) = &opts.dense {
        let Setup { solver, all, seconds: t_setup, wks: wks_residual, free } = dense_setup.expect("set up when the dense stage is on")?;
        timings.push(("dense_setup".to_string(), t_setup));
        // The landmark-free start is taken to the full map beside the rest of the stage when it
        // is sure to be finished: it is the only start, or (with `free_final`) a direct one. With
        // no repair rounds the metric depends on how many starts are finished: no guess.
        let certain = repair_opts.rounds > 0 && free.as_ref().is_some_and(|q| start == Start::LandmarkFree || (opts.free_final && q.screening.orientation_agreement >= 0.5));
        let free_c0 = free.as_ref().filter(|_| certain).map(|q| q.c_ba.clone());
        // The repair's samples: the first `nr` of `all`.
        let repair_metric = SampleMetric { samples: all.samples[..nr].to_vec(), rows: all.rows[..nr].to_vec() };
        std::thread::scope(|scope| -> Result<()> {
            let (solver, wks_residual, repair_opts, rows_b, repair_metric) = (&solver, &wks_residual, &repair_opts, rows_b, &repair_metric);
            let mut finished = free_c0.map(|c0| scope.spawn(move || finish_start(solver, b, rows_b, Some(repair_metric), repair_opts, wks_residual.as_ref(), opts, c0)));
            let t = Instant::now();
            let sb = 1.0 / b.area().sqrt();
            let quick = solver.quick_zoomout();
            let mut sample_images: Vec<Vec<usize>> = Vec::new();
            let mut quick_maps: Vec<Mat<f64>> = Vec::new();
            let mut sample_rows: Vec<Vec<Vec<f64>>> = Vec::new();
            // Screened: the landmark-free fit (already, during the sparse stage), then each sparse
            // candidate's.
            let mut sources: Vec<Option<usize>> = match start {
                Start::Auto => std::iter::once(None).chain((0..sparse.candidates.len()).map(Some)).collect(),
                Start::LandmarkFree => vec![None],
                Start::Sparse => vec![Some(0)],
            };
            // Then the loose starts (marked by their index in `sources`).
            let plain = sources.len();
            if start == Start::Auto && opts.loose_starts > 0 {
                let mut rev: Vec<usize> = (0..sparse.candidates.len()).filter(|&i| sparse.candidates[i].orientation == Orientation::Reversing).collect();
                rev.sort_by(|&x, &y| sparse.candidates[x].cost.total_cmp(&sparse.candidates[y].cost).then(x.cmp(&y)));
                sources.extend(rev.into_iter().take(opts.loose_starts).map(Some));
            }
            // The starts are screened independently, in parallel.
            progress(&format!("dense stage: screening {} starts", sources.len()));
            let mut free = free;
            let loose_times = [opts.loose_time];
            let screen = |&(n, src): &(usize, Option<usize>)| -> Result<Quick> {
                let landmarks: &[(usize, usize)] = match src {
                    None => &[],
                    Some(ci) => &sparse.candidates[ci].pairs,
                };
                let times = (n >= plain).then_some(&loose_times[..]);
                screen_start(solver, a, b, rows_b, &all, ns, &quick, landmarks, src, times)
            };
            use rayon::prelude::*;
            let todo: Vec<(usize, Option<usize>)> = sources.iter().copied().enumerate().filter(|s| s.1.is_some() || free.is_none()).collect();
            let mut screened = todo.par_iter().map(screen).collect::<Vec<_>>().into_iter();
            for src in &sources {
                let q = match free.take_if(|_| src.is_none()) {
                    Some(q) => q,
                    None => screened.next().expect("one screened map per start")?,
                };
                sample_images.push(q.images);
                quick_maps.push(q.c_ba);
                sample_rows.push(q.rows_b);
                screening.push(q.screening);
            }
            // Consensus: maps from independent starts that land on the same correspondence
            // support each other. For every two screened maps, their mean disagreement at the
            // samples (geodesic on B, units of sqrt(area)). Only maps that keep the orientation
            // compete (all of them if none does).
            let m = screening.len();
            let mut dis = vec![vec![f64::INFINITY; m]; m];
            for i in 0..m {
                for j in 0..m {
                    if i != j {
                        let v: f64 = (0..ns).map(|s| 0.5 * (sample_rows[i][s][sample_images[j][s]] + sample_rows[j][s][sample_images[i][s]])).sum::<f64>() / ns as f64;
                        dis[i][j] = v * sb;
                    }
                }
            }
            // (Loose starts are not in the pool: they are only finished beside the chosen start,
            // below.)
            let direct: Vec<usize> = (0..plain).filter(|&i| screening[i].orientation_agreement >= 0.5).collect();
            let pool: Vec<usize> = if direct.is_empty() { (0..plain).collect() } else { direct };
            // (A loose start's support, which is only reported, leaves out the plain start of
            // its own candidate: they share their landmarks.)
            let src: Vec<Option<usize>> = screening.iter().map(|s| s.source).collect();
            let twins = |i: usize, j: usize| src[i].is_some() && src[i] == src[j];
            let support = |i: usize| pool.iter().filter(|&&j| j != i && !twins(i, j)).map(|&j| dis[i][j]).fold(f64::INFINITY, f64::min);
            for i in 0..m {
                screening[i].support = support(i);
            }
            // The order in which starts are taken to the full map.
            let by_orientation = |pool: &[usize]| pool.iter().copied().min_by(|&x, &y| screening[y].orientation_agreement.total_cmp(&screening[x].orientation_agreement).then(screening[x].distortion.total_cmp(&screening[y].distortion)).then(x.cmp(&y)));
            let next = |pool: &[usize]| match opts.choice {
                StartChoice::Orientation => by_orientation(pool),
                StartChoice::Ranks => best_by_ranks(pool, &screening),
            };
            chosen = match opts.choice {
                // A partly flipped map loses orientation agreement while its distortion at a few
                // samples barely changes; but on FAUST_r a half turn often keeps as much
                // orientation as the true map (see the README for the measurements).
                StartChoice::Orientation => by_orientation(&(0..plain).collect::<Vec<_>>()),
                StartChoice::Ranks => {
                    // A map far less distorted than every other (an exact isometry found) wins
                    // outright; otherwise the best sum of the ranks by support and by distortion.
                    let dominant = pool.iter().copied().find(|&i| pool.iter().all(|&j| j == i || screening[i].distortion < 0.5 * screening[j].distortion));
                    let mut c = dominant.or_else(|| best_by_ranks(&pool, &screening));
                    // The landmark-free start (index 0) is kept unless the chosen landmark start
                    // is much less distorted.
                    if start == Start::Auto {
                        if let Some(ci) = c {
                            if ci != 0 && screening[0].orientation_agreement >= 0.5 && screening[ci].distortion >= opts.landmark_ratio * screening[0].distortion {
                                c = Some(0);
                            }
                        }
                    }
                    c
                }
            };
            timings.push(("dense_screening".to_string(), t.elapsed().as_secs_f64()));
            let mut starts: Vec<usize> = chosen.into_iter().collect();
            if opts.free_final && start == Start::Auto && chosen.is_some_and(|c| c != 0) && screening[0].orientation_agreement >= 0.5 {
                starts.push(0);
            }
            // The best loose start that keeps the orientation, when its screened score is below
            // `loose_screen_ratio` times the chosen start's, unless it landed where a start taken
            // did (mean disagreement below 0.02).
            // A screened start's score: distortion at the screening samples over orientation
            // agreement to the final score's power (before the repair, without the residual).
            let screened = |i: usize| oriented_distortion(screening[i].distortion, screening[i].orientation_agreement, opts.final_orientation_power);
            if let (Start::Auto, Some(c)) = (start, chosen) {
                let best_loose = (plain..m).filter(|&i| screening[i].orientation_agreement >= 0.5).min_by(|&x, &y| screened(x).total_cmp(&screened(y)).then(x.cmp(&y)));
                if let Some(l) = best_loose.filter(|&l| screened(l) < opts.loose_screen_ratio * screened(c) && starts.iter().all(|&s| l != s && dis[l][s] >= 0.02)) {
                    starts.push(l);
                }
            }
            // Runners-up: the same rule among the rest, skipping starts that landed where an
            // earlier one did (a loose start does not count among the `final_candidates`).
            let mut rest: Vec<usize> = pool.clone();
            while starts.iter().filter(|&&s| s < plain).count() < opts.final_candidates.max(1) {
                rest.retain(|&i| starts.iter().all(|&s| i != s && dis[i][s] >= 0.02));
                if rest.is_empty() {
                    break;
                }
                starts.extend(next(&rest));
            }
            // Without repair rounds, a single final map needs no distortion.
            let metric = (repair_opts.rounds > 0 || starts.len() > 1).then_some(repair_metric);
            // The kept start and its finished map, and the other finished maps (for the last
            // resort's `finish_all_earlier`).
            let mut best: Option<(usize, Finished)> = None;
            let mut others: Vec<(usize, Finished)> = Vec::new();
            // `best` becomes `(ci, f)`; the map it held joins `others`.
            let keep = |best: &mut Option<(usize, Finished)>, others: &mut Vec<(usize, Finished)>, ci: usize, f: Finished| {
                if let Some(old) = best.replace((ci, f)) {
                    others.push(old);
                }
            };
            // One start to the full map: ZoomOut, the repair, and the score (the landmark-free
            // start's may be done already).
            let mut finish = |ci: usize, label: String| -> Result<Finished> {
                let f = match finished.take_if(|_| sources[ci].is_none()) {
                    Some(h) => h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))?,
                    None => finish_start(solver, b, rows_b, metric, repair_opts, wks_residual.as_ref(), opts, quick_maps[ci].clone())?,
                };
                timings.push((label, f.seconds));
                finals.push(f.final_map(ci));
                Ok(f)
            };
            for (n, &ci) in starts.iter().enumerate() {
                progress(&format!("dense stage: full map from start {} of {}", n + 1, starts.len()));
                let f = finish(ci, format!("dense_final_{}", n + 1))?;
                // (A loose start's map, like a retried one, must not raise the WKS residual: a
                // half turn of a body can be less distorted than the right map.)
                let residual_ok = ci < plain || best.as_ref().is_none_or(|(_, b)| !(f.residual > opts.retry_residual_ratio * b.residual));
                if residual_ok && best.as_ref().is_none_or(|(_, b)| f.score < b.score) {
                    keep(&mut best, &mut others, ci, f);
                } else {
                    others.push((ci, f));
                }
            }
            // A kept map that turns many faces over is often a partial flip (an arm or the upper
            // body sent onto its mirror image) whose right version is among the other screened
            // starts (so is a map with a long seam, with `retry_seam`): those are finished too,
            // and one replaces it only when it is more direct, has a descriptor residual at most
            // `retry_residual_ratio` times the kept one's and scores lower.
            // (So is a map whose repair turned a part over, with `retry_turned`.)
            let unmended = |b: &Finished| b.rounds.iter().any(|r| r.outliers > 0 && !r.accepted && r.orientation_before - r.orientation_after > opts.retry_turned);
            // The distinct screened starts of the pool that are not in `taken` and did not land
            // where one of those did, in the order of the start choice.
            let untaken = |mut taken: Vec<usize>| -> Vec<usize> {
                let mut rest: Vec<usize> = pool.clone();
                let mut more = Vec::new();
                loop {
                    rest.retain(|&i| taken.iter().all(|&s| i != s && dis[i][s] >= 0.02));
                    let Some(ci) = next(&rest) else { break };
                    taken.push(ci);
                    more.push(ci);
                }
                more
            };
            // Finishes the starts `more` in parallel; their timings and final maps are recorded
            // in order.
            let finish_more = |more: &[usize], timings: &mut Vec<(String, f64)>, finals: &mut Vec<FinalMap>| -> Result<Vec<(usize, Finished)>> {
                let done: Vec<Result<Finished>> = more.par_iter().map(|&ci| finish_start(solver, b, rows_b, metric, repair_opts, wks_residual.as_ref(), opts, quick_maps[ci].clone())).collect();
                more.iter().copied().zip(done).map(|(ci, f)| {
                    let f = f?;
                    timings.push((format!("dense_final_{}", finals.len() + 1), f.seconds));
                    finals.push(f.final_map(ci));
                    Ok((ci, f))
                }).collect()
            };
            if let Some((kept_o, kept_r)) = best.as_ref().filter(|(_, b)| b.dm.orientation_agreement < opts.retry_orientation || b.seam > opts.retry_seam || unmended(b)).map(|(_, b)| (b.dm.orientation_agreement, b.residual)) {
                // The starts to try follow from the screening alone, so they are finished in
                // parallel, then judged in order.
                let mut more = untaken(starts.clone());
                // The first `retry_starts` of them by their screened score: distortion over
                // orientation agreement to the final score's power (stable: ties keep the
                // order of the start choice).
                more.sort_by(|&x, &y| screened(x).total_cmp(&screened(y)));
                if opts.retry_starts > 0 {
                    more.truncate(opts.retry_starts);
                }
                // (Sorted by the screened score, so those that pass are a prefix.)
                let kept_screened = best.as_ref().map_or(f64::INFINITY, |&(ci, _)| screened(ci));
                more.retain(|&ci| !(screened(ci) >= opts.retry_screen_ratio * kept_screened));
                if !more.is_empty() {
                    progress(&format!("dense stage: retry (the kept map turns {:.0}% of the area over, or has a long seam or a part its repair turned over); full maps from {} more starts", 100.0 * (1.0 - kept_o), more.len()));
                }
                // (A landmark-free start finished in its own thread is among `starts`, so not here.)
                for (ci, f) in finish_more(&more, &mut timings, &mut finals)? {
                    // A half turn of a body can be more direct than a partly flipped map and less
                    // distorted; its WKS residual gives it away.
                    let residual_ok = !(f.residual > opts.retry_residual_ratio * kept_r);
                    if f.dm.orientation_agreement > kept_o + opts.retry_margin && residual_ok && best.as_ref().is_none_or(|(_, b)| f.score < b.score) {
                        keep(&mut best, &mut others, ci, f);
                    } else {
                        others.push((ci, f));
                    }
                }
            }
            // A kept map whose WKS residual is well above that of another finished map is often
            // a half turn of a body (front onto back), which keeps the orientation and the
            // geodesics about as well as the right map and may even have the shorter seam: the
            // distinct screened starts not finished yet (loose ones that keep the orientation
            // included) are finished too, up to `residual_gap_starts` of them by their screened
            // score, and one replaces the kept map when its residual and its score are lower.
            let lowest_residual = finals.iter().map(|f| f.descriptor_residual).fold(f64::INFINITY, f64::min);
            if let Some(kept_r) = best.as_ref().map(|(_, b)| b.residual).filter(|&r| r > opts.residual_gap * lowest_residual) {
                let taken: Vec<usize> = finals.iter().map(|f| f.start).collect();
                let mut more = untaken(taken.clone());
                // (A loose start joins unless it landed where a finished or chosen start did.)
                for l in plain..m {
                    if screening[l].orientation_agreement >= 0.5 && taken.iter().chain(&more).all(|&s| l != s && dis[l][s] >= 0.02) {
                        more.push(l);
                    }
                }
                more.sort_by(|&x, &y| screened(x).total_cmp(&screened(y)).then(x.cmp(&y)));
                if opts.residual_gap_starts > 0 {
                    more.truncate(opts.residual_gap_starts);
                }
                if !more.is_empty() {
                    progress(&format!("dense stage: the kept map's WKS residual is {:.2} times another's; full maps from {} more starts", kept_r / lowest_residual, more.len()));
                }
                for (ci, f) in finish_more(&more, &mut timings, &mut finals)? {
                    if f.residual < kept_r && best.as_ref().is_none_or(|(_, b)| f.score < b.score) {
                        keep(&mut best, &mut others, ci, f);
                    } else {
                        others.push((ci, f));
                    }
                }
            }
            // A kept map that is still torn (a long seam) and turns some of the area over:
            // every distinct screened start not finished yet is finished too; of those that
            // score lower (within the slack), the least torn replaces it (with
            // `finish_all_earlier`, only if it is less torn than the kept map, and the maps
            // finished before compete too).
            if let Some(kept) = best.as_ref().filter(|(_, b)| b.seam > opts.finish_all_seam && b.dm.orientation_agreement < opts.finish_all_orientation).map(|(_, b)| (b.score, b.seam, b.residual)) {
                let mut more = untaken(finals.iter().map(|f| f.start).collect());
                if opts.finish_all_starts > 0 {
                    more.sort_by(|&x, &y| screened(x).total_cmp(&screened(y)).then(x.cmp(&y)));
                    more.truncate(opts.finish_all_starts);
                }
                if !more.is_empty() {
                    progress(&format!("dense stage: the kept map has a long seam; full maps from {} more starts", more.len()));
                }
                let mut done = finish_more(&more, &mut timings, &mut finals)?;
                if opts.finish_all_earlier {
                    // The least torn of every finished map that scores within the slack, the
                    // kept one included (see `least_torn_of_all`).
                    let new: Vec<(f64, f64)> = done.iter().map(|(_, f)| (f.score, f.seam)).collect();
                    let earlier: Vec<(f64, f64, f64)> = others.iter().map(|(_, f)| (f.score, f.seam, f.residual)).collect();
                    let replacing = match least_torn_of_all(kept, &new, &earlier, opts.finish_all_slack, opts.retry_residual_ratio) {
                        Torn::Kept => None,
                        Torn::New(i) => Some(done.swap_remove(i)),
                        Torn::Earlier(i) => Some(others.swap_remove(i)),
                    };
                    if let Some((ci, f)) = replacing {
                        keep(&mut best, &mut others, ci, f);
                    }
                } else {
                    let scored: Vec<(f64, f64)> = done.iter().map(|(_, f)| (f.score, f.seam)).collect();
                    if let Some(i) = least_torn_below(opts.finish_all_slack * kept.0, &scored) {
                        let (ci, f) = done.swap_remove(i);
                        keep(&mut best, &mut others, ci, f);
                    }
                }
            }
            if let Some((ci, Finished { mut dm, mut rounds, residual: mut res, distortion: mut measured, seam: mut kept_seam, .. })) = best {
                for f in finals.iter_mut() {
                    f.kept = f.start == ci;
                }
                // The kept map's further repair rounds (its last one was accepted: the repair
                // may go on).
                if let Some(metric) = metric.filter(|_| opts.kept_repair_rounds > 0 && rounds.len() == repair_opts.rounds && rounds.last().is_some_and(|r| r.accepted)) {
                    let t = Instant::now();
                    progress("dense stage: a further repair round for the kept map");
                    let more_opts = RepairOptions { rounds: opts.kept_repair_rounds, ..repair_opts.clone() };
                    let (repaired, more, d) = repair_with_residual(solver, rows_b, b, metric, dm, &more_opts, wks_residual.as_ref())?;
                    if more.iter().any(|r| r.accepted) {
                        res = wks_residual.as_ref().map_or(f64::NAN, |w| w.of(&repaired.map.images));
                        kept_seam = map_seam(&a.mesh, &b.mesh, &repaired.map.images);
                    }
                    (dm, measured) = (repaired, d);
                    rounds.extend(more);
                    timings.push(("kept_repair".to_string(), t.elapsed().as_secs_f64()));
                }
                // The kept map's distortion at the repair samples (unless it was measured, or
                // neither the polish, the refined candidate nor the reverse check's seam rule
                // needs it).
                let needed = opts.refined_sparse || (opts.polish.is_some() && d.zoomout.is_some()) || (opts.reverse_seam.is_finite() && wks_residual.is_some());
                let mut distortion = if metric.is_some() {
                    measured
                } else if needed {
                    mean_distortion(&repair_metric.distortion(rows_b, b.area(), &dm.map.images)?.1)
                } else {
                    f64::NAN
                };
                if let (Some(p), Some(z)) = (&opts.polish, &d.zoomout) {
                    let t = Instant::now();
                    progress("dense stage: transport polish");
                    let from = p.from.min(dm.c_ba.nrows()).min(dm.c_ba.ncols());
                    let c0 = dm.c_ba.as_ref().submatrix(0, 0, from, from).to_owned();
                    let zp = ZoomOutOptions { transport: Some(p.transport), step: if p.step > 0 { p.step } else { z.step }, ..z.clone() };
                    let pm = if p.bidirectional { solver.dense_map_bidirectional(c0, &zp) } else { solver.dense_map_from_with(c0, &zp) };
                    let pd = mean_distortion(&repair_metric.distortion(rows_b, b.area(), &pm.map.images)?.1);
                    let accepted = pd <= p.max_distortion_ratio * distortion && pm.orientation_agreement >= dm.orientation_agreement - p.max_orientation_drop;
                    let seam_after = map_seam(&a.mesh, &b.mesh, &pm.map.images);
                    polish = Some(PolishReport { accepted, distortion_before: distortion, distortion_after: pd, orientation_before: dm.orientation_agreement, orientation_after: pm.orientation_agreement, seam_before: kept_seam, seam_after });
                    if accepted {
                        dm = pm;
                        distortion = pd;
                        kept_seam = seam_after;
                    }
                    timings.push(("transport_polish".to_string(), t.elapsed().as_secs_f64()));
                }
                // (Not for meshes that need the neighbourhood search: the inversion is exact.)
                if let Some(w) = wks_residual.as_ref().filter(|_| (opts.reverse_residual.is_finite() || opts.reverse_seam.is_finite()) && solver.local_search().is_none()) {
                    let kept_residual = w.of(&dm.map.images);
                    let (by_residual, by_seam) = (kept_residual > opts.reverse_residual, kept_seam > opts.reverse_seam);
                    if by_residual || by_seam {
                        let t = Instant::now();
                        progress(&format!("dense stage: WKS residual {kept_residual:.3}, seam {kept_seam:.2}: matching B to A too"));
                        let ropts = CorrespondOptions { reverse_residual: f64::INFINITY, reverse_seam: f64::INFINITY, refined_sparse: false, extension: None, snap: None, landmarks: opts.landmarks.as_ref().map(|l| l.iter().map(|&(i, j)| (j, i)).collect()), ..opts.clone() };
                        let rc = correspond_with(b, a, &ropts, &mut |m: &str| progress(&format!("reverse (B to A): {m}")), rows_b, rows_a)?;
                        if let Some(rd) = rc.dense {
                            let map = VertexMap { images: invert_map(&a.pairs, &rd.map.images, REVERSE_BASIS) };
                            let (r, o) = (w.of(&map.images), orientation_agreement(&a.mesh, &b.mesh, &map.images));
                            let orientation_kept = dm.orientation_agreement;
                            let seam_reversed = map_seam(&a.mesh, &b.mesh, &map.images);
                            let distortion_kept = distortion;
                            let distortion_reversed = mean_distortion(&repair_metric.distortion(rows_b, b.area(), &map.images)?.1);
                            let score_kept = final_score(opts, distortion_kept, orientation_kept, kept_residual, kept_seam);
                            let score_reversed = final_score(opts, distortion_reversed, o, r, seam_reversed);
                            let accepted = reverse_accepts(
                                (by_residual, by_seam),
                                ReverseTerms { residual: kept_residual, orientation: orientation_kept, seam: kept_seam, score: score_kept },
                                ReverseTerms { residual: r, orientation: o, seam: seam_reversed, score: score_reversed },
                            );
                            if accepted {
                                // Its functional maps are the reverse map's, transposed: the
                                // pull-back of A's functions onto B is `c_ab` here.
                                dm = DenseMap { map: map.clone(), c_ba: rd.c_ab, c_ab: rd.c_ba, orientation_agreement: o, zoomout_iterations: rd.zoomout_iterations, timings: rd.timings };
                                distortion = distortion_reversed;
                                res = r;
                            }
                            reverse = Some(ReverseReport { residual_kept: kept_residual, residual_reversed: r, orientation_kept, orientation_reversed: o, distortion_kept, distortion_reversed, seam_kept: kept_seam, seam_reversed, by_residual, by_seam, score_kept, score_reversed, accepted, map, seconds: t.elapsed().as_secs_f64() });
                        }
                        timings.push(("reverse".to_string(), t.elapsed().as_secs_f64()));
                    }
                }
                // The extension: ZoomOut on to a larger basis, from the kept map (after the
                // reverse check, which compares the maps without it and matches without it).
                if let (Some(x), Some(z)) = (&opts.extension, &d.zoomout) {
                    let k_to = x.to.min(ka_all).min(kb_all);
                    if k_to > dm.c_ba.nrows().min(dm.c_ba.ncols()) {
                        let t = Instant::now();
                        progress(&format!("dense stage: ZoomOut on to {k_to} eigenfunctions"));
                        let searched_locally = solver.local_search().is_some();
                        dm = if !x.exact && !searched_locally {
                            solver.extended_local(&dm.c_ba, &dm.map.images, &a.pairs, &b.pairs, k_to, x.step)
                        } else {
                            // Pairs searched in mesh neighbourhoods estimate each step from the
                            // final ZoomOut's subsample: the exact search of every vertex would
                            // cost `O(nA nB k)` a step.
                            let subsample = if x.subsample == 0 && searched_locally { z.subsample } else { x.subsample };
                            solver.extended(&dm.c_ba, &a.pairs, &b.pairs, &ZoomOutOptions { k_end: k_to, step: x.step, subsample, transport: None })
                        };
                        // (Only the refined candidate still needs the distortion.)
                        if opts.refined_sparse && distortion.is_finite() {
                            distortion = mean_distortion(&repair_metric.distortion(rows_b, b.area(), &dm.map.images)?.1);
                        }
                        timings.push(("extension".to_string(), t.elapsed().as_secs_f64()));
                    }
                }
                // The snap: local rigid snapping in space, last (after the reverse check and
                // the extension, which compare and grow the maps without it).
                if let Some(so) = opts.snap.as_ref().filter(|so| so.rounds > 0) {
                    let t = Instant::now();
                    progress(if opts.arap.as_ref().is_some_and(|ao| ao.rounds > 0) { "dense stage: ARAP deformation and local rigid snapping" } else { "dense stage: local rigid snapping" });
                    let mut arap_changed = Vec::new();
                    let mut pre_snap = |images: Vec<usize>| -> Result<Vec<usize>> {
                        let Some(ao) = opts.arap.as_ref().filter(|ao| ao.rounds > 0) else { return Ok(images) };
                        let r = crate::dense::arap::arap(&a.mesh, &b.mesh, &images, ao)?;
                        arap_changed.push(r.images.iter().zip(&images).filter(|(x, y)| x != y).count());
                        Ok(r.images)
                    };
                    let first = pre_snap(dm.map.images.clone())?;
                    let snapped = crate::dense::snap::snap(&a.mesh, &b.mesh, &first, so)?;
                    // Re-projections: the snapped map's pointwise map in the solver's bases,
                    // snapped again.
                    let (mut images, mut reprojected) = (snapped.images, Vec::new());
                    for _ in 0..opts.snap_reprojections {
                        let Some(again) = solver.reproject(&images) else { break };
                        let again = crate::dense::snap::snap(&a.mesh, &b.mesh, &pre_snap(again)?, so)?.images;
                        reprojected.push(again.iter().zip(&images).filter(|(x, y)| x != y).count());
                        images = again;
                    }
                    if arap_changed.first().is_some_and(|&c| c > 0) || snapped.changed.first().is_some_and(|&c| c > 0) || reprojected.iter().any(|&c| c > 0) {
                        if let Some(c_ba) = solver.pullback_fmap(&images, dm.c_ba.nrows(), dm.c_ba.ncols()) {
                            dm.c_ab = c_ba.transpose().to_owned();
                            dm.c_ba = c_ba;
                        }
                        dm.orientation_agreement = orientation_agreement(&a.mesh, &b.mesh, &images);
                        dm.map = VertexMap { images };
                        // (The refined candidate reads the distortion and the residual.)
                        if opts.refined_sparse && distortion.is_finite() {
                            distortion = mean_distortion(&repair_metric.distortion(rows_b, b.area(), &dm.map.images)?.1);
                        }
                        if let Some(w) = wks_residual.as_ref() {
                            res = w.of(&dm.map.images);
                        }
                    }
                    snap_report = Some(SnapReport { changed: snapped.changed, rings: snapped.rings, reprojected, arap_changed, seconds: t.elapsed().as_secs_f64() });
                    timings.push(("snap".to_string(), t.elapsed().as_secs_f64()));
                }
                if opts.refined_sparse {
                    let t = Instant::now();
                    let cand = refined_candidate(a, b, &pa, &pb, &repair_metric.samples, &dm, distortion, opts.sparse.alpha, res, screening[ci].source.is_none())?;
                    sparse.candidates.insert(0, cand);
                    reflected_second(&mut sparse.candidates);
                    timings.push(("refined_sparse".to_string(), t.elapsed().as_secs_f64()));
                }
                chosen = Some(ci);
                dense = Some(dm);
                repair_rounds = rounds;
            }
            Ok(())
        })?;
    }
    Ok(Correspondence { sparse, screening, dense, chosen, repair: repair_rounds, finals, polish, reverse, snap: snap_report, timings })
}

/// Of the maps `(score, seam)`, the one with the shortest seam among those that score below
/// `bound` (ties: the first); None when none does. The choice of
/// [`CorrespondOptions::finish_all_seam`].
/// Checks given matches ([`CorrespondOptions::landmarks`]): at least one, each vertex in range.
fn check_landmarks(l: &[(usize, usize)], na: usize, nb: usize) -> Result<()> {
    if l.is_empty() {
        return Err(Error::InvalidArgument("landmarks: no matches given".into()));
    }
    if let Some((k, &(i, j))) = l.iter().enumerate().find(|(_, &(i, j))| i >= na || j >= nb) {
        return Err(Error::InvalidArgument(format!("landmarks: match {} ({i}, {j}) is out of range: A has {na} vertices, B has {nb} (0-based)", k + 1)));
    }
    Ok(())
}

/// The sparse stage's result when the matches are given: one candidate, labelled
/// orientation-preserving, cost 0.
fn given_matches(l: &[(usize, usize)]) -> MatchResult {
    let candidate = MatchCandidate {
        cost: 0.0,
        orientation: Orientation::Preserving,
        orientation_agreement: 1.0,
        spectral_start: false,
        oriented_start: false,
        descriptor_residual: None,
        dense_refined: false,
        loose_landmarks: false,
        repair_rounds: 0,
        sign_sequence: None,
        pairs: l.to_vec(),
    };
    MatchResult { candidates: vec![candidate], timings: Vec::new(), bnb_nodes: 0, bnb_proven_optimal: false, second_look: false }
}

fn least_torn_below(bound: f64, maps: &[(f64, f64)]) -> Option<usize> {
    (0..maps.len()).filter(|&i| maps[i].0 < bound).min_by(|&x, &y| maps[x].1.total_cmp(&maps[y].1).then(x.cmp(&y)))
}

/// Which map the last resort keeps with [`CorrespondOptions::finish_all_earlier`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Torn {
    Kept,
    /// Index into the maps it finished.
    New(usize),
    /// Index into the maps finished before it and not kept.
    Earlier(usize),
}

/// The least torn (shortest seam) of the kept map (`kept`: score, seam, WKS residual), the
/// `new` maps (score, seam) and the `earlier` maps (score, seam, residual) whose residual is
/// at most `residual_ratio` times the kept one's, among those that score below `slack` times
/// the kept map's score. The kept map always takes part, and wins ties; then the new maps in
/// order, then the earlier ones.
fn least_torn_of_all(kept: (f64, f64, f64), new: &[(f64, f64)], earlier: &[(f64, f64, f64)], slack: f64, residual_ratio: f64) -> Torn {
    let bound = slack * kept.0;
    let mut all = vec![(f64::NEG_INFINITY, kept.1)];
    all.extend_from_slice(new);
    // Earlier maps that raise the residual too much cannot score below any bound.
    all.extend(earlier.iter().map(|&(score, seam, residual)| (if residual > residual_ratio * kept.2 { f64::INFINITY } else { score }, seam)));
    match least_torn_below(bound, &all) {
        Some(i) if i > new.len() => Torn::Earlier(i - 1 - new.len()),
        Some(i) if i > 0 => Torn::New(i - 1),
        _ => Torn::Kept,
    }
}

/// The terms of one map that the reverse check compares (all A to B): WKS residual,
/// orientation agreement, seam and final score.
#[derive(Clone, Copy, Debug)]
struct ReverseTerms {
    residual: f64,
    orientation: f64,
    seam: f64,
    score: f64,
}

/// Whether the reverse check takes the inverted map over the kept one, by the rule of each
/// trigger that ran it (`(by_residual, by_seam)`): by the residual, a lower residual with an
/// orientation agreement at most [`REVERSE_ORIENTATION_DROP`] lower; by the seam, a lower final
/// score and a seam no longer than the kept map's (the check ran because that map was torn).
fn reverse_accepts((by_residual, by_seam): (bool, bool), kept: ReverseTerms, reversed: ReverseTerms) -> bool {
    (by_residual && reversed.residual < kept.residual && reversed.orientation >= kept.orientation - REVERSE_ORIENTATION_DROP)
        || (by_seam && reversed.score < kept.score && reversed.seam <= kept.seam)
}

#[cfg(test)]
mod tests {
    use super::{least_torn_below, least_torn_of_all, reverse_accepts, ReverseTerms, Torn};

    #[test]
    fn the_reverse_check_takes_the_inverted_map_by_its_triggers_rules() {
        let t = |residual, orientation, seam, score| ReverseTerms { residual, orientation, seam, score };
        let kept = t(0.5, 0.9, 1.0, 2.0);
        // By the seam: a lower score, and a seam no longer than the kept map's.
        assert!(reverse_accepts((false, true), kept, t(0.6, 0.5, 0.4, 1.9)));
        assert!(reverse_accepts((false, true), kept, t(0.6, 0.5, 1.0, 1.9)), "an equal seam is taken");
        assert!(!reverse_accepts((false, true), kept, t(0.4, 0.9, 1.2, 1.0)), "a longer seam is refused, however low the score");
        assert!(!reverse_accepts((false, true), kept, t(0.4, 0.9, 0.2, 2.0)), "strictly lower scores only");
        // By the residual: a lower residual, losing at most 0.1 of the orientation agreement.
        assert!(reverse_accepts((true, false), kept, t(0.4, 0.81, 3.0, 9.0)));
        assert!(!reverse_accepts((true, false), kept, t(0.4, 0.79, 0.1, 0.1)), "too much orientation lost");
        assert!(!reverse_accepts((true, false), kept, t(0.5, 0.9, 0.1, 0.1)), "strictly lower residuals only");
        // Both triggers: either rule takes it; neither trigger: nothing is taken.
        assert!(reverse_accepts((true, true), kept, t(0.4, 0.9, 3.0, 9.0)));
        assert!(reverse_accepts((true, true), kept, t(0.6, 0.5, 0.4, 1.9)));
        assert!(!reverse_accepts((false, false), kept, t(0.1, 1.0, 0.0, 0.1)));
    }

    #[test]
    fn the_last_resort_keeps_the_least_torn_of_all_finished_maps() {
        // Kept: score 1, seam 0.5, residual 0.3; slack 1.05, residual ratio 1.05.
        let kept = (1.0, 0.5, 0.3);
        let f = |new: &[(f64, f64)], earlier: &[(f64, f64, f64)]| least_torn_of_all(kept, new, earlier, 1.05, 1.05);
        // A new map that scores lower but is more torn does not replace it.
        assert_eq!(f(&[(0.5, 0.9)], &[]), Torn::Kept);
        assert_eq!(f(&[(0.5, 0.9), (1.04, 0.2)], &[]), Torn::New(1), "within the slack");
        assert_eq!(f(&[(1.06, 0.2)], &[]), Torn::Kept, "beyond the slack");
        assert_eq!(f(&[(0.9, 0.5)], &[]), Torn::Kept, "an equal seam: the kept map wins the tie");
        // An earlier map competes the same way, unless it raises the residual too much.
        assert_eq!(f(&[(0.9, 0.3)], &[(1.02, 0.1, 0.31)]), Torn::Earlier(0));
        assert_eq!(f(&[(0.9, 0.3)], &[(1.02, 0.1, 0.32)]), Torn::New(0), "residual 0.32 > 1.05 x 0.3");
        assert_eq!(f(&[], &[(1.2, 0.1, 0.3), (1.0, 0.4, 0.2)]), Torn::Earlier(1));
        assert_eq!(f(&[], &[]), Torn::Kept);
    }

    #[test]
    fn the_least_torn_of_the_maps_that_score_lower_is_chosen() {
        // (score, seam): the shortest seam overall (index 3) scores above the bound.
        let maps = [(0.5, 0.9), (0.2, 0.6), (0.9, 0.1), (1.5, 0.05), (0.7, 0.6)];
        assert_eq!(least_torn_below(1.0, &maps), Some(2));
        assert_eq!(least_torn_below(0.8, &maps), Some(1), "ties on the seam go to the first");
        assert_eq!(least_torn_below(0.3, &maps), Some(1));
        assert_eq!(least_torn_below(0.2, &maps), None, "strictly lower scores only");
        assert_eq!(least_torn_below(1.0, &[]), None);
    }
}

/// Distances kept per shape by [`correspond`]'s row caches.
const ROW_CACHE_LIMIT: usize = 1 << 24;

/// What the dense set-up thread prepares while the sparse stage runs.
struct Setup<'a> {
    solver: DenseSolver<'a>,
    /// Farthest points of A (the screening's first, the repair's first) and their rows.
    all: SampleMetric,
    /// Seconds to set up the solver and the samples.
    seconds: f64,
    wks: Option<WksResidual<'a>>,
    /// The landmark-free start, screened (None with [`Start::Sparse`]).
    free: Option<Quick>,
}

/// A screened start: its quick map's images of the screening samples, its functional map,
/// the distance rows on B from those images (mesh units) and its screening figures.
struct Quick {
    images: Vec<usize>,
    c_ba: Mat<f64>,
    rows_b: Vec<Vec<f64>>,
    screening: Screening,
}

/// A start taken to the full map: its score terms, the map and its repair rounds.
struct Finished {
    score: f64,
    seam: f64,
    residual: f64,
    distortion: f64,
    dm: DenseMap,
    rounds: Vec<RepairRound>,
    seconds: f64,
}

impl Finished {
    /// The report of this map as the final of start `start` (not yet marked kept).
    fn final_map(&self, start: usize) -> FinalMap {
        FinalMap { start, map: self.dm.map.clone(), distortion: self.distortion, orientation_agreement: self.dm.orientation_agreement, descriptor_residual: self.residual, seam: self.seam, score: self.score, kept: false }
    }
}

/// Screens one start: the fit from `landmarks`, the quick ZoomOut, its orientation agreement
/// and its distortion at the first `ns` samples of `all` (see [`Screening`]).
#[allow(clippy::too_many_arguments)]
fn screen_start(solver: &DenseSolver<'_>, a: &Prepared, b: &Prepared, rows: &dyn DistanceRows, all: &SampleMetric, ns: usize, quick: &ZoomOutOptions, landmarks: &[(usize, usize)], source: Option<usize>, loose_times: Option<&[f64]>) -> Result<Quick> {
    let (samples, rows_a) = (&all.samples[..ns], &all.rows[..ns]);
    let sb = 1.0 / b.area().sqrt();
    let c0 = match loose_times {
        Some(t) => solver.fit_at_times(landmarks, t)?,
        None => solver.fit(landmarks)?,
    };
    let z = solver.zoomout(&c0, quick);
    let images: Vec<usize> = samples.iter().map(|&s| z.images[s]).collect();
    let rows_b = rows.rows_each(&images)?;
    let (mut sum, mut cnt) = (0.0, 0usize);
    for i in 0..ns {
        for j in i + 1..ns {
            let (x, y) = (rows_a[i][samples[j]], rows_b[i][images[j]] * sb);
            if x.is_finite() && y.is_finite() {
                sum += (x - y).abs();
                cnt += 1;
            }
        }
    }
    let screening = Screening {
        source,
        loose: loose_times.is_some(),
        orientation_agreement: orientation_agreement(&a.mesh, &b.mesh, &z.images),
        distortion: if cnt > 0 { sum / cnt as f64 } else { f64::INFINITY },
        support: f64::INFINITY,
    };
    Ok(Quick { images, c_ba: z.c_ba, rows_b, screening })
}

/// One start to the full map from its quick functional map `c0`: ZoomOut, the repair (with
/// `metric`), and the final score (see [`Correspondence::chosen`]).
#[allow(clippy::too_many_arguments)]
fn finish_start(solver: &DenseSolver<'_>, b: &Prepared, rows: &dyn DistanceRows, metric: Option<&SampleMetric>, repair_opts: &RepairOptions, wks: Option<&WksResidual<'_>>, opts: &CorrespondOptions, c0: Mat<f64>) -> Result<Finished> {
    let t = Instant::now();
    let mut dm = solver.dense_map_from(c0);
    let mut rounds = Vec::new();
    let mut distortion = 0.0;
    if let Some(metric) = metric {
        (dm, rounds, distortion) = repair_with_residual(solver, rows, b, metric, dm, repair_opts, wks)?;
    }
    let seconds = t.elapsed().as_secs_f64();
    // Less distortion wins; a map that turns faces over pays for it.
    let residual = wks.map_or(f64::NAN, |w| w.of(&dm.map.images));
    let seam = map_seam(solver.shapes().0.mesh, &b.mesh, &dm.map.images);
    let score = final_score(opts, distortion, dm.orientation_agreement, residual, seam);
    Ok(Finished { score, seam, residual, distortion, dm, rounds, seconds })
}

/// [`repair`] of `dm` (A to B), with its residual test by the WKS residual `wks` when given
/// (see [`RepairOptions::residual_ratio`]).
fn repair_with_residual(solver: &DenseSolver<'_>, rows: &dyn DistanceRows, b: &Prepared, metric: &SampleMetric, dm: DenseMap, repair_opts: &RepairOptions, wks: Option<&WksResidual<'_>>) -> Result<(DenseMap, Vec<RepairRound>, f64)> {
    let res = wks.map(|w| move |images: &[usize]| w.of(images));
    repair(solver, rows, b.area(), metric, dm, repair_opts, res.as_ref().map(|f| f as &dyn Fn(&[usize]) -> f64))
}

/// The seam of the map `images` from `a` to `b` ([`crate::dense::seam::seam_length`] with
/// [`crate::dense::seam::SEAM_STRETCH`]), as every step of [`correspond`] measures it.
fn map_seam(a: &Mesh, b: &Mesh, images: &[usize]) -> f64 {
    crate::dense::seam::seam_length(a, b, images, crate::dense::seam::SEAM_STRETCH)
}

/// The final score of a finished map (lower is better): its mean `distortion` at the repair
/// samples over its orientation agreement to [`CorrespondOptions::final_orientation_power`],
/// times its WKS `residual` (when finite) to `final_residual_power`, times its `seam`
/// (at least `final_seam_floor`) to `final_seam_power`.
fn final_score(opts: &CorrespondOptions, distortion: f64, orientation_agreement: f64, residual: f64, seam: f64) -> f64 {
    let mut score = oriented_distortion(distortion, orientation_agreement, opts.final_orientation_power);
    if residual.is_finite() {
        score *= residual.max(1e-300).powf(opts.final_residual_power);
    }
    if opts.final_seam_power != 0.0 {
        score *= seam.max(opts.final_seam_floor).max(1e-300).powf(opts.final_seam_power);
    }
    score
}

/// The dense map `dm` (A to B) as a sparse candidate at `samples` (vertices of A): pairs
/// `(s, images[s])`. Its cost is the seed's `dis(p) = b^T p + alpha p^T Q p` at those pairs:
/// `p^T Q p` is the sum over ordered pairs of samples of `|d_A - d_B|` (geodesic, over
/// sqrt(area)), that is `distortion * n (n - 1)` for the mean `distortion` at the samples;
/// `b` is the L2 distance between the WKS (16 energies, in the leading eigenpairs `pa`, `pb`,
/// area-normalised) of each sample and of its image, over the mean such distance from the
/// samples to every vertex of B. Orientation and its agreement are the dense map's (share of
/// A's area whose faces keep their orientation).
#[allow(clippy::too_many_arguments)]
fn refined_candidate(a: &Prepared, b: &Prepared, pa: &Eigenpairs, pb: &Eigenpairs, samples: &[usize], dm: &DenseMap, distortion: f64, alpha: f64, residual: f64, landmark_free: bool) -> Result<MatchCandidate> {
    let (na, nb) = (pa.area_normalized(a.area()), pb.area_normalized(b.area()));
    let (e, sigma) = crate::descriptors::default_wks_energies(&na.values, 16)?;
    let wa = crate::descriptors::wks(&na, &e, sigma, true)?;
    let wb = crate::descriptors::wks(&nb, &e, sigma, true)?;
    let dist = |v: usize, w: usize| (0..wa.ncols()).map(|j| (wa[(v, j)] - wb[(w, j)]).powi(2)).sum::<f64>().sqrt();
    let nbv = b.mesh.num_vertices();
    let mean = (samples.iter().map(|&v| (0..nbv).map(|w| dist(v, w)).sum::<f64>()).sum::<f64>() / (samples.len() * nbv).max(1) as f64).max(1e-300);
    let pairs: Vec<(usize, usize)> = samples.iter().map(|&v| (v, dm.map.images[v])).collect();
    let n = pairs.len() as f64;
    let linear: f64 = pairs.iter().map(|&(v, w)| dist(v, w) / mean).sum();
    let agreement = dm.orientation_agreement;
    Ok(MatchCandidate {
        cost: linear + alpha * distortion * n * (n - 1.0),
        orientation: if agreement >= 0.5 { Orientation::Preserving } else { Orientation::Reversing },
        orientation_agreement: agreement,
        spectral_start: landmark_free,
        oriented_start: false,
        descriptor_residual: residual.is_finite().then_some(residual),
        dense_refined: true,
        loose_landmarks: false,
        repair_rounds: 0,
        sign_sequence: None,
        pairs,
    })
}
