//! Wavefront OBJ reader (geometry only).

use super::{fan, parse_coord, utf8};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use std::path::Path;

/// Parses the `v` and `f` records of an OBJ file. Face corners may be `v`, `v/vt`, `v//vn` or
/// `v/vt/vn`; texture and normal indices are ignored. Indices are 1-based in the file and
/// negative ones count back from the last vertex read; they are 0-based in the result.
/// Other records (`vt`, `vn`, `o`, `g`, `s`, `l`, `usemtl`, ...) are ignored.
pub fn parse_obj(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let text = utf8(path, bytes)?;
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut polys: Vec<(usize, Vec<i64>)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = raw.split('#').next().unwrap_or("");
        let mut toks = line.split_ascii_whitespace();
        match toks.next() {
            Some("v") => {
                let mut p = [0.0; 3];
                for (k, c) in p.iter_mut().enumerate() {
                    let t = toks.next().ok_or_else(|| {
                        Error::parse(path, format!("line {line_no}"), "vertex record with fewer than 3 coordinates")
                    })?;
                    *c = parse_coord(path, t, line_no, &format!("vertex {} coordinate {k}", positions.len()))?;
                }
                positions.push(p);
            }
            Some("f") => {
                let mut corners = Vec::new();
                for t in toks {
                    let v = t.split('/').next().unwrap_or("");
                    let v: i64 = v.parse().map_err(|_| {
                        Error::parse(path, format!("line {line_no}"), format!("face corner '{t}' is not an index"))
                    })?;
                    // Resolve negative (relative) indices against the vertices read so far.
                    let abs = if v < 0 { positions.len() as i64 + v } else { v - 1 };
                    if v == 0 || abs < 0 {
                        return Err(Error::parse(path, format!("line {line_no}"), format!("face index {v} is invalid")));
                    }
                    corners.push(abs);
                }
                if corners.len() < 3 {
                    return Err(Error::parse(
                        path,
                        format!("line {line_no}"),
                        format!("face with {} corners (at least 3 needed)", corners.len()),
                    ));
                }
                polys.push((line_no, corners));
            }
            _ => {}
        }
    }
    let n = positions.len() as i64;
    let mut faces = Vec::new();
    let mut poly = Vec::new();
    for (line_no, corners) in polys {
        poly.clear();
        for &c in &corners {
            if c >= n {
                return Err(Error::parse(
                    path,
                    format!("line {line_no}"),
                    format!("face index {} out of range (file has {n} vertices)", c + 1),
                ));
            }
            poly.push(c as usize);
        }
        fan(&poly, &mut faces);
    }
    if positions.is_empty() {
        return Err(Error::parse(path, "file", "no vertex records ('v') found"));
    }
    Ok(Mesh { positions, faces })
}
