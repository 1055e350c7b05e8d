//! The EvoGym 2.0.0 mass-spring model: voxels share corner points of mass 1, springs relax their rest
//! length toward a goal every substep, RK4 integrates, edge lengths are projected back into bounds,
//! and surface voxels collide through an AABB tree. Every rule that decides which contacts fire
//! (coordinates, comparisons, visiting order) follows the simulator spec to the letter; see
//! `docs/simulator.md`.

mod build;
mod contact;
mod kernels;
mod step;

use std::ops::Range;

pub use build::ObjectSpec;
use contact::Bvh;

use crate::body::Voxel;

/// Substeps per environment step and their length: one env step is 3 ms of simulated time.
pub const SUBSTEPS: usize = 30;
pub const DT: f64 = 1e-4;

const GRAVITY: f64 = 110.0;
const DRAG: f64 = 0.1;
/// Fraction of the gap to the goal length that a spring's rest length closes every substep.
const RELAXATION: f64 = 0.006;
const GROUND_STIFFNESS: f64 = 1.4e7;

/// A corner index in a voxel's `points`: top-left, top-right, bottom-left, bottom-right.
const TL: usize = 0;
const TR: usize = 1;
const BL: usize = 2;
const BR: usize = 3;
/// A side index in a voxel's `edges`.
const TOP: usize = 0;
const RIGHT: usize = 1;
const BOTTOM: usize = 2;
const LEFT: usize = 3;

/// One voxel of an object as [`Sim::object_voxels`] lists it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VoxelView {
    pub kind: Voxel,
    /// Grid cell inside the object's body (row 0 = top).
    pub row: usize,
    pub col: usize,
    /// Point indices within the object, top-left, top-right, bottom-left, bottom-right.
    pub corners: [usize; 4],
    /// Top, right, bottom, left: a side with no connected neighbour across it (the outline).
    pub surface_side: [bool; 4],
}

#[derive(Debug, Clone, Copy)]
struct VoxelRec {
    kind: Voxel,
    /// Grid cell of the voxel inside its object (row 0 = top).
    row: usize,
    col: usize,
    /// Point indices, TL, TR, BL, BR.
    points: [u32; 4],
    /// Spring indices of the sides, TOP, RIGHT, BOTTOM, LEFT.
    edges: [u32; 4],
    /// A side with no connected neighbour across it.
    surface_side: [bool; 4],
}

#[derive(Debug, Clone)]
struct ObjectRec {
    name: String,
    is_robot: bool,
    /// Every point fixed: nothing of it is integrated, it only takes part in contacts.
    is_static: bool,
    points: Range<usize>,
    springs: Range<usize>,
    voxels: Range<usize>,
    /// Global voxel indices of the surface voxels (the BVH leaves).
    surface: Vec<u32>,
    bvh: Bvh,
    /// The narrow phase of the surface-voxel pairs (each unordered pair once, both directions) that
    /// share a point: their boxes always touch, so they always meet in the object's self-contact.
    sharing_checks: contact::CornerChecks,
    /// The other surface-voxel pairs, tested box against box every substep, and whether each is more
    /// than one cell apart (what the instability test counts).
    loose_pairs: Vec<(u32, u32, bool)>,
    /// Loose pairs whose boxes overlap now (refreshed after every substep).
    overlapping_loose: Vec<(u32, u32)>,
    /// How many of them are more than one cell apart.
    overlapping_far: usize,
    /// Static objects: their surface voxels bucketed by grid column, for the broad phase.
    columns: Option<contact::ColumnIndex>,
}

/// An axis-aligned box, inclusive on every side.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Aabb {
    min: [f64; 2],
    max: [f64; 2],
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: [f64::INFINITY; 2],
        max: [f64::NEG_INFINITY; 2],
    };

    /// Touching boxes overlap: they are disjoint only if separated by a strict inequality.
    #[inline]
    fn overlaps(&self, o: &Aabb) -> bool {
        !(self.min[0] > o.max[0]
            || self.max[0] < o.min[0]
            || self.min[1] > o.max[1]
            || self.max[1] < o.min[1])
    }

    #[inline]
    fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: [self.min[0].min(o.min[0]), self.min[1].min(o.min[1])],
            max: [self.max[0].max(o.max[0]), self.max[1].max(o.max[1])],
        }
    }

    #[inline]
    fn area(&self) -> f64 {
        (self.max[0] - self.min[0]) * (self.max[1] - self.min[1])
    }
}

