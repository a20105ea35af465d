"""The evaluation's fixed suite of cases: the regular draws, the hard starts, the paper's experiments, the held-out set.

Every tool that runs a suite (policies.evaluate, robustness, select, ship, pareto, compute_study) takes its
cases from here (`suite_of`); the seeds are fixed, so the same name is the same cases on every machine.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from firmware_py.config import Config
from sim_harness.envs.tasks import sample_task

SUITE_SEED = 2022
HELD_OUT_SEED = 4711  # the held-out set's draws: never used to tune, select or ship anything (docs/training.md)
TARGET_DISTANCE_M = 7.0
EPISODE_MAX_S = 80.0  # a hard start (2 m off, heading backwards) then 7 m of path: ~45 s with LOS
@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    kind: str  # line | sine | circle
    path: str
    start: tuple[float, float, float]
    target_distance_m: float = TARGET_DISTANCE_M
    group: str = "regular"  # regular | hard | paper | issue

    @property
    def options(self) -> dict:
        return {"path": self.path, "start": self.start, "target_distance_m": self.target_distance_m}


PAPER_EXPERIMENTS = (
    Case("paper_line", "line", "line:y=0", (0.0, -0.9, 0.0), group="paper"),
    Case("paper_circle", "circle", "circle:r=2", (-0.25, 2.0, math.pi), group="paper"),
)
ISSUE_CASES = (  # issue 28's unseen starts that went wrong: only in the held-out set
    Case("issue_circle_centre", "circle", "circle:r=1.8", (0.0, 0.0, 0.0), 8.0, group="issue"),
    Case("issue_line_below", "line", "line:y=-1.6", (0.0, 0.0, 0.4), group="issue"),
    Case("issue_line_above", "line", "line:y=1.4", (0.0, 0.0, 0.0), group="issue"),
)
HARD_STARTS = (  # (name, |offset| range m, heading off the tangent, rad: + turns away from the path)
    ("far_away", (1.5, 2.0), (math.pi / 3, math.pi / 2)),
    ("backwards", (0.0, 0.3), (math.pi, math.pi)),
    ("far_backwards", (1.5, 2.0), (math.pi, math.pi)),
)


def hard_case(rng: np.random.Generator, cfg: Config, kind: str, name: str, offset_m, away_rad) -> Case:
    """A start beside a `kind` path's point near x = 0, |offset| in offset_m on a random side, heading
    away_rad off the tangent, turned away from the path."""
    side = float(rng.choice([-1.0, 1.0]))
    offset = side * float(rng.uniform(*offset_m))
    away = float(rng.uniform(*away_rad))
    sim = dataclasses.replace(cfg.sim, start="around_path", start_offset_m=[offset, offset],
                              start_heading_rad=[side * away, side * away])  # left of the path: away = turn left
    task = sample_task(rng, sim, (kind,))
    return Case(f"{kind}_{name}", kind, task.path_spec, tuple(round(v, 4) for v in task.start), group="hard")


def make_suite(cfg: Config, per_kind: int = 6, seed: int = SUITE_SEED, hard_starts=HARD_STARTS) -> list[Case]:
    """`per_kind` lines, sines and circles from the paper's starts, the hard starts, the paper's experiments."""
    rng = np.random.default_rng(seed)
    paper_starts = dataclasses.replace(cfg.sim, start="paper")
    cases, count = [], {"line": 0, "sine": 0, "circle": 0}
    while min(count.values()) < per_kind:
        task = sample_task(rng, paper_starts)
        kind = task.path_spec.split(":")[0]
        if count[kind] >= per_kind:
            continue
        count[kind] += 1
        start = tuple(round(v, 4) for v in task.start)
        cases.append(Case(f"{kind}_{count[kind]}", kind, task.path_spec, start))
    cases.sort(key=lambda c: ("line", "sine", "circle").index(c.kind))
    cases += [hard_case(rng, cfg, kind, name, off, away) for kind in ("line", "sine", "circle")
              for name, off, away in hard_starts]
    return cases + list(PAPER_EXPERIMENTS)


def held_out_suite(cfg: Config) -> list[Case]:
    """The held-out set: the suite's recipe (6 regular cases of each kind, every hard start) drawn from
    HELD_OUT_SEED, named `ho_…`, and issue 28's three unseen starts; no paper experiments (they are fixed)."""
    drawn = [dataclasses.replace(c, name=f"ho_{c.name}") for c in make_suite(cfg, 6, HELD_OUT_SEED)
             if c.group != "paper"]
    return drawn + list(ISSUE_CASES)


SUITES = ("full", "short", "tiny", "heldout")


def suite_of(name: str, cfg: Config) -> list[Case]:
    """full (the one everything is selected on): 6 of each kind, every hard start, the paper's experiments;
    short: 1 of each, the hardest start of each kind (2 m off, backwards), the experiments; heldout: the
    held-out set (never selected on)."""
    if name == "tiny":  # 1 of each kind and the experiments (tests of the tools that run suites)
        return make_suite(cfg, 1, hard_starts=())
    if name == "heldout":
        return held_out_suite(cfg)
    return make_suite(cfg, 6, hard_starts=HARD_STARTS) if name == "full" else make_suite(cfg, 1, hard_starts=HARD_STARTS[2:])


def eval_config(cfg: Config) -> Config:
    """The harness config with room for the suite's longer runs (the target ends them, ~26 s)."""
    return cfg.replace(sim=dataclasses.replace(cfg.sim, episode_max_s=EPISODE_MAX_S))
