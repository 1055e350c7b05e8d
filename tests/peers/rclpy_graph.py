"""A real rclpy node (ROS 2 Kilted, Fast DDS) beside a running softmanip pipeline in namespace NS:
what `ros2 topic echo`, `ros2 node list`, `ros2 topic list -t`, `ros2 param ...` and a /rosout
viewer would see.

usage: rclpy_graph.py NS TIMEOUT_S OUT_JSON NODE...      (NODE: node names expected in NS)

Prints `ready` once its subscriptions exist (start the nodes after that), then `seen` once it
has looked at the graph and the parameters (start the run after that), then:
- subscribes with rclpy's default QoS (Reliable, Volatile, KeepLast 10) to every run topic in NS
  (and with KeepLast 4096 to reward/intrinsic once more),
  with the sensor-data QoS to /clock (as rclcpp's clock subscribers do), and with TransientLocal
  to /rosout and /parameter_events, and records the step indices it receives;
- once every NODE is in the graph: the graph (topics and their types, each endpoint's node), and
  through the parameter services of NS/intrinsic_reward: list, get, describe, and three sets
  (lambda_robot := 0.2 accepted; seed := 3 read-only; lambda_object := 1.5 out of range), and,
  when the first bonus arrives, lambda_object := 0.5 (a change while the run goes on);
- when no sample came for 3 s after the run topics delivered (or at TIMEOUT_S): one JSON line
  with everything it saw, written to OUT_JSON for the Rust test to judge.
"""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rcl_interfaces.msg import Log, Parameter, ParameterEvent, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rosgraph_msgs.msg import Clock
from softmanip_msgs.msg import (ActuatorCommand, IntrinsicReward, ObjectState, RobotState,
                                StepOutcome)

RUN_TOPICS = {
    "robot/state": RobotState,
    "object/state": ObjectState,
    "step/outcome": StepOutcome,
    "robot/command": ActuatorCommand,
    "reward/intrinsic": IntrinsicReward,
}
LATCHED = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def main():
    ns, timeout, out_path, expected = sys.argv[1].rstrip("/"), float(sys.argv[2]), sys.argv[3], sys.argv[4:]
    rclpy.init()
    node = Node("probe", namespace="/peer_probe")
    steps = {name: [] for name in RUN_TOPICS}
    last = {"t": time.monotonic()}

    def on_sample(name):
        def record(msg):
            steps[name].append(msg.step)
            last["t"] = time.monotonic()
        return record

    subscriptions = [node.create_subscription(t, f"{ns}/{name}", on_sample(name), 10)
                     for name, t in RUN_TOPICS.items()]
    # And a reader with a rollout-deep history, as one that must see every bonus uses.
    steps["reward/intrinsic (deep)"] = []
    subscriptions.append(node.create_subscription(
        IntrinsicReward, f"{ns}/reward/intrinsic", on_sample("reward/intrinsic (deep)"), 4096))
    clocks, logs, events = [], [], []
    subscriptions.append(node.create_subscription(
        Clock, "/clock", lambda m: clocks.append(m.clock.sec), qos_profile_sensor_data))
    subscriptions.append(node.create_subscription(
        Log, "/rosout", lambda m: logs.append({"name": m.name, "file": m.file, "line": m.line,
                                               "function": m.function, "level": m.level,
                                               "msg": m.msg[:200]}), LATCHED))
    subscriptions.append(node.create_subscription(
        ParameterEvent, "/parameter_events",
        lambda m: events.append({"node": m.node,
                                 "new": [p.name for p in m.new_parameters],
                                 "changed": {p.name: value_of(p.value) for p in m.changed_parameters}}),
        LATCHED))
    print("ready", flush=True)

    deadline = time.monotonic() + timeout
    graph, params = None, None
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        names = {f"{n_ns.rstrip('/')}/{n}" for n, n_ns in node.get_node_names_and_namespaces()}
        publishing = node.count_publishers(f"{ns}/reward/intrinsic") > 0
        if graph is None and publishing and all(f"{ns}/{e}" in names for e in expected):
            # Let discovery of every endpoint settle before looking at the graph.
            settle = time.monotonic() + 2.0
            while time.monotonic() < settle:
                rclpy.spin_once(node, timeout_sec=0.05)
            graph = describe_graph(node)
            params = exercise_parameters(node, f"{ns}/intrinsic_reward")
            print("seen", flush=True)
        if params is not None and steps["reward/intrinsic"] and "mid_run" not in params:
            params["mid_run"] = set_parameter(node, f"{ns}/intrinsic_reward", "lambda_object", 0.5)
        if graph is not None and all(steps.values()) and time.monotonic() - last["t"] > 3.0:
            break
    # A few more spins so the parameter events of the sets arrive.
    for _ in range(20):
        rclpy.spin_once(node, timeout_sec=0.05)
    with open(out_path, "w") as out:
        json.dump({"steps": steps, "clock_samples": len(clocks), "rosout": logs,
                   "parameter_events": events, "graph": graph, "params": params}, out)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def value_of(v):
    return {ParameterType.PARAMETER_BOOL: v.bool_value,
            ParameterType.PARAMETER_INTEGER: v.integer_value,
            ParameterType.PARAMETER_DOUBLE: v.double_value,
            ParameterType.PARAMETER_STRING: v.string_value}.get(v.type, None)


def describe_graph(node):
    topics = {}
    for name, types in node.get_topic_names_and_types():
        endpoints = [(i.node_namespace, i.node_name)
                     for i in node.get_publishers_info_by_topic(name)
                     + node.get_subscriptions_info_by_topic(name)]
        topics[name] = {"types": types, "endpoints": [f"{a.rstrip('/')}/{b}" for a, b in endpoints]}
    nodes = sorted(f"{n_ns.rstrip('/')}/{n}" for n, n_ns in node.get_node_names_and_namespaces())
    return {"topics": topics, "nodes": nodes}


def call(node, srv_type, service, request):
    client = node.create_client(srv_type, service)
    if not client.wait_for_service(timeout_sec=10.0):
        return None
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    return future.result()


def exercise_parameters(node, target):
    out = {}
    listed = call(node, ListParameters, f"{target}/list_parameters", ListParameters.Request())
    out["list"] = None if listed is None else list(listed.result.names)
    names = ["seed", "lambda_robot", "lambda_object", "method"]
    got = call(node, GetParameters, f"{target}/get_parameters", GetParameters.Request(names=names))
    out["get"] = None if got is None else {n: value_of(v) for n, v in zip(names, got.values)}
    described = call(node, DescribeParameters, f"{target}/describe_parameters",
                     DescribeParameters.Request(names=names))
    out["describe"] = None if described is None else {
        d.name: {"type": d.type, "description": d.description, "read_only": d.read_only,
                 "constraints": d.additional_constraints,
                 "float_range": [[r.from_value, r.to_value] for r in d.floating_point_range],
                 "integer_range": [[r.from_value, r.to_value] for r in d.integer_range]}
        for d in described.descriptors}
    out["set"] = {name: set_parameter(node, target, name, value)
                  for name, value in [("lambda_robot", 0.2), ("seed", 3), ("lambda_object", 1.5)]}
    return out


def set_parameter(node, target, name, value):
    v = (ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
         if isinstance(value, float)
         else ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value))
    result = call(node, SetParameters, f"{target}/set_parameters",
                  SetParameters.Request(parameters=[Parameter(name=name, value=v)]))
    return None if result is None else {
        "successful": result.results[0].successful, "reason": result.results[0].reason}


if __name__ == "__main__":
    sys.exit(main())
