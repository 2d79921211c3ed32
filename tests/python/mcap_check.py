"""Reads an MCAP recording with the official Python `mcap` reader and
decodes every message with `rosbags` from the recording's own ros2msg
schemas (tests/it/ros2.rs). Prints one JSON line: the header's profile and
library, the messages per topic, and every haptic_msgs/msg/Command's
command in order. A file cut short is read up to where it ends
(`"truncated": true`).
"""

import json
import struct
import sys

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def main(path):
    store = get_typestore(Stores.EMPTY)
    registered = set()
    counts = {}
    commands = []
    header = None
    truncated = False
    with open(path, "rb") as f:
        reader = NonSeekingReader(f)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if schema.name not in registered:
                    if schema.encoding != "ros2msg":
                        raise SystemExit(f"schema {schema.name}: encoding {schema.encoding}")
                    store.register(get_types_from_msg(schema.data.decode(), schema.name))
                    registered.add(schema.name)
                if channel.message_encoding != "cdr":
                    raise SystemExit(f"{channel.topic}: encoding {channel.message_encoding}")
                try:
                    msg = store.deserialize_cdr(message.data, schema.name)
                except Exception as e:  # a decode error is a failure, never "truncated"
                    raise SystemExit(f"{channel.topic}: message {message.sequence} does not decode: {e!r}")
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                if schema.name == "haptic_msgs/msg/Command":
                    commands.append(msg.command)
        except (McapError, EOFError, ValueError, struct.error) as e:
            truncated = True
            reason = repr(e)
    with open(path, "rb") as f:
        try:
            header = NonSeekingReader(f).get_header()
        except (McapError, EOFError, ValueError, struct.error):
            header = None
    out = {
        "profile": header.profile if header else None,
        "library": header.library if header else None,
        "counts": counts,
        "commands": commands,
        "schemas": sorted(registered),
        "truncated": truncated,
    }
    if truncated:
        out["reason"] = reason
    print(json.dumps(out))


main(sys.argv[1])
