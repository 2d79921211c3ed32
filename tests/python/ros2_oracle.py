"""rosbags as the oracle of haptic's ROS 2 messages (tests/it/ros2.rs).

Reads on stdin {"root": <repo>, "hashes": {type: RIHS01 computed by
haptic}, "messages": [{"type": ..., "hex": CDR bytes by haptic}]} and
prints one JSON line: for every type, the hash rosbags computes from the
repository's .msg files (and, for standard types, from rosbags' own Jazzy
definitions), and every message as rosbags decodes it.
"""

import dataclasses
import json
import math
import pathlib
import sys

import numpy
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def plain(v):
    if dataclasses.is_dataclass(v):
        return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v) if not f.name.startswith("__")}
    if isinstance(v, numpy.ndarray):
        return [plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, float) and math.isnan(v):
        return "NaN"
    if isinstance(v, (numpy.floating, numpy.integer, numpy.bool_)):
        return plain(v.item())
    return v


def main():
    req = json.load(sys.stdin)
    root = pathlib.Path(req["root"]) / "ros2"
    ours = get_typestore(Stores.EMPTY)
    types = {}
    for path in sorted(root.glob("*/**/msg/*.msg")):
        pkg = path.parent.parent.name
        name = f"{pkg}/msg/{path.stem}"
        types.update(get_types_from_msg(path.read_text(), name))
    ours.register(types)
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    hashes = {}
    for t in req["hashes"]:
        hashes[t] = {
            "files": ours.hash_rihs01(t),
            "jazzy": jazzy.hash_rihs01(t) if t in jazzy.fielddefs else None,
        }
    decoded = []
    for m in req["messages"]:
        msg = ours.deserialize_cdr(bytes.fromhex(m["hex"]), m["type"])
        decoded.append(plain(msg))
    print(json.dumps({"hashes": hashes, "decoded": decoded, "types": sorted(types)}))


main()
