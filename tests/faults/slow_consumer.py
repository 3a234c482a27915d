"""A slow subscriber for the fault tests: every key of a run, drained at a fixed slow rate.

    python -m tests.faults.slow_consumer ENDPOINT RATE_PER_S KEY_EXPR [KEY_EXPR ...]

Prints one JSON line on SIGTERM: samples received, dropped by its own bounded queues, handled.
"""

from __future__ import annotations

import json
import signal
import sys
import threading

from mapf.wire.pubsub import BoundedSubscriber
from mapf.wire.session import open_session
from mapf.wire.settings import ZenohSettings


def main() -> None:
    endpoint, rate, key_exprs = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(ZenohSettings(mode="client", connect=[endpoint]), timeout_s=5)
    subs = [BoundedSubscriber(session, k, maxsize=16) for k in key_exprs]
    handled = 0
    print("ready", flush=True)
    while not stop.is_set():
        for sub in subs:
            if sub.queue.qsize():
                sub.queue.get_nowait()
                handled += 1
        stop.wait(1.0 / rate)  # the slow disk: one sample per queue and tick at most
    print(json.dumps({"received": sum(s.received for s in subs),
                      "dropped": sum(s.dropped for s in subs), "handled": handled}), flush=True)
    session.close()


if __name__ == "__main__":
    main()
