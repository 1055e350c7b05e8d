"""The same seed trained two ways: over DDS on real EvoGym (evogym_source.py) and in process on our
simulator (`softmanip train`). Plots their training curves side by side and prints, per update,
where the two runs' numbers part.

    usage: python compare.py EVOGYM_RUN OURS_RUN OUT.png
"""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def metrics(run):
    with open(f"{run}/metrics.jsonl") as f:
        return [json.loads(line) for line in f]


def curve(rows, key):
    return [(r["global_step"], r[key]) for r in rows if key in r]


def main(evogym_run, ours_run, out):
    evo, ours = metrics(evogym_run), metrics(ours_run)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    panels = [("charts/episodic_return", "training episode return (extrinsic)", False),
              ("charts/extrinsic_reward", "mean extrinsic reward per step", False),
              ("intrinsic/bonus_to_extrinsic", "bonus / extrinsic reward", True)]
    for ax, (key, title, log) in zip(axes, panels):
        for rows, label in [(evo, "real EvoGym 2.0.0 over DDS"), (ours, "our simulator, in process")]:
            points = curve(rows, key)
            ax.plot([p[0] for p in points], [p[1] for p in points], label=label)
        ax.set_title(title)
        ax.set_xlabel("environment step")
        if log:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle("Pusher-v0, pusher_bot, decomposed RND, seed 0")
    fig.tight_layout()
    fig.savefig(out, dpi=100)

    # Where the runs part: the first update whose numbers differ beyond rounding.
    report = {"updates": [len(evo), len(ours)], "first_update_apart": None, "per_update": []}
    for a, b in zip(evo, ours):
        row = {"update": a["update"]}
        for key in ["charts/extrinsic_reward", "losses/value_loss", "charts/episodic_return"]:
            if key in a and key in b:
                row[key] = [a[key], b[key]]
        report["per_update"].append(row)
        diff = abs(a["charts/extrinsic_reward"] - b["charts/extrinsic_reward"])
        scale = max(abs(a["charts/extrinsic_reward"]), abs(b["charts/extrinsic_reward"]), 1e-12)
        if report["first_update_apart"] is None and diff > 1e-6 * scale:
            report["first_update_apart"] = a["update"]

    def tail_mean(rows):
        values = [v for _, v in curve(rows, "charts/episodic_return")]
        tail = values[-max(1, len(values) // 10):]
        return sum(tail) / len(tail) if tail else None

    report["final_training_return"] = [tail_mean(evo), tail_mean(ours)]
    report["steps_per_s"] = [evo[-1].get("charts/SPS"), ours[-1].get("charts/SPS")]
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:4])
