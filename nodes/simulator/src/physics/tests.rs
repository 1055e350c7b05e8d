//! Physics checks of their own, beside the EvoGym reference comparison in the integration tests.

use super::*;
use crate::body::Body;

fn free_voxel_sim(code: i64, height: i64) -> Sim {
    let body = Body::from_rows(&[vec![code]]).unwrap();
    Sim::new(&[ObjectSpec {
        name: "package",
        body: &body,
        position: [0, height],
        is_robot: false,
    }])
}

#[test]
fn free_fall_matches_the_analytic_solution_with_drag() {
    let mut sim = free_voxel_sim(2, 100);
    let y0 = crate::measure::centre_of_mass(sim.object_positions(0))[1];
    let steps = 20;
    for _ in 0..steps {
        assert!(!sim.step());
    }
    let t = steps as f64 * SUBSTEPS as f64 * DT;
    let drop = y0 - crate::measure::centre_of_mass(sim.object_positions(0))[1];
    // Unit mass, gravity g, drag c·v: y(t) = y0 − (g/c)(t − (1 − e^(−ct))/c).
    let (g, c) = (GRAVITY, DRAG);
    let with_drag = g / c * (t - (1.0 - (-c * t).exp()) / c);
    assert!(
        (drop - with_drag).abs() < 1e-9 * with_drag,
        "drop {drop} vs {with_drag}"
    );
    let half_g_t2 = 0.5 * g * t * t;
    assert!(
        (drop - half_g_t2).abs() < 1e-2 * half_g_t2,
        "drop {drop} vs ½gt² {half_g_t2}"
    );
    // The spec's measurement: vy = −0.32995 after one step of a falling package.
    let mut sim = free_voxel_sim(2, 100);
    sim.step();
    let vy = crate::measure::centre_of_mass(sim.object_velocities(0))[1];
    assert!((vy - -0.32995).abs() < 5e-5, "vy after one step {vy}");
}

#[test]
fn an_undeformed_free_voxel_keeps_its_shape_while_falling() {
    let mut sim = free_voxel_sim(1, 50);
    for _ in 0..10 {
        sim.step();
    }
    let p = sim.voxel_corner_points(0, 0, 0).unwrap();
    let side = sim.point_distance(p[TL], p[TR]);
    assert!((side - 0.1).abs() < 1e-12, "side {side}");
}

#[test]
fn memory_does_not_grow_with_steps() {
    let mut env = crate::make("Pusher-v0", "carry_bot").unwrap();
    let before = env.sim().memory_bytes();
    let action = vec![1.3; crate::Environment::action_dim(&env)];
    for _ in 0..2000 {
        if crate::Environment::step(&mut env, &action)
            .unwrap()
            .truncated
        {
            crate::Environment::reset(&mut env, None);
        }
    }
    let after = env.sim().memory_bytes();
    // Contact-pair buffers may grow to their working size; nothing is kept per step.
    assert!(after < before + before / 4, "{before} -> {after} bytes");
    assert!(after < 1 << 20, "{after} bytes");
}

/// Collapses every robot point onto one spot, so all its surface voxels' boxes overlap.
pub(crate) fn collapse_robot(sim: &mut Sim) {
    let robot = sim.objects.iter().position(|o| o.is_robot).unwrap();
    let points = sim.objects[robot].points.clone();
    let centre = sim.pos[points.start];
    for p in points {
        sim.pos[p] = [
            centre[0] + 1e-4 * (p % 3) as f64,
            centre[1] + 1e-4 * (p % 5) as f64,
        ];
    }
    sim.refresh_voxel_boxes();
}

#[test]
fn overlapping_far_voxels_make_the_robot_unstable() {
    let env = crate::make("Pusher-v0", "carry_bot").unwrap();
    let mut sim = env.sim().clone();
    assert!(
        !sim.robot_self_collides(),
        "the initial body does not self-collide"
    );
    collapse_robot(&mut sim);
    assert!(sim.robot_self_collides());
    assert!(sim.step(), "the step reports instability");
}

/// EvoGym's narrow phase of one ordered voxel pair as the spec words it: each corner of `va`
/// (TL, TR, BR, BL) that is not a corner of `vb` and passes the sign test on `vb`'s quad.
fn reference_narrow_phase(sim: &mut Sim, va: usize, vb: usize, weight: f64) {
    for corner in [TL, TR, BR, BL] {
        let (a, b) = (sim.voxels[va], sim.voxels[vb]);
        let p = a.points[corner];
        if b.points.contains(&p) {
            continue;
        }
        let quad = [TL, TR, BR, BL].map(|k| sim.pos[b.points[k] as usize]);
        if contact::inside_quad(&quad, sim.pos[p as usize]) {
            // `outside = true` makes it skip the sign test already done here.
            sim.corner_contact(va, vb, corner, true, weight);
        }
    }
}

