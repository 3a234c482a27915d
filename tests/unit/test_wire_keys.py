"""Keys: the DESIGN §2 table, id validation, and which keys each subscription wildcard receives."""

from __future__ import annotations

import pytest
import zenoh

from mapf.wire.keys import InvalidId, Keys, ParsedKey, check_id, parse_key, sanitize_id

K = Keys("r1")
OTHER = Keys("r2")


def test_concrete_keys_follow_the_table() -> None:
    assert K.obs("e1", "w1") == "mapf/r1/env/e1/obs/w1"
    assert K.act("e1", "w1") == "mapf/r1/env/e1/act/w1"
    assert K.replay_insert("t0") == "mapf/r1/replay/t0/insert"
    assert K.replay_sample("t0") == "mapf/r1/replay/t0/sample"
    assert K.replay_info("t0") == "mapf/r1/replay/t0/info"
    assert K.weights("t0", "w1") == "mapf/r1/weights/t0/w1"
    assert K.target("t0") == "mapf/r1/target/t0"
    assert K.metrics("replay", "h-1") == "mapf/r1/metrics/replay/h-1"
    assert K.alive("agent_worker", "h-1") == "mapf/r1/alive/agent_worker/h-1"
    assert K.member("t0", "h-1") == "mapf/r1/member/t0/h-1"
    assert K.ctl("stop") == "mapf/r1/ctl/stop"
    assert K.ctl("checkpoint") == "mapf/r1/ctl/checkpoint"


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "**", "$x", "a?b", "a#", "a b", "x\n", 7])
def test_bad_ids_are_rejected_with_the_field_name(bad: object) -> None:
    with pytest.raises(InvalidId, match="worker"):
        check_id(bad, "worker")
    with pytest.raises(InvalidId):
        K.obs("e1", bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidId, match="run"):
        Keys(bad)  # type: ignore[arg-type]


def test_long_ids_and_unknown_verbs_are_rejected() -> None:
    with pytest.raises(InvalidId, match="at most"):
        check_id("x" * 129)
    with pytest.raises(InvalidId, match="stop, checkpoint"):
        K.ctl("reboot")


def test_sanitize_id_makes_hostnames_usable() -> None:
    assert sanitize_id("my host/1*") == "my-host-1-"
    assert check_id(sanitize_id("a" * 300)) == "a" * 128


def _concrete() -> list[str]:
    return [
        K.obs("e1", "w1"), K.obs("e2", "w1"), K.obs("e1", "w2"),
        K.act("e1", "w1"), K.act("e1", "w2"), K.act("e2", "w1"),
        K.replay_insert("t0"), K.replay_sample("t0"), K.replay_info("t0"),
        K.replay_insert("t1"),
        K.weights("t0", "w1"), K.weights("t0", "w2"), K.weights("t1", "w1"),
        K.target("t0"), K.target("t1"),
        K.metrics("replay", "h1"), K.metrics("env_worker", "h2"),
        K.alive("agent_worker", "h1"), K.alive("agent_worker", "h2"), K.alive("replay", "h3"),
        K.member("t0", "w1"), K.member("t1", "w2"),
        K.ctl("stop"), K.ctl("checkpoint"),
    ]


# wildcard -> the keys (of _concrete()) it must receive; it must receive no other.
WILDCARDS: dict[str, set[str]] = {
    K.obs_for_worker("w1"): {K.obs("e1", "w1"), K.obs("e2", "w1")},
    K.act_for_env("e1"): {K.act("e1", "w1"), K.act("e1", "w2")},
    K.team_weights("t0"): {K.weights("t0", "w1"), K.weights("t0", "w2")},
    K.all_targets(): {K.target("t0"), K.target("t1")},
    K.all_metrics(): {K.metrics("replay", "h1"), K.metrics("env_worker", "h2")},
    K.service_metrics("replay"): {K.metrics("replay", "h1")},
    K.service_alive("agent_worker"): {K.alive("agent_worker", "h1"), K.alive("agent_worker", "h2")},
    K.all_alive(): {
        K.alive("agent_worker", "h1"), K.alive("agent_worker", "h2"), K.alive("replay", "h3")
    },
    K.team_members("t0"): {K.member("t0", "w1")},  # another team's worker is not a member
    K.all_ctl(): {K.ctl("stop"), K.ctl("checkpoint")},
    K.everything(): set(_concrete()),
}


@pytest.mark.parametrize("wildcard", sorted(WILDCARDS))
def test_wildcard_receives_exactly_its_keys(wildcard: str) -> None:
    ke = zenoh.KeyExpr(wildcard)
    got = {k for k in _concrete() if ke.intersects(zenoh.KeyExpr(k))}
    assert got == WILDCARDS[wildcard]


@pytest.mark.parametrize("wildcard", sorted(WILDCARDS))
def test_wildcards_never_cross_runs(wildcard: str) -> None:
    ke = zenoh.KeyExpr(wildcard)
    assert not ke.intersects(OTHER.obs("e1", "w1"))
    assert not ke.intersects(OTHER.alive("agent_worker", "h1"))
    assert not ke.intersects("mapf/r1x/ctl/stop")


def test_every_key_is_a_canonical_zenoh_key_and_parses_back() -> None:
    for k in _concrete():
        assert str(zenoh.KeyExpr(k)) == k
        parsed = K.parse(k)
        assert parsed is not None
        assert parse_key(k) == ("r1", parsed)
    assert K.parse(K.obs("e1", "w1")) == ParsedKey("obs", env="e1", worker="w1")
    assert K.parse(K.alive("replay", "h")) == ParsedKey("alive", service="replay", id="h")
    assert K.parse(K.ctl("stop")) == ParsedKey("ctl", verb="stop")
    assert K.parse(K.member("t1", "w")) == ParsedKey("member", team="t1", worker="w")
    assert K.parse(K.replay_info("t")) == ParsedKey("replay_info", team="t")


@pytest.mark.parametrize(
    "key", ["mapf/r2/ctl/stop", "mapf/r1", "other/r1/ctl/stop", "mapf/r1/ctl/reboot",
            "mapf/r1/env/e/obs", "mapf/r1/weights/t", "mapf/r1/env/*/obs/w"],
)
def test_foreign_or_malformed_keys_do_not_parse(key: str) -> None:
    assert K.parse(key) is None
