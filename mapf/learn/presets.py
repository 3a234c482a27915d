"""Training presets: one algorithm, three scales (tiny for tests, small for 2 CPU cores, paper)."""

from __future__ import annotations

from typing import Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

from mapf.world.farview import check_scales
from mapf.world.grid import CommitRule

# What trains the team (issue 18): the paper's MAPF-DQN, or one of its baselines on the same
# world, protocol and budget. "independent": every slot with its own replay and its own
# periodically copied target (nothing shared); "centralised": one lead network (a 3×3
# convolution over each teammate's view, then fully connected) acts for every teammate;
# "maddpg": discrete MADDPG, an actor and a critic of the M nearest teammates per slot.
Method = Literal["mapf-dqn", "independent", "centralised", "maddpg"]
METHODS: tuple[str, ...] = get_args(Method)


class TrainConfig(BaseModel):
    """Every knob of a MAPF-DQN training run (world, team, learning, schedule)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = "custom"
    method: Method = "mapf-dqn"
    # The paper's components one at a time, for the ablations (mapf-dqn only): one replay per
    # slot instead of the team's central one; each slot's own copied target instead of θ⁻ =
    # the slots' mean; a seed per slot instead of one common start.
    central_replay: bool = True
    mean_target: bool = True
    common_init: bool = True
    # Teams (the paper's Figs. 5-8): each episode's pattern is split among them in contiguous
    # parts, each team with its own slots, replay and θ⁻; bodies per team = its goals (+ extra).
    teams: int = Field(1, ge=1, le=5)
    conv_filters: int = Field(16, ge=1)  # the centralised net's 3×3 maps
    maddpg_neighbours: int = Field(3, ge=0)  # teammates a MADDPG critic sees (M)
    maddpg_tau: float = Field(0.01, gt=0, le=1)  # MADDPG's soft target updates
    # World and domain randomisation: the grid side is drawn per episode from [size_min, size_max].
    k: int = Field(4, ge=1, le=16)
    size_min: int = Field(20, ge=4)
    size_max: int = Field(24, ge=4)
    goals_min: int = Field(4, ge=1)
    goals_max: int = Field(24, ge=1)
    max_steps: int = Field(100, ge=1)
    eval_size: int = Field(24, ge=4)
    # The far view (`mapf.world.farview`): block sides of the coarse 3×3 views of open goals
    # and free agents appended to the features. () = the paper's observation.
    far_scales: tuple[int, ...] = ()
    far_depth: bool = False  # with the far view: how much deeper each block's open goals lie
    # Staged goals (WorldConfig.staged_goals): open goals show only once due in the fill order.
    staged_goals: bool = False
    # With both: the far view also shows the open goals not yet due (WorldConfig.far_pending).
    far_pending: bool = False
    # Per move: closer along free cells to an open goal in view? (WorldConfig.route_view)
    route_view: bool = False
    # Committed agents show in the window's wall channel too (WorldConfig.committed_as_wall).
    committed_as_wall: bool = False
    # DESIGN §3: commit by choosing STAY on an uncovered own goal ("stay", the paper's), or on
    # entering one ("enter", MAgent's arrange). Run directories without it load as "enter".
    commit_on: CommitRule = "stay"
    # A team term on top of the paper's +10 / −0.05 (issue 16): see WorldConfig. 0 = paper.
    shallow_commit_penalty: float = Field(0.0, ge=0)
    fill_order_penalty: float = Field(0.0, ge=0)
    # Training patterns keep goals that touch no outside cell (filled blobs, the inner layer
    # of closed thick outlines, as in the test shapes); False keeps outlines only (`coverable`).
    inner_goals: bool = False
    # The fraction of training draws that are a closed outline with a pattern inside it
    # (`enclosed_pattern`: more goals inside than agents start there, as in the test shapes).
    enclosure_fraction: float = Field(0.0, ge=0, le=1)
    # (lo, hi): an enclosure's outline spans U(lo, hi) of the canvas side, its inside holds
    # 0.5–2 × the outline's goals, and the goal count follows from it, not the density (a
    # mandala's circle, whose inside lies beyond any one agent's view). None: the outline's
    # size follows from the goal budget, so it stays within a view or two.
    enclosure_span: tuple[float, float] | None = None
    # Each episode's pattern is drawn on a centred square canvas whose side is the grid's side
    # × U(pattern_extent_min, 1) (the test shapes sit in a centred frame; agents outside the
    # canvas start with nothing in view and must search). 1.0 = the whole grid.
    pattern_extent_min: float = Field(1.0, gt=0, le=1)
    # Scale randomisation (issue 16): with density_max set, an episode's goal count is its
    # area × a density drawn from [density_min, density_max] (clipped to [goals_min,
    # goals_max]); bodies = goals × (1 + U(extra_agents_min, extra_agents_max)); the episode lasts
    # max(max_steps, steps_per_side × side) steps.
    density_min: float = Field(0.0, ge=0, le=0.5)
    density_max: float | None = Field(None, gt=0, le=0.5)
    extra_agents_max: float = Field(0.0, ge=0, le=4)
    # Below 0, some episodes have fewer bodies than goals: every body that finds its stretch
    # full must search on for an open goal, and is paid for finding one.
    extra_agents_min: float = Field(0.0, ge=-0.9, le=0)
    steps_per_side: float = Field(0.0, ge=0)
    # Team: slots are the agent networks; bodies are mapped onto them round-robin.
    slots: int = Field(24, ge=1)
    hidden: tuple[int, ...] = (128, 128)
    # Learning (DESIGN §4: double DQN, Huber, Adam, θ⁻ = mean of the slots every τ env steps).
    lr: float = Field(5e-4, gt=0)
    # Linear decay of the learning rate over each worker's own update count (None = constant);
    # the update counter lives with the slots, so the in-process and zenoh runners agree.
    lr_end: float | None = Field(None, gt=0)
    lr_decay_updates: int = Field(50_000, ge=1)
    gamma: float = Field(0.9, ge=0, lt=1)
    batch_size: int = Field(32, ge=1)
    replay_capacity: int = Field(200_000, ge=1)
    min_replay: int = Field(1_000, ge=1)
    updates_per_step: float = Field(1.0, gt=0)
    target_every: int = Field(500, ge=1)
    grad_clip: float | None = 10.0
    # At each θ⁻ round every slot moves this fraction of the way to θ⁻ (0 = the paper's fully
    # independent slots; 1 = FedAvg's reset). It bounds how far slots drift apart, which is
    # what keeps their mean a good network.
    slot_pull: float = Field(1.0, ge=0, le=1)
    # θ̄ (average.pt, what evaluation uses when present): the mean of every θ⁻ round after
    # this fraction of the run (of --minutes, else of the episodes). None = evaluate θ⁻.
    target_average_from: float | None = Field(None, ge=0, lt=1)
    chunk_slots: int = Field(64, ge=1)
    # Exploration: ε decays linearly per episode over the first eps_decay_episodes.
    eps_start: float = Field(0.5, ge=0, le=1)
    eps_end: float = Field(0.01, ge=0, le=1)
    eps_decay_episodes: int = Field(500, ge=1)
    episodes: int = Field(1_000, ge=1)
    checkpoint_every: int = Field(100, ge=1)
    eval_episodes: int = Field(100, ge=1)
    seed: int = 0

    @model_validator(mode="after")
    def _ranges(self) -> TrainConfig:
        if self.size_min > self.size_max:
            raise ValueError(f"size_min ({self.size_min}) > size_max ({self.size_max})")
        if self.goals_min > self.goals_max:
            raise ValueError(f"goals_min ({self.goals_min}) > goals_max ({self.goals_max})")
        if self.density_max is not None and self.density_min > self.density_max:
            raise ValueError(f"density_min ({self.density_min}) > density_max ({self.density_max})")
        check_scales(self.far_scales)
        if self.far_pending and not (self.far_scales and self.staged_goals):
            raise ValueError("far_pending needs far_scales and staged_goals")
        if self.ablated and self.method != "mapf-dqn":
            raise ValueError(f"central_replay, mean_target and common_init ablate mapf-dqn; "
                             f"method {self.method!r} sets its own")
        if self.method == "centralised" and self.k < 2:
            raise ValueError("method 'centralised' needs k >= 2: its 3x3 convolution does not "
                             "fit a 3x3 view (the paper leaves k = 1 out too)")
        if self.enclosure_span is not None:
            lo, hi = self.enclosure_span
            if not 0 < lo <= hi <= 1:
                raise ValueError(f"enclosure_span {self.enclosure_span}: need 0 < lo <= hi <= 1")
        if self.goals_max > self.size_max * self.size_max // 2:
            raise ValueError(f"goals_max ({self.goals_max}) too large for size_max {self.size_max}")
        return self

    @property
    def ablated(self) -> bool:
        """One of the paper's components is switched off (central replay, θ⁻ = the slots'
        mean, the common start)."""
        return not (self.central_replay and self.mean_target and self.common_init)

    @property
    def slot_replays(self) -> bool:
        """Each slot learns from the bodies it drove only (no central replay)."""
        return self.method == "independent" or not self.central_replay

    @property
    def evaluates_slots(self) -> bool:
        """No one network to evaluate: the slots (or actors) drive the bodies round-robin."""
        return self.own_targets or self.method == "maddpg"

    @property
    def own_targets(self) -> bool:
        """Each slot bootstraps from its own copy of itself, not from the slots' mean."""
        return self.method == "independent" or not self.mean_target


