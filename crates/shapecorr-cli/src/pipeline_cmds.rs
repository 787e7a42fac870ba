//! `match`, `eval` and `bench`: the correspondence pipeline, its evaluation with the standard
//! protocol, and the benchmark over a dataset.

use anyhow::{bail, Context, Result};
use serde_json::json;
use shapecorr::correspond::{correspond, CorrespondOptions, Correspondence, DistanceRowsMethod, ExtensionOptions, PolishOptions, Prepared, Start, HEAT_TIME_FACTOR, SNAP_REPROJECTIONS};
use shapecorr::dense::arap::ArapOptions;
use shapecorr::dense::snap::SnapOptions;
use shapecorr::dense::transport::TransportOptions;
use shapecorr::dense::{DenseOptions, ZoomOutOptions};
use shapecorr::eval::{self, ErrorStats, Evaluation, GroundTruth, MapFile};
use shapecorr::matching::pipeline::{DescriptorKind, Metric};
use shapecorr::matching::{Constraint, MatchOptions, Orientation, OrientationTest, Polish, RelaxedOptions, SecondLook};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options shared by `match` and `bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct PipelineArgs {
    /// Write the sparse matches only (no map.txt / fmap.npy); --sparse-refine says how they
    /// are finished.
    #[arg(long)]
    pub sparse: bool,
    /// With --sparse: how the sparse matches are finished. dense: the seed's candidates (at
    /// most 32 points) seed a light dense stage (by default without the transport polish, the
    /// reverse check and the kept map's further repair round: --transport-iterations 0,
    /// --reverse-residual inf, --reverse-seam inf, --kept-repair-rounds 0 unless given), whose
    /// map at the --fine farthest points of A is the first candidate; the dense map itself is
    /// not written. spectral: the seed's candidates at --fine points, each
    /// polished through a functional map fitted to its matches (quick ZoomOut), with repair and
    /// a second look.
    #[arg(long, default_value = "dense", value_parser = ["dense", "spectral"])]
    pub sparse_refine: String,
    /// Metric of the quadratic term: geodesic | diffusion
    #[arg(long, default_value = "geodesic")]
    pub metric: String,
    /// Descriptor of the linear term: hks | wks | hist-geodesic | hist-diffusion | eigsign
    #[arg(long, default_value = "wks")]
    pub descriptor: String,
    /// Weight of the quadratic (metric) term.
    #[arg(long, default_value_t = 1.0)]
    pub alpha: f64,
    /// Points of A solved exactly by branch and bound.
    #[arg(long, default_value_t = 10)]
    pub coarse: usize,
    /// Points of A in the sparse output (default 64 with --sparse; 32 when the sparse matches
    /// only seed the dense map, which measured as accurate and faster). The sparse hierarchy
    /// ends there, except with --sparse --sparse-refine dense, where it ends at 32 at most (64
    /// measured worse and slower there) and the first candidate is the light dense map at
    /// the --fine farthest points of A.
    #[arg(long)]
    pub fine: Option<usize>,
    /// bijective (each point of B used at most once) | surjective (points of B may repeat)
    #[arg(long, default_value = "bijective")]
    pub constraint: String,
    /// Ranked sparse correspondences written to candidates.json (the dense stage screens up to
    /// 4 of them and the landmark-free start).
    #[arg(long, default_value_t = 2)]
    pub candidates: usize,
    /// Sparse stage: do not refine the spectral start (the samples' images under the
    /// landmark-free, orientation-aware functional map) beside the branch-and-bound solutions.
    #[arg(long)]
    pub no_spectral_start: bool,
    /// Sparse stage (spectral polish): do not add the oriented start's candidate (the spectral
    /// start's own images polished with the orientation term, labelled by its quick dense
    /// map's face orientation)
    #[arg(long)]
    pub no_oriented_start: bool,
    /// Sparse stage: how candidates are labelled orientation-preserving or -reversing:
    /// spectral (a functional map fitted to the matches commutes with the orientation
    /// operators, or anti-commutes) | triples (local triples of matched points)
    #[arg(long, default_value = "spectral")]
    pub orientation_test: String,
    /// Sparse stage: how candidates reach vertices: spectral (a functional map fitted to the
    /// matches, quick ZoomOut) | metric (each point to the vertex that minimises its share of
    /// dis, as in the seed)
    #[arg(long, default_value = "spectral")]
    pub polish: String,
    /// Sparse stage: repair rounds after the spectral polish (inconsistent matches dropped, the
    /// map refitted to the rest, kept when dis decreases; 0: off).
    #[arg(long, default_value_t = MatchOptions::default().repair_rounds)]
    pub sparse_repair_rounds: usize,
    /// Dense pipeline: let its sparse stage use the spectral start, polish and repair (otherwise
    /// the seed's candidates seed the dense stage).
    #[arg(long)]
    pub spectral_sparse: bool,
    /// Dense pipeline: do not put the dense map, sampled at the repair samples (64 farthest
    /// points of A), first in sparse.txt and candidates.json; the sparse stage's candidates
    /// alone are written.
    #[arg(long)]
    pub no_refined_sparse: bool,
    /// Sparse stage: vertices of A that estimate the quick ZoomOut of the spectral start and
    /// polish (and carry the descriptor residual).
    #[arg(long, default_value_t = MatchOptions::default().quick_subsample)]
    pub sparse_subsample: usize,
    /// Sparse stage: partial-flip repair radius (units of sqrt(area)): a preserving candidate
    /// is refitted without the samples it sends within this distance of where a reversing
    /// candidate sends them, and replaced when that lowers dis (0: off).
    #[arg(long, default_value_t = MatchOptions::default().unflip_radius)]
    pub unflip_radius: f64,
    /// Sparse stage: partial-flip refits in a row (each from the previous one while dis decreases).
    #[arg(long, default_value_t = MatchOptions::default().unflip_rounds)]
    pub unflip_rounds: usize,
    /// Sparse stage (spectral polish): a second look when the cheapest candidate costs less
    /// than this share of the first-ranked one: more coarse solutions (--second-look-starts)
    /// and the cheapest undecided reversing candidates polished with the orientation term
    /// (--second-look-oriented) join the candidates (0: off). Default 0.9 with --sparse
    /// --sparse-refine spectral; off when a dense stage runs, whose sparse stage keeps the
    /// seed's candidates (and with --spectral-sparse was measured without it).
    #[arg(long)]
    pub second_look_ratio: Option<f64>,
    /// Sparse stage: coarse branch-and-bound solutions added by a second look.
    #[arg(long, default_value_t = SecondLook::default().starts)]
    pub second_look_starts: usize,
    /// Sparse stage: reversing candidates (orientation agreement at least 0.3) polished again
    /// with the orientation term by a second look.
    #[arg(long, default_value_t = SecondLook::default().oriented)]
    pub second_look_oriented: usize,
    /// Sparse stage: repair rounds of the candidates a second look makes (0 measured as good
    /// as 2 and faster).
    #[arg(long, default_value_t = SecondLook::default().repair_rounds)]
    pub second_look_repair_rounds: usize,
    /// Sparse stage: reversing candidates (any agreement) that a second look polishes with
    /// loose landmarks (heat kernel maps at --second-look-loose-time only) and the
    /// orientation term; the cheapest result is kept (0: off). A front/back flip of a human
    /// becomes the direct map this way.
    #[arg(long, default_value_t = SecondLook::default().loose)]
    pub second_look_loose: usize,
    /// Sparse stage: the diffusion time of the loose landmarks (units of the area).
    #[arg(long, default_value_t = SecondLook::default().loose_time)]
    pub second_look_loose_time: f64,
    /// Sparse stage: a loose-landmark candidate is ranked first only if it costs at most this
    /// many times the first candidate of the ranking without it.
    #[arg(long, default_value_t = SecondLook::default().loose_cost_ratio)]
    pub second_look_loose_ratio: f64,
    /// Sparse stage: distinct coarse branch-and-bound solutions refined (at least --candidates).
    #[arg(long, default_value_t = MatchOptions::default().coarse_starts)]
    pub coarse_starts: usize,
    /// Sparse stage: relax-and-project rounds per level of the hierarchy.
    #[arg(long, default_value_t = MatchOptions::default().relaxed.rounds)]
    pub relaxed_rounds: usize,
    /// Sparse stage: L-BFGS iterations per relax-and-project round.
    #[arg(long, default_value_t = MatchOptions::default().relaxed.iterations)]
    pub relaxed_iterations: usize,
    /// Sparse stage: a preserving candidate whose dense descriptor residual is below this share
    /// of the cheapest preserving candidate's is ranked first (0: by cost alone).
    #[arg(long, default_value_t = MatchOptions::default().residual_switch)]
    pub residual_switch: f64,
    /// Eigenpairs of the sparse stage's descriptors.
    #[arg(long, default_value_t = 50)]
    pub k_sparse: usize,
    /// Eigenpairs per shape for the dense stage (ZoomOut's final basis size).
    #[arg(short, long, default_value_t = 100)]
    pub k: usize,
    /// Basis size of the initial functional map.
    #[arg(long, default_value_t = DenseOptions::default().k_fit)]
    pub k_fit: usize,
    /// Weight of the Laplacian-commutativity term of the functional map fit.
    #[arg(long, default_value_t = DenseOptions::default().mu_lap)]
    pub mu_lap: f64,
    /// Weight of the orientation-preserving term of the functional map fit (0: off).
    #[arg(long, default_value_t = DenseOptions::default().mu_orient)]
    pub mu_orient: f64,
    /// Weight of the descriptor-commutativity term of the functional map fit (0: off).
    #[arg(long, default_value_t = DenseOptions::default().mu_dcomm)]
    pub mu_dcomm: f64,
    /// WKS descriptors in the functional map fit (0: none).
    #[arg(long, default_value_t = DenseOptions::default().wks_count)]
    pub wks: usize,
    /// Heat kernel map times from each sparse match (units of the area; comma separated;
    /// "none" for no landmark descriptors).
    #[arg(long, default_value = "0.002,0.01")]
    pub landmark_times: String,
    /// Weight of the landmark descriptors against the WKS ones.
    #[arg(long, default_value_t = DenseOptions::default().landmark_weight)]
    pub landmark_weight: f64,
    /// Start of the dense map: auto (screen the landmark-free fit and each sparse candidate's),
    /// free (landmark-free fit only) or sparse (the first sparse candidate's landmarks).
    #[arg(long, default_value = "auto")]
    pub start: String,
    /// With --start auto: a start with landmarks replaces the landmark-free one only when its
    /// distortion is below this share of the landmark-free map's.
    #[arg(long, default_value_t = shapecorr::correspond::LANDMARK_RATIO)]
    pub landmark_ratio: f64,
    /// With --start auto: how the first start is chosen among the screened quick maps:
    /// orientation (the highest orientation agreement) or ranks (the ranks by distortion and
    /// support, then --landmark-ratio).
    #[arg(long, default_value = "ranks")]
    pub start_choice: String,
    /// The final maps are compared by sample distortion over orientation agreement to this
    /// power (the lowest is kept).
    #[arg(long, default_value_t = CorrespondOptions::default().final_orientation_power)]
    pub final_power: i32,
    /// ... times the WKS residual of each final map to this power (0: not used).
    #[arg(long, default_value_t = CorrespondOptions::default().final_residual_power)]
    pub final_residual_power: f64,
    /// ... times the seam length of each final map (edges of A torn apart on B, units of
    /// sqrt(area)), floored at --final-seam-floor, to this power (0: not used).
    #[arg(long, default_value_t = CorrespondOptions::default().final_seam_power)]
    pub final_seam_power: f64,
    #[arg(long, default_value_t = CorrespondOptions::default().final_seam_floor)]
    pub final_seam_floor: f64,
    /// When the kept map's orientation agreement is below this, more screened starts are
    /// finished too (0: never) ...
    #[arg(long, default_value_t = CorrespondOptions::default().retry_orientation)]
    pub retry_orientation: f64,
    /// ... and one replaces it when it is more direct by more than this and scores lower.
    #[arg(long, default_value_t = CorrespondOptions::default().retry_margin)]
    pub retry_margin: f64,
    /// ... or when the kept map's seam length is above this (inf: never for the seam) ...
    #[arg(long, default_value_t = CorrespondOptions::default().retry_seam)]
    pub retry_seam: f64,
    /// ... or when the kept map's repair rejected a candidate whose orientation agreement fell
    /// by more than this (a part it turned over; inf: never for that) ...
    #[arg(long, default_value_t = CorrespondOptions::default().retry_turned)]
    pub retry_turned: f64,
    /// ... and a retried map replaces it only when its WKS residual is at most this times the
    /// kept map's.
    #[arg(long, default_value_t = CorrespondOptions::default().retry_residual_ratio)]
    pub retry_residual_ratio: f64,
    /// ... at most this many, those with the lowest screened score (distortion over orientation
    /// agreement to --final-power), in parallel (0: every distinct screened start).
    #[arg(long, default_value_t = CorrespondOptions::default().retry_starts)]
    pub retry_starts: usize,
    /// ... and only those whose screened score is below this times the kept map's start's
    /// (inf: no such test).
    #[arg(long, default_value_t = CorrespondOptions::default().retry_screen_ratio)]
    pub retry_screen_ratio: f64,
    /// Residual retry: when the kept map's WKS residual is above this times the lowest residual of the maps finished, more screened starts (loose ones too) are finished; one replaces it when its residual and score are lower (inf: off)
    #[arg(long, default_value_t = CorrespondOptions::default().residual_gap)]
    pub residual_gap: f64,
    /// The most starts the residual retry finishes (0: all)
    #[arg(long, default_value_t = CorrespondOptions::default().residual_gap_starts)]
    pub residual_gap_starts: usize,
    /// When the map kept after that still has a seam longer than this (units of sqrt(area))
    /// and an orientation agreement below --finish-all-orientation, every distinct screened
    /// start not finished yet is finished too; of those that score lower (within
    /// --finish-all-slack), the one with the shortest seam replaces it (inf: never). Default
    /// 0.25; 0.5 with --sparse.
    #[arg(long)]
    pub finish_all_seam: Option<f64>,
    /// See --finish-all-seam (a share of the area; 2: any agreement).
    #[arg(long, default_value_t = CorrespondOptions::default().finish_all_orientation)]
    pub finish_all_orientation: f64,
    /// See --finish-all-seam: the maps that may replace the kept one score below this times
    /// its score (1: lower only).
    #[arg(long, default_value_t = CorrespondOptions::default().finish_all_slack)]
    pub finish_all_slack: f64,
    /// At most this many more starts for --finish-all-seam, by their screened score (0: all).
    #[arg(long, default_value_t = CorrespondOptions::default().finish_all_starts)]
    pub finish_all_starts: usize,
    /// With --finish-all-seam, keep the least torn of the new maps that score within
    /// --finish-all-slack, however torn, instead of the least torn of every finished map that
    /// does (the kept one included, so that a replacing map is less torn, and those finished
    /// before if their WKS residual is at most --retry-residual-ratio times the kept map's).
    /// Always so with --sparse.
    #[arg(long)]
    pub no_finish_all_earlier: bool,
    /// Dense stage: the cheapest sparse candidates labelled reversing that are screened again
    /// with loose landmarks (heat kernel maps at `--loose-time` only; the orientation term
    /// then turns a front/back flip into the direct map); the best of them that keeps the
    /// orientation may be taken to the full map too (see --loose-screen-ratio); 0: none.
    #[arg(long, default_value_t = CorrespondOptions::default().loose_starts)]
    pub loose_starts: usize,
    /// Heat time of the loose starts' landmarks (units of area).
    #[arg(long, default_value_t = CorrespondOptions::default().loose_time)]
    pub loose_time: f64,
    /// The best loose start is finished only when its screened score is below this times the
    /// chosen start's, and kept only when it scores lower without raising the WKS residual by
    /// more than --retry-residual-ratio (inf: finished whenever one keeps the orientation).
    #[arg(long, default_value_t = CorrespondOptions::default().loose_screen_ratio)]
    pub loose_screen_ratio: f64,
    /// Reverse check: when the kept map's WKS residual is above this, B is also matched to A
    /// and that map, inverted, replaces the kept one if its WKS residual is lower (and its
    /// orientation agreement at most 0.1 lower). inf: off. Default 0.5; inf with --sparse.
    #[arg(long)]
    pub reverse_residual: Option<f64>,
    /// Reverse check for torn maps: when the kept map's seam is longer than this, B is matched
    /// to A too, and the inverted map replaces the kept one when its final score is lower and
    /// its seam no longer (`inf`: off). Default 0.5; inf with --sparse.
    #[arg(long)]
    pub reverse_seam: Option<f64>,
    /// Geodesic distance rows of every stage: fmm (fast marching) or heat (the heat method:
    /// faster, with different errors; see "Heat-method distance rows" in the README). Default
    /// fmm with --sparse --sparse-refine spectral and heat otherwise (the more accurate of the
    /// two in each, as measured). Farthest point sampling and the evaluation always use fast marching.
    #[arg(long)]
    pub rows: Option<String>,
    /// With --rows heat: the heat step's time, in units of the squared mean edge length.
    #[arg(long, default_value_t = HEAT_TIME_FACTOR)]
    pub heat_time_factor: f64,
    /// Skip ZoomOut (use the pointwise map of the fitted functional map).
    #[arg(long)]
    pub no_zoomout: bool,
    /// Rounds of the repair of inconsistent parts after ZoomOut (0: off): samples whose
    /// geodesic distances disagree are dropped, the rest become landmarks of a new map.
    #[arg(long, default_value_t = shapecorr::dense::repair::RepairOptions::default().rounds)]
    pub repair_rounds: usize,
    /// Further repair rounds for the kept map alone (after the final choice, when its last
    /// round was accepted; 0: none). Default 1; 0 with --sparse.
    #[arg(long)]
    pub kept_repair_rounds: Option<usize>,
    /// Repair: a sample is inconsistent above this many times the median distortion.
    #[arg(long, default_value_t = shapecorr::dense::repair::RepairOptions::default().outlier_factor)]
    pub repair_factor: f64,
    /// Repair: a candidate replaces the map only when its WKS residual is at most this times
    /// the map's, or its seam is no longer than the map's (inf: not tested).
    #[arg(long, default_value_t = shapecorr::dense::repair::RepairOptions::default().residual_ratio)]
    pub repair_residual_ratio: f64,
    /// Repair: the residual test rejects a candidate even when it shortens the seam (by
    /// default only candidates that also lengthen it are rejected).
    #[arg(long)]
    pub repair_residual_any_seam: bool,
    /// Do not also finish the landmark-free start when a start with landmarks is chosen.
    #[arg(long)]
    pub no_free_final: bool,
    /// Repair: basis size where ZoomOut starts from the landmark map.
    #[arg(long, default_value_t = shapecorr::dense::repair::RepairOptions::default().k_start)]
    pub repair_k_start: usize,
    /// Repair: weight of the landmark distances in the anchored second candidate, made when
    /// the first one turns a part over (0, the default: off; measured worse with 30, see
    /// "Dense map", step 6, in the README).
    #[arg(long, default_value_t = shapecorr::dense::repair::RepairOptions::default().anchor_weight)]
    pub repair_anchor_weight: f64,
    /// Repair: the anchored candidate's ZoomOut uses the landmark distances below this many
    /// functions.
    #[arg(long, default_value_t = shapecorr::dense::repair::RepairOptions::default().anchor_until)]
    pub repair_anchor_until: usize,
    /// Repair: the anchored candidate is made when the first candidate's orientation
    /// agreement is more than this below the repaired map's.
    #[arg(long, default_value_t = shapecorr::dense::repair::RepairOptions::default().anchor_trigger)]
    pub repair_anchor_trigger: f64,
    /// How a repair round starts its candidate: `embedding` (nearest neighbours by geodesic
    /// distances to the consistent samples, then ZoomOut from --repair-k-start) or `fit` (a
    /// functional map fitted with them as landmarks, then ZoomOut).
    #[arg(long, default_value = "embedding")]
    pub repair_start: String,
    /// Screened starts taken to the full dense map; the least distorted result is kept
    /// (measured on 35 TOSCA_r pairs: 2 starts 5.40 against 1 start 5.70, mean error x100,
    /// at twice the cost, and worse on 5 pairs; see the README).
    #[arg(long, default_value_t = 1)]
    pub final_candidates: usize,
    /// ZoomOut basis growth per iteration.
    #[arg(long, default_value_t = 5)]
    pub zoomout_step: usize,
    /// Vertices of A (farthest points) that estimate ZoomOut's intermediate maps (0: all).
    #[arg(long, default_value_t = ZoomOutOptions::default().subsample)]
    pub zoomout_subsample: usize,
    /// Sinkhorn iterations of the last step's entropic-transport pointwise maps (0: no
    /// transport polish); see "Dense map", step 8, in the README. Default 5; 0 with --sparse.
    #[arg(long)]
    pub transport_iterations: Option<usize>,
    /// Nearest points of B over which each vertex of A spreads its mass in that transport.
    #[arg(long, default_value_t = TransportOptions::default().neighbours)]
    pub transport_neighbours: usize,
    /// Entropy of that transport, relative to the median spread of the neighbours' squared
    /// distances.
    #[arg(long, default_value_t = TransportOptions::default().epsilon)]
    pub transport_epsilon: f64,
    /// Weight of B's marginal in that transport: 1 balanced, 0 nearest neighbours.
    #[arg(long, default_value_t = TransportOptions::default().relax)]
    pub transport_relax: f64,
    /// Functions (on each side) of the kept functional map that the transport polish starts
    /// its ZoomOut from.
    #[arg(long, default_value_t = PolishOptions::default().from)]
    pub polish_from: usize,
    /// Functions the transport polish's ZoomOut adds per iteration (0: --zoomout-step's).
    #[arg(long, default_value_t = PolishOptions::default().step)]
    pub polish_step: usize,
    /// The transport polish's ZoomOut from A to B only (the default before the seventh session
    /// of 2026-12-18; use with --polish-step 5 for the polish of then), instead of both
    /// ways (each iteration fitting the functional maps of the map from A to B and of the map
    /// from B to A, and going on with their mean).
    #[arg(long)]
    pub polish_one_sided: bool,
    /// The extension: after the reverse check, ZoomOut goes on from the kept map
    /// (nearest-neighbour maps, sought near the images of the step before unless
    /// --extend-exact) up to this many eigenfunctions, which are then computed for each shape;
    /// 0 (the default) or at most -k: off. See "Extension" in the README for its measured gain
    /// and cost.
    #[arg(long, default_value_t = 0)]
    pub extend_to: usize,
    /// The extension's basis growth per iteration.
    #[arg(long, default_value_t = ExtensionOptions::default().step)]
    pub extend_step: usize,
    /// With --extend-exact: vertices of A (farthest in space) that estimate the extension's
    /// intermediate functional maps; 0: every vertex.
    #[arg(long, default_value_t = ExtensionOptions::default().subsample)]
    pub extend_subsample: usize,
    /// The extension's pointwise maps by the exact nearest neighbour among all of B, instead
    /// of a search near each vertex's image of the step before and near its cell seed's exact
    /// image (the default: the same mean errors on the benchmarks at a third of the stage's
    /// time). Pairs above --exact-nn-max always take exact steps on the ZoomOut subsample.
    #[arg(long)]
    pub extend_exact: bool,
    /// The last step: rounds of local rigid snapping in space (each vertex's patch of A placed
    /// rigidly onto its images, the vertex moved to the vertex of B near its image that best
    /// fits that placement, in position and normal; see "Dense map", step 11, in the README).
    /// Default 8 (0 with --sparse); 0: off.
    #[arg(long)]
    pub snap_rounds: Option<usize>,
    /// The snap's patches on A: edges around each vertex, at 5,000 vertices (scaled by the
    /// square root of the vertex count).
    #[arg(long, default_value_t = SnapOptions::default().patch_rings)]
    pub snap_patch_rings: usize,
    /// The snap's search on B: edges around each current image, at 5,000 vertices (scaled by
    /// the square root of the vertex count).
    #[arg(long, default_value_t = SnapOptions::default().search_rings)]
    pub snap_search_rings: usize,
    /// The snap's weight of the normals in its search, in units of B's area (0: positions only).
    #[arg(long, default_value_t = SnapOptions::default().normal_weight)]
    pub snap_normal_weight: f64,
    /// Re-projections after the snap: the snapped map's functional map (in the -k bases), its
    /// pointwise map by nearest neighbours, snapped again (see "Dense map", step 12, in the
    /// README); 0: the snap alone.
    #[arg(long, default_value_t = SNAP_REPROJECTIONS)]
    pub snap_reprojections: usize,
    /// Before each snap: rounds of an as-rigid-as-possible deformation of A onto its images,
    /// each image then sought near its deformed vertex (see "Dense map", step 11a, in the
    /// README); 0: off. Runs only where the snap runs.
    #[arg(long, default_value_t = ArapOptions::default().rounds)]
    pub arap_rounds: usize,
    /// The ARAP step's pull towards the images against its rigidity, at 5,000 vertices (scaled
    /// by 5,000 over A's vertex count).
    #[arg(long, default_value_t = ArapOptions::default().data_weight)]
    pub arap_weight: f64,
    /// Pairs whose vertex counts multiply to more than this take the maps of every vertex from
    /// a search in mesh neighbourhoods (cells of A, balls on B around the cells' images)
    /// instead of the exact search over all of B; see "Meshes of more than 100k vertices" in the
    /// README.
    #[arg(long, default_value_t = DenseOptions::default().exact_nn_max)]
    pub exact_nn_max: usize,
}

impl PipelineArgs {
    /// The defaults of `match`, as the demo uses them.
    pub fn default_for_demo() -> PipelineArgs {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct W {
            #[command(flatten)]
            p: PipelineArgs,
        }
        W::parse_from(["demo"]).p
    }

    fn options(&self) -> Result<CorrespondOptions> {
        // Numbers the user gives: never NaN; weights, ratios and radii not negative (infinity
        // is allowed where it means "no limit").
        let numbers = [
            ("--alpha", self.alpha, true),
            ("--unflip-radius", self.unflip_radius, true),
            ("--residual-switch", self.residual_switch, true),
            ("--second-look-ratio", self.second_look_ratio(), true),
            ("--second-look-loose-time", self.second_look_loose_time, true),
            ("--second-look-loose-ratio", self.second_look_loose_ratio, true),
            ("--mu-lap", self.mu_lap, true),
            ("--mu-orient", self.mu_orient, true),
            ("--mu-dcomm", self.mu_dcomm, true),
            ("--landmark-weight", self.landmark_weight, true),
            ("--snap-normal-weight", self.snap_normal_weight, true),
            ("--landmark-ratio", self.landmark_ratio, true),
            ("--final-residual-power", self.final_residual_power, false),
            ("--retry-orientation", self.retry_orientation, false),
            ("--retry-margin", self.retry_margin, false),
            ("--final-seam-power", self.final_seam_power, false),
            ("--final-seam-floor", self.final_seam_floor, true),
            ("--retry-seam", self.retry_seam, true),
            ("--retry-turned", self.retry_turned, true),
            ("--retry-residual-ratio", self.retry_residual_ratio, true),
            ("--retry-screen-ratio", self.retry_screen_ratio, true),
            ("--residual-gap", self.residual_gap, true),
            ("--finish-all-seam", self.finish_all_seam(), true),
            ("--finish-all-orientation", self.finish_all_orientation, true),
            ("--finish-all-slack", self.finish_all_slack, true),
            ("--loose-time", self.loose_time, true),
            ("--loose-screen-ratio", self.loose_screen_ratio, true),
            ("--reverse-residual", self.reverse_residual(), true),
            ("--reverse-seam", self.reverse_seam(), true),
            ("--transport-epsilon", self.transport_epsilon, true),
            ("--transport-relax", self.transport_relax, true),
            ("--repair-factor", self.repair_factor, true),
            ("--repair-residual-ratio", self.repair_residual_ratio, true),
            ("--repair-anchor-weight", self.repair_anchor_weight, true),
            ("--repair-anchor-trigger", self.repair_anchor_trigger, false),
        ];
        if self.sparse && self.no_refined_sparse {
            bail!("--no-refined-sparse does not apply with --sparse (its first candidate is the refined one; --sparse-refine spectral for the sparse stage alone)");
        }
        for (name, v, nonnegative) in numbers {
            if v.is_nan() || (nonnegative && v < 0.0) {
                bail!("{name} must be a number{}, got {v}", if nonnegative { " >= 0" } else { "" });
            }
        }
        for (name, t) in [("--loose-time", self.loose_time), ("--second-look-loose-time", self.second_look_loose_time), ("--heat-time-factor", self.heat_time_factor)] {
            if !(t > 0.0 && t.is_finite()) {
                bail!("{name} must be a positive heat time, got {t}");
            }
        }
        let descriptor = match self.descriptor.as_str() {
            "hks" => DescriptorKind::Hks,
            "wks" => DescriptorKind::Wks,
            "hist-geodesic" => DescriptorKind::HistGeodesic,
            "hist-diffusion" => DescriptorKind::HistDiffusion,
            "eigsign" => DescriptorKind::EigSign,
            o => bail!("unknown --descriptor '{o}': hks, wks, hist-geodesic, hist-diffusion or eigsign"),
        };
        let metric = match self.metric.as_str() {
            "geodesic" => Metric::Geodesic,
            "diffusion" => Metric::Diffusion,
            o => bail!("unknown --metric '{o}': geodesic or diffusion"),
        };
        let constraint = match self.constraint.as_str() {
            "bijective" => Constraint::Bijective,
            "surjective" => Constraint::Surjective,
            o => bail!("unknown --constraint '{o}': bijective or surjective"),
        };
        let landmark_times = if self.landmark_times == "none" {
            Vec::new()
        } else {
            self.landmark_times
                .split(',')
                .map(|t| t.trim().parse::<f64>().ok().filter(|x| *x > 0.0 && x.is_finite()))
                .collect::<Option<Vec<_>>>()
                .with_context(|| format!("--landmark-times '{}': expected positive numbers separated by commas, or none", self.landmark_times))?
        };
        let orientation_test = match self.orientation_test.as_str() {
            "spectral" => OrientationTest::Spectral,
            "triples" => OrientationTest::Triples,
            o => bail!("unknown --orientation-test '{o}': spectral or triples"),
        };
        let polish = match self.polish.as_str() {
            "spectral" => Polish::Spectral,
            "metric" => Polish::Metric,
            o => bail!("unknown --polish '{o}': spectral or metric"),
        };
        let sparse = MatchOptions {
            polish,
            descriptor,
            metric,
            alpha: self.alpha,
            constraint,
            coarse: self.coarse,
            fine: self.hierarchy_points(),
            candidates: self.candidates,
            spectral_start: !self.no_spectral_start,
            oriented_start: !self.no_oriented_start,
            orientation_test,
            coarse_starts: self.coarse_starts,
            residual_switch: self.residual_switch,
            repair_rounds: self.sparse_repair_rounds,
            quick_subsample: self.sparse_subsample,
            unflip_radius: self.unflip_radius,
            unflip_rounds: self.unflip_rounds,
            second_look: (self.second_look_ratio() > 0.0).then_some(SecondLook {
                ratio: self.second_look_ratio(),
                starts: self.second_look_starts,
                oriented: self.second_look_oriented,
                repair_rounds: self.second_look_repair_rounds,
                loose: self.second_look_loose,
                loose_time: self.second_look_loose_time,
                loose_cost_ratio: self.second_look_loose_ratio,
                ..Default::default()
            }),
            relaxed: RelaxedOptions { rounds: self.relaxed_rounds, iterations: self.relaxed_iterations, ..Default::default() },
            ..Default::default()
        };
        let dense = (!self.sparse_alone()).then(|| DenseOptions {
            k_fit: self.k_fit,
            wks_count: self.wks,
            landmark_times,
            mu_lap: self.mu_lap,
            mu_orient: self.mu_orient,
            landmark_weight: self.landmark_weight,
            mu_dcomm: self.mu_dcomm,
            zoomout: (!self.no_zoomout).then(|| ZoomOutOptions { k_end: self.k, step: self.zoomout_step, subsample: self.zoomout_subsample, transport: None }),
            exact_nn_max: self.exact_nn_max,
            ..Default::default()
        });
        let rows = match self.rows() {
            "fmm" => DistanceRowsMethod::FastMarching,
            "heat" => DistanceRowsMethod::Heat { time_factor: self.heat_time_factor },
            o => bail!("unknown --rows '{o}': fmm or heat"),
        };
        let start = match self.start.as_str() {
            "auto" => Start::Auto,
            "free" => Start::LandmarkFree,
            "sparse" => Start::Sparse,
            o => bail!("unknown --start '{o}': auto, free or sparse"),
        };
        let choice = match self.start_choice.as_str() {
            "orientation" => shapecorr::correspond::StartChoice::Orientation,
            "ranks" => shapecorr::correspond::StartChoice::Ranks,
            o => bail!("unknown --start-choice '{o}': orientation or ranks"),
        };
        let repair_start = match self.repair_start.as_str() {
            "embedding" => shapecorr::dense::repair::RepairStart::Embedding,
            "fit" => shapecorr::dense::repair::RepairStart::Fit,
            o => bail!("unknown --repair-start '{o}': embedding or fit"),
        };
        let repair = Some(shapecorr::dense::repair::RepairOptions { rounds: self.repair_rounds, outlier_factor: self.repair_factor, k_start: self.repair_k_start, start: repair_start, anchor_weight: self.repair_anchor_weight, anchor_until: self.repair_anchor_until, anchor_trigger: self.repair_anchor_trigger, residual_ratio: self.repair_residual_ratio, residual_seam: !self.repair_residual_any_seam, ..Default::default() });
        let mut opts = CorrespondOptions { sparse, k_sparse: self.k_sparse, dense, start, landmark_ratio: self.landmark_ratio, repair, kept_repair_rounds: self.kept_repair_rounds(), final_candidates: self.final_candidates, free_final: !self.no_free_final, choice, final_orientation_power: self.final_power, final_residual_power: self.final_residual_power, final_seam_power: self.final_seam_power, final_seam_floor: self.final_seam_floor, retry_seam: self.retry_seam, retry_turned: self.retry_turned, retry_residual_ratio: self.retry_residual_ratio, retry_orientation: self.retry_orientation, retry_margin: self.retry_margin, retry_starts: self.retry_starts, retry_screen_ratio: self.retry_screen_ratio, residual_gap: self.residual_gap, residual_gap_starts: self.residual_gap_starts, finish_all_seam: self.finish_all_seam(), finish_all_orientation: self.finish_all_orientation, finish_all_slack: self.finish_all_slack, finish_all_starts: self.finish_all_starts, finish_all_earlier: self.finish_all_earlier(), loose_starts: self.loose_starts, loose_time: self.loose_time, loose_screen_ratio: self.loose_screen_ratio, reverse_residual: self.reverse_residual(), reverse_seam: self.reverse_seam(), rows, spectral_sparse: self.spectral_sparse, refined_sparse: !self.no_refined_sparse, polish: (self.transport_iterations() > 0).then_some(PolishOptions { transport: TransportOptions { neighbours: self.transport_neighbours, epsilon: self.transport_epsilon, iterations: self.transport_iterations(), relax: self.transport_relax }, from: self.polish_from, step: self.polish_step, bidirectional: !self.polish_one_sided, ..Default::default() }), extension: (self.extend_to > 0).then_some(ExtensionOptions { to: self.extend_to, step: self.extend_step, subsample: self.extend_subsample, exact: self.extend_exact }), snap: (self.snap_rounds() > 0).then(|| SnapOptions { rounds: self.snap_rounds(), patch_rings: self.snap_patch_rings, search_rings: self.snap_search_rings, normal_weight: self.snap_normal_weight, ..SnapOptions::default() }), snap_reprojections: self.snap_reprojections, arap: (self.arap_rounds > 0).then(|| ArapOptions { rounds: self.arap_rounds, data_weight: self.arap_weight, ..ArapOptions::default() }), ..Default::default() };
        if self.light_dense() {
            // `--sparse --sparse-refine dense`: the dense map is sampled at the --fine points.
            opts.repair_samples = self.fine();
            opts.refined_sparse = true;
        }
        Ok(opts)
    }

    /// Given matches start the dense stage: refused with the sparse stage alone (`--sparse
    /// --sparse-refine spectral`, no dense stage) and with a `--start` other than auto (they
    /// are the start).
    fn check_landmarks_allowed(&self) -> Result<()> {
        if self.sparse_alone() {
            bail!("--landmarks and --landmarks-dir start the dense stage: not with --sparse --sparse-refine spectral");
        }
        if self.start != "auto" {
            bail!("--landmarks and --landmarks-dir are the start of the dense map: leave out --start {}", self.start);
        }
        Ok(())
    }

    /// `--sparse --sparse-refine spectral`: the sparse stage alone, with its spectral polish
    /// (otherwise a dense stage runs; clap admits `dense` and `spectral` only).
    fn sparse_alone(&self) -> bool {
        self.sparse && self.sparse_refine == "spectral"
    }

    /// Points of A at the end of the sparse hierarchy: `--fine`, at most 32 when `--sparse`
    /// finishes them through the dense stage (whose seeds measured better at 32 than at 64).
    fn hierarchy_points(&self) -> usize {
        if self.light_dense() { self.fine().min(32) } else { self.fine() }
    }

    /// The distance rows' method: `--rows`, else fmm with `--sparse --sparse-refine spectral`
    /// and heat otherwise.
    fn rows(&self) -> &str {
        self.rows.as_deref().unwrap_or(if self.sparse_alone() { "fmm" } else { "heat" })
    }

    fn fine(&self) -> usize {
        self.fine.unwrap_or(if self.sparse { 64 } else { 32 })
    }

    /// The second look's ratio: 0.9 ([`SecondLook::default`]) with `--sparse --sparse-refine
    /// spectral`, 0 (off) when a dense stage runs, unless given.
    fn second_look_ratio(&self) -> f64 {
        self.second_look_ratio.unwrap_or(if self.sparse_alone() { SecondLook::default().ratio } else { 0.0 })
    }

    /// `--sparse` without `--sparse-refine spectral`: the light dense stage, whose defaults
    /// leave out the transport polish, the reverse check and the kept map's further repair round.
    fn light_dense(&self) -> bool {
        self.sparse && !self.sparse_alone()
    }

    fn finish_all_earlier(&self) -> bool {
        !self.no_finish_all_earlier && !self.light_dense() && shapecorr::correspond::FINISH_ALL_EARLIER
    }

    fn finish_all_seam(&self) -> f64 {
        self.finish_all_seam.unwrap_or(if self.light_dense() { shapecorr::correspond::SPARSE_FINISH_ALL_SEAM } else { shapecorr::correspond::FINISH_ALL_SEAM })
    }

    fn kept_repair_rounds(&self) -> usize {
        self.kept_repair_rounds.unwrap_or(if self.light_dense() { 0 } else { shapecorr::correspond::KEPT_REPAIR_ROUNDS })
    }

    fn transport_iterations(&self) -> usize {
        self.transport_iterations.unwrap_or(if self.light_dense() { 0 } else { TransportOptions::default().iterations })
    }

    fn snap_rounds(&self) -> usize {
        self.snap_rounds.unwrap_or(if self.light_dense() { 0 } else { SnapOptions::default().rounds })
    }

    fn reverse_residual(&self) -> f64 {
        self.reverse_residual.unwrap_or(if self.light_dense() { f64::INFINITY } else { CorrespondOptions::default().reverse_residual })
    }

    fn reverse_seam(&self) -> f64 {
        self.reverse_seam.unwrap_or(if self.light_dense() { f64::INFINITY } else { CorrespondOptions::default().reverse_seam })
    }

    /// Eigenpairs each shape needs.
    fn eigenpairs(&self) -> usize {
        if self.sparse_alone() { self.k_sparse } else { self.k.max(self.k_sparse).max(self.k_fit).max(if self.no_zoomout { 0 } else { self.extend_to }) }
    }

    fn parameters(&self) -> serde_json::Value {
        let mut p = json!({
            "descriptor": self.descriptor, "metric": self.metric, "alpha": self.alpha, "coarse": self.coarse,
            "fine": self.fine(), "hierarchy_points": self.hierarchy_points(), "constraint": self.constraint, "candidates": self.candidates, "spectral_start": !self.no_spectral_start, "oriented_start": !self.no_oriented_start,
            "second_look_ratio": self.second_look_ratio(), "second_look_starts": self.second_look_starts, "second_look_oriented": self.second_look_oriented, "second_look_repair_rounds": self.second_look_repair_rounds,
            "second_look_loose": self.second_look_loose, "second_look_loose_time": self.second_look_loose_time, "second_look_loose_ratio": self.second_look_loose_ratio,
            "k_sparse": self.k_sparse, "k": self.k, "dense": !self.sparse, "k_fit": self.k_fit, "mu_lap": self.mu_lap, "mu_orient": self.mu_orient, "mu_dcomm": self.mu_dcomm, "repair_rounds": self.repair_rounds, "kept_repair_rounds": self.kept_repair_rounds(), "final_candidates": self.final_candidates, "free_final": !self.no_free_final, "repair_factor": self.repair_factor, "repair_k_start": self.repair_k_start, "repair_anchor_weight": self.repair_anchor_weight, "repair_anchor_until": self.repair_anchor_until, "repair_anchor_trigger": self.repair_anchor_trigger, "repair_residual_ratio": self.repair_residual_ratio, "repair_residual_any_seam": self.repair_residual_any_seam,
            "wks": self.wks, "landmark_times": self.landmark_times, "landmark_weight": self.landmark_weight, "zoomout": !self.no_zoomout, "zoomout_step": self.zoomout_step, "start": self.start, "start_choice": self.start_choice, "final_power": self.final_power, "final_residual_power": self.final_residual_power, "final_seam_power": self.final_seam_power, "final_seam_floor": self.final_seam_floor, "retry_seam": self.retry_seam, "retry_turned": self.retry_turned, "retry_residual_ratio": self.retry_residual_ratio, "repair_start": self.repair_start, "retry_orientation": self.retry_orientation, "retry_margin": self.retry_margin, "retry_starts": self.retry_starts, "retry_screen_ratio": self.retry_screen_ratio, "residual_gap": self.residual_gap, "residual_gap_starts": self.residual_gap_starts, "finish_all_seam": self.finish_all_seam(), "finish_all_orientation": self.finish_all_orientation, "finish_all_slack": self.finish_all_slack, "finish_all_starts": self.finish_all_starts, "loose_starts": self.loose_starts, "loose_time": self.loose_time, "loose_screen_ratio": self.loose_screen_ratio, "reverse_residual": self.reverse_residual(), "reverse_seam": self.reverse_seam(), "sparse_refine": self.sparse.then_some(&self.sparse_refine), "refined_sparse": !self.sparse_alone() && (self.sparse || !self.no_refined_sparse), "landmark_ratio": self.landmark_ratio, "zoomout_subsample": self.zoomout_subsample, "transport_iterations": self.transport_iterations(), "transport_neighbours": self.transport_neighbours, "transport_epsilon": self.transport_epsilon, "transport_relax": self.transport_relax, "polish_from": self.polish_from, "polish_step": self.polish_step, "polish_bidirectional": !self.polish_one_sided, "extend_to": self.extend_to, "extend_step": self.extend_step, "extend_subsample": self.extend_subsample, "extend_exact": self.extend_exact, "rows": self.rows(), "heat_time_factor": self.heat_time_factor, "exact_nn_max": self.exact_nn_max,
        });
        // (Apart: one more key would pass `json!`'s recursion limit.)
        p["snap_rounds"] = json!(self.snap_rounds());
        p["finish_all_earlier"] = json!(self.finish_all_earlier());
        p["snap_patch_rings"] = json!(self.snap_patch_rings);
        p["snap_search_rings"] = json!(self.snap_search_rings);
        p["snap_normal_weight"] = json!(self.snap_normal_weight);
        p["snap_reprojections"] = json!(self.snap_reprojections);
        p["arap_rounds"] = json!(self.arap_rounds);
        p["arap_weight"] = json!(self.arap_weight);
        p
    }
}

