"""Service settings from MAPF_* environment variables (nested with __), and the zenoh.Config."""

from __future__ import annotations

import json
import os
import re
import socket
from collections.abc import Mapping
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    FilePath,
    ValidationError,
    field_validator,
)
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict
from pydantic_settings import SettingsError as _SourceError

from mapf.learn.presets import PRESETS
from mapf.wire.keys import Keys, check_id, sanitize_id

if TYPE_CHECKING:
    import zenoh

ENV_PREFIX = "MAPF_"
NESTED = "__"
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
_ENDPOINT = re.compile(r"^[a-z][a-z0-9+-]*/\S+$")
_SOURCE_FIELD = re.compile(r'for field "([A-Za-z0-9_]+)"')


class SettingsError(ValueError):
    """Invalid settings; the message names every bad MAPF_ variable (or override), one a line."""


def _split_list(v: object) -> object:
    # MAPF_ZENOH__CONNECT=tcp/a:7447,tcp/b:7447; a JSON list works too.
    if isinstance(v, str):
        s = v.strip()
        if s.startswith("["):
            return json.loads(s)
        return [p.strip() for p in s.split(",") if p.strip()]
    return v


def _endpoint(v: str) -> str:
    if not _ENDPOINT.match(v):
        raise ValueError(f"{v!r} is not a zenoh endpoint like tcp/10.0.0.1:7447")
    return v


Endpoint = Annotated[str, AfterValidator(_endpoint)]
Endpoints = Annotated[list[Endpoint], NoDecode, BeforeValidator(_split_list)]
Id = Annotated[str, AfterValidator(check_id)]


