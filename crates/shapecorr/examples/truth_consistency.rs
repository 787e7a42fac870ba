//! Which ground-truth rows of a benchmark are not consistent with the rest of their class,
//! and how much of a map's error they carry.
//!
//! A row `k` of the `.vts` files names one point on every shape of a class (`X.vts[k]`, a
//! 0-based vertex of X once read). If the truth is right, the geodesic distances from that
//! point to a few landmark rows are about the same on every shape of the class (the poses are
//! near-isometric). A row whose point sits on the wrong one of two surface sheets that touch
//! in space (thighs pressed together, an arm on the body) has very different distances on
//! that shape. For each shape X and row k:
//! - `g_X[k][l]` = geodesic distance on X (fast marching) from `X.vts[landmark l]` to
//!   `X.vts[k]`, divided by sqrt(area of X);
//! - `c_X(k)` = the median over the other shapes Y of the class of the median over the
//!   landmarks of `|g_X[k][l] - g_Y[k][l]|`;
//! - the row is flagged on X when `c_X(k)` exceeds `--threshold` (units of sqrt(area)).
//!
//! The landmarks are `--landmarks` rows spread by farthest point sampling (in space) over the
//! first shape of the class, from row 0. Classes are the shape names less their trailing
//! digits; a class needs at least 3 shapes.
//!
//! With `--maps DIR` (the layout of `shapecorr bench --save-maps`: `DIR/A-B.txt`, one line per
//! vertex of A holding its 0-based vertex of B; shape names without `-`), each listed pair's map is scored by the
//! standard protocol on all rows, and again on the rows flagged on neither A nor B, with the
//! means per class. The first is the benchmark's number; the second says how much of it the
//! flagged rows carry. It is a diagnosis, not a replacement for the protocol.
//!
//! Also per pair, the contact rows: those whose image lies within one mean edge length of the
//! true vertex in space but more than 0.1 sqrt(area) from it on the surface of B, and how many
//! of them the image fits better than the true vertex does (the median over the landmarks of
//! `|d_A(landmark row, row) - d_B(landmark row, vertex)|`, distances over sqrt(area)), with
//! their share of the pair's summed error.
//!
//! ```text
//! cargo run --release --example truth_consistency -- [--dataset DIR] [--landmarks N] [--threshold T] [--maps DIR]
//! ```
//! `DIR` defaults to `../shared/data/TOSCA_Isometric_5k` (meshes in `DIR/vtx_5k`, ground truth
//! in `DIR/vtx_5k/corres`); `N` to 40; `T` to 0.1.

use shapecorr::dense::{euclidean_fps, VertexMap};
use shapecorr::eval::{evaluate_map, read_vts, GroundTruth};
use shapecorr::geodesic::{FastMarching, Source};
use shapecorr::Mesh;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

fn main() {
    if let Err(e) = run() {
        eprintln!("truth_consistency: {e}");
        std::process::exit(1);
    }
}

/// One shape: its mesh, marcher, area, ground-truth rows (0-based vertices), and the
/// distances from its landmark rows to every vertex (`landmark x V`, over sqrt(area)).
struct Shape {
    mesh: Mesh,
    fm: FastMarching,
    area: f64,
    vts: Vec<usize>,
    from_landmarks: Vec<Vec<f64>>,
}

