//! PLY reader (ascii, binary little and big endian) and writer (binary little endian, with
//! optional per-vertex colours).

use super::{fan, utf8, write_atomic};
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn from_name(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
}

#[derive(Debug)]
struct Property {
    name: String,
    /// `Some(count type)` for a list property.
    list: Option<Scalar>,
    ty: Scalar,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

#[derive(Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Le,
    Be,
}

/// Reads scalar values from the body, ascii tokens or binary.
struct Body<'a> {
    path: &'a Path,
    enc: Encoding,
    bytes: &'a [u8],
    pos: usize,
    ascii: Option<super::TextTokens<'a>>,
    line_offset: usize,
}

impl<'a> Body<'a> {
    fn read(&mut self, ty: Scalar, what: &dyn Fn() -> String) -> Result<f64> {
        if let Some(toks) = self.ascii.as_mut() {
            let (t, l) = toks
                .next_token()
                .ok_or_else(|| Error::parse(self.path, "end of file", format!("truncated: file ends in {}", what())))?;
            let line = format!("line {}", l + self.line_offset);
            let v: f64 = if ty.is_integer() {
                t.parse::<i64>()
                    .map_err(|_| Error::parse(self.path, &line, format!("{}: '{t}' is not an integer", what())))?
                    as f64
            } else {
                t.parse::<f64>()
                    .map_err(|_| Error::parse(self.path, &line, format!("{}: '{t}' is not a number", what())))?
            };
            return Ok(v);
        }
        let n = ty.size();
        if self.pos + n > self.bytes.len() {
            return Err(Error::parse(
                self.path,
                format!("byte {}", self.pos),
                format!("truncated: binary data ends in {}", what()),
            ));
        }
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(&self.bytes[self.pos..self.pos + n]);
        if self.enc == Encoding::Be {
            b[..n].reverse();
        }
        self.pos += n;
        Ok(match ty {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}

fn find_header_end(bytes: &[u8]) -> Option<(usize, usize)> {
    // Returns (offset of body, number of header lines).
    let mut lines = 0;
    let mut start = 0;
    for (i, &b) in bytes.iter().enumerate() {
        if b == b'\n' {
            lines += 1;
            let line = &bytes[start..i];
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            if line.trim_ascii() == b"end_header" {
                return Some((i + 1, lines));
            }
            start = i + 1;
        }
    }
    None
}

/// Parses a PLY file. The `vertex` element must have `x`, `y`, `z`; the `face` element a list
/// property `vertex_indices` (or `vertex_index`) of 0-based indices. Other elements and
/// properties are skipped.
pub fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    if !bytes.starts_with(b"ply") {
        return Err(Error::parse(path, "line 1", "missing 'ply' magic"));
    }
    let (body_start, header_lines) =
        find_header_end(bytes).ok_or_else(|| Error::parse(path, "header", "no 'end_header' line (truncated header?)"))?;
    let header = utf8(path, &bytes[..body_start])?;
    let mut enc = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in header.lines().enumerate().skip(1) {
        let loc = format!("line {}", i + 1);
        let t: Vec<&str> = line.split_ascii_whitespace().collect();
        match t.first().copied() {
            Some("format") => {
                enc = Some(match t.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Le,
                    Some("binary_big_endian") => Encoding::Be,
                    other => return Err(Error::parse(path, loc, format!("unknown format {other:?}"))),
                })
            }
            Some("element") => {
                if t.len() != 3 {
                    return Err(Error::parse(path, loc, "malformed element line"));
                }
                let count = t[2]
                    .parse::<u64>()
                    .ok()
                    .and_then(|c| usize::try_from(c).ok())
                    .ok_or_else(|| Error::parse(path, &loc, format!("element count '{}' is not a non-negative integer", t[2])))?;
                elements.push(Element { name: t[1].to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| Error::parse(path, &loc, "property before any element"))?;
                let bad = || Error::parse(path, &loc, format!("malformed property line '{line}'"));
                if t.get(1) == Some(&"list") {
                    if t.len() != 5 {
                        return Err(bad());
                    }
                    let ct = Scalar::from_name(t[2]).ok_or_else(bad)?;
                    let ty = Scalar::from_name(t[3]).ok_or_else(bad)?;
                    if !ct.is_integer() {
                        return Err(Error::parse(path, &loc, "list count type must be an integer type"));
                    }
                    el.props.push(Property { name: t[4].to_string(), list: Some(ct), ty });
                } else {
                    if t.len() != 3 {
                        return Err(bad());
                    }
                    let ty = Scalar::from_name(t[1]).ok_or_else(bad)?;
                    el.props.push(Property { name: t[2].to_string(), list: None, ty });
                }
            }
            Some("comment") | Some("obj_info") | Some("end_header") | None => {}
            Some(other) => return Err(Error::parse(path, loc, format!("unknown header keyword '{other}'"))),
        }
    }
    let enc = enc.ok_or_else(|| Error::parse(path, "header", "no 'format' line"))?;
    // Size sanity: no element may claim more records than the body could hold.
    let body_len = (bytes.len() - body_start) as u128;
    let mut min_total: u128 = 0;
    for el in &elements {
        let per: u128 = match enc {
            Encoding::Ascii => 2 * el.props.len().max(1) as u128,
            _ => el.props.iter().map(|p| p.list.map_or(p.ty.size(), |c| c.size()) as u128).sum::<u128>().max(1),
        };
        min_total += per * el.count as u128;
    }
    if min_total > body_len {
        return Err(Error::parse(
            path,
            "header",
            format!("header declares more data than the file holds ({min_total} bytes needed at least, {body_len} present)"),
        ));
    }
    let mut body = Body {
        path,
        enc,
        bytes: &bytes[body_start..],
        pos: 0,
        ascii: None,
        line_offset: header_lines,
    };
    if enc == Encoding::Ascii {
        body.ascii = Some(super::TextTokens::new(utf8(path, &bytes[body_start..])?));
    }
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[usize; 3]> = Vec::new();
    let mut have_vertex = false;
    let mut poly = Vec::new();
    for el in &elements {
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        let xyz: [Option<usize>; 3] = ["x", "y", "z"].map(|n| el.props.iter().position(|p| p.name == n && p.list.is_none()));
        if is_vertex {
            if xyz.iter().any(|o| o.is_none()) {
                return Err(Error::parse(path, "header", "element 'vertex' lacks an x, y or z property"));
            }
            have_vertex = true;
            positions.reserve_exact(el.count);
        }
        let idx_prop = el
            .props
            .iter()
            .position(|p| p.list.is_some() && (p.name == "vertex_indices" || p.name == "vertex_index"));
        if is_face && idx_prop.is_none() {
            return Err(Error::parse(path, "header", "element 'face' lacks a 'vertex_indices' list"));
        }
        for r in 0..el.count {
            if let (Some(ascii), true) = (body.ascii.as_mut(), r > 0) {
                // Each record of an ascii PLY is one line.
                ascii.skip_rest_of_line();
            }
            let mut p = [0.0; 3];
            for (pi, prop) in el.props.iter().enumerate() {
                let what = || format!("{} {r} property '{}'", el.name, prop.name);
                match prop.list {
                    None => {
                        let v = body.read(prop.ty, &what)?;
                        if is_vertex {
                            if let Some(k) = xyz.iter().position(|&o| o == Some(pi)) {
                                if !v.is_finite() {
                                    return Err(Error::parse(path, format!("vertex {r}"), format!("coordinate {k} is not finite ({v})")));
                                }
                                p[k] = v;
                            }
                        }
                    }
                    Some(ct) => {
                        let n = body.read(ct, &what)?;
                        if !(0.0..=1e6).contains(&n) {
                            return Err(Error::parse(path, format!("{} {r}", el.name), format!("list length {n} is invalid")));
                        }
                        let n = n as usize;
                        let take = is_face && Some(pi) == idx_prop;
                        poly.clear();
                        for _ in 0..n {
                            let v = body.read(prop.ty, &what)?;
                            if take {
                                if v < 0.0 || v.fract() != 0.0 {
                                    return Err(Error::parse(path, format!("face {r}"), format!("vertex index {v} is invalid")));
                                }
                                poly.push(v as usize);
                            }
                        }
                        if take {
                            if n < 3 {
                                return Err(Error::parse(path, format!("face {r}"), format!("face has {n} vertices (at least 3 needed)")));
                            }
                            if !have_vertex {
                                return Err(Error::parse(path, "header", "element 'face' comes before element 'vertex'"));
                            }
                            if let Some(&bad) = poly.iter().find(|&&v| v >= positions.len()) {
                                return Err(Error::parse(
                                    path,
                                    format!("face {r}"),
                                    format!("vertex index {bad} out of range (0..{})", positions.len()),
                                ));
                            }
                            fan(&poly, &mut faces);
                        }
                    }
                }
            }
            if is_vertex {
                positions.push(p);
            }
        }
    }
    if !have_vertex {
        return Err(Error::parse(path, "header", "no 'vertex' element"));
    }
    Ok(Mesh { positions, faces })
}

/// Writes a binary little-endian PLY with `double` coordinates, `int` face indices and, when
/// `colors` is given (one RGB triple per vertex), `uchar` red/green/blue vertex properties.
pub fn write_ply(path: &Path, mesh: &Mesh, colors: Option<&[[u8; 3]]>) -> Result<()> {
    if let Some(c) = colors {
        if c.len() != mesh.positions.len() {
            return Err(Error::InvalidArgument(format!(
                "{}: {} colours for {} vertices",
                path.display(),
                c.len(),
                mesh.positions.len()
            )));
        }
    }
    write_atomic(path, |w| {
        writeln!(w, "ply\nformat binary_little_endian 1.0\ncomment written by shapecorr")?;
        writeln!(w, "element vertex {}", mesh.positions.len())?;
        writeln!(w, "property double x\nproperty double y\nproperty double z")?;
        if colors.is_some() {
            writeln!(w, "property uchar red\nproperty uchar green\nproperty uchar blue")?;
        }
        writeln!(w, "element face {}", mesh.faces.len())?;
        writeln!(w, "property list uchar int vertex_indices\nend_header")?;
        for (i, p) in mesh.positions.iter().enumerate() {
            for c in p {
                w.write_all(&c.to_le_bytes())?;
            }
            if let Some(c) = colors {
                w.write_all(&c[i])?;
            }
        }
        for t in &mesh.faces {
            w.write_all(&[3u8])?;
            for &v in t {
                w.write_all(&(v as i32).to_le_bytes())?;
            }
        }
        Ok(())
    })
}
