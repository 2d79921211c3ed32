"""An independent armor driver for a live haptic node (tests/it/safety.rs):
a rigid shell on the default three three-axis sensors (config/node.toml),
simulated here with numpy, not with haptic's own simulator, published over
Zenoh with the official Python client at 1 kHz as a sensor driver would
(`robot/<id>/sensors`, each sample stamped).

    armor_driver.py ROUTER ROBOT NOISE_N LEAN_N SEED

It waits for the node's state queryable to answer, then plays:

Physics: the loads on the sensors balance the external force and the
shell's weight (0.313 kg at its centre of mass) and are the minimum-norm
split (rigid mounts of equal stiffness: r = J^T (J J^T)^-1 w); each channel
has its own bias (0.3 N 1-sigma) and white noise of NOISE_N 1-sigma.

The timeline (driver time, s):
    0      a hand leans LEAN_N on the top face (with a 9 Hz, 2 % tremor)
           from before the first sample, when LEAN_N > 0; else untouched
    3      the state is read: tared? its note?
    10.5   the state is read (a node that could not tare raised its alarm)
    3-7    an overload: 10 N/s on the top face, from 0 to 40 N, then
           held 0.5 s and released over 0.5 s
    10     a slap on the top face: 15 N, a 10 ms half sine
    11     the lean (if any) is released
    14     the state is read again
It prints one JSON object: the two states, every command the node sent
with its arrival on this clock, when the shell's true |F| (the lean and
the overload together) first passed the emergency threshold (25 N), and
when the slap began.
"""

import json
import math
import sys
import threading
import time

import numpy as np
import zenoh

endpoint, robot, noise_n, lean_n, seed = sys.argv[1:6]
noise_n, lean_n, seed = float(noise_n), float(lean_n), int(seed)
base = f"haptic/v1/robot/{robot}"
rng = np.random.default_rng(seed)

# The default armor: three three-axis sensors, axes along the armor frame's.
sensors = np.array([[0.080, 0.0, 0.0], [-0.080, 0.040, 0.0], [-0.080, -0.040, 0.0]])
mass, com = 0.313, np.array([0.0, 0.0, 0.0535])
g = np.array([0.0, 0.0, -9.80665])


def skew(p):
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


# J maps the nine readings to the wrench [F; M] about the origin.
J = np.zeros((6, 9))
for i, p in enumerate(sensors):
    J[:3, 3 * i : 3 * i + 3] = np.eye(3)
    J[3:, 3 * i : 3 * i + 3] = skew(p)
split = J.T @ np.linalg.inv(J @ J.T)
bias = rng.normal(0.0, 0.3, 9)

TOP = np.array([0.03, 0.01, 0.107])
LEAN_AT = np.array([0.06, 0.02, 0.107])
SLAP_AT = np.array([0.0, 0.0, 0.107])
RATE, PEAK = 10.0, 40.0
RAMP_T0 = 3.0
HOLD_END = RAMP_T0 + PEAK / RATE + 0.5
SLAP_T0, SLAP_S, SLAP_N = 10.0, 0.010, 15.0
LEAN_END = 11.0
END = 14.0
THRESHOLD = 25.0


def forces(t):
    """The point forces on the shell at t: (point, force) pairs."""
    out = []
    if lean_n > 0 and t < LEAN_END:
        tremor = 1.0 + 0.02 * math.sin(2 * math.pi * 9.0 * t)
        out.append((LEAN_AT, np.array([0.0, 0.0, -lean_n * tremor])))
    if RAMP_T0 <= t < HOLD_END + 0.5:
        if t < RAMP_T0 + PEAK / RATE:
            f = RATE * (t - RAMP_T0)
        elif t < HOLD_END:
            f = PEAK
        else:
            f = PEAK * (1.0 - (t - HOLD_END) / 0.5)
        out.append((TOP, np.array([0.0, 0.0, -f])))
    if SLAP_T0 <= t < SLAP_T0 + SLAP_S:
        f = SLAP_N * math.sin(math.pi * (t - SLAP_T0) / SLAP_S)
        out.append((SLAP_AT, np.array([0.0, 0.0, -f])))
    return out


def readings(t):
    w = np.zeros(6)
    w[:3] = mass * g
    w[3:] = np.cross(com, mass * g)
    for p, f in forces(t):
        w[:3] += f
        w[3:] += np.cross(p, f)
    return split @ w + bias + rng.normal(0.0, noise_n, 9)


conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")

commands = []
start = None
lock = threading.Lock()


def on_command(sample):
    c = json.loads(sample.payload.to_bytes())
    with lock:
        at = time.perf_counter() - start if start is not None else None
        commands.append({"at": at, "command": c["command"], "cause": c.get("cause"), "force_norm_n": c["force_norm_n"], "force_rate_n_per_s": c["force_rate_n_per_s"]})


def state(s):
    for reply in s.get(f"{base}/state", timeout=2.0):
        if reply.ok is None:
            continue
        v = json.loads(reply.ok.payload.to_bytes())
        h = v.get("health", {})
        return {"tared": v["tared"], "tare_note": v.get("tare_note"), "health": h.get("level"), "message": h.get("message"), "alarm": h.get("tare", {}).get("alarm")}
    return None


with zenoh.open(conf) as s:
    s.declare_subscriber(f"{base}/command", on_command)
    pub = s.declare_publisher(f"{base}/sensors")
    # The node is up once its state queryable answers (15 s at most).
    deadline = time.time() + 15
    while state(s) is None:
        if time.time() > deadline:
            sys.exit(f"no state from {robot}")
        time.sleep(0.1)
    time.sleep(0.2)
    states = {}
    crossed = None
    start = time.perf_counter()
    k = 0
    while True:
        t = k * 1e-3
        if t >= END:
            break
        if t >= RAMP_T0 and "before" not in states:
            states["before"] = state(s)
        if t >= LEAN_END - 0.5 and "alarmed" not in states:
            states["alarmed"] = state(s)
        # Paced by this clock; a late sample is sent at once (its stamp
        # keeps its time).
        wait = start + t - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        if crossed is None and np.linalg.norm(sum((f for _, f in forces(t)), np.zeros(3))) > THRESHOLD:
            crossed = t
        r = readings(t)
        pub.put(json.dumps({"schema": 3, "readings": r.tolist(), "stamp_s": 1000.0 + t}))
        k += 1
    time.sleep(0.3)
    states["after"] = state(s)
    with lock:
        print(json.dumps({
            "states": states,
            "commands": commands,
            "crossed_s": crossed,
            "slap_s": SLAP_T0,
            "samples": k,
            "late_s": time.perf_counter() - start - END,
        }), flush=True)