/// Springs as parallel arrays (the hot loops touch a few fields of each).
#[derive(Debug, Clone, Default)]
struct Springs {
    a: Vec<u32>,
    b: Vec<u32>,
    stiffness: Vec<f64>,
    /// Original rest length: 0.1 for sides, 0.1·√2 for diagonals.
    base_length: Vec<f64>,
    /// Length the rest length relaxes toward: the base length, or action × 0.1 for actuated sides.
    goal_length: Vec<f64>,
    /// Rest length of the current substep.
    rest_length: Vec<f64>,
    /// The largest point index of any spring end (the gathers' bound check).
    max_end: u32,
    /// Squared lengths strictly between these are within the projection's bounds [0.75, 1.25] of
    /// the base length for sure: the bounds squared, narrowed by a relative 1e-9, far more than
    /// the rounding of the length and the stress can move.
    surely_in_bounds: Vec<[f64; 2]>,
}

/// A side driven by one or two actuators (by action index), which set its goal length together.
#[derive(Debug, Clone)]
struct DrivenSide {
    spring: u32,
    actuators: Vec<u32>,
}

/// The simulation state of a set of objects. Point and spring arrays are global, in object load
/// order (robots first, then the others by name), exactly as EvoGym numbers them.
#[derive(Debug, Clone)]
pub struct Sim {
    pos: Vec<[f64; 2]>,
    vel: Vec<[f64; 2]>,
    /// Velocity from the last substep's displacement, projection included; contacts damp with it.
    vel_true: Vec<[f64; 2]>,
    fixed: Vec<bool>,
    springs: Springs,
    voxels: Vec<VoxelRec>,
    objects: Vec<ObjectRec>,
    /// Per object index: its number of actuators (0 unless a robot).
    actuator_counts: Vec<usize>,
    /// Per robot object index: the sides its actuators drive.
    driven_sides: Vec<Vec<DrivenSide>>,
    /// Ranges of points and springs that move (objects that are not static).
    moving_points: Vec<Range<usize>>,
    moving_springs: Vec<Range<usize>>,
    /// Current box of every voxel (refreshed for moving objects each substep).
    voxel_box: Vec<Aabb>,
    /// Per point, the spring terms (indices into `scratch.spring_terms`) that sum to its spring
    /// force, in EvoGym's order: −f of the springs it is the a-end of, then f of those it is the
    /// b-end of, each in spring order. Point p's are `incident[incident_start[p]..incident_start[p + 1]]`.
    incident_start: Vec<u32>,
    incident: Vec<u32>,
    scratch: Scratch,
}

/// Buffers reused every substep so stepping never allocates.
#[derive(Debug, Clone, Default)]
struct Scratch {
    contact: Vec<[f64; 2]>,
    /// This stage's spring forces, f and −f of each spring (see `Sim::spring_terms`).
    spring_terms: Vec<[f64; 2]>,
    stage_pos: Vec<[f64; 2]>,
    rk4: Vec<Rk4Point>,
    prev_pos: Vec<[f64; 2]>,
    /// Springs whose length may be out of the projection's bounds, and the corrections of those
    /// that are (spring, correction), in spring order.
    near_bounds: Vec<u32>,
    corrections: Vec<(u32, [f64; 2])>,
    stack: Vec<(u32, u32)>,
    /// Overlapping surface-voxel pairs of this substep, in visiting order.
    pairs: Vec<(u32, u32)>,
}

impl Sim {
    /// Number of points (all objects).
    pub fn num_points(&self) -> usize {
        self.pos.len()
    }

    /// Points that are integrated, and points that never move.
    pub fn point_counts(&self) -> (usize, usize) {
        let moving: usize = self.moving_points.iter().map(|r| r.len()).sum();
        (moving, self.pos.len() - moving)
    }

    /// Index of the object called `name`.
    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }

    /// Point positions of an object, in creation order.
    pub fn object_positions(&self, object: usize) -> &[[f64; 2]] {
        &self.pos[self.objects[object].points.clone()]
    }

    /// Point velocities (the integrator's state velocities) of an object.
    pub fn object_velocities(&self, object: usize) -> &[[f64; 2]] {
        &self.vel[self.objects[object].points.clone()]
    }

    /// Number of actuators of a robot object (0 for other objects).
    pub fn num_actuators(&self, object: usize) -> usize {
        self.actuator_counts[object]
    }

    /// Sets the actuator targets of a robot: each entry is the target length of the driven sides as a
    /// fraction of 0.1; a side shared by two same-direction actuators gets the mean. The caller clips.
    pub fn set_action(&mut self, object: usize, action: &[f64]) {
        debug_assert_eq!(self.actuator_counts[object], action.len());
        for side in &self.driven_sides[object] {
            let sum: f64 = side.actuators.iter().map(|&a| action[a as usize]).sum();
            self.springs.goal_length[side.spring as usize] =
                sum / side.actuators.len() as f64 * 0.1;
        }
    }
}

