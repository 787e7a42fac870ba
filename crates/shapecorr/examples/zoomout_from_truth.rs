//! How far the dense stage's refinement is from the ground truth when it starts from the
//! truth itself: for each listed pair (A, B) of a benchmark with `.vts` ground truth, the
//! true map from A to B (each ground-truth vertex of A sent to its true vertex of B; the other
//! vertices of A take the image of a neighbour, breadth first) is projected onto the first 30
//! eigenfunctions of each shape (`C = phi_A^T M_A phi_B[images]`, area-normalised bases), and
//! that functional map goes through
//! - `proj100`: the pointwise map of the truth's own 100 x 100 functional map (no ZoomOut):
//!   what the 100-function basis can express;
//! - `zoomout`: the final ZoomOut of `correspond` (30 to 100 functions in steps of 5, the
//!   intermediate maps on 1000 farthest vertices of A);
//! - `one_sided` and `bidirectional`: the transport polish from that ZoomOut's map cut to 50
//!   functions, one-sided in steps of 5 (the default before the seventh session of
//!   2026-12-18) or both ways in steps of 10 (the default since);
//! - `snapped`: the local rigid snap of `correspond`'s last step (`dense::snap`, default
//!   options) from the `bidirectional` map;
//! - `reprojected`: that snapped map's functional map in the solver's 100-function bases, its
//!   pointwise map, snapped again (`correspond`'s default, one re-projection);
//! - `snap_truth`: the snap from the true map itself (how far the snap moves the truth);
//! - `arap_snapped`, `arap_reprojected`, `arap_truth`: the same three with the ARAP step
//!   before each snap (`dense::arap`, default options; `correspond`'s default since the
//!   seventh sitting of the session of 2026-12-24): snap(arap(`bidirectional`)), then
//!   snap(arap(its re-projection)), and snap(arap(the true map)).
//!
//! Each is scored by the standard protocol (mean direct error x100 over the ground-truth rows,
//! geodesic on B by fast marching over sqrt(area of B)).
//!
//! ```text
//! cargo run --release --example zoomout_from_truth -- [--dataset DIR] [--pairs FILE] [--limit N]
//! ```
//! `DIR` defaults to `../shared/data/TOSCA_Isometric_5k` (meshes in `DIR/vtx_5k`, ground truth
//! in `DIR/vtx_5k/corres`), `FILE` to `DIR/test_pairs.txt` (every pair of the meshes present
//! when it names one that is not there, as `shapecorr bench`); `--limit N` takes every
//! `len / N`-th pair. One line per pair, then the means.

use shapecorr::correspond::{PolishOptions, Prepared};
use shapecorr::dense::zoomout::{fmap_from_pointwise, ZoomOutOptions};
use shapecorr::dense::{DenseOptions, DenseShape, DenseSolver, VertexMap};
use shapecorr::eval::{evaluate_map, read_vts, GroundTruth};
use std::io::Write;
use std::path::{Path, PathBuf};

fn main() {
    if let Err(e) = run() {
        eprintln!("zoomout_from_truth: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let mut dataset = PathBuf::from("../shared/data/TOSCA_Isometric_5k");
    let (mut pairs, mut limit) = (None, 0usize);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--dataset" => dataset = PathBuf::from(value()?),
            "--pairs" => pairs = Some(PathBuf::from(value()?)),
            "--limit" => limit = value()?.parse().map_err(|e| format!("--limit: {e}"))?,
            o => return Err(format!("unknown argument '{o}' (--dataset DIR, --pairs FILE, --limit N)")),
        }
    }
    let meshes = dataset.join("vtx_5k");
    let pairs = pairs.unwrap_or_else(|| dataset.join("test_pairs.txt"));
    if !meshes.is_dir() || !pairs.is_file() {
        return Err(format!("no benchmark data at {} (meshes in vtx_5k/, pairs in {}): pass --dataset DIR", dataset.display(), pairs.display()));
    }
    let text = std::fs::read_to_string(&pairs).map_err(|e| format!("{}: {e}", pairs.display()))?;
    let mut list: Vec<(String, String)> = text.lines().filter_map(|l| {
        let v: Vec<&str> = l.split_whitespace().collect();
        (v.len() >= 2).then(|| (v[0].to_string(), v[1].to_string()))
    }).collect();
    // As `shapecorr bench`: when the list names a shape that is not there (FAUST_5k's list
    // names the whole of FAUST), every pair of the meshes present, in name order.
    let present = |n: &str| meshes.join(format!("{n}.off")).is_file();
    if list.iter().any(|(a, b)| !present(a) || !present(b)) {
        let mut names: Vec<String> = std::fs::read_dir(&meshes).map_err(|e| format!("{}: {e}", meshes.display()))?
            .filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".off").map(str::to_string))
            .collect();
        names.sort();
        list = names.iter().enumerate().flat_map(|(i, a)| names[i + 1..].iter().map(move |b| (a.clone(), b.clone()))).collect();
    }
    if limit > 0 && limit < list.len() {
        let stride = list.len() / limit;
        list = list.into_iter().step_by(stride).take(limit).collect();
    }
    let names = ["proj100", "zoomout", "one_sided", "bidirectional", "snapped", "reprojected", "snap_truth", "arap_snapped", "arap_reprojected", "arap_truth"];
    let mut sums = [0.0; 10];
    let mut out = std::io::stdout().lock();
    for (an, bn) in &list {
        let errs = pair(&meshes, an, bn)?;
        writeln!(out, "{an} {bn} {}", names.iter().zip(&errs).map(|(n, e)| format!("{n} {e:.3}")).collect::<Vec<_>>().join(" ")).map_err(|e| format!("stdout: {e}"))?;
        for (s, e) in sums.iter_mut().zip(&errs) {
            *s += e;
        }
    }
    let n = list.len().max(1) as f64;
    writeln!(out, "mean over {} pairs: {}", list.len(), names.iter().zip(&sums).map(|(m, s)| format!("{m} {:.3}", s / n)).collect::<Vec<_>>().join(" ")).map_err(|e| format!("stdout: {e}"))?;
    Ok(())
}

