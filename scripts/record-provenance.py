#!/usr/bin/env python3
"""Which machine trained each run summary of the paper's grids: docs/results/provenance.tsv.

  scripts/record-provenance.py MACHINE_ID [--watch SECONDS]

Gives every summary of table1/, table4/ and beta/ that has no row yet the machine MACHINE_ID (a
`scripts/machine-fingerprint.py` id; docs/results/machines.tsv describes it), and drops the rows
of summaries that are gone or were remade at another commit. A summary copied from another grid's
run ("same settings as GRID/RUN") gets that run's machine. `scripts/paper-grid.sh` runs it with
--watch beside the training, so a row names the machine that wrote the summary. A summary's bits
depend on the machine only through the CPU's code paths (machine-fingerprint.py says which).
"""
import argparse
import glob
import json
import os
import re
import time

RESULTS = "docs/results"
TABLE = f"{RESULTS}/provenance.tsv"
HEADER = ["grid", "run", "git_commit", "machine"]


def load_rows():
    if not os.path.exists(TABLE):
        return {}
    lines = open(TABLE).read().splitlines()
    rows = [dict(zip(HEADER, line.split("\t"))) for line in lines[1:] if line]
    return {(r["grid"], r["run"]): r for r in rows}


def summaries():
    for grid in ["table1", "table4", "beta"]:
        for path in sorted(glob.glob(f"{RESULTS}/{grid}/*.json")):
            try:
                yield json.load(open(path))
            except (OSError, json.JSONDecodeError):
                continue  # being written: the next pass takes it


def update(machine):
    rows, kept, added = load_rows(), {}, 0
    for s in summaries():
        key, commit = (s["grid"], s["run"]), s.get("git_commit", "")[:7]
        old = rows.get(key)
        if old and old["git_commit"] == commit:
            kept[key] = old
            continue
        origin = re.match(r"same settings as ([^/ ]+)/([^ ]+)", s.get("source", ""))
        made_on = machine
        if origin and (origin[1], origin[2]) in kept:
            made_on = kept[(origin[1], origin[2])]["machine"]
        kept[key] = {"grid": key[0], "run": key[1], "git_commit": commit, "machine": made_on}
        added += 1
    if added or len(kept) != len(rows):
        tmp = f"{TABLE}.tmp"
        with open(tmp, "w") as f:
            f.write("\t".join(HEADER) + "\n")
            for key in sorted(kept):
                f.write("\t".join(kept[key][h] for h in HEADER) + "\n")
        os.replace(tmp, TABLE)
    return added


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("machine")
    parser.add_argument("--watch", type=float, help="repeat every this many seconds")
    args = parser.parse_args()
    while True:
        added = update(args.machine)
        if added:
            print(f"record-provenance: {added} summaries attributed to machine {args.machine}")
        if not args.watch:
            break
        time.sleep(args.watch)


if __name__ == "__main__":
    main()
