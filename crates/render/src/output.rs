//! Where drawn frames go: an animated GIF of an episode, or one of its frames as a PNG, with
//! the settings checked and the file opened before any simulation is spent.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::draw::{fixed_view, FollowCamera};
use crate::{draw_frame, png_bytes, Camera, Frame, GifWriter, RenderOptions, Scene};

/// How an episode is drawn and where it goes.
pub struct Output {
    pub path: PathBuf,
    pub frame: Option<usize>,
    pub fps: u32,
    pub every: usize,
    pub options: RenderOptions,
}

impl Output {
    /// Checks the settings and that the output file can be written, before any work is done.
    pub fn open(&self) -> Result<File, String> {
        if self.every == 0 {
            return Err("--every must be at least 1".into());
        }
        if self.frame.is_none() {
            // The GIF writer checks the rate again; failing here saves the simulation.
            if !(1..=crate::encode::MAX_GIF_FPS).contains(&self.fps) {
                return Err(format!(
                    "--fps {} is out of range (1 to {})",
                    self.fps,
                    crate::encode::MAX_GIF_FPS
                ));
            }
            if has_extension(&self.path, "png") {
                return Err(format!(
                    "{} is a PNG name; give --frame K for one frame, or a .gif",
                    self.path.display()
                ));
            }
        }
        File::create(&self.path).map_err(|e| format!("cannot write {}: {e}", self.path.display()))
    }

    /// Draws the frames into the opened file; removes the file when that fails.
    pub fn write(&self, file: File, scene: &Scene, frames: &[Frame]) -> Result<String, String> {
        let result = self.write_inner(file, scene, frames);
        if result.is_err() {
            let _ = std::fs::remove_file(&self.path);
        }
        result
    }

    fn write_inner(&self, file: File, scene: &Scene, frames: &[Frame]) -> Result<String, String> {
        if frames.is_empty() {
            return Err("there is no state to draw".into());
        }
        for frame in frames {
            scene.check(frame)?;
        }
        let started = Instant::now();
        let (w, h) = (self.options.width, self.options.height);
        let fixed = (self.options.camera == Camera::Fixed).then(|| fixed_view(scene, frames, w, h));
        // The following camera moves with every state, drawn or not, so a --frame PNG shows what
        // the GIF shows at that state.
        let mut follow = FollowCamera::default();
        let mut view = |f: &Frame| fixed.unwrap_or_else(|| follow.view(f, w, h));
        let mut out = BufWriter::new(file);
        let drawn = match self.frame {
            Some(k) => {
                let frame = frames.get(k).ok_or_else(|| {
                    format!(
                        "--frame {k} is past the episode's last state ({} states)",
                        frames.len()
                    )
                })?;
                for earlier in &frames[..k] {
                    view(earlier);
                }
                let img = draw_frame(scene, frame, &view(frame), self.options.overlay);
                out.write_all(&png_bytes(&img)?)
                    .map_err(|e| format!("cannot write {}: {e}", self.path.display()))?;
                1
            }
            None => {
                let mut gif = GifWriter::new(&mut out, w, h, self.fps)?;
                let mut count = 0;
                for (i, frame) in frames.iter().enumerate() {
                    let v = view(frame);
                    if i % self.every == 0 {
                        gif.add(&draw_frame(scene, frame, &v, self.options.overlay))?;
                        count += 1;
                    }
                }
                gif.finish()?;
                count
            }
        };
        out.flush()
            .map_err(|e| format!("cannot write {}: {e}", self.path.display()))?;
        let bytes = std::fs::metadata(&self.path).map_or(0, |m| m.len());
        Ok(format!(
            "wrote {}: {drawn} frame{} {w}x{h} of {} states, {:.0} KB, drawn and encoded in {:.2} s",
            self.path.display(),
            if drawn == 1 { "" } else { "s" },
            frames.len(),
            bytes as f64 / 1024.0,
            started.elapsed().as_secs_f64()
        ))
    }
}

fn has_extension(path: &Path, ext: &str) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(ext))
}
