//! Evaluation of correspondences with the standard protocol of the field.
//!
//! The error of a matched point is the geodesic distance on the target shape B between the
//! predicted point and the true one, divided by `sqrt(area of B)`. Geodesics are computed by
//! fast marching on B (first order; see [`crate::geodesic`]), from the predicted vertex until
//! the true vertex (or, with symmetric credit, the first of the true vertex and its symmetric
//! image) is reached. Ground truth comes as `.vts` files: row `k` of A's file and row `k` of
//! B's file are corresponding points, 1-based vertex indices in the file, 0-based here.

use crate::dense::VertexMap;
use crate::error::{Error, Result};
use crate::geodesic::FastMarching;
use crate::mesh::Mesh;
use rayon::prelude::*;
use std::path::Path;

/// Reads a `.vts` file: one 1-based vertex index per line (further columns, as in some
/// datasets' barycentric variants, are ignored). Returns 0-based indices, each checked to be
/// below `num_vertices`.
pub fn read_vts(path: &Path, num_vertices: usize) -> Result<Vec<usize>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_vts(path, &bytes, num_vertices)
}

/// [`read_vts`] on bytes already read (`path` only names them in errors).
pub fn parse_vts(path: &Path, bytes: &[u8], num_vertices: usize) -> Result<Vec<usize>> {
    let text = std::str::from_utf8(bytes).map_err(|_| Error::parse(path, "file", "not UTF-8 text"))?;
    let mut out = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let Some(tok) = line.split_whitespace().next() else { continue };
        let perr = |m: String| Error::parse(path, format!("line {}", ln + 1), m);
        let v: i64 = tok.parse().map_err(|_| perr(format!("'{tok}' is not an integer vertex index")))?;
        if v < 1 || v as u64 > num_vertices as u64 {
            return Err(perr(format!("vertex index {v} out of range 1..={num_vertices} (.vts indices are 1-based)")));
        }
        out.push(v as usize - 1);
    }
    if out.is_empty() {
        return Err(Error::parse(path, "file", "no vertex indices"));
    }
    Ok(out)
}

/// A correspondence read from a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MapFile {
    /// `map.txt`: line `i` holds the 0-based vertex of B matched to vertex `i` of A.
    Dense(VertexMap),
    /// `sparse.txt`: lines "i j", vertex `i` of A matched to vertex `j` of B (0-based).
    Sparse(Vec<(usize, usize)>),
}

/// Reads a dense map (one integer per line) or a sparse one (two per line), 0-based; the
/// vertices of B are checked against `target_vertices`, those of A against `source_vertices`
/// when given (for a dense map, its line count must then equal it).
pub fn read_map(path: &Path, source_vertices: Option<usize>, target_vertices: usize) -> Result<MapFile> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_map(path, &bytes, source_vertices, target_vertices)
}

/// [`read_map`] on bytes already read (`path` only names them in errors).
pub fn parse_map(path: &Path, bytes: &[u8], source_vertices: Option<usize>, target_vertices: usize) -> Result<MapFile> {
    let text = std::str::from_utf8(bytes).map_err(|_| Error::parse(path, "file", "not UTF-8 text"))?;
    let mut dense = Vec::new();
    let mut sparse = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let toks: Vec<&str> = line.split_whitespace().collect();
        if toks.is_empty() || toks[0].starts_with('#') {
            continue;
        }
        let perr = |m: String| Error::parse(path, format!("line {}", ln + 1), m);
        let int = |t: &str| t.parse::<usize>().map_err(|_| perr(format!("'{t}' is not a non-negative integer")));
        match toks.len() {
            1 => dense.push(int(toks[0])?),
            2 => sparse.push((int(toks[0])?, int(toks[1])?)),
            n => return Err(perr(format!("{n} numbers on a line: expected 1 (dense map) or 2 (sparse 'i j')"))),
        }
        if !dense.is_empty() && !sparse.is_empty() {
            return Err(perr("mixes one-number (dense) and two-number (sparse) lines".into()));
        }
        let (i, j) = if toks.len() == 1 { (dense.len() - 1, dense[dense.len() - 1]) } else { sparse[sparse.len() - 1] };
        if j >= target_vertices {
            return Err(perr(format!("target vertex {j} out of range (B has {target_vertices} vertices; indices are 0-based)")));
        }
        if let Some(n) = source_vertices {
            if i >= n {
                return Err(perr(format!("source vertex {i} out of range (A has {n} vertices)")));
            }
        }
    }
    if dense.is_empty() && sparse.is_empty() {
        return Err(Error::parse(path, "file", "empty map"));
    }
    if !dense.is_empty() {
        if let Some(n) = source_vertices {
            if dense.len() != n {
                return Err(Error::parse(path, "file", format!("dense map has {} lines, A has {n} vertices", dense.len())));
            }
        }
        return Ok(MapFile::Dense(VertexMap { images: dense }));
    }
    Ok(MapFile::Sparse(sparse))
}

