#!/usr/bin/env python3
"""The figures docs/results/README.md quotes beside table1.md, from the Table I summaries alone:
the table it quotes (ours with the paper's mean in brackets), ours against the paper per cell (in
units of the paper's std), each method's bonus-to-extrinsic ratio at the end of training with the
rank correlation between that ratio and the return, the action std at the end, and decomposed
RND against whole-state RND and PPO on the two many-episode measures too (stochastic evaluation,
final training return). `softmanip experiment results table1` makes the tables and tests; this
adds what those do not.

    usage: scripts/table1-diagnostics.py [--max-seed N]   (default: every seed)
"""

import argparse
import statistics

from results_stats import (TASKS, end_ratio, final_training_return, geometric_mean, load_summaries, mean_return,
                           paper_table1, print_against_paper, print_quoted_table, spearman, welch)

WITH_BONUS = ["decomposed-rnd", "rnd", "pseudo-counts", "ngu", "e3b", "disagreement"]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--max-seed", type=int, default=None)
    args = p.parse_args()
    cells = load_summaries("table1", args.max_seed)
    table = paper_table1()
    names = {m: name for m, (name, _) in table.items()}
    paper = {m: values for m, (_, values) in table.items()}
    rows = [(names[m], m, paper[m]) for m in paper]
    print_quoted_table("method", rows, cells)
    print_against_paper(rows, cells, 15)

    print("\n## Bonus-to-extrinsic ratio at the end (geometric mean of each run's last 10 points, then over seeds)")
    for t in TASKS:
        ratios, returns, line = [0.0], [mean_return(cells[("ppo", t)])], []
        for m in WITH_BONUS:
            runs = cells[(m, t)]
            per_run = [end_ratio(r) for r in runs]
            ratios.append(geometric_mean(per_run))
            returns.append(mean_return(runs))
            below = [next((s for s, v in r["diagnostics"]["intrinsic/bonus_to_extrinsic"] if v < 1), None) for r in runs]
            line.append(f"{m} {ratios[-1]:.3g} (first below 1: {below})")
        print(f"{t}: Spearman(ratio, return) over ppo and the six = {spearman(ratios, returns):+.2f}")
        for entry in line:
            print(f"  {entry}")

    print("\n## Action std at the end of training (min–max over seeds)")
    for m in ["ppo", "gsde"] + WITH_BONUS:
        ends = [r["diagnostics"]["charts/action_std"][-1][1] for t in TASKS for r in cells[(m, t)]]
        print(f"  {m:15s} {min(ends):.3g} – {max(ends):.3g} over {len(ends)} runs")

    print("\n## Decomposed RND against RND and PPO on each measure (Welch, two-sided; t > 0: decomposed RND higher)")
    measures = {
        "deterministic eval": lambda r: r["eval"]["mean_return"],
        "stochastic eval": lambda r: r["eval_stochastic"]["mean_return"],
        "training return": final_training_return,
    }
    for t in TASKS:
        for name, measure in measures.items():
            ours = [measure(r) for r in cells[("decomposed-rnd", t)]]
            line = [f"{t:11s} {name:18s} ours {statistics.mean(ours):6.2f} ± {statistics.stdev(ours):.2f}"]
            for other in ("rnd", "ppo"):
                theirs = [measure(r) for r in cells[(other, t)]]
                tt, df, p = welch(ours, theirs)
                line.append(f"{other} {statistics.mean(theirs):6.2f} ± {statistics.stdev(theirs):.2f} (p = {p:.3g}, t = {tt:+.2f}, df = {df:.1f})")
            print("  " + "; ".join(line))


if __name__ == "__main__":
    main()
