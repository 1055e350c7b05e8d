#!/usr/bin/env python3
"""The figures docs/results/README.md quotes beside table4.md, from the Table IV summaries alone:
the table it quotes (ours with the paper's mean in brackets), ours against the paper per cell (in
units of the paper's std), whether the rows differ (Welch's ANOVA) and whether the object weight
λo orders the returns (Spearman's ρ over every run, tested by permutation, beside the paper's ρ
over its five means), each setting against Table I's PPO and whole-state RND (all their seeds),
and each setting's bonus-to-extrinsic ratio at the end of training with its rank correlation with
the return over every run of a task, all at any --max-seed.
`softmanip experiment results table4` makes the tables and tests at every seed; this adds what
those do not, and the same tests on a prefix of the seeds.

    usage: scripts/table4-diagnostics.py [--max-seed N]   (default: every seed)
"""

import argparse
import random
import statistics

from results_stats import (PERMUTATIONS, TASKS, deterministic_return, end_ratio, final_training_return,
                           geometric_mean, load_summaries, paper_table4, permutation_p, print_against_paper,
                           print_quoted_table, spearman, welch, welch_anova)


def variant(lambdas):
    """The grid's variant name of a (λo, λr) setting, as `experiment plan table4` names it."""
    return "lo{:g}-lr{:g}".format(*lambdas)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--max-seed", type=int, default=None)
    args = p.parse_args()
    cells = load_summaries("table4", args.max_seed)
    paper = paper_table4()
    settings = list(paper)
    rows = [(f"({s[0]:g}, {s[1]:g})", variant(s), paper[s]) for s in settings]
    print_quoted_table("(λo, λr)", rows, cells)
    print_against_paper(rows, cells, 14)

    print(f"\n## Does λo order the returns? Spearman's ρ(λo, return) over every run, p from {PERMUTATIONS} "
          "shuffles (seeded); the paper's ρ over its five means")
    rng = random.Random(0)
    for i, t in enumerate(TASKS):
        paper_rho = spearman([s[0] for s in settings], [paper[s][i][0] for s in settings])
        for name, measure in (("deterministic eval", deterministic_return), ("training return", final_training_return)):
            pairs = [(s[0], measure(r)) for s in settings for r in cells[(variant(s), t)]]
            if len({lo for lo, _ in pairs}) < 2:
                continue
            xs, ys = zip(*pairs)
            present = [s for s in settings if cells[(variant(s), t)]]
            order = sorted(present, key=lambda s: -statistics.mean(measure(r) for r in cells[(variant(s), t)]))
            print(f"  {t:11s} {name:18s} ρ = {spearman(xs, ys):+.2f} (p = {permutation_p(xs, ys, rng):.3f}, "
                  f"{len(pairs)} runs); paper ρ = {paper_rho:+.2f}; ours best to worst λo: "
                  + ", ".join(f"{s[0]:g}" for s in order))

    print("\n## Do the rows differ? Welch's one-way ANOVA per task; each row against Table I's PPO and RND (Welch)")
    table1 = load_summaries("table1")
    for t in TASKS:
        groups = {s: [deterministic_return(r) for r in cells[(variant(s), t)]] for s in settings}
        groups = {s: g for s, g in groups.items() if len(g) > 1}
        if len(groups) < 2:
            continue
        f, df1, df2, p = welch_anova(list(groups.values()))
        print(f"  {t:11s} ANOVA F = {f:.2f} (df = {df1}, {df2:.1f}), p = {p:.3g} over {len(groups)} rows")
        for s, g in groups.items():
            tests = []
            for baseline in ("ppo", "rnd"):
                theirs = [deterministic_return(r) for r in table1[(baseline, t)]]
                tt, df, pp = welch(g, theirs)
                tests.append(f"{baseline} {statistics.mean(theirs):.2f} (p = {pp:.3g}, t = {tt:+.2f})")
            print(f"    ({s[0]:g}, {s[1]:g}) {statistics.mean(g):6.2f}: " + "; ".join(tests))

    print("\n## Bonus-to-extrinsic ratio at the end (geometric mean of each run's last 10 points, then over seeds);")
    print("## then Spearman's ρ(ratio, return) over every run of the task, whatever its λ (permutation p)")
    for t in TASKS:
        line, pairs = [], []
        for s in settings:
            runs = cells[(variant(s), t)]
            per_run = [end_ratio(r) for r in runs]
            pairs += [(ratio, deterministic_return(r)) for ratio, r in zip(per_run, runs)]
            line.append(f"({s[0]:g}, {s[1]:g}) {geometric_mean(per_run):.3g}" if runs else f"({s[0]:g}, {s[1]:g}) —")
        print(f"  {t:11s} " + "; ".join(line))
        if len(pairs) > 2:
            xs, ys = zip(*pairs)
            print(f"  {'':11s} ρ(ratio, return) = {spearman(xs, ys):+.2f} (p = {permutation_p(xs, ys, rng):.3f}, "
                  f"{len(pairs)} runs)")


if __name__ == "__main__":
    main()
