"""One update of a preset's team: samples/s and GFLOP/s against plain GEMMs of the same shapes."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from mapf.learn.dqn import SlotBatch
from mapf.learn.ensemble import NetSpec
from mapf.learn.narrow import NARROW
from mapf.learn.presets import TrainConfig
from mapf.learn.replay import ReplayTable, TransitionBatch
from mapf.learn.runner import net_spec
from mapf.learn.team import SlotTeam
from mapf.learn.world_setup import feature_count, spatial_shape

# (batch, m, k, n, inner): batch × (m × k) @ (k × n); `inner`: the batch sums into one
# result (a weight gradient) rather than stacking results (a forward pass).
Gemm = tuple[int, int, int, int, bool]


def update_gemms(spec: NetSpec, slots: int, batch: int) -> list[Gemm]:
    """Every matrix product of one double-DQN update of `slots` nets on `batch` rows each.

    Per layer (in i, out o): the online forward on s and on s′ (per slot), θ⁻'s forward on
    all s′ rows (one net), and backward: the weight gradient, and the input gradient on every
    layer but the first (the observation needs none).
    """
    out: list[Gemm] = []
    for layer, (i, o) in enumerate(spec.layer_dims):
        out += [(slots, batch, i, o, False), (slots, batch, i, o, False),
                (1, slots * batch, i, o, False), (slots, i, batch, o, True)]
        if layer:
            out.append((slots, batch, o, i, False))
    return out


def gemm_flops(gemms: list[Gemm]) -> float:
    return float(sum(2 * b * m * k * n for b, m, k, n, _ in gemms))


def median_seconds(fn: Callable[[], Any], repeats: int, inner: int) -> float:
    """Median over `repeats` of the mean seconds per call of `inner` back-to-back calls."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return statistics.median(times)


def _right_operand(k: int, n: int, batch: int = 0) -> torch.Tensor:
    """A (k, n) right operand ((batch, k, n) if batch): narrow ones as the transpose of an
    (n, k) matrix, the orientation in which such products run fastest (mapf.learn.narrow)."""
    lead = (batch,) if batch else ()
    if n < NARROW:
        return torch.rand(*lead, n, k).transpose(-1, -2)
    return torch.rand(*lead, k, n)


def gemm_runner(gemms: list[Gemm]) -> Callable[[], None]:
    """The `gemms` back to back, each as one plain torch.mm with its batch folded in (into the
    rows of a forward pass, into the inner dimension of a weight gradient), a narrow one's
    right operand transposed: the same FLOPs in the largest single products those shapes
    allow, each in its fast orientation, the peak to compare with."""
    shapes = [(m, b * k, n) if inner else (b * m, k, n) for b, m, k, n, inner in gemms]
    operands = [(torch.rand(m, k), _right_operand(k, n)) for m, k, n in shapes]

    def run() -> None:
        for x, y in operands:
            torch.mm(x, y)

    return run


def per_slot_runner(gemms: list[Gemm]) -> Callable[[], None]:
    """The `gemms` as the update must run them: one `bmm` per stacked product (a weight
    gradient with its rows' operand transposed, as autograd hands it over), an `mm` for θ⁻.
    Against `gemm_runner` this is the cost of per-slot weights alone, with no other work."""
    ops: list[tuple[torch.Tensor, torch.Tensor]] = []
    for b, m, k, n, inner in gemms:
        if b == 1:
            ops.append((torch.rand(m, k), _right_operand(k, n)))
        elif inner and n < NARROW:  # a narrow weight's gradient, as (gᵀ·h)ᵀ (mapf.learn.narrow)
            ops.append((torch.rand(b, k, n).transpose(1, 2), torch.rand(b, k, m)))
        elif inner:  # (b, m, k) as the transpose of the (b, k, m) activations
            ops.append((torch.rand(b, k, m).transpose(1, 2), torch.rand(b, k, n)))
        else:
            ops.append((torch.rand(b, m, k), _right_operand(k, n, b)))

    def run() -> None:
        for x, y in ops:
            torch.matmul(x, y)

    return run


def square_mm_gflops(side: int = 1024) -> float:
    """GFLOP/s of one large square torch.mm: the machine's GEMM peak, for reference."""
    x, y = torch.rand(side, side), torch.rand(side, side)
    return 2 * side**3 / median_seconds(lambda: torch.mm(x, y), 5, 3) / 1e9


