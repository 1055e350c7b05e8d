//! softmanip-render: draws simulator states headless, in pure Rust (no display, no system
//! libraries, no tch, no ROS), as EvoGym's viewer draws them: voxels filled by material with
//! actuators shaded by their stretch, the package, the task's fixed geometry, a grid, and an
//! overlay of step, reward and return. Frames are palette images ([`palette`]), encoded as PNG or
//! animated GIF ([`encode`]).
//!
//! The geometry ([`Scene`]) is shared with the simulator node's ROS markers, so a bag drawn in
//! RViz or Foxglove and a rendered GIF show the same quads in the same colours.

pub mod draw;
pub mod encode;
mod font;
pub mod image;
pub mod output;
pub mod palette;
pub mod scene;

pub use draw::{draw_frame, render_frames, Camera, RenderOptions, View};
pub use encode::{gif_bytes, png_bytes, GifWriter};
pub use image::Image;
pub use output::Output;
pub use scene::{Frame, Scene, StaticRect, Triangle, CELL};

#[cfg(test)]
mod tests;