#[test]
fn self_contact_corner_checks_match_the_pairwise_narrow_phase_bit_for_bit() {
    let env = crate::make("Pusher-v0", "carry_bot").unwrap();
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut fired = 0;
    // Amplitude 0: the initial lattice, where corners lie exactly on neighbours' diagonals.
    for (trial, amplitude) in [0.0, 0.02, 0.1, 0.2, 0.3]
        .iter()
        .cycle()
        .take(60)
        .enumerate()
    {
        let mut sim = env.sim().clone();
        for object in 0..sim.objects.len() {
            if sim.objects[object].is_static {
                continue;
            }
            for p in sim.objects[object].points.clone() {
                for axis in 0..2 {
                    let mut x = sim.pos[p][axis] + amplitude * uniform();
                    if trial % 2 == 1 {
                        // On a coarse grid, points land exactly on other voxels' edges, corners and
                        // diagonals: the boundary cases of every inclusive test.
                        x = (x / 0.05).round() * 0.05;
                    }
                    sim.pos[p][axis] = x;
                }
                sim.vel_true[p] = [uniform(), uniform()];
            }
        }
        sim.refresh_voxel_boxes();
        for object in 0..sim.objects.len() {
            let checks = sim.objects[object].sharing_checks.clone();
            sim.scratch.contact.fill([0.0, 0.0]);
            sim.apply_sharing_checks(&checks, 2.0);
            let fast = sim.scratch.contact.clone();

            sim.scratch.contact.fill([0.0, 0.0]);
            let surface = sim.objects[object].surface.clone();
            for (i, &x) in surface.iter().enumerate() {
                for &y in &surface[i + 1..] {
                    let (px, py) = (sim.voxels[x as usize].points, sim.voxels[y as usize].points);
                    if px.iter().any(|p| py.contains(p)) {
                        reference_narrow_phase(&mut sim, x as usize, y as usize, 2.0);
                        reference_narrow_phase(&mut sim, y as usize, x as usize, 2.0);
                    }
                }
            }
            let reference = &sim.scratch.contact;
            fired += reference
                .iter()
                .filter(|f| f[0] != 0.0 || f[1] != 0.0)
                .count();
            for (p, (f, r)) in fast.iter().zip(reference).enumerate() {
                assert_eq!(
                    f.map(f64::to_bits),
                    r.map(f64::to_bits),
                    "trial {trial}, object {object}, point {p}: {f:?} vs {r:?}"
                );
            }
        }
    }
    assert!(
        fired > 100,
        "the deformations make self-contacts fire ({fired})"
    );
}

#[cfg(target_arch = "x86_64")]
#[test]
fn simd_spring_terms_match_the_scalar_ones_bit_for_bit() {
    use kernels::{
        spring_terms_avx, spring_terms_scalar, spring_terms_sse2, RestLengths, SpringRun,
    };
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    let mut uniform = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let avx = std::arch::is_x86_feature_detected!("avx");
    for n in [0usize, 1, 2, 3, 4, 5, 7, 64, 117] {
        let points = 40;
        // Coarse coordinates make some edges degenerate (zero length) and some exactly equal.
        let pos: Vec<[f64; 2]> = (0..points)
            .map(|_| [(uniform() * 8.0).round() * 0.05, uniform() * 0.5])
            .collect();
        let ends = |uniform: &mut dyn FnMut() -> f64| -> Vec<u32> {
            (0..n).map(|_| (uniform() * points as f64) as u32).collect()
        };
        let (a, b) = (ends(&mut uniform), ends(&mut uniform));
        let stiffness: Vec<f64> = (0..n).map(|_| 1e7 * (1.0 + uniform())).collect();
        let goal: Vec<f64> = (0..n).map(|_| 0.05 + 0.1 * uniform()).collect();
        let run = SpringRun {
            a: &a,
            b: &b,
            max_end: points as u32 - 1,
            stiffness: &stiffness,
        };
        let bits = |v: &[[f64; 2]]| v.iter().map(|f| f.map(f64::to_bits)).collect::<Vec<_>>();
        let mut outputs = Vec::new();
        // 0: scalar, 1: SSE2, 2: AVX (where the CPU has it).
        for simd in [0, 1, 2] {
            if simd == 2 && !avx {
                continue;
            }
            let (mut plus, mut minus) = (vec![[0.0; 2]; n], vec![[0.0; 2]; n]);
            let mut rest = vec![0.0; n];
            let relax = RestLengths::Relax {
                goal: &goal,
                rest: &mut rest,
            };
            match simd {
                0 => spring_terms_scalar(&pos, &run, relax, &mut plus, &mut minus, 0),
                1 => unsafe { spring_terms_sse2(&pos, &run, relax, &mut plus, &mut minus) },
                _ => unsafe { spring_terms_avx(&pos, &run, relax, &mut plus, &mut minus) },
            }
            let relaxed = (bits(&plus), bits(&minus));
            let given = RestLengths::Given(&goal);
            match simd {
                0 => spring_terms_scalar(&pos, &run, given, &mut plus, &mut minus, 0),
                1 => unsafe { spring_terms_sse2(&pos, &run, given, &mut plus, &mut minus) },
                _ => unsafe { spring_terms_avx(&pos, &run, given, &mut plus, &mut minus) },
            }
            let rest_bits: Vec<u64> = rest.iter().map(|r| r.to_bits()).collect();
            outputs.push((relaxed, (bits(&plus), bits(&minus)), rest_bits));
        }
        for (version, output) in outputs.iter().enumerate().skip(1) {
            assert_eq!(outputs[0], *output, "{n} springs, SIMD version {version}");
        }
    }
}

