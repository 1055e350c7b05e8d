"""A real rclpy node (ROS 2 Kilted, Fast DDS) as the state source in place of the simulator node:
it publishes RobotState, ObjectState and StepOutcome in the simulator's lockstep protocol (state
of step s, then the command for s, then the outcome of s and the state of s + 1; a reset state
after each episode) and checks what the agent and the intrinsic-reward node answer.

usage: rclpy_state_source.py NAMESPACE STEPS N_ROBOT N_OBJECT ACTION_DIM LAMBDA_R LAMBDA_O BETA TIMEOUT_S

Checks: one ActuatorCommand per step with ACTION_DIM finite targets; one IntrinsicReward per step
with total = BETA * (LAMBDA_R * ir + LAMBDA_O * io) and the λ it names equal to LAMBDA_R, LAMBDA_O.
Prints `ready`, then a JSON summary; exits 1 with `FAIL: ...` on stderr on the first failed check.
"""

import json
import math
import random
import sys
import time

import rclpy
from rclpy.node import Node
from builtin_interfaces.msg import Time
from std_msgs.msg import Header
from softmanip_msgs.msg import ActuatorCommand, IntrinsicReward, ObjectState, RobotState, StepOutcome

EPISODE_STEPS = 40
RESEND_S = 0.2


class Failure(Exception):
    pass


def main():
    ns, steps, n_robot, n_object, action_dim = sys.argv[1], *map(int, sys.argv[2:6])
    lambda_r, lambda_o, beta, timeout = map(float, sys.argv[6:10])
    rclpy.init()
    node = Node("state_source", namespace=ns)
    robot_w = node.create_publisher(RobotState, "robot/state", 10)
    object_w = node.create_publisher(ObjectState, "object/state", 10)
    outcome_w = node.create_publisher(StepOutcome, "step/outcome", 10)
    commands_in, bonuses = {}, {}
    node.create_subscription(ActuatorCommand, "robot/command",
                             lambda m: commands_in.setdefault(m.step, m), 10)
    # The intrinsic node paces its bonuses for a default-QoS reader; keep a whole rollout anyway.
    node.create_subscription(IntrinsicReward, "reward/intrinsic",
                             lambda m: bonuses.__setitem__(m.step, m), 1000)
    print("ready", flush=True)
    rng = random.Random(7)

    def header(step):
        return Header(stamp=Time(sec=step // 100, nanosec=(step % 100) * 10_000_000), frame_id="world")

    def state(step, episode):
        points = [rng.uniform(-1, 1) for _ in range(4)]
        robot = RobotState(header=header(step), step=step, episode=episode, point_positions=points,
                           point_velocities=points, center_of_mass=[0.0, 0.0],
                           center_of_mass_velocity=[0.0, 0.0],
                           features=[rng.uniform(-1, 1) for _ in range(n_robot)])
        obj = ObjectState(header=header(step), step=step, episode=episode, point_positions=points,
                          point_velocities=points, center_of_mass=[0.0, 0.0],
                          center_of_mass_velocity=[0.0, 0.0], orientation=0.1,
                          angular_velocity=0.0,
                          features=[rng.uniform(-1, 1) for _ in range(n_object)])
        return robot, obj

    def publish(pair):
        robot_w.publish(pair[0])
        object_w.publish(pair[1])

    def wait_until(condition, what):
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise Failure(f"no {what} within {timeout} s")
            rclpy.spin_once(node, timeout_sec=0.01)

    episode, current = 0, state(0, 0)
    # Like the simulator, resend the first state until the intrinsic-reward node answers with its
    # publisher (it creates it once it hears a state source), so its first rollout reaches us.
    last_sent = [0.0]

    def resend_until_matched():
        if time.monotonic() - last_sent[0] > RESEND_S:
            publish(current)
            last_sent[0] = time.monotonic()
        return node.count_publishers(f"{ns}/reward/intrinsic") > 0

    wait_until(resend_until_matched, f"publisher on {ns}/reward/intrinsic")
    commands = 0
    for step in range(steps):
        deadline = time.monotonic() + timeout
        sent = time.monotonic()
        while step not in commands_in:
            rclpy.spin_once(node, timeout_sec=0.002)
            now = time.monotonic()
            if now > deadline:
                raise Failure(f"no command for step {step} within {timeout} s")
            if now - sent > RESEND_S:
                publish(current)
                sent = now
        command = commands_in[step]
        if len(command.targets) != action_dim or not all(math.isfinite(x) for x in command.targets):
            raise Failure(f"command for step {step} has targets {list(command.targets)}, expected {action_dim} finite")
        commands += 1
        truncated = (step + 1) % EPISODE_STEPS == 0
        outcome_w.publish(StepOutcome(header=header(step + 1), step=step, episode=episode,
                                      reward=rng.uniform(-0.1, 0.1), terminated=False,
                                      truncated=truncated, success=False, unstable=False))
        current = state(step + 1, episode)
        publish(current)
        if truncated:
            episode += 1
            current = state(step + 1, episode)
            publish(current)
    try:
        wait_until(lambda: len(bonuses) >= steps, f"bonuses of {steps} steps")
    except Failure:
        missing = [s for s in range(steps) if s not in bonuses]
        raise Failure(f"no IntrinsicReward for {len(missing)} of {steps} steps, e.g. {missing[:10]}")
    for step in range(steps):
        m = bonuses[step]
        expected = beta * (m.lambda_robot * m.ir + m.lambda_object * m.io)
        if (m.lambda_robot, m.lambda_object) != (lambda_r, lambda_o):
            raise Failure(f"step {step}: λ = ({m.lambda_robot}, {m.lambda_object}), expected ({lambda_r}, {lambda_o})")
        if not (math.isfinite(m.total) and abs(m.total - expected) <= 1e-5 * max(1.0, abs(expected))):
            raise Failure(f"step {step}: total {m.total} != β(λr·ir + λo·io) = {expected}")
    print(json.dumps({"commands": commands, "bonuses": len(bonuses), "episodes": episode}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Failure as err:
        print(f"FAIL: {err}", file=sys.stderr)
        sys.exit(1)
