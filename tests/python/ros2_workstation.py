"""A ROS 2 workstation without ROS (tests/it/ros2.rs): zenoh-ros2-sdk, an
independent rmw_zenoh implementation, subscribes to a haptic node's topics;
the official Zenoh client reads the ROS graph's liveliness tokens and, as a
late transient-local subscriber, the latched emergency state.

    ros2_workstation.py live ENDPOINT NAMESPACE SERVO_TOPIC MSGS_DIR
        prints {"ready": ...} once it sees the node, its wrench and its
        sensor health on /diagnostics, then
        one line per servo twist, then {"done": ...} after a zero twist
        that follows non-zero ones.
    ros2_workstation.py latched ENDPOINT KEY
        prints {"latched": [bytes as hex, ...]} from the publisher's cache.
"""

import json
import os
import queue
import sys
import time

import zenoh
import zenoh.ext

OVERRIDE = 'listen/endpoints=["tcp/127.0.0.1:0"];scouting/multicast/enabled=false'


def say(obj):
    print(json.dumps(obj), flush=True)


def raw_session(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def live(endpoint, namespace, servo_topic, msgs_dir):
    os.environ["ZENOH_CONFIG_OVERRIDE"] = OVERRIDE
    from zenoh_ros2_sdk import ROS2Subscriber, get_registry

    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    get_registry(messages_dir=msgs_dir)
    wrenches = queue.Queue()
    twists = queue.Queue()
    diagnostics = queue.Queue()
    ROS2Subscriber(
        topic=f"{namespace}/wrench",
        msg_type="geometry_msgs/msg/WrenchStamped",
        callback=wrenches.put,
        router_ip=host,
        router_port=int(port),
    )
    ROS2Subscriber(
        topic=servo_topic,
        msg_type="geometry_msgs/msg/TwistStamped",
        callback=twists.put,
        router_ip=host,
        router_port=int(port),
    )
    ROS2Subscriber(
        topic="/diagnostics",
        msg_type="diagnostic_msgs/msg/DiagnosticArray",
        callback=diagnostics.put,
        router_ip=host,
        router_port=int(port),
    )
    s = raw_session(endpoint)
    tokens = set()
    s.liveliness().declare_subscriber(
        "@ros2_lv/0/**", lambda sample: tokens.add(str(sample.key_expr)), history=True
    )
    w = wrenches.get(timeout=20)
    d = diagnostics.get(timeout=20)
    deadline = time.time() + 10
    # The graph's tokens come one by one: wait for the node's eight
    # publishers (or the deadline; the test then says what is missing).
    def complete():
        return sum("/MP/" in t and "/haptic_node/" in t for t in list(tokens)) >= 8

    while not complete() and time.time() < deadline:
        time.sleep(0.05)
    say(
        {
            "ready": {
                "frame_id": w.header.frame_id,
                "stamp_sec": w.header.stamp.sec,
                "force": [w.wrench.force.x, w.wrench.force.y, w.wrench.force.z],
                "tokens": sorted(tokens),
                "diagnostics": [
                    {
                        "level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                        "name": st.name,
                        "message": st.message,
                        "hardware_id": st.hardware_id,
                        "values": {kv.key: kv.value for kv in st.values},
                    }
                    for st in d.status
                ],
            }
        }
    )
    moved = 0
    while True:
        t = twists.get(timeout=20)
        lin = [t.twist.linear.x, t.twist.linear.y, t.twist.linear.z]
        say({"twist": lin, "frame_id": t.header.frame_id, "stamp_sec": t.header.stamp.sec})
        if any(abs(x) > 0 for x in lin):
            moved += 1
        elif moved:
            say({"done": moved})
            return


def latched(endpoint, key):
    s = raw_session(endpoint)
    got = queue.Queue()
    sub = zenoh.ext.declare_advanced_subscriber(
        s,
        key,
        lambda sample: got.put(sample.payload.to_bytes().hex()),
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
    )
    first = got.get(timeout=20)
    say({"latched": [first]})
    del sub


if sys.argv[1] == "live":
    live(*sys.argv[2:6])
else:
    latched(*sys.argv[2:4])
