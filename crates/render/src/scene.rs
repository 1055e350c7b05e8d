//! What a frame shows: the robot's and the package's voxels as quads over their current points,
//! and the task's fixed geometry (ground, walls, pit, pegs, pillars) from the world the simulator
//! loads. The same geometry feeds the raster frames and the ROS markers.

use softmanip_sim::physics::VoxelView;
use softmanip_sim::world::World;
use softmanip_sim::{Env, Voxel};

use crate::palette::{voxel_colour, Colour};

/// One voxel cell in simulator length units.
pub const CELL: f64 = 0.1;

/// The state of one moment of an episode: what a frame draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Robot points, in the simulator's order.
    pub robot: Vec<[f64; 2]>,
    /// Package points, in the simulator's order.
    pub package: Vec<[f64; 2]>,
    /// Step of the episode (0 = the reset state).
    pub step: u64,
    /// Reward of the step that led here (none for a reset state).
    pub reward: Option<f64>,
    /// Sum of the episode's rewards so far.
    pub episode_return: f64,
    /// Offset of the episode's layout (Catcher moves the package and pegs), `[0, 0]` otherwise.
    pub layout_offset: [i64; 2],
}

impl Frame {
    /// The environment's current state.
    pub fn from_env(env: &Env, reward: Option<f64>, episode_return: f64) -> Frame {
        Frame {
            robot: env.robot_state().positions,
            package: env.object_state().positions,
            step: env.episode_step() as u64,
            reward,
            episode_return,
            layout_offset: env.layout_offset(),
        }
    }
}

/// An axis-aligned cell of fixed geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticCell {
    pub kind: Voxel,
    /// Bottom-left corner, simulator units.
    pub min: [f64; 2],
}

/// A rectangle of fixed geometry: a run of cells of one material along a row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticRect {
    pub colour: Colour,
    pub min: [f64; 2],
    pub max: [f64; 2],
}

/// The parts of a task's scene that do not change within an episode: which points form which voxel
/// of the robot and the package, with their materials, and the world's fixed objects.
#[derive(Debug, Clone)]
pub struct Scene {
    task: String,
    robot: Vec<VoxelView>,
    package: Vec<VoxelView>,
    robot_points: usize,
    package_points: usize,
    world: World,
    package_cell: [i64; 2],
}

/// A coloured triangle in simulator coordinates.
pub type Triangle = ([[f64; 2]; 3], Colour);

impl Scene {
    /// The scene of an environment (its task's world and its robot body).
    pub fn from_env(env: &Env) -> Scene {
        let (robot, package) = env.robot_and_package();
        let world = env.world().clone();
        let package_cell = world.object("package").map_or([0, 0], |o| o.position);
        Scene {
            task: env.task().name().to_string(),
            robot: env.sim().object_voxels(robot),
            package: env.sim().object_voxels(package),
            robot_points: env.sim().object_positions(robot).len(),
            package_points: env.sim().object_positions(package).len(),
            world,
            package_cell,
        }
    }

    pub fn task(&self) -> &str {
        &self.task
    }

    pub fn robot_points(&self) -> usize {
        self.robot_points
    }

    pub fn package_points(&self) -> usize {
        self.package_points
    }

    /// Checks that a frame's point counts fit this scene and that every coordinate is finite.
    pub fn check(&self, frame: &Frame) -> Result<(), String> {
        for (what, points, expected) in [
            ("robot", &frame.robot, self.robot_points),
            ("package", &frame.package, self.package_points),
        ] {
            if points.len() != expected {
                return Err(format!(
                    "step {}: the {what} has {} points, but this task and body have {expected}",
                    frame.step,
                    points.len()
                ));
            }
            if points.iter().flatten().any(|v| !v.is_finite()) {
                return Err(format!("step {}: a {what} point is not finite", frame.step));
            }
        }
        Ok(())
    }

    /// The layout offset that puts the package where the given reset-state points are (Catcher
    /// moves its package and pegs by whole cells at every reset; other tasks give `[0, 0]`).
    pub fn infer_layout_offset(&self, package_at_reset: &[[f64; 2]]) -> [i64; 2] {
        if self.world.random_offset.is_none() || package_at_reset.is_empty() {
            return [0, 0];
        }
        let min = |axis: usize| {
            package_at_reset
                .iter()
                .map(|p| p[axis])
                .fold(f64::INFINITY, f64::min)
        };
        [
            (min(0) / CELL).round() as i64 - self.package_cell[0],
            (min(1) / CELL).round() as i64 - self.package_cell[1],
        ]
    }

