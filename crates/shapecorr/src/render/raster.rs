//! Off-screen rendering of triangle meshes: orthographic camera that frames the mesh,
//! z-buffer, two-sided Lambert shading, vertex colours interpolated across faces.

use super::Canvas;
use crate::mesh::{cross, dot, sub, Mesh};

/// A view direction: the mesh is turned by `yaw` (radians, about the vertical y axis), then by
/// `pitch` (about the horizontal x axis), and looked at along -z (y up on the image).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub yaw: f64,
    pub pitch: f64,
}

impl View {
    pub const FRONT: View = View { yaw: 0.0, pitch: 0.0 };
    /// The three standard views used by the pictures: front, side, back.
    pub fn standard() -> [View; 3] {
        [View { yaw: 0.0, pitch: -0.25 }, View { yaw: std::f64::consts::FRAC_PI_2, pitch: -0.25 }, View { yaw: std::f64::consts::PI, pitch: -0.25 }]
    }

    fn rotate(&self, p: [f64; 3]) -> [f64; 3] {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let x = cy * p[0] + sy * p[2];
        let z = -sy * p[0] + cy * p[2];
        let y = cp * p[1] - sp * z;
        let z = sp * p[1] + cp * z;
        [x, y, z]
    }
}

/// Where a mesh lands on the canvas: pixel position and depth of each vertex (larger depth is
/// nearer the viewer).
pub struct Projection {
    pub screen: Vec<[f64; 3]>,
}

/// Renders `mesh` with per-vertex `colors` into the rectangle `(x0, y0, w, h)` of `canvas`,
/// framed automatically (the bounding sphere fills the rectangle with a small margin), with
/// its own z-buffer. Returns the projection (for drawing markers) and the z-buffer of the
/// rectangle (row-major `w x h`, `-inf` where nothing was drawn).
pub fn render_mesh(canvas: &mut Canvas, rect: (usize, usize, usize, usize), mesh: &Mesh, colors: &[[u8; 3]], view: View) -> (Projection, Vec<f64>) {
    let (x0, y0, w, h) = rect;
    let n = mesh.num_vertices();
    let mut zbuf = vec![f64::NEG_INFINITY; w * h];
    if n == 0 || w == 0 || h == 0 {
        return (Projection { screen: Vec::new() }, zbuf);
    }
    let Some((lo, hi)) = mesh.bounding_box() else { return (Projection { screen: Vec::new() }, zbuf) };
    let center = [0, 1, 2].map(|c| 0.5 * (lo[c] + hi[c]));
    let radius = mesh.positions.iter().map(|p| dot(sub(*p, center), sub(*p, center))).fold(0.0, f64::max).sqrt().max(1e-300);
    let scale = 0.48 * (w.min(h) as f64) / radius;
    let rot: Vec<[f64; 3]> = mesh.positions.iter().map(|p| view.rotate(sub(*p, center))).collect();
    let screen: Vec<[f64; 3]> = rot.iter().map(|r| [x0 as f64 + 0.5 * w as f64 + scale * r[0], y0 as f64 + 0.5 * h as f64 - scale * r[1], r[2]]).collect();
    // Vertex normals in view space, for Gouraud-shaded Lambert lighting.
    let mut normals = vec![[0.0; 3]; n];
    for t in &mesh.faces {
        let c = cross(sub(rot[t[1]], rot[t[0]]), sub(rot[t[2]], rot[t[0]]));
        for &v in t {
            for k in 0..3 {
                normals[v][k] += c[k];
            }
        }
    }
    let light = {
        let l = [0.3, 0.4, 1.0];
        let s = dot(l, l).sqrt();
        [l[0] / s, l[1] / s, l[2] / s]
    };
    let shaded: Vec<[f64; 3]> = (0..n)
        .map(|v| {
            let nn = dot(normals[v], normals[v]).sqrt();
            let lam = if nn > 0.0 { (dot(normals[v], light) / nn).abs() } else { 1.0 };
            let s = 0.25 + 0.75 * lam;
            let c = colors.get(v).copied().unwrap_or([200, 200, 200]);
            [c[0] as f64 * s, c[1] as f64 * s, c[2] as f64 * s]
        })
        .collect();
    for t in &mesh.faces {
        let [a, b, c] = [screen[t[0]], screen[t[1]], screen[t[2]]];
        let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        let minx = a[0].min(b[0]).min(c[0]).floor().max(x0 as f64) as i64;
        let maxx = a[0].max(b[0]).max(c[0]).ceil().min((x0 + w - 1) as f64) as i64;
        let miny = a[1].min(b[1]).min(c[1]).floor().max(y0 as f64) as i64;
        let maxy = a[1].max(b[1]).max(c[1]).ceil().min((y0 + h - 1) as f64) as i64;
        for py in miny..=maxy {
            for px in minx..=maxx {
                let (fx, fy) = (px as f64 + 0.5, py as f64 + 0.5);
                let w0 = ((b[0] - fx) * (c[1] - fy) - (b[1] - fy) * (c[0] - fx)) / area;
                let w1 = ((c[0] - fx) * (a[1] - fy) - (c[1] - fy) * (a[0] - fx)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                    continue;
                }
                let z = w0 * a[2] + w1 * b[2] + w2 * c[2];
                let zi = (py as usize - y0) * w + (px as usize - x0);
                if z > zbuf[zi] {
                    zbuf[zi] = z;
                    let col = [0, 1, 2].map(|k| (w0 * shaded[t[0]][k] + w1 * shaded[t[1]][k] + w2 * shaded[t[2]][k]).round().clamp(0.0, 255.0) as u8);
                    canvas.put(px, py, col);
                }
            }
        }
    }
    (Projection { screen }, zbuf)
}

/// Draws a disc of `radius` pixels with a dark outline at each listed vertex that is visible
/// (not behind the surface drawn in `zbuf` of the same `rect`).
pub fn draw_markers(canvas: &mut Canvas, rect: (usize, usize, usize, usize), proj: &Projection, zbuf: &[f64], marks: &[(usize, [u8; 3])], radius: f64) {
    let (x0, y0, w, h) = rect;
    let depth_range = {
        let zs: Vec<f64> = proj.screen.iter().map(|s| s[2]).collect();
        let (lo, hi) = zs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &z| (l.min(z), h.max(z)));
        (hi - lo).max(1e-300)
    };
    for &(v, c) in marks {
        let Some(s) = proj.screen.get(v) else { continue };
        let (px, py) = (s[0].floor() as i64, s[1].floor() as i64);
        if px < x0 as i64 || py < y0 as i64 || px >= (x0 + w) as i64 || py >= (y0 + h) as i64 {
            continue;
        }
        let zi = (py as usize - y0) * w + (px as usize - x0);
        if s[2] < zbuf[zi] - 0.02 * depth_range {
            continue;
        }
        canvas.disc(s[0], s[1], radius + 1.5, [20, 20, 20]);
        canvas.disc(s[0], s[1], radius, c);
    }
}
