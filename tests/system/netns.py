"""Network namespaces for multi-host tests: a hub namespace with a bridge, hosts on veth links."""

from __future__ import annotations

import contextlib
import ipaddress
import os
import signal
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field

BRIDGE = "br0"


class NetnsUnavailable(RuntimeError):
    """Namespaces cannot be made here (not root, no CAP_NET_ADMIN, no `ip`)."""


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Run `ip ARGS`; on failure (if `check`) a RuntimeError with its stderr."""
    try:
        p = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    except FileNotFoundError as e:
        raise NetnsUnavailable(f"no `ip` command (iproute2): {e}") from None
    if check and p.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: rc {p.returncode}: {p.stderr.strip()}")
    return p


def free_subnet() -> ipaddress.IPv4Network:
    """A 10.x.y.0/24 that no route of this (root) namespace covers."""
    routes = ip("-4", "route", "show", "table", "all").stdout.split()
    taken = []
    for word in routes:
        try:
            net = ipaddress.ip_network(word, strict=False)
        except ValueError:
            continue
        if isinstance(net, ipaddress.IPv4Network) and net.prefixlen > 0:
            taken.append(net)
    for _ in range(1000):
        b = uuid.uuid4().bytes
        net = ipaddress.IPv4Network(f"10.{200 + b[0] % 50}.{b[1]}.0/24")
        if not any(net.overlaps(t) for t in taken):
            return net
    raise RuntimeError("no free 10.x.y.0/24 subnet")


@dataclass
class Host:
    """A namespace wired to the hub bridge: `hub_end` is its veth's port on the bridge."""

    label: str
    ns: str | None  # None: the root namespace (the test process itself)
    addr: str
    hub_end: str
    host_end: str

    def exec_prefix(self) -> list[str]:
        """The argv prefix that runs a command in this host's namespace."""
        return [] if self.ns is None else ["ip", "netns", "exec", self.ns]


@dataclass
class NetLab:
    """A hub namespace with a bridge on `subnet` (.1), hosts on veth pairs plugged into it.

    Every name carries a random tag, so concurrent runs never clash; `close` deletes all
    namespaces (their veths go with them) after killing every process left inside them.
    """

    tag: str = field(default_factory=lambda: uuid.uuid4().hex[:6])
    subnet: ipaddress.IPv4Network = field(default_factory=free_subnet)
    hosts: dict[str, Host] = field(default_factory=dict)
    namespaces: list[str] = field(default_factory=list)
    root_links: list[str] = field(default_factory=list)

    @property
    def hub(self) -> Host:
        return self.hosts["hub"]

    def _addr(self, n: int) -> str:
        return str(self.subnet.network_address + n)

    def _add_ns(self, name: str) -> None:
        p = ip("netns", "add", name, check=False)
        if p.returncode != 0:
            raise NetnsUnavailable(f"`ip netns add` failed: {p.stderr.strip() or p.returncode}")
        self.namespaces.append(name)
        ip("-n", name, "link", "set", "lo", "up")

    def start(self) -> NetLab:
        """Create the hub namespace and its bridge (address .1). NetnsUnavailable if we cannot."""
        if os.geteuid() != 0:
            raise NetnsUnavailable(f"not root (euid {os.geteuid()}): cannot create namespaces")
        hub = f"mapf-hub-{self.tag}"
        self._add_ns(hub)
        ip("-n", hub, "link", "add", BRIDGE, "type", "bridge", "forward_delay", "0")
        ip("-n", hub, "addr", "add", f"{self._addr(1)}/{self.subnet.prefixlen}", "dev", BRIDGE)
        ip("-n", hub, "link", "set", BRIDGE, "up")
        self.hosts["hub"] = Host("hub", hub, self._addr(1), BRIDGE, BRIDGE)
        return self

    def add_host(self, label: str, root: bool = False) -> Host:
        """A host on the hub's bridge: a new namespace, or (`root`) this process's namespace."""
        n = len(self.hosts) + 1
        ns = None if root else f"mapf-{label}-{self.tag}"
        if ns is not None:
            self._add_ns(ns)
        hub_end, host_end = f"vh{label[:2]}{self.tag}", f"vx{label[:2]}{self.tag}"
        ip("link", "add", hub_end, "type", "veth", "peer", "name", host_end)
        if ns is None:
            self.root_links.append(host_end)
        ip("link", "set", hub_end, "netns", self.hub.ns or "")
        ip("-n", self.hub.ns or "", "link", "set", hub_end, "master", BRIDGE)
        ip("-n", self.hub.ns or "", "link", "set", hub_end, "up")
        pre = [] if ns is None else ["-n", ns]
        if ns is not None:
            ip("link", "set", host_end, "netns", ns)
        addr = self._addr(n) if not root else self._addr(254)
        ip(*pre, "addr", "add", f"{addr}/{self.subnet.prefixlen}", "dev", host_end)
        ip(*pre, "link", "set", host_end, "up")
        host = self.hosts[label] = Host(label, ns, addr, hub_end, host_end)
        return host

    def wait_tcp(self, host: Host, addr: str, port: int, timeout_s: float = 30) -> None:
        """Until a TCP connect from `host` to addr:port succeeds (no `ping` needed)."""
        code = (
            "import socket, sys, time\n"
            f"end = time.monotonic() + {timeout_s}\n"
            "while True:\n"
            "    try:\n"
            f"        socket.create_connection(({addr!r}, {port}), timeout=1).close(); break\n"
            "    except OSError as e:\n"
            "        if time.monotonic() > end: sys.exit(f'{e}')\n"
            "        time.sleep(0.1)\n"
        )
        p = subprocess.run(
            [*host.exec_prefix(), sys.executable, "-c", code],
            capture_output=True, text=True, timeout=timeout_s + 30,
        )
        if p.returncode != 0:
            raise RuntimeError(f"{host.label} cannot reach {addr}:{port}: {p.stderr.strip()}")

    def cut(self, host: Host) -> None:
        """Pull `host`'s cable at the hub: its bridge port goes down, the host sees no carrier."""
        ip("-n", self.hub.ns or "", "link", "set", host.hub_end, "down")

    def restore(self, host: Host) -> None:
        ip("-n", self.hub.ns or "", "link", "set", host.hub_end, "up")

    def pids(self, ns: str) -> list[int]:
        p = ip("netns", "pids", ns, check=False)
        return [int(w) for w in p.stdout.split() if w.isdigit()]

    def close(self) -> None:
        """Kill what still runs in our namespaces, delete them (and their veths)."""
        for ns in self.namespaces:
            for pid in self.pids(ns):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        for ns in reversed(self.namespaces):
            for _ in range(50):  # a just-killed process may still hold the namespace a moment
                if ip("netns", "del", ns, check=False).returncode == 0:
                    break
                time.sleep(0.1)
        self.namespaces.clear()
        for link in self.root_links:  # gone with the hub already; just in case
            ip("link", "del", link, check=False)
        self.root_links.clear()
