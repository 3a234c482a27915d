"""Every zenoh key expression of a run (DESIGN §2), and the wildcards each service subscribes to."""

from __future__ import annotations

import functools
from dataclasses import dataclass

ROOT = "mapf"
MAX_ID_LEN = 128
# Zenoh chunk separators and wildcard/selector syntax; whitespace would make keys unreadable.
_FORBIDDEN = frozenset("/*$?#")

# Service names as they appear in metrics/<service>/<id> and alive/<service>/<id>.
ENV_WORKER = "env_worker"
AGENT_WORKER = "agent_worker"
REPLAY = "replay"
TARGET_AVERAGER = "target_averager"
SERVICES = (ENV_WORKER, AGENT_WORKER, REPLAY, TARGET_AVERAGER)
CTL_VERBS = ("stop", "checkpoint")


class InvalidId(ValueError):
    """An id that cannot be a single key-expression chunk."""


def check_id(value: object, what: str = "id") -> str:
    """`value` if it is a non-empty str usable as one key chunk, else InvalidId naming `what`."""
    if not isinstance(value, str):
        raise InvalidId(f"{what} must be a string, got {type(value).__name__}")
    problem = _id_problem(value)
    if problem is not None:
        raise InvalidId(f"{what} {problem}")
    return value


@functools.lru_cache(maxsize=4096)
def _id_problem(value: str) -> str | None:
    # Cached: every message's ids and keys are checked, and a run has only a few hundred
    # distinct ones; the per-character scan was ~1.6 µs an id, many times per message.
    if not value:
        return "must not be empty"
    if len(value) > MAX_ID_LEN:
        return f"is {len(value)} characters long; at most {MAX_ID_LEN} allowed"
    bad = sorted({c for c in value if c in _FORBIDDEN or c.isspace() or not c.isprintable()})
    if bad:
        return (
            f"{value!r} contains {', '.join(repr(c) for c in bad)}; "
            "ids may not contain '/', '*', '$', '?', '#' or whitespace"
        )
    return None


def sanitize_id(value: str, fill: str = "-") -> str:
    """`value` with every forbidden character replaced, cut to MAX_ID_LEN (e.g. for hostnames)."""
    out = "".join(
        fill if (c in _FORBIDDEN or c.isspace() or not c.isprintable()) else c for c in value
    )
    return out[:MAX_ID_LEN] or fill


@dataclass(frozen=True)
class ParsedKey:
    """A concrete key split into its role and ids (see `Keys.parse`)."""

    kind: str  # obs | act | frame | replay_insert | replay_sample | replay_info | weights | ...
    env: str | None = None
    worker: str | None = None
    team: str | None = None
    service: str | None = None
    id: str | None = None
    verb: str | None = None


def alive_of(run: str | None) -> str:
    """Every liveliness token of `run`, or of every run (None: a viewer picks one)."""
    return Keys(run).all_alive() if run is not None else f"{ROOT}/*/alive/*/*"


def metrics_of(run: str | None) -> str:
    """Every metrics message of `run`, or of every run (None)."""
    return Keys(run).all_metrics() if run is not None else f"{ROOT}/*/metrics/*/*"


