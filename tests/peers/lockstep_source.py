"""The simulator's lockstep protocol played by a foreign state source, over any DDS binding (rclpy
in rclpy_state_source.py, Cyclone DDS in state_source.py): it publishes RobotState, ObjectState
and StepOutcome (the state of step s, then the command for s, then the outcome of s and the state
of s + 1; a reset state after each episode) and checks what the agent and the intrinsic-reward
node answer.

usage: SCRIPT NAMESPACE STEPS N_ROBOT N_OBJECT ACTION_DIM LAMBDA_R LAMBDA_O BETA TIMEOUT_S

Checks: one ActuatorCommand per step with ACTION_DIM finite targets; one IntrinsicReward per step
with total = BETA * (LAMBDA_R * ir + LAMBDA_O * io) and the λ it names equal to LAMBDA_R, LAMBDA_O.
Prints `ready`, then a JSON summary; exits 1 with `FAIL: ...` on stderr on the first failed check.

A binding is an object with:
  message(type_name, **fields)  a message of `pkg/Name` (softmanip_msgs, std_msgs/Header,
                                builtin_interfaces/Time) with these fields
  publish(topic, message)       on robot/state, object/state or step/outcome of the namespace
  poll(seconds)                 lets the middleware work for about that long and returns the
                                (commands, bonuses) received meanwhile
  bonus_publisher_seen()        whether discovery has found a writer on reward/intrinsic
"""

import json
import math
import random
import sys
import time
from dataclasses import dataclass

EPISODE_STEPS = 40
# How long a state waits for its answer before it is sent again (a reader that matched late).
RESEND_S = 0.2
POLL_S = 0.002


class Failure(Exception):
    pass


@dataclass
class Settings:
    namespace: str
    steps: int
    n_robot: int
    n_object: int
    action_dim: int
    lambda_r: float
    lambda_o: float
    beta: float
    timeout: float


def settings(argv):
    ns, steps, n_robot, n_object, action_dim = argv[1], *map(int, argv[2:6])
    lambda_r, lambda_o, beta, timeout = map(float, argv[6:10])
    return Settings(ns, steps, n_robot, n_object, action_dim, lambda_r, lambda_o, beta, timeout)


def play(binding, s):
    rng = random.Random(7)
    commands, bonuses = {}, {}

    def pump(seconds):
        new_commands, new_bonuses = binding.poll(seconds)
        for m in new_commands:
            commands.setdefault(m.step, m)
        for m in new_bonuses:
            bonuses[m.step] = m

    def header(step):
        stamp = binding.message("builtin_interfaces/Time", sec=step // 100, nanosec=(step % 100) * 10_000_000)
        return binding.message("std_msgs/Header", stamp=stamp, frame_id="world")

    def state(step, episode, episode_end=False):
        points = [rng.uniform(-1, 1) for _ in range(4)]
        common = dict(header=header(step), step=step, episode=episode, point_positions=points,
                      point_velocities=points, center_of_mass=[0.0, 0.0], center_of_mass_velocity=[0.0, 0.0],
                      episode_end=episode_end)
        robot = binding.message("softmanip_msgs/RobotState", **common,
                                features=[rng.uniform(-1, 1) for _ in range(s.n_robot)])
        obj = binding.message("softmanip_msgs/ObjectState", **common, orientation=0.1, angular_velocity=0.0,
                              features=[rng.uniform(-1, 1) for _ in range(s.n_object)])
        return robot, obj

    def publish(pair):
        binding.publish("robot/state", pair[0])
        binding.publish("object/state", pair[1])

    def wait_until(condition, what):
        deadline = time.monotonic() + s.timeout
        while not condition():
            if time.monotonic() > deadline:
                raise Failure(f"no {what} within {s.timeout} s")

    episode, current = 0, state(0, 0)

    def resend_until_seen():
        publish(current)
        pump(RESEND_S)
        return binding.bonus_publisher_seen()

    # The bonus burst of the first rollout must not beat the match of our bonus reader, so the
    # first step waits for the intrinsic-reward node's publisher (it appears once it hears a state
    # source; like the simulator, we resend the first state until then).
    wait_until(resend_until_seen, f"publisher on {s.namespace}/reward/intrinsic")
    for step in range(s.steps):
        deadline = time.monotonic() + s.timeout
        last_sent = time.monotonic()
        while step not in commands:
            pump(POLL_S)
            now = time.monotonic()
            if now > deadline:
                raise Failure(f"no command for step {step} within {s.timeout} s")
            if now - last_sent > RESEND_S:
                publish(current)
                last_sent = now
        command = commands[step]
        if len(command.targets) != s.action_dim or not all(math.isfinite(x) for x in command.targets):
            raise Failure(f"command for step {step} has targets {list(command.targets)}, "
                          f"expected {s.action_dim} finite")
        truncated = (step + 1) % EPISODE_STEPS == 0
        binding.publish("step/outcome", binding.message(
            "softmanip_msgs/StepOutcome", header=header(step + 1), step=step, episode=episode,
            reward=rng.uniform(-0.1, 0.1), terminated=False, truncated=truncated, success=False, unstable=False))
        current = state(step + 1, episode, episode_end=truncated)
        publish(current)
        if truncated:
            episode += 1
            current = state(step + 1, episode)
            publish(current)

    def all_bonuses():
        pump(POLL_S)
        return len(bonuses) >= s.steps

    try:
        wait_until(all_bonuses, f"bonuses of {s.steps} steps")
    except Failure:
        missing = [k for k in range(s.steps) if k not in bonuses]
        raise Failure(f"no IntrinsicReward for {len(missing)} of {s.steps} steps, e.g. {missing[:10]}")
    for step in range(s.steps):
        m = bonuses[step]
        expected = s.beta * (m.lambda_robot * m.ir + m.lambda_object * m.io)
        if (m.lambda_robot, m.lambda_object) != (s.lambda_r, s.lambda_o):
            raise Failure(f"step {step}: λ = ({m.lambda_robot}, {m.lambda_object}), "
                          f"expected ({s.lambda_r}, {s.lambda_o})")
        if not (math.isfinite(m.total) and abs(m.total - expected) <= 1e-5 * max(1.0, abs(expected))):
            raise Failure(f"step {step}: total {m.total} != β(λr·ir + λo·io) = {expected}")
    return {"commands": len(commands), "bonuses": len(bonuses), "episodes": episode}


def main(make_binding):
    """Runs the protocol with `make_binding(settings)`; the exit code for sys.exit."""
    try:
        s = settings(sys.argv)
        binding = make_binding(s)
        print("ready", flush=True)
        print(json.dumps(play(binding, s)), flush=True)
        return 0
    except (Failure, TimeoutError) as err:
        print(f"FAIL: {err}", file=sys.stderr)
        return 1