/// What is written and evaluated of `c`: with `sparse` (`--sparse`), no dense map (the light
/// dense stage of `--sparse-refine dense` only finishes the sparse matches).
fn as_written(sparse: bool, mut c: Correspondence) -> Correspondence {
    if sparse {
        c.dense = None;
    }
    c
}

/// Creates `dir`, refusing to reuse a non-empty one unless `force`.
pub fn prepare_output_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() {
        if !dir.is_dir() {
            bail!("{}: exists and is not a directory", dir.display());
        }
        let nonempty = std::fs::read_dir(dir).with_context(|| dir.display().to_string())?.next().is_some();
        if nonempty && !force {
            bail!("{}: output directory exists and is not empty (use --force to overwrite its files)", dir.display());
        }
    } else {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    Ok(())
}

fn prepare(path: &Path, k: usize) -> Result<Prepared> {
    let mesh = shapecorr::io::read_mesh(path)?;
    Prepared::new(mesh, k).with_context(|| path.display().to_string())
}

/// `shapecorr symmetry`: the reflection self-map of a shape.
pub fn symmetry_cmd(mesh: PathBuf, out: PathBuf, k: usize) -> Result<()> {
    let t = std::time::Instant::now();
    let p = prepare(&mesh, k)?;
    let s = shapecorr::dense::DenseShape { mesh: &p.mesh, mass: &p.lb.mass, pairs: &p.pairs };
    // Nearest neighbours, not the entropic transport: with it, the flat strip's self-map
    // blended its two reflections (x -> -x on half the vertices, y -> -y on the others).
    let o = DenseOptions { zoomout: Some(ZoomOutOptions { k_end: k, transport: None, ..Default::default() }), ..Default::default() };
    let d = shapecorr::dense::symmetry::reflection_symmetry(&s, &o).with_context(|| mesh.display().to_string())?;
    let txt: String = d.map.images.iter().map(|v| format!("{v}\n")).collect();
    write_text(&out, &txt)?;
    eprintln!(
        "symmetry of {}: orientation agreement {:.3} (0 for a reflection), involution {:.1}% of vertices, {:.2} s",
        mesh.display(),
        d.orientation_agreement,
        100.0 * shapecorr::dense::symmetry::involution_share(&d.map.images),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    shapecorr::io::write_atomic(path, |w| w.write_all(text.as_bytes()))?;
    Ok(())
}

fn orientation_name(o: Orientation) -> &'static str {
    if o == Orientation::Preserving { "preserving" } else { "reversing" }
}

