"""Cyclone DDS (Python) types for softmanip_msgs, built from the package's msg/*.msg files, so a
Python peer decodes exactly what a ROS 2 build of the package would (`ros2 topic echo`).

DDS type names follow ROS 2: `softmanip_msgs::msg::dds_::RobotState_`.
"""

import os
import time
import types
from dataclasses import dataclass
from pathlib import Path

import cyclonedds.idl.annotations as annotate
from cyclonedds.core import Policy, Qos
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int16, int32, int64, sequence
from cyclonedds.idl.types import uint8, uint16, uint32, uint64
from cyclonedds.util import duration

MSG_DIR = Path(__file__).resolve().parents[2] / "msgs" / "msg"

PRIMITIVES = {
    "bool": bool, "byte": uint8, "char": uint8, "int8": int8, "uint8": uint8,
    "int16": int16, "uint16": uint16, "int32": int32, "uint32": uint32,
    "int64": int64, "uint64": uint64, "float32": float32, "float64": float64, "string": str,
}

# The standard types our topics use, as their ROS 2 (Jazzy) packages define them.
BUILTIN_DEFINITIONS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "rosgraph_msgs/Clock": "builtin_interfaces/Time clock\n",
    "rcl_interfaces/Log": (
        "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\n"
        "string function\nuint32 line\n"
    ),
    "rcl_interfaces/ParameterValue": (
        "uint8 type\nbool bool_value\nint64 integer_value\nfloat64 double_value\n"
        "string string_value\nbyte[] byte_array_value\nbool[] bool_array_value\n"
        "int64[] integer_array_value\nfloat64[] double_array_value\nstring[] string_array_value\n"
    ),
    "rcl_interfaces/Parameter": "string name\nParameterValue value\n",
    "rcl_interfaces/ParameterEvent": (
        "builtin_interfaces/Time stamp\nstring node\nParameter[] new_parameters\n"
        "Parameter[] changed_parameters\nParameter[] deleted_parameters\n"
    ),
}


def parse_fields(text):
    fields = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or "=" in line:
            continue
        type_spec, name = line.split()[:2]
        fields.append((type_spec, name))
    return fields


class TypeRegistry:
    def __init__(self, package="softmanip_msgs"):
        self.package = package
        self.definitions = dict(BUILTIN_DEFINITIONS)
        for path in sorted(MSG_DIR.glob("*.msg")):
            self.definitions[f"{package}/{path.stem}"] = path.read_text()
        self.classes = {}

    def names(self):
        return [name.split("/")[1] for name in self.definitions if name.startswith(self.package + "/")]

    def get(self, full_name):
        if full_name not in self.classes:
            self.classes[full_name] = self._build(full_name)
        return self.classes[full_name]

    def _field_type(self, type_spec, own_package):
        base, _, rest = type_spec.partition("[")
        if base in PRIMITIVES:
            element = PRIMITIVES[base]
        else:
            if base == "Header":
                base = "std_msgs/Header"
            elif "/" not in base:
                base = f"{own_package}/{base}"
            element = self.get(base)
        if not rest:
            return element
        size = rest[:-1]
        if size == "" or size.startswith("<="):
            return sequence[element]
        return array[element, int(size)]

    def _build(self, full_name):
        package, name = full_name.split("/")
        annotations = {
            field: self._field_type(type_spec, package)
            for type_spec, field in parse_fields(self.definitions[full_name])
        }
        typename = f"{package}::msg::dds_::{name}_"
        cls = types.new_class(
            name, (IdlStruct,), {"typename": typename},
            lambda ns: ns.update({"__annotations__": annotations}),
        )
        return annotate.final(dataclass(cls))


def domain_id():
    """The ROS domain, from ROS_DOMAIN_ID as ROS 2 reads it (default 0)."""
    return int(os.environ.get("ROS_DOMAIN_ID") or 0)


def rclcpp_qos(depth=10):
    """rclcpp's default QoS (Reliable, Volatile, KeepLast 10), as the Rust nodes offer it. A reader
    of a burst (a rollout's bonuses) needs a deeper history, as an rclpy one would."""
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
    )


def latched_qos(depth=100):
    """A late joiner's reader for TransientLocal writers (/rosout, /parameter_events)."""
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.TransientLocal,
        Policy.History.KeepLast(depth),
    )


def best_effort_qos():
    """/clock, as rclcpp publishes it."""
    return Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(10))


def dds_topic(ros_name):
    """The DDS topic of a ROS 2 topic name: rt/ + the name without its leading slash."""
    return "rt/" + ros_name.lstrip("/")


def wait_until(condition, timeout, what):
    """Polls `condition` until it holds; raises TimeoutError naming `what` otherwise."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def to_plain(value):
    """A decoded message as JSON-ready dicts and lists."""
    if hasattr(value, "__dataclass_fields__"):
        return {name: to_plain(getattr(value, name)) for name in value.__dataclass_fields__}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    return value
