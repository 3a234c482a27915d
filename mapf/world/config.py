"""The world's static settings: the commit rule, the views beyond the paper's, the rewards."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from mapf.world.farview import check_scales, depth_features, far_features, pending_features
from mapf.world.route import ROUTE_FEATURES

# one-hot last action (5), last reward (1), row/(H-1), col/(W-1), goals-in-view/(V*V); the
# far view (`WorldConfig.far_scales`, off by default) appends its block densities after these.
N_FEATURES = 9
# How an agent commits (DESIGN §3): "stay" = by choosing STAY on an uncovered own goal (the
# paper's "decide to commit"); "enter" = absorbed by the first uncovered own goal it ends a
# step on (MAgent "arrange"), which seals the inside of closed outlines.
CommitRule = Literal["stay", "enter"]
COMMIT_RULES: tuple[str, ...] = get_args(CommitRule)


def n_features(config: WorldConfig) -> int:
    """Length of the feature vector: the base features, then the far view's densities."""
    scales = len(config.far_scales)
    return (N_FEATURES + far_features(scales) + (depth_features(scales) if config.far_depth else 0)
            + (pending_features(scales) if config.far_pending else 0)
            + (ROUTE_FEATURES if config.route_view else 0))


def n_channels(n_teams: int) -> int:
    """Spatial channels per frame: walls, own agents, own goals, other teams, other goals."""
    return 3 if n_teams == 1 else 3 + n_teams


@dataclass(frozen=True)
class WorldConfig:
    """Static world parameters; the grid size comes from each episode's goal array."""

    k: int = 4  # view radius; view side V = 2k+1
    n_teams: int = 1
    max_steps: int = 200
    commit_reward: float = 10.0
    step_penalty: float = 0.05  # reward is -step_penalty per step before commit, 0 after
    commit_on: CommitRule = "stay"
    # Under "stay": taken off the commit reward when the agent commits although the next
    # cell along its last move is an uncovered own goal (it could have gone one deeper and
    # left this one to the agents behind it). 0 = the paper's reward.
    shallow_commit_penalty: float = 0.0
    # Under "stay": taken off the commit reward when the goal was not yet due in the oracle's
    # fill order (`seal.FillOrder`: it is the only way in to deeper open goals). 0 = paper.
    fill_order_penalty: float = 0.0
    # Block sides of the far view (`farview`): () = the paper's observation, the window only.
    far_scales: tuple[int, ...] = ()
    # Committed agents also set the wall bit of the window (they are obstacles for good):
    # without it a wall of committed agents looks like a crowd of agents standing still.
    # False = the paper's observation.
    committed_as_wall: bool = False
    # With the far view: per block, how much deeper its open goals lie than the agent's cell
    # (`farview.depth_view`). False = off (the far view's densities only).
    far_depth: bool = False
    # Staged goals: an open goal shows in the views (window, counts, far view) only once its
    # turn in the fill order has come (`seal.FillOrder`), like a blueprint handed out layer
    # by layer. It stays a goal: an agent may still commit on a hidden one. False = paper.
    staged_goals: bool = False
    # With staged goals and the far view: per block, the density of the open goals not yet
    # due (`farview.pending_view`), so that an agent with nothing due near it still sees where
    # the rest of the pattern lies. False = staged goals hide them from every view.
    far_pending: bool = False
    # The route view (`route`): per move, whether it brings the agent closer along free cells
    # to an open goal in view, and how far that is. False = off.
    route_view: bool = False

    def __post_init__(self) -> None:
        check_scales(self.far_scales)
        if self.far_depth and not self.far_scales:
            raise ValueError("far_depth needs far_scales (it reads the far view's blocks)")
        if self.far_pending and not (self.far_scales and self.staged_goals):
            raise ValueError("far_pending needs far_scales and staged_goals (it shows the "
                             "far view the goals staging hides)")
        if self.k < 0 or self.n_teams < 1 or self.max_steps < 1:
            raise ValueError(f"need k >= 0, n_teams >= 1, max_steps >= 1: {self}")
        if self.shallow_commit_penalty < 0 or self.fill_order_penalty < 0:
            raise ValueError(f"commit penalties must be >= 0: {self}")
        if self.commit_on not in COMMIT_RULES:
            raise ValueError(f"commit_on must be one of {COMMIT_RULES}, got {self.commit_on!r}")
