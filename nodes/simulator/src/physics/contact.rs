//! Object–object contact: an AABB tree over each object's surface voxels (broad phase) and EvoGym's
//! point-in-quad penalty contact (narrow phase), computed once per substep.
//!
//! The tree's shape only changes the order in which contact forces are summed (rounding level), never
//! which contacts fire: every overlapping leaf pair is visited once between two objects, and every
//! ordered pair within one object, as in EvoGym.

use super::{Aabb, Sim};
use super::{BL, BOTTOM, BR, LEFT, RIGHT, TL, TOP, TR};

const NORMAL_STIFFNESS: f64 = 2.1e6;
/// Contact depth offset: a touching point already feels 2.1e6 × 0.005 = 10 500.
const DEPTH_OFFSET: f64 = 0.005;
const POINT_DAMPING: f64 = 140.0;
const FRICTION_DAMPING: f64 = 1200.0;
const FRICTION_COEFF: f64 = 0.2;
/// Edges closer to parallel than this (raw cross product of the edge vectors) never intersect.
const PARALLEL_CUT: f64 = 1e-4;
/// Points farther than this outside a voxel's box cannot pass the sign test through rounding.
const BOX_MARGIN: f64 = 1e-9;

/// An object's corner checks, with the largest point and voxel index among them.
#[derive(Debug, Clone, Default)]
pub(super) struct CornerChecks {
    list: Vec<CornerCheck>,
    max_point: u32,
    max_voxel: u32,
}

impl CornerChecks {
    pub(super) fn new(list: Vec<CornerCheck>) -> CornerChecks {
        let max_point = list
            .iter()
            .flat_map(|c| [c.point, c.diagonal[0], c.diagonal[1]])
            .max()
            .unwrap_or(0);
        let max_voxel = list.iter().flat_map(|c| c.voxels).max().unwrap_or(0);
        CornerChecks {
            list,
            max_point,
            max_voxel,
        }
    }

    pub(super) fn list(&self) -> &[CornerCheck] {
        &self.list
    }
}

/// One corner of voxel `voxels[0]` tested against voxel `voxels[1]`'s quad: the narrow phase of two
/// surface voxels of one object that share points, which always meet, tests only the corners the
/// other does not have. Point indices are resolved when the simulation is built.
#[derive(Debug, Clone, Copy)]
pub(super) struct CornerCheck {
    pub(super) voxels: [u32; 2],
    pub(super) corner: u8,
    /// The corner's point.
    pub(super) point: u32,
    /// The other voxel's TL and BR points.
    pub(super) diagonal: [u32; 2],
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bbox: Aabb,
    /// Children node indices (both `u32::MAX` for a leaf).
    children: [u32; 2],
    /// Global voxel index of a leaf.
    voxel: u32,
}

/// Bounding-volume tree over one object's surface voxels. Children are stored after their parent,
/// so a reverse pass refits leaves before the nodes above them.
#[derive(Debug, Clone, Default)]
pub(super) struct Bvh {
    nodes: Vec<Node>,
}

impl Bvh {
    /// Top-down median split along the longer side of the voxel centres' extent.
    pub(super) fn build(leaves: &[u32], boxes: &[Aabb]) -> Bvh {
        let mut bvh = Bvh {
            nodes: Vec::with_capacity(2 * leaves.len()),
        };
        if !leaves.is_empty() {
            let mut items: Vec<u32> = leaves.to_vec();
            bvh.split(&mut items, boxes);
        }
        bvh
    }

