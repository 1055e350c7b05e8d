"""A stand-in for `ros2 topic echo`: subscribes with Cyclone DDS to one topic of softmanip_msgs and
prints each sample as one JSON line.

usage: dds_echo.py TOPIC TYPE COUNT TIMEOUT_S     e.g. dds_echo.py /robot/state RobotState 5 20

Prints `ready` once the reader exists; exits 0 after COUNT samples, 1 on timeout. Run it only
inside a loopback-only network namespace (scripts/loopback-only).
"""

import json
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from softmanip_idl import TypeRegistry, domain_id, to_plain


def main():
    topic_name, type_name, count, timeout = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    message_type = TypeRegistry().get(f"softmanip_msgs/{type_name}")
    participant = DomainParticipant(domain_id())
    # rclcpp's default QoS, as the Rust publisher offers it.
    qos = Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(10),
    )
    topic = Topic(participant, "rt" + topic_name, message_type)
    reader = DataReader(participant, topic, qos=qos)
    print("ready", flush=True)
    received = 0
    deadline = time.monotonic() + timeout
    while received < count and time.monotonic() < deadline:
        for sample in reader.take(N=count):
            if isinstance(sample, message_type):
                print(json.dumps(to_plain(sample)), flush=True)
                received += 1
        time.sleep(0.01)
    return 0 if received >= count else 1


if __name__ == "__main__":
    sys.exit(main())