class ZenohSettings(BaseModel):
    """How a service joins the zenoh network (MAPF_ZENOH__*)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: Literal["client", "peer", "router"] = "client"
    # A client with no endpoints (and no config file) connects to DEFAULT_ROUTER.
    connect: Endpoints = Field(default_factory=list)
    listen: Endpoints = Field(default_factory=list)
    # Off by default: docker does not carry multicast, and across hosts it finds strangers.
    multicast_scouting: bool = False
    # zenoh's shared memory between the processes of one host (None: zenoh's default, on, or
    # the config file's). On, zenoh moves messages over 3 kB through it: the replay bench
    # inserts 1.45 M transitions/s with it against 0.93 M over loopback TCP. Off spares most
    # processes one or two watchdog threads waking ~30 times a second (README "Assumptions").
    shared_memory: bool | None = None
    # A zenoh json5 config (TLS, user/password, ACL); the fields above are applied on top.
    config_file: FilePath | None = None
    # open_session keeps retrying this long (a client open fails at once if no router is up).
    connect_timeout_s: float = Field(30.0, ge=0)
    retry_initial_s: float = Field(0.1, gt=0)
    retry_max_s: float = Field(2.0, gt=0)


def default_service_id() -> str:
    """hostname-pid: unique per process even when compose replicas share one environment."""
    return sanitize_id(f"{socket.gethostname()}-{os.getpid()}")


class ServiceSettings(BaseSettings):
    """Settings every service shares; services subclass it for their own MAPF_* fields."""

    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX, env_nested_delimiter=NESTED, extra="ignore", frozen=True,
        # An empty variable means "not set": compose passes `${VAR:-}` for settings it leaves
        # to the code's default.
        env_ignore_empty=True,
    )

    run: Id = "default"
    team: Id = "0"
    preset: str = "small"
    service_id: Id = Field(default_factory=default_service_id)
    metrics_interval_s: float = Field(5.0, gt=0)
    # Our own cap on any received payload, checked before decoding (NOTES: zenoh's default
    # transport limit is 1 GiB); each message kind's MAX_BYTES applies too.
    max_message_bytes: int = Field(64 << 20, ge=1024)
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"] = "INFO"
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)

    @field_validator("log_level", mode="before")
    @classmethod
    def _upper(cls, v: object) -> object:
        return v.upper() if isinstance(v, str) else v

    @field_validator("preset")
    @classmethod
    def _known_preset(cls, v: str) -> str:
        if v not in PRESETS:
            raise ValueError(f"unknown preset {v!r}; choose one of {', '.join(sorted(PRESETS))}")
        return v

    def keys(self) -> Keys:
        """The key space of this run."""
        return Keys(self.run)


S = TypeVar("S", bound=BaseSettings)


def env_var(loc: tuple[int | str, ...]) -> str:
    """MAPF_ZENOH__MODE for loc ('zenoh', 'mode'); list indices are dropped."""
    parts = [str(p).upper() for p in loc if isinstance(p, str)]
    return ENV_PREFIX + NESTED.join(parts)


def _nest(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """{'zenoh.mode': 'peer'} → {'zenoh': {'mode': 'peer'}}; None values (unset flags) dropped."""
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        if value is None:
            continue
        node = out
        *head, last = key.split(".")
        for h in head:
            node = node.setdefault(h, {})
        node[last] = _nest(value) if isinstance(value, Mapping) else value
    return out


def _overridden(nested: Mapping[str, Any], loc: tuple[int | str, ...]) -> bool:
    node: Any = nested
    for p in loc:
        if not isinstance(p, str):
            break
        if not isinstance(node, Mapping) or p not in node:
            return False
        node = node[p]
    return True


def _describe(err: Any) -> str:
    if err["type"] == "literal_error":
        choices = err.get("ctx", {}).get("expected", "")
        choices = choices.replace("'", "").replace(" or ", ", ")
        return f"must be one of {choices} (got {err.get('input')!r})"
    msg = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] == "missing":
        return "is required"
    got = repr(err.get("input"))
    return msg if got in msg else f"{msg} (got {got})"


def load_settings(model_cls: type[S], argv_overrides: Mapping[str, Any] | None = None) -> S:
    """model_cls from MAPF_* variables, with `argv_overrides` (e.g. CLI flags) on top.

    Override keys may be dotted ('zenoh.mode') or nested dicts; None values are ignored.
    Any invalid value raises SettingsError naming each MAPF_ variable (or override) at fault.
    """
    nested = _nest(argv_overrides or {})
    try:
        return model_cls(**nested)
    except ValidationError as e:
        lines = []
        for err in e.errors(include_url=False):
            loc = tuple(err["loc"])
            where = (
                f"{'.'.join(str(p) for p in loc)} (override)"
                if _overridden(nested, loc)
                else env_var(loc)
            )
            lines.append(f"{where}: {_describe(err)}")
        raise SettingsError("invalid settings:\n  " + "\n  ".join(lines)) from None
    except _SourceError as e:  # a variable pydantic-settings could not even parse (bad JSON)
        m = _SOURCE_FIELD.search(str(e))
        where = f"{env_var((m.group(1),))}: " if m else ""
        raise SettingsError(f"invalid settings:\n  {where}{e}") from None


def zenoh_config(settings: ZenohSettings | ServiceSettings) -> zenoh.Config:
    """A zenoh.Config: the config file (if any) as base, then mode, endpoints, scouting, shm."""
    import zenoh  # here, so settings stay importable (and testable) on their own

    z = settings.zenoh if isinstance(settings, ServiceSettings) else settings
    conf = zenoh.Config.from_file(str(z.config_file)) if z.config_file else zenoh.Config()
    explicit = z.model_fields_set
    # With a file, its mode and endpoints stand unless a MAPF_ZENOH__ variable set them.
    if z.config_file is None or "mode" in explicit:
        conf.insert_json5("mode", json.dumps(z.mode))
    connect = list(z.connect)
    if not connect and z.mode == "client" and z.config_file is None:
        connect = [DEFAULT_ROUTER]
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if z.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(z.listen)))
    # Always ours: a file must not silently turn multicast on (DESIGN §5).
    conf.insert_json5("scouting/multicast/enabled", json.dumps(z.multicast_scouting))
    if z.shared_memory is not None:
        conf.insert_json5("transport/shared_memory/enabled", json.dumps(z.shared_memory))
    return conf
