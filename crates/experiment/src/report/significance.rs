//! The statistical tests of a results page: each row against PPO (on the deterministic
//! evaluation and on the two many-episode measures), decomposed RND against whole-state RND, and
//! whether a task's rows differ at all.

use std::fmt::Write as _;

use super::super::grid::PaperTable;
use super::super::stats::{mean_std, welch_anova, welch_t_test};
use super::super::summary::Summary;
use super::{final_training_return, p_value, row_label, Cell, Report, RowKey};

/// A run's value on one measure; None where its summary lacks that measure.
type Measure = fn(&Summary) -> Option<f64>;

/// The measures besides the deterministic evaluation, each over many stochastic-policy episodes.
const MANY_EPISODE: [(&str, Measure); 2] = [
    ("stochastic", |s| {
        s.eval_stochastic.as_ref().map(|e| e.mean_return)
    }),
    ("training", final_training_return),
];

fn values(runs: &[&Summary], measure: Measure) -> Vec<f64> {
    runs.iter().filter_map(|s| measure(s)).collect()
}

fn welch_line(ours: &[f64], theirs: &[f64]) -> String {
    match welch_t_test(ours, theirs) {
        Some((t, df, p)) => format!("{} (t = {t:.2}, df = {df:.1})", p_value(p)),
        None => "—".to_string(),
    }
}

