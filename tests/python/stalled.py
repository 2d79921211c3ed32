"""A workstation that stops reading: it subscribes to everything under
haptic/v1/ and its callback never returns, so its session stops taking data
from the router. Used by tests/it/system.rs:

    python stalled.py <router endpoint>

Prints `stalled` once the callback is stuck, then stays until killed.
"""

import json
import sys
import threading

import zenoh

conf = zenoh.Config()
conf.insert_json5("mode", json.dumps("client"))
conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
conf.insert_json5("scouting/multicast/enabled", "false")

forever = threading.Event()
once = threading.Lock()


def stuck(_sample):
    if once.acquire(blocking=False):
        print("stalled", flush=True)
    forever.wait()


session = zenoh.open(conf)
session.declare_subscriber("haptic/v1/**", stuck)
print("subscribed", flush=True)
forever.wait()
