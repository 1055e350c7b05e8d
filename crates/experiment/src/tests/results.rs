//! Results from hand-made summaries: the tables, the plots, subsampled curves, and where each
//! summary's run folder is.

use std::path::{Path, PathBuf};

use super::{grid, summary, temp_dir, EvalSummary, Grid, Report, Summary};

fn hand_summary(
    grid: &str,
    task: &str,
    method: &str,
    variant: &str,
    seed: u64,
    ret: f64,
    lambdas: (f64, f64),
) -> Summary {
    Summary {
        grid: grid.into(),
        run: format!("{task}-{method}{variant}-s{seed}"),
        task: task.into(),
        method: method.into(),
        variant: variant.into(),
        seed,
        config: serde_json::json!({"params": {"lambda_object": lambdas.0, "lambda_robot": lambdas.1}}),
        eval: EvalSummary {
            mean_return: ret,
            std_return: 0.0,
            episodes: 10,
            seed: Some(0),
        },
        eval_stochastic: None,
        curve: (0..=10)
            .map(|i| (i * 1000, ret * i as f64 / 10.0 + seed as f64 * 0.1))
            .collect(),
        steps: 10_000,
        wall_time_s: 100.0,
        steps_per_s: 100.0,
        git_commit: "c0ffee".into(),
        diagnostics: Default::default(),
        source: "hand-made".into(),
    }
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).is_ok_and(|b| b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n"))
}

