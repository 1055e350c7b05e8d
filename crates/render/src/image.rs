//! An indexed image and the few drawing primitives frames need: filled triangles and rectangles,
//! lines and text. Pixel (0, 0) is the top-left corner; a pixel is covered when its centre is.

use crate::font::{glyph, ADVANCE, GLYPH_H, GLYPH_W};
use crate::palette::{rgb, Colour};

/// A frame as palette indices, row-major from the top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<Colour>,
}

impl Image {
    pub fn new(width: usize, height: usize, fill: Colour) -> Image {
        Image {
            width,
            height,
            pixels: vec![fill; width * height],
        }
    }

    /// The palette index at a pixel.
    pub fn at(&self, x: usize, y: usize) -> Colour {
        self.pixels[y * self.width + x]
    }

    /// The RGB colour at a pixel.
    pub fn rgb_at(&self, x: usize, y: usize) -> [u8; 3] {
        rgb(self.at(x, y))
    }

    /// Fills the triangle with corners in pixel coordinates (either winding).
    pub fn fill_triangle(&mut self, a: [f64; 2], b: [f64; 2], c: [f64; 2], colour: Colour) {
        let area = edge(a, b, c);
        if !area.is_finite() || area == 0.0 {
            return;
        }
        let (lo_x, hi_x) = self.span(a[0].min(b[0]).min(c[0]), a[0].max(b[0]).max(c[0]), true);
        let (lo_y, hi_y) = self.span(a[1].min(b[1]).min(c[1]), a[1].max(b[1]).max(c[1]), false);
        let sign = area.signum();
        for y in lo_y..hi_y {
            let py = y as f64 + 0.5;
            for x in lo_x..hi_x {
                let p = [x as f64 + 0.5, py];
                let inside = edge(a, b, p) * sign >= 0.0
                    && edge(b, c, p) * sign >= 0.0
                    && edge(c, a, p) * sign >= 0.0;
                if inside {
                    self.pixels[y * self.width + x] = colour;
                }
            }
        }
    }

    /// Fills the quad TL, TR, BR, BL as two triangles (a deformed voxel).
    pub fn fill_quad(&mut self, corners: [[f64; 2]; 4], colour: Colour) {
        let [tl, tr, bl, br] = corners;
        self.fill_triangle(tl, tr, br, colour);
        self.fill_triangle(tl, br, bl, colour);
    }

    /// Fills the axis-aligned box between two pixel-space corners.
    pub fn fill_rect(&mut self, min: [f64; 2], max: [f64; 2], colour: Colour) {
        let (lo_x, hi_x) = self.span(min[0].min(max[0]), min[0].max(max[0]), true);
        let (lo_y, hi_y) = self.span(min[1].min(max[1]), min[1].max(max[1]), false);
        for y in lo_y..hi_y {
            self.pixels[y * self.width + lo_x..y * self.width + hi_x].fill(colour);
        }
    }

    /// Pixels whose centres lie in [lo, hi], clipped to the image.
    fn span(&self, lo: f64, hi: f64, horizontal: bool) -> (usize, usize) {
        let size = if horizontal { self.width } else { self.height } as f64;
        if !(lo.is_finite() && hi.is_finite()) || hi < 0.0 || lo > size {
            return (0, 0);
        }
        let first = (lo - 0.5).ceil().clamp(0.0, size) as usize;
        let end = ((hi - 0.5).floor() + 1.0).clamp(0.0, size) as usize;
        (first, end.max(first))
    }

    /// A one-pixel line (DDA on pixel centres), clipped to the image.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], colour: Colour) {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let steps = dx.abs().max(dy.abs()).ceil();
        if !steps.is_finite() || steps > 1e5 {
            return;
        }
        let n = steps as usize;
        for i in 0..=n {
            let t = if n == 0 { 0.0 } else { i as f64 / n as f64 };
            let (x, y) = ((a[0] + dx * t).floor(), (a[1] + dy * t).floor());
            if x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height {
                self.pixels[y as usize * self.width + x as usize] = colour;
            }
        }
    }

    /// Text with the top-left corner at (x, y), each font pixel `scale` pixels wide.
    pub fn text(&mut self, x: usize, y: usize, text: &str, scale: usize, colour: Colour) {
        for (i, ch) in text.chars().enumerate() {
            let rows = glyph(ch);
            let gx = x + i * ADVANCE * scale;
            for (r, bits) in rows.iter().enumerate() {
                for c in 0..GLYPH_W {
                    if bits & (1 << (GLYPH_W - 1 - c)) == 0 {
                        continue;
                    }
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let (px, py) = (gx + c * scale + sx, y + r * scale + sy);
                            if px < self.width && py < self.height {
                                self.pixels[py * self.width + px] = colour;
                            }
                        }
                    }
                }
            }
        }
    }

    /// Size in pixels of `text` drawn at `scale`.
    pub fn text_size(text: &str, scale: usize) -> (usize, usize) {
        let n = text.chars().count();
        ((n * ADVANCE).saturating_sub(1) * scale, GLYPH_H * scale)
    }

    /// The image as 8-bit RGB, row-major.
    pub fn to_rgb(&self) -> Vec<u8> {
        let palette = crate::palette::palette();
        self.pixels
            .iter()
            .flat_map(|&c| palette[c as usize])
            .collect()
    }
}

/// Twice the signed area of (a, b, p).
fn edge(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_cover_pixel_centres() {
        let mut img = Image::new(10, 10, 0);
        img.fill_rect([2.0, 2.0], [5.0, 4.0], 3);
        let filled: usize = img.pixels.iter().filter(|&&p| p == 3).count();
        assert_eq!(filled, 3 * 2);
        assert_eq!(img.at(2, 2), 3);
        assert_eq!(img.at(5, 2), 0);
        let mut tri = Image::new(10, 10, 0);
        tri.fill_quad([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]], 2);
        assert!(tri.pixels.iter().all(|&p| p == 2));
        // Off-image and degenerate shapes draw nothing and never panic.
        tri.fill_triangle([-50.0, -50.0], [-40.0, -50.0], [-45.0, -40.0], 5);
        tri.fill_triangle([1.0, 1.0], [2.0, 2.0], [3.0, 3.0], 5);
        tri.fill_triangle([f64::NAN, 1.0], [2.0, 2.0], [3.0, 1.0], 5);
        tri.line([-5.0, 5.0], [20.0, 5.0], 4);
        assert!(tri.pixels.iter().all(|&p| p != 5));
        assert_eq!(tri.at(0, 5), 4);
        assert_eq!(tri.at(9, 5), 4);
    }

    #[test]
    fn text_lights_glyph_pixels() {
        let mut img = Image::new(20, 10, 0);
        img.text(1, 1, "1", 1, 5);
        // '1' has its stem in the middle column, all seven rows.
        assert!((1..8).all(|y| img.at(3, y) == 5));
        assert_eq!(Image::text_size("AB", 2), (22, 14));
    }
}
