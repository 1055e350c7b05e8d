//! Turning voxel bodies into points, springs, surface voxels and actuators, in EvoGym's numbering.

use super::contact::{Bvh, ColumnIndex, CornerCheck, CornerChecks};
use super::{Aabb, DrivenSide, ObjectRec, Scratch, Sim, Springs, VoxelRec};
use super::{BL, BOTTOM, BR, LEFT, RIGHT, TL, TOP, TR};
use crate::body::{Body, Voxel};

/// Cell size: one voxel is 0.1 simulator length units.
pub const CELL: f64 = 0.1;

const RIGID_SIDE: f64 = 3e8 / 3.5;
const SOFT_SIDE: f64 = 3e8 / 6.0;
const ACTUATOR_SIDE: f64 = 3e8 / 5.0;

fn diagonal_stiffness(kind: Voxel) -> f64 {
    match kind {
        Voxel::Soft => SOFT_SIDE / 4.0,
        Voxel::HAct | Voxel::VAct => ACTUATOR_SIDE / 2.0,
        _ => RIGID_SIDE / 2.0,
    }
}

/// One object to place in a simulation.
#[derive(Debug, Clone, Copy)]
pub struct ObjectSpec<'a> {
    pub name: &'a str,
    pub body: &'a Body,
    /// Voxel coordinates of the bottom-left cell of the body's bounding box, y up.
    pub position: [i64; 2],
    pub is_robot: bool,
}

impl Sim {
    /// Builds a simulation. Objects load robots first (in the given order), then the others sorted
    /// by name, as EvoGym does; point, spring and voxel numbering follow that order.
    pub fn new(specs: &[ObjectSpec]) -> Sim {
        let mut order: Vec<&ObjectSpec> = specs.iter().filter(|s| s.is_robot).collect();
        let mut others: Vec<&ObjectSpec> = specs.iter().filter(|s| !s.is_robot).collect();
        others.sort_by(|a, b| a.name.cmp(b.name));
        order.extend(others);

        let mut sim = Sim {
            pos: Vec::new(),
            vel: Vec::new(),
            vel_true: Vec::new(),
            fixed: Vec::new(),
            springs: Springs::default(),
            voxels: Vec::new(),
            objects: Vec::new(),
            actuator_counts: Vec::new(),
            driven_sides: Vec::new(),
            moving_points: Vec::new(),
            moving_springs: Vec::new(),
            voxel_box: Vec::new(),
            incident_start: Vec::new(),
            incident: Vec::new(),
            scratch: Scratch::default(),
        };
        for spec in order {
            sim.add_object(spec);
        }
        let n = sim.pos.len();
        sim.vel = vec![[0.0; 2]; n];
        sim.vel_true = vec![[0.0; 2]; n];
        let m = sim.springs.a.len();
        sim.springs.rest_length = sim.springs.base_length.clone();
        sim.springs.surely_in_bounds = sim
            .springs
            .base_length
            .iter()
            .map(|&b| {
                let (lo, hi) = (0.75 * b, 1.25 * b);
                [lo * lo * (1.0 + 1e-9), hi * hi * (1.0 - 1e-9)]
            })
            .collect();
        sim.springs.max_end = sim
            .springs
            .a
            .iter()
            .chain(&sim.springs.b)
            .copied()
            .max()
            .unwrap_or(0);
        sim.scratch = Scratch {
            contact: vec![[0.0; 2]; n],
            spring_terms: vec![[0.0; 2]; 2 * m],
            stage_pos: vec![[0.0; 2]; n],
            rk4: vec![Default::default(); n],
            prev_pos: vec![[0.0; 2]; n],
            near_bounds: Vec::with_capacity(m),
            corrections: Vec::with_capacity(m),
            stack: Vec::with_capacity(64),
            pairs: Vec::with_capacity(64),
        };
        sim.voxel_box = sim
            .voxels
            .iter()
            .map(|v| super::voxel_box(&sim.pos, v))
            .collect();
        for object in &mut sim.objects {
            object.bvh.refit(&sim.voxel_box);
            if !object.is_static {
                sim.moving_points.push(object.points.clone());
                sim.moving_springs.push(object.springs.clone());
            }
        }
        sim.index_incident_springs();
        sim
    }

