//! What EvoGym's Python side measures from point arrays, with its rounding (spec §4.9 G7, G8).

/// Plain mean of the points, summed left to right in point order.
pub fn centre_of_mass(points: &[[f64; 2]]) -> [f64; 2] {
    let n = points.len() as f64;
    let (mut sx, mut sy) = (0.0, 0.0);
    for p in points {
        sx += p[0];
        sy += p[1];
    }
    [sx / n, sy / n]
}

/// Points minus their centre of mass as EvoGym's observation forms them: in voxel units (divided
/// by 0.1), centred, then scaled back by 0.1. Returns the x block and the y block.
pub fn relative_positions(points: &[[f64; 2]]) -> (Vec<f64>, Vec<f64>) {
    let n = points.len() as f64;
    let (mut sx, mut sy) = (0.0, 0.0);
    for p in points {
        sx += p[0] / 0.1;
        sy += p[1] / 0.1;
    }
    let (cx, cy) = (sx / n, sy / n);
    let xs = points.iter().map(|p| (p[0] / 0.1 - cx) * 0.1).collect();
    let ys = points.iter().map(|p| (p[1] / 0.1 - cy) * 0.1).collect();
    (xs, ys)
}

/// EvoGym's value of π in the orientation formula.
#[allow(clippy::approx_constant)] // EvoGym truncates π; matching it matters more than precision
const PI_EVOGYM: f64 = 3.1415926;

/// Rotation of a body since `start`: the mean angle between COM-centred point vectors, weighted by
/// each point's initial distance from the COM, mirrored to 2π − angle when the summed cross product
/// says the turn is clockwise. Reads a small rounding residue, not 0, for an unchanged shape.
pub fn orientation(start: &[[f64; 2]], now: &[[f64; 2]]) -> f64 {
    let c_old = centre_of_mass(start);
    let c_new = centre_of_mass(now);
    let (mut weighted, mut weights, mut cross) = (0.0, 0.0, 0.0);
    for (o, p) in start.iter().zip(now) {
        let old = [o[0] - c_old[0], o[1] - c_old[1]];
        let new = [p[0] - c_new[0], p[1] - c_new[1]];
        let m_old = (old[0] * old[0] + old[1] * old[1]).sqrt();
        let m_new = (new[0] * new[0] + new[1] * new[1]).sqrt();
        let u_old = [old[0] / m_old, old[1] / m_old];
        let u_new = [new[0] / m_new, new[1] / m_new];
        let mut dot = u_new[0] * u_old[0] + u_new[1] * u_old[1];
        if m_new * m_old < 1e-7 {
            dot = 0.99999;
        }
        if dot > 1.0 {
            dot = 0.99999;
        } else if dot < -1.0 {
            dot = -0.99999;
        }
        weighted += dot.acos() * m_old;
        weights += m_old;
        if m_new * m_old >= 1e-7 {
            cross += u_new[0] * u_old[1] - u_new[1] * u_old[0];
        }
    }
    let angle = weighted / weights;
    if cross > 0.0 {
        2.0 * PI_EVOGYM - angle
    } else {
        angle
    }
}