fn run() -> Result<(), String> {
    let mut dataset = PathBuf::from("../shared/data/TOSCA_Isometric_5k");
    let (mut landmarks, mut threshold, mut maps) = (40usize, 0.1f64, None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--dataset" => dataset = PathBuf::from(value()?),
            "--landmarks" => landmarks = value()?.parse().map_err(|e| format!("--landmarks: {e}"))?,
            "--threshold" => threshold = value()?.parse().map_err(|e| format!("--threshold: {e}"))?,
            "--maps" => maps = Some(PathBuf::from(value()?)),
            o => return Err(format!("unknown argument '{o}' (--dataset DIR, --landmarks N, --threshold T, --maps DIR)")),
        }
    }
    if landmarks < 1 || threshold.is_nan() || threshold < 0.0 {
        return Err("--landmarks must be at least 1 and --threshold at least 0".into());
    }
    let meshes = dataset.join("vtx_5k");
    let corres = meshes.join("corres");
    if !meshes.is_dir() || !corres.is_dir() {
        return Err(format!("no benchmark data at {} (meshes in vtx_5k/, ground truth in vtx_5k/corres/): pass --dataset DIR", dataset.display()));
    }
    let mut names: Vec<String> = std::fs::read_dir(&meshes).map_err(|e| format!("{}: {e}", meshes.display()))?
        .filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".off").map(str::to_string))
        .filter(|n| corres.join(format!("{n}.vts")).is_file())
        .collect();
    // Name order with numbers compared as numbers (cat2 before cat10).
    let key = |n: &String| {
        let stem = n.trim_end_matches(|c: char| c.is_ascii_digit()).to_string();
        let num: u64 = n[stem.len()..].parse().unwrap_or(0);
        (stem, num)
    };
    names.sort_by_key(key);
    let mut classes: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for n in &names {
        classes.entry(key(n).0).or_default().push(n.clone());
    }
    let mut out = std::io::stdout().lock();
    let mut flagged: BTreeMap<String, Vec<bool>> = BTreeMap::new();
    let mut shapes: BTreeMap<String, Shape> = BTreeMap::new();
    writeln!(out, "# shape rows flagged share median_c  (threshold {threshold}, {landmarks} landmarks)").map_err(|e| e.to_string())?;
    for (class, members) in &classes {
        if members.len() < 3 {
            continue;
        }
        let mut list = Vec::new();
        for n in members {
            let mesh = shapecorr::io::read_mesh(meshes.join(format!("{n}.off"))).map_err(|e| e.to_string())?;
            let vts = read_vts(&corres.join(format!("{n}.vts")), mesh.num_vertices()).map_err(|e| e.to_string())?;
            let area = mesh.area();
            list.push(Shape { fm: FastMarching::new(&mesh), mesh, area, vts, from_landmarks: Vec::new() });
        }
        let rows = list[0].vts.len();
        if let Some((n, s)) = members.iter().zip(&list).find(|(_, s)| s.vts.len() != rows) {
            return Err(format!("{class}: {n}.vts has {} rows, {}.vts {rows}", s.vts.len(), members[0]));
        }
        // The landmarks: farthest point sampling in space over the first shape's row vertices.
        let row_positions: Vec<[f64; 3]> = list[0].vts.iter().map(|&v| list[0].mesh.positions[v]).collect();
        let picks = euclidean_fps(&row_positions, landmarks);
        for s in list.iter_mut() {
            let scale = 1.0 / s.area.sqrt();
            s.from_landmarks = picks
                .iter()
                .map(|&l| s.fm.distances(&[Source::Vertex(s.vts[l])], f64::INFINITY).map(|d| d.iter().map(|x| x * scale).collect()).map_err(|e| e.to_string()))
                .collect::<Result<_, _>>()?;
        }
        // g[s][k * L + l]: distance from landmark l to row k on shape s, over sqrt(area).
        let g: Vec<Vec<f64>> = list.iter().map(|s| (0..rows).flat_map(|k| s.from_landmarks.iter().map(move |d| d[s.vts[k]])).collect()).collect();
        let nl = picks.len();
        for (x, n) in members.iter().enumerate() {
            let c: Vec<f64> = (0..rows)
                .map(|k| {
                    let per_y: Vec<f64> = (0..members.len())
                        .filter(|&y| y != x)
                        .map(|y| median((0..nl).map(|l| (g[x][k * nl + l] - g[y][k * nl + l]).abs()).collect()))
                        .collect();
                    median(per_y)
                })
                .collect();
            let f: Vec<bool> = c.iter().map(|&v| v > threshold).collect();
            let count = f.iter().filter(|&&b| b).count();
            writeln!(out, "{n} {rows} {count} {:.4} {:.4}", count as f64 / rows as f64, median(c.clone())).map_err(|e| e.to_string())?;
            flagged.insert(n.clone(), f);
        }
        for (n, s) in members.iter().zip(list) {
            shapes.insert(n.clone(), s);
        }
    }
    let Some(dir) = maps else { return Ok(()) };
    // Every DIR/A-B.txt whose A and B were checked above.
    let mut files: Vec<(String, String, PathBuf)> = std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| {
            let p = e.ok()?.path();
            let stem = p.file_name()?.to_str()?.strip_suffix(".txt")?.to_string();
            let (a, b) = stem.split_once('-')?;
            (flagged.contains_key(a) && flagged.contains_key(b)).then(|| (a.to_string(), b.to_string(), p.clone()))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{}: no A-B.txt map of two checked shapes", dir.display()));
    }
    writeln!(out, "# pair all_rows kept_rows error_all error_kept (direct, x100) contact_rows image_fits_better contact_share_of_error").map_err(|e| e.to_string())?;
    let mut per_class: BTreeMap<String, (usize, f64, f64)> = BTreeMap::new();
    let mut contact: BTreeMap<String, (usize, usize, f64, f64)> = BTreeMap::new();
    for (a, b, path) in &files {
        let (sa, sb) = (&shapes[a], &shapes[b]);
        let images = match shapecorr::eval::read_map(path, Some(sa.mesh.num_vertices()), sb.mesh.num_vertices()).map_err(|e| e.to_string())? {
            shapecorr::eval::MapFile::Dense(m) => m.images,
            shapecorr::eval::MapFile::Sparse(_) => return Err(format!("{}: a sparse map; this needs a dense one", path.display())),
        };
        let gt = GroundTruth { source_vts: &sa.vts, target_vts: &sb.vts, target_sym: None };
        let ev = evaluate_map(&sb.fm, sb.area, &VertexMap { images: images.clone() }, &gt).map_err(|e| format!("{}: {e}", path.display()))?;
        let keep: Vec<f64> = ev.rows.iter().zip(&ev.errors).filter(|(&k, _)| !flagged[a][k] && !flagged[b][k]).map(|(_, &e)| e).collect();
        let kept = if keep.is_empty() { f64::NAN } else { keep.iter().sum::<f64>() / keep.len() as f64 };
        // Contact rows: the image lies within one mean edge of the true vertex in space but
        // more than 0.1 sqrt(area) from it on the surface (the other of two touching sheets).
        // For each, whether the image's distances to B's landmark rows fit A's (the row's
        // distances to A's landmark rows) better than the true vertex's do.
        let h = mean_edge(&sb.mesh);
        let (mut rows_c, mut better, mut err_c) = (0usize, 0usize, 0.0f64);
        for (&k, &e) in ev.rows.iter().zip(&ev.errors) {
            let (i, t) = (images[sa.vts[k]], sb.vts[k]);
            let (pi, pt) = (sb.mesh.positions[i], sb.mesh.positions[t]);
            let gap = (0..3).map(|c| (pi[c] - pt[c]).powi(2)).sum::<f64>().sqrt();
            if gap < h && e > 0.1 {
                rows_c += 1;
                err_c += e;
                let fit = |v: usize| median(sa.from_landmarks.iter().zip(&sb.from_landmarks).map(|(da, db)| (da[sa.vts[k]] - db[v]).abs()).collect());
                if fit(i) < fit(t) {
                    better += 1;
                }
            }
        }
        let total: f64 = ev.errors.iter().sum();
        writeln!(out, "{a} {b} {} {} {:.3} {:.3} {rows_c} {better} {:.3}", ev.rows.len(), keep.len(), 100.0 * ev.direct.mean, 100.0 * kept, if total > 0.0 { err_c / total } else { 0.0 }).map_err(|e| e.to_string())?;
        for c in [key(a).0, "all".to_string()] {
            let e = contact.entry(c).or_insert((0, 0, 0.0, 0.0));
            *e = (e.0 + rows_c, e.1 + better, e.2 + err_c, e.3 + total);
        }
        for c in [key(a).0, "all".to_string()] {
            let e = per_class.entry(c).or_insert((0, 0.0, 0.0));
            *e = (e.0 + 1, e.1 + ev.direct.mean, e.2 + kept);
        }
    }
    writeln!(out, "# class pairs error_all error_kept (means, x100) contact_rows image_fits_better (totals) contact_share_of_error").map_err(|e| e.to_string())?;
    for (c, (n, all, kept)) in &per_class {
        let (rc, bt, ec, et) = contact[c];
        writeln!(out, "{c} {n} {:.3} {:.3} {rc} {bt} {:.3}", 100.0 * all / *n as f64, 100.0 * kept / *n as f64, if et > 0.0 { ec / et } else { 0.0 }).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Mean edge length of `mesh` (each edge of each face counted once per face).
fn mean_edge(mesh: &Mesh) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for f in &mesh.faces {
        for (x, y) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            let (p, q) = (mesh.positions[x], mesh.positions[y]);
            sum += (0..3).map(|c| (p[c] - q[c]).powi(2)).sum::<f64>().sqrt();
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Median of `v` (NaN when empty; the mean of the middle two for an even count).
fn median(mut v: Vec<f64>) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}
