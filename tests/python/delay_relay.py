"""A TCP relay that holds every chunk for a fixed delay before passing it on,
both ways, in order: the delay between two hosts of tests/it/hosts.rs (this
kernel has no netem). Run on a host with `ip netns exec`.

usage: delay_relay.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS

Prints `relaying` once it listens; each accepted connection is relayed to
the target until either side closes. A line on standard input with a number
sets a new delay, in ms (answered `delay <ms>`).
"""

import asyncio
import sys
import threading
import time

LISTEN, TARGET = sys.argv[1], sys.argv[2]
DELAY = float(sys.argv[3]) / 1000.0


def read_delays():
    global DELAY
    for line in sys.stdin:
        try:
            DELAY = float(line.strip()) / 1000.0
            print(f"delay {DELAY * 1000.0:g}", flush=True)
        except ValueError:
            print(f"not a delay in ms: {line.strip()!r}", flush=True)


def split(addr):
    host, port = addr.rsplit(":", 1)
    return host, int(port)


async def pipe(reader, writer):
    """Reads chunks as they come and writes each DELAY after it came."""
    queue = asyncio.Queue()

    async def deliver():
        while True:
            due, chunk = await queue.get()
            if chunk is None:
                break
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(chunk)
            await writer.drain()

    sender = asyncio.create_task(deliver())
    try:
        while True:
            chunk = await reader.read(65536)
            if not chunk:
                break
            queue.put_nowait((time.monotonic() + DELAY, chunk))
    except (ConnectionError, OSError):
        pass
    queue.put_nowait((0.0, None))
    try:
        await sender
    except (ConnectionError, OSError):
        pass
    writer.close()


async def relay(client_reader, client_writer):
    host, port = split(TARGET)
    try:
        target_reader, target_writer = await asyncio.open_connection(host, port)
    except OSError:
        client_writer.close()
        return
    await asyncio.gather(
        pipe(client_reader, target_writer),
        pipe(target_reader, client_writer),
    )


async def main():
    threading.Thread(target=read_delays, daemon=True).start()
    host, port = split(LISTEN)
    server = await asyncio.start_server(relay, host, port)
    print("relaying", flush=True)
    async with server:
        await server.serve_forever()


asyncio.run(main())
