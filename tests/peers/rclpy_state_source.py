"""A real rclpy node (ROS 2 Kilted, Fast DDS) as the state source in place of the simulator node,
playing the lockstep protocol of lockstep_source.py (its usage, checks and output).
"""

import sys
import time

import rclpy
from rclpy.node import Node
from builtin_interfaces.msg import Time
from std_msgs.msg import Header
from softmanip_msgs.msg import ActuatorCommand, IntrinsicReward, ObjectState, RobotState, StepOutcome

import lockstep_source

CLASSES = {
    "builtin_interfaces/Time": Time,
    "std_msgs/Header": Header,
    "softmanip_msgs/RobotState": RobotState,
    "softmanip_msgs/ObjectState": ObjectState,
    "softmanip_msgs/StepOutcome": StepOutcome,
}


class RclpyBinding:
    def __init__(self, settings):
        rclpy.init()
        self.namespace = settings.namespace
        self.node = Node("state_source", namespace=settings.namespace)
        self.writers = {
            topic: self.node.create_publisher(CLASSES[f"softmanip_msgs/{kind}"], topic, 10)
            for topic, kind in [("robot/state", "RobotState"), ("object/state", "ObjectState"),
                                ("step/outcome", "StepOutcome")]
        }
        self.commands, self.bonuses = [], []
        self.node.create_subscription(ActuatorCommand, "robot/command", self.commands.append, 10)
        # A rollout's bonuses come as one burst, so that reader keeps more than rclcpp's 10.
        self.node.create_subscription(IntrinsicReward, "reward/intrinsic", self.bonuses.append, 1000)

    def message(self, type_name, **fields):
        return CLASSES[type_name](**fields)

    def publish(self, topic, message):
        self.writers[topic].publish(message)

    def poll(self, seconds):
        end = time.monotonic() + seconds
        while True:
            rclpy.spin_once(self.node, timeout_sec=max(0.0, min(0.01, end - time.monotonic())))
            if time.monotonic() >= end:
                break
        received = (self.commands[:], self.bonuses[:])
        self.commands.clear()
        self.bonuses.clear()
        return received

    def bonus_publisher_seen(self):
        return self.node.count_publishers(f"{self.namespace}/reward/intrinsic") > 0


if __name__ == "__main__":
    sys.exit(lockstep_source.main(RclpyBinding))