    fn split(&mut self, items: &mut [u32], boxes: &[Aabb]) -> u32 {
        let index = self.nodes.len() as u32;
        self.nodes.push(Node {
            bbox: Aabb::EMPTY,
            children: [u32::MAX; 2],
            voxel: u32::MAX,
        });
        if items.len() == 1 {
            self.nodes[index as usize].voxel = items[0];
            return index;
        }
        let centre = |v: u32, axis: usize| {
            let b = &boxes[v as usize];
            b.min[axis] + b.max[axis]
        };
        let extent = |axis: usize| {
            let (lo, hi) = items
                .iter()
                .map(|&v| centre(v, axis))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
                    (lo.min(c), hi.max(c))
                });
            hi - lo
        };
        let axis = if extent(0) >= extent(1) { 0 } else { 1 };
        items.sort_by(|&a, &b| centre(a, axis).total_cmp(&centre(b, axis)).then(a.cmp(&b)));
        let mid = items.len() / 2;
        let (left, right) = items.split_at_mut(mid);
        let l = self.split(left, boxes);
        let r = self.split(right, boxes);
        self.nodes[index as usize].children = [l, r];
        index
    }

    pub(super) fn refit(&mut self, boxes: &[Aabb]) {
        for i in (0..self.nodes.len()).rev() {
            let node = self.nodes[i];
            self.nodes[i].bbox = if node.children[0] == u32::MAX {
                boxes[node.voxel as usize]
            } else {
                self.nodes[node.children[0] as usize]
                    .bbox
                    .union(&self.nodes[node.children[1] as usize].bbox)
            };
        }
    }

    fn is_leaf(&self, node: u32) -> bool {
        self.nodes[node as usize].children[0] == u32::MAX
    }
}

impl Sim {
    /// Contact forces of this substep into `scratch.contact`, from the current positions and
    /// `vel_true`. Object pairs go i ≤ j in load order, each object with itself included. Which voxel
    /// pairs are found is exactly EvoGym's; only the order of summing their forces differs.
    #[inline(never)]
    pub(super) fn compute_contacts(&mut self) {
        for range in &self.moving_points {
            for p in range.clone() {
                self.scratch.contact[p] = [0.0, 0.0];
            }
        }
        let mut pairs = std::mem::take(&mut self.scratch.pairs);
        let mut stack = std::mem::take(&mut self.scratch.stack);
        for i in 0..self.objects.len() {
            for j in i..self.objects.len() {
                let (a, b) = (&self.objects[i], &self.objects[j]);
                if (a.is_static && b.is_static) || a.surface.is_empty() || b.surface.is_empty() {
                    continue;
                }
                pairs.clear();
                if i == j {
                    // EvoGym walks the tree against itself and meets every pair as (X, Y) and (Y, X):
                    // the same forces twice, applied here once with weight 2.
                    let checks = std::mem::take(&mut self.objects[i].sharing_checks);
                    self.apply_sharing_checks(&checks, 2.0);
                    self.objects[i].sharing_checks = checks;
                    pairs.extend_from_slice(&self.objects[i].overlapping_loose);
                    self.apply_pairs(&pairs, 2.0);
                    continue;
                }
                match (&a.columns, &b.columns) {
                    (None, Some(columns)) => {
                        for &v in &a.surface {
                            columns.query(v, &self.voxel_box, &mut pairs, false);
                        }
                    }
                    (Some(columns), None) => {
                        for &v in &b.surface {
                            columns.query(v, &self.voxel_box, &mut pairs, true);
                        }
                    }
                    _ => traverse(&a.bvh, &b.bvh, &mut stack, &mut pairs),
                }
                self.apply_pairs(&pairs, 1.0);
            }
        }
        self.scratch.stack = stack;
        self.scratch.pairs = pairs;
    }

    fn apply_pairs(&mut self, pairs: &[(u32, u32)], weight: f64) {
        for &(va, vb) in pairs {
            self.narrow_phase(va as usize, vb as usize, weight);
            self.narrow_phase(vb as usize, va as usize, weight);
        }
    }

    /// The narrow phase of an object's point-sharing voxel pairs, as a flat list of corner checks
    /// in the order the pairs would visit them.
    #[inline(never)]
    pub(super) fn apply_sharing_checks(&mut self, checks: &CornerChecks, weight: f64) {
        assert!((checks.max_point as usize) < self.pos.len());
        assert!((checks.max_voxel as usize) < self.voxel_box.len());
        for check in &checks.list {
            // SAFETY: every check's points are at most `max_point` and its voxels at most
            // `max_voxel` (both set with the list, which never changes), within the arrays as
            // asserted above.
            let (pp, diagonal, bbox) = unsafe {
                let point = |p: u32| *self.pos.get_unchecked(p as usize);
                (
                    point(check.point),
                    check.diagonal.map(point),
                    self.voxel_box.get_unchecked(check.voxels[1] as usize),
                )
            };
            let (outside, candidate) = screen_corner(pp, bbox, diagonal);
            if candidate {
                let [va, vb] = check.voxels;
                self.corner_contact(
                    va as usize,
                    vb as usize,
                    check.corner as usize,
                    outside,
                    weight,
                );
            }
        }
    }