/// Summary statistics of normalised errors.
#[derive(Clone, Debug)]
pub struct ErrorStats {
    pub count: usize,
    pub mean: f64,
    pub median: f64,
    /// Share of errors at most 0.05 and 0.25.
    pub within_005: f64,
    pub within_025: f64,
    /// `(threshold, share of errors at most threshold)` for 101 thresholds from 0 to 0.25.
    pub curve: Vec<(f64, f64)>,
}

impl ErrorStats {
    pub fn new(errors: &[f64]) -> ErrorStats {
        let n = errors.len();
        let mut s = errors.to_vec();
        s.sort_by(f64::total_cmp);
        let share = |t: f64| if n == 0 { 0.0 } else { s.partition_point(|&e| e <= t) as f64 / n as f64 };
        ErrorStats {
            count: n,
            mean: if n == 0 { f64::NAN } else { s.iter().sum::<f64>() / n as f64 },
            median: if n == 0 { f64::NAN } else if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) },
            within_005: share(0.05),
            within_025: share(0.25),
            curve: (0..=100).map(|i| {
                let t = 0.0025 * i as f64;
                (t, share(t))
            }).collect(),
        }
    }
}

/// Errors of a correspondence against ground truth.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Ground-truth rows evaluated (indices into the `.vts` files).
    pub rows: Vec<usize>,
    /// Direct error of each evaluated row.
    pub errors: Vec<f64>,
    /// With symmetric credit (the smaller of the errors against the true point and against its
    /// symmetric image), when the symmetry is given.
    pub sym_errors: Option<Vec<f64>>,
    pub direct: ErrorStats,
    pub symmetric: Option<ErrorStats>,
}

/// Ground truth between A and B: rows `k` of `source_vts` (A) and `target_vts` (B) correspond;
/// `target_sym[k]`, when given, is the left/right symmetric image of `target_vts[k]` on B.
pub struct GroundTruth<'a> {
    pub source_vts: &'a [usize],
    pub target_vts: &'a [usize],
    pub target_sym: Option<&'a [usize]>,
}

fn check_truth(gt: &GroundTruth<'_>, nb: usize) -> Result<()> {
    if gt.source_vts.len() != gt.target_vts.len() || gt.target_sym.is_some_and(|s| s.len() != gt.target_vts.len()) {
        return Err(Error::InvalidArgument(format!(
            "ground truth files have different row counts ({} source, {} target{})",
            gt.source_vts.len(),
            gt.target_vts.len(),
            gt.target_sym.map(|s| format!(", {} symmetric", s.len())).unwrap_or_default()
        )));
    }
    if let Some(&v) = gt.target_vts.iter().chain(gt.target_sym.unwrap_or(&[])).find(|&&v| v >= nb) {
        return Err(Error::InvalidArgument(format!("ground-truth vertex {v} out of range (B has {nb} vertices)")));
    }
    Ok(())
}