// One scenario (~115 lines): one set of hand-made summaries checked in every table and plot it feeds.
#[test]
fn results_tables_and_plots_from_hand_made_summaries() {
    let g = Grid::load("table1").unwrap();
    let mut runs = Vec::new();
    for (seed, (a, b)) in [(1.0, 2.0), (2.0, 4.0), (3.0, 6.0), (4.0, 8.0), (5.0, 10.0)]
        .into_iter()
        .enumerate()
    {
        runs.push(hand_summary(
            "table1",
            "Pusher-v0",
            "ppo",
            "",
            seed as u64,
            a,
            (0.9, 0.1),
        ));
        runs.push(hand_summary(
            "table1",
            "Pusher-v0",
            "rnd",
            "",
            seed as u64,
            b,
            (0.9, 0.1),
        ));
    }
    runs.push(hand_summary(
        "table1",
        "Carrier-v0",
        "ppo",
        "",
        0,
        7.0,
        (0.9, 0.1),
    ));
    let report = Report::new(&g, &runs, &[]).unwrap();
    let md = report.markdown();
    let row = |label: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap()
            .to_string()
    };
    // Paper layout: methods as rows in the paper's order, tasks as columns.
    assert!(
        md.contains("| Algorithm | Pusher-v0 | Carrier-v0 |"),
        "{md}"
    );
    assert!(md.find("| Vanilla PPO |").unwrap() < md.find("| RND |").unwrap());
    // ppo: mean 3, sample std √2.5; rnd: mean 6, std √10; rnd is best on Pusher.
    assert!(
        row("Vanilla PPO").contains("3.00 ± 1.58 (n=5) · paper 6.59 ± 0.38"),
        "{md}"
    );
    assert!(
        row("Vanilla PPO").contains("**7.00** (n=1) · paper 6.76 ± 0.90"),
        "{md}"
    );
    assert!(
        row("RND").contains("**6.00 ± 3.16** (n=5) · paper 5.66 ± 0.78"),
        "{md}"
    );
    // The last 10 % of ppo's curves are the points at 9k and 10k steps: 0.95·(seed + 1) + 0.1·seed
    // on average, so 3.05 ± 1.05·√2.5 over seeds 0–4.
    let finals = &md[md.find("## Final training return").unwrap()..md.find("## IQM").unwrap()];
    assert!(
        finals.contains("| Vanilla PPO | 3.05 ± 1.66 (n=5) | 6.65 (n=1) |"),
        "{finals}"
    );
    // IQM of 2,4,6,8,10 drops one value at each end: 6.
    let iqm_section = &md[md.find("## IQM").unwrap()..md.find("## Welch").unwrap()];
    assert!(iqm_section.contains("| RND | 6.00 ["), "{iqm_section}");
    // Welch: t = 3/√2.5 = 1.90, df = 6.25/1.0625 = 5.9.
    let welch = &md[md.find("## Welch").unwrap()..md.find("## Compute").unwrap()];
    let (_, _, p) =
        super::stats::welch_t_test(&[2.0, 4.0, 6.0, 8.0, 10.0], &[1.0, 2.0, 3.0, 4.0, 5.0])
            .unwrap();
    assert!(
        welch.contains(&format!("| RND | p = {p:.3} (t = 1.90, df = 5.9) | — |")),
        "{welch}"
    );
    assert!(
        welch.contains("| Vanilla PPO | (baseline) | (baseline) |"),
        "{welch}"
    );
    // The many-episode measures: no stochastic evaluation in these summaries; the training
    // return is the curve's last two points, 0.95 × return + 0.1 × seed.
    let many = &md[md
        .find("## Welch's t-test against PPO on the many")
        .unwrap()..];
    let tail = |r: &[f64]| -> Vec<f64> {
        r.iter()
            .enumerate()
            .map(|(s, v)| 0.95 * v + 0.1 * s as f64)
            .collect()
    };
    let (tt, _, pt) = super::stats::welch_t_test(
        &tail(&[2.0, 4.0, 6.0, 8.0, 10.0]),
        &tail(&[1.0, 2.0, 3.0, 4.0, 5.0]),
    )
    .unwrap();
    let expected = format!("| RND | stochastic — · training p = {pt:.3} (t = {tt:.2}) | — |");
    assert!(many.contains(&expected), "{many}\nwanted {expected}");
    // No decomposed-RND runs here: the paper's comparison says so rather than vanishing.
    assert!(
        md.contains("## Decomposed RND against whole-state RND")
            && md.contains("- Pusher-v0: — (no runs of one of the two)"),
        "{md}"
    );
    // Two rows: Welch's ANOVA is the t-test squared; Carrier has one seed of one row, no test.
    let anova = &md[md.find("## Do the rows differ?").unwrap()..md.find("## Compute").unwrap()];
    assert!(
        anova.contains(&format!(
            "- Pusher-v0: F = 3.60 (df = 1, 5.9), p = {p:.3} over 2 rows"
        )),
        "{anova}"
    );
    assert!(
        anova.contains("- Carrier-v0: — (fewer than two rows"),
        "{anova}"
    );
    let dir = temp_dir("plots");
    super::plots::learning_curves(&report, "Pusher-v0", &dir.join("c.png")).unwrap();
    super::plots::bars_vs_paper(&report, &dir.join("b.png")).unwrap();
    assert!(is_png(&dir.join("c.png")) && is_png(&dir.join("b.png")));
    // The mean curve of the band: seeds offset by 0.1 each, so the mean at step 0 is 0.2.
    let cell = &report.cells[&(
        super::report::RowKey {
            method: "ppo".into(),
            variant: String::new(),
        },
        "Pusher-v0".into(),
    )];
    let curve = super::plots::mean_curve(&cell.runs);
    assert_eq!(curve.len(), 100);
    assert!(
        (curve[0].1 - 0.2).abs() < 1e-12 && (curve[99].1 - 3.2).abs() < 1e-12,
        "{:?}",
        (curve[0], curve[99])
    );
}