/// sparse.txt's text: one "i j" line per match (vertex i of A, vertex j of B).
fn pairs_text(pairs: &[(usize, usize)]) -> String {
    pairs.iter().map(|(i, j)| format!("{i} {j}\n")).collect()
}

/// map.txt's text: line i holds the vertex of B matched to vertex i of A.
fn map_text(images: &[usize]) -> String {
    let mut s = String::with_capacity(8 * images.len());
    for j in images {
        s.push_str(&format!("{j}\n"));
    }
    s
}

/// Writes sparse.txt, candidates.json, map.txt and fmap.npy (when dense) into `dir`.
fn write_outputs(dir: &Path, c: &Correspondence, shown: usize) -> Result<()> {
    let best = c.sparse.candidates.first().context("no correspondence found")?;
    write_text(&dir.join("sparse.txt"), &pairs_text(&best.pairs))?;
    let cands: Vec<serde_json::Value> = c
        .sparse
        .candidates
        .iter()
        .take(shown.max(1))
        .enumerate()
        .map(|(i, cand)| {
            let mut v = json!({
                "rank": i + 1,
                "cost": cand.cost,
                "orientation": orientation_name(cand.orientation),
                "orientation_agreement": cand.orientation_agreement,
                "spectral_start": cand.spectral_start,
                "oriented_start": cand.oriented_start,
                "loose_landmarks": cand.loose_landmarks,
                "descriptor_residual": cand.descriptor_residual,
                "dense_refined": cand.dense_refined,
                "repair_rounds": cand.repair_rounds,
                "sign_sequence": cand.sign_sequence,
                "pairs": cand.pairs.iter().map(|(i, j)| [*i, *j]).collect::<Vec<_>>(),
            });
            if let Some(d) = c.screening.iter().find(|s| s.source == Some(i) && !s.loose) {
                v["dense_orientation_agreement"] = json!(d.orientation_agreement);
                v["dense_distortion"] = json!(d.distortion);
                v["dense_chosen"] = json!(c.chosen.map(|k| (c.screening[k].source, c.screening[k].loose)) == Some((Some(i), false)));
            }
            v
        })
        .collect();
    write_text(&dir.join("candidates.json"), &serde_json::to_string_pretty(&cands)?)?;
    if let Some(d) = c.dense.as_ref() {
        write_text(&dir.join("map.txt"), &map_text(&d.map.images))?;
        let (r, k) = (d.c_ab.nrows(), d.c_ab.ncols());
        let data: Vec<f64> = (0..r).flat_map(|i| (0..k).map(move |j| (i, j))).map(|(i, j)| d.c_ab[(i, j)]).collect();
        shapecorr::io::write_npy_f64(&dir.join("fmap.npy"), r, k, &data)?;
    }
    Ok(())
}

