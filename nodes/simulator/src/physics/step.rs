//! One environment step, substep by substep: the contact pass (contact.rs), rest-length
//! relaxation, RK4, the edge-length projection, the true velocity, the voxel boxes and the
//! instability test, in that order.

use std::ops::Range;

use super::{
    kernels, voxel_box, Rk4Point, Sim, BOTTOM, DRAG, DT, GRAVITY, GROUND_STIFFNESS, LEFT, RIGHT,
    SUBSTEPS, TOP,
};
use crate::body::Voxel;

impl Sim {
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

    /// The phases stay separate functions (`inline(never)`): inlined into one, the compiler's
    /// register allocation made the substep measurably slower (callgrind: 3 % more instructions).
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
    #[inline(never)]
    /// Also the spring terms of the first RK4 stage, which are measured at the same positions.
    fn relax_rest_lengths(&mut self) {
        let s = &mut self.springs;
        let (plus, minus) = self.scratch.spring_terms.split_at_mut(s.a.len());
        for range in &self.moving_springs {
            let r = range.clone();
            let run = kernels::SpringRun {
                a: &s.a[r.clone()],
                b: &s.b[r.clone()],
                max_end: s.max_end,
                stiffness: &s.stiffness[r.clone()],
            };
            let rest = kernels::RestLengths::Relax {
                goal: &s.goal_length[r.clone()],
                rest: &mut s.rest_length[r.clone()],
            };
            kernels::spring_terms(&self.pos, &run, rest, &mut plus[r.clone()], &mut minus[r]);
        }
    }

    /// The spring terms of an RK4 stage at positions `pos` (rest lengths set for the substep),
    /// stored signed for the per-point sums: `spring_terms[i]` = f (on b), `[m + i]` = −f (on a).
    fn spring_terms(&mut self, pos: &[[f64; 2]]) {
        let s = &self.springs;
        let (plus, minus) = self.scratch.spring_terms.split_at_mut(s.a.len());
        for range in &self.moving_springs {
            let r = range.clone();
            let run = kernels::SpringRun {
                a: &s.a[r.clone()],
                b: &s.b[r.clone()],
                max_end: s.max_end,
                stiffness: &s.stiffness[r.clone()],
            };
            let rest = kernels::RestLengths::Given(&s.rest_length[r.clone()]);
            kernels::spring_terms(pos, &run, rest, &mut plus[r.clone()], &mut minus[r]);
        }
    }

