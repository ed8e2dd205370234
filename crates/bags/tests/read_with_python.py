#!/usr/bin/env python3
"""Independent readers for lfgp bags: Python `mcap` + `mcap-ros2-support`, and `rosbags`.

Usage: read_with_python.py BAG [--expected FILE.json] [--count N]

Both readers must decode every message of BAG (a rosbag2 directory or a lone .mcap):
  * mcap: every file of the bag (metadata.yaml order), decoded from the ros2msg schema stored
    in the file, in log-time order;
  * rosbags: AnyReader on the directory (metadata.yaml) with types registered from the bag's own
    definitions; every message deserialised and re-serialised to the very same CDR bytes.
With --expected, both message lists (topic, log_time, publish_time, every field) must equal the
JSON the Rust test wrote. With --count, each reader must see exactly N messages.
Prints one JSON line with the counts; exits non-zero on the first difference.
"""

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

try:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
except ImportError as e:
    print(f"{e}: the interop venv lacks the bag readers; run tests/run.sh (it installs tests/interop/requirements.txt)", file=sys.stderr)
    sys.exit(2)


def fail(msg):
    print(f"MISMATCH: {msg}", file=sys.stderr)
    sys.exit(1)


def plain(value):
    """Decoded message (either library) -> plain JSON-like Python values."""
    if dataclasses.is_dataclass(value):
        # Types rosbags builds from a bag's own definitions list the constants (Marker.CUBE, ...)
        # as fields too; ROS field names are lower case and constant names upper case.
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.name != "__msgtype__" and not f.name.isupper()}
    if hasattr(value, "__slots__") and not isinstance(value, (str, bytes)):
        return {k: plain(getattr(value, k)) for k in value.__slots__}
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return plain(value.tolist())
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def same(a, b, path):
    if isinstance(b, dict):
        if not isinstance(a, dict):
            fail(f"{path}: got {a!r}, expected a message")
        if set(a) != set(b):
            fail(f"{path}: fields {sorted(a)} != expected {sorted(b)}")
        for k in b:
            same(a[k], b[k], f"{path}.{k}")
    elif isinstance(b, list):
        if not isinstance(a, list) or len(a) != len(b):
            fail(f"{path}: got {a!r}, expected {b!r}")
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(b, bool) or isinstance(a, bool):
        if bool(a) != bool(b) or type(a) is not type(b):
            fail(f"{path}: got {a!r}, expected {b!r}")
    elif isinstance(b, float) or isinstance(a, float):
        # Rust wrote f32 values in their shortest decimal form; the readers give the f32 as f64.
        if not math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-6):
            fail(f"{path}: got {a!r}, expected {b!r}")
    elif a != b:
        fail(f"{path}: got {a!r}, expected {b!r}")


def read_mcap(bag):
    files = [bag] if bag.is_file() else sorted_files(bag)
    out = []
    for f in files:
        with open(f, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            if header.profile != "ros2":
                fail(f"{f}: profile {header.profile!r}")
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                fail(f"{f}: no summary statistics")
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
                if schema.encoding != "ros2msg" or channel.message_encoding != "cdr":
                    fail(f"{f}: {channel.topic} has {schema.encoding}/{channel.message_encoding}")
                if "offered_qos_profiles" not in channel.metadata:
                    fail(f"{f}: {channel.topic} has no offered_qos_profiles")
                out.append(
                    {
                        "topic": channel.topic,
                        "type": schema.name,
                        "log_time": message.log_time,
                        "publish_time": message.publish_time,
                        "msg": plain(decoded),
                    }
                )
    return out


def sorted_files(bag):
    """metadata.yaml's relative_file_paths, read with rosbags' own YAML loader (ruamel)."""
    from ruamel.yaml import YAML

    meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    if info["version"] != 9:
        fail(f"metadata.yaml version {info['version']}")
    return [bag / p for p in info["relative_file_paths"]]


def read_rosbags(bag):
    out = []
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=typestore) as reader:
        for conn, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            again = reader.typestore.serialize_cdr(msg, conn.msgtype)
            if bytes(again) != bytes(raw):
                fail(f"rosbags re-serialised a {conn.msgtype} on {conn.topic} at {timestamp} to different bytes")
            out.append({"topic": conn.topic, "type": conn.msgtype, "log_time": timestamp, "msg": plain(msg)})
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections if hasattr(c.ext, "offered_qos_profiles")}
    return out, qos


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bag", type=Path)
    ap.add_argument("--expected", type=Path)
    ap.add_argument("--count", type=int)
    args = ap.parse_args()

    via_mcap = read_mcap(args.bag)
    via_rosbags, qos = read_rosbags(args.bag)

    if len(via_mcap) != len(via_rosbags):
        fail(f"mcap read {len(via_mcap)} messages, rosbags {len(via_rosbags)}")
    for a, b in zip(via_mcap, via_rosbags):
        if (a["topic"], a["log_time"]) != (b["topic"], b["log_time"]):
            fail(f"readers disagree on order: {a['topic']}@{a['log_time']} vs {b['topic']}@{b['log_time']}")
        same(b["msg"], a["msg"], f"rosbags vs mcap {a['topic']}@{a['log_time']}")
    if args.count is not None and len(via_mcap) != args.count:
        fail(f"readers saw {len(via_mcap)} messages, expected {args.count}")
    if args.expected is not None:
        expected = json.loads(args.expected.read_text())
        if len(expected) != len(via_mcap):
            fail(f"read {len(via_mcap)} messages, {len(expected)} were written")
        for i, (got, exp) in enumerate(zip(via_mcap, expected)):
            for key in ("topic", "type", "log_time", "publish_time"):
                if got[key] != exp[key]:
                    fail(f"message {i}: {key} {got[key]!r} != {exp[key]!r}")
            same(got["msg"], exp["msg"], f"message {i} ({exp['topic']})")
    topics = {}
    for m in via_mcap:
        topics[m["topic"]] = topics.get(m["topic"], 0) + 1
    print(json.dumps({"mcap": len(via_mcap), "rosbags": len(via_rosbags), "topics": topics, "qos": {t: [f"{p.reliability.name} {p.durability.name} {p.history.name}({p.depth})" for p in q] for t, q in qos.items()}}))


if __name__ == "__main__":
    main()