/// A point's RK4 state besides its stage position: the stage velocity and the weighted sums of the
/// increments so far.
#[derive(Debug, Clone, Copy, Default)]
struct Rk4Point {
    vel: [f64; 2],
    sum_x: [f64; 2],
    sum_v: [f64; 2],
}

fn voxel_box(pos: &[[f64; 2]], v: &VoxelRec) -> Aabb {
    let mut b = Aabb::EMPTY;
    for &p in &v.points {
        let q = pos[p as usize];
        b.min[0] = b.min[0].min(q[0]);
        b.min[1] = b.min[1].min(q[1]);
        b.max[0] = b.max[0].max(q[0]);
        b.max[1] = b.max[1].max(q[1]);
    }
    b
}

impl Sim {
    /// Copies positions and velocities out, for restoring after an aborted step.
    pub fn save_state(&self, pos: &mut Vec<[f64; 2]>, vel: &mut Vec<[f64; 2]>) {
        pos.clone_from(&self.pos);
        vel.clone_from(&self.vel);
    }

    /// Restores positions and velocities saved by [`Sim::save_state`].
    pub fn restore_state(&mut self, pos: &[[f64; 2]], vel: &[[f64; 2]]) {
        self.pos.copy_from_slice(pos);
        self.vel.copy_from_slice(vel);
        self.refresh_voxel_boxes();
    }

    /// No NaN or infinity in any moving point's position or velocity.
    pub fn state_is_finite(&self) -> bool {
        self.moving_points.iter().all(|r| {
            r.clone().all(|p| {
                self.pos[p]
                    .iter()
                    .chain(&self.vel[p])
                    .all(|v| v.is_finite())
            })
        })
    }
}

impl Sim {
    /// Point indices (TL, TR, BL, BR) of the voxel at `row`, `col` of an object's body, if filled.
    pub fn voxel_corner_points(&self, object: usize, row: usize, col: usize) -> Option<[usize; 4]> {
        let o = &self.objects[object];
        self.voxels[o.voxels.clone()]
            .iter()
            .find(|v| v.row == row && v.col == col)
            .map(|v| v.points.map(|p| p as usize))
    }

    /// Every voxel of an object in creation order, with corners as indices into
    /// [`Sim::object_positions`] of that object, for drawing it (renderers, markers).
    pub fn object_voxels(&self, object: usize) -> Vec<VoxelView> {
        let o = &self.objects[object];
        let first = o.points.start;
        self.voxels[o.voxels.clone()]
            .iter()
            .map(|v| VoxelView {
                kind: v.kind,
                row: v.row,
                col: v.col,
                corners: v.points.map(|p| p as usize - first),
                surface_side: v.surface_side,
            })
            .collect()
    }

    /// Distance between two points.
    pub fn point_distance(&self, a: usize, b: usize) -> f64 {
        let (p, q) = (self.pos[a], self.pos[b]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
    }

    /// Bytes held by the simulation's buffers; it does not grow with the number of steps taken.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        let f2 = size_of::<[f64; 2]>();
        let points = self.pos.capacity() + self.vel.capacity() + self.vel_true.capacity();
        let sc = &self.scratch;
        let scratch_points = sc.contact.capacity()
            + sc.stage_pos.capacity()
            + 3 * sc.rk4.capacity()
            + sc.prev_pos.capacity();
        let springs = self.springs.a.capacity() * (2 * 4 + 4 * 8)
            + (sc.spring_terms.capacity() + self.springs.surely_in_bounds.capacity()) * f2
            + sc.near_bounds.capacity() * 4
            + sc.corrections.capacity() * size_of::<(u32, [f64; 2])>()
            + (self.incident_start.capacity() + self.incident.capacity()) * 4;
        let objects: usize = self
            .objects
            .iter()
            .map(|o| {
                o.surface.capacity() * 4
                    + std::mem::size_of_val(o.sharing_checks.list())
                    + o.overlapping_loose.capacity() * 8
                    + o.loose_pairs.capacity() * size_of::<(u32, u32, bool)>()
                    + o.bvh.memory_bytes()
            })
            .sum();
        (points + scratch_points) * f2
            + springs
            + self.voxels.capacity() * size_of::<VoxelRec>()
            + self.voxel_box.capacity() * size_of::<Aabb>()
            + (sc.stack.capacity() + sc.pairs.capacity()) * 8
            + objects
    }
}

#[cfg(test)]
pub(crate) mod tests;
