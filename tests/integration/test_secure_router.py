"""The secure router config (deploy/zenoh/router.secure.json5) for real: TLS, user/password, ACL."""

from __future__ import annotations

import shutil
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from mapf.wire.codec import decode
from mapf.wire.keys import AGENT_WORKER, ENV_WORKER, REPLAY, TARGET_AVERAGER, Keys
from mapf.wire.liveliness import LivelinessWatcher
from mapf.wire.messages import CtlMsg, ReplayInfo, TargetMsg
from mapf.wire.pubsub import BoundedSubscriber, Publishers, QueryQueue, query, wait_matching
from mapf.wire.seq import Stamper
from mapf.wire.session import Router, free_port
from tests.integration.secure_router import ROLES, SecureRouter, gen_certs, started_secure_router
from tests.integration.services_helpers import Monitor, Services, wait_until


@pytest.fixture(scope="module")
def secure() -> Iterator[SecureRouter]:
    """Test certificates, users.txt.example, and the shipped configs with their paths moved."""
    with started_secure_router() as router:
        yield router


# ---- authentication ---------------------------------------------------------------------------
def _reaches_router(conf: zenoh.Config) -> bool:
    """Whether a client session with `conf` opens and sees a router."""
    try:
        s = zenoh.open(conf)
    except zenoh.ZError:
        return False
    try:
        return bool(list(s.info.routers_zid()))
    finally:
        s.close()


def test_the_shipped_credentials_connect_over_tls(secure: SecureRouter) -> None:
    for role in ROLES:
        assert _reaches_router(secure.config(role)), role


