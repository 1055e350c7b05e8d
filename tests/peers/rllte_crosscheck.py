"""rllte-core 1.0.1's side of tests/integration/rllte.rs: builds rllte's intrinsic-reward modules
(PseudoCounts, RND, E3B, Disagreement, NGU) on a fake vectorised environment, loads the network
weights (and Adam state) our modules had at the start of each rollout, feeds them the same
observation/action/done sequence as RLeXplore's Stable-Baselines3 callback does (`watch` after every
step, `compute(samples, sync=True)` at the rollout's end, which also updates the module), and
prints rllte's raw bonuses, running std, scaled bonuses and how far its update moved the weights
from ours, as JSON.

    usage: .venv-rllte/bin/python rllte_crosscheck.py INPUT.json OUTPUT.json

Everything rllte computes is rllte's own code, with these interventions (each one named in the
output and in tests/integration/rllte.rs):
- always: the fake environment replays our warm-up observations, so rllte's own
  `init_normalization` (2,560 random-action steps) sees what our `warmup` saw; weights and Adam
  state are overwritten with ours at every rollout start; `DataLoader(shuffle=True)` is replaced by
  our module's minibatch order (read from its seeded RNG), so one update can be compared;
  the inverse-dynamics loss of PseudoCounts/E3B/NGU is the per-sample sum over action dimensions
  (rllte 1.0.1 multiplies a (batch x action_dim) loss by a (batch) mask, which raises for
  continuous actions; we follow the unmerged upstream fix); NGU gets `mrs` set on the instance
  (1.0.1's NGU reads `self.mrs` but never stores it).
- mode "aligned": samples carry our conventions (done flags of the step that ended an episode, the
  episode's final state as next observation); nothing of rllte's arithmetic is changed (its
  running statistics, RND's inputs and its warm-up blocks are what ours compute).
- mode "callback": samples exactly as RLeXplore's SB3 callback builds them:
  terminateds = truncateds = buffer.episode_starts, next_observations = the observations shifted by
  one step (the reset state after an episode end) with the env's last new_obs at the end.
- "sabotage" (negative controls the Rust test expects to fail): "pc-mean-per-step" moves
  PseudoCounts' distance mean after every step; "own-shuffle" lets rllte draw its own minibatch order.
"""

import contextlib
import json
import sys

import gymnasium as gym
import numpy as np
import rllte
import torch as th
from gymnasium import spaces
from torch import nn

import rllte.xplore.reward.disagreement as disagreement_mod
import rllte.xplore.reward.e3b as e3b_mod
import rllte.xplore.reward.pseudo_counts as pseudo_counts_mod
import rllte.xplore.reward.rnd as rnd_mod
from rllte.xplore.reward import E3B, NGU, RND, Disagreement, PseudoCounts

th.set_num_threads(1)


class ReplayEnv(gym.vector.VectorEnv):
    """A vectorised environment whose steps return recorded observations (our warm-up's next
    observations), from the first one again after every reset: rllte's `init_normalization` resets
    and steps it; nothing else does."""

    def __init__(self, n_envs, obs_dim, action_dim, warmup):
        super().__init__(
            n_envs,
            spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
            spaces.Box(-1.0, 1.0, (action_dim,), np.float32),
        )
        self.warmup = warmup  # (steps, n_envs, obs_dim) float32, or None
        self.cursor = 0
        self.steps_taken = []

    def reset(self, seed=None, options=None):
        self.cursor = 0
        self.steps_taken.append(0)
        obs = th.zeros((self.num_envs,) + self.single_observation_space.shape)
        return obs, {}

    def step(self, actions):
        assert self.warmup is not None, "rllte stepped an environment that has no warm-up"
        assert len(actions) == self.num_envs
        obs = th.from_numpy(self.warmup[self.cursor].copy())
        self.cursor += 1
        self.steps_taken[-1] += 1
        zeros = th.zeros(self.num_envs)
        return obs, zeros, zeros.bool(), zeros.bool(), {}