    /// Every filled cell of the world's objects other than the package, for a layout offset.
    pub fn static_cells(&self, layout_offset: [i64; 2]) -> Vec<StaticCell> {
        let mut cells = Vec::new();
        for object in &self.world.objects {
            if object.name == "package" {
                continue;
            }
            let moves = self
                .world
                .random_offset
                .as_ref()
                .is_some_and(|r| r.objects.contains(&object.name));
            let [ox, oy] = if moves { layout_offset } else { [0, 0] };
            let body = &object.body;
            for r in 0..body.height() {
                for c in 0..body.width() {
                    let kind = body.at(r, c);
                    if kind == Voxel::Empty {
                        continue;
                    }
                    let cx = object.position[0] + ox + c as i64;
                    let cy = object.position[1] + oy + (body.height() - 1 - r) as i64;
                    cells.push(StaticCell {
                        kind,
                        min: [cx as f64 * CELL, cy as f64 * CELL],
                    });
                }
            }
        }
        cells
    }

    /// The fixed geometry merged into row runs of one material (what the markers send).
    pub fn static_rects(&self, layout_offset: [i64; 2]) -> Vec<StaticRect> {
        let mut cells = self.static_cells(layout_offset);
        cells.sort_by(|a, b| {
            (a.min[1], a.min[0])
                .partial_cmp(&(b.min[1], b.min[0]))
                .expect("cell coordinates are finite")
        });
        let mut rects: Vec<StaticRect> = Vec::new();
        for cell in cells {
            let colour = voxel_colour(cell.kind, 1.0);
            let max = [cell.min[0] + CELL, cell.min[1] + CELL];
            match rects.last_mut() {
                Some(last)
                    if last.colour == colour
                        && last.min[1] == cell.min[1]
                        && (last.max[0] - cell.min[0]).abs() < 1e-9 =>
                {
                    last.max[0] = max[0];
                }
                _ => rects.push(StaticRect {
                    colour,
                    min: cell.min,
                    max,
                }),
            }
        }
        rects
    }

    /// The robot's voxels over its points: two triangles each (TL, TR, BR and TL, BR, BL),
    /// actuators coloured by their current stretch.
    pub fn robot_triangles(&self, points: &[[f64; 2]]) -> Vec<Triangle> {
        triangles(&self.robot, points)
    }

    /// The package's voxels over its points.
    pub fn package_triangles(&self, points: &[[f64; 2]]) -> Vec<Triangle> {
        triangles(&self.package, points)
    }

    /// Outline segments (surface sides) of the robot and the package.
    pub fn outline(&self, frame: &Frame) -> Vec<[[f64; 2]; 2]> {
        let mut out = Vec::new();
        for (voxels, points) in [(&self.robot, &frame.robot), (&self.package, &frame.package)] {
            for v in voxels.iter() {
                let [tl, tr, bl, br] = v.corners.map(|i| points[i]);
                let sides = [[tl, tr], [tr, br], [br, bl], [bl, tl]];
                for (side, surface) in sides.into_iter().zip(v.surface_side) {
                    if surface {
                        out.push(side);
                    }
                }
            }
        }
        out
    }
}

/// Driven side length over one cell: top and bottom for horizontal actuators, left and right for
/// vertical ones (EvoGym's viewer shades by the same measure).
fn stretch(v: &VoxelView, points: &[[f64; 2]]) -> f64 {
    let [tl, tr, bl, br] = v.corners.map(|i| points[i]);
    let len = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let mean = match v.kind {
        Voxel::HAct => (len(tl, tr) + len(bl, br)) / 2.0,
        Voxel::VAct => (len(tl, bl) + len(tr, br)) / 2.0,
        _ => return 1.0,
    };
    mean / CELL
}

fn triangles(voxels: &[VoxelView], points: &[[f64; 2]]) -> Vec<Triangle> {
    let mut out = Vec::with_capacity(voxels.len() * 2);
    for v in voxels {
        let colour = voxel_colour(v.kind, stretch(v, points));
        let [tl, tr, bl, br] = v.corners.map(|i| points[i]);
        out.push(([tl, tr, br], colour));
        out.push(([tl, br, bl], colour));
    }
    out
}