def test_no_credentials_cannot_connect(secure: SecureRouter) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{secure.endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tls/root_ca_certificate", f'"{secure.dir / "ca.pem"}"')
    assert not _reaches_router(conf)  # TLS alone is not enough


def test_wrong_password_or_unknown_user_cannot_connect(secure: SecureRouter) -> None:
    assert not _reaches_router(secure.config("agent", password="not-the-password"))
    assert not _reaches_router(secure.config("agent", password="change-me-replay"))
    stranger = secure.config("agent")
    stranger.insert_json5("transport/auth/usrpwd/user", '"mallory"')
    assert not _reaches_router(stranger)


def test_a_client_that_does_not_trust_the_ca_or_speaks_tcp_cannot_connect(
    secure: SecureRouter,
) -> None:
    other_ca = gen_certs(secure.dir / "other-ca")
    conf = secure.config("monitor")
    conf.insert_json5("transport/link/tls/root_ca_certificate", f'"{other_ca / "ca.pem"}"')
    assert not _reaches_router(conf)  # a router it cannot verify: no session
    plain = secure.config("monitor")
    plain.insert_json5("connect/endpoints", f'["{secure.endpoint.replace("tls/", "tcp/")}"]')
    assert not _reaches_router(plain)


def test_mutual_tls_wants_a_client_certificate_from_the_ca(secure: SecureRouter) -> None:
    gen_certs(secure.dir, "agent", "monitor")  # the CA is reused: client certificates
    stranger = gen_certs(secure.dir / "stranger-ca", "agent")  # same names, another CA
    text = (secure.dir / "router.secure.json5").read_text()
    assert "enable_mtls: false," in text
    mtls = secure.dir / "router.mtls.json5"
    mtls.write_text(text.replace("enable_mtls: false,", "enable_mtls: true,"))
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with Router(endpoint, config_file=str(mtls)):

        def conf(role: str, cert: str | None) -> zenoh.Config:
            c = secure.config(role)
            c.insert_json5("connect/endpoints", f'["{endpoint}"]')
            if cert is not None:
                c.insert_json5("transport/link/tls/enable_mtls", "true")
                c.insert_json5("transport/link/tls/connect_certificate", f'"{cert}.pem"')
                c.insert_json5("transport/link/tls/connect_private_key", f'"{cert}.key"')
            return c

        assert _reaches_router(conf("agent", str(secure.dir / "agent")))
        assert _reaches_router(conf("monitor", str(secure.dir / "monitor")))
        assert not _reaches_router(conf("agent", None))  # user/password alone: refused
        assert not _reaches_router(conf("agent", str(stranger / "agent")))
        wrong = conf("agent", str(secure.dir / "agent"))
        wrong.insert_json5("transport/auth/usrpwd/password", '"wrong"')
        assert not _reaches_router(wrong)  # a certificate alone: refused too


# ---- the ACL, checked on the receiving side (denied traffic is dropped silently) ---------------
Case = tuple[str, str, bool]  # (role that puts, key, whether a subscriber may receive it)


def _cases(k: Keys) -> list[Case]:
    return [
        # θ⁻: the averager only
        ("averager", k.target("0"), True),
        ("agent", k.target("0"), False),
        ("env", k.target("0"), False),
        ("replay", k.target("0"), False),
        ("monitor", k.target("0"), False),
        ("agent", f"{k.prefix}/target/0/more", False),
        # an agent worker's own keys, and nobody else's
        ("agent", k.weights("0", "w1"), True),
        ("agent", k.act("env1", "w1"), True),
        ("agent", k.replay_insert("0"), True),
        ("agent", k.metrics(AGENT_WORKER, "w1"), True),
        ("agent", k.obs("env1", "w1"), False),  # the env worker's keys
        ("agent", k.metrics(ENV_WORKER, "env1"), False),
        ("agent", k.metrics(REPLAY, "rep"), False),  # another service's metrics
        ("agent", k.ctl("stop"), False),  # the operator's
        ("agent", f"{k.prefix}/anything/else", False),
        ("env", k.obs("env1", "w1"), True),
        ("env", k.act("env1", "w1"), False),
        ("env", k.weights("0", "w1"), False),
        ("replay", k.metrics(REPLAY, "rep"), True),
        ("replay", k.replay_insert("0"), False),
        ("averager", k.weights("0", "w1"), False),
        # nobody else publishes: the monitor nothing at all, the operator ctl only, the
        # recorder its own metrics only
        ("recorder", k.metrics("recorder", "rec"), True),
        ("recorder", k.target("0"), False),
        ("recorder", k.ctl("stop"), False),
        ("monitor", k.metrics(AGENT_WORKER, "w1"), False),
        ("monitor", k.ctl("stop"), False),
        ("operator", k.ctl("stop"), True),
        ("operator", k.metrics(AGENT_WORKER, "w1"), False),
    ]


def test_the_acl_lets_each_role_put_only_its_own_keys(
    secure: SecureRouter, keys: Keys
) -> None:
    watcher = secure.open("monitor")
    everything = BoundedSubscriber(watcher, keys.everything(), maxsize=1000)
    agent_reads = BoundedSubscriber(secure.open("agent"), keys.target("0"), maxsize=100)
    # Reading is restricted too: the env worker may not subscribe to the replay's inserts.
    env_snoops = BoundedSubscriber(secure.open("env"), keys.replay_insert("0"), maxsize=100)
    pubs = {role: Publishers(secure.open(role)) for role in ROLES}
    cases = _cases(keys)
    for i, (role, key, _) in enumerate(cases):
        pub = pubs[role].get(key)
        # The sender knows a subscriber matches, so it does send: the router drops the denied.
        assert wait_matching(pub, 5), f"{role} sees no subscriber on {key}"
        pub.put(f"{i}".encode())
    allowed = {str(i) for i, c in enumerate(cases) if c[2]}
    got: dict[str, str] = {}

    def all_allowed_arrived() -> bool:
        got.update({r.payload.decode(): r.key for r in everything.drain()})
        return allowed <= got.keys()

    wait_until(all_allowed_arrived, 10, "every allowed put")
    time.sleep(1.0)  # anything denied would long have arrived on loopback by now
    all_allowed_arrived()
    leaked = [cases[int(i)] for i in got.keys() - allowed]
    assert not leaked, f"denied puts were delivered: {leaked}"
    # An agent worker reads θ⁻: the averager's put, and only that one.
    target = [r.payload.decode() for r in agent_reads.drain()]
    assert target == [str(cases.index(("averager", keys.target("0"), True)))]
    assert str(cases.index(("agent", keys.replay_insert("0"), True))) in got
    assert env_snoops.drain() == []


def test_liveliness_tokens_only_under_a_roles_own_service(
    secure: SecureRouter, keys: Keys
) -> None:
    watch = LivelinessWatcher(secure.open("monitor"), keys.all_alive())
    members = LivelinessWatcher(secure.open("averager"), keys.team_members("0"))
    agent, env, recorder = secure.open("agent"), secure.open("env"), secure.open("recorder")
    tokens = [
        agent.liveliness().declare_token(keys.member("0", "w1")),  # the averager sees it
        env.liveliness().declare_token(keys.member("0", "fake")),  # denied
        agent.liveliness().declare_token(keys.alive(REPLAY, "fake")),  # denied
        env.liveliness().declare_token(keys.alive(AGENT_WORKER, "fake")),  # denied
        agent.liveliness().declare_token(keys.alive(AGENT_WORKER, "w1")),
        env.liveliness().declare_token(keys.alive(ENV_WORKER, "env1")),
        recorder.liveliness().declare_token(keys.alive("recorder", "rec")),
        recorder.liveliness().declare_token(keys.alive(TARGET_AVERAGER, "fake")),  # denied
    ]
    want = {
        keys.alive(AGENT_WORKER, "w1"), keys.alive(ENV_WORKER, "env1"),
        keys.alive("recorder", "rec"),
    }
    assert watch.wait(lambda m: want <= m, 10), watch.members()
    time.sleep(0.5)
    assert watch.members() == want
    assert members.wait(lambda m: keys.member("0", "w1") in m, 10), members.members()
    assert members.members() == {keys.member("0", "w1")}
    for t in tokens:
        t.undeclare()
    watch.close()
    members.close()


def test_queries_reach_only_the_queryables_a_role_may_ask(
    secure: SecureRouter, keys: Keys
) -> None:
    replay = secure.open("replay")
    answers = {keys.replay_info("0"): b"info", keys.replay_sample("0"): b"batch"}
    served = [QueryQueue(replay, key) for key in answers]
    stop = threading.Event()

    def serve() -> None:  # replies from a thread of ours, never inside a zenoh callback
        while not stop.is_set():
            for qq in served:
                q = qq.get(timeout=0.02)
                if q is not None:
                    q.reply(qq.key_expr, answers[qq.key_expr])
                    q.drop()

    server = threading.Thread(target=serve, daemon=True)
    server.start()
    try:
        agent, env, monitor = secure.open("agent"), secure.open("env"), secure.open("monitor")
        time.sleep(0.3)  # the queryables' declarations reach the router
        sample, info = keys.replay_sample("0"), keys.replay_info("0")
        assert [r.payload for r in query(agent, sample, timeout_s=3)] == [b"batch"]
        assert [r.payload for r in query(monitor, info, timeout_s=3)] == [b"info"]
        assert query(env, sample, timeout_s=1) == []  # the env worker may not sample
        assert query(agent, info, timeout_s=1) == []
        assert served[0].received == 1 and served[1].received == 1  # denied: never asked
    finally:
        stop.set()
        server.join(2)
        for qq in served:
            qq.close()


# ---- the whole system trains through the secure router -----------------------------------------
@pytest.mark.slow
def test_tiny_trains_through_the_secure_router(secure: SecureRouter, keys: Keys) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="svc_secure_", dir="/tmp"))
    services = Services(secure.endpoint, keys, tmp)
    mon_session = secure.open("monitor")
    monitor = Monitor(mon_session, keys)
    targets = BoundedSubscriber(mon_session, keys.target("0"), maxsize=1000)
    ok = False

    def start(service: str, sid: str, role: str, **extra: object) -> None:
        services.start(service, sid, zenoh__config_file=secure.client_file(role), **extra)

    try:
        start("replay", "rep", "replay")
        start("target_averager", "avg", "averager")
        monitor.wait_alive(TARGET_AVERAGER, "avg")  # so the worker's first θ⁻ query is answered
        start("agent_worker", "w1", "agent")
        monitor.wait_alive(AGENT_WORKER, "w1")
        start("env_worker", "env1", "env", action_deadline_s=5)
        seen: list[TargetMsg] = []

        def version_2() -> bool:
            seen.extend(decode(TargetMsg, r.payload) for r in targets.drain())
            return any(t.version >= 2 for t in seen)

        wait_until(version_2, 100, "θ⁻ version 2 through the secure router", step_s=0.2)
        assert seen[-1].contributors == ["w1"], seen[-1]
        for svc, sid in ((REPLAY, "rep"), (ENV_WORKER, "env1")):
            monitor.wait_alive(svc, sid, timeout_s=5)
        monitor.wait_counter(AGENT_WORKER, "w1", "updates", 1, timeout_s=20)
        monitor.wait_counter(AGENT_WORKER, "w1", "target_version", 1, timeout_s=20)
        monitor.poll()
        assert monitor.episodes and all(
            0.0 <= r["completion"] <= 1.0 and r["workers"] == 1 for _, r in monitor.episodes
        )
        replies = query(mon_session, keys.replay_info("0"), timeout_s=3)
        assert replies, "no answer from replay/0/info"
        info = decode(ReplayInfo, replies[0].payload)
        assert info.size > 0 and info.rejected == 0 and info.seq_gaps == 0, info
        assert monitor.counter(ENV_WORKER, "env1", "missing_actions") == 0
        assert monitor.counter(AGENT_WORKER, "w1", "target_fetch_failed") == 0
        # The operator's ctl/stop reaches every service through the ACL: all stop cleanly.
        ctl = Publishers(secure.open("operator"))
        assert wait_matching(ctl.get(keys.ctl("stop")), 5)
        ctl.publish(keys.ctl("stop"), CtlMsg(**Stamper("op").stamp(), verb="stop", reason="test"))
        assert [services.stop(p, sig=None, timeout_s=30) for p in services.procs] == [0] * 4
        ok = True
    finally:
        services.close()
        targets.close()
        monitor.close()
        if ok:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            for p in services.procs:
                print(f"---- {p.id} (rc {p.popen.returncode})\n{p.output()[-3000:]}")
