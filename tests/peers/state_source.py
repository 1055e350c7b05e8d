"""The rclpy stand-in: a Python (Cyclone DDS) state source in place of the simulator node. It
publishes RobotState, ObjectState and StepOutcome in the simulator's lockstep protocol (state of
step s, then the command for s, then the outcome of s and the state of s + 1; a reset state after
each episode) and checks what the agent and the intrinsic-reward node answer.

usage: state_source.py NAMESPACE STEPS N_ROBOT N_OBJECT ACTION_DIM LAMBDA_R LAMBDA_O BETA TIMEOUT_S

Checks: one ActuatorCommand per step with ACTION_DIM finite targets; one IntrinsicReward per step
with total = BETA * (LAMBDA_R * ir + LAMBDA_O * io) and the λ it names equal to LAMBDA_R, LAMBDA_O.
Prints `ready`, then a JSON summary; exits 1 with `FAIL: ...` on stderr on the first failed check.
"""

import json
import math
import random
import sys
import time

from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from softmanip_idl import TypeRegistry, dds_topic, domain_id, rclcpp_qos, wait_until

EPISODE_STEPS = 40
RESEND_S = 0.2


class Failure(Exception):
    pass


def main():
    ns, steps, n_robot, n_object, action_dim = sys.argv[1], *map(int, sys.argv[2:6])
    lambda_r, lambda_o, beta, timeout = map(float, sys.argv[6:10])
    types = TypeRegistry()
    robot_t, object_t = types.get("softmanip_msgs/RobotState"), types.get("softmanip_msgs/ObjectState")
    outcome_t, command_t = types.get("softmanip_msgs/StepOutcome"), types.get("softmanip_msgs/ActuatorCommand")
    reward_t = types.get("softmanip_msgs/IntrinsicReward")
    time_t, header_t = types.get("builtin_interfaces/Time"), types.get("std_msgs/Header")
    dp = DomainParticipant(domain_id())
    qos = rclcpp_qos()

    def writer(name, t):
        return DataWriter(dp, Topic(dp, dds_topic(f"{ns}/{name}"), t), qos=qos)

    def reader(name, t, depth=10):
        return DataReader(dp, Topic(dp, dds_topic(f"{ns}/{name}"), t), qos=rclcpp_qos(depth))

    robot_w, object_w, outcome_w = writer("robot/state", robot_t), writer("object/state", object_t), writer("step/outcome", outcome_t)
    # A rollout's bonuses come as one burst, so that reader keeps more than rclcpp's 10.
    command_r, reward_r = reader("robot/command", command_t), reader("reward/intrinsic", reward_t, 1000)
    print("ready", flush=True)
    rng = random.Random(7)

    def header(step):
        return header_t(stamp=time_t(sec=step // 100, nanosec=(step % 100) * 10_000_000), frame_id="world")

    def state(step, episode):
        points = [rng.uniform(-1, 1) for _ in range(4)]
        robot = robot_t(
            header=header(step), step=step, episode=episode, point_positions=points, point_velocities=points,
            center_of_mass=[0.0, 0.0], center_of_mass_velocity=[0.0, 0.0],
            features=[rng.uniform(-1, 1) for _ in range(n_robot)],
        )
        obj = object_t(
            header=header(step), step=step, episode=episode, point_positions=points, point_velocities=points,
            center_of_mass=[0.0, 0.0], center_of_mass_velocity=[0.0, 0.0], orientation=0.1,
            angular_velocity=0.0, features=[rng.uniform(-1, 1) for _ in range(n_object)],
        )
        return robot, obj

    def publish(pair):
        robot_w.write(pair[0])
        object_w.write(pair[1])

    bonuses = {}

    def take_rewards():
        for m in reward_r.take(N=1000):
            if isinstance(m, reward_t):
                bonuses[m.step] = m

    episode, current = 0, state(0, 0)

    def resend_until_matched():
        publish(current)
        time.sleep(RESEND_S)
        return reward_r.get_matched_publications()

    # The bonus burst of the first rollout must not beat the match of our reward reader, so the
    # first step waits for the intrinsic-reward node's publisher (it appears once it hears us;
    # like the simulator, we resend the first state until then, since discovery takes a while).
    wait_until(resend_until_matched, timeout, f"a publisher on {ns}/reward/intrinsic")
    commands = 0
    for step in range(steps):
        deadline = time.monotonic() + timeout
        last_sent = time.monotonic()
        command = None
        while command is None:
            for m in command_r.take(N=10):
                if isinstance(m, command_t) and m.step == step:
                    command = m
            take_rewards()
            now = time.monotonic()
            if now > deadline:
                raise Failure(f"no command for step {step} within {timeout} s")
            if command is None and now - last_sent > RESEND_S:
                publish(current)
                last_sent = now
            time.sleep(0.0005)
        if len(command.targets) != action_dim or not all(math.isfinite(x) for x in command.targets):
            raise Failure(f"command for step {step} has targets {list(command.targets)}, expected {action_dim} finite")
        commands += 1
        truncated = (step + 1) % EPISODE_STEPS == 0
        outcome_w.write(outcome_t(
            header=header(step + 1), step=step, episode=episode, reward=rng.uniform(-0.1, 0.1),
            terminated=False, truncated=truncated, success=False, unstable=False,
        ))
        current = state(step + 1, episode)
        publish(current)
        if truncated:
            episode += 1
            current = state(step + 1, episode)
            publish(current)
    try:
        wait_until(lambda: take_rewards() or len(bonuses) >= steps, timeout, f"bonuses of {steps} steps")
    except TimeoutError:
        missing = [s for s in range(steps) if s not in bonuses]
        raise Failure(f"no IntrinsicReward for {len(missing)} of {steps} steps, e.g. {missing[:10]}")
    for step in range(steps):
        m = bonuses.get(step)
        if m is None:
            raise Failure(f"no IntrinsicReward for step {step}")
        expected = beta * (m.lambda_robot * m.ir + m.lambda_object * m.io)
        if (m.lambda_robot, m.lambda_object) != (lambda_r, lambda_o):
            raise Failure(f"step {step}: λ = ({m.lambda_robot}, {m.lambda_object}), expected ({lambda_r}, {lambda_o})")
        if not (math.isfinite(m.total) and abs(m.total - expected) <= 1e-5 * max(1.0, abs(expected))):
            raise Failure(f"step {step}: total {m.total} != β(λr·ir + λo·io) = {expected}")
    print(json.dumps({"commands": commands, "bonuses": len(bonuses), "episodes": episode}), flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (Failure, TimeoutError) as err:
        print(f"FAIL: {err}", file=sys.stderr)
        sys.exit(1)