fn screening_json(c: &Correspondence) -> serde_json::Value {
    json!(c.screening.iter().enumerate().map(|(k, s)| json!({
        "landmarks": s.source.map(|i| format!("sparse candidate {}{}", i + 1, if s.loose { ", loose" } else { "" })).unwrap_or_else(|| "none".into()),
        "orientation_agreement": s.orientation_agreement,
        "distortion": s.distortion,
        "support": s.support,
        "chosen": c.chosen == Some(k),
    })).collect::<Vec<_>>())
}

/// The transport polish's report (null when it did not run).
fn polish_json(c: &Correspondence) -> serde_json::Value {
    match &c.polish {
        Some(p) => json!({"accepted": p.accepted, "distortion_before": p.distortion_before, "distortion_after": p.distortion_after, "orientation_before": p.orientation_before, "orientation_after": p.orientation_after, "seam_before": p.seam_before, "seam_after": p.seam_after}),
        None => serde_json::Value::Null,
    }
}

/// The reverse check's report (null when it did not run).
fn reverse_json(c: &Correspondence) -> serde_json::Value {
    match &c.reverse {
        Some(r) => json!({"accepted": r.accepted, "residual_kept": r.residual_kept, "residual_reversed": r.residual_reversed, "orientation_kept": r.orientation_kept, "orientation_reversed": r.orientation_reversed, "distortion_kept": r.distortion_kept, "distortion_reversed": r.distortion_reversed, "seam_kept": r.seam_kept, "seam_reversed": r.seam_reversed, "by_residual": r.by_residual, "by_seam": r.by_seam, "score_kept": r.score_kept, "score_reversed": r.score_reversed, "seconds": r.seconds}),
        None => serde_json::Value::Null,
    }
}

