"""Real EvoGym 2.0.0 as a softmanip state source, in place of the simulator node.

It steps an EvoGym task with one of our body files and speaks the simulator node's lockstep
protocol over Cyclone DDS (docs/state-sources.md): it publishes `robot/state`, `object/state` (point
positions and velocities, centres of mass, the package's orientation, and the observation's robot
and object blocks as `features`) and `step/outcome` (EvoGym's reward and episode ends), and steps
once per `robot/command`. The intrinsic-reward, PPO agent and recorder nodes run on it unchanged.

    usage: python evogym_source.py --task Pusher-v0 [--body params/bodies/pusher_bot.json]
           [--namespace /] [--steps N] [--seed 0] [--softmanip target/release/softmanip]

Run it from the repository root with examples/evogym_source/setup.sh's venv, beside the nodes
(examples/evogym_source/evogym.launch.yaml). It ends after `--steps` commands (default: when no
command has come for 60 s).
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
# The Python DDS types of softmanip_msgs, built from msgs/msg/*.msg (the peer tests use them too).
sys.path.insert(0, str(ROOT / "tests" / "peers"))
from softmanip_idl import TypeRegistry, dds_topic, domain_id, rclcpp_qos  # noqa: E402

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

import evogym.envs  # noqa: E402,F401  (registers the EvoGym tasks with gymnasium)
from evogym import get_full_connectivity  # noqa: E402

RESEND_S = 0.2
FIELD = re.compile(r"^\s+(robot|object)\s+(\S+)\s+\[(\d+)\.\.(\d+)\)")


def layout(softmanip, task, body):
    """Which observation entries are the robot's and which the object's, from `sim describe`."""
    text = subprocess.run([softmanip, "sim", "describe", "--task", task, "--body", body],
                          check=True, capture_output=True, text=True).stdout
    parts = {"robot": [], "object": []}
    for line in text.splitlines():
        m = FIELD.match(line)
        if m:
            parts[m[1]].extend(range(int(m[3]), int(m[4])))
    if not parts["robot"] or not parts["object"]:
        sys.exit(f"evogym_source: no observation layout in `softmanip sim describe`:\n{text}")
    return parts["robot"], parts["object"]


def task_body(task):
    """The task's hand-designed body file, the one the learning results train."""
    return ROOT / "params" / "bodies" / f"{task.split('-')[0].lower()}_bot.json"


def load_body(path):
    spec = json.loads(Path(path).read_text())
    body = np.array(spec["body"])
    connections = spec.get("connections")
    connections = get_full_connectivity(body) if connections is None else np.array(connections).T
    return body, connections


class Source:
    def __init__(self, args):
        self.args = args
        body, connections = load_body(args.body)
        self.env = gym.make(args.task, body=body, connections=connections)
        self.robot_idx, self.object_idx = layout(args.softmanip, args.task, args.body)
        self.types = TypeRegistry()
        dp = self.participant = DomainParticipant(domain_id())
        ns = args.namespace.rstrip("/")

        def topic(name, kind):
            return Topic(dp, dds_topic(f"{ns}/{name}"), self.types.get(f"softmanip_msgs/{kind}"))

        self.writers = {
            name: DataWriter(dp, topic(name, kind), qos=rclcpp_qos(4096))
            for name, kind in [("robot/state", "RobotState"), ("object/state", "ObjectState"),
                               ("step/outcome", "StepOutcome")]
        }
        self.commands = DataReader(dp, topic("robot/command", "ActuatorCommand"), qos=rclcpp_qos(4096))

    def header(self):
        now = time.time_ns()
        stamp = self.types.get("builtin_interfaces/Time")(sec=now // 10**9, nanosec=now % 10**9)
        return self.types.get("std_msgs/Header")(stamp=stamp, frame_id="world")

    def states(self, obs, step, episode, episode_end):
        sim = self.env.unwrapped
        t = sim.sim.get_time()
        out = []
        for name, kind, idx in [("robot", "RobotState", self.robot_idx),
                                ("package", "ObjectState", self.object_idx)]:
            pos, vel = sim.object_pos_at_time(t, name), sim.object_vel_at_time(t, name)
            fields = dict(
                header=self.header(), step=step, episode=episode,
                point_positions=pos.T.reshape(-1).tolist(), point_velocities=vel.T.reshape(-1).tolist(),
                center_of_mass=pos.mean(axis=1).tolist(), center_of_mass_velocity=vel.mean(axis=1).tolist(),
                features=[float(obs[i]) for i in idx], episode_end=episode_end)
            if kind == "ObjectState":
                fields.update(orientation=float(sim.object_orientation_at_time(t, name)),
                              angular_velocity=0.0)
            out.append(self.types.get(f"softmanip_msgs/{kind}")(**fields))
        return out

    def publish(self, pair):
        self.writers["robot/state"].write(pair[0])
        self.writers["object/state"].write(pair[1])

    def run(self):
        args = self.args
        obs, _ = self.env.reset(seed=args.seed)
        step, episode = 0, 0
        current = self.states(obs, step, episode, False)
        pending = {}
        returns, episode_return = [], 0.0
        started = last_command = time.monotonic()
        while args.steps is None or step < args.steps:
            self.publish(current)
            last_sent = time.monotonic()
            while step not in pending:
                for m in self.commands.take(N=64):
                    # A writer that goes away leaves an InvalidSample (no data) behind.
                    if hasattr(m, "step"):
                        pending.setdefault(m.step, m)
                now = time.monotonic()
                if step in pending:
                    last_command = now
                elif now - last_command > 60:
                    print(f"evogym_source: no command for 60 s at step {step}; stopping", file=sys.stderr)
                    return self.report(step, returns, started)
                elif now - last_sent > RESEND_S:
                    # A reader that matched late missed it: the simulator node resends too.
                    self.publish(current)
                    last_sent = now
                else:
                    time.sleep(0.0005)
            action = np.asarray(pending.pop(step).targets, dtype=np.float64)
            obs, reward, terminated, truncated, _ = self.env.step(action)
            episode_return += reward
            done = terminated or truncated
            self.writers["step/outcome"].write(self.types.get("softmanip_msgs/StepOutcome")(
                header=self.header(), step=step, episode=episode, reward=float(reward),
                terminated=bool(terminated), truncated=bool(truncated), success=False, unstable=False))
            step += 1
            current = self.states(obs, step, episode, done)
            if done:
                self.publish(current)
                returns.append(episode_return)
                episode_return, episode = 0.0, episode + 1
                obs, _ = self.env.reset()
                current = self.states(obs, step, episode, False)
        return self.report(step, returns, started)

    def report(self, steps, returns, started):
        summary = {"steps": steps, "episodes": len(returns), "returns": returns,
                   "seconds": time.monotonic() - started}
        print(json.dumps(summary), flush=True)
        return 0


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="Pusher-v0")
    p.add_argument("--body", help="body file (default: params/bodies/<task>_bot.json)")
    p.add_argument("--namespace", default="/")
    p.add_argument("--steps", type=int)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--softmanip", default=os.environ.get("SOFTMANIP_BIN", str(ROOT / "target/release/softmanip")))
    args = p.parse_args()
    if args.body is None:
        args.body = str(task_body(args.task))
    sys.exit(Source(args).run())


if __name__ == "__main__":
    main()