# ---- minibatch order ---------------------------------------------------------------------------
class OrderedLoader:
    """Stands in for `DataLoader(dataset, batch_size, shuffle=True)`: the same minibatches (default
    collate of a TensorDataset = the tensors indexed by the batch's rows), in our module's order."""

    queue = []  # one permutation per DataLoader rllte builds, in the order it builds them

    def __init__(self, dataset, batch_size, shuffle):
        assert shuffle
        order = OrderedLoader.queue.pop(0)
        n = len(dataset)
        assert sorted(order) == list(range(n)), "the order is not a permutation of the rollout"
        self.batches = [
            tuple(t[th.as_tensor(order[i : i + batch_size])] for t in dataset.tensors)
            for i in range(0, n, batch_size)
        ]

    def __iter__(self):
        return iter(self.batches)

    def __len__(self):
        return len(self.batches)


LOADER_MODULES = [pseudo_counts_mod, rnd_mod, e3b_mod, disagreement_mod]
_original_loader = {m: m.DataLoader for m in LOADER_MODULES}


@contextlib.contextmanager
def our_order(enabled):
    if enabled:
        for m in LOADER_MODULES:
            m.DataLoader = OrderedLoader
    try:
        yield
    finally:
        for m in LOADER_MODULES:
            m.DataLoader = _original_loader[m]


def per_sample_sum_mse(pred, target):
    """The upstream fix of the inverse-dynamics loss: per sample the sum of squared errors over
    action dimensions, so that rllte's `(loss * mask).sum() / max(mask.sum(), 1)` broadcasts."""
    return ((pred - target) ** 2).sum(dim=1)


# ---- building the modules and mapping our tensors onto theirs ----------------------------------
def build(kind, env):
    common = dict(device="cpu", beta=1.0, kappa=0.0)
    if kind == "pseudo-counts":
        irs = PseudoCounts(env, **common)
        irs.loss = per_sample_sum_mse
        return irs, {"total": irs}
    if kind == "rnd":
        irs = RND(env, **common)
        return irs, {"total": irs}
    if kind == "e3b":
        irs = E3B(env, **common)
        irs.im_loss = per_sample_sum_mse
        return irs, {"total": irs}
    if kind == "disagreement":
        irs = Disagreement(env, **common)
        return irs, {"total": irs}
    if kind == "ngu":
        irs = NGU(env, **common)
        # rllte 1.0.1's NGU.__init__ takes mrs=5.0 but never stores it; compute reads self.mrs.
        assert not hasattr(irs, "mrs")
        irs.mrs = 5.0
        rnd, pc = irs.rewards
        pc.loss = per_sample_sum_mse
        return irs, {"lifelong": rnd, "episodic": pc}
    raise ValueError(kind)


def linear_layers(seq):
    return [m for m in seq if isinstance(m, nn.Linear)]


def networks(kind, irs):
    """(our export prefix, rllte's linear layers in order, rllte's optimiser or None)."""
    if kind == "pseudo-counts":
        return [
            ("intrinsic.pseudo_counts.encoder", linear_layers(irs.encoder.encoder.trunk), irs.opt),
            ("intrinsic.pseudo_counts.head", linear_layers(irs.encoder.policy.trunk.trunk), irs.opt),
        ]
    if kind == "rnd":
        return [
            ("intrinsic.whole.target", linear_layers(irs.target.trunk), None),
            ("intrinsic.whole.predictor", linear_layers(irs.predictor.trunk), irs.opt),
        ]
    if kind == "e3b":
        return [
            ("intrinsic.e3b.encoder", linear_layers(irs.encoder.trunk), irs.encoder_opt),
            ("intrinsic.e3b.head", linear_layers(irs.im.trunk.trunk), irs.im_opt),
        ]
    if kind == "disagreement":
        nets = [("intrinsic.disagreement.encoder", linear_layers(irs.random_encoder.trunk), None)]
        for k, member in enumerate(irs.ensemble):
            nets.append((f"intrinsic.disagreement.member{k}", linear_layers(member.trunk.trunk), irs.opt[k]))
        return nets
    if kind == "ngu":
        rnd, pc = irs.rewards
        return [
            ("intrinsic.ngu.rnd.target", linear_layers(rnd.target.trunk), None),
            ("intrinsic.ngu.rnd.predictor", linear_layers(rnd.predictor.trunk), rnd.opt),
            ("intrinsic.pseudo_counts.encoder", linear_layers(pc.encoder.encoder.trunk), pc.opt),
            ("intrinsic.pseudo_counts.head", linear_layers(pc.encoder.policy.trunk.trunk), pc.opt),
        ]
    raise ValueError(kind)