fn snap_json(c: &Correspondence) -> serde_json::Value {
    match &c.snap {
        Some(r) => json!({"changed": r.changed, "patch_rings": r.rings.0, "search_rings": r.rings.1, "reprojected": r.reprojected, "arap_changed": r.arap_changed, "seconds": r.seconds}),
        None => serde_json::Value::Null,
    }
}

/// The starts taken to the full map, with the terms of their final score.
fn finals_json(c: &Correspondence) -> serde_json::Value {
    json!(c.finals.iter().map(|f| json!({
        "start": f.start, "score": f.score, "distortion": f.distortion,
        "orientation_agreement": f.orientation_agreement, "descriptor_residual": f.descriptor_residual, "seam": f.seam, "kept": f.kept,
    })).collect::<Vec<_>>())
}

fn repair_json(c: &Correspondence) -> serde_json::Value {
    json!(c.repair.iter().map(|r| json!({
        "outliers": r.outliers, "turned": r.turned, "distortion_before": r.distortion_before,
        "distortion_after": r.distortion_after, "orientation_before": r.orientation_before,
        "orientation_after": r.orientation_after, "residual_before": r.residual_before, "residual_after": r.residual_after,
        "seam_before": r.seam_before, "seam_after": r.seam_after,
        "accepted": r.accepted, "anchored": r.anchored,
    })).collect::<Vec<_>>())
}

fn timings_json(spectra: f64, c: &Correspondence, total: f64) -> serde_json::Value {
    let mut t = serde_json::Map::new();
    t.insert("spectra".into(), json!(spectra));
    for (k, v) in &c.timings {
        t.insert(k.clone(), json!(v));
    }
    t.insert("total".into(), json!(total));
    serde_json::Value::Object(t)
}

/// Flags of the commands that write an output directory.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct RunFlags {
    /// Replace the contents of an existing, non-empty output directory.
    #[arg(long)]
    pub force: bool,
    /// No progress messages.
    #[arg(long)]
    pub quiet: bool,
    /// Print the summary JSON on stdout (for bench: instead of the table).
    #[arg(long)]
    pub json: bool,
}

/// Ground truth given to `match` (or built by `demo`): rows of A and B, optional symmetry.
pub struct Truth {
    pub source_vts: Vec<usize>,
    pub target_vts: Vec<usize>,
    pub target_sym: Option<Vec<usize>>,
}

/// Optional ground-truth files of `match`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct TruthArgs {
    /// Ground truth on A (1-based .vts): with --target-vts, the result is evaluated (summary,
    /// report curve).
    #[arg(long, requires = "target_vts")]
    pub source_vts: Option<PathBuf>,
    /// Ground truth on B (1-based .vts), row k corresponding to row k of --source-vts.
    #[arg(long, requires = "source_vts")]
    pub target_vts: Option<PathBuf>,
    /// Symmetric image of each row on B (1-based .sym.vts), for symmetric credit.
    #[arg(long, requires = "target_vts")]
    pub target_sym: Option<PathBuf>,
}

impl TruthArgs {
    fn load(&self, na: usize, nb: usize) -> Result<Option<Truth>> {
        match (&self.source_vts, &self.target_vts) {
            (Some(s), Some(t)) => Ok(Some(Truth {
                source_vts: eval::read_vts(s, na)?,
                target_vts: eval::read_vts(t, nb)?,
                target_sym: self.target_sym.as_ref().map(|p| eval::read_vts(p, nb)).transpose()?,
            })),
            _ => Ok(None),
        }
    }
}

/// Matches given to `match --landmarks` or `bench --landmarks-dir` (A to B, 0-based).
pub struct Landmarks {
    pub file: PathBuf,
    pub pairs: Vec<(usize, usize)>,
}

impl Landmarks {
    /// Reads "i j" lines (vertex i of A, vertex j of B, 0-based; `#` comments), each checked
    /// against the meshes' vertex counts; errors name the file and the line.
    pub fn read(file: &Path, na: usize, nb: usize) -> Result<Landmarks> {
        // (An empty file, or one without any match line, is refused by `read_map`.)
        let pairs = match eval::read_map(file, Some(na), nb).context("given matches (--landmarks)")? {
            MapFile::Sparse(p) => p,
            MapFile::Dense(_) => bail!("{}: one number per line: landmarks are 'i j' lines (vertex i of A, vertex j of B, 0-based), not a dense map", file.display()),
        };
        Ok(Landmarks { file: file.to_path_buf(), pairs })
    }
}

