"""A real rclpy node (ROS 2 Kilted, Fast DDS) as a state source with no agent beside it: it publishes
a recorded run's robot/state and object/state (and, when asked, step/outcome) in the order they were
recorded, never a command or a policy action, and collects what the intrinsic-reward node answers.

usage: rclpy_replay_source.py NAMESPACE MESSAGES_JSONL WITH_OUTCOMES(0|1) EXPECTED_BONUSES TIMEOUT_S

MESSAGES_JSONL holds one {"topic": ..., "message": {...}} per line, fields as in softmanip_msgs.
Prints `ready`, then one JSON line: {"published": N, "bonuses": [[step, ir, io, total], ...]}.
Exits 1 with `FAIL: ...` on stderr when the bonuses do not all come within TIMEOUT_S.
"""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from builtin_interfaces.msg import Time
from std_msgs.msg import Header
from softmanip_msgs.msg import IntrinsicReward, ObjectState, RobotState, StepOutcome

CLASSES = {"robot/state": RobotState, "object/state": ObjectState, "step/outcome": StepOutcome}
# Messages published between two spins of the executor (which collects the bonuses meanwhile).
BATCH = 16


def to_message(cls, fields):
    fields = dict(fields)
    header = fields.pop("header")
    stamp = Time(sec=header["stamp"]["sec"], nanosec=header["stamp"]["nanosec"])
    return cls(header=Header(stamp=stamp, frame_id=header["frame_id"]), **fields)


def main():
    ns, path, with_outcomes, expected, timeout = sys.argv[1], sys.argv[2], sys.argv[3] == "1", \
        int(sys.argv[4]), float(sys.argv[5])
    topics = ["robot/state", "object/state"] + (["step/outcome"] if with_outcomes else [])
    messages = []
    with open(path) as f:
        for line in f:
            record = json.loads(line)
            if record["topic"] in topics:
                messages.append((record["topic"], to_message(CLASSES[record["topic"]], record["message"])))
    rclpy.init()
    node = Node("replay_source", namespace=ns)
    # KeepAll: a writer whose history is full waits for acknowledgements instead of dropping.
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)
    writers = {topic: node.create_publisher(CLASSES[topic], topic, deep) for topic in topics}
    bonuses = {}
    node.create_subscription(IntrinsicReward, "reward/intrinsic",
                             lambda m: bonuses.setdefault(m.step, [m.step, m.ir, m.io, m.total]), deep)
    print("ready", flush=True)

    deadline = time.monotonic() + timeout
    # The node creates its bonus publisher once it hears both state topics: resend the first
    # state until then, so discovery loses nothing (a repeated state changes nothing).
    first = [m for m in messages if m[0] != "step/outcome"][:2]
    while node.count_publishers(f"{ns}/reward/intrinsic") == 0:
        if time.monotonic() > deadline:
            print(f"FAIL: no publisher on {ns}/reward/intrinsic within {timeout} s", file=sys.stderr)
            return 1
        for topic, message in first:
            writers[topic].publish(message)
        rclpy.spin_once(node, timeout_sec=0.2)
    for i, (topic, message) in enumerate(messages):
        writers[topic].publish(message)
        if i % BATCH == BATCH - 1:
            rclpy.spin_once(node, timeout_sec=0.002)
    while len(bonuses) < expected and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if len(bonuses) < expected:
        print(f"FAIL: {len(bonuses)} of {expected} bonuses within {timeout} s", file=sys.stderr)
        return 1
    # Stragglers beyond the expected count would be a fault too: give them a moment to show.
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"published": len(messages), "bonuses": [bonuses[k] for k in sorted(bonuses)]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
