//! The pictures `shapecorr match` writes: the dense map as a colour transfer, and the ranked
//! sparse candidates as Voronoi cells of their points.

use super::colors::{palette, voronoi_labels};
use super::raster::{draw_markers, render_mesh, View};
use super::Canvas;
use crate::error::Result;
use crate::mesh::Mesh;

const BG: [u8; 3] = [255, 255, 255];

/// A and B side by side (columns), in the front and back views (rows), coloured by
/// `colors_a` and `colors_b` (e.g. a field on A and its transfer to B); `pairs`
/// `(vertex of A, vertex of B)` are drawn as points of matching colours. `panel` is the side
/// of one square panel in pixels.
pub fn match_figure(a: &Mesh, b: &Mesh, colors_a: &[[u8; 3]], colors_b: &[[u8; 3]], pairs: &[(usize, usize)], panel: usize) -> Result<Canvas> {
    let views = [View::standard()[0], View::standard()[2]];
    let mut c = Canvas::new(2 * panel, views.len() * panel, BG)?;
    let pal = palette(pairs.len());
    for (r, &v) in views.iter().enumerate() {
        for (col, (m, colors)) in [(a, colors_a), (b, colors_b)].into_iter().enumerate() {
            let rect = (col * panel, r * panel, panel, panel);
            let (proj, z) = render_mesh(&mut c, rect, m, colors, v);
            let marks: Vec<(usize, [u8; 3])> = pairs.iter().enumerate().map(|(k, &(i, j))| (if col == 0 { i } else { j }, pal[k])).collect();
            draw_markers(&mut c, rect, &proj, &z, &marks, (panel as f64 / 120.0).max(2.0));
        }
    }
    Ok(c)
}

/// One row per candidate (in the given order): A coloured by the Voronoi cells of the
/// candidate's points, then B coloured by the cells of their images (same colours) in the
/// front and back views. A direct and a reflected candidate show mirrored colour layouts on B.
pub fn candidates_figure(a: &Mesh, b: &Mesh, candidates: &[Vec<(usize, usize)>], panel: usize) -> Result<Canvas> {
    let rows = candidates.len().max(1);
    let mut c = Canvas::new(3 * panel, rows * panel, BG)?;
    for (r, pairs) in candidates.iter().enumerate() {
        let pal = palette(pairs.len());
        let la = voronoi_labels(a, &pairs.iter().map(|p| p.0).collect::<Vec<_>>());
        let lb = voronoi_labels(b, &pairs.iter().map(|p| p.1).collect::<Vec<_>>());
        let col = |l: &[usize]| -> Vec<[u8; 3]> { l.iter().map(|&x| if x == usize::MAX { [128, 128, 128] } else { pal[x] }).collect() };
        let (ca, cb) = (col(&la), col(&lb));
        render_mesh(&mut c, (0, r * panel, panel, panel), a, &ca, View::standard()[0]);
        render_mesh(&mut c, (panel, r * panel, panel, panel), b, &cb, View::standard()[0]);
        render_mesh(&mut c, (2 * panel, r * panel, panel, panel), b, &cb, View::standard()[2]);
        // A thin separator between rows.
        c.rect(0, (r * panel) as i64, (3 * panel) as i64, (r * panel + 1) as i64, [200, 200, 200]);
    }
    Ok(c)
}
