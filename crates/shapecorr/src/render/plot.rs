//! Cumulative error curves (share of points within an error threshold), the plot of the field.

use super::Canvas;
use crate::error::Result;

/// Plots `curves` (`(label colour, points (x, y))`, x in `[0, x_max]`, y in `[0, 1]`) on a
/// white canvas with a light grid every 0.05 in x and 0.1 in y. There is no text: the colours
/// are documented by the caller.
pub fn plot_curves(curves: &[([u8; 3], Vec<(f64, f64)>)], x_max: f64, width: usize, height: usize) -> Result<Canvas> {
    let mut c = Canvas::new(width, height, [255, 255, 255])?;
    let (l, r, t, b) = (40.0, width as f64 - 15.0, 15.0, height as f64 - 35.0);
    let px = |x: f64| l + (x / x_max).clamp(0.0, 1.0) * (r - l);
    let py = |y: f64| b - y.clamp(0.0, 1.0) * (b - t);
    let grid = [225, 225, 225];
    let mut gx = 0.0;
    while gx <= x_max + 1e-12 {
        c.line(px(gx), py(0.0), px(gx), py(1.0), 1.0, grid);
        gx += 0.05;
    }
    for i in 0..=10 {
        let y = i as f64 / 10.0;
        c.line(px(0.0), py(y), px(x_max), py(y), 1.0, grid);
    }
    c.line(px(0.0), py(0.0), px(x_max), py(0.0), 2.0, [0, 0, 0]);
    c.line(px(0.0), py(0.0), px(0.0), py(1.0), 2.0, [0, 0, 0]);
    for (colour, pts) in curves {
        for w in pts.windows(2) {
            c.line(px(w[0].0), py(w[0].1), px(w[1].0), py(w[1].1), 2.5, *colour);
        }
    }
    Ok(c)
}
