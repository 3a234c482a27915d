"""zenoh-cli decoder plugin: one JSON line per payload, errors as JSON, found by entry point."""

from __future__ import annotations

import json
from importlib.metadata import entry_points

import numpy as np
import pytest
import zenoh

from mapf.wire.codec import encode
from mapf.wire.decoder import decode
from mapf.wire.examples import HEADER, examples, weights
from mapf.wire.messages import MESSAGES, MetricsMsg, WireSpec


@pytest.mark.parametrize("kind", sorted(MESSAGES))
def test_one_json_line_per_message(kind: str) -> None:
    msg = examples()[kind]
    line = decode(zenoh.KeyExpr("mapf/r/x/y"), encode(msg))
    assert "\n" not in line
    out = json.loads(line)
    assert out["key"] == "mapf/r/x/y" and out["type"] == kind
    assert (out["producer"], out["epoch"], out["seq"], out["v"]) == ("host-1", 1, 0, 1)
    assert "error" not in out


def test_arrays_are_summarised() -> None:
    out = json.loads(decode("k", encode(examples()["obs"])))
    assert out["body_ids"] == {"dtype": "int64", "shape": [4], "min": 0, "max": 3}
    assert out["rewards"]["min"] == -0.05
    assert out["dones"]["max"] is False
    t = json.loads(decode("k", encode(examples()["transitions"])))
    assert t["batch"]["spatial"]["shape"] == [4, 61]


def test_weights_show_round_length_and_crc() -> None:
    w = weights(WireSpec(obs_dim=30, n_actions=5, hidden=(16,)))
    out = json.loads(decode("k", encode(w)))
    assert out["round"] == 4 and out["slot_count"] == 3
    assert out["theta_sum"] == {"dtype": "float32", "len": w.spec.n_params,
                                "crc32": f"{w.checksum:08x}"}
    t = json.loads(decode("k", encode(examples()["target"])))
    assert t["version"] == 4 and set(t["theta"]) == {"dtype", "len", "crc32"}


def test_non_finite_numbers_stay_valid_json() -> None:
    m = MetricsMsg(**HEADER, service="s", id="i", counters={"loss": float("nan")})
    out = json.loads(decode("k", encode(m)))
    assert out["counters"]["loss"] == "nan"
    obs = examples()["obs"].model_copy(update={"rewards": np.array([np.inf, 0, 0, 0], np.float32)})
    json.loads(decode("k", encode(obs)))


@pytest.mark.parametrize("payload", [b"", b"garbage", b"\x81\xa4kind\xa3obs", None, "text", 5])
def test_undecodable_payloads_give_an_error_line(payload: object) -> None:
    out = json.loads(decode("mapf/r/x", payload))  # type: ignore[arg-type]
    assert out["key"] == "mapf/r/x" and out["error"]


def test_long_lists_are_shortened() -> None:
    t = examples()["target"]
    many = t.model_copy(update={"contributors": [f"w{i}" for i in range(100)]})
    out = json.loads(decode("k", encode(many)))
    assert out["contributors"]["count"] == 100 and len(out["contributors"]["first"]) == 16


def test_registered_for_zenoh_cli() -> None:
    eps = {e.name: e for e in entry_points(group="zenoh_cli.codecs.decoders")}
    assert eps["mapf"].value == "mapf.wire.decoder:decode"
    assert eps["mapf"].load() is decode
