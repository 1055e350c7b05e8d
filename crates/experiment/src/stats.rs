//! Statistics of the results tables: mean ± sample std, the interquartile mean with a seeded
//! percentile-bootstrap 95% confidence interval (as the rliable library reports per task), and
//! Welch's t-test with the Student t distribution through the regularised incomplete beta function.

/// Mean and sample standard deviation (n − 1; 0 for one value, and exactly 0 for equal values,
/// whose summed mean can be an ulp off and leave a spurious 1e-17 spread for Welch to divide by).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.iter().all(|&v| v == values[0]) {
        return (values.first().copied().unwrap_or(f64::NAN), 0.0);
    }
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Mean of the middle 50%: drops ⌊n/4⌋ values at each end (scipy's `trim_mean(x, 0.25)`, rliable's IQM).
pub fn iqm(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let cut = sorted.len() / 4;
    let middle = &sorted[cut..sorted.len() - cut];
    middle.iter().sum::<f64>() / middle.len() as f64
}

/// Linear-interpolation quantile of sorted values (NumPy's default).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

pub const BOOTSTRAP_REPS: usize = 10_000;

/// 95% percentile-bootstrap interval of the IQM: seeds resampled with replacement `reps` times.
pub fn iqm_bootstrap_ci(values: &[f64], reps: usize, seed: u64) -> (f64, f64) {
    // The project's seeded generator, so the bootstrap gives the same interval every time.
    let mut rng = softmanip_seeds::Rng::new(seed);
    let mut sample = vec![0.0; values.len()];
    let mut stats: Vec<f64> = (0..reps)
        .map(|_| {
            for s in sample.iter_mut() {
                *s = values[rng.below(values.len())];
            }
            iqm(&sample)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    (quantile(&stats, 0.025), quantile(&stats, 0.975))
}

/// A stable seed from a cell's name (FNV-1a), so each cell's bootstrap is reproducible on its own.
pub fn seed_of(label: &str) -> u64 {
    label.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, nine coefficients; reflection below 0.5).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + G + 0.5;
    let series = C[1..]
        .iter()
        .enumerate()
        .fold(C[0], |acc, (i, c)| acc + c / (x + i as f64 + 1.0));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + series.ln()
}

/// The continued fraction of the incomplete beta function (modified Lentz's method).
fn beta_continued_fraction(x: f64, a: f64, b: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut c = 1.0;
    let mut d = 1.0 - (a + b) * x / (a + 1.0);
    d = 1.0 / if d.abs() < TINY { TINY } else { d };
    let mut h = d;
    for m in 1..=500 {
        let m = m as f64;
        let step = |coef: f64, c: &mut f64, d: &mut f64| {
            *d = 1.0 + coef * *d;
            *d = 1.0 / if d.abs() < TINY { TINY } else { *d };
            *c = 1.0 + coef / *c;
            if c.abs() < TINY {
                *c = TINY;
            }
            *c * *d
        };
        let even = m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m));
        h *= step(even, &mut c, &mut d);
        let odd = -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0));
        let delta = step(odd, &mut c, &mut d);
        h *= delta;
        if (delta - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function I_x(a, b) for a, b > 0 and 0 ≤ x ≤ 1.
pub fn reg_inc_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    // The fraction converges fast for x below the mean; above it, use I_x(a,b) = 1 − I_{1−x}(b,a).
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_continued_fraction(x, a, b) / a
    } else {
        1.0 - front * beta_continued_fraction(1.0 - x, b, a) / b
    }
}

/// P(T ≤ t) for Student's t with `df` degrees of freedom (any real df > 0).
pub fn student_t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * reg_inc_beta(df / (df + t * t), df / 2.0, 0.5);
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// Welch's unequal-variance t-test: (t, Welch–Satterthwaite df, two-sided p). None when either
/// sample has fewer than two values or both have zero variance.
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Option<(f64, f64, f64)> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (ma, sa) = mean_std(a);
    let (mb, sb) = mean_std(b);
    let (va, vb) = (sa * sa / a.len() as f64, sb * sb / b.len() as f64);
    if va + vb == 0.0 {
        return None;
    }
    let t = (ma - mb) / (va + vb).sqrt();
    let df = (va + vb).powi(2) / (va * va / (a.len() - 1) as f64 + vb * vb / (b.len() - 1) as f64);
    let p = (2.0 * student_t_cdf(-t.abs(), df)).min(1.0);
    Some((t, df, p))
}

/// P(F > f) for Fisher's F with (`d1`, `d2`) degrees of freedom.
pub fn f_survival(f: f64, d1: f64, d2: f64) -> f64 {
    if f <= 0.0 {
        return 1.0;
    }
    reg_inc_beta(d2 / (d2 + d1 * f), d2 / 2.0, d1 / 2.0)
}