/// Everything `match` and `demo` write into `out`; returns the summary JSON.
#[allow(clippy::too_many_arguments)]
pub fn run_match(x: &Prepared, y: &Prepared, names: (&str, &str), out: &Path, p: &PipelineArgs, landmarks: Option<&Landmarks>, truth: Option<&Truth>, t0: Instant, t_spectra: f64, progress: &mut dyn FnMut(&str)) -> Result<serde_json::Value> {
    use shapecorr::render::{colors, figures, html};
    let mut opts = p.options()?;
    opts.landmarks = landmarks.map(|l| l.pairs.clone());
    let c = as_written(p.sparse, correspond(x, y, &opts, progress)?);
    write_outputs(out, &c, p.candidates)?;
    let t_match = t0.elapsed().as_secs_f64();
    // Evaluation against the truth, when given.
    let evaluation = match truth {
        Some(t) => {
            let gt = GroundTruth { source_vts: &t.source_vts, target_vts: &t.target_vts, target_sym: t.target_sym.as_deref() };
            let sparse = eval::evaluate_sparse(&y.fm, y.area(), &c.sparse.candidates[0].pairs, &gt, Some(&x.mesh))?;
            let dense = c.dense.as_ref().map(|d| eval::evaluate_map(&y.fm, y.area(), &d.map, &gt)).transpose()?;
            Some((sparse, dense))
        }
        None => None,
    };
    // Pictures: colour PLY of both shapes, match.png, candidates.png, report.html.
    progress("pictures");
    let best = &c.sparse.candidates[0];
    let (ca, cb) = match c.dense.as_ref() {
        Some(d) => {
            let ca = colors::coordinate_colors(&x.mesh);
            let cb = colors::transfer_colors(&d.map, &ca, &y.mesh);
            (ca, cb)
        }
        None => {
            let pal = colors::palette(best.pairs.len());
            let la = colors::voronoi_labels(&x.mesh, &best.pairs.iter().map(|q| q.0).collect::<Vec<_>>());
            let lb = colors::voronoi_labels(&y.mesh, &best.pairs.iter().map(|q| q.1).collect::<Vec<_>>());
            let f = |l: Vec<usize>| -> Vec<[u8; 3]> { l.into_iter().map(|k| if k == usize::MAX { [128, 128, 128] } else { pal[k] }).collect() };
            (f(la), f(lb))
        }
    };
    shapecorr::io::write_ply(&out.join("a_colored.ply"), &x.mesh, Some(&ca))?;
    shapecorr::io::write_ply(&out.join("b_colored.ply"), &y.mesh, Some(&cb))?;
    figures::match_figure(&x.mesh, &y.mesh, &ca, &cb, &best.pairs, 400)?.write_png(&out.join("match.png"))?;
    let shown: Vec<Vec<(usize, usize)>> = c.sparse.candidates.iter().take(p.candidates.max(1)).map(|k| k.pairs.clone()).collect();
    figures::candidates_figure(&x.mesh, &y.mesh, &shown, 300)?.write_png(&out.join("candidates.png"))?;
    let timings = timings_json(t_spectra, &c, t_match);
    let cand_rows: Vec<serde_json::Value> = c
        .sparse
        .candidates
        .iter()
        .take(p.candidates.max(1))
        .enumerate()
        .map(|(i, k)| json!({"rank": i + 1, "cost": k.cost, "orientation": orientation_name(k.orientation), "orientation_agreement": k.orientation_agreement, "points": k.pairs.len()}))
        .collect();
    let mut curves = Vec::new();
    if let Some((s, d)) = &evaluation {
        let e = d.as_ref().unwrap_or(s);
        curves.push(("direct".to_string(), e.direct.curve.clone()));
        if let Some(sym) = &e.symmetric {
            curves.push(("symmetric credit".to_string(), sym.curve.clone()));
        }
    }
    let title = format!("shapecorr: {} -> {}", names.0, names.1);
    let page = html::report_html(&html::ReportData {
        title: &title,
        a: &x.mesh,
        b: &y.mesh,
        colors_a: &ca,
        colors_b: &cb,
        map: c.dense.as_ref().map(|d| d.map.images.as_slice()),
        candidates_json: serde_json::to_string(&cand_rows)?,
        timings_json: serde_json::to_string(&timings)?,
        curves,
    });
    write_text(&out.join("report.html"), &page)?;
    let summary = json!({
        "a": names.0,
        "b": names.1,
        "map_direction": "A to B: sparse.txt lines 'i j' match vertex i of A to vertex j of B; map.txt line i holds the vertex of B matched to vertex i of A; fmap.npy is the k_B x k_A functional map from A to B (0-based indices)",
        "parameters": p.parameters(),
        "landmarks": landmarks.map(|l| json!({"file": l.file.display().to_string(), "matches": l.pairs.len()})),
        "seconds": timings,
        "branch_and_bound": { "nodes": c.sparse.bnb_nodes, "proven_optimal": c.sparse.bnb_proven_optimal, "node_limit": opts.sparse.bnb.node_limit },
        "second_look": c.sparse.second_look,
        "dense": c.dense.as_ref().map(|d| json!({
            "screening": screening_json(&c),
            "finals": finals_json(&c),
            "repair": repair_json(&c),
            "polish": polish_json(&c),
            "reverse": reverse_json(&c),
            "snap": snap_json(&c),
            "orientation_agreement": d.orientation_agreement,
            "zoomout_iterations": d.zoomout_iterations,
            "basis": [d.c_ab.nrows(), d.c_ab.ncols()],
        })),
        "evaluation": evaluation.as_ref().map(|(s, d)| json!({"sparse": evaluation_json(s), "dense": d.as_ref().map(evaluation_json)})),
        "files": ["sparse.txt", "candidates.json", "map.txt (dense)", "fmap.npy (dense)", "a_colored.ply", "b_colored.ply", "match.png", "candidates.png", "report.html", "summary.json"],
    });
    write_text(&out.join("summary.json"), &serde_json::to_string_pretty(&summary)?)?;
    Ok(summary)
}

/// `shapecorr match`.
pub fn match_cmd(a: PathBuf, b: PathBuf, out: PathBuf, landmarks: Option<PathBuf>, p: PipelineArgs, truth: TruthArgs, flags: RunFlags) -> Result<()> {
    let RunFlags { force, quiet, json: as_json } = flags;
    p.options()?;
    if landmarks.is_some() {
        p.check_landmarks_allowed()?;
    }
    prepare_output_dir(&out, force)?;
    let t0 = Instant::now();
    let mut progress = |s: &str| {
        if !quiet {
            eprintln!("[{:6.2}s] {s}", t0.elapsed().as_secs_f64());
        }
    };
    progress("spectra");
    // The two shapes are prepared at the same time (each eigensolve uses both cores only part
    // of the time).
    let (x, y) = rayon::join(|| prepare(&a, p.eigenpairs()), || prepare(&b, p.eigenpairs()));
    let (x, y) = (x?, y?);
    let t_spectra = t0.elapsed().as_secs_f64();
    let gt = truth.load(x.mesh.num_vertices(), y.mesh.num_vertices())?;
    let given = landmarks.map(|f| Landmarks::read(&f, x.mesh.num_vertices(), y.mesh.num_vertices())).transpose()?;
    let (na, nb) = (a.display().to_string(), b.display().to_string());
    let summary = run_match(&x, &y, (&na, &nb), &out, &p, given.as_ref(), gt.as_ref(), t0, t_spectra, &mut progress)?;
    progress("done");
    if as_json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    }
    Ok(())
}

fn stats_json(s: &ErrorStats) -> serde_json::Value {
    json!({
        "count": s.count, "mean": s.mean, "median": s.median, "within_0.05": s.within_005, "within_0.25": s.within_025,
        "curve": s.curve.iter().map(|(t, v)| [*t, *v]).collect::<Vec<_>>(),
    })
}

fn evaluation_json(e: &Evaluation) -> serde_json::Value {
    json!({ "direct": stats_json(&e.direct), "symmetric": e.symmetric.as_ref().map(stats_json) })
}

/// Curve plot: direct in blue, symmetric credit in orange.
fn plot(path: &Path, evals: &[&ErrorStats], sym: &[&ErrorStats]) -> Result<()> {
    let mut curves = Vec::new();
    for s in evals {
        curves.push(([31, 119, 180], s.curve.clone()));
    }
    for s in sym {
        curves.push(([255, 127, 14], s.curve.clone()));
    }
    shapecorr::render::plot::plot_curves(&curves, 0.25, 640, 480)?.write_png(path)?;
    Ok(())
}

/// `shapecorr eval`.
#[allow(clippy::too_many_arguments)]
pub fn eval_cmd(map: PathBuf, target: PathBuf, source: Option<PathBuf>, source_vts: PathBuf, target_vts: PathBuf, target_sym: Option<PathBuf>, json_out: Option<PathBuf>, plot_out: Option<PathBuf>) -> Result<()> {
    let mb = shapecorr::io::read_mesh(&target)?;
    let ma = source.as_ref().map(shapecorr::io::read_mesh).transpose()?;
    let nb = mb.num_vertices();
    let f = eval::read_map(&map, ma.as_ref().map(|m| m.num_vertices()), nb)?;
    let sv = eval::read_vts(&source_vts, ma.as_ref().map_or(usize::MAX, |m| m.num_vertices()))?;
    // Without the mesh of A, a dense map's length is A's vertex count: a row beyond it means
    // the map and the ground truth are not of the same shape.
    if let (None, MapFile::Dense(v)) = (&ma, &f) {
        if let Some(&k) = sv.iter().find(|&&k| k >= v.images.len()) {
            bail!(
                "{}: the map has {} lines (one per vertex of A), but {} names vertex {} (1-based): the map is not of this ground truth's source shape",
                map.display(),
                v.images.len(),
                source_vts.display(),
                k + 1
            );
        }
    }
    let tv = eval::read_vts(&target_vts, nb)?;
    let sym = target_sym.as_ref().map(|p| eval::read_vts(p, nb)).transpose()?;
    let gt = GroundTruth { source_vts: &sv, target_vts: &tv, target_sym: sym.as_deref() };
    let area = mb.area();
    let fm = shapecorr::geodesic::FastMarching::new(&mb);
    let (kind, e) = match &f {
        MapFile::Dense(v) => ("dense", eval::evaluate_map(&fm, area, v, &gt)?),
        MapFile::Sparse(p) => ("sparse", eval::evaluate_sparse(&fm, area, p, &gt, ma.as_ref())?),
    };
    let mut v = evaluation_json(&e);
    v["map"] = json!(map.display().to_string());
    v["kind"] = json!(kind);
    v["geodesics"] = json!("fast marching on the target, divided by sqrt(area of the target)");
    let text = serde_json::to_string_pretty(&v)?;
    match &json_out {
        Some(p) => write_text(p, &text)?,
        None => println!("{text}"),
    }
    if json_out.is_some() {
        print_stats("direct", &e.direct);
        if let Some(s) = &e.symmetric {
            print_stats("symmetric credit", s);
        }
    }
    if let Some(p) = &plot_out {
        plot(p, &[&e.direct], &e.symmetric.iter().collect::<Vec<_>>())?;
    }
    Ok(())
}

