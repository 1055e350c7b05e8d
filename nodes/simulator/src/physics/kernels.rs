//! The substep's hot loops over springs and points. Every loop does exactly the floating-point
//! operations, in exactly the order, of the plain per-spring and per-point formulas (no fused
//! multiply-add, no reassociation): results are bit-identical to them. The spring terms of the RK4
//! stages, the largest cost, take four springs per AVX register where the CPU has AVX (detected at
//! run time: no `target-cpu`), else two per SSE2 register (part of the x86-64 baseline); elsewhere
//! they run the scalar version. A test holds each SIMD version bit-identical to the scalar one:
//! IEEE add, sub, mul, div and sqrt round each lane exactly as the scalar operation does.
//!
//! The gathers index point and term arrays with indices fixed when the simulation is built; they
//! check those bounds once per call instead of once per element.

/// Pushes onto `near` (as `first` + index) the springs of a run whose squared length is not
/// strictly inside their `surely_in_bounds` pair: the only ones that can be out of the bounds.
#[inline]
pub(super) fn edges_near_bounds(
    pos: &[[f64; 2]],
    a: &[u32],
    b: &[u32],
    max_end: u32,
    surely_in_bounds: &[[f64; 2]],
    first: u32,
    near: &mut Vec<u32>,
) {
    assert!(
        (max_end as usize) < pos.len(),
        "spring ends within the points"
    );
    let n = a.len();
    let (b, bounds) = (&b[..n], &surely_in_bounds[..n]);
    for i in 0..n {
        debug_assert!(a[i] <= max_end && b[i] <= max_end);
        // SAFETY: every spring end is at most `max_end` (set when the springs were built and
        // never changed since), which is below `pos.len()` as asserted above.
        let (pa, pb) = unsafe {
            (
                *pos.get_unchecked(a[i] as usize),
                *pos.get_unchecked(b[i] as usize),
            )
        };
        let (dx, dy) = (pa[0] - pb[0], pa[1] - pb[1]);
        let squared = dx * dx + dy * dy;
        // Written so a NaN length counts as near (and gets the exact test).
        if !(squared > bounds[i][0] && squared < bounds[i][1]) {
            near.push(first + i as u32);
        }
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

/// The springs' inputs to one RK4 stage's spring terms (see [`spring_terms`]).
pub(super) struct SpringRun<'a> {
    pub(super) a: &'a [u32],
    pub(super) b: &'a [u32],
    /// The largest point index among `a` and `b`.
    pub(super) max_end: u32,
    pub(super) stiffness: &'a [f64],
}

/// How a stage's rest lengths come about.
pub(super) enum RestLengths<'a> {
    /// Already set for this substep.
    Given(&'a [f64]),
    /// The substep's first stage: each rest length first relaxes from the measured length toward
    /// the goal, L = d + 0.006·(goal − d), and is stored.
    Relax {
        goal: &'a [f64],
        rest: &'a mut [f64],
    },
}

/// Hooke forces of a run of springs at positions `pos`, f = (a − b)·k·(d − L)/d with d = |a − b|,
/// stored as f in `plus` (what the b-end receives) and −f in `minus` (what the a-end receives).
pub(super) fn spring_terms(
    pos: &[[f64; 2]],
    springs: &SpringRun,
    rest: RestLengths,
    plus: &mut [[f64; 2]],
    minus: &mut [[f64; 2]],
) {
    #[cfg(target_arch = "x86_64")]
    {
        // std caches the detection: after the first call this is one relaxed atomic load.
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, detected just above.
            unsafe { spring_terms_avx(pos, springs, rest, plus, minus) }
        } else {
            // SAFETY: SSE2 is part of the x86-64 baseline: every x86-64 CPU has it.
            unsafe { spring_terms_sse2(pos, springs, rest, plus, minus) }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    spring_terms_scalar(pos, springs, rest, plus, minus, 0)
}

/// [`spring_terms`] one spring at a time from spring `first` on: the reference, the odd spring
/// at the end of the SIMD version, and the version for CPUs other than x86-64.
pub(super) fn spring_terms_scalar(
    pos: &[[f64; 2]],
    springs: &SpringRun,
    mut rest: RestLengths,
    plus: &mut [[f64; 2]],
    minus: &mut [[f64; 2]],
    first: usize,
) {
    let n = springs.a.len();
    assert!(
        (springs.max_end as usize) < pos.len(),
        "spring ends within the points"
    );
    let (a, b, k) = (springs.a, &springs.b[..n], &springs.stiffness[..n]);
    let (plus, minus) = (&mut plus[..n], &mut minus[..n]);
    for i in first..n {
        debug_assert!(a[i] <= springs.max_end && b[i] <= springs.max_end);
        // SAFETY: spring ends are at most `max_end` (set when the springs were built, never
        // changed since), which is below `pos.len()` as asserted above.
        let (pa, pb) = unsafe {
            (
                *pos.get_unchecked(a[i] as usize),
                *pos.get_unchecked(b[i] as usize),
            )
        };
        let (dx, dy) = (pa[0] - pb[0], pa[1] - pb[1]);
        let len = (dx * dx + dy * dy).sqrt();
        let rest_length = match &mut rest {
            RestLengths::Given(rest) => rest[i],
            RestLengths::Relax { goal, rest } => {
                rest[i] = len + super::RELAXATION * (goal[i] - len);
                rest[i]
            }
        };
        let scale = k[i] * (len - rest_length) / len;
        let f = [dx * scale, dy * scale];
        plus[i] = f;
        minus[i] = [-f[0], -f[1]];
    }
}

/// What the SIMD versions of [`spring_terms`] check once so their unchecked reads and writes stay
/// in bounds: every spring end below `pos.len()` and every per-spring slice at least as long as
/// the run. Returns the run's length.
#[cfg(target_arch = "x86_64")]
fn assert_run_fits(
    pos: &[[f64; 2]],
    springs: &SpringRun,
    rest: &RestLengths,
    plus: &[[f64; 2]],
    minus: &[[f64; 2]],
) -> usize {
    let n = springs.a.len();
    assert!(
        (springs.max_end as usize) < pos.len(),
        "spring ends within the points"
    );
    assert!(
        springs.b.len() >= n && springs.stiffness.len() >= n,
        "one b-end and one stiffness per spring"
    );
    assert!(plus.len() >= n && minus.len() >= n, "one term per spring");
    match rest {
        RestLengths::Given(rest) => assert!(rest.len() >= n),
        RestLengths::Relax { goal, rest } => assert!(goal.len() >= n && rest.len() >= n),
    }
    n
}

/// [`spring_terms`] two springs per SSE2 register. Each lane does the scalar version's operations
/// in its order (IEEE arithmetic, no fused multiply-add), so the terms are the same bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse2")]
pub(super) fn spring_terms_sse2(
    pos: &[[f64; 2]],
    springs: &SpringRun,
    mut rest: RestLengths,
    plus: &mut [[f64; 2]],
    minus: &mut [[f64; 2]],
) {
    use std::arch::x86_64::*;
    let n = assert_run_fits(pos, springs, &rest, plus, minus);
    let (a, b, k) = (springs.a, springs.b, springs.stiffness);
    let relaxation = _mm_set1_pd(super::RELAXATION);
    let sign = _mm_set1_pd(-0.0);
    let pairs = n / 2;
    for j in 0..pairs {
        let i = 2 * j;
        // SAFETY: i + 1 < n, and every slice read or written here has at least n elements
        // (`assert_run_fits`); spring ends are below `pos.len()` as in the scalar version.
        unsafe {
            let point = |p: u32| _mm_loadu_pd(pos.get_unchecked(p as usize).as_ptr());
            let d0 = _mm_sub_pd(point(*a.get_unchecked(i)), point(*b.get_unchecked(i)));
            let d1 = _mm_sub_pd(
                point(*a.get_unchecked(i + 1)),
                point(*b.get_unchecked(i + 1)),
            );
            let dx = _mm_unpacklo_pd(d0, d1);
            let dy = _mm_unpackhi_pd(d0, d1);
            let len = _mm_sqrt_pd(_mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy)));
            let rest_length = match &mut rest {
                RestLengths::Given(rest) => _mm_loadu_pd(rest.as_ptr().add(i)),
                RestLengths::Relax { goal, rest } => {
                    let goal = _mm_loadu_pd(goal.as_ptr().add(i));
                    let relaxed = _mm_add_pd(len, _mm_mul_pd(relaxation, _mm_sub_pd(goal, len)));
                    _mm_storeu_pd(rest.as_mut_ptr().add(i), relaxed);
                    relaxed
                }
            };
            let stiffness = _mm_loadu_pd(k.as_ptr().add(i));
            let scale = _mm_div_pd(_mm_mul_pd(stiffness, _mm_sub_pd(len, rest_length)), len);
            let fx = _mm_mul_pd(dx, scale);
            let fy = _mm_mul_pd(dy, scale);
            let (f0, f1) = (_mm_unpacklo_pd(fx, fy), _mm_unpackhi_pd(fx, fy));
            _mm_storeu_pd(plus.as_mut_ptr().add(i).cast(), f0);
            _mm_storeu_pd(plus.as_mut_ptr().add(i + 1).cast(), f1);
            _mm_storeu_pd(minus.as_mut_ptr().add(i).cast(), _mm_xor_pd(f0, sign));
            _mm_storeu_pd(minus.as_mut_ptr().add(i + 1).cast(), _mm_xor_pd(f1, sign));
        }
    }
    spring_terms_scalar(pos, springs, rest, plus, minus, 2 * pairs);
}