/// The edge-length projection's all-edge pass as the spec words it: every moving edge measured,
/// its correction (zero when in bounds) applied to every a-end, then to every b-end.
fn reference_jacobi_projection(sim: &mut Sim) {
    let s = &sim.springs;
    let mut corrections = vec![[0.0; 2]; s.a.len()];
    for range in &sim.moving_springs {
        for i in range.clone() {
            let (a, b) = (s.a[i] as usize, s.b[i] as usize);
            let (dx, dy) = (sim.pos[a][0] - sim.pos[b][0], sim.pos[a][1] - sim.pos[b][1]);
            let d = (dx * dx + dy * dy).sqrt();
            let stress = d / s.base_length[i];
            let bound = if stress > 1.25 {
                1.25
            } else if stress < 0.75 {
                0.75
            } else {
                continue;
            };
            let scale = (d - s.base_length[i] * bound) / (2.0 * d);
            corrections[i] = [dx * scale * 0.8, dy * scale * 0.8];
        }
    }
    for range in &sim.moving_springs {
        for i in range.clone() {
            let a = s.a[i] as usize;
            if !sim.fixed[a] {
                sim.pos[a][0] -= corrections[i][0];
                sim.pos[a][1] -= corrections[i][1];
            }
        }
    }
    for range in &sim.moving_springs {
        for i in range.clone() {
            let b = s.b[i] as usize;
            if !sim.fixed[b] {
                sim.pos[b][0] += corrections[i][0];
                sim.pos[b][1] += corrections[i][1];
            }
        }
    }
}

#[test]
fn edge_projection_matches_the_all_edge_pass_bit_for_bit() {
    let mut rng = 0x5851_F42D_4C95_7F2Du64;
    let mut uniform = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut moved = 0;
    for task in ["Pusher-v0", "Lifter-v0"] {
        let env = crate::make(task, "carry_bot").unwrap();
        for trial in 0..40 {
            let mut sim = env.sim().clone();
            for range in sim.moving_points.clone() {
                for p in range {
                    for axis in 0..2 {
                        let mut x = sim.pos[p][axis] + 0.04 * uniform();
                        if trial % 2 == 1 {
                            // A 0.025 grid makes many lengths land exactly on 0.75 or 1.25 of 0.1.
                            x = (x / 0.025).round() * 0.025;
                        }
                        sim.pos[p][axis] = x;
                    }
                }
            }
            let before = sim.pos.clone();
            let mut expected = sim.clone();
            reference_jacobi_projection(&mut expected);
            // Then only the rigid pass: with these bounds no edge is near one, so the all-edge
            // pass of `project_lengths` does nothing.
            expected
                .springs
                .surely_in_bounds
                .fill([f64::NEG_INFINITY, f64::INFINITY]);
            expected.project_lengths();
            sim.project_lengths();
            moved += sim.pos.iter().zip(&before).filter(|(a, b)| a != b).count();
            for (p, (x, r)) in sim.pos.iter().zip(&expected.pos).enumerate() {
                assert_eq!(
                    x.map(f64::to_bits),
                    r.map(f64::to_bits),
                    "{task}, trial {trial}, point {p}"
                );
            }
        }
    }
    assert!(
        moved > 1000,
        "the deformations are projected ({moved} points moved)"
    );
}
