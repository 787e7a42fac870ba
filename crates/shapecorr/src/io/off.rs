//! OFF reader and writer.

use super::{fan, parse_coord, utf8, write_atomic, TextTokens};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use std::path::Path;

/// Parses an OFF file (`OFF`, `COFF`, `NOFF`, `CNOFF` headers; counts may follow the keyword on
/// the same line; the edge count is ignored). Vertices are read as whitespace tokens (for the
/// coloured/normal variants, the first three numbers of each vertex line); each face is a count
/// `n >= 3` followed by `n` 0-based indices, extra numbers on the face's line (colours) ignored.
pub fn parse_off(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let text = utf8(path, bytes)?;
    let mut toks = TextTokens::new(text);
    let (kw, line) = toks.next_token().ok_or_else(|| Error::parse(path, "line 1", "the file is empty"))?;
    let plain = match kw {
        "OFF" => true,
        "COFF" | "NOFF" | "CNOFF" | "STOFF" | "STCOFF" => false,
        _ if kw.ends_with("OFF") => {
            return Err(Error::parse(path, format!("line {line}"), format!("unsupported OFF variant '{kw}'")))
        }
        _ => return Err(Error::parse(path, format!("line {line}"), format!("expected 'OFF' header, found '{kw}'"))),
    };
    let mut count = |what: &str| -> Result<usize> {
        let (t, l) = toks
            .next_token()
            .ok_or_else(|| Error::parse(path, "header", format!("truncated header: missing {what} count")))?;
        t.parse::<u64>()
            .ok()
            .and_then(|v| usize::try_from(v).ok())
            .ok_or_else(|| Error::parse(path, format!("line {l}"), format!("{what} count '{t}' is not a non-negative integer")))
    };
    let nv = count("vertex")?;
    let nf = count("face")?;
    let _ne = count("edge")?;
    // Each vertex needs at least 6 bytes ("0 0 0\n"), each face at least 8 ("3 0 1 2\n").
    let need = (nv as u128) * 6 + (nf as u128) * 8;
    if need > bytes.len() as u128 {
        return Err(Error::parse(
            path,
            "header",
            format!("header declares {nv} vertices and {nf} faces, impossible in a file of {} bytes", bytes.len()),
        ));
    }
    toks.skip_rest_of_line();
    let mut positions = Vec::with_capacity(nv);
    for i in 0..nv {
        let mut p = [0.0; 3];
        for (k, c) in p.iter_mut().enumerate() {
            let (t, l) = toks.next_token().ok_or_else(|| {
                Error::parse(path, "end of file", format!("truncated: file ends in vertex {i} of {nv}"))
            })?;
            *c = parse_coord(path, t, l, &format!("vertex {i} coordinate {k}"))?;
        }
        if !plain {
            toks.skip_rest_of_line();
        }
        positions.push(p);
    }
    toks.skip_rest_of_line();
    let mut faces = Vec::with_capacity(nf);
    let mut poly = Vec::new();
    for f in 0..nf {
        let truncated = || Error::parse(path, "end of file", format!("truncated: file ends in face {f} of {nf}"));
        let (t, l) = toks.next_token().ok_or_else(truncated)?;
        let n: usize = t
            .parse()
            .map_err(|_| Error::parse(path, format!("line {l}"), format!("face {f}: vertex count '{t}' is not an integer")))?;
        if n < 3 {
            return Err(Error::parse(path, format!("line {l}"), format!("face {f} has {n} vertices (at least 3 needed)")));
        }
        if n > nv.max(3) {
            return Err(Error::parse(path, format!("line {l}"), format!("face {f} claims {n} vertices, more than the mesh has")));
        }
        poly.clear();
        for _ in 0..n {
            let (t, l) = toks.next_token().ok_or_else(truncated)?;
            let v: i64 = t
                .parse()
                .map_err(|_| Error::parse(path, format!("line {l}"), format!("face {f}: index '{t}' is not an integer")))?;
            if v < 0 || v as u64 >= nv as u64 {
                return Err(Error::parse(
                    path,
                    format!("line {l}"),
                    format!("face {f}: vertex index {v} out of range (0..{nv})"),
                ));
            }
            poly.push(v as usize);
        }
        toks.skip_rest_of_line();
        fan(&poly, &mut faces);
    }
    Ok(Mesh { positions, faces })
}

/// Writes an ASCII OFF file (0-based indices, shortest round-trip decimal coordinates).
pub fn write_off(path: &Path, mesh: &Mesh) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "OFF")?;
        writeln!(w, "{} {} 0", mesh.positions.len(), mesh.faces.len())?;
        for p in &mesh.positions {
            writeln!(w, "{} {} {}", p[0], p[1], p[2])?;
        }
        for t in &mesh.faces {
            writeln!(w, "3 {} {} {}", t[0], t[1], t[2])?;
        }
        Ok(())
    })
}