// Lifter's case: every PPO seed ends where doing nothing does, so its returns have no spread.
#[test]
fn the_anova_leaves_out_a_row_without_spread_and_names_it() {
    let g = Grid::load("table1").unwrap();
    let mut runs = Vec::new();
    for seed in 0..3u64 {
        let s = seed as f64;
        runs.push(hand_summary(
            "table1",
            "Lifter-v0",
            "ppo",
            "",
            seed,
            -0.49,
            (0.9, 0.1),
        ));
        runs.push(hand_summary(
            "table1",
            "Lifter-v0",
            "rnd",
            "",
            seed,
            s,
            (0.9, 0.1),
        ));
        runs.push(hand_summary(
            "table1",
            "Lifter-v0",
            "e3b",
            "",
            seed,
            2.0 * s + 1.0,
            (0.9, 0.1),
        ));
    }
    let md = Report::new(&g, &runs, &[]).unwrap().markdown();
    let anova = &md[md.find("## Do the rows differ?").unwrap()..md.find("## Compute").unwrap()];
    // Two rows left: the t-test squared.
    let (t, df, p) = super::stats::welch_t_test(&[0.0, 1.0, 2.0], &[1.0, 3.0, 5.0]).unwrap();
    let expected = format!(
        "- Lifter-v0: F = {:.2} (df = 1, {df:.1}), p = {p:.3} over 2 rows (left out, every seed the same return: Vanilla PPO -0.49)",
        t * t
    );
    assert!(anova.contains(&expected), "{anova}\nwanted {expected}");
    // The paper's comparison, decomposed RND against RND, where both have runs.
    for seed in 0..3u64 {
        let ret = 3.0 + seed as f64;
        runs.push(hand_summary(
            "table1",
            "Lifter-v0",
            "decomposed-rnd",
            "",
            seed,
            ret,
            (0.9, 0.1),
        ));
    }
    let md = Report::new(&g, &runs, &[]).unwrap().markdown();
    let (t, df, p) = super::stats::welch_t_test(&[3.0, 4.0, 5.0], &[0.0, 1.0, 2.0]).unwrap();
    let expected = format!("- Lifter-v0: 4.00 against 1.00: p = {p:.3} (t = {t:.2}, df = {df:.1})");
    assert!(md.contains(&expected), "{md}\nwanted {expected}");
    runs.retain(|r| r.method != "decomposed-rnd");
    // With only one row of spread left there is nothing to test, and the line still says why.
    runs.retain(|r| r.method != "e3b");
    let md = Report::new(&g, &runs, &[]).unwrap().markdown();
    assert!(
        md.contains("- Lifter-v0: — (fewer than two rows with two seeds and some spread) (left out, every seed the same return: Vanilla PPO -0.49)"),
        "{md}"
    );
}

#[test]
fn table4_results_compare_with_table_iv_and_plot_against_lambda() {
    let g = Grid::load("table4").unwrap();
    let mut runs = Vec::new();
    for &(lo, lr) in &grid::TABLE4_LAMBDAS {
        for seed in 0..3 {
            let variant = grid::lambda_variant_name(lo, lr);
            runs.push(hand_summary(
                "table4",
                "Carrier-v0",
                "decomposed-rnd",
                &variant,
                seed,
                10.0 * lo + seed as f64,
                (lo, lr),
            ));
        }
    }
    let ppo: Vec<Summary> = (0..3)
        .map(|s| {
            hand_summary(
                "table1",
                "Carrier-v0",
                "ppo",
                "",
                s,
                5.0 + s as f64,
                (0.9, 0.1),
            )
        })
        .collect();
    let report = Report::new(&g, &runs, &ppo).unwrap();
    let md = report.markdown();
    assert!(md.contains("| (λo, λr) | Carrier-v0 |"), "{md}");
    assert!(
        md.contains("| lo0.95-lr0.05 | **10.50 ± 1.00** (n=3) · paper 7.07 ± 1.51 |"),
        "{md}"
    );
    assert!(
        md.contains("| lo0.6-lr0.4 | 7.00 ± 1.00 (n=3) · paper 5.87 ± 2.34 |"),
        "{md}"
    );
    // PPO comes from Table I's summaries: 7.0 ± 1 against 6.0 ± 1 gives t = 1.22, df = 4.
    assert!(md.contains("(PPO from grid table1's summaries)"));
    assert!(
        md.contains("| lo0.6-lr0.4 | p = 0.288 (t = 1.22, df = 4.0) |"),
        "{md}"
    );
    let dir = temp_dir("lambda");
    super::plots::sweeps::return_vs_lambda(&report, &dir.join("l.png")).unwrap();
    assert!(is_png(&dir.join("l.png")));
}

