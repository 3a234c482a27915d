"""A real `mapf router` from the shipped secure config, with test certificates and users."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from mapf.wire.session import free_port, open_session
from tests.integration.services_helpers import ROOT, wait_until

DEPLOY = ROOT / "deploy" / "zenoh"
PREFIX = "/etc/zenoh/mapf/"  # where the shipped configs expect certificates and users.txt
ROLES = ("replay", "averager", "env", "agent", "recorder", "monitor", "operator")


def gen_certs(into: Path, *clients: str) -> Path:
    """deploy/zenoh/gen-certs.sh INTO CLIENTS...: a test CA (reused if there), router, clients."""
    subprocess.run(
        ["bash", str(DEPLOY / "gen-certs.sh"), str(into), *clients],
        check=True, capture_output=True,
    )
    return into


@dataclass
class SecureRouter:
    """`mapf router` from the shipped secure config, certificates and users in `dir`."""

    dir: Path
    endpoint: str
    proc: subprocess.Popen[bytes]
    sessions: list[zenoh.Session] = field(default_factory=list)

    def client_file(self, role: str) -> Path:
        return self.dir / f"client.{role}.json5"

    def config(self, role: str, password: str | None = None) -> zenoh.Config:
        """The shipped client config of `role` (pointed at our router), password replaced."""
        conf = zenoh.Config.from_file(str(self.client_file(role)))
        conf.insert_json5("connect/endpoints", f'["{self.endpoint}"]')
        if password is not None:
            conf.insert_json5("transport/auth/usrpwd/password", f'"{password}"')
        return conf

    def open(self, role: str) -> zenoh.Session:
        s = open_session(self.config(role), timeout_s=10)
        self.sessions.append(s)
        return s

    def log(self) -> str:
        return (self.dir / "router.log").read_text(errors="replace")


@contextmanager
def started_secure_router() -> Iterator[SecureRouter]:
    """Test certificates, users.txt.example, and the shipped configs with their paths moved."""
    tmp = Path(tempfile.mkdtemp(prefix="secure_", dir="/tmp"))
    gen_certs(tmp)
    shutil.copy(DEPLOY / "users.txt.example", tmp / "users.txt")
    for src in [DEPLOY / "router.secure.json5", *(DEPLOY / f"client.{r}.json5" for r in ROLES)]:
        (tmp / src.name).write_text(src.read_text().replace(PREFIX, f"{tmp}/"))
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with (tmp / "router.log").open("wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mapf.cli", "router", "--config",
             str(tmp / "router.secure.json5"), "--listen", endpoint],
            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
        )
    router = SecureRouter(tmp, endpoint, proc)
    ok = False
    try:
        wait_until(lambda: "listening" in router.log() or proc.poll() is not None, 30, "router")
        assert proc.poll() is None, router.log()
        yield router
        ok = True
    finally:
        for s in router.sessions:
            s.close()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        if ok:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            print(f"---- router {tmp}\n{router.log()[-3000:]}")
