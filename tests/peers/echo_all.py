"""`ros2 topic echo` on many topics at once, with Cyclone DDS: decodes every sample of the given
topics with the types from msgs/ (and the standard ROS 2 types) and writes them as JSON lines.

usage: echo_all.py OUT_JSONL TIMEOUT_S TOPIC=PKG/TYPE[:qos] ...
    qos: default (rclcpp default), latched (TransientLocal, for /rosout), best_effort (/clock)

Prints `ready` once every reader exists, then records up to 200 samples per topic into OUT_JSONL
({"topic", "value"} per line). Exits 0 once every topic delivered at least one sample and then no
sample came for 2 s, or at TIMEOUT_S; exits 1 if a topic delivered nothing.
"""

import json
import sys
import time

from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from softmanip_idl import TypeRegistry, best_effort_qos, dds_topic, domain_id, latched_qos, rclcpp_qos, to_plain

QOS = {"default": rclcpp_qos, "latched": latched_qos, "best_effort": best_effort_qos}
KEEP = 200


def main():
    out_path, timeout = sys.argv[1], float(sys.argv[2])
    registry = TypeRegistry()
    participant = DomainParticipant(domain_id())
    readers = []
    for spec in sys.argv[3:]:
        topic_name, _, rest = spec.partition("=")
        type_name, _, qos_name = rest.partition(":")
        message_type = registry.get(type_name)
        topic = Topic(participant, dds_topic(topic_name), message_type)
        readers.append((topic_name, message_type, DataReader(participant, topic, qos=QOS[qos_name or "default"]())))
    print("ready", flush=True)
    counts = {name: 0 for name, _, _ in readers}
    deadline = time.monotonic() + timeout
    last_sample = time.monotonic()
    with open(out_path, "w") as out:
        while time.monotonic() < deadline:
            got = False
            for name, message_type, reader in readers:
                for sample in reader.take(N=100):
                    if not isinstance(sample, message_type):
                        continue
                    got = True
                    counts[name] += 1
                    if counts[name] <= KEEP:
                        out.write(json.dumps({"topic": name, "value": to_plain(sample)}) + "\n")
            now = time.monotonic()
            if got:
                last_sample = now
            elif all(counts.values()) and now - last_sample > 2.0:
                break
            time.sleep(0.005)
    print(json.dumps(counts), flush=True)
    silent = [name for name, n in counts.items() if n == 0]
    if silent:
        print(f"FAIL: nothing received on {silent}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
