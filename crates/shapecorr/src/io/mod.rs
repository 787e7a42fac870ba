//! Reading and writing meshes and arrays.
//!
//! Supported mesh formats: OFF (read/write), OBJ (read), PLY ascii and binary little/big
//! endian (read/write, optional per-vertex colours). Polygons are fan-triangulated. Face
//! indices are 0-based in memory; OBJ's 1-based (and negative, relative) indices are
//! converted at the file boundary.
//!
//! Every reader checks counts against the file size before allocating, rejects non-finite
//! coordinates and out-of-range indices, and names the file and line (or element) in its
//! error. Writers go through a temporary file renamed into place, so an interrupted write
//! never leaves a half-written file under the final name.

mod npy;
mod obj;
mod off;
mod ply;

pub use npy::{read_npy_f64, write_npy_f64};
pub use off::{parse_off, write_off};
pub use obj::parse_obj;
pub use ply::{parse_ply, write_ply};

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use std::io::Write;
use std::path::Path;

/// Mesh file formats known to the readers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    Off,
    Obj,
    Ply,
}

/// Format from the file extension (case-insensitive), or from the first bytes when the
/// extension is not one of `off`, `obj`, `ply`.
pub fn detect_format(path: &Path, bytes: &[u8]) -> Result<MeshFormat> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("off") => return Ok(MeshFormat::Off),
        Some("obj") => return Ok(MeshFormat::Obj),
        Some("ply") => return Ok(MeshFormat::Ply),
        _ => {}
    }
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(64)]);
    let head = head.trim_start();
    if head.starts_with("ply") {
        Ok(MeshFormat::Ply)
    } else if head.starts_with("OFF") || head.starts_with("COFF") || head.starts_with("NOFF") {
        Ok(MeshFormat::Off)
    } else if head.starts_with("v ") || head.starts_with('#') {
        Ok(MeshFormat::Obj)
    } else {
        Err(Error::parse(path, "file", "unknown mesh format: expected a .off, .obj or .ply file"))
    }
}

/// Reads a triangle mesh from an OFF, OBJ or PLY file.
pub fn read_mesh(path: impl AsRef<Path>) -> Result<Mesh> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(Error::parse(path, "file", "the file is empty"));
    }
    match detect_format(path, &bytes)? {
        MeshFormat::Off => parse_off(path, &bytes),
        MeshFormat::Obj => parse_obj(path, &bytes),
        MeshFormat::Ply => parse_ply(path, &bytes),
    }
}

/// Writes a mesh; the format follows the extension (`.off` or `.ply`).
pub fn write_mesh(path: impl AsRef<Path>, mesh: &Mesh) -> Result<()> {
    let path = path.as_ref();
    match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("off") => write_off(path, mesh),
        Some("ply") => write_ply(path, mesh, None),
        _ => Err(Error::InvalidArgument(format!("{}: can only write .off or .ply meshes", path.display()))),
    }
}

/// Writes a file through a temporary sibling that is renamed into place on success.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| Error::InvalidArgument(format!("{}: not a file path", path.display())))?;
    let tmp = dir.join(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Whitespace tokens of a text file, line by line, with `#` comments removed.
/// Line numbers are 1-based, for messages.
pub(crate) struct TextTokens<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    current: std::str::SplitAsciiWhitespace<'a>,
    line_no: usize,
}

impl<'a> TextTokens<'a> {
    pub(crate) fn new(text: &'a str) -> Self {
        TextTokens { lines: text.lines().enumerate(), current: "".split_ascii_whitespace(), line_no: 0 }
    }
    /// Next token anywhere in the file, with its line number.
    pub(crate) fn next_token(&mut self) -> Option<(&'a str, usize)> {
        loop {
            if let Some(t) = self.current.next() {
                return Some((t, self.line_no));
            }
            self.advance_line()?;
        }
    }
    /// Drops what is left of the current line; the next token comes from a later line.
    pub(crate) fn skip_rest_of_line(&mut self) {
        self.current = "".split_ascii_whitespace();
    }
    fn advance_line(&mut self) -> Option<()> {
        let (i, line) = self.lines.next()?;
        let line = line.split('#').next().unwrap_or("");
        self.current = line.split_ascii_whitespace();
        self.line_no = i + 1;
        Some(())
    }
}

pub(crate) fn utf8<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str> {
    std::str::from_utf8(bytes).map_err(|e| {
        let line = bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count() + 1;
        Error::parse(path, format!("line {line}"), "the file is not text (invalid UTF-8)")
    })
}

/// Parses a finite coordinate.
pub(crate) fn parse_coord(path: &Path, tok: &str, line: usize, what: &str) -> Result<f64> {
    let v: f64 = tok
        .parse()
        .map_err(|_| Error::parse(path, format!("line {line}"), format!("{what}: '{tok}' is not a number")))?;
    if !v.is_finite() {
        return Err(Error::parse(path, format!("line {line}"), format!("{what}: coordinate '{tok}' is not finite")));
    }
    Ok(v)
}

/// Fan-triangulates polygon `poly` (already 0-based, checked) into `faces`.
pub(crate) fn fan(poly: &[usize], faces: &mut Vec<[usize; 3]>) {
    for k in 1..poly.len() - 1 {
        faces.push([poly[0], poly[k], poly[k + 1]]);
    }
}