    /// Classic RK4 on (position, velocity); the increments of fixed points are zeroed. A point's
    /// force at a stage is, in this order: its springs' terms (EvoGym subtracts every spring's force
    /// from its a-end in spring order, then adds it to its b-end: `incident` lists the terms so),
    /// drag, gravity, the substep's contact force, and the implicit ground plane at y = 0.
    #[inline(never)]
    fn integrate_rk4(&mut self) {
        let mut stage_pos = std::mem::take(&mut self.scratch.stage_pos);
        let mut rk4 = std::mem::take(&mut self.scratch.rk4);
        let mut prev_pos = std::mem::take(&mut self.scratch.prev_pos);
        let mut pos = std::mem::take(&mut self.pos);
        let mut vel = std::mem::take(&mut self.vel);

        // Stage 1 at the substep's start: the relaxation computed its spring terms.
        for range in &self.moving_points {
            let r = range.clone();
            let forces = self.stage_forces(r.clone());
            let (x0, v0) = (&pos[r.clone()], &vel[r.clone()]);
            let (xs, stage) = (&mut stage_pos[r.clone()], &mut rk4[r]);
            for i in 0..x0.len() {
                let f = forces.at(i, x0[i], v0[i]);
                let kx = [DT * v0[i][0], DT * v0[i][1]];
                let kv = [DT * f[0], DT * f[1]];
                xs[i] = [x0[i][0] + kx[0] / 2.0, x0[i][1] + kx[1] / 2.0];
                stage[i] = Rk4Point {
                    vel: [v0[i][0] + kv[0] / 2.0, v0[i][1] + kv[1] / 2.0],
                    sum_x: kx,
                    sum_v: kv,
                };
            }
        }
        // Stages 2 and 3 at the midpoint, stage 4 at the end.
        for (weight, step_to_next) in [(2.0, 0.5), (2.0, 1.0)] {
            self.spring_terms(&stage_pos);
            for range in &self.moving_points {
                let r = range.clone();
                let forces = self.stage_forces(r.clone());
                let (x0, v0) = (&pos[r.clone()], &vel[r.clone()]);
                let (xs, stage) = (&mut stage_pos[r.clone()], &mut rk4[r]);
                for i in 0..x0.len() {
                    let st = &mut stage[i];
                    let f = forces.at(i, xs[i], st.vel);
                    let kx = [DT * st.vel[0], DT * st.vel[1]];
                    let kv = [DT * f[0], DT * f[1]];
                    st.sum_x = [st.sum_x[0] + weight * kx[0], st.sum_x[1] + weight * kx[1]];
                    st.sum_v = [st.sum_v[0] + weight * kv[0], st.sum_v[1] + weight * kv[1]];
                    xs[i] = [
                        x0[i][0] + kx[0] * step_to_next,
                        x0[i][1] + kx[1] * step_to_next,
                    ];
                    st.vel = [
                        v0[i][0] + kv[0] * step_to_next,
                        v0[i][1] + kv[1] * step_to_next,
                    ];
                }
            }
        }
        self.spring_terms(&stage_pos);
        for range in &self.moving_points {
            let r = range.clone();
            let forces = self.stage_forces(r.clone());
            let (x0, v0) = (&mut pos[r.clone()], &mut vel[r.clone()]);
            let (xs, stage) = (&stage_pos[r.clone()], &rk4[r.clone()]);
            let (prev, fixed) = (&mut prev_pos[r.clone()], &self.fixed[r]);
            for i in 0..x0.len() {
                prev[i] = x0[i];
                if fixed[i] {
                    continue;
                }
                let st = &stage[i];
                let f = forces.at(i, xs[i], st.vel);
                let kx = [DT * st.vel[0], DT * st.vel[1]];
                let kv = [DT * f[0], DT * f[1]];
                // Whole pairs, so each line can go in one SIMD register (the same operations).
                x0[i] = [
                    x0[i][0] + (st.sum_x[0] + kx[0]) / 6.0,
                    x0[i][1] + (st.sum_x[1] + kx[1]) / 6.0,
                ];
                v0[i] = [
                    v0[i][0] + (st.sum_v[0] + kv[0]) / 6.0,
                    v0[i][1] + (st.sum_v[1] + kv[1]) / 6.0,
                ];
            }
        }
        self.pos = pos;
        self.vel = vel;
        self.scratch.stage_pos = stage_pos;
        self.scratch.rk4 = rk4;
        self.scratch.prev_pos = prev_pos;
    }

