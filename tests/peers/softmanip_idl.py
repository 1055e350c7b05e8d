"""Cyclone DDS (Python) types for softmanip_msgs, built from the package's msg/*.msg files, so a
Python peer decodes exactly what a ROS 2 build of the package would (`ros2 topic echo`).

DDS type names follow ROS 2: `softmanip_msgs::msg::dds_::RobotState_`.
"""

import types
from dataclasses import dataclass
from pathlib import Path

import cyclonedds.idl.annotations as annotate
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int16, int32, int64, sequence
from cyclonedds.idl.types import uint8, uint16, uint32, uint64

MSG_DIR = Path(__file__).resolve().parents[2] / "msgs" / "msg"

PRIMITIVES = {
    "bool": bool, "byte": uint8, "char": uint8, "int8": int8, "uint8": uint8,
    "int16": int16, "uint16": uint16, "int32": int32, "uint32": uint32,
    "int64": int64, "uint64": uint64, "float32": float32, "float64": float64, "string": str,
}

BUILTIN_DEFINITIONS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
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


def to_plain(value):
    """A decoded message as JSON-ready dicts and lists."""
    if hasattr(value, "__dataclass_fields__"):
        return {name: to_plain(getattr(value, name)) for name in value.__dataclass_fields__}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    return value