/// The β study pairs decomposed RND with RND at each β, and Table I's pair (β = 1) on its seeds.
#[test]
fn the_beta_page_tests_decomposition_at_each_beta_and_table_one_on_the_same_seeds() {
    let g = Grid::load("beta").unwrap();
    let summary = |grid: &str, method: &str, variant: &str, seed: u64, ret: f64| {
        hand_summary(grid, "Pusher-v0", method, variant, seed, ret, (0.9, 0.1))
    };
    let with_beta = |mut s: Summary, beta: f64| {
        s.config["params"]["beta"] = serde_json::json!(beta);
        s
    };
    let summary = |grid: &str, method: &str, variant: &str, seed: u64, ret: f64| {
        let beta = variant
            .strip_prefix("beta")
            .map_or(1.0, |b| b.parse().unwrap());
        with_beta(summary(grid, method, variant, seed, ret), beta)
    };
    let mut runs = Vec::new();
    for seed in 0..3u64 {
        let s = seed as f64;
        runs.push(summary("beta", "decomposed-rnd", "beta0.1", seed, 5.0 + s));
        runs.push(summary("beta", "rnd", "beta0.1", seed, 1.0 + 2.0 * s));
    }
    runs.push(summary("beta", "rnd", "beta0.01", 0, 1.0));
    // Table I holds seeds 0–4; only 0–2, the β study's, enter its test.
    let table1: Vec<Summary> = (0..5u64)
        .flat_map(|seed| {
            let s = seed as f64;
            [
                summary("table1", "decomposed-rnd", "", seed, 4.0 + s * s),
                summary("table1", "rnd", "", seed, 2.0 - s),
            ]
        })
        .collect();
    let md = Report::new(&g, &runs, &table1).unwrap().markdown();
    let (t, df, p) = super::stats::welch_t_test(&[5.0, 6.0, 7.0], &[1.0, 3.0, 5.0]).unwrap();
    let expected =
        format!("- Pusher-v0, beta0.1: 6.00 against 3.00: p = {p:.3} (t = {t:.2}, df = {df:.1})");
    assert!(md.contains(&expected), "{md}\nwanted {expected}");
    // beta0.01 has RND runs only: no row of decomposed RND, so no line for it.
    assert!(!md.contains("Pusher-v0, beta0.01:"), "{md}");
    let (t, df, p) = super::stats::welch_t_test(&[4.0, 5.0, 8.0], &[2.0, 1.0, 0.0]).unwrap();
    let expected = format!(
        "- Pusher-v0, Table I's settings (its seeds 0–2): 5.67 against 1.00: p = {p:.3} (t = {t:.2}, df = {df:.1})"
    );
    assert!(md.contains(&expected), "{md}\nwanted {expected}");
    // With one seed in the grid so far, the line names that seed and says why there is no test.
    let first: Vec<Summary> = runs.iter().filter(|s| s.seed == 0).cloned().collect();
    let md = Report::new(&g, &first, &table1).unwrap().markdown();
    assert!(
        md.contains(
            "- Pusher-v0, Table I's settings (its seed 0): — (fewer than two seeds on a side)"
        ),
        "{md}"
    );
    // Both methods ending every seed at one return (Lifter's package left alone): no test, and
    // the line says why rather than blaming the number of seeds.
    let left_alone = -0.4922121304120156;
    let same: Vec<Summary> = (0..3u64)
        .flat_map(|seed| {
            ["decomposed-rnd", "rnd"].map(|m| summary("beta", m, "beta0.01", seed, left_alone))
        })
        .collect();
    let md = Report::new(&g, &same, &table1).unwrap().markdown();
    assert!(
        md.contains(
            "- Pusher-v0, beta0.01: -0.49 against -0.49: — (every seed of both the same return)"
        ),
        "{md}"
    );
    // The plot's points: each method at its βs, Table I's β = 1 on seeds 0–2 last.
    let report = Report::new(&g, &runs, &table1).unwrap();
    let points = super::plots::sweeps::beta_points(&report, "Pusher-v0");
    let close = |a: &[(f64, f64, f64)], b: &[(f64, f64, f64)]| {
        a.len() == b.len()
            && a.iter()
                .zip(b)
                .all(|(x, y)| (x.0 - y.0).abs() + (x.1 - y.1).abs() + (x.2 - y.2).abs() < 1e-9)
    };
    assert_eq!(points[0].0, "rnd", "{points:?}");
    assert!(
        close(
            &points[0].1,
            &[(0.01, 1.0, 0.0), (0.1, 3.0, 2.0), (1.0, 1.0, 1.0)]
        ),
        "{points:?}"
    );
    assert_eq!(points[1].0, "decomposed-rnd", "{points:?}");
    assert!(
        close(
            &points[1].1,
            &[(0.1, 6.0, 1.0), (1.0, 17.0 / 3.0, (13f64 / 3.0).sqrt())]
        ),
        "{points:?}"
    );
    let dir = temp_dir("beta");
    super::plots::sweeps::return_vs_beta(&report, &dir.join("b.png")).unwrap();
    assert!(is_png(&dir.join("b.png")));
    // Table IV has no RND rows: no such section at all.
    let t4 = Grid::load("table4").unwrap();
    let lambda_runs = vec![summary("table4", "decomposed-rnd", "lo0.9-lr0.1", 0, 1.0)];
    let md = Report::new(&t4, &lambda_runs, &table1).unwrap().markdown();
    assert!(
        !md.contains("## Decomposed RND against whole-state RND"),
        "{md}"
    );
}