    /// Points of voxel `va` inside voxel `vb`'s quad push on `vb`'s nearest crossing surface edge;
    /// corners are visited TL, TR, BR, BL. The voxels share no points.
    fn narrow_phase(&mut self, va: usize, vb: usize, weight: f64) {
        let (points, b) = (self.voxels[va].points, &self.voxels[vb]);
        let diagonal = [
            self.pos[b.points[TL] as usize],
            self.pos[b.points[BR] as usize],
        ];
        let bbox = self.voxel_box[vb];
        for corner in [TL, TR, BR, BL] {
            let pp = self.pos[points[corner] as usize];
            let (outside, candidate) = screen_corner(pp, &bbox, diagonal);
            if candidate {
                self.corner_contact(va, vb, corner, outside, weight);
            }
        }
    }

    /// The exact test of one corner of `va` that screening left (`outside`: it is outside `vb`'s
    /// box, so inside only through the diagonal quirk), and its contact force if it has one.
    #[inline(never)]
    pub(super) fn corner_contact(
        &mut self,
        va: usize,
        vb: usize,
        corner: usize,
        outside: bool,
        weight: f64,
    ) {
        let (a, b) = (&self.voxels[va], &self.voxels[vb]);
        let p = a.points[corner];
        let pp = self.pos[p as usize];
        let quad = b.points.map(|q| self.pos[q as usize]);
        let inside = outside || inside_quad(&[quad[TL], quad[TR], quad[BR], quad[BL]], pp);
        if !inside {
            return;
        }
        let (e1, e2) = match corner {
            TL => (a.edges[TOP], a.edges[LEFT]),
            TR => (a.edges[TOP], a.edges[RIGHT]),
            BL => (a.edges[BOTTOM], a.edges[LEFT]),
            _ => (a.edges[BOTTOM], a.edges[RIGHT]),
        };
        let mut best: Option<(u32, f64)> = None;
        for side in [TOP, RIGHT, BOTTOM, LEFT] {
            if !b.surface_side[side] {
                continue;
            }
            let e = b.edges[side];
            if self.edges_intersect(e1, e) || self.edges_intersect(e2, e) {
                let delta = self.distance_to_edge_line(pp, e);
                if best.is_none_or(|(_, d)| delta < d) {
                    best = Some((e, delta));
                }
            }
        }
        if let Some((edge, delta)) = best {
            self.apply_contact(p as usize, edge as usize, delta, weight);
        }
    }

    fn edge_ends(&self, e: u32) -> ([f64; 2], [f64; 2]) {
        let e = e as usize;
        (
            self.pos[self.springs.a[e] as usize],
            self.pos[self.springs.b[e] as usize],
        )
    }

    /// Inclusive segment test; nearly parallel pairs never intersect.
    fn edges_intersect(&self, e1: u32, e2: u32) -> bool {
        let (a1, b1) = self.edge_ends(e1);
        let (a2, b2) = self.edge_ends(e2);
        let d1 = [b1[0] - a1[0], b1[1] - a1[1]];
        let d2 = [b2[0] - a2[0], b2[1] - a2[1]];
        let det = d2[0] * d1[1] - d1[0] * d2[1];
        if det.abs() < PARALLEL_CUT {
            return false;
        }
        let w = [a2[0] - a1[0], a2[1] - a1[1]];
        let t = (d2[0] * w[1] - d2[1] * w[0]) / det;
        let s = (d1[0] * w[1] - d1[1] * w[0]) / det;
        (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&s)
    }

