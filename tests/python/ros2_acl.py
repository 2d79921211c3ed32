"""ROS 2 through a provisioned cell's router, with the official Zenoh client
and rmw_zenoh's keys: run by tests/it/ros2.rs
(`a_provisioned_cell_carries_ros_2_and_keeps_haptics_names_to_the_robot`).

usage: ros2_acl.py ROUTER CREDENTIALS_DIR ROBOT NAMESPACE WRENCH_KEY POSE_KEY LATCH_KEY GOAL_KEY
(the data keys of the robot's wrench, the arm's pose, the latched emergency
state and the robot's goal_pose)

Users: `ros-pc` (a ROS machine: the arm's driver), `ws` (a workstation),
`gateway-1` and ROBOT's own credentials. The ROS machine (allowed to write under /arm only)
publishes the arm's pose at 50 Hz for the whole run. Prints one JSON line per check:
{"check": ..., "ok": true|false, "detail": ...}, then {"check": "done"}.
"""

import json
import struct
import sys
import threading
import time
import uuid

import zenoh
import zenoh.ext

ENDPOINT, CREDS, ROBOT, NS, WRENCH_KEY, POSE_KEY, LATCH_KEY, GOAL_KEY = sys.argv[1:9]
DOMAIN = 0
WINDOW_S = 1.5
# Subscribers and tokens live as long as the run.
KEEP = []


def say(check, ok, detail=""):
    print(json.dumps({"check": check, "ok": bool(ok), "detail": str(detail)}), flush=True)


def session(user):
    c = zenoh.Config.from_file(f"{CREDS}/{user}.json5")
    c.insert_json5("connect/endpoints", json.dumps([ENDPOINT]))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/timeout_ms", "5000")
    c.insert_json5("connect/exit_on_failure", "true")
    return zenoh.open(c)


def header(frame):
    """XCDR1 little-endian: encapsulation, stamp, frame_id (padded to 8)."""
    now = time.time()
    b = bytearray(b"\0\1\0\0") + struct.pack("<iI", int(now), int(now % 1 * 1e9))
    s = frame.encode() + b"\0"
    b += struct.pack("<I", len(s)) + s
    while (len(b) - 4) % 8:
        b += b"\0"
    return b


def pose(frame):
    return bytes(header(frame) + struct.pack("<7d", 0.3, 0.4, 0.3, 0.0, 0.0, 0.0, 1.0))


def wrench(frame):
    return bytes(header(frame) + struct.pack("<6d", 0, 0, 50.0, 0, 0, 0))


def frame_of(payload):
    (n,) = struct.unpack_from("<I", payload, 12)
    return payload[16 : 16 + n - 1].decode(errors="replace")


class Attach:
    """rmw_zenoh's attachment: sequence, source time, GID."""

    def __init__(self):
        self.gid, self.seq = uuid.uuid4().bytes, 0

    def __call__(self):
        self.seq += 1
        return struct.pack("<qqB", self.seq, time.time_ns(), 16) + self.gid


def frames_seen(s, key):
    """Every frame_id that reaches `s` on `key`, in order."""
    seen = []
    KEEP.append(s.declare_subscriber(key, lambda x: seen.append(frame_of(x.payload.to_bytes()))))
    return seen


def until(cond, seconds):
    deadline = time.monotonic() + seconds
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.01)
    return cond()


