//! Drawing frames: the camera (which part of the world a frame shows) and the painter's order
//! EvoGym's viewer uses: background, grid, fixed geometry, voxels, surface outlines; then our
//! overlay of step, reward and return.

use crate::image::Image;
use crate::palette::{self, Colour};
use crate::scene::{Frame, Scene, CELL};

/// How the camera moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Camera {
    /// Follows the robot (and the package while both fit), 32 cells wide; see [`FollowCamera`].
    #[default]
    Follow,
    /// One view for the whole episode that frames the scene's fixed geometry and every point the
    /// robot and package reach.
    Fixed,
}

impl std::str::FromStr for Camera {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "follow" => Ok(Camera::Follow),
            "fixed" => Ok(Camera::Fixed),
            other => Err(format!("unknown camera {other:?} (follow or fixed)")),
        }
    }
}

/// Cells across a following camera's view.
const FOLLOW_CELLS: f64 = 32.0;
/// Grid lines are drawn only when cells are at least this many pixels wide.
const MIN_GRID_PIXELS: f64 = 6.0;

/// A view: the world point at the image's bottom-left corner and pixels per simulator unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub origin: [f64; 2],
    pub scale: f64,
    pub width: usize,
    pub height: usize,
}

impl View {
    /// A view of the given size centred on a world point.
    pub fn centred(centre: [f64; 2], scale: f64, width: usize, height: usize) -> View {
        View {
            origin: [
                centre[0] - width as f64 / scale / 2.0,
                centre[1] - height as f64 / scale / 2.0,
            ],
            scale,
            width,
            height,
        }
    }

    /// World to pixel coordinates (y down).
    pub fn to_pixel(&self, p: [f64; 2]) -> [f64; 2] {
        [
            (p[0] - self.origin[0]) * self.scale,
            self.height as f64 - (p[1] - self.origin[1]) * self.scale,
        ]
    }

    /// The world extent the view shows, in simulator units.
    pub fn extent(&self) -> [f64; 2] {
        [
            self.width as f64 / self.scale,
            self.height as f64 / self.scale,
        ]
    }
}

/// How frames are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    pub width: usize,
    pub height: usize,
    pub camera: Camera,
    /// Draw the step / reward / return line.
    pub overlay: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 480,
            height: 270,
            camera: Camera::Follow,
            overlay: true,
        }
    }
}

fn mean(points: &[[f64; 2]]) -> [f64; 2] {
    let n = points.len().max(1) as f64;
    let s = points
        .iter()
        .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
    [s[0] / n, s[1] / n]
}

/// Bounding box of points: (min, max).
fn bounds<'a>(points: impl Iterator<Item = &'a [f64; 2]>) -> ([f64; 2], [f64; 2]) {
    points.fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}

/// The view of a following camera for one frame, on its own: centred between the robot and the
/// package while both fit with a margin, else on the robot.
pub fn follow_view(frame: &Frame, width: usize, height: usize) -> View {
    FollowCamera::default().view(frame, width, height)
}

/// A following camera over successive frames. It holds still while its target stays in the
/// middle half of the view and then moves just enough to keep it there, in whole pixels, so
/// consecutive frames share their background (which is what keeps GIFs small).
#[derive(Debug, Clone, Default)]
pub struct FollowCamera {
    centre: Option<[f64; 2]>,
}

impl FollowCamera {
    pub fn view(&mut self, frame: &Frame, width: usize, height: usize) -> View {
        let scale = width as f64 / (FOLLOW_CELLS * CELL);
        let robot = mean(&frame.robot);
        let package = mean(&frame.package);
        let extent = [width as f64 / scale, height as f64 / scale];
        let fits = (robot[0] - package[0]).abs() < extent[0] * 0.7
            && (robot[1] - package[1]).abs() < extent[1] * 0.7;
        let target = if fits {
            [(robot[0] + package[0]) / 2.0, (robot[1] + package[1]) / 2.0]
        } else {
            robot
        };
        let snap = |v: f64| (v * scale).round() / scale;
        let centre = match self.centre {
            None => [snap(target[0]), snap(target[1])],
            Some(c) => {
                let mut c = c;
                for axis in 0..2 {
                    let slack = extent[axis] / 4.0;
                    let off = target[axis] - c[axis];
                    if off.abs() > slack {
                        c[axis] = snap(target[axis] - slack * off.signum());
                    }
                }
                c
            }
        };
        self.centre = Some(centre);
        View::centred(centre, scale, width, height)
    }
}

