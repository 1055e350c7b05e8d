"""Sends bad input to running nodes and checks that they log it on /rosout, drop it and go on.

usage: bad_input.py SIM_NS INTRINSIC_NS N_ROBOT N_OBJECT ACTION_DIM N_STEPS TIMEOUT_S

- To the simulator in SIM_NS: an ActuatorCommand with ACTION_DIM + 1 targets, then one with a NaN
  target, then a good one; the good one must still be applied (a StepOutcome for step 0 comes).
- To the intrinsic-reward node in INTRINSIC_NS (no simulator there): a RobotState with N_ROBOT + 1
  features and an ObjectState with a NaN feature, then good states, commands and outcomes for
  N_STEPS steps;
  the node must still publish an IntrinsicReward for each of those steps.
- /rosout (read with Cyclone, rcl_interfaces/Log) must hold a WARN from each node for each bad
  message, naming what was wrong.
Prints `ready`, then a JSON summary; exits 1 with `FAIL: ...` on stderr on the first failed check.
"""

import json
import math
import sys
import time

from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from softmanip_idl import TypeRegistry, dds_topic, domain_id, latched_qos, rclcpp_qos, wait_until

WARN = 30


class Failure(Exception):
    pass


def main():
    sim_ns, ins_ns = sys.argv[1], sys.argv[2]
    n_robot, n_object, action_dim, n_steps = map(int, sys.argv[3:7])
    timeout = float(sys.argv[7])
    types = TypeRegistry()
    t = {name: types.get(f"softmanip_msgs/{name}") for name in types.names()}
    time_t, header_t = types.get("builtin_interfaces/Time"), types.get("std_msgs/Header")
    log_t = types.get("rcl_interfaces/Log")
    dp = DomainParticipant(domain_id())
    qos = rclcpp_qos()

    def topic(name, message_type):
        return Topic(dp, dds_topic(name), message_type)

    command_w = DataWriter(dp, topic(f"{sim_ns}/robot/command", t["ActuatorCommand"]), qos=qos)
    outcome_r = DataReader(dp, topic(f"{sim_ns}/step/outcome", t["StepOutcome"]), qos=qos)
    robot_w = DataWriter(dp, topic(f"{ins_ns}/robot/state", t["RobotState"]), qos=qos)
    object_w = DataWriter(dp, topic(f"{ins_ns}/object/state", t["ObjectState"]), qos=qos)
    step_w = DataWriter(dp, topic(f"{ins_ns}/step/outcome", t["StepOutcome"]), qos=qos)
    ins_command_w = DataWriter(dp, topic(f"{ins_ns}/robot/command", t["ActuatorCommand"]), qos=qos)
    reward_r = DataReader(dp, topic(f"{ins_ns}/reward/intrinsic", t["IntrinsicReward"]), qos=rclcpp_qos(1000))
    rosout_r = DataReader(dp, topic("/rosout", log_t), qos=latched_qos())
    print("ready", flush=True)
    for w, what in [(command_w, "the simulator's command reader"), (robot_w, "the intrinsic node's robot reader"),
                    (object_w, "the intrinsic node's object reader"), (step_w, "the intrinsic node's outcome reader"),
                    (ins_command_w, "the intrinsic node's command reader")]:
        wait_until(lambda: w.get_matched_subscriptions(), timeout, what)
    # Both sides of a match are discovered separately; give the nodes' writers/readers a moment.
    time.sleep(0.3)

    header = header_t(stamp=time_t(sec=0, nanosec=0), frame_id="world")
    command_w.write(t["ActuatorCommand"](header=header, step=0, targets=[0.5] * (action_dim + 1)))
    command_w.write(t["ActuatorCommand"](header=header, step=0, targets=[math.nan] + [0.5] * (action_dim - 1)))
    command_w.write(t["ActuatorCommand"](header=header, step=0, targets=[0.5] * action_dim))
    outcomes = []
    wait_until(lambda: outcomes.extend(m for m in outcome_r.take(N=10) if isinstance(m, t["StepOutcome"]))
               or any(m.step == 0 for m in outcomes), timeout, "the simulator's outcome of the good command")

    def state(step, n_r, n_o, nan=False):
        common = dict(header=header, step=step, episode=0, point_positions=[0.0, 0.0], point_velocities=[0.0, 0.0],
                      center_of_mass=[0.0, 0.0], center_of_mass_velocity=[0.0, 0.0], episode_end=False)
        robot = t["RobotState"](features=[0.01 * step + 0.001 * i for i in range(n_r)], **common)
        features = [0.02 * step - 0.001 * i for i in range(n_o)]
        if nan:
            features[0] = math.nan
        obj = t["ObjectState"](orientation=0.0, angular_velocity=0.0, features=features, **common)
        return robot, obj

    bad_robot, _ = state(0, n_robot + 1, n_object)
    _, bad_object = state(0, n_robot, n_object, nan=True)
    robot_w.write(bad_robot)
    object_w.write(bad_object)
    robot, obj = state(0, n_robot, n_object)
    robot_w.write(robot)
    object_w.write(obj)
    wait_until(lambda: reward_r.get_matched_publications(), timeout, f"the publisher of {ins_ns}/reward/intrinsic")
    time.sleep(0.3)
    for step in range(n_steps):
        ins_command_w.write(t["ActuatorCommand"](header=header, step=step, targets=[0.5] * action_dim))
        step_w.write(t["StepOutcome"](header=header, step=step, episode=0, reward=0.0, terminated=False,
                                      truncated=False, success=False, unstable=False))
        robot, obj = state(step + 1, n_robot, n_object)
        robot_w.write(robot)
        object_w.write(obj)
        time.sleep(0.002)
    bonuses = {}
    wait_until(lambda: bonuses.update({m.step: m for m in reward_r.take(N=100) if isinstance(m, t["IntrinsicReward"])})
               or len(bonuses) >= n_steps, timeout, f"the bonuses of {n_steps} good steps")
    if sorted(bonuses) != list(range(n_steps)) or not all(math.isfinite(m.total) for m in bonuses.values()):
        raise Failure(f"bonuses for steps {sorted(bonuses)}, expected 0..{n_steps - 1}, finite")

    # rcl's logger names: the namespace and node name joined with dots (`/bad` → `bad.simulator`).
    def logger(ns, node):
        return ".".join([part for part in ns.split("/") if part] + [node])

    simulator, intrinsic = logger(sim_ns, "simulator"), logger(ins_ns, "intrinsic_reward")
    expected = {
        (simulator, f"has {action_dim + 1} entries"),
        (simulator, "is NaN"),
        (intrinsic, f"features has {n_robot + 1} entries, expected {n_robot}"),
        (intrinsic, "is NaN"),
    }
    logs = []

    def all_logged():
        logs.extend(m for m in rosout_r.take(N=100) if isinstance(m, log_t))
        return all(any(m.name == node and m.level == WARN and "dropped" in m.msg and text in m.msg for m in logs)
                   for node, text in expected)

    try:
        wait_until(all_logged, timeout, "the WARN lines on /rosout")
    except TimeoutError:
        lines = [f"{m.name}: {m.msg}" for m in logs if m.level >= WARN]
        raise Failure(f"/rosout lacks a WARN for some bad input; warnings seen: {lines}")
    print(json.dumps({"bonuses": len(bonuses), "warnings": [m.msg for m in logs if m.level == WARN]}), flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (Failure, TimeoutError) as err:
        print(f"FAIL: {err}", file=sys.stderr)
        sys.exit(1)
