//! Subcommands.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use serde_json::json;
use shapecorr::laplacian::{LaplaceBeltrami, MassKind};
use shapecorr::spectral::{smallest_eigenpairs, EigenOptions};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser, Debug)]
#[command(name = "shapecorr", version, about = "Non-rigid shape correspondence (Dubrovina & Kimmel framework)")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Built-in demonstration on shapes made in code (no files needed): an L-shaped sheet in two
    /// bent poses (exact isometries, true map = identity) is matched (sparse, then dense),
    /// evaluated against the truth, and every output of `match` is written to DIR (pictures,
    /// colour PLYs, report.html). Fails (exit 2) if the mean error exceeds 0.02.
    Demo {
        /// Output directory (reused if an earlier demo wrote it).
        #[arg(long, default_value = "shapecorr-demo")]
        out: PathBuf,
        /// Replace the contents of an existing, non-empty output directory.
        #[arg(long)]
        force: bool,
        #[arg(long)]
        quiet: bool,
    },
    /// Write a mesh generated in code: sphere (icosphere, radius 1; resolution = subdivision
    /// level), torus (radii 1 and 0.4, resolution x resolution/2 segments),
    /// grid (unit square), cube (unit), cylinder (radius 1, height 2), strip (4 x 1) or
    /// bent-strip (the strip bent isometrically onto a cylinder of radius 1).
    Generate {
        /// sphere | torus | grid | cube | cylinder | strip | bent-strip
        shape: String,
        /// Subdivision level (sphere) or segments along the main direction (others).
        #[arg(short, long, default_value_t = 32)]
        resolution: usize,
        /// Output mesh (.off or .ply).
        #[arg(long)]
        out: PathBuf,
    },
    /// Print vertices, faces, area, components, boundary and non-manifold edges, degenerate faces
    /// and duplicate vertices of a mesh.
    Info {
        mesh: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Geodesic distances from source vertices (0-based), in mesh units; unreachable vertices
    /// are written as `inf`.
    Geodesic {
        mesh: PathBuf,
        /// Source vertices, comma separated (0-based).
        #[arg(long, value_delimiter = ',', required = true)]
        source: Vec<usize>,
        /// fmm (fast marching), heat (heat method) or dijkstra (edge graph).
        #[arg(long, default_value = "fmm")]
        method: String,
        /// Without --each: one distance per line per vertex (to the nearest source).
        /// With --each: an S x V float64 .npy, row s = distances from source s.
        #[arg(long)]
        out: PathBuf,
        /// Distances from each source separately, computed in parallel.
        #[arg(long)]
        each: bool,
        /// Heat method time step factor (t = factor * mean edge length^2).
        #[arg(long, default_value_t = 1.0)]
        heat_time: f64,
    },
    /// Farthest point sampling with fast-marching distances: one 0-based vertex per line, in
    /// sampling order (the first is the vertex farthest from vertex 0).
    Sample {
        mesh: PathBuf,
        /// Number of samples.
        #[arg(short, long)]
        n: usize,
        /// Refine with the two-optimal exchange.
        #[arg(long)]
        two_optimal: bool,
        #[arg(long)]
        out: PathBuf,
        /// Also write the S x S geodesic distance matrix of the samples as .npy.
        #[arg(long)]
        matrix: Option<PathBuf>,
        /// Print the seconds of the sampling and of the matrix on stderr.
        #[arg(long)]
        timings: bool,
    },
    /// Pointwise descriptors as an n x d float64 .npy: rows are vertices, or the FPS samples in
    /// sampling order with --samples.
    ///
    /// hks and wks use log-spaced times / energies from the spectrum (as pyFM's auto_HKS /
    /// auto_WKS, scaled); hkm needs --sources; hist-geodesic and hist-diffusion are
    /// area-weighted, L1-normalised distance histograms over all vertices.
    Descriptors {
        mesh: PathBuf,
        /// hks | wks | hkm | hist-geodesic | hist-diffusion
        #[arg(long)]
        kind: String,
        /// Eigenpairs used by the spectral kinds.
        #[arg(short, long, default_value_t = 100)]
        k: usize,
        /// Explicit HKS/HKM times (length^2), comma separated.
        #[arg(long, value_delimiter = ',')]
        times: Vec<f64>,
        /// Number of automatic times (HKS, HKM) or energies (WKS).
        #[arg(long, default_value_t = 16)]
        count: usize,
        /// Do not divide HKS/HKM/WKS columns by their heat trace / energy normaliser.
        #[arg(long)]
        no_scale: bool,
        /// HKM source vertices, comma separated (0-based).
        #[arg(long, value_delimiter = ',')]
        sources: Vec<usize>,
        /// Rows for N farthest point samples instead of every vertex.
        #[arg(long)]
        samples: Option<usize>,
        /// Histogram bins.
        #[arg(long, default_value_t = 32)]
        bins: usize,
        /// Histogram range (distance units). Default: sqrt(area) for geodesic histograms, the
        /// largest computed distance for diffusion ones.
        #[arg(long)]
        dmax: Option<f64>,
        /// Diffusion time (length^2) for hist-diffusion; default 0.01 * area.
        #[arg(long)]
        diffusion_time: Option<f64>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Sign sequences relating the eigenfunctions of A and B, ranked (direct map first for a
    /// bilaterally symmetric shape); JSON on stdout.
    Signs {
        a: PathBuf,
        b: PathBuf,
        /// Eigenpairs computed per shape.
        #[arg(short, long, default_value_t = 30)]
        k: usize,
        /// Non-constant eigenfunctions examined (measured on the TOSCA_r test pairs: the true
        /// sequence was among the two best for 82% of pairs with 6, 80% with 8, 73% with 12).
        #[arg(long, default_value_t = 8)]
        count: usize,
        /// Print JSON (the only output format; accepted for scripts).
        #[arg(long)]
        json: bool,
    },
    /// Correspondence from A to B: sparse matching (Dubrovina & Kimmel: coarse branch and
    /// bound, hierarchical refinement, ranked candidates), then a dense map (functional map
    /// with the sparse matches as landmarks, ZoomOut). Direction A to B: DIR/sparse.txt has
    /// lines "i j" (vertex i of A matched to vertex j of B), DIR/map.txt has one line per vertex
    /// i of A holding its vertex of B, DIR/fmap.npy is the k_B x k_A functional map from A to
    /// B; all indices 0-based. Also DIR/candidates.json and DIR/summary.json.
    Match {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Start the dense map from these matches instead of the sparse stage's: a text file of
        /// "i j" lines, vertex i of A matched to vertex j of B (0-based; '#' starts a comment),
        /// as in sparse.txt. The rest of the pipeline runs as usual (see the README, "Given
        /// matches").
        #[arg(long)]
        landmarks: Option<PathBuf>,
        #[command(flatten)]
        pipeline: crate::pipeline_cmds::PipelineArgs,
        #[command(flatten)]
        truth: crate::pipeline_cmds::TruthArgs,
        #[command(flatten)]
        flags: crate::pipeline_cmds::RunFlags,
    },
    /// Render a mesh to PNG off-screen (z-buffer, Lambert shading, vertex colours; front, side
    /// and back views side by side, framed automatically).
    Render {
        mesh: PathBuf,
        /// Vertex colours: a text file with one "r g b" line (0-255) per vertex; default grey.
        #[arg(long)]
        colors: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Side of each view in pixels.
        #[arg(long, default_value_t = 400)]
        size: usize,
    },
    /// Intrinsic reflection symmetry of a shape (left onto right): an orientation-reversing
    /// dense self-map (functional map with the orientation term reversed, then ZoomOut).
    /// Writes OUT with one line per vertex i: the vertex (0-based) that the symmetry sends i to.
    Symmetry {
        mesh: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Eigenpairs (ZoomOut's final basis size).
        #[arg(short, long, default_value_t = 100)]
        k: usize,
    },
    /// Error of a map with the standard protocol: for each ground-truth row k, the fast-marching
    /// geodesic distance on B between map(A.vts[k]) and B.vts[k], divided by sqrt(area of B).
    /// Accepts a dense map.txt (line i: vertex of B for vertex i of A) or a sparse "i j" file.
    Eval {
        /// map.txt (dense) or sparse.txt ("i j" lines), 0-based, A to B.
        #[arg(long)]
        map: PathBuf,
        /// The mesh of B (errors are measured on it).
        #[arg(long)]
        target: PathBuf,
        /// The mesh of A: lets sparse matches at vertices outside A.vts use the nearest row.
        #[arg(long)]
        source: Option<PathBuf>,
        /// Ground truth on A (1-based .vts).
        #[arg(long)]
        source_vts: PathBuf,
        /// Ground truth on B (1-based .vts), row k corresponding to row k of --source-vts.
        #[arg(long)]
        target_vts: PathBuf,
        /// Left/right symmetric image of each row on B (1-based .sym.vts): adds the
        /// symmetric-credit error.
        #[arg(long)]
        target_sym: Option<PathBuf>,
        /// Write the JSON here (otherwise it goes to stdout).
        #[arg(long)]
        json: Option<PathBuf>,
        /// Cumulative error curve (0 to 0.25) as PNG: direct in blue, symmetric credit in orange.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Matches and evaluates every listed pair of a dataset (TOSCA_r / FAUST_r layout: meshes in
    /// DIR or DIR/vtx_5k, ground truth in corres/), each shape's spectrum computed once. Writes
    /// OUT/pairs/A-B.json, OUT/summary.md, OUT/summary.json and OUT/curve.png.
    Bench {
        /// Dataset folder.
        #[arg(long, default_value = "../shared/data/TOSCA_Isometric_5k")]
        dataset: PathBuf,
        /// Pairs file (two names per line), or "all" for every pair of the meshes present.
        /// Default: DIR/test_pairs.txt when all its shapes are present, else all pairs.
        #[arg(long)]
        pairs: Option<String>,
        #[arg(long, default_value = "bench-out")]
        out: PathBuf,
        /// At most N pairs, evenly spread over the list (0: all).
        #[arg(long, default_value_t = 0)]
        limit: usize,
        /// Pairs (and spectra) computed at the same time. Each match is itself parallel, so on
        /// a machine with few cores 1 is as fast; with more than 1 the per-pair times include
        /// the contention (time with 1 for the speed tables).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Compute both shapes' spectra for every pair, at the same time, as `shapecorr match`
        /// does, and count that wall time end to end (and as the pair's spectra_seconds).
        /// Otherwise each shape's spectrum is computed once, ahead of the pairs, and a pair's
        /// end-to-end time adds the two shapes' spectrum times, as if they were computed one
        /// after the other.
        #[arg(long)]
        spectra_per_pair: bool,
        /// Also write each pair's map as OUT/maps/A-B.txt: the dense map in `match`'s map.txt
        /// format (line i: the 0-based vertex of B matched to vertex i of A), or with --sparse
        /// the first candidate's "i j" lines as in sparse.txt. Written after the match, so not
        /// timed.
        #[arg(long)]
        save_maps: bool,
        /// Start each pair's dense map from given matches: DIR/A-B.txt, "i j" lines as for
        /// `match --landmarks` (every listed pair needs its file; see the README, "Given
        /// matches").
        #[arg(long)]
        landmarks_dir: Option<PathBuf>,
        #[command(flatten)]
        pipeline: crate::pipeline_cmds::PipelineArgs,
        #[command(flatten)]
        flags: crate::pipeline_cmds::RunFlags,
    },
    /// The k smallest eigenpairs of L phi = lambda M phi (cotangent stiffness, lumped mass).
    Spectrum {
        mesh: PathBuf,
        /// Number of eigenpairs (the constant null vector included).
        #[arg(short, long, default_value_t = 100)]
        k: usize,
        /// JSON output: eigenvalues (ascending, 1/length^2), max_residual, seconds.
        #[arg(long)]
        out: PathBuf,
        /// Also write the eigenvectors as an n x k float64 .npy (M-orthonormal columns).
        #[arg(long)]
        vectors: Option<PathBuf>,
        /// Scale the mesh to unit total area first (eigenvalues then multiply by the area).
        #[arg(long)]
        normalize_area: bool,
        /// Lumped mass: voronoi (mixed Voronoi, as libigl) or barycentric.
        #[arg(long, default_value = "voronoi")]
        mass: String,
        /// Krylov block size.
        #[arg(long, default_value_t = EigenOptions::default().block_size)]
        block: usize,
        /// Krylov basis size (default: max(5k/2, k + 8 * block)).
        #[arg(long)]
        basis: Option<usize>,
    },
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Demo { out, force, quiet } => demo(out, force, quiet),
        Command::Generate { shape, resolution, out } => generate(&shape, resolution, out),
        Command::Info { mesh, json } => info(mesh, json),
        Command::Match { a, b, out, landmarks, pipeline, truth, flags } => crate::pipeline_cmds::match_cmd(a, b, out, landmarks, pipeline, truth, flags),
        Command::Symmetry { mesh, out, k } => crate::pipeline_cmds::symmetry_cmd(mesh, out, k),
        Command::Render { mesh, colors, out, size } => crate::pipeline_cmds::render_cmd(mesh, colors, out, size),
        Command::Eval { map, target, source, source_vts, target_vts, target_sym, json, plot } => {
            crate::pipeline_cmds::eval_cmd(map, target, source, source_vts, target_vts, target_sym, json, plot)
        }
        Command::Bench { dataset, pairs, out, limit, jobs, spectra_per_pair, save_maps, landmarks_dir, pipeline, flags } => crate::pipeline_cmds::bench_cmd(dataset, pairs, out, limit, jobs, spectra_per_pair, save_maps, landmarks_dir, pipeline, flags),
        Command::Descriptors { mesh, kind, k, times, count, no_scale, sources, samples, bins, dmax, diffusion_time, out } => {
            descriptors(DescriptorArgs { mesh, kind, k, times, count, scaled: !no_scale, sources, samples, bins, dmax, diffusion_time, out })
        }
        Command::Signs { a, b, k, count, json: _ } => signs(a, b, k, count),
        Command::Geodesic { mesh, source, method, out, each, heat_time } => {
            geodesic(mesh, &source, &method, out, each, heat_time)
        }
        Command::Sample { mesh, n, two_optimal, out, matrix, timings } => {
            sample(mesh, n, two_optimal, out, matrix, timings)
        }
        Command::Spectrum { mesh, k, out, vectors, normalize_area, mass, block, basis } => {
            spectrum(mesh, k, out, vectors, normalize_area, &mass, block, basis)
        }
    }
}

fn info(path: PathBuf, as_json: bool) -> Result<()> {
    let mesh = shapecorr::io::read_mesh(&path)?;
    let s = mesh.stats();
    if as_json {
        let v = json!({
            "vertices": s.vertices,
            "faces": s.faces,
            "area": s.area,
            "components": s.components,
            "boundary_edges": s.boundary_edges,
            "non_manifold_edges": s.non_manifold_edges,
            "degenerate_faces": s.degenerate_faces,
            "duplicate_vertices": s.duplicate_vertices,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("file:               {}", path.display());
        println!("vertices:           {}", s.vertices);
        println!("faces:              {}", s.faces);
        println!("area:               {}", s.area);
        println!("components:         {}", s.components);
        println!("boundary edges:     {}", s.boundary_edges);
        println!("non-manifold edges: {}", s.non_manifold_edges);
        println!("degenerate faces:   {}", s.degenerate_faces);
        println!("duplicate vertices: {}", s.duplicate_vertices);
    }
    Ok(())
}

fn parse_mass(s: &str) -> Result<MassKind> {
    Ok(match s {
        "voronoi" => MassKind::Voronoi,
        "barycentric" => MassKind::Barycentric,
        _ => bail!("--mass must be 'voronoi' or 'barycentric', not '{s}'"),
    })
}

fn spectrum(
    path: PathBuf,
    k: usize,
    out: PathBuf,
    vectors: Option<PathBuf>,
    normalize_area: bool,
    mass: &str,
    block: usize,
    basis: Option<usize>,
) -> Result<()> {
    let t0 = Instant::now();
    let mut mesh = shapecorr::io::read_mesh(&path)?;
    if normalize_area {
        let s = 1.0 / mesh.area().sqrt();
        mesh.positions.iter_mut().for_each(|p| *p = [p[0] * s, p[1] * s, p[2] * s]);
    }
    let lb = LaplaceBeltrami::new(&mesh, parse_mass(mass)?).with_context(|| format!("{}", path.display()))?;
    let opts = EigenOptions { block_size: block, basis_size: basis, ..Default::default() };
    let (pairs, info) = smallest_eigenpairs(&lb, k, &opts).with_context(|| format!("{}", path.display()))?;
    let seconds = t0.elapsed().as_secs_f64();
    let v = json!({
        "mesh": path.display().to_string(),
        "vertices": mesh.num_vertices(),
        "k": k,
        "eigenvalues": pairs.values,
        "max_residual": info.max_residual,
        "seconds": seconds,
        "normalize_area": normalize_area,
        "solver": {
            "method": format!("{:?}", info.method),
            "restarts": info.restarts,
            "operator_applications": info.operator_applications,
            "null_vectors": info.null_vectors,
            "shift": info.shift,
            "factor_seconds": info.factor_seconds,
            "eigensolver_seconds": info.total_seconds,
        },
    });
    let text = serde_json::to_string_pretty(&v)?;
    shapecorr::io::write_atomic(&out, |w| w.write_all(text.as_bytes()))?;
    if let Some(vp) = vectors {
        let (n, kk) = (pairs.vectors.nrows(), pairs.vectors.ncols());
        let mut data = vec![0.0; n * kk];
        for j in 0..kk {
            for (i, x) in pairs.vectors.col_as_slice(j).iter().enumerate() {
                data[i * kk + j] = *x;
            }
        }
        shapecorr::io::write_npy_f64(&vp, n, kk, &data)?;
    }
    Ok(())
}

fn generate(shape: &str, r: usize, out: PathBuf) -> Result<()> {
    use shapecorr::shapes;
    if r == 0 {
        bail!("--resolution must be at least 1");
    }
    let mesh = match shape {
        "sphere" => {
            if r > 9 {
                bail!("sphere resolution is a subdivision level; at most 9 (2.6M vertices)");
            }
            shapes::icosphere(r, 1.0)
        }
        "torus" => shapes::torus(r.max(3), (r / 2).max(3), 1.0, 0.4),
        "grid" => shapes::grid(r, r, 1.0, 1.0),
        "cube" => shapes::cube(r, 1.0),
        "cylinder" => shapes::cylinder(r.max(3), r, 1.0, 2.0),
        "strip" => shapes::grid(4 * r, r, 4.0, 1.0),
        "bent-strip" => shapes::bent_strip(4 * r, r, 4.0, 1.0, 1.0),
        _ => bail!("unknown shape '{shape}': sphere, torus, grid, cube, cylinder, strip or bent-strip"),
    };
    shapecorr::io::write_mesh(&out, &mesh)?;
    eprintln!("{}: {} vertices, {} faces", out.display(), mesh.num_vertices(), mesh.num_faces());
    Ok(())
}

fn demo(out: PathBuf, force: bool, quiet: bool) -> Result<()> {
    use shapecorr::shapes;
    // Two poses of one L-shaped sheet (arms of different lengths, so the only isometry is the
    // identity), bent around different axes: exact isometries with the same vertex order, so
    // the true map is the identity.
    let flat = shapes::l_sheet(24);
    let a = shapes::bend(&flat, 0, 1.1);
    let b = shapes::bend(&flat, 1, 0.8);
    let n = a.num_vertices();
    println!("shapecorr demo: an L-shaped sheet ({n} vertices) in two bent poses, true map = identity");
    let marker = out.join(".shapecorr-demo");
    let ours = marker.is_file();
    crate::pipeline_cmds::prepare_output_dir(&out, force || ours)?;
    std::fs::write(&marker, "written by shapecorr demo\n").with_context(|| marker.display().to_string())?;
    let t0 = Instant::now();
    let mut progress = |s: &str| {
        if !quiet {
            eprintln!("[{:6.2}s] {s}", t0.elapsed().as_secs_f64());
        }
    };
    progress("spectra");
    let p = crate::pipeline_cmds::PipelineArgs::default_for_demo();
    let (x, y) = (shapecorr::correspond::Prepared::new(a, p.k)?, shapecorr::correspond::Prepared::new(b, p.k)?);
    // Spectra of isometric shapes agree.
    let worst = (1..20).map(|i| (x.pairs.values[i] * x.area() - y.pairs.values[i] * y.area()).abs() / (x.pairs.values[i] * x.area())).fold(0.0, f64::max);
    println!("spectra of the two poses: largest relative difference of the first 20 eigenvalues {worst:.1e}");
    let ids: Vec<usize> = (0..n).collect();
    let truth = crate::pipeline_cmds::Truth { source_vts: ids.clone(), target_vts: ids, target_sym: None };
    let t_spectra = t0.elapsed().as_secs_f64();
    let s = crate::pipeline_cmds::run_match(&x, &y, ("pose A", "pose B"), &out, &p, None, Some(&truth), t0, t_spectra, &mut progress)?;
    let mean = s["evaluation"]["dense"]["direct"]["mean"].as_f64().context("no dense evaluation")?;
    let within = s["evaluation"]["dense"]["direct"]["within_0.05"].as_f64().unwrap_or(0.0);
    println!(
        "dense map A -> B: mean error {:.4} of sqrt(area) (x100: {:.2}), {:.1}% of points within 0.05; {:.2} s",
        mean,
        100.0 * mean,
        100.0 * within,
        t0.elapsed().as_secs_f64()
    );
    println!("outputs in {}: map.txt, sparse.txt, candidates.json, fmap.npy, a_colored.ply, b_colored.ply, match.png, candidates.png, report.html, summary.json", out.display());
    // The stated bound: the demo fails (exit 2) if the map is not close to the identity.
    if !(mean <= DEMO_BOUND) {
        bail!("demo: mean error {mean:.4} above the bound {DEMO_BOUND}");
    }
    println!("within the demo's bound (mean error <= {DEMO_BOUND})");
    Ok(())
}

/// Mean normalised error the demo must stay under.
pub const DEMO_BOUND: f64 = 0.02;

fn geodesic(path: PathBuf, sources: &[usize], method: &str, out: PathBuf, each: bool, heat_time: f64) -> Result<()> {
    use shapecorr::geodesic::{dijkstra, FastMarching, Source};
    use shapecorr::heat::{HeatDistanceSolver, HeatOptions};
    let mesh = shapecorr::io::read_mesh(&path)?;
    let n = mesh.num_vertices();
    if let Some(&s) = sources.iter().find(|&&s| s >= n) {
        bail!("{}: source vertex {s} out of range (mesh has {n} vertices)", path.display());
    }
    let fields: Vec<Vec<f64>> = match (method, each) {
        ("fmm", true) => FastMarching::new(&mesh).distances_each(sources)?,
        ("fmm", false) => {
            let src: Vec<Source> = sources.iter().map(|&s| Source::Vertex(s)).collect();
            vec![FastMarching::new(&mesh).distances(&src, f64::INFINITY)?]
        }
        ("heat", _) => {
            let solver = HeatDistanceSolver::new(&mesh, &HeatOptions { time_factor: heat_time, ..Default::default() })
                .with_context(|| path.display().to_string())?;
            if each {
                sources.iter().map(|&s| solver.distance(&[s])).collect::<shapecorr::Result<_>>()?
            } else {
                vec![solver.distance(sources)?]
            }
        }
        ("dijkstra", true) => sources.iter().map(|&s| dijkstra(&mesh, &[s], f64::INFINITY)).collect::<shapecorr::Result<_>>()?,
        ("dijkstra", false) => vec![dijkstra(&mesh, sources, f64::INFINITY)?],
        _ => bail!("--method must be fmm, heat or dijkstra, not '{method}'"),
    };
    if each {
        let data: Vec<f64> = fields.concat();
        shapecorr::io::write_npy_f64(&out, fields.len(), n, &data)?;
    } else {
        shapecorr::io::write_atomic(&out, |w| {
            for d in &fields[0] {
                writeln!(w, "{d}")?;
            }
            Ok(())
        })?;
    }
    Ok(())
}

fn sample(path: PathBuf, n: usize, two_optimal: bool, out: PathBuf, matrix: Option<PathBuf>, timings: bool) -> Result<()> {
    use shapecorr::geodesic::FastMarching;
    use shapecorr::sampling::{farthest_point_sampling, FpsOptions};
    let mesh = shapecorr::io::read_mesh(&path)?;
    let t0 = Instant::now();
    let fm = FastMarching::new(&mesh);
    let s = farthest_point_sampling(&fm, n, &FpsOptions { two_optimal, ..Default::default() })
        .with_context(|| path.display().to_string())?;
    shapecorr::io::write_atomic(&out, |w| {
        for v in &s.samples {
            writeln!(w, "{v}")?;
        }
        Ok(())
    })?;
    let fps_seconds = t0.elapsed().as_secs_f64();
    if let Some(mp) = matrix {
        let t1 = Instant::now();
        let d = fm.distance_matrix(&s.samples)?;
        if timings {
            eprintln!("matrix_seconds {:.3}", t1.elapsed().as_secs_f64());
        }
        shapecorr::io::write_npy_f64(&mp, n, n, &d)?;
    }
    if timings {
        eprintln!("fps_seconds {fps_seconds:.3}");
    }
    eprintln!("{} samples, covering radius {}", s.samples.len(), s.covering_radius);
    Ok(())
}

/// A mesh with its operator and eigenpairs.
struct Spectral {
    mesh: shapecorr::Mesh,
    lb: LaplaceBeltrami,
    pairs: shapecorr::spectral::Eigenpairs,
}

fn load_spectral(path: &PathBuf, k: usize) -> Result<Spectral> {
    let mesh = shapecorr::io::read_mesh(path)?;
    let lb = LaplaceBeltrami::new(&mesh, MassKind::Voronoi).with_context(|| path.display().to_string())?;
    let (pairs, _) = smallest_eigenpairs(&lb, k, &EigenOptions::default()).with_context(|| path.display().to_string())?;
    Ok(Spectral { mesh, lb, pairs })
}

struct DescriptorArgs {
    mesh: PathBuf,
    kind: String,
    k: usize,
    times: Vec<f64>,
    count: usize,
    scaled: bool,
    sources: Vec<usize>,
    samples: Option<usize>,
    bins: usize,
    dmax: Option<f64>,
    diffusion_time: Option<f64>,
    out: PathBuf,
}

fn descriptors(a: DescriptorArgs) -> Result<()> {
    use shapecorr::descriptors as d;
    use shapecorr::geodesic::FastMarching;
    let s = load_spectral(&a.mesh, a.k)?;
    let n = s.mesh.num_vertices();
    let fm = FastMarching::new(&s.mesh);
    let rows: Vec<usize> = match a.samples {
        Some(count) => {
            shapecorr::sampling::farthest_point_sampling(&fm, count, &Default::default())
                .with_context(|| a.mesh.display().to_string())?
                .samples
        }
        None => (0..n).collect(),
    };
    let times = if a.times.is_empty() { d::default_hks_times(&s.pairs.values, a.count)? } else { a.times.clone() };
    let area: f64 = s.lb.mass.iter().sum();
    let full = match a.kind.as_str() {
        "hks" => Some(d::hks(&s.pairs, &times, a.scaled)),
        "wks" => {
            let (e, sigma) = d::default_wks_energies(&s.pairs.values, a.count)?;
            Some(d::wks(&s.pairs, &e, sigma, a.scaled)?)
        }
        "hkm" => {
            if a.sources.is_empty() {
                bail!("--kind hkm needs --sources");
            }
            Some(d::hkm(&s.pairs, &a.sources, &times, a.scaled)?)
        }
        "hist-geodesic" | "hist-diffusion" => None,
        other => bail!("unknown --kind '{other}': hks, wks, hkm, hist-geodesic or hist-diffusion"),
    };
    let desc = match full {
        Some(m) => faer::Mat::from_fn(rows.len(), m.ncols(), |i, j| m[(rows[i], j)]),
        None => {
            let (dist, default_dmax) = if a.kind == "hist-geodesic" {
                (fm.distances_each(&rows)?, area.sqrt())
            } else {
                let t = a.diffusion_time.unwrap_or(0.01 * area);
                let dist: Vec<Vec<f64>> =
                    rows.iter().map(|&r| d::diffusion_distances_from(&s.pairs, t, r)).collect::<shapecorr::Result<_>>()?;
                let m = dist.iter().flatten().cloned().fold(0.0, f64::max);
                (dist, m)
            };
            let opts = d::HistogramOptions { bins: a.bins, d_max: a.dmax.unwrap_or(default_dmax) };
            d::distance_histograms(&dist, &s.lb.mass, &opts)?
        }
    };
    shapecorr::io::write_npy_f64(&a.out, desc.nrows(), desc.ncols(), &d::to_row_major(&desc))?;
    Ok(())
}

fn signs(a: PathBuf, b: PathBuf, k: usize, count: usize) -> Result<()> {
    use shapecorr::descriptors::signs::{sign_sequences, SignInput, SignOptions};
    let (x, y) = (load_spectral(&a, k)?, load_spectral(&b, k)?);
    let r = sign_sequences(
        &SignInput { mesh: &x.mesh, pairs: &x.pairs, mass: &x.lb.mass },
        &SignInput { mesh: &y.mesh, pairs: &y.pairs, mass: &y.lb.mass },
        &SignOptions { count, ..Default::default() },
    )?;
    let cands: Vec<serde_json::Value> = r
        .candidates
        .iter()
        .enumerate()
        .map(|(i, c)| {
            json!({
                "rank": i + 1,
                "signs": r.used.iter().map(|&u| c.signs[u]).collect::<Vec<_>>(),
                "cost": c.cost,
                "orientation_score": c.orientation_score,
                "orientation": if c.preserving { "preserving" } else { "reversing" },
            })
        })
        .collect();
    let v = json!({
        "a": a.display().to_string(),
        "b": b.display().to_string(),
        "eigenfunctions": r.used,
        "fixed": r.fixed,
        "ambiguous": r.ambiguous,
        "candidates": cands,
    });
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}