/// [`spring_terms`] four springs per AVX register, lane for lane the scalar version's operations
/// in its order (no fused multiply-add: AVX has none, and FMA is not enabled here).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
pub(super) fn spring_terms_avx(
    pos: &[[f64; 2]],
    springs: &SpringRun,
    mut rest: RestLengths,
    plus: &mut [[f64; 2]],
    minus: &mut [[f64; 2]],
) {
    use std::arch::x86_64::*;
    let n = assert_run_fits(pos, springs, &rest, plus, minus);
    let (a, b, k) = (springs.a, springs.b, springs.stiffness);
    let relaxation = _mm256_set1_pd(super::RELAXATION);
    let sign = _mm256_set1_pd(-0.0);
    let quads = n / 4;
    for j in 0..quads {
        let i = 4 * j;
        // SAFETY: i + 3 < n, and every slice read or written here has at least n elements
        // (`assert_run_fits`); spring ends are below `pos.len()` as in the scalar version.
        unsafe {
            let point = |p: u32| _mm_loadu_pd(pos.get_unchecked(p as usize).as_ptr());
            let edge =
                |s: usize| _mm_sub_pd(point(*a.get_unchecked(s)), point(*b.get_unchecked(s)));
            // (x, y) of springs i, i+2 and of i+1, i+3; unpacking gives x and y of all four.
            let even = _mm256_set_m128d(edge(i + 2), edge(i));
            let odd = _mm256_set_m128d(edge(i + 3), edge(i + 1));
            let dx = _mm256_unpacklo_pd(even, odd);
            let dy = _mm256_unpackhi_pd(even, odd);
            let len = _mm256_sqrt_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)));
            let rest_length = match &mut rest {
                RestLengths::Given(rest) => _mm256_loadu_pd(rest.as_ptr().add(i)),
                RestLengths::Relax { goal, rest } => {
                    let goal = _mm256_loadu_pd(goal.as_ptr().add(i));
                    let relaxed =
                        _mm256_add_pd(len, _mm256_mul_pd(relaxation, _mm256_sub_pd(goal, len)));
                    _mm256_storeu_pd(rest.as_mut_ptr().add(i), relaxed);
                    relaxed
                }
            };
            let stiffness = _mm256_loadu_pd(k.as_ptr().add(i));
            let scale = _mm256_div_pd(
                _mm256_mul_pd(stiffness, _mm256_sub_pd(len, rest_length)),
                len,
            );
            let fx = _mm256_mul_pd(dx, scale);
            let fy = _mm256_mul_pd(dy, scale);
            // (f_i, f_i+2) and (f_i+1, f_i+3) as (x, y) pairs, then in spring order.
            let (lo, hi) = (_mm256_unpacklo_pd(fx, fy), _mm256_unpackhi_pd(fx, fy));
            let first = _mm256_permute2f128_pd::<0x20>(lo, hi);
            let second = _mm256_permute2f128_pd::<0x31>(lo, hi);
            _mm256_storeu_pd(plus.as_mut_ptr().add(i).cast(), first);
            _mm256_storeu_pd(plus.as_mut_ptr().add(i + 2).cast(), second);
            _mm256_storeu_pd(minus.as_mut_ptr().add(i).cast(), _mm256_xor_pd(first, sign));
            _mm256_storeu_pd(
                minus.as_mut_ptr().add(i + 2).cast(),
                _mm256_xor_pd(second, sign),
            );
        }
    }
    spring_terms_scalar(pos, springs, rest, plus, minus, 4 * quads);
}
