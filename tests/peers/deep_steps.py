"""An independent deep reader (Cyclone DDS, Reliable + KeepAll): records the step index of every
sample of the given topics, to compare with what the recorder wrote.

usage: deep_steps.py OUT_JSON TIMEOUT_S TOPIC=PKG/TYPE ...

Prints `ready` once every reader exists; exits 0 once every topic delivered and then nothing came
for 10 s (or at TIMEOUT_S), after writing {"TOPIC": [step, ...]} to OUT_JSON. (3 s of quiet ended it
early once on a loaded machine, with the recorder still receiving.)
"""

import json
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from softmanip_idl import TypeRegistry, dds_topic, domain_id


def main():
    out_path, timeout = sys.argv[1], float(sys.argv[2])
    registry = TypeRegistry()
    participant = DomainParticipant(domain_id())
    deep = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.Volatile,
               Policy.History.KeepAll)
    readers = []
    for spec in sys.argv[3:]:
        name, _, type_name = spec.partition("=")
        message_type = registry.get(type_name)
        topic = Topic(participant, dds_topic(name), message_type)
        readers.append((name, message_type, DataReader(participant, topic, qos=deep)))
    print("ready", flush=True)
    steps = {name: [] for name, _, _ in readers}
    deadline = time.monotonic() + timeout
    last = time.monotonic()
    while time.monotonic() < deadline:
        got = False
        for name, message_type, reader in readers:
            for sample in reader.take(N=2000):
                if isinstance(sample, message_type):
                    steps[name].append(sample.step)
                    got = True
        now = time.monotonic()
        if got:
            last = now
        elif all(steps.values()) and now - last > 10.0:
            break
        else:
            time.sleep(0.002)
    with open(out_path, "w") as out:
        json.dump(steps, out)
    return 0 if all(steps.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
