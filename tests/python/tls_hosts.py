"""A TLS cell across hosts, from the official Python Zenoh client and a raw
socket: run inside a test's network namespaces by tests/it/tls.rs
(`a_tls_cell_across_two_hosts_admits_only_its_certificates_and_its_link_carries_no_plaintext`).

usage:
  tls_hosts.py listen CONFIG KEY     open a session from CONFIG (a provisioned
                                     client file), print `heard KEY` for the
                                     first sample on KEY, then exit
  tls_hosts.py connect CONFIG        try to open a session from CONFIG (no
                                     retry): print one JSON line
                                     {"connected": bool, "error": str}
  tls_hosts.py capture IFACE FILE    keep every frame IFACE sends or receives
                                     (AF_PACKET) in FILE until a line (or the
                                     end) on stdin;
                                     prints `capturing` once bound, then
                                     `kept N frames, M bytes`
"""

import json
import select
import socket
import sys
import time

ETH_P_ALL = 0x0003


def listen(config, key):
    import zenoh

    s = zenoh.open(zenoh.Config.from_file(config))
    sub = s.declare_subscriber(key)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is not None:
            print(f"heard {sample.key_expr}", flush=True)
            s.close()
            return 0
        time.sleep(0.02)
    print("heard nothing", flush=True)
    return 1


def connect(config):
    import zenoh

    zenoh.init_log_from_env_or("warn")
    c = zenoh.Config.from_file(config)
    c.insert_json5("connect/timeout_ms", "3000")
    c.insert_json5("connect/exit_on_failure", "true")
    try:
        s = zenoh.open(c)
    except zenoh.ZError as e:
        print(json.dumps({"connected": False, "error": str(e)}), flush=True)
        return 0
    s.close()
    print(json.dumps({"connected": True, "error": ""}), flush=True)
    return 0


def capture(iface, path):
    raw = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
    raw.bind((iface, 0))
    frames, size = 0, 0
    with open(path, "wb") as out:
        print("capturing", flush=True)
        while True:
            ready, _, _ = select.select([raw, sys.stdin], [], [])
            if sys.stdin in ready:
                break
            if raw in ready:
                frame = raw.recv(65536)
                frames += 1
                size += len(frame)
                out.write(frame)
    print(f"kept {frames} frames, {size} bytes", flush=True)
    return 0


def main():
    what = sys.argv[1]
    if what == "listen":
        return listen(sys.argv[2], sys.argv[3])
    if what == "connect":
        return connect(sys.argv[2])
    if what == "capture":
        return capture(sys.argv[2], sys.argv[3])
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