#[test]
fn curves_are_subsampled_to_at_most_200_points() {
    let points: Vec<u64> = (0..1000).collect();
    let kept = summary::subsample(&points, summary::MAX_CURVE_POINTS);
    assert_eq!(kept.len(), 200);
    assert_eq!((kept[0], kept[199]), (0, 999));
    assert!(kept.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(summary::subsample(&points[..50], 200).len(), 50);
}

#[test]
fn results_find_run_folders_of_own_imported_and_copied_runs() {
    let args = |runs: Option<&str>| super::ResultsArgs {
        grid: "table4".into(),
        results: PathBuf::from("docs/results"),
        gifs: true,
        metrics: Vec::new(),
        runs: runs.map(PathBuf::from),
    };
    let mut s = hand_summary(
        "table4",
        "Pusher-v0",
        "decomposed-rnd",
        "x",
        0,
        1.0,
        (0.9, 0.1),
    );
    s.run = "Pusher-decomposed-rnd-lo0.9-lr0.1-s0".into();
    let folder = |a: &super::ResultsArgs, s: &Summary| super::run_folder(a, "table4", s);
    s.source = "experiment run".into();
    assert_eq!(
        folder(&args(None), &s),
        Path::new("runs/table4/Pusher-decomposed-rnd-lo0.9-lr0.1-s0")
    );
    assert_eq!(
        folder(&args(Some("/r/t4")), &s),
        Path::new("/r/t4/Pusher-decomposed-rnd-lo0.9-lr0.1-s0")
    );
    s.source = "imported from /old/Pusher-0".into();
    assert_eq!(folder(&args(None), &s), Path::new("/old/Pusher-0"));
    // A copy of Table I's run lives in Table I's folder, beside this grid's.
    s.source = "same settings as table1/Pusher-decomposed-rnd-s0 (experiment run)".into();
    assert_eq!(
        folder(&args(None), &s),
        Path::new("runs/table1/Pusher-decomposed-rnd-s0")
    );
    assert_eq!(
        folder(&args(Some("/r/t4")), &s),
        Path::new("/r/table1/Pusher-decomposed-rnd-s0")
    );
    s.source = "same settings as table1/Pusher-decomposed-rnd-s0 (imported from runs/q/P0)".into();
    assert_eq!(folder(&args(None), &s), Path::new("runs/q/P0"));
}

#[test]
fn a_page_drops_the_plots_it_no_longer_shows_and_keeps_the_rest() {
    let dir = temp_dir("stale-plots");
    for name in [
        "curves-pusher.png",
        "curves-carrier.png",
        "best.gif",
        "notes.txt",
    ] {
        std::fs::write(dir.join(name), b"x").unwrap();
    }
    let md = "![Pusher-v0 learning curves](table1/curves-pusher.png)\n";
    let removed = super::plots::remove_unshown(&dir, "table1", md).unwrap();
    assert_eq!(removed, vec!["curves-carrier.png".to_string()]);
    assert!(dir.join("curves-pusher.png").exists());
    assert!(!dir.join("curves-carrier.png").exists());
    // GIFs (drawn only on request) and files that are not plots stay.
    assert!(dir.join("best.gif").exists() && dir.join("notes.txt").exists());
}
