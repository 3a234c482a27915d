"""`mapf reproduce`: the budgets, and the grid of runs that stands for the paper's Figs. 4–10."""

from __future__ import annotations

from dataclasses import dataclass

ABLATIONS = ("central_replay", "mean_target", "common_init")  # mapf-dqn's parts, one off each
METHODS = ("mapf-dqn", "centralised", "maddpg")  # the paper's three (Figs. 4 and 9)
SHAPES_FIG10 = ("o", "house", "dolphin", "mandala")
PAPER_X150 = {"mapf-dqn": 0.94, "centralised": 0.87, "maddpg": 0.73}  # Fig. 9, the text


@dataclass(frozen=True)
class Budget:
    """How much compute the grid gets: per-run minutes, seeds, episodes, runs side by side."""

    name: str
    preset: str
    minutes: float  # training minutes of each run
    main_k: int  # the view depth of the ablations, the zero-shot x (Fig. 9) and shapes (Fig. 10)
    ks: tuple[int, ...]  # Fig. 4's view depths
    teams: tuple[int, ...]  # Figs. 5–8's team counts
    team_ks: tuple[int, ...]  # ... at these view depths (Figs. 5–7 at the first, 8 at the last)
    seeds: tuple[int, ...]
    held_out_episodes: int  # random patterns at the training size, per run
    zero_shot_episodes: int  # x at 150×150 with 550 agents, per run and per baseline
    zero_shot_size: int
    zero_shot_agents: int  # bodies on the zero-shot x (the paper's 550 at 150×150)
    threads: int  # torch threads per run (0 = torch's default)
    parallel: int  # runs side by side
    device: str
    overrides: tuple[str, ...] = ()  # --set KEY=VALUE for every run (schedules that fit `minutes`)


BUDGETS: dict[str, Budget] = {
    # 2 CPU cores, ≤ 2 hours: 29 runs of 5 minutes, two side by side with a thread each. ε and
    # the learning rate decay within the run (the preset's own schedules span 15 minutes).
    "small": Budget(
        name="small", preset="small", minutes=5.0, main_k=5, ks=(1, 2, 3, 4, 5, 6),
        teams=(1, 2, 3, 4, 5), team_ks=(4, 6), seeds=(0,), held_out_episodes=20,
        zero_shot_episodes=3, zero_shot_size=150, zero_shot_agents=550,
        threads=1, parallel=2, device="cpu",
        overrides=("eps_decay_episodes=100", "lr_decay_updates=20000"),
    ),
    # The paper's settings (its preset: 150×150 training, 700 slots, k = 4), three seeds; a GPU.
    "paper": Budget(
        name="paper", preset="paper", minutes=120.0, main_k=4, ks=(1, 2, 3, 4, 5, 6),
        teams=(1, 2, 3, 4, 5), team_ks=(4, 6), seeds=(0, 1, 2), held_out_episodes=10,
        zero_shot_episodes=3, zero_shot_size=150, zero_shot_agents=550,
        threads=0, parallel=1, device="cuda",
    ),
    # Seconds per run on the tiny preset: the test suite's check that the whole grid runs.
    "smoke": Budget(
        name="smoke", preset="tiny", minutes=0.05, main_k=2, ks=(1, 2), teams=(1, 2),
        team_ks=(2,), seeds=(0,), held_out_episodes=2, zero_shot_episodes=1,
        zero_shot_size=24, zero_shot_agents=60, threads=1, parallel=2, device="cpu",
    ),
}


def get_budget(name: str) -> Budget:
    """A budget by name, with a clear error listing the choices."""
    if name not in BUDGETS:
        raise ValueError(f"unknown budget {name!r}; choose one of {sorted(BUDGETS)}")
    return BUDGETS[name]


@dataclass(frozen=True)
class Job:
    """One training run of the grid and what is evaluated on it."""

    method: str
    k: int
    teams: int = 1
    ablation: str | None = None  # one of ABLATIONS switched off
    seed: int = 0

    @property
    def name(self) -> str:
        off = f"-no-{self.ablation.replace('_', '-')}" if self.ablation else ""
        return f"{self.method}{off}-k{self.k}-t{self.teams}-s{self.seed}"

    def is_main(self, budget: Budget) -> bool:
        """At the main view depth, one team: evaluated zero-shot on x at 150×150 too."""
        return self.k == budget.main_k and self.teams == 1

    def shows_shapes(self, budget: Budget) -> bool:
        """The run whose shapes Fig. 10 shows: MAPF-DQN itself at the main depth, first seed."""
        return (self.is_main(budget) and self.method == "mapf-dqn" and self.ablation is None
                and self.seed == budget.seeds[0])

    def train_args(self, budget: Budget) -> list[str]:
        """`mapf train` arguments (after the command) for this run, without --out."""
        args = ["--local", "--preset", budget.preset, "--minutes", str(budget.minutes),
                "--seed", str(self.seed), "--method", self.method, "--no-eval",
                "--device", budget.device, "--set", f"k={self.k}", "--set", f"teams={self.teams}",
                "--set", f"eval_episodes={budget.held_out_episodes}"]
        if budget.threads:
            args += ["--threads", str(budget.threads)]
        if self.ablation:
            args += ["--set", f"{self.ablation}=false"]
        for item in budget.overrides:
            args += ["--set", item]
        return args


def plan(budget: Budget) -> list[Job]:
    """Every run the budget's grid needs, each once: methods × k (Fig. 4; the centralised
    lead net needs k ≥ 2), MAPF-DQN × teams × team_ks (Figs. 5–8), and at the main depth
    each ablation and the fully independent learners (the ablation table)."""
    jobs: list[Job] = []
    for seed in budget.seeds:
        for method in METHODS:
            jobs += [Job(method, k, seed=seed) for k in budget.ks
                     if not (method == "centralised" and k < 2)]
        jobs += [Job("mapf-dqn", k, teams=t, seed=seed)
                 for k in budget.team_ks for t in budget.teams]
        jobs += [Job("mapf-dqn", budget.main_k, ablation=a, seed=seed) for a in ABLATIONS]
        jobs.append(Job("independent", budget.main_k, seed=seed))
    unique = list(dict.fromkeys(jobs))  # Fig. 4's k = 4, 6 runs are the teams = 1 points
    # The main runs first: a result page with Fig. 9 is worth having early.
    return sorted(unique, key=lambda j: (not j.is_main(budget), j.seed))
