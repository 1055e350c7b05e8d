//! The paper's numbers, copied from its Table I ("Evaluation of the learned action policies with
//! different intrinsic reward strategies", mean ± std of the final evaluation return over 10 seeds,
//! 1M steps) and Table IV ("Ablation study showing the effect of varying parameters λo and λr"),
//! so the results tables can show them beside ours without the paper at hand.

use super::grid::PAPER_TASKS;

/// (mean, std) per task, in `PAPER_TASKS` order.
pub type PerTask = [(f64, f64); 5];

/// Table I rows in the paper's order: (our method name, the paper's row label, values per task
/// in `PAPER_TASKS` order as (mean, std)).
pub const TABLE1: [(&str, &str, PerTask); 8] = [
    (
        "gsde",
        "gSDE",
        [
            (1.02, 0.75),
            (0.48, 0.79),
            (-0.59, 0.34),
            (-4.30, 1.96),
            (1.47, 0.35),
        ],
    ),
    (
        "ppo",
        "Vanilla PPO",
        [
            (6.59, 0.38),
            (6.76, 0.90),
            (1.61, 0.77),
            (-3.32, 1.51),
            (1.09, 0.85),
        ],
    ),
    (
        "rnd",
        "RND",
        [
            (5.66, 0.78),
            (2.88, 2.13),
            (-0.80, 0.28),
            (-3.52, 1.77),
            (1.90, 0.79),
        ],
    ),
    (
        "e3b",
        "E3B",
        [
            (0.04, 0.23),
            (-0.06, 0.72),
            (0.23, 0.85),
            (-4.22, 0.62),
            (0.33, 0.34),
        ],
    ),
    (
        "pseudo-counts",
        "PseudoCounts",
        [
            (2.54, 1.33),
            (2.22, 1.52),
            (1.05, 1.01),
            (-3.19, 2.03),
            (0.36, 0.37),
        ],
    ),
    (
        "disagreement",
        "Disagreement",
        [
            (0.26, 1.25),
            (-0.41, 1.03),
            (-1.04, 1.01),
            (-4.84, 1.06),
            (1.38, 0.57),
        ],
    ),
    (
        "ngu",
        "NGU",
        [
            (2.99, 0.58),
            (2.38, 1.89),
            (-0.36, 0.39),
            (-4.49, 0.66),
            (0.58, 0.36),
        ],
    ),
    (
        "decomposed-rnd",
        "Ours (decomposed RND)",
        [
            (6.86, 0.77),
            (7.27, 0.71),
            (-0.02, 1.15),
            (-2.68, 2.04),
            (2.02, 0.95),
        ],
    ),
];

/// Table IV rows: ((λo, λr), values per task). Its (0.9, 0.1) Pusher-v0 entry (7.18) differs from
/// Table I's 6.86 for the same setting; both are copied as printed.
pub const TABLE4: [((f64, f64), PerTask); 5] = [
    (
        (0.95, 0.05),
        [
            (6.48, 0.71),
            (7.07, 1.51),
            (0.19, 1.10),
            (-3.67, 1.62),
            (2.16, 1.16),
        ],
    ),
    (
        (0.9, 0.1),
        [
            (7.18, 0.81),
            (7.27, 0.71),
            (-0.02, 1.15),
            (-2.68, 2.04),
            (2.02, 0.95),
        ],
    ),
    (
        (0.8, 0.2),
        [
            (6.46, 0.67),
            (7.38, 0.74),
            (-0.45, 0.91),
            (-4.00, 1.66),
            (1.76, 0.90),
        ],
    ),
    (
        (0.7, 0.3),
        [
            (6.32, 0.54),
            (5.74, 2.40),
            (-0.15, 1.05),
            (-3.45, 1.24),
            (1.73, 1.01),
        ],
    ),
    (
        (0.6, 0.4),
        [
            (5.63, 1.54),
            (5.87, 2.34),
            (-0.85, 0.48),
            (-2.39, 1.97),
            (1.85, 0.63),
        ],
    ),
];

/// Seeds per cell in both tables.
pub const PAPER_SEEDS: usize = 10;

fn task_index(task: &str) -> Option<usize> {
    PAPER_TASKS.iter().position(|t| *t == task)
}

pub fn table1(task: &str, method: &str) -> Option<(f64, f64)> {
    let t = task_index(task)?;
    TABLE1
        .iter()
        .find(|row| row.0 == method)
        .map(|row| row.2[t])
}

pub fn table4(task: &str, lambda_object: f64, lambda_robot: f64) -> Option<(f64, f64)> {
    let t = task_index(task)?;
    TABLE4
        .iter()
        .find(|row| {
            (row.0 .0 - lambda_object).abs() < 1e-9 && (row.0 .1 - lambda_robot).abs() < 1e-9
        })
        .map(|row| row.1[t])
}

/// The paper's label of a method's Table I row.
pub fn method_label(method: &str) -> &str {
    TABLE1
        .iter()
        .find(|row| row.0 == method)
        .map_or(method, |row| row.1)
}

#[cfg(test)]
mod tests {
    #[test]
    fn lookups_find_the_printed_values() {
        assert_eq!(super::table1("Carrier-v0", "rnd"), Some((2.88, 2.13)));
        assert_eq!(
            super::table1("Thrower-v0", "decomposed-rnd"),
            Some((2.02, 0.95))
        );
        assert_eq!(super::table4("Catcher-v0", 0.7, 0.3), Some((-3.45, 1.24)));
        assert_eq!(super::table4("Pusher-v0", 0.5, 0.5), None);
        assert_eq!(super::table1("Walker-v0", "ppo"), None);
    }
}
