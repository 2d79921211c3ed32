"""What an independent Zenoh client (the official Python one) can and cannot
do against a provisioned cell: run by tests/it/system.rs
(`the_router_lets_only_the_gateway_command_and_each_robot_speak_for_itself`),
which then checks on the robots that nothing forged took effect.

usage: acl_attack.py ROUTER_ENDPOINT CREDENTIALS_DIR ROBOT_A ROBOT_B

Prints one JSON line per attempt: {"check": ..., "ok": true|false, "detail": ...},
where ok means the outcome is the one a safe cell must give.
"""

import json
import sys
import time

import zenoh

ENDPOINT, CREDS, A, B = sys.argv[1:5]
P = "haptic/v1/robot"
JSON = zenoh.Encoding.APPLICATION_JSON


def say(check, ok, detail=""):
    print(json.dumps({"check": check, "ok": bool(ok), "detail": str(detail)}), flush=True)


def config(user=None, password=None):
    if user is None:
        c = zenoh.Config()
        c.insert_json5("mode", '"client"')
    else:
        c = zenoh.Config.from_file(f"{CREDS}/{user}.json5")
    c.insert_json5("connect/endpoints", json.dumps([ENDPOINT]))
    c.insert_json5("scouting/multicast/enabled", "false")
    # Fail fast instead of retrying forever (the provisioned files retry).
    c.insert_json5("connect/timeout_ms", "2000")
    c.insert_json5("connect/exit_on_failure", "true")
    if password is not None:
        c.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return c


def refused(check, c):
    try:
        s = zenoh.open(c)
    except zenoh.ZError as e:
        say(check, True, e)
        return
    s.close()
    say(check, False, "the session opened")


def no_reply(session, key, payload):
    replies = list(session.get(key, payload=payload, encoding=JSON, timeout=1.0))
    answers = [r.ok.payload.to_string() for r in replies if r.ok is not None]
    return not answers, answers


def main():
    refused("a client without credentials cannot connect", config())
    refused("a wrong password cannot connect", config(A, "not-the-password"))

    ws = zenoh.open(config("ws"))
    # The workstation reads: the state, published and queried.
    got = []
    sub = ws.declare_subscriber(f"{P}/{A}/state", lambda s: got.append(s))
    deadline = time.monotonic() + 10
    while not got and time.monotonic() < deadline:
        time.sleep(0.01)
    sub.undeclare()
    say("the workstation receives the robot's state", got, len(got))
    replies = [r for r in ws.get(f"{P}/{A}/state", timeout=5.0) if r.ok is not None]
    say("the workstation's state query is answered", len(replies) == 1, len(replies))

    # It cannot command. Each command names the gateway as its source, with
    # an epoch above any the gateway holds: the payload's word counts for
    # nothing (the router refuses the put or the query).
    fence = {"source": "gateway-1", "epoch": int(time.time() * 1000) + 1000}
    goal = {"schema": 3, "goal_id": "forged-goal", **fence,
            "pose": {"position_m": [-0.3, 0.4, 0.3], "rpy_rad": [0, 0, 0]}}
    ws.put(f"{P}/{A}/goal", json.dumps(goal), encoding=JSON)
    slap = {"schema": 3, **fence, "touch": {"kind": "slap", "point_m": [0.1, 0.0, 0.05], "peak_n": 20.0}}
    ws.put(f"{P}/{A}/touch", json.dumps(slap), encoding=JSON)
    ok, answers = no_reply(ws, f"{P}/{B}/reset",
                           json.dumps({"schema": 3, **fence, "by": "ws", "reason": "forged"}))
    say("the workstation's reset query reaches no robot", ok, answers)
    ok, answers = no_reply(ws, f"{P}/{B}/config", json.dumps(
        {"schema": 3, **fence, "by": "ws", "config": {"recognition": {"emergency_force_n": 12.0}}}))
    say("the workstation's configuration push reaches no robot", ok, answers)
    ws.close()

    # A robot speaks only for itself.
    rb = zenoh.open(config(B))
    forged = {"schema": 3, "robot": A, "seq": 1, "stamp_s": time.time(), "state": "raised",
              "cause": "force", "detail": "forged by another robot"}
    rb.put(f"{P}/{A}/emergency", json.dumps(forged), encoding=JSON)
    token = rb.liveliness().declare_token(f"{P}/ghost/alive")
    ok, answers = no_reply(rb, f"{P}/{A}/reset",
                           json.dumps({"schema": 3, **fence, "by": B, "reason": "forged"}))
    say("another robot's reset query is not answered", ok, answers)
    token.undeclare()
    rb.close()
    say("done", True)


main()