    /// Distance from `p` to the infinite line through edge `e`.
    fn distance_to_edge_line(&self, p: [f64; 2], e: u32) -> f64 {
        let (a, b) = self.edge_ends(e);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if len < 1e-6 {
            return 1000.0;
        }
        (d[0] * (p[1] - a[1]) - d[1] * (p[0] - a[0])).abs() / len
    }

    /// Penalty force on `p` along the edge's outward normal with its reaction halved on the edge's
    /// ends, normal damping on each from its own absolute velocity, and near-viscous friction on `p`.
    fn apply_contact(&mut self, p: usize, edge: usize, delta: f64, weight: f64) {
        let (ea, eb) = (self.springs.a[edge] as usize, self.springs.b[edge] as usize);
        let (a, b) = (self.pos[ea], self.pos[eb]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let tangent = [d[0] / len, d[1] / len];
        let normal = [-tangent[1], tangent[0]];
        let magnitude = NORMAL_STIFFNESS * (DEPTH_OFFSET + delta);
        let f_n = [
            weight * magnitude * normal[0],
            weight * magnitude * normal[1],
        ];

        let damping = |v: [f64; 2], c: f64| {
            let along = normal[0] * v[0] + normal[1] * v[1];
            [
                -weight * c * along * normal[0],
                -weight * c * along * normal[1],
            ]
        };
        let damp_p = damping(self.vel_true[p], POINT_DAMPING);
        let damp_a = damping(self.vel_true[ea], POINT_DAMPING);
        let damp_b = damping(self.vel_true[eb], POINT_DAMPING);
        let contact = &mut self.scratch.contact;
        contact[p][0] += f_n[0] + damp_p[0];
        contact[p][1] += f_n[1] + damp_p[1];
        for (e, damp) in [(ea, damp_a), (eb, damp_b)] {
            contact[e][0] -= f_n[0] / 2.0 - damp[0] / 2.0;
            contact[e][1] -= f_n[1] / 2.0 - damp[1] / 2.0;
        }

        let v = self.vel_true[p];
        let along = tangent[0] * v[0] + tangent[1] * v[1];
        let v_t = [along * tangent[0], along * tangent[1]];
        let speed = (v_t[0] * v_t[0] + v_t[1] * v_t[1]).sqrt();
        if speed > 0.0 {
            let cap = FRICTION_COEFF * magnitude.abs();
            let f = FRICTION_DAMPING * cap * (speed / cap).tanh();
            let f_f = [-weight * f * v_t[0] / speed, -weight * f * v_t[1] / speed];
            contact[p][0] += f_f[0];
            contact[p][1] += f_f[1];
            for e in [ea, eb] {
                contact[e][0] -= f_f[0] / 2.0;
                contact[e][1] -= f_f[1] / 2.0;
            }
        }
    }
}

#[inline]
fn cross(u: [f64; 2], v: [f64; 2]) -> f64 {
    u[0] * v[1] - u[1] * v[0]
}

/// EvoGym's sign test on the two triangles TL,TR,BR and TL,BR,BL (inclusive, no epsilon). `quad` is
/// TL, TR, BR, BL.
#[inline]
pub(super) fn inside_quad(quad: &[[f64; 2]; 4], p: [f64; 2]) -> bool {
    let rel = |q: [f64; 2]| [q[0] - p[0], q[1] - p[1]];
    let (tl, tr, br, bl) = (rel(quad[0]), rel(quad[1]), rel(quad[2]), rel(quad[3]));
    let a = cross(tl, tr);
    let b = cross(tr, br);
    let c = cross(br, tl);
    let d = cross(tl, bl);
    let e = cross(bl, br);
    (c * a >= 0.0 && c * b >= 0.0) || (c * d >= 0.0 && c * e >= 0.0)
}

/// Screens a corner against another voxel's box and TL–BR diagonal: whether it is outside the box
/// (with a margin that covers rounding), and whether it needs the exact test. Far outside the box
/// only the c = 0 quirk of the sign test can say "inside", so that alone is exact there.
#[inline]
fn screen_corner(p: [f64; 2], bbox: &Aabb, diagonal: [[f64; 2]; 2]) -> (bool, bool) {
    // Non-short-circuit operators: no branches.
    let outside = (p[0] < bbox.min[0] - BOX_MARGIN)
        | (p[0] > bbox.max[0] + BOX_MARGIN)
        | (p[1] < bbox.min[1] - BOX_MARGIN)
        | (p[1] > bbox.max[1] + BOX_MARGIN);
    (
        outside,
        !outside | on_diagonal_line(diagonal[0], diagonal[1], p),
    )
}

/// The sign test's quirk: a point exactly on the infinite TL–BR line passes whatever the other signs.
#[inline]
fn on_diagonal_line(tl: [f64; 2], br: [f64; 2], p: [f64; 2]) -> bool {
    let tl = [tl[0] - p[0], tl[1] - p[1]];
    let br = [br[0] - p[0], br[1] - p[1]];
    cross(br, tl) == 0.0
}

/// Every overlapping leaf pair of two trees, each once, into `pairs` as (A's voxel, B's voxel).
fn traverse(a: &Bvh, b: &Bvh, stack: &mut Vec<(u32, u32)>, pairs: &mut Vec<(u32, u32)>) {
    stack.clear();
    stack.push((0, 0));
    while let Some((na, nb)) = stack.pop() {
        let (node_a, node_b) = (&a.nodes[na as usize], &b.nodes[nb as usize]);
        if !node_a.bbox.overlaps(&node_b.bbox) {
            continue;
        }
        let (leaf_a, leaf_b) = (a.is_leaf(na), b.is_leaf(nb));
        if leaf_a && leaf_b {
            pairs.push((node_a.voxel, node_b.voxel));
            continue;
        }
        // Descend the leaf's partner, else the larger box.
        let descend_b = leaf_a || (!leaf_b && node_a.bbox.area() < node_b.bbox.area());
        if descend_b {
            let [l, r] = node_b.children;
            stack.push((na, r));
            stack.push((na, l));
        } else {
            let [l, r] = node_a.children;
            stack.push((r, nb));
            stack.push((l, nb));
        }
    }
}

/// A static object's surface voxels bucketed by grid column: its voxels never move, so finding the
/// ones a box overlaps is a lookup of a few columns and exact box tests.
#[derive(Debug, Clone)]
pub(super) struct ColumnIndex {
    bbox: Aabb,
    x0: f64,
    columns: Vec<Vec<u32>>,
}

impl ColumnIndex {
    pub(super) fn build(surface: &[u32], boxes: &[Aabb]) -> ColumnIndex {
        let bbox = surface
            .iter()
            .fold(Aabb::EMPTY, |acc, &v| acc.union(&boxes[v as usize]));
        let x0 = bbox.min[0];
        let count = (((bbox.max[0] - x0) / CELL_SIZE).round() as usize).max(1) + 1;
        let mut columns = vec![Vec::new(); count];
        for &v in surface {
            let b = &boxes[v as usize];
            let c = (((b.min[0] + b.max[0]) / 2.0 - x0) / CELL_SIZE)
                .floor()
                .clamp(0.0, (count - 1) as f64);
            columns[c as usize].push(v);
        }
        ColumnIndex { bbox, x0, columns }
    }

    /// Pushes (moving voxel, static voxel) pairs whose boxes overlap, or (static, moving) when
    /// `static_first`, matching the object order of the pair.
    fn query(&self, moving: u32, boxes: &[Aabb], pairs: &mut Vec<(u32, u32)>, static_first: bool) {
        let b = &boxes[moving as usize];
        if !self.bbox.overlaps(b) {
            return;
        }
        let last = self.columns.len() as f64 - 1.0;
        let lo = ((b.min[0] - self.x0) / CELL_SIZE).floor() - 1.0;
        let hi = ((b.max[0] - self.x0) / CELL_SIZE).floor() + 1.0;
        for c in (lo.clamp(0.0, last) as usize)..=(hi.clamp(0.0, last) as usize) {
            for &v in &self.columns[c] {
                if boxes[v as usize].overlaps(b) {
                    pairs.push(if static_first {
                        (v, moving)
                    } else {
                        (moving, v)
                    });
                }
            }
        }
    }
}

const CELL_SIZE: f64 = super::build::CELL;

impl Bvh {
    pub(super) fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
    }
}
