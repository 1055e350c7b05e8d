"""The paper's own stack on real EvoGym, for cross-checking what our runs show: Stable-Baselines3's
PPO with its defaults, an rllte-core 1.0.1 intrinsic-reward module, and the bonus applied as
RLeXplore's SB3 callback applies it (watched every step; at each rollout's end computed once over
the buffer and added, undiscounted, to the advantages and returns SB3 has already made from the
extrinsic reward; docs/intrinsic.md). Actions are the policy's [-1, 1], rescaled onto EvoGym's
[0.6, 1.6] as the paper's setup and our trainer do. Writes one JSON line per rollout: steps, the
policy's action std, the mean training return of SB3's last 100 episodes (our runs keep 20, so this
curve lags ours by about 40 episodes) and the bonus-to-extrinsic ratio;
then one line with the final deterministic evaluation return. `--method ppo` trains without a bonus.

Needs EvoGym 2.0.0, stable-baselines3, torch and rllte-core 1.0.1 in one Python 3.10 venv:
`examples/evogym_source/setup-sb3.sh` makes .venv-sb3. Not part of the test suite.

    usage: .venv-sb3/bin/python examples/evogym_source/sb3_rllte.py --task Pusher-v0 --method disagreement --steps 600000 --seed 0 \\
               --out metrics.jsonl
"""

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium.wrappers import RescaleAction
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evogym.envs  # noqa: F401,E402  (registers the tasks)
from evogym_source import load_body, task_body  # noqa: E402


class BonusAfterGae(BaseCallback):
    """RLeXplore's order of operations, in our words: `watch` every transition, and once the
    rollout is full (SB3 has run GAE on the extrinsic reward by then) `compute` the bonus over the
    whole buffer and add it to both the advantages and the returns."""

    def __init__(self, module, out):
        super().__init__()
        self.module, self.out, self.started = module, out, time.time()

    def _on_step(self):
        if self.module is None:
            return True
        obs = th.as_tensor(self.locals["obs_tensor"])
        as_t = lambda key: th.as_tensor(self.locals[key])  # noqa: E731
        dones = as_t("dones")
        self.module.watch(obs, as_t("actions"), as_t("rewards"), dones, dones, as_t("new_obs"))
        return True

    def _on_rollout_end(self):
        buf = self.model.rollout_buffer
        bonus = np.zeros_like(buf.rewards)
        if self.module is not None:
            obs = th.as_tensor(buf.observations)
            next_obs = obs.clone()
            next_obs[:-1] = obs[1:]
            next_obs[-1] = th.as_tensor(self.locals["new_obs"])
            starts = th.as_tensor(buf.episode_starts)
            samples = dict(observations=obs, actions=th.as_tensor(buf.actions),
                           rewards=th.as_tensor(buf.rewards), terminateds=starts, truncateds=starts,
                           next_observations=next_obs)
            bonus = self.module.compute(samples=samples, sync=True).cpu().numpy()
            buf.advantages += bonus
            buf.returns += bonus
        episodes = [e["r"] for e in self.model.ep_info_buffer]
        row = {
            "global_step": int(self.num_timesteps),
            "action_std": float(th.exp(self.model.policy.log_std.detach()).mean()),
            "recent_return": float(np.mean(episodes)) if episodes else None,
            "bonus_to_extrinsic": float(np.abs(bonus).mean() / max(np.abs(buf.rewards).mean(), 1e-12)),
            "wall_s": round(time.time() - self.started, 1),
        }
        self.out.write(json.dumps(row) + "\n")
        self.out.flush()
        print(json.dumps(row), flush=True)


def make_env(task, body_path):
    body, connections = load_body(body_path)
    return Monitor(RescaleAction(gym.make(task, body=body, connections=connections), -1.0, 1.0))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="Pusher-v0")
    p.add_argument("--body", help="body file (default: params/bodies/<task>_bot.json)")
    p.add_argument("--method", default="disagreement", choices=["ppo", "disagreement", "rnd", "e3b", "pseudo-counts"])
    p.add_argument("--steps", type=int, default=600_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    th.set_num_threads(1)
    # rllte builds its networks and draws its warm-up actions before SB3 seeds anything: seed first.
    th.manual_seed(args.seed)
    np.random.seed(args.seed)
    body = args.body or str(task_body(args.task))
    env = DummyVecEnv([lambda: make_env(args.task, body)])
    env.seed(args.seed)
    env.action_space.seed(args.seed)
    from rllte.xplore.reward import E3B, RND, Disagreement, PseudoCounts
    modules = {"disagreement": Disagreement, "rnd": RND, "e3b": E3B, "pseudo-counts": PseudoCounts}
    module = modules[args.method](env) if args.method in modules else None
    model = PPO("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
    with open(args.out, "w") as out:
        model.learn(total_timesteps=args.steps, callback=BonusAfterGae(module, out))
        # The final deterministic evaluation, as our summaries keep it: one episode from reset.
        evaluation = make_env(args.task, body)
        obs, _ = evaluation.reset(seed=0)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = evaluation.step(action)
            total, done = total + float(reward), terminated or truncated
        out.write(json.dumps({"eval_deterministic_return": total}) + "\n")
        print(json.dumps({"eval_deterministic_return": total}), flush=True)


if __name__ == "__main__":
    main()