def parameters(nets):
    for prefix, layers, opt in nets:
        for i, layer in enumerate(layers):
            for field in ("weight", "bias"):
                yield f"{prefix}.layer{i}.{field}", f"{prefix}.adam", f"layer{i}.{field}", getattr(layer, field), opt


def load(nets, snapshot, blob):
    """Our tensors (and Adam moments and step count) into rllte's layers and optimisers."""
    def tensor(name):
        entry = snapshot[name]
        n = int(np.prod(entry["shape"])) if entry["shape"] else 1
        return th.from_numpy(blob[entry["offset"] : entry["offset"] + n].copy()).view(entry["shape"])

    seen = set()
    for name, adam, var, p, opt in parameters(nets):
        assert tuple(snapshot[name]["shape"]) == tuple(p.shape), f"{name}: {snapshot[name]['shape']} vs {tuple(p.shape)}"
        with th.no_grad():
            p.copy_(tensor(name))
        seen.add(name)
        if opt is not None:
            step = int(round(float(tensor(f"{adam}.step").reshape(-1)[0])))
            if step == 0:
                opt.state.pop(p, None)
            else:
                opt.state[p] = {
                    "step": th.tensor(float(step), dtype=th.float32),
                    "exp_avg": tensor(f"{adam}.m.{var}").clone(),
                    "exp_avg_sq": tensor(f"{adam}.v.{var}").clone(),
                }
            seen.update({f"{adam}.step", f"{adam}.m.{var}", f"{adam}.v.{var}"})
    unused = set(snapshot) - seen
    assert not unused, f"our module exports tensors the mapping does not place: {sorted(unused)}"


def update_deviation(nets, before, after, blob):
    """How far rllte's updated parameters lie from ours after the same update: the largest
    |rllte - ours| and the largest step our update took, over all trained parameters."""
    def tensor(snapshot, name):
        entry = snapshot[name]
        n = int(np.prod(entry["shape"]))
        return th.from_numpy(blob[entry["offset"] : entry["offset"] + n].copy()).view(entry["shape"])

    worst, worst_name, largest_step = 0.0, None, 0.0
    for name, _, _, p, opt in parameters(nets):
        ours_after = tensor(after, name)
        dev = float((p.detach() - ours_after).abs().max())
        step = float((ours_after - tensor(before, name)).abs().max())
        largest_step = max(largest_step, step)
        if opt is None:
            assert dev == 0.0 and step == 0.0, f"frozen {name} moved"
        if dev > worst:
            worst, worst_name = dev, name
    return {"max_abs": worst, "max_step": largest_step, "worst": worst_name}


