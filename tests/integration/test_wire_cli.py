"""The real `zenoh subscribe --decoder mapf` (zenoh-cli) prints a JSON line per message of ours."""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from mapf.wire.examples import HEADER, examples
from mapf.wire.keys import Keys
from mapf.wire.messages import MetricsMsg, WeightsMsg
from mapf.wire.pubsub import Publishers
from tests.integration.services_helpers import lines_of, zenoh_cli_subscribe


def _key_for(keys: Keys, kind: str) -> str:
    return {
        "obs": keys.obs("e1", "w1"), "act": keys.act("e1", "w1"),
        "transitions": keys.replay_insert("0"), "sample_reply": keys.replay_sample("0"),
        "replay_info": keys.replay_info("0"), "weights": keys.weights("0", "w1"),
        "target": keys.target("0"), "metrics": keys.metrics("env_worker", "e1"),
        "ctl": keys.ctl("checkpoint"), "frame": keys.frame("e1"),
    }[kind]


def test_zenoh_cli_prints_one_json_line_per_message(
    router_endpoint: str, open_client: Callable[[], zenoh.Session], keys: Keys
) -> None:
    err_path = Path(f"/tmp/wire_cli_{uuid.uuid4().hex[:8]}.err")
    cmd = zenoh_cli_subscribe(router_endpoint, f"{keys.prefix}/**")
    with err_path.open("w") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
    lines = lines_of(proc.stdout)
    pubs = Publishers(open_client())
    try:
        # The CLI takes a moment to start and subscribe: probe until it prints something.
        probe_key = keys.metrics("probe", "p")
        deadline = time.monotonic() + 20
        first = None
        while first is None and time.monotonic() < deadline:
            assert proc.poll() is None, err_path.read_text()
            pubs.publish(probe_key, MetricsMsg(**HEADER, service="probe", id="p", counters={}))
            with contextlib.suppress(queue.Empty):
                first = lines.get(timeout=0.3)
        assert first is not None, f"zenoh-cli printed nothing: {err_path.read_text()}"
        assert json.loads(first)["key"] == probe_key
        while not lines.empty():  # probes still in flight
            lines.get()
        time.sleep(0.3)
        while not lines.empty():
            lines.get()

        sent = examples()
        for kind, msg in sent.items():
            pubs.publish(_key_for(keys, kind), msg.model_copy(update={"seq": 100}))
        pubs.put(keys.ctl("stop"), b"\x00not msgpack")
        out: list[dict[str, Any]] = []
        deadline = time.monotonic() + 10
        while len(out) < len(sent) + 1 and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                continue
            assert line.endswith("\n") and line.count("\n") == 1
            rec = json.loads(line)
            if rec.get("key") != probe_key:
                out.append(rec)
    finally:
        pubs.close()
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert len(out) == len(sent) + 1, out
    by_type = {r["type"]: r for r in out if "type" in r}
    assert set(by_type) == set(sent)
    for kind, rec in by_type.items():
        assert rec["key"] == _key_for(keys, kind)
        assert (rec["producer"], rec["seq"]) == ("host-1", 100)
    w = sent["weights"]
    assert isinstance(w, WeightsMsg)
    assert by_type["weights"]["theta_sum"]["crc32"] == f"{w.checksum:08x}"
    assert by_type["obs"]["body_ids"] == {"dtype": "int64", "shape": [4], "min": 0, "max": 3}
    (bad,) = [r for r in out if "error" in r]
    assert bad["key"] == keys.ctl("stop")
    err_path.unlink(missing_ok=True)
