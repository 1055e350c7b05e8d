#!/usr/bin/env python3
"""The figures docs/results/README.md quotes beside beta.md: the two questions of the β study,
answered from its summaries and Table I's (β = 1 is Table I's setting, taken on the β study's
seeds so that every β has the same seeds).
  1. Does any β make RND or decomposed RND beat PPO (Table I, all its seeds)? Welch per cell, on
     the deterministic evaluation and on the two many-episode measures.
  2. Does decomposed RND keep its margin over whole-state RND as β falls? The margin at each β
     (Welch), and whether it changes between β = 1 and each smaller β: the contrast
     (D₁ − R₁) − (D_β − R_β) of four independent means, tested with Welch–Satterthwaite df.
Also the rank correlation between β and the return per method (ρ over every run, permutation p)
and the bonus-to-extrinsic ratio at the end at each β.

    usage: scripts/beta-diagnostics.py [--max-seed N]   (default: every seed)
"""

import argparse
import math
import random
import statistics

from results_stats import (PERMUTATIONS, TASKS, deterministic_return, end_ratio, final_training_return,
                           geometric_mean, load_summaries, permutation_p, spearman, student_t_two_sided, welch)

METHODS = {"rnd": "RND", "decomposed-rnd": "Decomposed RND"}
BETAS = [1.0, 0.1, 0.01]
MEASURES = {
    "deterministic eval": deterministic_return,
    "stochastic eval": lambda r: r["eval_stochastic"]["mean_return"],
    "training return": final_training_return,
}


def method_and_variant(summary):
    return summary["method"], summary["variant"]


def welch_contrast(groups, weights):
    """(estimate, t, df, two-sided p) of Σ wᵢ·mean(gᵢ) over independent groups, Welch–Satterthwaite df;
    t, df and p are None when no group varies."""
    parts = [w * w * statistics.variance(g) / len(g) for g, w in zip(groups, weights)]
    estimate = sum(w * statistics.mean(g) for g, w in zip(groups, weights))
    if sum(parts) == 0:
        return estimate, None, None, None
    se = math.sqrt(sum(parts))
    df = sum(parts) ** 2 / sum(v * v / (len(g) - 1) for v, g in zip(parts, groups))
    t = estimate / se
    return estimate, t, df, student_t_two_sided(t, df)