impl Report<'_> {
    fn is_baseline(row: &RowKey) -> bool {
        row.method == "ppo" && row.variant.is_empty()
    }

    /// Each row against PPO's runs on the same task: on the deterministic evaluation, then on the
    /// many-episode measures, which can disagree with it where evaluation repeats one episode.
    pub(super) fn against_ppo(&self, first: &str) -> String {
        let from_table1 =
            self.grid.paper != Some(PaperTable::Table1) && !self.rows.iter().any(Self::is_baseline);
        let mut md = String::new();
        let _ = writeln!(
            md,
            "\n## Welch's t-test against PPO\n\nTwo-sided p-value of each row against vanilla PPO's runs on the same task{} (unequal variances); — where either side has fewer than two seeds.\n",
            if from_table1 { " (PPO from grid table1's summaries)" } else { "" }
        );
        let ppo = |task: &str| self.baseline.get(task).map_or(&[][..], |b| b.as_slice());
        let deterministic: Measure = |s| Some(s.eval.mean_return);
        md += &self.table(first, |row, task, c| {
            if Self::is_baseline(row) {
                return "(baseline)".to_string();
            }
            welch_line(&c.returns, &values(ppo(task), deterministic))
        });
        let _ = writeln!(
            md,
            "\n## Welch's t-test against PPO on the many-episode measures\n\nThe same test on each run's stochastic evaluation and its final training return (the tables above; df left out).\n"
        );
        md += &self.table(first, |row, task, c: &Cell| {
            if Self::is_baseline(row) {
                return "(baseline)".to_string();
            }
            MANY_EPISODE
                .iter()
                .map(|&(name, measure)| {
                    // Without df, to keep the two tests of a cell on one screen.
                    match welch_t_test(&values(&c.runs, measure), &values(ppo(task), measure)) {
                        Some((t, _, p)) => format!("{name} {} (t = {t:.2})", p_value(p)),
                        None => format!("{name} —"),
                    }
                })
                .collect::<Vec<_>>()
                .join(" · ")
        });
        md
    }

    /// The paper's own claim, one test per task and setting: decomposed RND against whole-state
    /// RND run with the same variant. A grid that varies a Table I setting (the β study) also
    /// tests Table I's pair on its own seeds, so each setting is compared on the same seeds.
    pub(super) fn decomposition_against_rnd(&self) -> String {
        let own = |method: &str, variant: &str, task: &str| {
            let key = RowKey {
                method: method.to_string(),
                variant: variant.to_string(),
            };
            self.cells
                .get(&(key, task.to_string()))
                .map_or(Vec::new(), |c| c.returns.clone())
        };
        let paired = |v: &str| {
            ["decomposed-rnd", "rnd"].iter().all(|m| {
                self.rows.contains(&RowKey {
                    method: m.to_string(),
                    variant: v.to_string(),
                })
            })
        };
        let variants: Vec<&str> = match self.grid.paper {
            Some(PaperTable::Table1) => vec![""],
            _ => self
                .grid
                .variants
                .iter()
                .map(|v| v.name.as_str())
                .filter(|v| paired(v))
                .collect(),
        };
        if variants.is_empty() {
            return String::new();
        }
        let seeds: std::collections::BTreeSet<u64> = self
            .cells
            .values()
            .flat_map(|c| c.runs.iter().map(|s| s.seed))
            .collect();
        let reference = |method: &str, task: &str| -> Vec<f64> {
            self.reference
                .iter()
                .filter(|s| s.method == method && s.variant.is_empty() && s.task == task)
                .filter(|s| seeds.contains(&s.seed))
                .map(|s| s.eval.mean_return)
                .collect()
        };
        let mut md = "\n## Decomposed RND against whole-state RND\n\nWelch's t-test of decomposed RND's runs against RND's on the same task with the same settings (two-sided; t > 0: decomposed RND higher), the comparison the paper's method rests on.\n\n".to_string();
        for task in &self.tasks {
            let mut pairs: Vec<(String, Vec<f64>, Vec<f64>)> = variants
                .iter()
                .map(|v| {
                    let label = if v.is_empty() {
                        task.clone()
                    } else {
                        format!("{task}, {v}")
                    };
                    (label, own("decomposed-rnd", v, task), own("rnd", v, task))
                })
                .collect();
            let (d, r) = (reference("decomposed-rnd", task), reference("rnd", task));
            if self.grid.paper.is_none() && !d.is_empty() && !r.is_empty() {
                let (lo, hi) = (seeds.first().unwrap_or(&0), seeds.last().unwrap_or(&0));
                let which = if lo == hi {
                    format!("seed {lo}")
                } else {
                    format!("seeds {lo}–{hi}")
                };
                pairs.push((format!("{task}, Table I's settings (its {which})"), d, r));
            }
            for (label, ours, rnd) in pairs {
                let line = match (ours.is_empty() || rnd.is_empty(), welch_t_test(&ours, &rnd)) {
                    (true, _) => "— (no runs of one of the two)".to_string(),
                    (false, None) if ours.len() > 1 && rnd.len() > 1 => format!(
                        "{:.2} against {:.2}: — (every seed of both the same return)",
                        mean_std(&ours).0,
                        mean_std(&rnd).0
                    ),
                    (false, None) => "— (fewer than two seeds on a side)".to_string(),
                    (false, Some((t, df, p))) => format!(
                        "{:.2} against {:.2}: {} (t = {t:.2}, df = {df:.1})",
                        mean_std(&ours).0,
                        mean_std(&rnd).0,
                        p_value(p)
                    ),
                };
                let _ = writeln!(md, "- {label}: {line}");
            }
        }
        md
    }

    /// Welch's one-way ANOVA per task over the rows' deterministic evaluations.
    pub(super) fn rows_differ(&self) -> String {
        let mut md = "\n## Do the rows differ?\n\nWelch's one-way ANOVA per task over the rows with at least two seeds and some spread between them (no equal-variance assumption): the chance of mean differences at least this large if every row had the same mean.\n\n".to_string();
        for task in &self.tasks {
            let groups: Vec<(String, &[f64])> = self
                .rows
                .iter()
                .filter_map(|r| self.cells.get(&(r.clone(), task.clone())).map(|c| (r, c)))
                .filter(|(_, c)| c.returns.len() >= 2)
                .map(|(r, c)| (row_label(self.grid, r), c.returns.as_slice()))
                .collect();
            // A row whose seeds all returned the same value has an infinite Welch weight (n / s²):
            // test the others and name it, rather than giving up on the whole task.
            let (constant, spread): (Vec<_>, Vec<_>) = groups
                .iter()
                .partition(|(_, g)| g.iter().all(|&v| v == g[0]));
            let samples: Vec<&[f64]> = spread.iter().map(|g| g.1).collect();
            let left_out = match constant.len() {
                0 => String::new(),
                _ => format!(
                    " (left out, every seed the same return: {})",
                    constant
                        .iter()
                        .map(|g| format!("{} {:.2}", g.0, g.1[0]))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            };
            let line = match welch_anova(&samples) {
                Some((f, d1, d2, p)) => format!(
                    "F = {f:.2} (df = {d1:.0}, {d2:.1}), {} over {} rows{left_out}",
                    p_value(p),
                    spread.len()
                ),
                None => {
                    format!("— (fewer than two rows with two seeds and some spread){left_out}")
                }
            };
            let _ = writeln!(md, "- {task}: {line}");
        }
        md
    }
}