def main():
    ros, ws, rb, gw = session("ros-pc"), session("ws"), session(ROBOT), session("gateway-1")
    stop = threading.Event()

    # The arm's driver: the armor's pose at 50 Hz, frame base_link.
    def driver():
        pub = ros.declare_publisher(POSE_KEY)
        attach = Attach()
        while not stop.is_set():
            pub.put(pose("base_link"), attachment=attach())
            time.sleep(0.02)

    threading.Thread(target=driver, daemon=True).start()

    # The ROS graph, from the ROS machine: the node and its publishers.
    tokens = set()
    KEEP.append(ros.liveliness().declare_subscriber(
        f"@ros2_lv/{DOMAIN}/**", lambda s: tokens.add(str(s.key_expr)), history=True
    ))
    mangled = NS.replace("/", "%")
    node = lambda: [t for t in tokens if f"/NN/%/{mangled}/" in t]
    say("the ROS machine sees the node in the ROS graph", until(node, 20), node())

    # The wrench, with its attachment, at the ROS machine and a workstation.
    got = {"ros": [], "ws": []}
    for name, s in (("ros", ros), ("ws", ws)):
        KEEP.append(s.declare_subscriber(
            WRENCH_KEY,
            lambda x, name=name: got[name].append(
                (frame_of(x.payload.to_bytes()), len(x.attachment.to_bytes()) if x.attachment else 0)
            ),
        ))
    until(lambda: got["ros"] and got["ws"], 20)
    say("the ROS machine receives the wrench with its attachment",
        got["ros"] and got["ros"][0] == ("haptic_armor", 33), got["ros"][:1])
    say("the workstation receives the wrench", got["ws"][:1] == [("haptic_armor", 33)], got["ws"][:1])

    # A late workstation still gets the latched emergency state (the
    # transient-local publisher's cache, through the router).
    latched = []
    KEEP.append(zenoh.ext.declare_advanced_subscriber(
        ws, LATCH_KEY, lambda x: latched.append(x.payload.to_bytes().hex()),
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
    ))
    say("a late workstation gets the latched emergency state", until(lambda: latched, 20), latched)

    # Forgeries, each watched for by someone who would receive it if the
    # router let it through, while the genuine poses keep arriving.
    ws_poses = frames_seen(ws, POSE_KEY)
    ros_poses = frames_seen(ros, POSE_KEY)
    ws_wrench = frames_seen(ws, WRENCH_KEY)
    say("the workstation receives the arm's poses", until(lambda: "base_link" in ws_poses, 10),
        ws_poses[:1])

    # A gateway publishes goal poses (as its ROS node does: a declared
    # publisher, which sends once it learns of the subscriber).
    ros_goals = frames_seen(ros, GOAL_KEY)
    goals = gw.declare_publisher(GOAL_KEY)
    attach = Attach()
    for _ in range(500):
        goals.put(pose("goal-from-gateway"), attachment=attach())
        if until(lambda: ros_goals, 0.02):
            break
    say("a gateway's goal pose reaches the ROS machine", ros_goals, ros_goals[:1])

    gw.put(POSE_KEY, pose("forged-by-gateway"), attachment=Attach()())
    ros.put(WRENCH_KEY, wrench("forged-by-ros"), attachment=Attach()())
    # A wildcard put is not stopped by a deny rule (Zenoh's ACL applies a
    # rule only to keys it includes): the ROS user's allowed keys are.
    ros.put(f"{DOMAIN}/**", wrench("forged-wildcard"), attachment=Attach()())
    ws.put(POSE_KEY, pose("forged-by-ws"), attachment=Attach()())
    rb.put(POSE_KEY, pose("forged-by-robot"), attachment=Attach()())
    zid = ros.info.zid()
    fake = f"@ros2_lv/{DOMAIN}/{zid}/9/9/NN/%/{mangled}/forged_node"
    own = f"@ros2_lv/{DOMAIN}/{zid}/8/8/NN/%/%arm/arm_driver"
    qos = "::,10:,:,:,,"
    fake_pub = (f"@ros2_lv/{DOMAIN}/{zid}/8/9/MP/%/%arm/arm_driver/{mangled}%wrench/"
                f"geometry_msgs::msg::dds_::WrenchStamped_/{WRENCH_KEY.rsplit('/', 1)[1]}/{qos}")
    KEEP.extend(ros.liveliness().declare_token(k) for k in (fake, own, fake_pub))
    n0 = len(ws_poses)
    until(lambda: False, WINDOW_S)
    say("the genuine poses kept arriving", len(ws_poses) - n0 >= 10, len(ws_poses) - n0)
    say("a ROS machine cannot write under haptic's namespace, not even by a wildcard",
        ws_wrench and not {"forged-by-ros", "forged-wildcard"} & set(ws_wrench),
        sorted(set(ws_wrench)))
    say("a workstation cannot publish the arm's pose",
        "forged-by-ws" not in ros_poses, sorted(set(ros_poses)))
    say("a gateway cannot publish the arm's pose",
        "forged-by-gateway" not in ros_poses, sorted(set(ros_poses)))
    say("a robot cannot publish the arm's pose",
        "forged-by-robot" not in ros_poses and "forged-by-robot" not in ws_poses,
        sorted(set(ros_poses)))
    ws_tokens = set()
    KEEP.append(ws.liveliness().declare_subscriber(
        f"@ros2_lv/{DOMAIN}/**", lambda s: ws_tokens.add(str(s.key_expr)), history=True
    ))
    until(lambda: own in ws_tokens and any(f"/NN/%/{mangled}/" in t for t in ws_tokens), 10)
    say("the ROS machine's own node shows in the graph, haptic's node too",
        own in ws_tokens and any(f"/NN/%/{mangled}/" in t for t in ws_tokens),
        [t for t in ws_tokens if "/NN/" in t])
    say("nobody else can add a node to haptic's namespace or a publisher of its topics",
        fake not in ws_tokens and fake_pub not in ws_tokens,
        [t for t in ws_tokens if "forged" in t or "arm_driver" in t])
    stop.set()
    say("done", True)


main()
