//! The EvoGym 2.0.0 mass-spring model: voxels share corner points of mass 1, springs relax their rest
//! length toward a goal every substep, RK4 integrates, edge lengths are projected back into bounds,
//! and surface voxels collide through an AABB tree. Every rule that decides which contacts fire
//! (coordinates, comparisons, visiting order) follows the simulator spec to the letter; see
//! `docs/simulator.md`.

mod build;
mod contact;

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
    /// Surface-voxel pairs (each unordered pair once) that share a point: their boxes always touch,
    /// so they are always in contact candidates of the object with itself.
    sharing_pairs: Vec<(u32, u32)>,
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
    scratch: Scratch,
}

/// Buffers reused every substep so stepping never allocates.
#[derive(Debug, Clone, Default)]
struct Scratch {
    contact: Vec<[f64; 2]>,
    force: Vec<[f64; 2]>,
    dx: Vec<f64>,
    dy: Vec<f64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    length: Vec<f64>,
    stage_pos: Vec<[f64; 2]>,
    stage_vel: Vec<[f64; 2]>,
    sum_pos: Vec<[f64; 2]>,
    sum_vel: Vec<[f64; 2]>,
    prev_pos: Vec<[f64; 2]>,
    correction: Vec<[f64; 2]>,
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

    /// Advances one environment step (30 substeps). Returns true when a robot's self-collision test
    /// fired ("SIMULATION UNSTABLE"): the step stops at that substep.
    pub fn step(&mut self) -> bool {
        for _ in 0..SUBSTEPS {
            if self.substep() {
                return true;
            }
        }
        false
    }

    fn substep(&mut self) -> bool {
        self.compute_contacts();
        self.relax_rest_lengths();
        self.integrate_rk4();
        self.project_lengths();
        self.update_true_velocity();
        self.refresh_voxel_boxes();
        self.robot_self_collides()
    }

    /// Rest length moves 0.6 % of the way from the current length toward the goal (EvoGym's actuation).
    fn relax_rest_lengths(&mut self) {
        let s = &mut self.springs;
        let sc = &mut self.scratch;
        for range in &self.moving_springs {
            let r = range.clone();
            measure_edges(
                &self.pos,
                &s.a[r.clone()],
                &s.b[r.clone()],
                &mut sc.dx[r.clone()],
                &mut sc.dy[r.clone()],
                &mut sc.length[r.clone()],
            );
            let len = &sc.length[r.clone()];
            let (goal, rest) = (&s.goal_length[r.clone()], &mut s.rest_length[r]);
            for i in 0..len.len() {
                rest[i] = len[i] + RELAXATION * (goal[i] - len[i]);
            }
        }
    }

    /// Forces at a stage state into `scratch.force`: springs (a-ends, then b-ends, in spring order),
    /// drag, gravity, the substep's contact forces, and the implicit ground plane at y = 0.
    fn stage_forces(&mut self, pos: &[[f64; 2]], vel: &[[f64; 2]], lengths_known: bool) {
        let s = &self.springs;
        let sc = &mut self.scratch;
        for range in &self.moving_points {
            for p in range.clone() {
                sc.force[p] = [0.0, 0.0];
            }
        }
        for range in &self.moving_springs {
            let r = range.clone();
            // Stage 1 reuses what the relaxation just measured at the same positions. The force
            // magnitudes are a contiguous loop too (division is exact in SIMD).
            if !lengths_known {
                measure_edges(
                    pos,
                    &s.a[r.clone()],
                    &s.b[r.clone()],
                    &mut sc.dx[r.clone()],
                    &mut sc.dy[r.clone()],
                    &mut sc.length[r.clone()],
                );
            }
            let (dx, dy) = (&sc.dx[r.clone()], &sc.dy[r.clone()]);
            let (fx, fy) = (&mut sc.fx[r.clone()], &mut sc.fy[r.clone()]);
            let (k, rest, len) = (
                &s.stiffness[r.clone()],
                &s.rest_length[r.clone()],
                &sc.length[r.clone()],
            );
            for i in 0..dx.len() {
                let scale = k[i] * (len[i] - rest[i]) / len[i];
                fx[i] = dx[i] * scale;
                fy[i] = dy[i] * scale;
            }
            for i in r.clone() {
                let a = s.a[i] as usize;
                sc.force[a][0] -= sc.fx[i];
                sc.force[a][1] -= sc.fy[i];
            }
        }
        for range in &self.moving_springs {
            for i in range.clone() {
                let b = s.b[i] as usize;
                sc.force[b][0] += sc.fx[i];
                sc.force[b][1] += sc.fy[i];
            }
        }
        for range in &self.moving_points {
            for p in range.clone() {
                let f = &mut sc.force[p];
                f[0] += -DRAG * vel[p][0];
                f[1] += -DRAG * vel[p][1];
                f[1] += -GRAVITY;
                f[0] += sc.contact[p][0];
                f[1] += sc.contact[p][1];
                let y = pos[p][1];
                if y < 0.0 {
                    let normal = GROUND_STIFFNESS * -y;
                    f[1] += normal;
                    f[0] += -2.0 * normal * (0.2 * normal * vel[p][0]).tanh();
                }
            }
        }
    }

