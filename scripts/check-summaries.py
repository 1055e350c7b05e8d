#!/usr/bin/env python3
"""Which committed Table I summaries does a softmanip binary reproduce?

Retrains each summary's run (task, body, method, seed, default parameters) for the first STEPS
steps and compares what the summary kept of those steps (its curve, charts/recent_return, and its
diagnostics, 4 significant digits) with the new metrics. A summary whose start differs came from
code that computes differently from this binary, so a cell mixing it with this binary's runs would
average two implementations.

  scripts/check-summaries.py BINARY [STEPS] [METHOD ...] [--seed N ...]
      (default 32768 steps, every method, every seed)

Exits with status 1 when a checked summary differs: `scripts/paper-grid.sh` runs it on every new
machine before training there.
"""
import argparse
import collections
import glob
import json
import shutil
import subprocess
import sys
import tempfile

parser = argparse.ArgumentParser()
parser.add_argument("binary")
parser.add_argument("steps", nargs="?", type=int, default=32768)
parser.add_argument("methods", nargs="*")
parser.add_argument("--seed", type=int, action="append", help="only these seeds")
args = parser.parse_args()
binary, steps, methods = args.binary, args.steps, set(args.methods)
work = tempfile.mkdtemp(prefix="softmanip-check-")
verdicts = collections.defaultdict(list)
for path in sorted(glob.glob("docs/results/table1/*.json")):
    s = json.load(open(path))
    if methods and s["method"] not in methods or args.seed and s["seed"] not in args.seed:
        continue
    out = f"{work}/{s['run']}"
    subprocess.run([binary, "train", "--task", s["task"], "--body", s["config"]["body"],
                    "--method", s["method"], "--seed", str(s["seed"]), "--steps", str(steps),
                    "--out", out, "--quiet"], check=True, capture_output=True)
    lines = {}
    for line in open(f"{out}/metrics.jsonl"):
        m = json.loads(line)
        lines[m["global_step"]] = m
    checked = same = 0
    for step, value in s["curve"]:
        if "charts/recent_return" in lines.get(step, {}):
            checked += 1
            same += lines[step]["charts/recent_return"] == value
    for key, points in s.get("diagnostics", {}).items():
        for step, value in points:
            if key in lines.get(step, {}):
                checked += 1
                same += float(f"{lines[step][key]:.4g}") == value
    verdict = "unchecked" if not checked else "same" if same == checked else "different"
    verdicts[(s["method"], s["git_commit"][:7])].append((s["run"], verdict))
    shutil.rmtree(out)
shutil.rmtree(work)
for (method, commit), runs in sorted(verdicts.items()):
    counts = collections.Counter(v for _, v in runs)
    print(f"{method:15} {commit}  " + ", ".join(f"{n} {v}" for v, n in sorted(counts.items()))
          + "".join(f"\n    {run}: {v}" for run, v in runs if v != "same"))
sys.exit(any(v == "different" for runs in verdicts.values() for _, v in runs))