/// Welch's one-way ANOVA (Welch 1951, no equal-variance assumption): does any group's mean
/// differ? (F, df1, df2, p). None with fewer than two groups, or a group of fewer than two
/// values or of zero variance (its weight n / s² would be infinite).
pub fn welch_anova(groups: &[&[f64]]) -> Option<(f64, f64, f64, f64)> {
    let k = groups.len();
    if k < 2 || groups.iter().any(|g| g.len() < 2) {
        return None;
    }
    let stats: Vec<(f64, f64, f64)> = groups
        .iter()
        .map(|g| {
            let (m, s) = mean_std(g);
            (g.len() as f64, m, g.len() as f64 / (s * s))
        })
        .collect();
    if stats.iter().any(|&(_, _, w)| !w.is_finite()) {
        return None;
    }
    let total_weight: f64 = stats.iter().map(|s| s.2).sum();
    let grand = stats.iter().map(|&(_, m, w)| w * m).sum::<f64>() / total_weight;
    let k = k as f64;
    let between = stats
        .iter()
        .map(|&(_, m, w)| w * (m - grand).powi(2))
        .sum::<f64>()
        / (k - 1.0);
    let spread = stats
        .iter()
        .map(|&(n, _, w)| (1.0 - w / total_weight).powi(2) / (n - 1.0))
        .sum::<f64>();
    let f = between / (1.0 + 2.0 * (k - 2.0) / (k * k - 1.0) * spread);
    let (d1, d2) = (k - 1.0, (k * k - 1.0) / (3.0 * spread));
    Some((f, d1, d2, f_survival(f, d1, d2)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b} (tolerance {tol})");
    }

    #[test]
    fn ln_gamma_matches_factorials_and_half_integers() {
        close(ln_gamma(5.0), 24f64.ln(), 1e-12);
        close(ln_gamma(1.0), 0.0, 1e-13);
        close(ln_gamma(0.5), std::f64::consts::PI.sqrt().ln(), 1e-12);
        // Γ(4.5) = 3.5 · 2.5 · 1.5 · 0.5 · √π
        close(
            ln_gamma(4.5),
            (3.5 * 2.5 * 1.5 * 0.5 * std::f64::consts::PI.sqrt()).ln(),
            1e-12,
        );
        close(
            ln_gamma(20.0),
            (1..20).map(|k| (k as f64).ln()).sum::<f64>(),
            1e-9,
        );
    }

    #[test]
    fn incomplete_beta_matches_closed_forms() {
        for &x in &[0.01, 0.2, 0.5, 0.77, 0.99] {
            close(reg_inc_beta(x, 1.0, 3.5), 1.0 - (1.0 - x).powf(3.5), 1e-12);
            close(reg_inc_beta(x, 2.5, 1.0), x.powf(2.5), 1e-12);
            // I_x(2, 2) = 3x² − 2x³
            close(
                reg_inc_beta(x, 2.0, 2.0),
                3.0 * x * x - 2.0 * x * x * x,
                1e-12,
            );
            close(
                reg_inc_beta(x, 3.0, 7.0) + reg_inc_beta(1.0 - x, 7.0, 3.0),
                1.0,
                1e-12,
            );
        }
        close(reg_inc_beta(0.5, 4.2, 4.2), 0.5, 1e-12);
    }

    #[test]
    fn t_cdf_matches_closed_forms_and_tables() {
        for &t in &[-7.0, -1.3, 0.0, 0.4, 2.0, 12.0] {
            // df = 1 is the Cauchy distribution; df = 2 has a closed form too.
            close(
                student_t_cdf(t, 1.0),
                0.5 + t.atan() / std::f64::consts::PI,
                1e-12,
            );
            close(
                student_t_cdf(t, 2.0),
                0.5 + t / (2.0 * (2.0 + t * t).sqrt()),
                1e-12,
            );
        }
        // Critical values from standard t tables.
        close(student_t_cdf(2.228_138_851_986, 10.0), 0.975, 1e-10);
        close(student_t_cdf(4.032_142_983_557, 5.0), 0.995, 1e-10);
        close(student_t_cdf(1.697_260_886_563, 30.0), 0.95, 1e-10);
        close(student_t_cdf(-2.776_445_105_198, 4.0), 0.025, 1e-10);
    }

    /// The t density integrated numerically (Simpson's rule), independent of the beta function.
    fn t_cdf_by_quadrature(t: f64, df: f64) -> f64 {
        let norm = (ln_gamma((df + 1.0) / 2.0) - ln_gamma(df / 2.0)).exp()
            / (df * std::f64::consts::PI).sqrt();
        let pdf = |x: f64| norm * (1.0 + x * x / df).powf(-(df + 1.0) / 2.0);
        let n = 20_000;
        let h = t.abs() / n as f64;
        let integral: f64 = (0..=n)
            .map(|i| {
                let w = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                w * pdf(i as f64 * h)
            })
            .sum::<f64>()
            * h
            / 3.0;
        0.5 + integral.copysign(t)
    }

    #[test]
    fn equal_values_have_no_spread_and_no_welch_test() {
        // Three copies of Lifter's "package left alone" return: their summed mean is an ulp off.
        let left_alone = [-0.4922121304120156; 3];
        assert_ne!(left_alone.iter().sum::<f64>() / 3.0, left_alone[0]);
        assert_eq!(mean_std(&left_alone), (left_alone[0], 0.0));
        assert_eq!(welch_t_test(&left_alone, &left_alone), None);
        assert!(welch_t_test(&left_alone, &[-0.49, -0.5]).is_some());
    }

    #[test]
    fn welch_matches_hand_computation() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        let b = [2.0, 4.0, 6.0, 8.0, 10.0];
        // Means 3 and 6, variances 2.5 and 10: se² = 0.5 + 2, df = 2.5² / (0.5²/4 + 2²/4).
        let (t, df, p) = welch_t_test(&a, &b).unwrap();
        close(t, -3.0 / 2.5f64.sqrt(), 1e-12);
        close(df, 6.25 / 1.0625, 1e-12);
        close(p, 2.0 * t_cdf_by_quadrature(t, df), 1e-9);
        // Symmetric in the order of the samples.
        let (t2, df2, p2) = welch_t_test(&b, &a).unwrap();
        close(t2, -t, 1e-12);
        close(df2, df, 1e-12);
        close(p2, p, 1e-12);
        assert!(welch_t_test(&[1.0], &b).is_none());
        assert!(welch_t_test(&[1.0, 1.0], &[2.0, 2.0]).is_none());
    }

    #[test]
    fn iqm_and_its_interval() {
        close(
            iqm(&(1..=10).map(f64::from).collect::<Vec<_>>()),
            5.5,
            1e-12,
        );
        close(iqm(&[5.0, 1.0, 4.0, 2.0, 100.0]), 11.0 / 3.0, 1e-12);
        close(iqm(&[3.0, 1.0]), 2.0, 1e-12);
        let values = [0.3, 1.9, 2.2, 2.4, 2.9, 3.1, 3.3, 4.0, 6.5, 9.0];
        let (lo, hi) = iqm_bootstrap_ci(&values, BOOTSTRAP_REPS, 7);
        let point = iqm(&values);
        assert!(lo < point && point < hi, "{lo} < {point} < {hi}");
        assert!(lo >= 0.3 && hi <= 9.0);
        assert_eq!(
            iqm_bootstrap_ci(&values, 500, 7),
            iqm_bootstrap_ci(&values, 500, 7)
        );
        assert_ne!(
            iqm_bootstrap_ci(&values, 500, 7),
            iqm_bootstrap_ci(&values, 500, 8)
        );
        assert_eq!(iqm_bootstrap_ci(&[2.0; 4], 100, 1), (2.0, 2.0));
    }

    #[test]
    fn welch_anova_of_two_groups_is_welchs_t_test_squared() {
        let (a, b) = ([4.1, 5.3, 6.0, 4.8, 5.5], [6.2, 7.9, 7.1, 8.8]);
        let (t, df, p) = welch_t_test(&a, &b).unwrap();
        let (f, d1, d2, pf) = welch_anova(&[&a, &b]).unwrap();
        close(f, t * t, 1e-10);
        close(d1, 1.0, 0.0);
        close(d2, df, 1e-10);
        close(pf, p, 1e-10);
    }

    #[test]
    fn welch_anova_of_three_groups_against_the_closed_form_f_tail() {
        let groups: [&[f64]; 3] = [&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0, 8.0], &[5.0, 5.5, 6.5]];
        let (f, d1, d2, p) = welch_anova(&groups).unwrap();
        // The statistic by hand: weights n/s² = 3, 4/6.667 = 0.6, 3/0.5833 = 5.1429.
        let w = [3.0, 0.6, 3.0 / (7.0 / 12.0)];
        let m = [2.0, 5.0, 17.0 / 3.0];
        let (sw, n) = (w.iter().sum::<f64>(), [3.0, 4.0, 3.0]);
        let grand = (0..3).map(|i| w[i] * m[i]).sum::<f64>() / sw;
        let a = (0..3).map(|i| w[i] * (m[i] - grand).powi(2)).sum::<f64>() / 2.0;
        let spread = (0..3)
            .map(|i| (1.0 - w[i] / sw).powi(2) / (n[i] - 1.0))
            .sum::<f64>();
        close(f, a / (1.0 + 2.0 / 8.0 * spread), 1e-12);
        close(d1, 2.0, 0.0);
        close(d2, 8.0 / (3.0 * spread), 1e-12);
        // With d1 = 2 the F tail has a closed form: (1 + 2f/d2)^(−d2/2).
        close(p, (1.0 + 2.0 * f / d2).powf(-d2 / 2.0), 1e-10);
        assert!(p < 0.05, "{p}");
        // Equal means: F = 0, p = 1; a constant group or a single value: no test.
        let (f0, .., p0) = welch_anova(&[&[1.0, 3.0], &[0.0, 4.0]]).unwrap();
        assert_eq!((f0, p0), (0.0, 1.0));
        assert!(welch_anova(&[&[1.0, 1.0], &[0.0, 4.0]]).is_none());
        assert!(welch_anova(&[&[1.0], &[0.0, 4.0]]).is_none());
        assert!(welch_anova(&[&[1.0, 2.0]]).is_none());
    }

    #[test]
    fn sample_std_uses_n_minus_one() {
        let (m, s) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        close(m, 5.0, 1e-12);
        close(s, (32.0f64 / 7.0).sqrt(), 1e-12);
    }
}