    /// Classic RK4 on (position, velocity); the increments of fixed points are zeroed.
    fn integrate_rk4(&mut self) {
        let mut stage_pos = std::mem::take(&mut self.scratch.stage_pos);
        let mut stage_vel = std::mem::take(&mut self.scratch.stage_vel);
        let mut sum_pos = std::mem::take(&mut self.scratch.sum_pos);
        let mut sum_vel = std::mem::take(&mut self.scratch.sum_vel);
        let pos = std::mem::take(&mut self.pos);
        let vel = std::mem::take(&mut self.vel);

        // Stage 1 at the substep's start; the lengths were just measured by the relaxation.
        self.stage_forces(&pos, &vel, true);
        for range in &self.moving_points {
            for p in range.clone() {
                let kx = [DT * vel[p][0], DT * vel[p][1]];
                let kv = [DT * self.scratch.force[p][0], DT * self.scratch.force[p][1]];
                sum_pos[p] = kx;
                sum_vel[p] = kv;
                stage_pos[p] = [pos[p][0] + kx[0] / 2.0, pos[p][1] + kx[1] / 2.0];
                stage_vel[p] = [vel[p][0] + kv[0] / 2.0, vel[p][1] + kv[1] / 2.0];
            }
        }
        // Stages 2 and 3 at the midpoint, stage 4 at the end.
        for (weight, step_to_next) in [(2.0, 0.5), (2.0, 1.0)] {
            self.stage_forces(&stage_pos, &stage_vel, false);
            for range in &self.moving_points {
                for p in range.clone() {
                    let kx = [DT * stage_vel[p][0], DT * stage_vel[p][1]];
                    let kv = [DT * self.scratch.force[p][0], DT * self.scratch.force[p][1]];
                    sum_pos[p] = [
                        sum_pos[p][0] + weight * kx[0],
                        sum_pos[p][1] + weight * kx[1],
                    ];
                    sum_vel[p] = [
                        sum_vel[p][0] + weight * kv[0],
                        sum_vel[p][1] + weight * kv[1],
                    ];
                    stage_pos[p] = [
                        pos[p][0] + kx[0] * step_to_next,
                        pos[p][1] + kx[1] * step_to_next,
                    ];
                    stage_vel[p] = [
                        vel[p][0] + kv[0] * step_to_next,
                        vel[p][1] + kv[1] * step_to_next,
                    ];
                }
            }
        }
        self.stage_forces(&stage_pos, &stage_vel, false);
        let mut pos = pos;
        let mut vel = vel;
        for range in &self.moving_points {
            for p in range.clone() {
                self.scratch.prev_pos[p] = pos[p];
                if self.fixed[p] {
                    continue;
                }
                let kx = [DT * stage_vel[p][0], DT * stage_vel[p][1]];
                let kv = [DT * self.scratch.force[p][0], DT * self.scratch.force[p][1]];
                pos[p][0] += (sum_pos[p][0] + kx[0]) / 6.0;
                pos[p][1] += (sum_pos[p][1] + kx[1]) / 6.0;
                vel[p][0] += (sum_vel[p][0] + kv[0]) / 6.0;
                vel[p][1] += (sum_vel[p][1] + kv[1]) / 6.0;
            }
        }
        self.pos = pos;
        self.vel = vel;
        self.scratch.stage_pos = stage_pos;
        self.scratch.stage_vel = stage_vel;
        self.scratch.sum_pos = sum_pos;
        self.scratch.sum_vel = sum_vel;
    }

