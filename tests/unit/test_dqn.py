"""Double-DQN target and the slot learner: per-slot independence, chunking, clipping."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mapf.learn.dqn import SlotBatch, SlotLearner, double_dqn_target
from mapf.learn.ensemble import NetSpec, SlotEnsemble, init_flat
from mapf.learn.replay import TransitionBatch
from mapf.learn.schedule import linear_epsilon

SPEC = NetSpec(obs_dim=10, n_actions=4, hidden=(8, 8))


def random_batch(n_slots: int, b: int = 6, seed: int = 0) -> SlotBatch:
    g = torch.Generator().manual_seed(seed)
    return SlotBatch(
        obs=torch.rand(n_slots, b, SPEC.obs_dim, generator=g),
        actions=torch.randint(0, SPEC.n_actions, (n_slots, b), generator=g),
        rewards=torch.randn(n_slots, b, generator=g),
        next_obs=torch.rand(n_slots, b, SPEC.obs_dim, generator=g),
        dones=torch.rand(n_slots, b, generator=g) < 0.3,
    )


def params(ens: SlotEnsemble) -> list[torch.Tensor]:
    return [ens.get_slot_flat(i) for i in range(ens.n_slots)]


def slot_grads(ens: SlotEnsemble) -> list[torch.Tensor]:
    grads = [p.grad for p in ens.parameters()]
    assert all(g is not None for g in grads)
    return [g for g in grads if g is not None]


def test_double_dqn_target_by_hand() -> None:
    rewards = torch.tensor([1.0, 0.5, -1.0])
    dones = torch.tensor([False, True, False])
    q_online = torch.tensor([[3.0, 1.0], [2.0, 0.0], [0.0, 5.0]])  # argmax: 0, 0, 1
    q_target = torch.tensor([[10.0, 20.0], [30.0, 40.0], [50.0, 60.0]])
    y = double_dqn_target(rewards, dones, q_online, q_target, gamma=0.5)
    # row 0: 1 + 0.5·Q⁻(s′, 0) = 1 + 5 = 6 (a vanilla max target would give 11)
    # row 1: terminal, y = r = 0.5;  row 2: -1 + 0.5·60 = 29
    torch.testing.assert_close(y, torch.tensor([6.0, 0.5, 29.0]))
    # Any leading shape: (S, B, A) like the learner uses.
    y2 = double_dqn_target(rewards[None], dones[None], q_online[None], q_target[None], 0.5)
    torch.testing.assert_close(y2, y[None])


def test_only_slot_with_td_error_moves() -> None:
    s = 4
    ens = SlotEnsemble(SPEC, s, seed=0)
    for i in range(s):
        ens.set_slot_flat(i, init_flat(SPEC, 10 + i))
    before = params(ens)
    learner = SlotLearner(ens, lr=1e-2, gamma=0.9, chunk_slots=s)  # fresh Adam: m = v = 0
    batch = random_batch(s)
    with torch.no_grad():
        q_sa = ens(batch.obs).gather(2, batch.actions.unsqueeze(2)).squeeze(2)
    # Slots 1..: terminal transitions with r = Q(s,a): the target is Q(s,a) exactly, TD = 0.
    batch.dones[1:] = True
    batch.rewards[1:] = q_sa[1:]
    stats = learner.update(batch)
    after = params(ens)
    assert not torch.equal(after[0], before[0])
    for i in range(1, s):
        assert torch.equal(after[i], before[i]), f"slot {i} moved"
    assert stats["td_abs_mean"] > 0


def test_chunked_update_equals_unchunked() -> None:
    s = 5
    results = []
    for chunk in (5, 2, 1):
        ens = SlotEnsemble(SPEC, s, seed=0)
        for i in range(s):
            ens.set_slot_flat(i, init_flat(SPEC, 20 + i))
        learner = SlotLearner(ens, lr=1e-3, gamma=0.9, chunk_slots=chunk, grad_clip=0.5)
        learner.set_target(init_flat(SPEC, 99))
        stats = learner.update(random_batch(s, seed=3))
        results.append((params(ens), stats))
    ref_params, ref_stats = results[0]
    for p, st in results[1:]:
        for a, b in zip(p, ref_params, strict=True):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-6)
        assert st["loss"] == pytest.approx(ref_stats["loss"], rel=1e-5)
    fresh = SlotEnsemble(SPEC, s, seed=0)
    for i in range(s):
        fresh.set_slot_flat(i, init_flat(SPEC, 20 + i))
        moved = (ref_params[i] - fresh.get_slot_flat(i)).abs().max()
        assert moved > 1e-4  # the step was real, so the comparison above means something


def test_grad_clip_is_per_slot() -> None:
    s, clip = 3, 1.0
    batch = random_batch(s, seed=5)
    batch.rewards[2] *= 1000.0  # slot 2 gets a huge gradient
    grads = {}
    for c in (None, clip):
        ens = SlotEnsemble(SPEC, s, seed=0)
        learner = SlotLearner(ens, lr=1e-3, gamma=0.9, grad_clip=c, huber_delta=1e6)
        learner.update(batch)
        grads[c] = torch.stack(
            [torch.cat([g[i].reshape(-1) for g in slot_grads(ens)]) for i in range(s)]
        )
    raw, clipped = grads[None].norm(dim=1), grads[clip].norm(dim=1)
    assert raw[2] > 100 * clip
    for i in range(s):
        if raw[i] <= clip:  # untouched by its neighbour's size (a global norm would shrink it)
            torch.testing.assert_close(grads[clip][i], grads[None][i])
        else:
            assert clipped[i] == pytest.approx(clip, rel=1e-4)
    assert (raw <= clip).any()


def test_learning_reduces_loss() -> None:
    ens = SlotEnsemble(SPEC, 2, seed=0)
    learner = SlotLearner(ens, lr=2e-2, gamma=0.9)
    batch = random_batch(2, b=16, seed=1)
    batch.dones[:] = True  # fixed regression targets y = r
    first = learner.update(batch)["loss"]
    for _ in range(50):
        last = learner.update(batch)["loss"]
    assert last < 0.3 * first  # ~0.1 seen


def test_state_dict_round_trip_continues_identically() -> None:
    batch = random_batch(3, seed=2)
    ens_a = SlotEnsemble(SPEC, 3, seed=0)
    a = SlotLearner(ens_a, lr=1e-3, gamma=0.9)
    a.set_target(init_flat(SPEC, 5))
    a.update(batch)
    ens_b = SlotEnsemble(SPEC, 3, seed=1)
    ens_b.load_state_dict(ens_a.state_dict())
    b = SlotLearner(ens_b, lr=1e-3, gamma=0.9)
    b.load_state_dict(a.state_dict())
    assert torch.equal(b.target_flat, a.target_flat) and b.n_updates == 1
    a.update(batch)
    b.update(batch)
    for x, y in zip(params(ens_a), params(ens_b), strict=True):
        assert torch.equal(x, y)


def test_slot_batch_from_transitions_is_slot_major() -> None:
    n, s = 6, 3
    rng = np.random.default_rng(0)
    tb = TransitionBatch(
        spatial=rng.random((n, 2, 1, 2, 2)) < 0.5,
        features=rng.random((n, 2), dtype=np.float32),
        actions=np.arange(n, dtype=np.int64),
        rewards=np.arange(n, dtype=np.float32),
        next_spatial=rng.random((n, 2, 1, 2, 2)) < 0.5,
        next_features=rng.random((n, 2), dtype=np.float32),
        dones=np.zeros(n, bool),
    )
    sb = SlotBatch.from_transitions(tb, s)
    assert sb.obs.shape == (3, 2, 10) and sb.obs.dtype == torch.float32
    assert sb.actions.tolist() == [[0, 1], [2, 3], [4, 5]]
    assert torch.equal(sb.obs[1, 0, :8], torch.from_numpy(tb.spatial[2].reshape(-1)).float())
    with pytest.raises(ValueError):
        SlotBatch.from_transitions(tb, 4)


def test_update_rejects_wrong_slot_count() -> None:
    learner = SlotLearner(SlotEnsemble(SPEC, 3, seed=0), lr=1e-3, gamma=0.9)
    with pytest.raises(ValueError):
        learner.update(random_batch(2))


def test_linear_epsilon() -> None:
    assert linear_epsilon(0, 0.5, 0.01, 100) == 0.5
    assert linear_epsilon(50, 0.5, 0.1, 100) == pytest.approx(0.3)
    assert linear_epsilon(100, 0.5, 0.01, 100) == pytest.approx(0.01)
    assert linear_epsilon(10_000, 0.5, 0.01, 100) == pytest.approx(0.01)
    assert linear_epsilon(3, 0.5, 0.01, 0) == 0.01


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu() -> None:
    batch = random_batch(3, seed=4)
    out = {}
    for dev in ("cpu", "cuda"):
        ens = SlotEnsemble(SPEC, 3, seed=0, device=dev)
        learner = SlotLearner(ens, lr=1e-3, gamma=0.9, chunk_slots=2)
        learner.set_target(init_flat(SPEC, 5))
        learner.update(batch)
        x = torch.rand(5, SPEC.obs_dim, generator=torch.Generator().manual_seed(0))
        q = ens.act_values(torch.tensor([0, 2, 2, 1, 0]), x)
        assert q.device.type == dev
        out[dev] = (torch.stack(params(ens)).cpu(), q.cpu())
    torch.testing.assert_close(out["cuda"][0], out["cpu"][0], rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(out["cuda"][1], out["cpu"][1], rtol=1e-4, atol=1e-5)