def random_replay(cfg: TrainConfig, n: int, rng: np.random.Generator) -> ReplayTable:
    """A replay of `n` transitions of the preset's shapes: sparse random bits, as views are."""
    shape = spatial_shape(cfg)
    table = ReplayTable(n, shape, feature_count(cfg), seed=0)

    def bits() -> np.ndarray:
        return rng.random((n, *shape)) < 0.1

    feats = feature_count(cfg)
    table.insert(TransitionBatch(
        spatial=bits(), features=rng.random((n, feats), dtype=np.float32),
        actions=rng.integers(0, 5, n), rewards=rng.normal(size=n).astype(np.float32),
        next_spatial=bits(), next_features=rng.random((n, feats), dtype=np.float32),
        dones=rng.random(n) < 0.05,
    ))
    return table


def run(cfg: TrainConfig, updates: int, repeats: int, threads: int) -> dict[str, Any]:
    """`repeats` rounds of `updates` updates as the runner makes them (sample from the replay,
    build the slot batch, one update), each call followed by the same GEMMs alone, same
    threads, folded and per slot; `ratio` = the median over rounds of folded GEMM time ÷
    update time (the share of the GEMM peak the update reaches)."""
    torch.set_num_threads(threads)
    torch.manual_seed(cfg.seed)
    spec = net_spec(cfg)
    team = SlotTeam(cfg, spec, cfg.slots)
    replay = random_replay(cfg, 20_000, np.random.default_rng(cfg.seed))
    n = team.batch_transitions
    batches = [replay.sample(n) for _ in range(8)]
    slot_batches = [SlotBatch.from_transitions(b, team.n_slots) for b in batches]
    it = iter(range(10**9))

    def full() -> None:
        team.train(replay.sample(n))

    def sample_only() -> None:
        replay.sample(n)

    def to_tensors() -> None:
        SlotBatch.from_transitions(batches[next(it) % 8], team.n_slots)

    def update_only() -> None:
        team.learner.update(slot_batches[next(it) % 8])

    gemms = update_gemms(spec, team.n_slots, cfg.batch_size)
    run_gemms, run_per_slot = gemm_runner(gemms), per_slot_runner(gemms)
    full()  # warm-up
    run_gemms()
    run_per_slot()
    # The three interleave call by call, and each round's figure is the median of its calls:
    # the host's speed drifts by 2× within seconds, so a ratio compares calls made
    # milliseconds apart (rounds of 50 back-to-back calls each still ranged 0.44-0.78).
    full_times, gemm_times, slot_times = [], [], []
    for _ in range(repeats):
        calls: dict[Callable[[], Any], list[float]] = {full: [], run_gemms: [], run_per_slot: []}
        for _ in range(updates):
            for fn, times in calls.items():
                t0 = time.perf_counter()
                fn()
                times.append(time.perf_counter() - t0)
        full_times.append(statistics.median(calls[full]))
        gemm_times.append(statistics.median(calls[run_gemms]))
        slot_times.append(statistics.median(calls[run_per_slot]))
    ratios = [g / f for g, f in zip(gemm_times, full_times, strict=True)]
    # ratio = per_slot_share × gemm_share: what per-slot weights cost the products, and
    # what everything else (Adam, sampling, elementwise work) costs the update.
    per_slot = [g / p for g, p in zip(gemm_times, slot_times, strict=True)]
    gemm_share = [p / f for p, f in zip(slot_times, full_times, strict=True)]
    full_s, peak_s = statistics.median(full_times), statistics.median(gemm_times)
    parts = {name: median_seconds(fn, repeats, updates) for name, fn in
             (("sample", sample_only), ("to_tensors", to_tensors), ("update", update_only))}
    flops = gemm_flops(gemms)
    achieved, peak = flops / full_s / 1e9, flops / peak_s / 1e9
    return {
        "preset": cfg.name, "slots": team.n_slots, "batch": cfg.batch_size,
        "layers": [list(d) for d in spec.layer_dims], "threads": threads,
        "update_ms": 1e3 * full_s, "samples_per_s": n / full_s,
        "parts_ms": {k: 1e3 * v for k, v in parts.items()},
        "gflop_per_update": flops / 1e9, "achieved_gflops": achieved,
        "same_shapes_gemm_gflops": peak, "gemm_ms": 1e3 * peak_s,
        "square_mm_gflops": square_mm_gflops(),
        "per_slot_gemm_ms": 1e3 * statistics.median(slot_times),
        "per_slot_shares": per_slot, "gemm_shares": gemm_share,
        "per_slot_share": statistics.median(per_slot), "gemm_share": statistics.median(gemm_share),
        "ratios": ratios,
        "ratio": statistics.median(ratios),
    }
