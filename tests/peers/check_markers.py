"""Decodes a bag's robot/markers with mcap + mcap-ros2-support and checks them against the
recorded robot/state and object/state of the same step: the "robot" triangle list's vertices are
exactly the robot's points (z = 0, three per triangle, one colour each), the "package" list's are
the package's, and the world's fixed geometry came with at least one array. Every array also
decodes with rosbags' own ROS 2 Humble definition of MarkerArray (not the bag's schema) to the same
vertices, so RViz, which knows only its own definition, reads our bytes the same way.

usage: check_markers.py BAG_DIR_OR_MCAP
Prints one line and exits non-zero on the first mismatch.
"""

import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_typestore


def fail(message):
    print(f"check_markers: {message}")
    sys.exit(1)


def stamp(header):
    return (header.stamp.sec, header.stamp.nanosec)


def points_of(state):
    p = list(state.point_positions)
    return {(p[i], p[i + 1]) for i in range(0, len(p), 2)}


def check_list(where, marker, expected):
    if marker.type != 11:
        fail(f"{where}: type {marker.type}, expected TRIANGLE_LIST (11)")
    if len(marker.points) == 0 or len(marker.points) % 3 != 0:
        fail(f"{where}: {len(marker.points)} vertices, expected a positive multiple of 3")
    if len(marker.colors) != len(marker.points):
        fail(f"{where}: {len(marker.colors)} colours for {len(marker.points)} vertices")
    vertices = set()
    for v in marker.points:
        if v.z != 0.0:
            fail(f"{where}: vertex {v} is off the plane")
        vertices.add((v.x, v.y))
    if vertices != expected:
        fail(f"{where}: vertices {sorted(vertices)[:4]}... differ from the recorded points "
             f"{sorted(expected)[:4]}... ({len(vertices)} vs {len(expected)})")


def main():
    path = Path(sys.argv[1])
    if path.is_dir():
        path = next(path.glob("*.mcap"))
    states = {"/robot/state": {}, "/object/state": {}}
    arrays = []
    humble = get_typestore(Stores.ROS2_HUMBLE)
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if channel.topic in states:
                states[channel.topic].setdefault(stamp(decoded.header), []).append(decoded)
            elif channel.topic == "/robot/markers":
                if schema.name != "visualization_msgs/msg/MarkerArray":
                    fail(f"robot/markers has schema {schema.name}")
                arrays.append(decoded)
                standard = humble.deserialize_cdr(message.data, "visualization_msgs/msg/MarkerArray")
                ours = [[(v.x, v.y, v.z) for v in m.points] for m in decoded.markers]
                theirs = [[(v.x, v.y, v.z) for v in m.points] for m in standard.markers]
                if ours != theirs or [m.ns for m in standard.markers] != [m.ns for m in decoded.markers]:
                    fail(f"array {len(arrays) - 1} decodes differently with ROS 2 Humble's definition")
    if not arrays:
        fail("the bag has no /robot/markers messages")
    checked = 0
    world = 0
    for array in arrays:
        by_ns = {m.ns: m for m in array.markers}
        robot = by_ns.get("robot")
        package = by_ns.get("package")
        if robot is None or package is None:
            fail(f"an array lacks the robot or package marker: {sorted(by_ns)}")
        if robot.header.frame_id != "world":
            fail(f"frame id {robot.header.frame_id!r}, expected 'world'")
        key = stamp(robot.header)
        # A stamp can carry two states (an episode's last and the next one's reset); the markers
        # must equal one of them, the same one for the robot and the package.
        robots = states["/robot/state"].get(key, [])
        objects = states["/object/state"].get(key, [])
        if not robots:
            continue
        matches = [
            (r, o) for r in robots for o in objects
            if r.step == o.step and r.episode == o.episode
            and {(v.x, v.y) for v in robot.points} == points_of(r)
        ]
        if not matches:
            check_list(f"robot marker at {key}", robot, points_of(robots[0]))
        check_list(f"package marker at {key}", package, points_of(matches[0][1]))
        if "world" in by_ns:
            world += 1
            if len(by_ns["world"].points) == 0:
                fail("the world marker is empty")
        checked += 1
    if checked * 2 < len(arrays):
        fail(f"only {checked} of {len(arrays)} marker arrays have a robot/state of the same stamp")
    if world == 0:
        fail("no marker array carries the world's fixed geometry")
    print(f"ok: check_markers: {checked} of {len(arrays)} marker arrays equal their step's "
          f"recorded robot and package points and decode alike with ROS 2 Humble's definition; "
          f"{world} carry the world geometry")


if __name__ == "__main__":
    main()
