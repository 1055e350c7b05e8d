//! The substep's hot loops over springs and points, written so the compiler vectorises the
//! arithmetic. Every loop does exactly the floating-point operations, in exactly the order, of the
//! plain per-spring and per-point formulas (no fused multiply-add, no reassociation): results are
//! bit-identical to them.
//!
//! The gathers index point and term arrays with indices fixed when the simulation is built; they
//! check those bounds once per call instead of once per element.

/// Edge vectors a − b and lengths of a run of springs. The gather is scalar, the lengths a
/// contiguous loop the compiler vectorises (sqrt is exact in SIMD too).
#[inline]
pub(super) fn measure_edges(
    pos: &[[f64; 2]],
    a: &[u32],
    b: &[u32],
    max_index: u32,
    dx: &mut [f64],
    dy: &mut [f64],
    len: &mut [f64],
) {
    assert!(
        (max_index as usize) < pos.len(),
        "spring ends within the points"
    );
    let n = a.len();
    let (b, dx, dy, len) = (&b[..n], &mut dx[..n], &mut dy[..n], &mut len[..n]);
    for i in 0..n {
        debug_assert!(a[i] <= max_index && b[i] <= max_index);
        // SAFETY: every spring end is at most `max_index` (set when the springs were built and
        // never changed since), which is below `pos.len()` as asserted above.
        let (pa, pb) = unsafe {
            (
                *pos.get_unchecked(a[i] as usize),
                *pos.get_unchecked(b[i] as usize),
            )
        };
        dx[i] = pa[0] - pb[0];
        dy[i] = pa[1] - pb[1];
    }
    for i in 0..n {
        len[i] = (dx[i] * dx[i] + dy[i] * dy[i]).sqrt();
    }
}

/// Hooke forces of a run of springs, f = (a − b)·k·(d − L)/d, stored as f (`plus`, what the b-end
/// receives) and −f (`minus`, what the a-end receives).
#[inline]
pub(super) fn spring_forces(
    dx: &[f64],
    dy: &[f64],
    len: &[f64],
    stiffness: &[f64],
    rest: &[f64],
    plus: &mut [[f64; 2]],
    minus: &mut [[f64; 2]],
) {
    let n = dx.len();
    let (dy, len, stiffness, rest) = (&dy[..n], &len[..n], &stiffness[..n], &rest[..n]);
    let (plus, minus) = (&mut plus[..n], &mut minus[..n]);
    for i in 0..n {
        let scale = stiffness[i] * (len[i] - rest[i]) / len[i];
        let f = [dx[i] * scale, dy[i] * scale];
        plus[i] = f;
        minus[i] = [-f[0], -f[1]];
    }
}

/// Sequential sum of a point's spring terms, from 0 (adding −f is subtracting f, bit for bit).
#[inline]
pub(super) fn sum_terms(incident: &[u32], terms: &[[f64; 2]]) -> [f64; 2] {
    let mut f = [0.0, 0.0];
    for &t in incident {
        debug_assert!((t as usize) < terms.len());
        // SAFETY: incident lists are built with indices below 2 × the number of springs, which is
        // the length of `terms`; the caller asserts that length.
        let g = unsafe { *terms.get_unchecked(t as usize) };
        f[0] += g[0];
        f[1] += g[1];
    }
    f
}