PRESETS: dict[str, TrainConfig] = {
    "tiny": TrainConfig(
        name="tiny", k=2, size_min=10, size_max=12, goals_min=3, goals_max=8, max_steps=40,
        eval_size=12, slots=8, hidden=(64, 64), lr=1e-3, batch_size=32, replay_capacity=20_000,
        min_replay=200, target_every=200, eps_decay_episodes=60, episodes=120,
        checkpoint_every=50, eval_episodes=20, target_average_from=0.5,
    ),
    # Chosen by measurement on 2 CPU cores (docs/assumptions.md, docs/learning.md): 8 slots
    # train twice as many env steps per minute as 16 at equal or better completion; k=5
    # beat k=4 held out; the shallow-commit penalty and scale randomisation (side 16–48,
    # 2–6 % goals, up to 20 % more bodies, 3 steps per side) lifted zero-shot x at 150×150
    # from 0.645 to 0.891 in the screening runs. The learning rate decays linearly to a tenth
    # over 110 k env steps (first chosen as 110 k updates of one a step): with a constant
    # rate the zero-shot score of θ⁻ swung by ±0.1 from one round to the next; decayed, two
    # 30-minute runs side by side (contended: 142 k env steps each) scored 0.84 and 0.91 on
    # `x` at 150×150, where two constant-rate runs with the cores to themselves (263 k and
    # 240 k) scored 0.81 and 0.80.
    # Staged goals (open goals show once due in the fill order) lifted a 15-minute screen's
    # mandala from 0.454 to 0.719, dolphin 0.712 -> 0.844, o 0.836 -> 0.906 (docs/learning.md).
    # With the pending view (the far view of goals not yet due) and the route view (which
    # moves step closer, along free cells, to a due goal), two 15-minute screens (seeds 0, 1)
    # scored x 1.000 / 1.000, o .974 / .972, house .937 / .965, dolphin .954 / .971, mandala
    # .939 / .876 (docs/learning.md "The route view").
    # An update every 4 env steps on 128 rows per slot, not every step on 32 (issue 22): the
    # same samples per env step in 4× fewer, larger products (0.62 of the GEMM peak against
    # 0.42); the rate decays over the same env steps. train --local makes 1.5× the env steps
    # per second; two 30-minute seeds held out 0.996 / 0.994 (0.998 / 0.995 before), their
    # zero-shot shapes level within the seeds' spread (docs/learning.md "Fewer, larger
    # updates"). Then 256 rows every 8 steps (0.76 of the peak against 0.62): at the same
    # learning rate the mandala fell under its bar on one seed of two; with the rate doubled
    # (1e-3 -> 1e-4, the larger batch's gradient is less noisy) two 30-minute seeds held out
    # 0.997 / 0.998 and scored every shape level with 128 rows (docs/learning.md "256 rows
    # every 8 env steps").
    "small": TrainConfig(
        name="small", k=5, size_min=16, size_max=48, goals_min=4, goals_max=200, max_steps=100,
        density_min=0.02, density_max=0.06, extra_agents_max=0.2, steps_per_side=3.0,
        shallow_commit_penalty=2.0, far_scales=(11, 33), enclosure_fraction=0.3,
        inner_goals=True, fill_order_penalty=5.0, staged_goals=True, far_pending=True,
        route_view=True,
        eval_size=24, slots=8, hidden=(128, 128), lr=1e-3, lr_end=1e-4,
        lr_decay_updates=13_750, gamma=0.95, batch_size=256, updates_per_step=0.125,
        replay_capacity=200_000, min_replay=2_000, target_every=500, eps_start=0.5,
        eps_end=0.01, eps_decay_episodes=250, episodes=20_000, checkpoint_every=100,
        eval_episodes=100, target_average_from=0.5,
    ),
    "paper": TrainConfig(
        name="paper", k=4, size_min=150, size_max=150, goals_min=50, goals_max=700,
        max_steps=500, eval_size=150, slots=700, hidden=(256, 256), lr=1e-4, gamma=0.9,
        batch_size=128, replay_capacity=1_000_000, min_replay=10_000, target_every=10_000,
        eps_decay_episodes=5_000, episodes=10_000, checkpoint_every=100, eval_episodes=10,
    ),
}


def get_preset(name: str) -> TrainConfig:
    """Look a preset up by name, with a clear error listing the choices."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]
