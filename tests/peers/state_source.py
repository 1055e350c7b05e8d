"""The rclpy stand-in: a Python (Cyclone DDS) state source in place of the simulator node, playing
the lockstep protocol of lockstep_source.py (its usage, checks and output).
"""

import sys
import time

from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

import lockstep_source
from softmanip_idl import TypeRegistry, dds_topic, domain_id, rclcpp_qos


class CycloneBinding:
    def __init__(self, settings):
        self.types = TypeRegistry()
        ns = settings.namespace
        self.participant = dp = DomainParticipant(domain_id())

        def topic(name, type_name):
            return Topic(dp, dds_topic(f"{ns}/{name}"), self.types.get(type_name))

        self.writers = {
            name: DataWriter(dp, topic(name, f"softmanip_msgs/{kind}"), qos=rclcpp_qos())
            for name, kind in [("robot/state", "RobotState"), ("object/state", "ObjectState"),
                               ("step/outcome", "StepOutcome")]
        }
        self.command_t = self.types.get("softmanip_msgs/ActuatorCommand")
        self.bonus_t = self.types.get("softmanip_msgs/IntrinsicReward")
        self.command_r = DataReader(dp, topic("robot/command", "softmanip_msgs/ActuatorCommand"), qos=rclcpp_qos())
        # A rollout's bonuses come as one burst, so that reader keeps more than rclcpp's 10.
        self.bonus_r = DataReader(dp, topic("reward/intrinsic", "softmanip_msgs/IntrinsicReward"),
                                  qos=rclcpp_qos(1000))

    def message(self, type_name, **fields):
        return self.types.get(type_name)(**fields)

    def publish(self, topic, message):
        self.writers[topic].write(message)

    def poll(self, seconds):
        commands, bonuses = [], []
        end = time.monotonic() + seconds
        while True:
            commands += [m for m in self.command_r.take(N=10) if isinstance(m, self.command_t)]
            bonuses += [m for m in self.bonus_r.take(N=1000) if isinstance(m, self.bonus_t)]
            if time.monotonic() >= end:
                return commands, bonuses
            time.sleep(min(0.0005, max(0.0, end - time.monotonic())))

    def bonus_publisher_seen(self):
        return bool(self.bonus_r.get_matched_publications())


if __name__ == "__main__":
    sys.exit(lockstep_source.main(CycloneBinding))