/// One view that frames the scene's fixed geometry and every point of every frame.
pub fn fixed_view(scene: &Scene, frames: &[Frame], width: usize, height: usize) -> View {
    let mut corners: Vec<[f64; 2]> = Vec::new();
    for offset in distinct_offsets(frames) {
        for cell in scene.static_cells(offset) {
            corners.push(cell.min);
            corners.push([cell.min[0] + CELL, cell.min[1] + CELL]);
        }
    }
    let (lo, hi) = bounds(
        frames
            .iter()
            .flat_map(|f| f.robot.iter().chain(&f.package))
            .chain(&corners),
    );
    let margin = 2.0 * CELL;
    let (lo, hi) = if lo[0].is_finite() {
        (
            [lo[0] - margin, lo[1] - margin],
            [hi[0] + margin, hi[1] + margin],
        )
    } else {
        ([0.0, 0.0], [1.0, 1.0])
    };
    let scale = (width as f64 / (hi[0] - lo[0])).min(height as f64 / (hi[1] - lo[1]));
    View::centred(
        [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0],
        scale,
        width,
        height,
    )
}

fn distinct_offsets(frames: &[Frame]) -> Vec<[i64; 2]> {
    let mut offsets: Vec<[i64; 2]> = frames.iter().map(|f| f.layout_offset).collect();
    offsets.sort_unstable();
    offsets.dedup();
    if offsets.is_empty() {
        offsets.push([0, 0]);
    }
    offsets
}

/// Draws one frame in a view.
pub fn draw_frame(scene: &Scene, frame: &Frame, view: &View, overlay: bool) -> Image {
    let mut img = Image::new(view.width, view.height, palette::BACKGROUND);
    draw_grid(&mut img, view);
    for cell in scene.static_cells(frame.layout_offset) {
        let a = view.to_pixel(cell.min);
        let b = view.to_pixel([cell.min[0] + CELL, cell.min[1] + CELL]);
        img.fill_rect(a, b, palette::voxel_colour(cell.kind, 1.0));
    }
    let triangles = scene
        .package_triangles(&frame.package)
        .into_iter()
        .chain(scene.robot_triangles(&frame.robot));
    for (corners, colour) in triangles {
        let [a, b, c] = corners.map(|p| view.to_pixel(p));
        img.fill_triangle(a, b, c, colour);
    }
    for [a, b] in scene.outline(frame) {
        img.line(view.to_pixel(a), view.to_pixel(b), palette::OUTLINE);
    }
    if overlay {
        draw_overlay(&mut img, scene, frame);
    }
    img
}

/// EvoGym's grid: a line at every cell boundary.
fn draw_grid(img: &mut Image, view: &View) {
    let cell_px = CELL * view.scale;
    if cell_px < MIN_GRID_PIXELS {
        return;
    }
    let [w, h] = view.extent();
    let first = |o: f64| (o / CELL).floor() as i64;
    let count = |e: f64| (e / CELL).ceil() as i64 + 1;
    for i in first(view.origin[0])..first(view.origin[0]) + count(w) {
        let x = view.to_pixel([i as f64 * CELL, 0.0])[0].floor();
        if x >= 0.0 && (x as usize) < img.width {
            for y in 0..img.height {
                img.pixels[y * img.width + x as usize] = palette::GRID;
            }
        }
    }
    for j in first(view.origin[1])..first(view.origin[1]) + count(h) {
        let y = view.to_pixel([0.0, j as f64 * CELL])[1].floor();
        if y >= 0.0 && (y as usize) < img.height {
            let row = y as usize * img.width;
            img.pixels[row..row + img.width].fill(palette::GRID);
        }
    }
}

/// The overlay line: task, step, reward of the last step and the return so far.
pub fn overlay_text(scene: &Scene, frame: &Frame) -> String {
    let reward = frame.reward.map_or("-".to_string(), |r| format!("{r:+.3}"));
    format!(
        "{}  STEP {}  REWARD {}  RETURN {:.3}",
        scene.task(),
        frame.step,
        reward,
        frame.episode_return
    )
}

fn draw_overlay(img: &mut Image, scene: &Scene, frame: &Frame) {
    let mut text = overlay_text(scene, frame);
    let scale = if img.width >= 720 { 2 } else { 1 };
    // Drop the task name first when the line does not fit.
    if Image::text_size(&text, scale).0 + 8 > img.width {
        text = text
            .split_once("  ")
            .map_or(text.clone(), |(_, rest)| rest.to_string());
    }
    let (tw, th) = Image::text_size(&text, scale);
    let pad = 2 * scale;
    let panel: Colour = palette::PANEL;
    img.fill_rect(
        [2.0, 2.0],
        [(2 + tw + 2 * pad) as f64, (2 + th + 2 * pad) as f64],
        panel,
    );
    img.text(2 + pad, 2 + pad, &text, scale, palette::TEXT);
}

/// Draws every frame with the chosen camera.
pub fn render_frames(scene: &Scene, frames: &[Frame], options: &RenderOptions) -> Vec<Image> {
    let fixed = (options.camera == Camera::Fixed)
        .then(|| fixed_view(scene, frames, options.width, options.height));
    let mut follow = FollowCamera::default();
    frames
        .iter()
        .map(|frame| {
            let view = fixed.unwrap_or_else(|| follow.view(frame, options.width, options.height));
            draw_frame(scene, frame, &view, options.overlay)
        })
        .collect()
}