/// The ten errors (x100) of one pair.
fn pair(meshes: &Path, an: &str, bn: &str) -> Result<[f64; 10], String> {
    let load = |name: &str| -> Result<(Prepared, Vec<usize>), String> {
        let mesh = shapecorr::io::read_mesh(meshes.join(format!("{name}.off"))).map_err(|e| e.to_string())?;
        let p = Prepared::new(mesh, 100).map_err(|e| e.to_string())?;
        let vts = read_vts(&meshes.join("corres").join(format!("{name}.vts")), p.mesh.num_vertices()).map_err(|e| e.to_string())?;
        Ok((p, vts))
    };
    let ((a, va), (b, vb)) = (load(an)?, load(bn)?);
    let gt = GroundTruth { source_vts: &va, target_vts: &vb, target_sym: None };
    let truth = true_map(&a.mesh, &va, &vb);
    let ev = |m: &[usize]| evaluate_map(&b.fm, b.area(), &VertexMap { images: m.to_vec() }, &gt).map(|e| e.direct.mean * 100.0).map_err(|e| e.to_string());
    let (da, db) = (
        DenseShape { mesh: &a.mesh, mass: &a.lb.mass, pairs: &a.pairs },
        DenseShape { mesh: &b.mesh, mass: &b.lb.mass, pairs: &b.pairs },
    );
    let solver = DenseSolver::new(&da, &db, &DenseOptions::default()).map_err(|e| e.to_string())?;
    // The solver's bases: area-normalised, orthonormal in M / area.
    let ea = a.pairs.area_normalized(a.area());
    let eb = b.pairs.area_normalized(b.area());
    let mass: Vec<f64> = a.lb.mass.iter().map(|m| m / a.area()).collect();
    let project = |k: usize| fmap_from_pointwise(ea.vectors.as_ref(), &mass, eb.vectors.as_ref(), &truth, k, k);
    let proj100 = solver.pointwise(&project(100));
    let z = solver.dense_map_from(project(30));
    let p = PolishOptions::default();
    let cut = z.c_ba.as_ref().submatrix(0, 0, p.from, p.from).to_owned();
    let t = Some(p.transport);
    let one_sided = solver.dense_map_from_with(cut.clone(), &ZoomOutOptions { transport: t, ..Default::default() });
    let both = solver.dense_map_bidirectional(cut, &ZoomOutOptions { transport: t, step: p.step, ..Default::default() });
    let snap = |m: &[usize]| shapecorr::dense::snap::snap(&a.mesh, &b.mesh, m, &Default::default()).map(|s| s.images).map_err(|e| e.to_string());
    let snapped = snap(&both.map.images)?;
    // As `correspond`: in the solver's bases (100 functions here).
    let reprojected = solver.reproject_snapped(&snapped, &Default::default()).map_err(|e| e.to_string())?.ok_or("the snapped map does not fit the solver's bases")?;
    let snap_truth = snap(&truth)?;
    // With the ARAP step before each snap.
    let arap_snap = |m: &[usize]| -> Result<Vec<usize>, String> {
        let d = shapecorr::dense::arap::arap(&a.mesh, &b.mesh, m, &Default::default()).map_err(|e| e.to_string())?;
        snap(&d.images)
    };
    let arap_snapped = arap_snap(&both.map.images)?;
    let arap_reprojected = arap_snap(&solver.reproject(&arap_snapped).ok_or("the snapped map does not fit the solver's bases")?)?;
    let arap_truth = arap_snap(&truth)?;
    Ok([ev(&proj100)?, ev(&z.map.images)?, ev(&one_sided.map.images)?, ev(&both.map.images)?, ev(&snapped)?, ev(&reprojected)?, ev(&snap_truth)?, ev(&arap_snapped)?, ev(&arap_reprojected)?, ev(&arap_truth)?])
}

/// The true map from A to B (length `nA`): ground-truth row `k` sends `va[k]` to `vb[k]` (the
/// first row of a vertex counts); every other vertex of A takes the image of an edge
/// neighbour that has one, breadth first (vertices that none reaches keep vertex 0).
fn true_map(a: &shapecorr::Mesh, va: &[usize], vb: &[usize]) -> Vec<usize> {
    let n = a.num_vertices();
    let mut images = vec![usize::MAX; n];
    for (&v, &w) in va.iter().zip(vb) {
        if images[v] == usize::MAX {
            images[v] = w;
        }
    }
    let mut adj = vec![Vec::new(); n];
    for f in &a.faces {
        for i in 0..3 {
            adj[f[i]].push(f[(i + 1) % 3]);
            adj[f[(i + 1) % 3]].push(f[i]);
        }
    }
    let mut front: Vec<usize> = (0..n).filter(|&v| images[v] != usize::MAX).collect();
    while !front.is_empty() {
        let mut next = Vec::new();
        for &v in &front {
            for &w in &adj[v] {
                if images[w] == usize::MAX {
                    images[w] = images[v];
                    next.push(w);
                }
            }
        }
        front = next;
    }
    images.iter().map(|&w| if w == usize::MAX { 0 } else { w }).collect()
}
