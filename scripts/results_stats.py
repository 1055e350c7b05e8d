"""What the results scripts share: the summaries, the paper's tables (read from
crates/experiment/src/paper.rs, the numbers the Rust report prints beside ours) and the few
statistics the report does not print (Welch's test on other measures, rank correlations)."""

import glob
import json
import math
import re
import statistics
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASKS = ["Pusher-v0", "Carrier-v0", "Lifter-v0", "Catcher-v0", "Thrower-v0"]
PERMUTATIONS = 10_000
PAIR = r"\((-?[\d.]+),\s*(-?[\d.]+)\)"


def paper_source():
    return (ROOT / "crates/experiment/src/paper.rs").read_text()


def paper_table1():
    """{method: (display name, [(mean, std) per task])} from crates/experiment/src/paper.rs, in its order."""
    src = paper_source()
    block = src[src.index("pub const TABLE1"):src.index("pub const TABLE4")]
    rows = re.finditer(r'\(\s*"([a-z0-9-]+)",\s*"([^"]*)",\s*\[(.*?)\],\s*\)', block, re.S)
    return {m[1]: (m[2], [(float(a), float(b)) for a, b in re.findall(PAIR, m[3])]) for m in rows}


def paper_table4():
    """{(λo, λr): [(mean, std) per task]} from crates/experiment/src/paper.rs, in its order."""
    src = paper_source()
    block = src[src.index("pub const TABLE4"):src.index("pub const PAPER_SEEDS")]
    rows = re.finditer(r"\(\s*" + PAIR + r",\s*\[(.*?)\],\s*\)", block, re.S)
    return {(float(m[1]), float(m[2])): [(float(a), float(b)) for a, b in re.findall(PAIR, m[3])] for m in rows}


def variant_or_method(summary):
    return summary["variant"] or summary["method"]


def load_summaries(grid, max_seed=None, row=variant_or_method):
    """docs/results/<grid>/*.json grouped by (row(summary), task), in seed order; row defaults to
    the variant or, without one, the method."""
    cells = defaultdict(list)
    for path in sorted(glob.glob(str(ROOT / f"docs/results/{grid}/*.json"))):
        s = json.loads(Path(path).read_text())
        if max_seed is None or s["seed"] <= max_seed:
            cells[(row(s), s["task"])].append(s)
    for runs in cells.values():
        runs.sort(key=lambda s: s["seed"])
    return cells


def deterministic_return(run):
    return run["eval"]["mean_return"]


def mean_return(runs):
    return sum(map(deterministic_return, runs)) / len(runs)


def print_quoted_table(first_column, rows, cells):
    """The table the results page quotes: ours as mean ± sample std, the paper's mean in brackets,
    the best mean per task in bold. rows: [(label, cell key, the paper's (mean, std) per task)]."""
    seeds = sorted({len(runs) for runs in cells.values()})
    print(f"## The table (mean ± sample std over n = {'/'.join(map(str, seeds))} seeds, the paper's mean in brackets)")
    print(f"| {first_column} | " + " | ".join(TASKS) + " |")
    print("|---" * (len(TASKS) + 1) + "|")
    best = {t: max((mean_return(cells[(key, t)]) for _, key, _ in rows if cells[(key, t)]), default=None)
            for t in TASKS}
    for label, key, paper in rows:
        row = []
        for i, t in enumerate(TASKS):
            runs = cells[(key, t)]
            if not runs:
                row.append("—")
                continue
            o = mean_return(runs)
            spread = statistics.stdev(map(deterministic_return, runs)) if len(runs) > 1 else math.nan
            text = f"{o:.2f} ± {spread:.2f}"
            row.append((f"**{text}**" if o == best[t] else text) + f" ({paper[i][0]:.2f})")
        print(f"| {label} | " + " | ".join(row) + " |")
    print()