    /// What the points of `range` need for their forces at this stage.
    fn stage_forces(&self, range: Range<usize>) -> StageForces<'_> {
        let m = self.springs.a.len();
        assert_eq!(self.scratch.spring_terms.len(), 2 * m);
        assert!(range.end < self.incident_start.len());
        StageForces {
            incident_start: &self.incident_start[range.start..range.end + 1],
            incident: &self.incident,
            terms: &self.scratch.spring_terms,
            contact: &self.scratch.contact[range],
        }
    }

    /// Keeps every edge within [0.75, 1.25] of its base length (Jacobi, 0.8 of the excess, fixed ends
    /// stay), then rigid voxels' sides within ±3 % (one Gauss–Seidel pass).
    #[inline(never)]
    pub(super) fn project_lengths(&mut self) {
        let s = &self.springs;
        let sc = &mut self.scratch;
        // Only edges near or past a bound get the exact test; the others are in bounds for sure.
        sc.near_bounds.clear();
        for range in &self.moving_springs {
            let r = range.clone();
            kernels::edges_near_bounds(
                &self.pos,
                &s.a[r.clone()],
                &s.b[r.clone()],
                s.max_end,
                &s.surely_in_bounds[r.clone()],
                r.start as u32,
                &mut sc.near_bounds,
            );
        }
        // The corrections of the edges out of bounds, in spring order: every other edge's is zero,
        // and adding a zero leaves a position unchanged (positions are never −0.0, the one value
        // that adding +0.0 would change: no operation on them can produce it).
        sc.corrections.clear();
        for &i in &sc.near_bounds {
            let i = i as usize;
            let (a, b) = (s.a[i] as usize, s.b[i] as usize);
            let (dx, dy) = (
                self.pos[a][0] - self.pos[b][0],
                self.pos[a][1] - self.pos[b][1],
            );
            let d = (dx * dx + dy * dy).sqrt();
            let base = s.base_length[i];
            let stress = d / base;
            let bound = if stress > 1.25 {
                1.25
            } else if stress < 0.75 {
                0.75
            } else {
                continue;
            };
            let scale = (d - base * bound) / (2.0 * d);
            sc.corrections
                .push((i as u32, [dx * scale * 0.8, dy * scale * 0.8]));
        }
        // Jacobi: every a-end in spring order, then every b-end; fixed ends stay.
        for &(i, c) in &sc.corrections {
            let a = s.a[i as usize] as usize;
            if !self.fixed[a] {
                self.pos[a][0] -= c[0];
                self.pos[a][1] -= c[1];
            }
        }
        for &(i, c) in &sc.corrections {
            let b = s.b[i as usize] as usize;
            if !self.fixed[b] {
                self.pos[b][0] += c[0];
                self.pos[b][1] += c[1];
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
    #[inline(never)]
    pub(super) fn refresh_voxel_boxes(&mut self) {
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
    pub(super) fn robot_self_collides(&self) -> bool {
        self.objects
            .iter()
            .any(|o| o.is_robot && 2 * o.overlapping_far > o.surface.len())
    }
}

/// One moving object's inputs to its points' forces at an RK4 stage.
struct StageForces<'a> {
    /// The object's slice of `Sim::incident_start` (one entry more than points).
    incident_start: &'a [u32],
    incident: &'a [u32],
    terms: &'a [[f64; 2]],
    contact: &'a [[f64; 2]],
}

impl StageForces<'_> {
    /// Force on the object's point `local` at position `x`, velocity `v`: springs, drag, gravity,
    /// the substep's contact force and the implicit ground plane at y = 0, in that order.
    #[inline]
    fn at(&self, local: usize, x: [f64; 2], v: [f64; 2]) -> [f64; 2] {
        debug_assert!(local + 1 < self.incident_start.len());
        // SAFETY: `local` is below the object's point count, one less than the length of its
        // `incident_start` slice (asserted when it was made); the lists' bounds are set at build
        // and lie within `incident`.
        let terms = unsafe {
            let start = *self.incident_start.get_unchecked(local) as usize;
            let end = *self.incident_start.get_unchecked(local + 1) as usize;
            self.incident.get_unchecked(start..end)
        };
        let springs = kernels::sum_terms(terms, self.terms);
        let c = self.contact[local];
        // Written per component the same way so both go in one SIMD register; adding −0.0 leaves
        // every value unchanged (it is the exact additive identity).
        let drag = [springs[0] + -DRAG * v[0], springs[1] + -DRAG * v[1]];
        let gravity = [drag[0] + -0.0, drag[1] + -GRAVITY];
        let mut f = [gravity[0] + c[0], gravity[1] + c[1]];
        let y = x[1];
        if y < 0.0 {
            let normal = GROUND_STIFFNESS * -y;
            f[1] += normal;
            f[0] += -2.0 * normal * (0.2 * normal * v[0]).tanh();
        }
        f
    }
}