    /// Keeps every edge within [0.75, 1.25] of its base length (Jacobi, 0.8 of the excess, fixed ends
    /// stay), then rigid voxels' sides within ±3 % (one Gauss–Seidel pass).
    fn project_lengths(&mut self) {
        let s = &self.springs;
        let sc = &mut self.scratch;
        let mut any = false;
        for range in &self.moving_springs {
            let r = range.clone();
            measure_edges(
                &self.pos,
                &s.a[r.clone()],
                &s.b[r.clone()],
                &mut sc.dx[r.clone()],
                &mut sc.dy[r.clone()],
                &mut sc.length[r.clone()],
            );
            let (len, base) = (&sc.length[r.clone()], &s.base_length[r.clone()]);
            // Most substeps have no edge out of bounds: one vectorisable pass finds out.
            let out_of_bounds = len
                .iter()
                .zip(base)
                .any(|(&d, &b)| !(0.75..=1.25).contains(&(d / b)));
            if !out_of_bounds {
                sc.correction[r].fill([0.0, 0.0]);
                continue;
            }
            any = true;
            for i in r {
                let (d, base) = (sc.length[i], s.base_length[i]);
                let stress = d / base;
                let bound = if stress > 1.25 {
                    1.25
                } else if stress < 0.75 {
                    0.75
                } else {
                    sc.correction[i] = [0.0, 0.0];
                    continue;
                };
                let scale = (d - base * bound) / (2.0 * d);
                sc.correction[i] = [sc.dx[i] * scale * 0.8, sc.dy[i] * scale * 0.8];
            }
        }
        let corr = &sc.correction;
        if any {
            for range in &self.moving_springs {
                for i in range.clone() {
                    let a = s.a[i] as usize;
                    if !self.fixed[a] {
                        self.pos[a][0] -= corr[i][0];
                        self.pos[a][1] -= corr[i][1];
                    }
                }
            }
            for range in &self.moving_springs {
                for i in range.clone() {
                    let b = s.b[i] as usize;
                    if !self.fixed[b] {
                        self.pos[b][0] += corr[i][0];
                        self.pos[b][1] += corr[i][1];
                    }
                }
            }
        }
        for object in &self.objects {
            if object.is_static {
                continue;
            }
            for v in object.voxels.clone() {
                if self.voxels[v].kind != Voxel::Rigid {
                    continue;
                }
                for side in [TOP, RIGHT, BOTTOM, LEFT] {
                    let i = self.voxels[v].edges[side] as usize;
                    let (a, b) = (s.a[i] as usize, s.b[i] as usize);
                    let dx = self.pos[a][0] - self.pos[b][0];
                    let dy = self.pos[a][1] - self.pos[b][1];
                    let d = (dx * dx + dy * dy).sqrt();
                    let stress = d / s.base_length[i];
                    let bound = if stress >= 1.03 {
                        1.03
                    } else if stress <= 0.97 {
                        0.97
                    } else {
                        continue;
                    };
                    let scale = (d - s.base_length[i] * bound) / (2.0 * d);
                    let c = [dx * scale, dy * scale];
                    self.pos[a][0] -= 0.5 * c[0];
                    self.pos[a][1] -= 0.5 * c[1];
                    self.pos[b][0] += 0.5 * c[0];
                    self.pos[b][1] += 0.5 * c[1];
                }
            }
        }
    }

    fn update_true_velocity(&mut self) {
        for range in &self.moving_points {
            for p in range.clone() {
                let prev = self.scratch.prev_pos[p];
                self.vel_true[p] = [
                    (self.pos[p][0] - prev[0]) / DT,
                    (self.pos[p][1] - prev[1]) / DT,
                ];
            }
        }
    }

    /// Box of every voxel of the moving objects from its four current points; then the trees and
    /// the overlapping loose pairs that the next contact pass and the instability test read.
    fn refresh_voxel_boxes(&mut self) {
        for object in &mut self.objects {
            if object.is_static {
                continue;
            }
            for v in object.voxels.clone() {
                self.voxel_box[v] = voxel_box(&self.pos, &self.voxels[v]);
            }
            object.bvh.refit(&self.voxel_box);
            object.overlapping_loose.clear();
            object.overlapping_far = 0;
            for &(x, y, far) in &object.loose_pairs {
                if self.voxel_box[x as usize].overlaps(&self.voxel_box[y as usize]) {
                    object.overlapping_loose.push((x, y));
                    object.overlapping_far += far as usize;
                }
            }
        }
    }

    /// EvoGym's instability test: a robot whose surface voxels overlap, more than one cell apart, in
    /// more ordered pairs than it has surface voxels.
    fn robot_self_collides(&self) -> bool {
        self.objects
            .iter()
            .any(|o| o.is_robot && 2 * o.overlapping_far > o.surface.len())
    }
}

/// Edge vectors a − b and lengths of a run of springs: the gather is scalar, the lengths are a
/// contiguous loop the compiler vectorises (sqrt is exact in SIMD too).
#[inline]
fn measure_edges(
    pos: &[[f64; 2]],
    a: &[u32],
    b: &[u32],
    dx: &mut [f64],
    dy: &mut [f64],
    len: &mut [f64],
) {
    for (((&a, &b), dx), dy) in a.iter().zip(b).zip(dx.iter_mut()).zip(dy.iter_mut()) {
        let (pa, pb) = (pos[a as usize], pos[b as usize]);
        *dx = pa[0] - pb[0];
        *dy = pa[1] - pb[1];
    }
    for ((l, &x), &y) in len.iter_mut().zip(dx.iter()).zip(dy.iter()) {
        *l = (x * x + y * y).sqrt();
    }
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
            + sc.force.capacity()
            + sc.stage_pos.capacity()
            + sc.stage_vel.capacity()
            + sc.sum_pos.capacity()
            + sc.sum_vel.capacity()
            + sc.prev_pos.capacity();
        let springs = self.springs.a.capacity() * (2 * 4 + 4 * 8)
            + (4 * sc.dx.capacity()) * 8
            + sc.correction.capacity() * f2;
        let objects: usize = self
            .objects
            .iter()
            .map(|o| {
                o.surface.capacity() * 4
                    + (o.sharing_pairs.capacity() + o.overlapping_loose.capacity()) * 8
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