    /// Lists each point's spring terms in the order EvoGym sums them: every a-end subtraction (in
    /// spring order) before any b-end addition (in spring order). Static objects' springs exert
    /// nothing that is integrated and are left out.
    fn index_incident_springs(&mut self) {
        let n = self.pos.len();
        let moving: Vec<usize> = self.moving_springs.iter().flat_map(|r| r.clone()).collect();
        let mut count = vec![0u32; n + 1];
        for &i in &moving {
            count[self.springs.a[i] as usize + 1] += 1;
            count[self.springs.b[i] as usize + 1] += 1;
        }
        for p in 0..n {
            count[p + 1] += count[p];
        }
        let mut cursor = count.clone();
        let mut incident = vec![0u32; 2 * moving.len()];
        // The a-end pass fills every point's first slots, then the b-end pass the rest.
        let m = self.springs.a.len();
        for (end, offset) in [(&self.springs.a, m), (&self.springs.b, 0)] {
            for &i in &moving {
                let p = end[i] as usize;
                incident[cursor[p] as usize] = (offset + i) as u32;
                cursor[p] += 1;
            }
        }
        self.incident_start = count;
        self.incident = incident;
    }

    // One pass on purpose (~240 lines): points, voxels and springs are numbered in the order
    // EvoGym numbers them, which the reference tests compare bit for bit; split, that order
    // would be spread over several functions.
    fn add_object(&mut self, spec: &ObjectSpec) {
        let body = spec.body;
        let (w, h) = (body.width(), body.height());
        let [x0, y0] = spec.position;
        let point_start = self.pos.len();
        let voxel_start = self.voxels.len();
        let spring_start = self.springs.a.len();

        // Points: scan rows from the top, corners TL, TR, BL, BR, reusing a connected neighbour's.
        // Coordinates are formed as EvoGym forms them (G1): products first, y down from the top edge.
        let top_edge = x_or_y(y0) + (h as f64) * CELL;
        let mut corner_of: Vec<Option<[u32; 4]>> = vec![None; w * h];
        let filled = |r: usize, c: usize| body.at(r, c) != Voxel::Empty;
        for r in 0..h {
            for c in 0..w {
                if !filled(r, c) {
                    continue;
                }
                let up = r > 0 && body.connected_down(r - 1, c);
                let left = c > 0 && body.connected_right(r, c - 1);
                let right = c + 1 < w && body.connected_right(r, c);
                let corners = |rr: usize, cc: usize| {
                    corner_of[rr * w + cc].expect("neighbour scanned earlier")
                };
                let mut shared: [Option<u32>; 4] = [None; 4];
                // TL: top's BL, then left's TR, then the top-left diagonal's BR.
                if up {
                    shared[TL] = Some(corners(r - 1, c)[BL]);
                }
                if left {
                    shared[TL] = Some(corners(r, c - 1)[TR]);
                }
                if r > 0 && c > 0 && filled(r - 1, c - 1) {
                    let via_top = up && body.connected_right(r - 1, c - 1);
                    let via_left = left && body.connected_down(r - 1, c - 1);
                    if via_top || via_left {
                        shared[TL] = Some(corners(r - 1, c - 1)[BR]);
                    }
                }
                // TR: top's BR, then the top-right diagonal's BL.
                if up {
                    shared[TR] = Some(corners(r - 1, c)[BR]);
                }
                if r > 0 && c + 1 < w && filled(r - 1, c + 1) {
                    let via_top = up && body.connected_right(r - 1, c);
                    let via_right = right && body.connected_down(r - 1, c + 1);
                    if via_top || via_right {
                        shared[TR] = Some(corners(r - 1, c + 1)[BL]);
                    }
                }
                // BL: left's BR. BR is always new: nothing right of or below it exists yet.
                if left {
                    shared[BL] = Some(corners(r, c - 1)[BR]);
                }
                let fixed = body.at(r, c) == Voxel::Fixed;
                let mut points = [0u32; 4];
                for (k, (cc, rr)) in [(c, r), (c + 1, r), (c, r + 1), (c + 1, r + 1)]
                    .into_iter()
                    .enumerate()
                {
                    points[k] = match shared[k] {
                        Some(p) => p,
                        None => {
                            let x = x_or_y(x0) + (cc as f64) * CELL;
                            let y = top_edge - (rr as f64) * CELL;
                            self.pos.push([x, y]);
                            self.fixed.push(false);
                            (self.pos.len() - 1) as u32
                        }
                    };
                    if fixed {
                        self.fixed[points[k] as usize] = true;
                    }
                }
                corner_of[r * w + c] = Some(points);
                self.voxels.push(VoxelRec {
                    kind: body.at(r, c),
                    row: r,
                    col: c,
                    points,
                    edges: [u32::MAX; 4],
                    surface_side: [
                        !up,
                        !right,
                        !(r + 1 < h && body.connected_down(r, c)),
                        !left,
                    ],
                });
            }
        }
        let voxel_end = self.voxels.len();
        let voxel_at = |r: usize, c: usize, voxels: &[VoxelRec]| {
            voxels[voxel_start..voxel_end]
                .iter()
                .position(|v| v.row == r && v.col == c)
                .map(|i| i + voxel_start)
        };

        // Sides, one scan: top unless shared with the voxel above, bottom, left unless shared with the
        // left voxel, right. Surface bottom and left sides are reversed so (−dy, dx) points outward.
        for v in voxel_start..voxel_end {
            let VoxelRec {
                row: r,
                col: c,
                points: p,
                surface_side,
                ..
            } = self.voxels[v];
            let mut edges = [u32::MAX; 4];
            if surface_side[TOP] {
                edges[TOP] = self.push_spring(p[TL], p[TR], RIGID_SIDE, CELL);
            } else {
                let above = voxel_at(r - 1, c, &self.voxels).expect("connected voxel above");
                edges[TOP] = self.voxels[above].edges[BOTTOM];
            }
            edges[BOTTOM] = if surface_side[BOTTOM] {
                self.push_spring(p[BR], p[BL], RIGID_SIDE, CELL)
            } else {
                self.push_spring(p[BL], p[BR], RIGID_SIDE, CELL)
            };
            if surface_side[LEFT] {
                edges[LEFT] = self.push_spring(p[BL], p[TL], RIGID_SIDE, CELL);
            } else {
                let left = voxel_at(r, c - 1, &self.voxels).expect("connected voxel on the left");
                edges[LEFT] = self.voxels[left].edges[RIGHT];
            }
            edges[RIGHT] = self.push_spring(p[TR], p[BR], RIGID_SIDE, CELL);
            self.voxels[v].edges = edges;
        }
        // Sides start rigid; soft and actuator voxels overwrite theirs in scan order (last one wins).
        for v in voxel_start..voxel_end {
            let kind = self.voxels[v].kind;
            let k = match kind {
                Voxel::Soft => SOFT_SIDE,
                Voxel::HAct | Voxel::VAct => ACTUATOR_SIDE,
                _ => continue,
            };
            for &e in &self.voxels[v].edges {
                self.springs.stiffness[e as usize] = k;
            }
        }
        // Diagonals, a second scan: TR–BL, then TL–BR.
        for v in voxel_start..voxel_end {
            let VoxelRec {
                kind, points: p, ..
            } = self.voxels[v];
            let k = diagonal_stiffness(kind);
            self.push_spring(p[TR], p[BL], k, CELL * std::f64::consts::SQRT_2);
            self.push_spring(p[TL], p[BR], k, CELL * std::f64::consts::SQRT_2);
        }

        // Actuators in flat row-major order of the body, which is the voxel scan order.
        let object_index = self.objects.len();
        let mut actuators = 0u32;
        let mut driven: Vec<DrivenSide> = Vec::new();
        if spec.is_robot {
            for v in voxel_start..voxel_end {
                let sides = match self.voxels[v].kind {
                    Voxel::HAct => [TOP, BOTTOM],
                    Voxel::VAct => [LEFT, RIGHT],
                    _ => continue,
                };
                let action_index = actuators;
                actuators += 1;
                for side in sides {
                    let spring = self.voxels[v].edges[side];
                    match driven.iter_mut().find(|d| d.spring == spring) {
                        Some(d) => d.actuators.push(action_index),
                        None => driven.push(DrivenSide {
                            spring,
                            actuators: vec![action_index],
                        }),
                    }
                }
            }
        }
        self.actuator_counts.push(actuators as usize);
        self.driven_sides.push(driven);

        let surface: Vec<u32> = (voxel_start..voxel_end)
            .filter(|&v| self.voxels[v].surface_side.iter().any(|&s| s))
            .map(|v| v as u32)
            .collect();
        let mut sharing_checks = Vec::new();
        let mut loose_pairs = Vec::new();
        let moves = (point_start..self.pos.len()).any(|p| !self.fixed[p]);
        for (i, &x) in surface.iter().enumerate().filter(|_| moves) {
            for &y in &surface[i + 1..] {
                let (vx, vy) = (&self.voxels[x as usize], &self.voxels[y as usize]);
                if vx.points.iter().any(|p| vy.points.contains(p)) {
                    // Both directions, each over the corners in the narrow phase's order.
                    for (va, vb, a, b) in [(x, y, vx, vy), (y, x, vy, vx)] {
                        for corner in [TL, TR, BR, BL] {
                            if b.points.contains(&a.points[corner]) {
                                continue;
                            }
                            sharing_checks.push(CornerCheck {
                                voxels: [va, vb],
                                corner: corner as u8,
                                point: a.points[corner],
                                diagonal: [b.points[TL], b.points[BR]],
                            });
                        }
                    }
                } else {
                    let dr = (vx.row as f64 - vy.row as f64).abs();
                    let dc = (vx.col as f64 - vy.col as f64).abs();
                    loose_pairs.push((x, y, !(dc < 1.001 && dr < 1.001)));
                }
            }
        }
        let boxes: Vec<Aabb> = self
            .voxels
            .iter()
            .map(|v| super::voxel_box(&self.pos, v))
            .collect();
        let bvh = Bvh::build(&surface, &boxes);
        let points = point_start..self.pos.len();
        let is_static = points.clone().all(|p| self.fixed[p]);
        let columns = is_static.then(|| ColumnIndex::build(&surface, &boxes));
        self.objects.push(ObjectRec {
            name: spec.name.to_string(),
            is_robot: spec.is_robot,
            is_static,
            points,
            springs: spring_start..self.springs.a.len(),
            voxels: voxel_start..voxel_end,
            surface,
            bvh,
            sharing_checks: CornerChecks::new(sharing_checks),
            loose_pairs,
            overlapping_loose: Vec::new(),
            overlapping_far: 0,
            columns,
        });
        debug_assert_eq!(object_index + 1, self.objects.len());
    }

    fn push_spring(&mut self, a: u32, b: u32, stiffness: f64, length: f64) -> u32 {
        let s = &mut self.springs;
        s.a.push(a);
        s.b.push(b);
        s.stiffness.push(stiffness);
        s.base_length.push(length);
        s.goal_length.push(length);
        (s.a.len() - 1) as u32
    }
}

/// A voxel coordinate in simulator units, as the product EvoGym forms.
fn x_or_y(v: i64) -> f64 {
    (v as f64) * CELL
}
