"""Behaviour cloning on its own, measured: the engine of ``dexteach bc``.

Before a comparison of warm-start or IBC-RL with PPO means anything, the clone must do what its demos do. `clone`
runs exactly the BC phase the trainer runs (a `Trainer` built from the run's config: same seeding, actor, optimiser,
epochs, std option and subtask selection; nothing else of training happens), and `measure` rolls the clone's mean
and sampled policy (the one rollouts use) over the task's reset distribution. The command layer loads, rescores and
filters the demos as ``dexteach train`` does and prints the table.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.config import TrainConfig
from dexteach.rl.demos import DemoData
from dexteach.rl.run import actor, evaluate
from dexteach.rl.trainer import Trainer
from dexteach.vec_env import VecEnv


def clone(cfg: TrainConfig, env: VecEnv, demos: DemoData, subtask: int | None, epochs: int) -> tuple[ActorCritic,
                                                                                                       dict[str, Any]]:
    """The trainer's BC phase on ``demos`` (subtask None: every pair, as warm-start) for `epochs` epochs.

    Returns the cloned actor-critic and the BC statistics (loss before / after, steps, std_after).
    """
    cfg = copy.deepcopy(cfg)
    cfg.bc.epochs = epochs
    cfg.log.progress = False
    trainer = Trainer(cfg, env, demos=demos)
    stats = trainer.run_bc(subtask, epochs, reason="dexteach bc") or {}
    return trainer.policy, {**stats, "pairs": int(len(demos.arrays(subtask)[0]))}


@dataclass
class Score:
    """Success rate (at the episode's end, and at any step), mean return and normalised return of one policy."""

    policy: str
    episodes: int
    success_rate: float
    mean_return: float
    normalised_return: float | None
    success_any_rate: float


def measure(env: VecEnv, policy: ActorCritic, episodes: int) -> list[Score]:
    """The mean policy and the sampled policy of `policy`, each over `episodes` episodes from a reset."""
    out = []
    for name, deterministic in (("mean", True), ("sampled", False)):
        ev = evaluate(env, actor(policy, deterministic), episodes)
        out.append(Score(name, ev.episodes, ev.success_rate, ev.mean_return, ev.normalised_return, ev.success_any_rate))
    return out
