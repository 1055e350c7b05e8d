"""Reads a bag written by softmanip's Rust recorder with third-party readers and checks that every
message decodes to the value that was written.

usage: check_bag.py BAG_DIR EXPECTED_JSON

EXPECTED_JSON holds {"compression": "zstd", "messages": [{"topic", "type", "log_time",
"publish_time", "value"}...]} in log-time order, where "value" is the message as serde writes it.
Readers: mcap + mcap-ros2-support (the .mcap file), rosbags (the bag directory with its
metadata.yaml, and the lone .mcap file). Prints one line per check and exits non-zero on the
first mismatch.
"""

import dataclasses
import json
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


class Mismatch(Exception):
    pass


def field_names(obj):
    """The message's field names as the reader built them, or None for a non-message."""
    if dataclasses.is_dataclass(obj):
        names = [f.name for f in dataclasses.fields(obj)]
    else:
        names = getattr(type(obj), "__slots__", None)
        if names is None:
            return None
    # rosbags adds a __msgtype__ field that is not part of the definition, and lists constants
    # (upper case by ROS's naming rules, which keep field names lower case) beside the fields.
    return [name for name in names if not name.startswith("__") and not name.isupper()]


def compare(where, got, want):
    if isinstance(want, dict):
        names = field_names(got)
        if names is None:
            raise Mismatch(f"{where}: expected a message, got {got!r}")
        if sorted(names) != sorted(want):
            raise Mismatch(f"{where}: fields {names} differ from {sorted(want)}")
        for name, value in want.items():
            compare(f"{where}.{name}", getattr(got, name), value)
    elif isinstance(want, list):
        got = list(got)
        if len(got) != len(want):
            raise Mismatch(f"{where}: {len(got)} entries, expected {len(want)}")
        for index, (g, w) in enumerate(zip(got, want)):
            compare(f"{where}[{index}]", g, w)
    elif isinstance(want, bool):
        if type(got).__name__ not in ("bool", "bool_") or bool(got) != want:
            raise Mismatch(f"{where}: {got!r}, expected {want!r}")
    elif isinstance(want, int):
        if int(got) != got or int(got) != want:
            raise Mismatch(f"{where}: {got!r}, expected {want!r}")
    elif isinstance(want, float):
        if float(got) != want:
            raise Mismatch(f"{where}: {got!r}, expected {want!r}")
    elif isinstance(want, str):
        if got != want:
            raise Mismatch(f"{where}: {got!r}, expected {want!r}")
    else:
        raise Mismatch(f"{where}: cannot compare with {want!r}")


def check_messages(reader_name, decoded, expected):
    """decoded: iterable of (topic, type, log_time, message).

    Readers return messages in log-time order, while a recorder with several subscriptions may
    write them slightly out of that order, so messages are matched by (topic, type, log time),
    in order within each key.
    """
    pending = {}
    for want in expected:
        pending.setdefault((want["topic"], want["type"], want["log_time"]), []).append(want)
    count = 0
    for topic, msgtype, log_time, message in decoded:
        candidates = pending.get((topic, msgtype, log_time))
        if not candidates:
            raise Mismatch(
                f"{reader_name}: message {count} {(topic, msgtype, log_time)} was not written "
                f"(or is read more often than written)"
            )
        want = candidates.pop(0)
        compare(f"{reader_name} message {count} ({topic} at {log_time})", message, want["value"])
        count += 1
    if count != len(expected):
        raise Mismatch(f"{reader_name}: {count} messages, expected {len(expected)}")
    print(f"ok: {reader_name}: {count} messages decode to the written values")


def check_with_mcap(mcap_path, expected, compression):
    with open(mcap_path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            raise Mismatch(f"mcap: profile {header.profile!r}, expected 'ros2'")
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise Mismatch("mcap: the file has no summary with statistics")
        if summary.statistics.message_count != len(expected):
            raise Mismatch(
                f"mcap: statistics say {summary.statistics.message_count} messages, "
                f"expected {len(expected)}"
            )
        for schema in summary.schemas.values():
            if schema.encoding != "ros2msg":
                raise Mismatch(f"mcap: schema {schema.name} has encoding {schema.encoding!r}")
        for channel in summary.channels.values():
            if channel.message_encoding != "cdr":
                raise Mismatch(f"mcap: channel {channel.topic} encoding {channel.message_encoding!r}")
        found = {index.compression for index in summary.chunk_indexes}
        if found != {compression}:
            raise Mismatch(f"mcap: chunk compression {found}, expected {{{compression!r}}}")
        print(
            f"ok: mcap: profile ros2, {len(summary.schemas)} ros2msg schemas, "
            f"{len(summary.chunk_indexes)} {compression} chunks, CRCs valid"
        )
        check_messages(
            "mcap-ros2-support",
            (
                (channel.topic, schema.name, message.log_time, decoded)
                for schema, channel, message, decoded in reader.iter_decoded_messages()
            ),
            expected,
        )


def check_with_rosbags(name, path, expected):
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        decoded = (
            (connection.topic, connection.msgtype, timestamp, reader.deserialize(raw, connection.msgtype))
            for connection, timestamp, raw in reader.messages()
        )
        check_messages(name, decoded, expected)


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    bag_dir = Path(sys.argv[1])
    expected_doc = json.loads(Path(sys.argv[2]).read_text())
    expected = expected_doc["messages"]
    mcap_files = sorted(bag_dir.glob("*.mcap"))
    if len(mcap_files) != 1:
        print(f"FAIL: expected one .mcap file in {bag_dir}, found {mcap_files}", file=sys.stderr)
        return 1
    try:
        check_with_mcap(mcap_files[0], expected, expected_doc["compression"])
        check_with_rosbags("rosbags (bag directory + metadata.yaml)", bag_dir, expected)
        check_with_rosbags("rosbags (.mcap file)", mcap_files[0], expected)
    except Mismatch as err:
        print(f"FAIL: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