def spread(xs):
    return f"{statistics.mean(xs):.2f} ± {statistics.stdev(xs):.2f}" if len(xs) > 1 else f"{xs[0]:.2f}"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--max-seed", type=int, default=None)
    args = p.parse_args()
    beta = load_summaries("beta", args.max_seed, method_and_variant)
    table1 = load_summaries("table1", None, method_and_variant)
    seeds = sorted({r["seed"] for runs in beta.values() for r in runs})
    if not seeds:
        raise SystemExit("no β study summaries in docs/results/beta yet")

    def runs(method, b, task):
        if b == 1.0:  # Table I's setting, on the β study's seeds only
            return [r for r in table1[((method, ""), task)] if r["seed"] in seeds]
        return beta[((method, f"beta{b:g}"), task)]

    ppo = {t: table1[(("ppo", ""), t)] for t in TASKS}
    print(f"## The table: deterministic evaluation, mean ± sample std over seeds {seeds[0]}–{seeds[-1]} "
          f"(β = 1 from Table I on those seeds; PPO: Table I's {len(ppo[TASKS[0]])} seeds)")
    print("| method | β | " + " | ".join(TASKS) + " |")
    print("|---" * (len(TASKS) + 2) + "|")
    print("| PPO | — | " + " | ".join(spread([deterministic_return(r) for r in ppo[t]]) for t in TASKS) + " |")
    for m, name in METHODS.items():
        for b in BETAS:
            cells = [[deterministic_return(r) for r in runs(m, b, t)] for t in TASKS]
            print(f"| {name} | {b:g} | " + " | ".join(spread(c) if c else "—" for c in cells) + " |")

    print("\n## 1. Against PPO, on each measure (Welch, two-sided; t > 0: above PPO)")
    for t in TASKS:
        base = {name: [measure(r) for r in ppo[t]] for name, measure in MEASURES.items()}
        print(f"  {t}: PPO " + ", ".join(f"{name} {statistics.mean(v):.2f}" for name, v in base.items()))
        for m in METHODS:
            for b in BETAS:
                line = []
                for name, measure in MEASURES.items():
                    ours = [measure(r) for r in runs(m, b, t)]
                    if len(ours) > 1:
                        tt, _, pp = welch(ours, base[name])  # PPO's ten seeds always spread
                        line.append(f"{name} {statistics.mean(ours):.2f} (p = {pp:.3g}, t = {tt:+.2f})")
                if line:
                    print(f"    {m:15s} β = {b:<5g} " + "; ".join(line))

    print("\n## 2. Decomposed RND's margin over RND at each β (Welch), and below β = 1 the change of the margin")
    print("##    from β = 1 to that β: (D₁ − R₁) − (D_β − R_β), > 0 when the margin shrinks as β falls")
    for t in TASKS:
        print(f"  {t}")
        for name, measure in MEASURES.items():
            groups = {(m, b): [measure(r) for r in runs(m, b, t)] for m in METHODS for b in BETAS}
            line = []
            for b in BETAS:
                d, r = groups[("decomposed-rnd", b)], groups[("rnd", b)]
                if len(d) < 2 or len(r) < 2:
                    continue
                test = welch(d, r)
                significance = f"p = {test[2]:.3g}" if test else "no spread on either side"
                text = f"β = {b:g}: {statistics.mean(d) - statistics.mean(r):+.2f} ({significance})"
                if b != 1.0:
                    four = [groups[("decomposed-rnd", 1.0)], groups[("rnd", 1.0)], d, r]
                    change, _, cdf, cp = welch_contrast(four, [1, -1, -1, 1])
                    text += (f" change {change:+.2f} (p = {cp:.3g}, df = {cdf:.1f})" if cp is not None
                             else f" change {change:+.2f} (no spread in any of the four)")
                line.append(text)
            print(f"    {name:18s} " + "; ".join(line))

    print(f"\n## Does β order the returns? Spearman's ρ(β, return) over every run, p from {PERMUTATIONS} shuffles")
    rng = random.Random(0)
    for t in TASKS:
        for m in METHODS:
            for name, measure in MEASURES.items():
                pairs = [(b, measure(r)) for b in BETAS for r in runs(m, b, t)]
                if len({b for b, _ in pairs}) < 2:
                    continue
                xs, ys = zip(*pairs)
                print(f"  {t:11s} {m:15s} {name:18s} ρ = {spearman(xs, ys):+.2f} "
                      f"(p = {permutation_p(xs, ys, rng):.3f}, {len(pairs)} runs)")

    print("\n## Bonus-to-extrinsic ratio at the end (geometric mean of each run's last 10 points, then over seeds)")
    for t in TASKS:
        line = []
        for m in METHODS:
            for b in BETAS:
                per_run = [end_ratio(r) for r in runs(m, b, t)]
                line.append(f"{m} β={b:g} {geometric_mean(per_run):.3g}" if per_run else f"{m} β={b:g} —")
        print(f"  {t:11s} " + "; ".join(line))

    print("\n## One curve for both methods? Spearman's ρ(end ratio, return) over the 30 runs of a task, both methods")
    print("## and every β pooled (permutation p), and the best run of each cell")
    for t in TASKS:
        pooled = [r for m in METHODS for b in BETAS for r in runs(m, b, t)]
        ratios = [end_ratio(r) for r in pooled]
        line = []
        for name, measure in MEASURES.items():
            returns = [measure(r) for r in pooled]
            line.append(f"{name} ρ = {spearman(ratios, returns):+.2f} (p = {permutation_p(ratios, returns, rng):.3f})")
        best = [f"{m} β={b:g} {max(deterministic_return(r) for r in runs(m, b, t)):.2f}" for m in METHODS for b in BETAS]
        print(f"  {t:11s} " + "; ".join(line) + f" ({len(pooled)} runs)\n              best: " + ", ".join(best))


if __name__ == "__main__":
    main()
