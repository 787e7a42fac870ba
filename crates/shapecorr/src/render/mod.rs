//! Pictures without a window or GPU: an RGB canvas written as PNG, a z-buffered mesh
//! renderer, colour fields and their transfer through maps, and error-curve plots.

pub mod colors;
pub mod figures;
pub mod html;
pub mod plot;
pub mod raster;

use crate::error::{Error, Result};
use std::path::Path;

/// An 8-bit RGB image, rows top to bottom, `rgb.len() == 3 * width * height`.
#[derive(Clone, Debug)]
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `background`. Errors when a side is 0 or above 16384.
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Result<Canvas> {
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err(Error::InvalidArgument(format!("image size {width}x{height} must be within 1..=16384")));
        }
        let mut rgb = Vec::with_capacity(3 * width * height);
        for _ in 0..width * height {
            rgb.extend_from_slice(&background);
        }
        Ok(Canvas { width, height, rgb })
    }

    /// Sets pixel `(x, y)` (x to the right, y down); outside pixels are ignored.
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let o = 3 * (y as usize * self.width + x as usize);
            self.rgb[o..o + 3].copy_from_slice(&c);
        }
    }

    /// The colour of pixel `(x, y)`.
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let o = 3 * (y * self.width + x);
        [self.rgb[o], self.rgb[o + 1], self.rgb[o + 2]]
    }

    /// A line of the given thickness (pixels) from `(x0, y0)` to `(x1, y1)`.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, thickness: f64, c: [u8; 3]) {
        let steps = ((x1 - x0).abs().max((y1 - y0).abs()) * 2.0).ceil().max(1.0) as usize;
        let r = (thickness / 2.0).max(0.5);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            self.disc(x, y, r, c);
        }
    }

    /// A filled disc of radius `r` pixels.
    pub fn disc(&mut self, x: f64, y: f64, r: f64, c: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if ((dx * dx + dy * dy) as f64) <= r * r + 0.25 {
                    self.put(x.round() as i64 + dx, y.round() as i64 + dy, c);
                }
            }
        }
    }

    /// A filled axis-aligned rectangle `[x0, x1) x [y0, y1)`.
    pub fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        for y in y0.max(0)..y1.min(self.height as i64) {
            for x in x0.max(0)..x1.min(self.width as i64) {
                self.put(x, y, c);
            }
        }
    }

    /// PNG bytes of the image.
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            // Writing into memory cannot fail for a valid size.
            let mut w = enc.write_header().expect("png header");
            w.write_image_data(&self.rgb).expect("png data");
        }
        out
    }

    /// Writes the image as PNG (through a temporary file renamed into place).
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let bytes = self.to_png();
        crate::io::write_atomic(path, |w| w.write_all(&bytes))
    }
}