fn print_stats(label: &str, s: &ErrorStats) {
    println!("{label}: {} points, mean {:.4} (x100: {:.2}), median {:.4}, within 0.05: {:.1}%, within 0.25: {:.1}%", s.count, s.mean, 100.0 * s.mean, s.median, 100.0 * s.within_005, 100.0 * s.within_025);
}

/// Where a dataset keeps its meshes and ground truth.
struct Dataset {
    meshes: PathBuf,
    corres: PathBuf,
}

impl Dataset {
    fn open(dir: &Path) -> Result<Dataset> {
        if !dir.is_dir() {
            bail!("{}: dataset directory absent (expected e.g. ../shared/data/TOSCA_Isometric_5k)", dir.display());
        }
        let meshes = if dir.join("vtx_5k").is_dir() { dir.join("vtx_5k") } else { dir.to_path_buf() };
        let corres = meshes.join("corres");
        if !corres.is_dir() {
            bail!("{}: no corres/ folder of .vts ground truth", meshes.display());
        }
        Ok(Dataset { meshes, corres })
    }
    fn mesh(&self, name: &str) -> PathBuf {
        self.meshes.join(format!("{name}.off"))
    }
}

fn class_of(name: &str) -> String {
    if name.starts_with("tr_reg_") {
        return "faust".into();
    }
    name.trim_end_matches(|c: char| c.is_ascii_digit()).to_string()
}

/// `[#####.....]`: `done` of `total` in `width` characters.
pub fn progress_bar(done: usize, total: usize, width: usize) -> String {
    let fill = if total == 0 { width } else { (done * width).div_ceil(total.max(1)).min(width) };
    format!("[{}{}]", "#".repeat(fill), ".".repeat(width - fill))
}

/// `shapecorr bench`.
#[allow(clippy::too_many_arguments)]
pub fn bench_cmd(dataset: PathBuf, pairs: Option<String>, out: PathBuf, limit: usize, jobs: usize, spectra_per_pair: bool, save_maps: bool, landmarks_dir: Option<PathBuf>, p: PipelineArgs, flags: RunFlags) -> Result<()> {
    let RunFlags { force, quiet, json: as_json } = flags;
    if jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let opts = p.options()?;
    if landmarks_dir.is_some() {
        p.check_landmarks_allowed()?;
    }
    let ds = Dataset::open(&dataset)?;
    let present = |n: &str| ds.mesh(n).is_file();
    let mut list: Vec<(String, String)> = Vec::new();
    let default_file = dataset.join("test_pairs.txt");
    let all_present = || -> Result<Vec<(String, String)>> {
        let mut names: Vec<String> = std::fs::read_dir(&ds.meshes)
            .with_context(|| ds.meshes.display().to_string())?
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str().and_then(|s| s.strip_suffix(".off")).map(str::to_string))
            .collect();
        names.sort();
        let mut v = Vec::new();
        for i in 0..names.len() {
            for j in i + 1..names.len() {
                v.push((names[i].clone(), names[j].clone()));
            }
        }
        Ok(v)
    };
    let from_file = |f: &Path| -> Result<Vec<(String, String)>> {
        let text = std::fs::read_to_string(f).with_context(|| f.display().to_string())?;
        let mut v = Vec::new();
        for (ln, l) in text.lines().enumerate() {
            let t: Vec<&str> = l.split_whitespace().collect();
            match t.len() {
                0 => {}
                2 => v.push((t[0].to_string(), t[1].to_string())),
                _ => bail!("{}: line {}: expected two shape names", f.display(), ln + 1),
            }
        }
        Ok(v)
    };
    match pairs.as_deref() {
        Some("all") => list = all_present()?,
        Some(f) => list = from_file(Path::new(f))?,
        None => {
            if default_file.is_file() {
                let v = from_file(&default_file)?;
                if v.iter().all(|(a, b)| present(a) && present(b)) {
                    list = v;
                }
            }
            if list.is_empty() {
                list = all_present()?;
                if !quiet {
                    let why = if default_file.is_file() { "the shapes of {} are not all present" } else { "no {}" }.replace("{}", &default_file.display().to_string());
                    eprintln!("bench: {why}; using all {} pairs of the shapes present", list.len());
                }
            }
        }
    }
    let missing: Vec<&(String, String)> = list.iter().filter(|(a, b)| !present(a) || !present(b)).collect();
    if !missing.is_empty() {
        bail!("{} pairs name absent meshes, e.g. {} {}", missing.len(), missing[0].0, missing[0].1);
    }
    if limit > 0 && list.len() > limit {
        let stride = list.len() as f64 / limit as f64;
        list = (0..limit).map(|i| list[(i as f64 * stride) as usize].clone()).collect();
    }
    // Every pair's given matches are there before any work (their contents are checked when
    // the pair's meshes are read).
    if let Some(d) = &landmarks_dir {
        if let Some((xa, xb)) = list.iter().find(|(xa, xb)| !d.join(format!("{xa}-{xb}.txt")).is_file()) {
            bail!("{}: no file of given matches for the pair {xa} -> {xb} (--landmarks-dir needs one per listed pair)", d.join(format!("{xa}-{xb}.txt")).display());
        }
    }
    prepare_output_dir(&out, force)?;
    std::fs::create_dir_all(out.join("pairs")).with_context(|| out.display().to_string())?;
    let maps_dir = save_maps.then(|| out.join("maps"));
    if let Some(m) = &maps_dir {
        std::fs::create_dir_all(m).with_context(|| m.display().to_string())?;
    }
    let t0 = Instant::now();
    // Each shape's spectrum once, before the matches; a pair reports the spectra of the shapes
    // it is the first to use (`spectra_seconds`), as if they were computed on the way.
    let mut names: Vec<&String> = Vec::new();
    // `first[s]`: the pair that first uses shape `names[s]`.
    let mut first: Vec<usize> = Vec::new();
    for (n, (a, b)) in list.iter().enumerate() {
        for name in [a, b] {
            if !names.contains(&name) {
                names.push(name);
                first.push(n);
            }
        }
    }
    if !quiet {
        if spectra_per_pair {
            eprintln!("bench: {} pairs, each computing both shapes' spectra ({} eigenpairs each)", list.len(), p.eigenpairs());
        } else {
            eprintln!("bench: spectra of {} shapes ({} eigenpairs each), then {} pairs", names.len(), p.eigenpairs(), list.len());
        }
    }
    // (None ahead with --spectra-per-pair: each pair computes its own.)
    let prepared = if spectra_per_pair { Vec::new() } else { run_jobs(jobs, names.len(), |i| prepare(&ds.mesh(names[i]), p.eigenpairs()), |_, _: &Prepared| Ok(()))? };
    let cache: BTreeMap<&str, &Prepared> = names.iter().map(|n| n.as_str()).zip(&prepared).collect();
    let mut first_use = vec![0.0; list.len()];
    for (&n, s) in first.iter().zip(&prepared) {
        first_use[n] += s.seconds;
    }
    let total = list.len();
    let mut done = 0;
    let results = run_jobs(
        jobs,
        total,
        |n| {
            let (xa, xb) = (&list[n].0, &list[n].1);
            if !spectra_per_pair {
                let (a, b) = (cache[xa.as_str()], cache[xb.as_str()]);
                return bench_pair(&ds, xa, xb, a, b, &opts, p.sparse, first_use[n], a.seconds + b.seconds, &out.join("pairs"), maps_dir.as_deref(), landmarks_dir.as_deref());
            }
            // Both spectra, at the same time, as `shapecorr match` computes them.
            let t = Instant::now();
            let (x, y) = rayon::join(|| prepare(&ds.mesh(xa), p.eigenpairs()), || prepare(&ds.mesh(xb), p.eigenpairs()));
            let (x, y) = (x?, y?);
            let both = t.elapsed().as_secs_f64();
            bench_pair(&ds, xa, xb, &x, &y, &opts, p.sparse, both, both, &out.join("pairs"), maps_dir.as_deref(), landmarks_dir.as_deref())
        },
        |n, r: &BenchPair| -> Result<()> {
            let (xa, xb) = &list[n];
            done += 1;
            if !quiet {
                let elapsed = t0.elapsed().as_secs_f64();
                let eta = elapsed / done as f64 * (total - done) as f64;
                eprintln!(
                    "{} {:4}/{} {xa} -> {xb}: mean x100 {:.2} (sym {:.2}, sparse {:.2}), {:.2} s  [{:.0} s elapsed, ~{eta:.0} s left]",
                    progress_bar(done, total, 24),
                    done,
                    total,
                    100.0 * r.row.direct,
                    100.0 * r.row.sym,
                    100.0 * r.row.sparse_direct,
                    r.row.seconds,
                    elapsed
                );
            }
            Ok(())
        },
    )?;
    let mut rows: Vec<BenchRow> = Vec::new();
    let mut all_errors = Vec::new();
    let mut all_sym = Vec::new();
    for r in results {
        all_errors.extend(r.errors);
        if let Some(s) = r.sym_errors {
            all_sym.extend(s);
        }
        rows.push(r.row);
    }
    // Summary table per class.
    let mut classes: BTreeMap<String, Vec<&BenchRow>> = BTreeMap::new();
    for r in &rows {
        classes.entry(r.class.clone()).or_default().push(r);
    }
    let stage = if p.sparse { "sparse" } else { "dense" };
    // The targets per class too: pairs above 5 (x100), and the end-to-end time per
    // pair (median, most, pairs above 2 s).
    let mut md = format!(
        "| class | pairs | mean x100 ({stage}) | max pair x100 | mean x100 (sym) | sparse mean x100 | s/pair | pairs > 5 | median pair x100 | median s end to end | max s end to end | pairs > 2 s end to end |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    let mut table = Vec::new();
    let line = |name: &str, rs: &[&BenchRow]| -> (String, serde_json::Value) {
        let n = rs.len() as f64;
        let mean = |f: &dyn Fn(&BenchRow) -> f64| rs.iter().map(|r| f(r)).sum::<f64>() / n;
        let (d, s, sp, t) = (mean(&|r| r.direct), mean(&|r| r.sym), mean(&|r| r.sparse_direct), mean(&|r| r.seconds));
        let mx = rs.iter().map(|r| r.direct).fold(0.0, f64::max);
        let above_5 = rs.iter().filter(|r| r.direct > 0.05).count();
        let median_pair = ErrorStats::new(&rs.iter().map(|r| r.direct).collect::<Vec<_>>()).median;
        let e2e = ErrorStats::new(&rs.iter().map(|r| r.end_to_end).collect::<Vec<_>>());
        let max_e2e = rs.iter().map(|r| r.end_to_end).fold(0.0, f64::max);
        let above_2s = rs.iter().filter(|r| r.end_to_end > 2.0).count();
        (
            format!(
                "| {name} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {above_5} | {:.2} | {:.2} | {:.2} | {above_2s} |\n",
                rs.len(),
                100.0 * d,
                100.0 * mx,
                100.0 * s,
                100.0 * sp,
                t,
                100.0 * median_pair,
                e2e.median,
                max_e2e
            ),
            json!({"class": name, "pairs": rs.len(), "mean": d, "max_pair": mx, "mean_sym": s, "sparse_mean": sp, "seconds_per_pair": t,
                "pairs_above_5": above_5, "median_pair": median_pair, "median_end_to_end_seconds": e2e.median, "max_end_to_end_seconds": max_e2e, "pairs_above_2s": above_2s}),
        )
    };
    for (k, v) in &classes {
        let (l, j) = line(k, v);
        md.push_str(&l);
        table.push(j);
    }
    let all: Vec<&BenchRow> = rows.iter().collect();
    let (l, j) = line("all", &all);
    md.push_str(&l);
    table.push(j);
    write_text(&out.join("summary.md"), &md)?;
    let overall = ErrorStats::new(&all_errors);
    let overall_sym = (!all_sym.is_empty()).then(|| ErrorStats::new(&all_sym));
    let summary = json!({
        "dataset": dataset.display().to_string(), "pairs": rows.len(), "parameters": p.parameters(),
        "table": table,
        "points_direct": stats_json(&overall),
        "points_symmetric": overall_sym.as_ref().map(stats_json),
        "seconds": t0.elapsed().as_secs_f64(),
        "note": "mean per class is the mean over pairs of each pair's mean error (x100 in summary.md); errors are fast-marching geodesic distances on the target over sqrt(target area)",
    });
    write_text(&out.join("summary.json"), &serde_json::to_string_pretty(&summary)?)?;
    plot(&out.join("curve.png"), &[&overall], &overall_sym.iter().collect::<Vec<_>>())?;
    if as_json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{md}");
    }
    Ok(())
}

