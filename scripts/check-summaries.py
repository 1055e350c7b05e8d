#!/usr/bin/env python3
"""Which committed Table I summaries does a softmanip binary reproduce?

Retrains each summary's run (task, body, method, seed, default parameters) for the first STEPS
steps and compares what the summary kept of those steps (its curve, charts/recent_return, and its
diagnostics, 4 significant digits) with the new metrics. A summary whose start differs came from
code that computes differently from this binary, so a cell mixing it with this binary's runs would
average two implementations.

  scripts/check-summaries.py BINARY [STEPS] [METHOD ...]   (default 32768 steps, every method)
"""
import collections
import glob
import json
import shutil
import subprocess
import sys
import tempfile

binary = sys.argv[1]
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 32768
methods = set(sys.argv[3:])
work = tempfile.mkdtemp(prefix="softmanip-check-")
verdicts = collections.defaultdict(list)
for path in sorted(glob.glob("docs/results/table1/*.json")):
    s = json.load(open(path))
    if methods and s["method"] not in methods:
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
