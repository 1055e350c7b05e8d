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
import glob
import json
import math
import re
import statistics
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["Pusher-v0", "Carrier-v0", "Lifter-v0", "Catcher-v0", "Thrower-v0"]
WITH_BONUS = ["decomposed-rnd", "rnd", "pseudo-counts", "ngu", "e3b", "disagreement"]


def paper_table1():
    """{method: (display name, [(mean, std) per task])} from crates/experiment/src/paper.rs, in its order."""
    src = (ROOT / "crates/experiment/src/paper.rs").read_text()
    block = src[src.index("pub const TABLE1"):src.index("pub const TABLE4")]
    rows = re.finditer(r'\(\s*"([a-z0-9-]+)",\s*"([^"]*)",\s*\[(.*?)\],\s*\)', block, re.S)
    return {m[1]: (m[2], [(float(a), float(b)) for a, b in re.findall(r"\((-?[\d.]+),\s*(-?[\d.]+)\)", m[3])])
            for m in rows}


def geometric_mean(xs):
    xs = [x for x in xs if x > 0]
    return math.exp(sum(map(math.log, xs)) / len(xs)) if xs else float("nan")


def ranks(values):
    order = sorted(range(len(values)), key=lambda i: values[i])
    out = [0] * len(values)
    for rank, i in enumerate(order):
        out[i] = rank
    return out


def spearman(a, b):
    ra, rb, n = ranks(a), ranks(b), len(a)
    return 1 - 6 * sum((x - y) ** 2 for x, y in zip(ra, rb)) / (n * (n * n - 1))


def student_t_two_sided(t, df):
    """P(|T| >= |t|) for Student's t with df degrees of freedom: the regularised incomplete beta
    I_x(df/2, 1/2) at x = df / (df + t²), by its continued fraction (Lentz's method)."""
    a, b, x = df / 2, 0.5, df / (df + t * t)
    if x >= (a + 1) / (a + b + 2):  # the fraction converges fast only below this; use the symmetry
        return 1 - incomplete_beta_fraction(b, a, 1 - x)
    return incomplete_beta_fraction(a, b, x)


def incomplete_beta_fraction(a, b, x):
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)) / a
    tiny, c, d = 1e-300, 1.0, 1.0 - (a + b) * x / (a + 1)
    d = 1 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 500):
        for numerator in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                          -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1 + numerator * d
            d = 1 / (d if abs(d) > tiny else tiny)
            c = 1 + numerator / (c if abs(c) > tiny else tiny)
            h *= d * c
        if abs(d * c - 1) < 1e-15:
            break
    return front * h


def welch(xs, ys):
    """(t, df, two-sided p) of Welch's unequal-variance t-test, as table1.md computes it."""
    vx, vy = statistics.variance(xs) / len(xs), statistics.variance(ys) / len(ys)
    t = (statistics.mean(xs) - statistics.mean(ys)) / math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx * vx / (len(xs) - 1) + vy * vy / (len(ys) - 1))
    return t, df, student_t_two_sided(t, df)


def final_training_return(run):
    """The curve's mean over the last 10 % of its steps (report.rs's final_training_return)."""
    last = run["curve"][-1][0]
    tail = [r for step, r in run["curve"] if step >= 0.9 * last]
    return sum(tail) / len(tail)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--max-seed", type=int, default=None)
    args = p.parse_args()
    cells = defaultdict(list)
    for path in glob.glob(str(ROOT / "docs/results/table1/*.json")):
        s = json.loads(Path(path).read_text())
        if args.max_seed is None or s["seed"] <= args.max_seed:
            cells[(s["method"], s["task"])].append(s)
    table = paper_table1()
    names = {m: name for m, (name, _) in table.items()}
    paper = {m: values for m, (_, values) in table.items()}
    mean = lambda runs: sum(r["eval"]["mean_return"] for r in runs) / len(runs)  # noqa: E731

    seeds = sorted({len(runs) for runs in cells.values()})
    print(f"## The table (mean ± sample std over n = {'/'.join(map(str, seeds))} seeds, the paper's mean in brackets)")
    print("| method | " + " | ".join(TASKS) + " |")
    print("|---" * (len(TASKS) + 1) + "|")
    best = {t: max((mean(cells[(m, t)]) for m in paper if cells[(m, t)]), default=None) for t in TASKS}
    for m in paper:
        row = []
        for i, t in enumerate(TASKS):
            runs = cells[(m, t)]
            if not runs:
                row.append("—")
                continue
            o = mean(runs)
            spread = statistics.stdev(r["eval"]["mean_return"] for r in runs) if len(runs) > 1 else math.nan
            text = f"{o:.2f} ± {spread:.2f}"
            row.append((f"**{text}**" if o == best[t] else text) + f" ({paper[m][i][0]:.2f})")
        print(f"| {names[m]} | " + " | ".join(row) + " |")
    print()

    print("## Ours against the paper (ours − paper, in the paper's std)")
    gaps = [(m, t, mean(cells[(m, t)]), paper[m][i]) for m in paper for i, t in enumerate(TASKS) if cells[(m, t)]]
    within = sum(abs(o - pm) <= ps for _, _, o, (pm, ps) in gaps)
    print(f"{within} of {len(gaps)} cells within one paper std")
    for m, t, o, (pm, ps) in sorted(gaps, key=lambda g: -abs(g[2] - g[3][0]) / g[3][1]):
        if abs(o - pm) > ps:
            print(f"  {m:15s} {t:11s} ours {o:6.2f} paper {pm:6.2f} ± {ps:.2f}: {(o - pm) / ps:+.1f} std")

    print("\n## Bonus-to-extrinsic ratio at the end (geometric mean of each run's last 10 points, then over seeds)")
    for t in TASKS:
        ratios, returns, line = [0.0], [mean(cells[("ppo", t)])], []
        for m in WITH_BONUS:
            runs = cells[(m, t)]
            per_run = [geometric_mean([v for _, v in r["diagnostics"]["intrinsic/bonus_to_extrinsic"][-10:]]) for r in runs]
            ratios.append(geometric_mean(per_run))
            returns.append(mean(runs))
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
