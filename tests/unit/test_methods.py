"""The paper's baselines and ablations (issue 18): update rules against hand computations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from mapf.learn.central import CentralTeam
from mapf.learn.convnet import ConvSpec
from mapf.learn.dqn import SlotBatch, SlotLearner
from mapf.learn.ensemble import NetSpec, SlotEnsemble, init_flat, q_forward
from mapf.learn.inputs import to_input
from mapf.learn.maddpg import MaddpgTeam
from mapf.learn.maddpg_data import JointBatch, joint_batch, nearest_teammates
from mapf.learn.presets import TrainConfig, get_preset
from mapf.learn.replay import TransitionBatch
from mapf.learn.runner import LocalRunner, net_spec
from mapf.learn.slot_replay import SlotReplay


def tiny(**kw: object) -> TrainConfig:
    base = dict(episodes=4, min_replay=40, target_every=30, slots=3, hidden=(16,), batch_size=4,
                lr_end=None)
    return TrainConfig.model_validate({**get_preset("tiny").model_dump(), **base, **kw})


def transitions(cfg: TrainConfig, n: int, seed: int = 0) -> TransitionBatch:
    rng = np.random.default_rng(seed)
    spatial = (2, 3, 2 * cfg.k + 1, 2 * cfg.k + 1)
    f = net_spec(cfg).obs_dim - int(np.prod(spatial))
    return TransitionBatch(
        spatial=rng.random((n, *spatial)) < 0.3, features=rng.random((n, f), dtype=np.float32),
        actions=rng.integers(0, 5, n), rewards=rng.normal(size=n).astype(np.float32),
        next_spatial=rng.random((n, *spatial)) < 0.3,
        next_features=rng.random((n, f), dtype=np.float32), dones=rng.random(n) < 0.3)


def test_the_conv_head_is_a_3x3_convolution_then_the_mlp() -> None:
    conv = ConvSpec(channels=6, side=5, filters=4)
    spec = NetSpec(obs_dim=6 * 25 + 3, n_actions=5, hidden=(7,), conv=conv)
    flat = init_flat(spec, seed=1)
    x = torch.rand(9, spec.obs_dim)
    layer = torch.nn.Conv2d(6, 4, 3)
    n_w = 4 * 6 * 9
    assert layer.bias is not None
    with torch.no_grad():
        layer.weight.copy_(flat[:n_w].view(4, 6, 3, 3))
        layer.bias.copy_(flat[n_w:conv.n_params])
        maps = torch.relu(layer(x[:, :150].view(9, 6, 5, 5))).flatten(1)
    h = torch.cat([maps, x[:, 150:]], 1)
    off = conv.n_params
    w1 = flat[off:off + 39 * 7].view(39, 7)
    b1 = flat[off + 39 * 7:off + 39 * 7 + 7]
    off += 39 * 7 + 7
    w2, b2 = flat[off:off + 35].view(7, 5), flat[off + 35:]
    want = torch.relu(h @ w1 + b1) @ w2 + b2
    torch.testing.assert_close(q_forward(flat, spec, x), want)
    with pytest.raises(ValueError, match="k >= 2"):
        ConvSpec(channels=6, side=3)


def test_centralised_update_by_hand() -> None:
    """y = r + γ(1−d)·Q(s′, argmax Q(s′; θ); θ⁻), Huber over the whole batch, one Adam step:
    the first step moves each parameter by lr·g/(|g| + ε)."""
    cfg = tiny(method="centralised", grad_clip=None, gamma=0.8, lr=1e-3)
    spec = net_spec(cfg)
    team = CentralTeam(cfg, spec)
    team.target = init_flat(spec, seed=7)  # a target that differs from θ
    theta0 = team.theta.detach().clone()
    batch = transitions(cfg, team.batch_transitions)
    b = SlotBatch.from_transitions(batch, 1)
    obs, nxt = b.obs[0], b.next_obs[0]
    a_star = q_forward(theta0, spec, nxt).argmax(1)
    q_eval = q_forward(team.target, spec, nxt)[torch.arange(len(batch)), a_star]
    y = torch.from_numpy(batch.rewards) + 0.8 * torch.from_numpy(~batch.dones) * q_eval
    theta = theta0.clone().requires_grad_(True)
    q_sa = q_forward(theta, spec, obs)[torch.arange(len(batch)), torch.from_numpy(batch.actions)]
    loss = F.huber_loss(q_sa, y.detach())
    (g,) = torch.autograd.grad(loss, theta)
    stats = team.train(batch)
    assert stats["loss"] == pytest.approx(float(loss.detach()), rel=1e-5)
    torch.testing.assert_close(team.theta.detach(), theta0 - 1e-3 * g / (g.abs() + 1e-8))
    team.average_target(1)  # the periodic copy
    assert torch.equal(team.target, team.theta.detach()) and team.target_version == 1


def test_own_targets_bootstrap_from_each_slots_own_copy() -> None:
    spec = NetSpec(obs_dim=6, n_actions=3, hidden=(5,))
    ens = SlotEnsemble(spec, 2, seed=0)
    for i in range(2):
        ens.set_slot_flat(i, init_flat(spec, 10 + i))
    learner = SlotLearner(ens, lr=1e-2, gamma=0.5, grad_clip=None, own_targets=True)
    copies = [ens.get_slot_flat(i) for i in range(2)]
    learner.copy_targets()
    torch.testing.assert_close(learner.target_flat, (copies[0] + copies[1]) / 2)
    g = torch.Generator().manual_seed(0)
    batch = SlotBatch(obs=torch.rand(2, 4, 6, generator=g),
                      actions=torch.randint(0, 3, (2, 4), generator=g),
                      rewards=torch.randn(2, 4, generator=g),
                      next_obs=torch.rand(2, 4, 6, generator=g),
                      dones=torch.zeros(2, 4, dtype=torch.bool))
    learner.update(batch)  # the slots move; their targets stay the copies
    moved = [ens.get_slot_flat(i) for i in range(2)]
    assert not torch.equal(moved[0], copies[0])
    for slot in range(2):  # the TD error of each slot, by hand, against its own copy
        nxt = batch.next_obs[slot]
        a_star = q_forward(moved[slot], spec, nxt).argmax(1)
        y = batch.rewards[slot] + 0.5 * q_forward(copies[slot], spec, nxt)[torch.arange(4), a_star]
        got = learner._next_target_q(batch.next_obs, 0, 2)[slot][torch.arange(4), a_star]
        torch.testing.assert_close(batch.rewards[slot] + 0.5 * got, y)


def test_slot_replays_keep_each_slots_transitions_apart(tmp_path: Path) -> None:
    cfg = tiny(k=2)
    batch = transitions(cfg, 9)
    replay = SlotReplay(3, 30, (2, 3, 5, 5), batch.features.shape[1], seed=0)
    batch.rewards[:] = np.arange(9, dtype=np.float32)  # a transition's reward names its row
    slots = np.arange(9) % 3
    replay.insert(batch, slots)
    assert replay.size == 9 and [t.size for t in replay.tables] == [3, 3, 3]
    drawn = replay.sample(12)  # 4 a slot, slot-major
    assert (drawn.rewards.reshape(3, 4) % 3 == np.arange(3)[:, None]).all()
    replay.save(tmp_path / "replay.npz")
    again = SlotReplay.load(tmp_path / "replay.npz", 3)
    assert [t.size for t in again.tables] == [3, 3, 3]


def test_ablations_and_methods_check_their_settings() -> None:
    assert not SlotEnsemble(NetSpec(4, 2, (3,)), 2, seed=0, common_init=False).get_slot_flat(0) \
        .equal(SlotEnsemble(NetSpec(4, 2, (3,)), 2, seed=0, common_init=False).get_slot_flat(1))
    with pytest.raises(ValueError, match="ablate mapf-dqn"):
        tiny(method="centralised", k=2, central_replay=False)
    with pytest.raises(ValueError, match="k >= 2"):
        tiny(method="centralised", k=1)
    assert tiny(method="independent").slot_replays and tiny(method="independent").own_targets
    assert tiny(mean_target=False).own_targets and not tiny(mean_target=False).slot_replays


@pytest.mark.parametrize("kw", [{"method": "independent"}, {"method": "centralised"},
                                {"method": "maddpg"}, {"central_replay": False},
                                {"common_init": False}, {"teams": 2}])
def test_every_method_trains_and_resumes_exactly(tmp_path: Path, kw: dict[str, object]) -> None:
    cfg = tiny(**kw)
    straight = LocalRunner(cfg)
    for _ in range(3):
        straight.run_episode()
    assert straight.updates > 0
    first = LocalRunner(cfg)
    for _ in range(2):
        first.run_episode()
    first.save_checkpoint(tmp_path / "ck")
    resumed = LocalRunner(cfg)
    resumed.load_checkpoint(tmp_path / "ck")
    resumed.run_episode()
    network, again = straight.network(), resumed.network()
    if isinstance(network, SlotEnsemble):
        assert isinstance(again, SlotEnsemble)
        network, again = network.mean_flat(), again.mean_flat()
    assert isinstance(network, torch.Tensor) and isinstance(again, torch.Tensor)
    torch.testing.assert_close(network, again)


def test_nearest_teammates_and_joint_rows_by_hand() -> None:
    pos = np.array([[0, 0], [0, 3], [0, 1], [5, 5]])
    assert nearest_teammates(pos, 2).tolist() == [[2, 1], [2, 0], [0, 1], [1, 2]]
    assert nearest_teammates(pos[:2], 3).tolist() == [[1, -1, -1], [0, -1, -1]]
    nb = nearest_teammates(pos, 1)
    spatial = np.arange(4)[:, None] * np.ones((4, 2), bool)
    features = np.arange(4, dtype=np.float32)[:, None]
    got = joint_batch(np.array([1, 3]), nb, (spatial, features), (spatial, features + 10),
                      np.array([0, 1, 2, 3]), np.array([0, 1, 0, 1]),
                      np.arange(4, dtype=np.float32), np.zeros(4, bool))
    assert got.actions.tolist() == [[1, 2], [3, 1]] and got.slots.tolist() == [[1, 0], [1, 1]]
    assert got.next_features[:, :, 0].tolist() == [[11, 12], [13, 11]]
    assert got.rewards.tolist() == [1, 3] and got.present.all()


def test_maddpg_critic_update_by_hand() -> None:
    """y = r + γ(1−d)·Q′ᵢ(s′, μ′(s′) of every member); the critic's first Adam step moves by
    lr·g/(|g| + ε); the targets move by τ toward the nets after the update."""
    cfg = tiny(method="maddpg", grad_clip=None, gamma=0.7, lr=1e-3, slots=2, batch_size=3,
               maddpg_neighbours=1, maddpg_tau=0.5)
    spec = net_spec(cfg)
    team = MaddpgTeam(cfg, spec)
    rng = np.random.default_rng(0)
    n, g = team.batch_transitions, 2
    one = transitions(cfg, n * g)
    batch = JointBatch(
        spatial=one.spatial.reshape(n, g, *one.spatial.shape[1:]),
        features=one.features.reshape(n, g, -1), actions=rng.integers(0, 5, (n, g)),
        slots=rng.integers(0, 2, (n, g)), present=np.array([[True, s % 2 == 0] for s in range(n)]),
        rewards=rng.normal(size=n).astype(np.float32), dones=rng.random(n) < 0.3,
        next_spatial=one.next_spatial.reshape(n, g, *one.spatial.shape[1:]),
        next_features=one.next_features.reshape(n, g, -1))
    critics0 = [team.critics.get_slot_flat(i) for i in range(2)]
    t_actors = [team.target_actors.get_slot_flat(i) for i in range(2)]
    t_critics = [team.target_critics.get_slot_flat(i) for i in range(2)]
    x = torch.from_numpy(to_input(batch.spatial.reshape(n * g, *batch.spatial.shape[2:]),
                                  batch.features.reshape(n * g, -1))).view(n, g, -1)
    nx = torch.from_numpy(to_input(batch.next_spatial.reshape(n * g, *batch.spatial.shape[2:]),
                                   batch.next_features.reshape(n * g, -1))).view(n, g, -1)
    present = torch.from_numpy(batch.present).float()[:, :, None]
    grads = []
    for row_slot in range(2):
        rows = slice(3 * row_slot, 3 * row_slot + 3)
        next_a = torch.zeros(3, g, 5)
        for r in range(3):
            for j in range(g):
                actor = t_actors[int(batch.slots[rows][r, j])]
                a = int(q_forward(actor, spec, nx[rows][r, j][None]).argmax())
                next_a[r, j, a] = float(batch.present[rows][r, j])
        critic_spec = team.critics.spec
        q_next = q_forward(t_critics[row_slot], critic_spec,
                           torch.cat([nx[rows], next_a], 2).flatten(1))[:, 0]
        y = (torch.from_numpy(batch.rewards[rows])
             + 0.7 * torch.from_numpy(~batch.dones[rows]) * q_next)
        onehot = F.one_hot(torch.from_numpy(batch.actions[rows]), 5).float() * present[rows]
        theta = critics0[row_slot].clone().requires_grad_(True)
        q = q_forward(theta, critic_spec, torch.cat([x[rows], onehot], 2).flatten(1))[:, 0]
        (grad,) = torch.autograd.grad(F.huber_loss(q, y.detach()), theta)
        grads.append(grad)
    team.train(batch)
    for i in range(2):
        want = critics0[i] - 1e-3 * grads[i] / (grads[i].abs() + 1e-8)
        torch.testing.assert_close(team.critics.get_slot_flat(i), want)
        torch.testing.assert_close(team.target_critics.get_slot_flat(i),
                                   0.5 * t_critics[i] + 0.5 * want)


def test_maddpg_actor_update_by_hand() -> None:
    """The actor ascends its own (just updated) critic through a straight-through hard
    Gumbel-softmax sample of its action, the teammates' stored actions held fixed, with
    MADDPG's small penalty on the logits: loss = −mean Q + 1e-3·mean logits²."""
    cfg = tiny(method="maddpg", grad_clip=None, lr=1e-3, slots=2, batch_size=3,
               maddpg_neighbours=1)
    spec = net_spec(cfg)
    team = MaddpgTeam(cfg, spec)
    rng = np.random.default_rng(1)
    n, g = team.batch_transitions, 2
    one = transitions(cfg, n * g, seed=1)
    batch = JointBatch(
        spatial=one.spatial.reshape(n, g, *one.spatial.shape[1:]),
        features=one.features.reshape(n, g, -1), actions=rng.integers(0, 5, (n, g)),
        slots=rng.integers(0, 2, (n, g)), present=np.array([[True, s % 3 != 0] for s in range(n)]),
        rewards=rng.normal(size=n).astype(np.float32), dones=rng.random(n) < 0.3,
        next_spatial=one.next_spatial.reshape(n, g, *one.spatial.shape[1:]),
        next_features=one.next_features.reshape(n, g, -1))
    actors0 = [team.actors.get_slot_flat(i) for i in range(2)]
    noise = torch.Generator()
    noise.set_state(team.noise.get_state())
    u = torch.rand((2, 3, 5), generator=noise)  # what the update draws: (slots, rows, actions)
    team.train(batch)
    x = torch.from_numpy(to_input(batch.spatial.reshape(n * g, *batch.spatial.shape[2:]),
                                  batch.features.reshape(n * g, -1))).view(n, g, -1)
    present = torch.from_numpy(batch.present).float()[:, :, None]
    for i in range(2):
        rows = slice(3 * i, 3 * i + 3)
        theta = actors0[i].clone().requires_grad_(True)
        logits = q_forward(theta, spec, x[rows][:, 0])
        soft = torch.softmax(logits - torch.log(-torch.log(u[i])), dim=1)
        own = F.one_hot(soft.argmax(1), 5).float() - soft.detach() + soft
        mates = F.one_hot(torch.from_numpy(batch.actions[rows][:, 1]), 5).float() * present[rows, 1]
        joint = torch.stack([own, mates], dim=1)
        q = q_forward(team.critics.get_slot_flat(i), team.critics.spec,
                      torch.cat([x[rows], joint], 2).flatten(1))[:, 0]
        loss = -q.mean() + 1e-3 * logits.square().mean()
        (grad,) = torch.autograd.grad(loss, theta)
        assert grad.abs().max() > 0
        want = actors0[i] - 1e-3 * grad / (grad.abs() + 1e-8)
        torch.testing.assert_close(team.actors.get_slot_flat(i), want)
