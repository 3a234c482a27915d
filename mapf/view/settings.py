"""Settings of `mapf view` (MAPF_* variables, flags on top), validated before anything starts."""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Annotated

from pydantic import AfterValidator, Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from mapf.wire.settings import ENV_PREFIX, NESTED, Id, SettingsError, ZenohSettings

DEFAULT_LISTEN = "127.0.0.1:8765"


def split_host_port(text: str) -> tuple[str, int]:
    """("127.0.0.1", 8765) from "127.0.0.1:8765" ("[::1]:8765" for IPv6); ValueError otherwise."""
    host, sep, port = text.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"{text!r} is not HOST:PORT like {DEFAULT_LISTEN}")
    return host, int(port)


def check_port(host: str, port: int) -> None:
    """SettingsError now if nothing can listen there, rather than uvicorn's log line later."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            raise SettingsError(f"{host}:{port}: cannot listen there ({e.strerror})") from None


def _listen(v: str) -> str:
    split_host_port(v)
    return v


def _run_dir(v: Path | None) -> Path | None:
    if v is not None and not v.is_dir():
        raise ValueError(f"{v} is not a directory")
    return v


class ViewSettings(BaseSettings):
    """MAPF_RUN, MAPF_VIEW_LISTEN, MAPF_VIEW_RUN_DIR and the usual MAPF_ZENOH__* of a client."""

    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX, env_nested_delimiter=NESTED, extra="ignore", frozen=True,
        env_ignore_empty=True,
    )

    run: Id | None = None  # None: the first run whose env worker shows up
    # Where the page is served: loopback unless asked (compose asks for 0.0.0.0 in its container).
    view_listen: Annotated[str, AfterValidator(_listen)] = DEFAULT_LISTEN
    # A run directory: its metrics.jsonl curves (followed while it grows), GIFs and plots.
    view_run_dir: Annotated[Path | None, AfterValidator(_run_dir)] = None
    max_message_bytes: int = Field(64 << 20, ge=1024)
    log_level: str = "WARNING"
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)

    @property
    def live(self) -> bool:
        """Attach to zenoh: endpoints or a config file given, or no run directory to show."""
        z = self.zenoh
        return bool(z.connect or z.config_file) or self.view_run_dir is None