/// Scores `(row, predicted vertex of B)` predictions.
fn score(fm_b: &FastMarching, area_b: f64, gt: &GroundTruth<'_>, predictions: Vec<(usize, usize)>) -> Result<Evaluation> {
    let scale = 1.0 / area_b.sqrt();
    let errs: Vec<(f64, Option<f64>)> = predictions
        .par_iter()
        .map(|&(k, p)| -> Result<(f64, Option<f64>)> {
            let t = gt.target_vts[k];
            let d = if p == t { 0.0 } else { fm_b.distance_to_nearest(p, &[t])? };
            let s = match gt.target_sym {
                Some(sym) => Some(if p == t || p == sym[k] { 0.0 } else { fm_b.distance_to_nearest(p, &[t, sym[k]])? }),
                None => None,
            };
            Ok((d * scale, s.map(|x| x * scale)))
        })
        .collect::<Result<_>>()?;
    let errors: Vec<f64> = errs.iter().map(|e| e.0).collect();
    let sym_errors: Option<Vec<f64>> = gt.target_sym.map(|_| errs.iter().map(|e| e.1.unwrap()).collect());
    Ok(Evaluation {
        rows: predictions.iter().map(|p| p.0).collect(),
        direct: ErrorStats::new(&errors),
        symmetric: sym_errors.as_deref().map(ErrorStats::new),
        errors,
        sym_errors,
    })
}

/// Evaluates a dense map from A to B on every ground-truth row.
pub fn evaluate_map(fm_b: &FastMarching, area_b: f64, map: &VertexMap, gt: &GroundTruth<'_>) -> Result<Evaluation> {
    check_truth(gt, fm_b.num_vertices())?;
    if let Some(&v) = gt.source_vts.iter().find(|&&v| v >= map.images.len()) {
        return Err(Error::InvalidArgument(format!("ground-truth vertex {v} of A out of range (the map has {} entries)", map.images.len())));
    }
    if let Some(&v) = map.images.iter().find(|&&v| v >= fm_b.num_vertices()) {
        return Err(Error::InvalidArgument(format!("map image {v} out of range (B has {} vertices)", fm_b.num_vertices())));
    }
    let preds = (0..gt.source_vts.len()).map(|k| (k, map.images[gt.source_vts[k]])).collect();
    score(fm_b, area_b, gt, preds)
}

/// Evaluates sparse matches `(vertex of A, vertex of B)`. A match whose A vertex is a
/// ground-truth vertex uses that row; with `source` (the mesh of A), any other match uses the
/// row whose A vertex is nearest in space (otherwise it is skipped).
pub fn evaluate_sparse(fm_b: &FastMarching, area_b: f64, pairs: &[(usize, usize)], gt: &GroundTruth<'_>, source: Option<&Mesh>) -> Result<Evaluation> {
    check_truth(gt, fm_b.num_vertices())?;
    if let Some(&(_, j)) = pairs.iter().find(|&&(_, j)| j >= fm_b.num_vertices()) {
        return Err(Error::InvalidArgument(format!("matched vertex {j} out of range (B has {} vertices)", fm_b.num_vertices())));
    }
    let mut row_of = std::collections::HashMap::new();
    for (k, &v) in gt.source_vts.iter().enumerate() {
        row_of.entry(v).or_insert(k);
    }
    let mut preds = Vec::new();
    for &(i, j) in pairs {
        if let Some(&k) = row_of.get(&i) {
            preds.push((k, j));
        } else if let Some(m) = source {
            if i >= m.num_vertices() {
                return Err(Error::InvalidArgument(format!("matched vertex {i} out of range (A has {} vertices)", m.num_vertices())));
            }
            let p = m.positions[i];
            let d2 = |v: usize| (0..3).map(|c| (m.positions[v][c] - p[c]).powi(2)).sum::<f64>();
            let k = (0..gt.source_vts.len())
                .filter(|&k| gt.source_vts[k] < m.num_vertices())
                .min_by(|&x, &y| d2(gt.source_vts[x]).total_cmp(&d2(gt.source_vts[y])))
                .ok_or_else(|| Error::InvalidArgument("ground truth has no vertex of A".into()))?;
            preds.push((k, j));
        }
    }
    score(fm_b, area_b, gt, preds)
}