# ---- one case -----------------------------------------------------------------------------------
def run_case(data, blob, case):
    kind, mode, sabotage = case["module"], case["mode"], case.get("sabotage")
    # our sample conventions, or the SB3 callback's
    our_samples = {"aligned": True, "callback": False}[mode]
    n, d, a, T, R = data["n_envs"], data["obs_dim"], data["action_dim"], data["steps"], data["rollouts"]
    seq = data["sequence"]
    obs = np.asarray(seq["obs"], np.float32).reshape(R, T, n, d)
    actions = np.asarray(seq["actions"], np.float32).reshape(R, T, n, a)
    rewards = np.asarray(seq["rewards"], np.float32).reshape(R, T, n)
    dones = np.asarray(seq["dones"], bool).reshape(R, T, n)
    next_obs = np.asarray(seq["next_obs"], np.float32).reshape(R, T, n, d)
    final_obs = np.asarray(seq["final_obs"], np.float32).reshape(n, d)
    # SB3's view of the same run: new_obs is the reset state after an episode end (the next step's
    # observation), episode_starts[t] says obs[t] starts an episode (all True at the very start).
    flat_obs = np.concatenate([obs.reshape(R * T, n, d), final_obs[None]], axis=0)
    sb3_new_obs = flat_obs[1:].reshape(R, T, n, d)
    flat_dones = dones.reshape(R * T, n)
    episode_starts = np.concatenate([np.ones((1, n), bool), flat_dones[:-1]], axis=0).reshape(R, T, n)

    warmup = None
    if data.get("warmup_next_obs") is not None:
        warmup = np.asarray(data["warmup_next_obs"], np.float32).reshape(data["warmup_steps"], n, d)
    env = ReplayEnv(n, d, a, warmup)
    module = data["modules"][kind]
    out = {"module": kind, "mode": mode, "rollouts": []}
    with our_order(sabotage != "own-shuffle"):
        irs, parts = build(kind, env)
        # rllte's warm-up: 2,560 steps per constructor that normalises (NGU builds two such parts).
        out["warmup_steps_taken"] = env.steps_taken
        captured = {}
        for name, part in parts.items():
            original_scale = part.scale

            def scale(rewards, _s=original_scale, _name=name, _part=part):
                raw = rewards.clone()
                scaled = _s(rewards)
                captured[_name] = {
                    "raw": raw.reshape(-1).tolist(),
                    "scaled": scaled.reshape(-1).tolist(),
                    "std": float(_part.rwd_norm.std),
                }
                return scaled

            part.scale = scale
        if sabotage == "pc-mean-per-step":
            pc = parts["total"] if kind == "pseudo-counts" else parts["episodic"]
            original_watch = pc.watch

            def watch(*args, _w=original_watch, _pc=pc):
                before = len(_pc.squared_distances)
                _w(*args)
                new = _pc.squared_distances[before:]
                if new:
                    _pc.dist_rms.update(th.cat(new))

            pc.watch = watch
        nets = networks(kind, irs)
        for r in range(R):
            load(nets, module["snapshots"][r], blob)
            OrderedLoader.queue = [list(o) for o in module["orders"][r]]
            for t in range(T):
                step_next = next_obs[r, t] if our_samples else sb3_new_obs[r, t]
                done = th.as_tensor(dones[r, t])
                irs.watch(
                    th.as_tensor(obs[r, t]),
                    th.as_tensor(actions[r, t]),
                    th.as_tensor(rewards[r, t]),
                    done,
                    done,
                    th.as_tensor(step_next),
                )
            flags = dones[r] if our_samples else episode_starts[r]
            samples = dict(
                observations=th.as_tensor(obs[r]),
                actions=th.as_tensor(actions[r]),
                rewards=th.as_tensor(rewards[r]),
                terminateds=th.as_tensor(flags),
                truncateds=th.as_tensor(flags),
                next_observations=th.as_tensor(next_obs[r] if our_samples else sb3_new_obs[r]),
            )
            captured.clear()
            total = irs.compute(samples, sync=True)
            if sabotage != "own-shuffle":
                assert not OrderedLoader.queue, "rllte built fewer minibatch loaders than our module updated"
            out["rollouts"].append(
                {
                    "parts": dict(captured),
                    "total": th.as_tensor(total).reshape(-1).tolist(),
                    "update": update_deviation(nets, module["snapshots"][r], module["snapshots"][r + 1], blob),
                }
            )
    return out


def main():
    with open(sys.argv[1]) as fh:
        data = json.load(fh)
    blob = np.fromfile(data["weights_file"], dtype="<f4")
    results = []
    for case in data["cases"]:
        results.append(run_case(data, blob, case))
    import importlib.metadata as md

    versions = {p: md.version(p) for p in ("rllte-core", "torch", "gymnasium", "numpy")}
    with open(sys.argv[2], "w") as fh:
        json.dump({"versions": versions, "rllte_file": rllte.__file__, "cases": results}, fh)


if __name__ == "__main__":
    main()