def print_against_paper(rows, cells, key_width):
    """How many cells lie within one paper std, and the others, furthest first (rows as above)."""
    print("## Ours against the paper (ours − paper, in the paper's std)")
    gaps = [(key, t, mean_return(cells[(key, t)]), paper[i]) for _, key, paper in rows for i, t in enumerate(TASKS)
            if cells[(key, t)]]
    within = sum(abs(o - pm) <= ps for _, _, o, (pm, ps) in gaps)
    print(f"{within} of {len(gaps)} cells within one paper std")
    for key, t, o, (pm, ps) in sorted(gaps, key=lambda g: -abs(g[2] - g[3][0]) / g[3][1]):
        if abs(o - pm) > ps:
            print(f"  {key:{key_width}s} {t:11s} ours {o:6.2f} paper {pm:6.2f} ± {ps:.2f}: {(o - pm) / ps:+.1f} std")


def geometric_mean(xs):
    xs = [x for x in xs if x > 0]
    return math.exp(sum(map(math.log, xs)) / len(xs)) if xs else float("nan")


def end_ratio(run):
    """A run's bonus-to-extrinsic ratio at the end: the geometric mean of its last 10 points."""
    return geometric_mean([v for _, v in run["diagnostics"]["intrinsic/bonus_to_extrinsic"][-10:]])


def ranks(values):
    """Ranks from 0, ties given the mean of the ranks they span."""
    order = sorted(range(len(values)), key=lambda i: values[i])
    out = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in order[i:j + 1]:
            out[k] = (i + j) / 2
        i = j + 1
    return out


def spearman(a, b):
    """Spearman's ρ: Pearson's correlation of the ranks (ties allowed)."""
    return statistics.correlation(ranks(a), ranks(b))


def permutation_p(xs, ys, rng, permutations=PERMUTATIONS):
    """Two-sided p of Spearman's ρ(xs, ys): the share of shuffles of ys whose |ρ| reaches the observed."""
    rx, ry = ranks(xs), ranks(ys)
    observed = abs(statistics.correlation(rx, ry))
    hits = 0
    for _ in range(permutations):
        rng.shuffle(ry)
        hits += abs(statistics.correlation(rx, ry)) >= observed - 1e-12
    return (hits + 1) / (permutations + 1)


def student_t_two_sided(t, df):
    """P(|T| >= |t|) for Student's t with df degrees of freedom."""
    return regularized_incomplete_beta(df / 2, 0.5, df / (df + t * t))


def f_upper_tail(f, df1, df2):
    """P(F >= f) for Fisher's F with (df1, df2) degrees of freedom."""
    return regularized_incomplete_beta(df2 / 2, df1 / 2, df2 / (df2 + df1 * f))


def regularized_incomplete_beta(a, b, x):
    """I_x(a, b), by its continued fraction (Lentz's method)."""
    if x <= 0 or x >= 1:
        return float(x >= 1)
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
    """(t, df, two-sided p) of Welch's unequal-variance t-test, as table1.md computes it; None when
    neither sample varies (as the Rust report's welch_t_test: t would be 0/0 or infinite)."""
    vx, vy = statistics.variance(xs) / len(xs), statistics.variance(ys) / len(ys)
    if vx + vy == 0:
        return None
    t = (statistics.mean(xs) - statistics.mean(ys)) / math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx * vx / (len(xs) - 1) + vy * vy / (len(ys) - 1))
    return t, df, student_t_two_sided(t, df)


def welch_anova(groups):
    """(F, df1, df2, p) of Welch's one-way ANOVA (no equal-variance assumption), as the reports compute it."""
    k = len(groups)
    weights = [len(g) / statistics.variance(g) for g in groups]
    total = sum(weights)
    grand = sum(w * statistics.mean(g) for w, g in zip(weights, groups)) / total
    between = sum(w * (statistics.mean(g) - grand) ** 2 for w, g in zip(weights, groups)) / (k - 1)
    spread = sum((1 - w / total) ** 2 / (len(g) - 1) for w, g in zip(weights, groups))
    f = between / (1 + 2 * (k - 2) / (k * k - 1) * spread)
    df2 = (k * k - 1) / (3 * spread)
    return f, k - 1, df2, f_upper_tail(f, k - 1, df2)


def final_training_return(run):
    """The curve's mean over the last 10 % of its steps (report.rs's final_training_return)."""
    last = run["curve"][-1][0]
    tail = [r for step, r in run["curve"] if step >= 0.9 * last]
    return sum(tail) / len(tail)
