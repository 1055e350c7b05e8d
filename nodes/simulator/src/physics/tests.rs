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
