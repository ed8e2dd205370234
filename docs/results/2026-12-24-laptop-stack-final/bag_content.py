"""Digest of an expert bag's content without its time stamps.

Two collections of the same seed differ in their files (the messages' header stamps and the
recording times are wall-clock times) but must hold the same messages otherwise. Prints one
SHA-256 per bag over the decoded observation, command, task-status and intention messages,
headers left out. Needs `pip install mcap mcap-ros2-support`.

    python bag_content.py runs/laptop/stack_*/seed_1/expert_bag/expert_bag_0.mcap
"""

import hashlib
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

TOPICS = ["/lfgp/observation", "/lfgp/command", "/lfgp/task_status", "/lfgp/intention"]


def without_stamps(value):
    if hasattr(value, "__slots__"):
        return {k: without_stamps(getattr(value, k)) for k in value.__slots__ if k not in ("header", "stamp")}
    if isinstance(value, (list, tuple)):
        return [without_stamps(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def content_digest(path):
    digest, count = hashlib.sha256(), 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, message in reader.iter_decoded_messages(topics=TOPICS):
            digest.update(channel.topic.encode())
            digest.update(repr(without_stamps(message)).encode())
            count += 1
    return digest.hexdigest(), count


for bag in sys.argv[1:]:
    print(bag, *content_digest(bag))