@dataclass(frozen=True)
class Keys:
    """Keys of one run, all under `mapf/<run>/`; the only place key strings are built."""

    run: str

    def __post_init__(self) -> None:
        check_id(self.run, "run")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.run}"

    def _k(self, *chunks: str) -> str:
        return "/".join((self.prefix, *chunks))

    # ---- concrete keys (DESIGN §2 table) ---------------------------------------------------
    def obs(self, env: str, worker: str) -> str:
        """env → agent worker: one step's observations for the worker's bodies."""
        return self._k("env", check_id(env, "env"), "obs", check_id(worker, "worker"))

    def act(self, env: str, worker: str) -> str:
        """agent worker → env: the actions for one step."""
        return self._k("env", check_id(env, "env"), "act", check_id(worker, "worker"))

    def frame(self, env: str) -> str:
        """env → viewers: a compact frame of the grid, only while someone subscribes."""
        return self._k("env", check_id(env, "env"), "frame")

    def replay_insert(self, team: str) -> str:
        return self._k("replay", check_id(team, "team"), "insert")

    def replay_sample(self, team: str) -> str:
        """Queryable; selector parameters `?n=…`."""
        return self._k("replay", check_id(team, "team"), "sample")

    def replay_info(self, team: str) -> str:
        return self._k("replay", check_id(team, "team"), "info")

    def weights(self, team: str, worker: str) -> str:
        return self._k("weights", check_id(team, "team"), check_id(worker, "worker"))

    def target(self, team: str) -> str:
        """Put and queryable: θ⁻ of a team."""
        return self._k("target", check_id(team, "team"))

    def metrics(self, service: str, id: str) -> str:
        return self._k("metrics", check_id(service, "service"), check_id(id, "id"))

    def alive(self, service: str, id: str) -> str:
        """Liveliness token of one service instance."""
        return self._k("alive", check_id(service, "service"), check_id(id, "id"))

    def member(self, team: str, worker: str) -> str:
        """Liveliness token of an agent worker's team membership (its averager waits for it)."""
        return self._k("member", check_id(team, "team"), check_id(worker, "worker"))

    def ctl(self, verb: str) -> str:
        if verb not in CTL_VERBS:
            raise InvalidId(f"ctl verb must be one of {', '.join(CTL_VERBS)}, got {verb!r}")
        return self._k("ctl", verb)

    # ---- subscription wildcards ------------------------------------------------------------
    def everything(self) -> str:
        """Every key of the run (monitors, `zenoh subscribe`)."""
        return self._k("**")

    def obs_for_worker(self, worker: str) -> str:
        """An agent worker's observations from every env."""
        return self._k("env", "*", "obs", check_id(worker, "worker"))

    def act_for_env(self, env: str) -> str:
        """An env worker's actions from every agent worker."""
        return self._k("env", check_id(env, "env"), "act", "*")

    def all_frames(self) -> str:
        """Every env worker's frames (the live view)."""
        return self._k("env", "*", "frame")

    def team_weights(self, team: str) -> str:
        """Every worker's weights of one team (the averager)."""
        return self._k("weights", check_id(team, "team"), "*")

    def all_targets(self) -> str:
        return self._k("target", "*")

    def all_metrics(self) -> str:
        return self._k("metrics", "*", "*")

    def service_metrics(self, service: str) -> str:
        return self._k("metrics", check_id(service, "service"), "*")

    def service_alive(self, service: str) -> str:
        """Liveliness tokens of every instance of one service."""
        return self._k("alive", check_id(service, "service"), "*")

    def all_alive(self) -> str:
        return self._k("alive", "*", "*")

    def team_members(self, team: str) -> str:
        """Membership tokens of one team's agent workers."""
        return self._k("member", check_id(team, "team"), "*")

    def all_ctl(self) -> str:
        return self._k("ctl", "*")

    # ---- parsing -----------------------------------------------------------------------------
    def parse(self, key: object) -> ParsedKey | None:
        """The role and ids of a concrete key of this run; None for anything else."""
        parts = str(key).split("/")
        if len(parts) < 3 or parts[0] != ROOT or parts[1] != self.run:
            return None
        return parse_tail(parts[2:])


def _is_id(chunk: str) -> bool:
    return _id_problem(chunk) is None


def parse_tail(p: list[str]) -> ParsedKey | None:
    """Role and ids from the chunks after `mapf/<run>/`; None if no table row matches."""
    if not all(map(_is_id, p)):
        return None
    match p:
        case ["env", env, "obs", worker]:
            return ParsedKey("obs", env=env, worker=worker)
        case ["env", env, "act", worker]:
            return ParsedKey("act", env=env, worker=worker)
        case ["env", env, "frame"]:
            return ParsedKey("frame", env=env)
        case ["replay", team, ("insert" | "sample" | "info") as what]:
            return ParsedKey(f"replay_{what}", team=team)
        case ["weights", team, worker]:
            return ParsedKey("weights", team=team, worker=worker)
        case ["target", team]:
            return ParsedKey("target", team=team)
        case ["metrics", service, id_]:
            return ParsedKey("metrics", service=service, id=id_)
        case ["alive", service, id_]:
            return ParsedKey("alive", service=service, id=id_)
        case ["member", team, worker]:
            return ParsedKey("member", team=team, worker=worker)
        case ["ctl", verb] if verb in CTL_VERBS:
            return ParsedKey("ctl", verb=verb)
    return None


def parse_key(key: object) -> tuple[str, ParsedKey] | None:
    """(run, parsed) for any `mapf/<run>/…` key, whatever the run; None otherwise."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != ROOT:
        return None
    parsed = parse_tail(parts[2:])
    return None if parsed is None else (parts[1], parsed)
