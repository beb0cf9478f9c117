"""A run dir read back: its config and run.json, its policy from the checkpoint, and how well that policy does.

`Trainer` writes a run dir; this module reads its config and policy back for ``eval``, ``resume``, ``demos
synth --expert`` and the console (file names and JSON reads: `dexteach.rundir`). `load_run` checks config.json
(the resolved `TrainConfig`) and run.json (task, demo paths) and raises one line naming the file for anything
wrong. `load_policy` rebuilds the actor-critic for an env's dims from the run's checkpoint. `evaluate` rolls
a policy until N episodes finish. `normalised_return` is the score the trainer's metrics and ``eval`` both
report: (mean per-step reward of the episodes - lo) / (hi - lo), with (lo, hi) = ``env.reward_range``. Only
the VecEnv protocol is used; the command layer builds the env.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NotRequired, TypedDict

import numpy as np
import torch

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.config import TrainConfig, from_dict
from dexteach.rl.runio import CHECKPOINT, POLICIES, kept_policy, load_checkpoint, load_policy_weights
from dexteach.threads import available_cores
from dexteach.vec_env import VecEnv

Act = Callable[[torch.Tensor], torch.Tensor]  # observations (N, obs_dim) -> actions (N, action_dim) in [-1, 1]


class RunInfo(TypedDict):
    """run.json: what the run was started with.

    The task, the demo files (absolute paths, or None) and the resolved task config its env started with
    (`dataclasses.asdict` of the env's config; absent for the toy env and for runs from before 2026-12-23).
    """

    task: str
    demos: str | None
    replay_demos: str | None
    task_config: NotRequired[dict[str, Any]]


def load_run(run_dir: Path) -> tuple[TrainConfig, RunInfo]:
    """The run's TrainConfig and run.json, each checked: one line naming the file for anything wrong."""
    cfg_path, run_path = run_dir / rundir.CONFIG, run_dir / rundir.RUN
    if not cfg_path.is_file() or not run_path.is_file():
        raise DexteachError(f"{run_dir} is not a run dir ({rundir.CONFIG} / {rundir.RUN} missing)")
    data = rundir.read_json(cfg_path)
    cur = data.get("curriculum")
    if isinstance(cur, dict) and "switch_on" not in cur:  # written before the field (2026-12-24): eq 14 on r_bar
        cur["switch_on"] = "return"
    try:  # from_dict validates every value against its field's type and bounds (rl.config.validate)
        cfg = from_dict(TrainConfig, data)
    except (DexteachError, TypeError, ValueError, KeyError) as exc:
        raise DexteachError(f"{cfg_path}: {exc}") from None
    run = rundir.read_json(run_path)
    if not isinstance(run.get("task"), str) or run["task"] != cfg.task:
        raise DexteachError(f"{run_path}: task {run.get('task')!r} does not match config.json's {cfg.task!r}")
    for key in ("demos", "replay_demos"):
        if not isinstance(run.get(key), str | None):
            raise DexteachError(f"{run_path}: {key} must be a path or null, got {json.dumps(run[key])[:60]}")
    if not isinstance(run.get("task_config", {}), dict):
        raise DexteachError(f"{run_path}: task_config must be a table of task settings, got "
                            f"{json.dumps(run['task_config'])[:60]}")
    return cfg, run  # type: ignore[return-value]  # checked above: the keys RunInfo names


def checkpoint_of(run_dir: Path) -> Path:
    """The run's checkpoint file; one line when the run has none (yet)."""
    path = run_dir / CHECKPOINT
    if not path.is_file():
        raise DexteachError(f"no checkpoint in {run_dir}")
    return path


def kept_iterations(run_dir: Path) -> list[int]:
    """The iterations whose policy `LogConfig.keep_every` kept in the run dir, in order."""
    return sorted(int(m[1]) for p in (Path(run_dir) / POLICIES).glob("iteration_*.pt")
                  if (m := re.fullmatch(r"iteration_(\d+)\.pt", p.name)))


def kept_policy_of(run_dir: Path, iteration: int) -> Path:
    """The policy file `LogConfig.keep_every` kept at `iteration`; one line listing the kept ones when absent."""
    path = kept_policy(run_dir, iteration)
    if path.is_file():
        return path
    kept = kept_iterations(run_dir)
    have = (f"kept: {', '.join(map(str, kept[:8]))}{' ...' if len(kept) > 8 else ''}" if kept
            else "it keeps none (train with --cfg log.keep_every=N)")
    raise DexteachError(f"{run_dir} kept no policy at iteration {iteration}; {have}")


def load_policy(run_dir: Path, cfg: TrainConfig, obs_dim: int, action_dim: int,
                device: str | torch.device = "cpu", iteration: int | None = None
                ) -> tuple[ActorCritic, dict[str, Any]]:
    """The run's actor-critic for an env of these dims, weights from its checkpoint; and the checkpoint.

    ``cfg`` is the run's (`load_run`): it gives the network sizes. ``iteration``: the policy kept at that
    iteration (`LogConfig.keep_every`) instead of the checkpoint's. Weights that do not fit (another task or net
    size) raise one line naming the file.
    """
    path = checkpoint_of(run_dir) if iteration is None else kept_policy_of(run_dir, iteration)
    state = load_checkpoint(path)
    policy = ActorCritic(obs_dim, action_dim, cfg.policy, cfg.ppo.squared_std).to(device)
    load_policy_weights(policy, state["ppo"]["policy"], path)
    return policy, state


EVAL_SEED_OFFSET = 10_000
"""Evaluations (``eval``, ``bc``) seed their env and sampled draws with the run's seed plus this: episodes that
no training seed produced."""

SMALL_ACTOR = 1_000_000
"""Actors with fewer parameters run on one torch thread by default (BENCHMARKS.md "Shared cores")."""


def thread_counts(cfg: TrainConfig, policy: ActorCritic) -> tuple[int, int]:
    """(torch threads of the update, torch threads of rollout inference) for the run's config.

    ``0`` in the config means auto: 1 for actors under `SMALL_ACTOR` parameters, else every core this process
    may use (rollouts: ``torch_threads``). ``eval`` uses the rollout count too, so that a checkpoint evaluates to
    the same numbers whatever the machine's cores or ``OMP_NUM_THREADS`` (the thread count changes how a matmul
    rounds, and a rollout amplifies that).
    """
    actor_params = sum(p.numel() for n, p in policy.named_parameters() if not n.startswith("critic"))
    small = actor_params < SMALL_ACTOR
    update = cfg.torch_threads or (1 if small else available_cores())
    return update, cfg.rollout_threads or (1 if small else update)


def actor(policy: ActorCritic, deterministic: bool = True) -> Act:
    """The policy as an env's action function: its mean (or, not deterministic, a sample), clamped to [-1, 1]."""

    def act(obs: torch.Tensor) -> torch.Tensor:
        return (policy.mean(obs) if deterministic else policy.act(obs)[0]).clamp(-1, 1)

    return act


def normalised_return(returns: Sequence[float], lengths: Sequence[float],
                      reward_range: tuple[float, float]) -> float | None:
    """(mean over episodes of return / length - lo) / (hi - lo); None without episodes or with hi <= lo.

    A length below 1 counts as 1. E.g. returns (3, 1), lengths (3, 2), range (0, 2): per-step rewards 1 and
    0.5, mean 0.75, normalised 0.375.
    """
    lo, hi = (float(x) for x in reward_range)
    if not len(returns) or not hi > lo:
        return None
    per_step = np.asarray(returns) / np.maximum(np.asarray(lengths), 1.0)
    return float((per_step.mean() - lo) / (hi - lo))


@dataclass
class Evaluation:
    """What `evaluate` saw: per finished episode its return, length and success, and their summaries.

    Two successes per episode: ``successes`` (``info["success"]`` at its last step, what the training metrics
    count) and ``successes_any`` (at any of its steps: the reference's latched ``successes`` buffer, which Bi-DexHands
    sets once the criterion holds and clears only at a reset, and how a recorded demo's ``succeeded`` is judged).
    """

    returns: list[float]
    lengths: list[float]
    successes: list[float]
    normalised_return: float | None
    successes_any: list[float] = field(default_factory=list)

    @property
    def episodes(self) -> int:
        """Episodes evaluated."""
        return len(self.returns)

    @property
    def mean_return(self) -> float:
        """Mean episode return (0 without episodes)."""
        return sum(self.returns) / max(len(self.returns), 1)

    @property
    def success_rate(self) -> float:
        """Share of episodes whose last step had ``info["success"]`` (0 without episodes)."""
        return sum(self.successes) / max(len(self.successes), 1)

    @property
    def success_any_rate(self) -> float:
        """Share of episodes with ``info["success"]`` at some step (the reference's latched success; 0 without)."""
        return sum(self.successes_any) / max(len(self.successes_any), 1)


def evaluate(env: VecEnv, act: Act, episodes: int) -> Evaluation:
    """Roll `act` in `env` from a reset until `episodes` episodes finish (at most 100 episode lengths).

    Each env gives a fixed number of its first episodes (``episodes`` split over the envs, the first ones one
    more), so episodes that end early do not crowd out long ones: taking the first N episodes to finish would
    favour envs that fail (or succeed) fast. Episodes are listed env by env, in the order each env ran them.
    """
    n = env.num_envs
    quota = torch.full((n,), episodes // n, dtype=torch.long, device=env.device)
    quota[: episodes % n] += 1
    taken = torch.zeros(n, dtype=torch.long, device=env.device)
    per_env: list[list[tuple[float, float, float, float]]] = [[] for _ in range(n)]
    ep_ret = torch.zeros(n, device=env.device)
    ep_len = torch.zeros(n, device=env.device)
    ever = torch.zeros(n, dtype=torch.bool, device=env.device)
    obs = env.reset()
    with torch.inference_mode():
        for _ in range(100 * env.max_episode_steps):
            obs, rew, term, trunc, info = env.step(act(obs))
            ep_ret, ep_len, done = ep_ret + rew, ep_len + 1, term | trunc
            ever = ever | info["success"].bool()
            if bool(done.any()):
                keep = done & (taken < quota)
                for i, ret, length, ok, any_ok in zip(keep.nonzero().flatten().tolist(), ep_ret[keep].tolist(),
                                                      ep_len[keep].tolist(), info["success"][keep].float().tolist(),
                                                      ever[keep].float().tolist(), strict=True):
                    per_env[i].append((ret, length, ok, any_ok))
                taken += keep.long()
                ep_ret, ep_len = ep_ret.masked_fill(done, 0.0), ep_len.masked_fill(done, 0.0)
                ever = ever & ~done
                if bool((taken >= quota).all()):
                    break
    rows = [row for env_rows in per_env for row in env_rows]
    rets, lens, succ, succ_any = ([r[k] for r in rows] for k in range(4))
    return Evaluation(rets, lens, succ, normalised_return(rets, lens, env.reward_range), succ_any)
