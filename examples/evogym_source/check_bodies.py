"""Whether our simulator plays the grid's own bodies as EvoGym 2.0.0 does: each task's
hand-designed body (params/bodies/<task>_bot.json) gets whole episodes of seeded random actions
(uniform in [0.6, 1.6], a new draw every `--hold` steps) in real EvoGym and, through
`softmanip sim rollout --actions`, in ours; every step's reward is compared.

The reference rollouts in tests/data/evogym cover carry_bot for 100 steps; this covers the bodies
the learning results are trained with, for whole episodes. Catcher draws its layout from Python's
global `random` in EvoGym and from the reset seed in ours, so EvoGym is handed our layout.

    usage: .venv-evogym/bin/python examples/evogym_source/check_bodies.py [--tasks T,...]
           [--episodes N] [--hold K] [--softmanip target/release/softmanip]
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evogym.envs  # noqa: F401,E402  (registers the tasks)
from evogym.envs import manipulate  # noqa: E402
from evogym_source import load_body, task_body  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TASKS = ["Pusher-v0", "Carrier-v0", "Lifter-v0", "Catcher-v0", "Thrower-v0"]


def evogym_episode(task, body_path, actions, reset_seed, layout=None):
    body, connections = load_body(body_path)
    randint = manipulate.random.randint
    if layout is not None:
        # Catcher's random_init calls random.randint for x then y, at construction and at reset;
        # that is Python's global `random`, so it is put back once the layout is drawn.
        draws = iter(list(layout) * 2)
        manipulate.random.randint = lambda lo, hi: next(draws)
    try:
        env = gym.make(task, body=body, connections=connections)
        env.reset(seed=reset_seed)
    finally:
        manipulate.random.randint = randint
    rewards = []
    for a in actions:
        _, r, terminated, truncated, _ = env.step(np.array(a))
        rewards.append(float(r))
        if terminated or truncated:
            break
    env.close()
    return rewards


def our_episode(softmanip, task, body_path, actions, reset_seed):
    with tempfile.TemporaryDirectory() as tmp:
        act, out = Path(tmp) / "actions.json", Path(tmp) / "rollout.json"
        act.write_text(json.dumps({"actions": actions}))
        subprocess.run([softmanip, "sim", "rollout", "--task", task, "--body", str(body_path),
                        "--actions", str(act), "--seed", str(reset_seed), "--out", str(out)],
                       check=True, capture_output=True)
        return json.loads(out.read_text())


def catcher_layout(rollout):
    """(offset x, offset y) of our Catcher episode, from the package's first lower-left voxel."""
    xs, ys = rollout["package_points"][0]
    return round(min(xs) * 10) - 21, round(min(ys) * 10) - 41


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default=",".join(TASKS))
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--hold", type=int, default=1, help="steps each random action is held")
    p.add_argument("--steps", type=int, default=1000, help="actions drawn (the episode may end first)")
    p.add_argument("--softmanip", default=str(ROOT / "target" / "release" / "softmanip"))
    args = p.parse_args()
    print("| task | body | episode | steps | return EvoGym | return ours | first step apart by 1e-9 | largest gap, first 100 steps | largest gap |")
    print("|---|---|---|---|---|---|---|---|---|")
    worst = 0.0
    for task in args.tasks.split(","):
        body_path = task_body(task)
        name = body_path.stem
        n_act = sum(v in (3, 4) for row in json.loads(body_path.read_text())["body"] for v in row)
        for episode in range(args.episodes):
            rng = np.random.default_rng(episode)
            draws = rng.uniform(0.6, 1.6, size=(args.steps // args.hold + 1, n_act))
            actions = [draws[t // args.hold].tolist() for t in range(args.steps)]
            rollout = our_episode(args.softmanip, task, body_path, actions, episode)
            layout = catcher_layout(rollout) if task == "Catcher-v0" else None
            theirs = evogym_episode(task, body_path, actions, episode, layout)
            ours = rollout["reward"]
            if len(ours) != len(theirs):
                print(f"| {task} | {name} | {episode} | EvoGym {len(theirs)}, ours {len(ours)} steps | | | | | |")
                worst = float("inf")
                continue
            gaps = [abs(a - b) for a, b in zip(ours, theirs)]
            apart = next((k for k, g in enumerate(gaps) if g > 1e-9), None)
            worst = max(worst, max(gaps))
            print(f"| {task} | {name} | {episode} | {len(theirs)} | {sum(theirs):.10f} | {sum(ours):.10f} | "
                  f"{'none' if apart is None else apart} | {max(gaps[:100]):.1e} | {max(gaps):.1e} |", flush=True)
    print(f"\nlargest per-step reward gap over all episodes: {worst:.1e}")


if __name__ == "__main__":
    main()
