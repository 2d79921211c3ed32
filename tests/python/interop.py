"""A workstation written with the official Python Zenoh client, using only
the documented key expressions and JSON payloads (proto/src/keys.rs,
proto/src/msg.rs). Run by tests/it/system.rs:

    python interop.py <router endpoint> <robot id>

It subscribes to the robot's contacts and commands, queries its state,
sends a virtual touch (a push on the right side towards -x), waits for the
command it causes, and prints one JSON object with what it saw.
"""

import json
import sys
import threading
import time

import zenoh

router, robot = sys.argv[1], sys.argv[2]
base = f"haptic/v1/robot/{robot}"

conf = zenoh.Config()
conf.insert_json5("mode", json.dumps("client"))
conf.insert_json5("connect/endpoints", json.dumps([router]))
conf.insert_json5("scouting/multicast/enabled", "false")

seen = {"commands": [], "contacts": 0, "contact_encoding": None}
got_command = threading.Event()


def on_command(sample):
    seen["commands"].append(json.loads(sample.payload.to_bytes()))
    seen["command_encoding"] = str(sample.encoding)
    got_command.set()


def on_contact(sample):
    seen["contacts"] += 1
    seen["contact_encoding"] = str(sample.encoding)


with zenoh.open(conf) as session:
    session.declare_subscriber(f"{base}/command", on_command)
    session.declare_subscriber(f"{base}/contact", on_contact)

    state = None
    for reply in session.get(f"{base}/state", timeout=10.0):
        state = json.loads(reply.ok.payload.to_bytes())
        break
    if state is None:
        sys.exit("no reply from the state queryable")

    # A gateway's command: as the gateway the node takes commands from, if
    # any, else as a first one.
    fence = state.get("commanded_by") or {"source": "python", "epoch": 1}
    touch = {
        "schema": 3,
        **fence,
        "touch": {
            "kind": "press",
            "point_m": [0.1, 0.0, 0.05],
            "direction": [-1.0, 0.0, 0.0],
            "force_n": 4.0,
        },
    }
    session.put(
        f"{base}/touch",
        json.dumps(touch),
        encoding=zenoh.Encoding.APPLICATION_JSON,
    )
    if not got_command.wait(timeout=10.0):
        sys.exit("no command within 10 s of the touch")
    # The rest of the touch's contacts.
    deadline = time.monotonic() + 10.0
    while seen["contacts"] < 50 and time.monotonic() < deadline:
        time.sleep(0.01)
    print(
        json.dumps(
            {
                "state": {
                    "schema": state["schema"],
                    "robot": state["robot"],
                    "tared": state["tared"],
                    "source": state["source"],
                    "position_m": state["pose"]["position_m"],
                },
                "command": seen["commands"][0],
                "command_encoding": seen["command_encoding"],
                "contacts": seen["contacts"],
                "contact_encoding": seen["contact_encoding"],
            }
        ),
        flush=True,
    )