/// One pair's figures in `shapecorr bench`'s summary (`seconds`: the match alone;
/// `end_to_end`: with the spectra, as the pair's JSON `end_to_end_seconds`).
struct BenchRow {
    class: String,
    direct: f64,
    sym: f64,
    sparse_direct: f64,
    seconds: f64,
    end_to_end: f64,
}

/// What `shapecorr bench` keeps of one pair for its summary: its row and its per-point errors
/// (direct and with symmetric credit).
struct BenchPair {
    row: BenchRow,
    errors: Vec<f64>,
    sym_errors: Option<Vec<f64>>,
}

/// Matches `xa` to `xb` (prepared as `a`, `b`), evaluates the result against the dataset's
/// ground truth and writes the pair's JSON to `pairs_dir/xa-xb.json` at once (so an
/// interrupted run keeps it); `spectra` is the spectrum time charged to this pair and
/// `spectra_end_to_end` the spectrum time its end-to-end time counts (see `--spectra-per-pair`).
/// With `maps_dir`, the pair's map is written there too (`xa-xb.txt`, see `--save-maps`), after
/// the timed match.
#[allow(clippy::too_many_arguments)]
fn bench_pair(ds: &Dataset, xa: &str, xb: &str, a: &Prepared, b: &Prepared, opts: &CorrespondOptions, sparse: bool, spectra: f64, spectra_end_to_end: f64, pairs_dir: &Path, maps_dir: Option<&Path>, landmarks_dir: Option<&Path>) -> Result<BenchPair> {
    let given = landmarks_dir.map(|d| Landmarks::read(&d.join(format!("{xa}-{xb}.txt")), a.mesh.num_vertices(), b.mesh.num_vertices())).transpose()?;
    let with_landmarks;
    let opts = match &given {
        Some(l) => {
            with_landmarks = CorrespondOptions { landmarks: Some(l.pairs.clone()), ..opts.clone() };
            &with_landmarks
        }
        None => opts,
    };
    let t = Instant::now();
    let c = as_written(sparse, correspond(a, b, opts, &mut |_| {}).with_context(|| format!("{xa} -> {xb}"))?);
    let secs = t.elapsed().as_secs_f64();
    let best = &c.sparse.candidates[0];
    if let Some(dir) = maps_dir {
        let text = match c.dense.as_ref() {
            Some(d) => map_text(&d.map.images),
            None => pairs_text(&best.pairs),
        };
        write_text(&dir.join(format!("{xa}-{xb}.txt")), &text)?;
    }
    let sv = eval::read_vts(&ds.corres.join(format!("{xa}.vts")), a.mesh.num_vertices())?;
    let tv = eval::read_vts(&ds.corres.join(format!("{xb}.vts")), b.mesh.num_vertices())?;
    let symf = ds.corres.join(format!("{xb}.sym.vts"));
    let sym = if symf.is_file() { Some(eval::read_vts(&symf, b.mesh.num_vertices())?) } else { None };
    let gt = GroundTruth { source_vts: &sv, target_vts: &tv, target_sym: sym.as_deref() };
    let es = eval::evaluate_sparse(&b.fm, b.area(), &best.pairs, &gt, Some(&a.mesh))?;
    let ed = match c.dense.as_ref() {
        Some(d) => Some(eval::evaluate_map(&b.fm, b.area(), &d.map, &gt)?),
        None => None,
    };
    // Each finished start's error too (which the final score chose, and what the transport
    // polish changed: these are the maps before it).
    let mut finals = Vec::new();
    if !c.finals.is_empty() {
        let serde_json::Value::Array(rows) = finals_json(&c) else { unreachable!("finals_json is a list") };
        for (mut row, f) in rows.into_iter().zip(&c.finals) {
            // (Unless the transport polish replaced it: the finals are the maps before it.)
            let direct = match (&ed, f.kept) {
                (Some(e), true) if !c.polish.is_some_and(|p| p.accepted) => e.direct.mean,
                _ => eval::evaluate_map(&b.fm, b.area(), &f.map, &gt)?.direct.mean,
            };
            row["direct_mean"] = json!(direct);
            finals.push(row);
        }
    }
    // The reverse check's inverted map is scored too, whether or not it was kept.
    let mut reverse = reverse_json(&c);
    if let Some(r) = &c.reverse {
        reverse["direct_mean"] = json!(eval::evaluate_map(&b.fm, b.area(), &r.map, &gt)?.direct.mean);
    }
    let json = json!({
        "a": xa, "b": xb, "seconds": secs, "spectra_seconds": spectra, "second_look": c.sparse.second_look,
        "end_to_end_seconds": secs + spectra_end_to_end,
        "timings": c.timings.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
        "sparse": evaluation_json(&es),
        "dense": ed.as_ref().map(evaluation_json),
        "candidates": c.sparse.candidates.iter().enumerate().map(|(r, k)| -> Result<serde_json::Value> {
            // The first candidate is the one scored above.
            let e = if r == 0 { es.clone() } else { eval::evaluate_sparse(&b.fm, b.area(), &k.pairs, &gt, Some(&a.mesh))? };
            Ok(json!({
                "orientation": orientation_name(k.orientation), "cost": k.cost,
                "orientation_agreement": k.orientation_agreement, "dense_refined": k.dense_refined, "points": k.pairs.len(),
                "descriptor_residual": k.descriptor_residual, "spectral_start": k.spectral_start, "oriented_start": k.oriented_start,
                "loose_landmarks": k.loose_landmarks,
                // With symmetric credit too (null without B.sym.vts): a reflection has a large
                // direct and a small symmetric error, a front/back flip or a half turn both large.
                "direct_mean": e.direct.mean, "symmetric_mean": e.symmetric.as_ref().map(|s| s.mean),
            }))
        }).collect::<Result<Vec<_>>>()?,
        "screening": screening_json(&c),
        "repair": repair_json(&c),
        "polish": polish_json(&c),
        "reverse": reverse,
        "snap": snap_json(&c),
        "finals": finals,
    });
    write_text(&pairs_dir.join(format!("{xa}-{xb}.json")), &serde_json::to_string_pretty(&json)?)?;
    let sparse_direct = es.direct.mean;
    let e = ed.unwrap_or(es);
    let row = BenchRow {
        class: class_of(xa),
        direct: e.direct.mean,
        sym: e.symmetric.as_ref().map(|s| s.mean).unwrap_or(f64::NAN),
        sparse_direct,
        seconds: secs,
        end_to_end: secs + spectra_end_to_end,
    };
    Ok(BenchPair { row, errors: e.errors, sym_errors: e.sym_errors })
}

/// `f(0) .. f(n - 1)` on `jobs` threads (in order when `jobs` is 1), returned in index order.
/// `done(i, &result)` is called as each finishes, one call at a time. The first error (of `f`
/// or of `done`) stops the threads from starting further items and is returned.
fn run_jobs<T: Send>(jobs: usize, n: usize, f: impl Fn(usize) -> Result<T> + Sync, mut done: impl FnMut(usize, &T) -> Result<()> + Send) -> Result<Vec<T>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let next = AtomicUsize::new(0);
    struct State<T, D> {
        results: Vec<Option<T>>,
        error: Option<anyhow::Error>,
        done: D,
    }
    let state = Mutex::new(State { results: (0..n).map(|_| None).collect(), error: None, done: &mut done });
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, n.max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n || state.lock().unwrap_or_else(|e| e.into_inner()).error.is_some() {
                    break;
                }
                let r = f(i);
                let mut st = state.lock().unwrap_or_else(|e| e.into_inner());
                match r.and_then(|v| (st.done)(i, &v).map(|()| v)) {
                    Ok(v) => st.results[i] = Some(v),
                    Err(e) => {
                        if st.error.is_none() {
                            st.error = Some(e);
                        }
                    }
                }
            });
        }
    });
    let st = state.into_inner().unwrap_or_else(|e| e.into_inner());
    if let Some(e) = st.error {
        return Err(e);
    }
    Ok(st.results.into_iter().map(|r| r.expect("every item ran")).collect())
}

/// Reads "r g b" lines (0-255), one per vertex.
fn read_colors(path: &Path, n: usize) -> Result<Vec<[u8; 3]>> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let mut out = Vec::with_capacity(n);
    for (ln, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        let v: Vec<&str> = l.split_whitespace().collect();
        let c: Option<Vec<u8>> = v.iter().map(|t| t.parse::<u8>().ok()).collect();
        match c {
            Some(c) if c.len() == 3 => out.push([c[0], c[1], c[2]]),
            _ => bail!("{}: line {}: expected three integers 0-255 (r g b)", path.display(), ln + 1),
        }
    }
    if out.len() != n {
        bail!("{}: {} colours for {} vertices", path.display(), out.len(), n);
    }
    Ok(out)
}

/// `shapecorr render`.
pub fn render_cmd(mesh: PathBuf, colors: Option<PathBuf>, out: PathBuf, size: usize) -> Result<()> {
    use shapecorr::render::{raster, Canvas};
    let m = shapecorr::io::read_mesh(&mesh)?;
    let cols = match &colors {
        Some(p) => read_colors(p, m.num_vertices())?,
        None => vec![[200, 200, 200]; m.num_vertices()],
    };
    let views = raster::View::standard();
    let mut c = Canvas::new(views.len() * size, size, [255, 255, 255])?;
    for (i, v) in views.iter().enumerate() {
        raster::render_mesh(&mut c, (i * size, 0, size, size), &m, &cols, *v);
    }
    c.write_png(&out)?;
    Ok(())
}
