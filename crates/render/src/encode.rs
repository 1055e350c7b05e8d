//! PNG and animated GIF encoding of indexed frames. Both keep the palette as it is: PNG as an
//! indexed image, GIF with one global colour table. GIF frames after the first hold only the
//! rectangle that changed, with unchanged pixels transparent, which keeps files small.

use std::io::Write;

use crate::image::Image;
use crate::palette::{self, TRANSPARENT, USED};

/// Frames per second a GIF can show: its delays are whole centiseconds and viewers slow delays
/// under 2 cs down.
pub const MAX_GIF_FPS: u32 = 50;

/// Encodes one frame as an indexed PNG.
pub fn png_bytes(img: &Image) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, img.width as u32, img.height as u32);
        encoder.set_color(png::ColorType::Indexed);
        encoder.set_depth(png::BitDepth::Eight);
        let table: Vec<u8> = palette::palette()[..USED]
            .iter()
            .flatten()
            .copied()
            .collect();
        encoder.set_palette(table);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        writer
            .write_image_data(&img.pixels)
            .map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// An animated GIF being written, one frame at a time.
pub struct GifWriter<W: Write> {
    encoder: gif::Encoder<W>,
    previous: Option<Image>,
    fps: u32,
    frames: u64,
}

impl<W: Write> GifWriter<W> {
    /// Starts a looping GIF of `width`×`height` at `fps` frames per second (1 to 50).
    pub fn new(out: W, width: usize, height: usize, fps: u32) -> Result<Self, String> {
        if !(1..=MAX_GIF_FPS).contains(&fps) {
            return Err(format!(
                "a GIF plays 1 to {MAX_GIF_FPS} frames per second, not {fps}"
            ));
        }
        let (w, h) = (dimension(width)?, dimension(height)?);
        let table: Vec<u8> = palette::palette().iter().flatten().copied().collect();
        let mut encoder = gif::Encoder::new(out, w, h, &table).map_err(|e| e.to_string())?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| e.to_string())?;
        Ok(GifWriter {
            encoder,
            previous: None,
            fps,
            frames: 0,
        })
    }

    /// Adds a frame; it must have the size the GIF was started with.
    pub fn add(&mut self, img: &Image) -> Result<(), String> {
        // Delays are rounded on the running clock, so 30 fps alternates 3 and 4 cs without drift.
        let at = |k: u64| (k * 100 + self.fps as u64 / 2) / self.fps as u64;
        let delay = (at(self.frames + 1) - at(self.frames)) as u16;
        let mut frame = match &self.previous {
            None => full_frame(img)?,
            Some(prev) => {
                if (prev.width, prev.height) != (img.width, img.height) {
                    return Err(format!(
                        "frame {} is {}x{}, the GIF is {}x{}",
                        self.frames, img.width, img.height, prev.width, prev.height
                    ));
                }
                changed_frame(prev, img)?
            }
        };
        frame.delay = delay;
        frame.dispose = gif::DisposalMethod::Keep;
        self.encoder
            .write_frame(&frame)
            .map_err(|e| e.to_string())?;
        self.previous = Some(img.clone());
        self.frames += 1;
        Ok(())
    }

    /// Finishes the file and hands the output back.
    pub fn finish(self) -> Result<W, String> {
        self.encoder.into_inner().map_err(|e| e.to_string())
    }
}

fn dimension(v: usize) -> Result<u16, String> {
    u16::try_from(v)
        .ok()
        .filter(|&v| v > 0)
        .ok_or_else(|| format!("image side {v} is out of range (1 to 65535)"))
}

fn full_frame(img: &Image) -> Result<gif::Frame<'static>, String> {
    Ok(gif::Frame {
        width: dimension(img.width)?,
        height: dimension(img.height)?,
        buffer: img.pixels.clone().into(),
        ..gif::Frame::default()
    })
}

/// The bounding rectangle of the pixels that differ from the previous frame, with the pixels
/// inside it that did not change made transparent (a 1×1 transparent frame when none did).
fn changed_frame(prev: &Image, img: &Image) -> Result<gif::Frame<'static>, String> {
    let w = img.width;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for y in 0..img.height {
        let (a, b) = (
            &prev.pixels[y * w..(y + 1) * w],
            &img.pixels[y * w..(y + 1) * w],
        );
        if let Some(first) = a.iter().zip(b).position(|(p, q)| p != q) {
            let last = w
                - 1
                - a.iter()
                    .rev()
                    .zip(b.iter().rev())
                    .position(|(p, q)| p != q)
                    .unwrap_or(0);
            x0 = x0.min(first);
            x1 = x1.max(last);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 == usize::MAX {
        return Ok(gif::Frame {
            width: 1,
            height: 1,
            buffer: vec![TRANSPARENT].into(),
            transparent: Some(TRANSPARENT),
            ..gif::Frame::default()
        });
    }
    let mut buffer = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (p, q) = (prev.pixels[y * w + x], img.pixels[y * w + x]);
            buffer.push(if p == q { TRANSPARENT } else { q });
        }
    }
    Ok(gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: (x1 - x0 + 1) as u16,
        height: (y1 - y0 + 1) as u16,
        buffer: buffer.into(),
        transparent: Some(TRANSPARENT),
        ..gif::Frame::default()
    })
}

/// Encodes frames as a looping GIF in memory.
pub fn gif_bytes(frames: &[Image], fps: u32) -> Result<Vec<u8>, String> {
    let first = frames.first().ok_or("no frames to encode")?;
    let mut writer = GifWriter::new(Vec::new(), first.width, first.height, fps)?;
    for img in frames {
        writer.add(img)?;
    }
    writer.finish()
}
