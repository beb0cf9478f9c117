"""Simulator throughput: env-steps/s of `make_vec` stepping against the raw `mujoco.batch` ceiling.

Both run in the same process on the same compiled model, interleaved step by step (env step, raw step, env
step, ...) so that a noisy neighbour hits both alike; the reported ratio is the median of the per-round ratios
of summed times. The env
replays a fixed random-action sequence from a fixed state; the raw ceiling steps a second ``mujoco.batch``
with the same substeps from exactly the states and controls the env's engine saw (written untimed before each
call; only ``Batch.step`` is timed, with the same persistent batch and end-of-step stage as the backend). So
both do the same physics, and the env figure adds action mapping, observations, rewards, success/failure and
auto-resets.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch


@dataclass
class SimBenchResult:
    """One task x num_envs measurement."""

    task: str
    num_envs: int
    steps: int
    rounds: int
    env_steps_per_s: float
    raw_steps_per_s: float
    ratio: float
    threads: int

    def as_dict(self) -> dict:
        """JSON-friendly view."""
        return asdict(self)


def bench_sim(task: str, num_envs: int, steps: int = 60, rounds: int = 5, seed: int = 0, **config) -> SimBenchResult:
    """Measure one task at one batch size (see the module docstring)."""
    import mujoco.batch

    from dexteach.tasks import make_vec

    env = make_vec(task, num_envs, seed=seed, **config)
    env.reset()
    g = torch.Generator().manual_seed(seed)
    acts = torch.rand(steps, num_envs, env.action_dim, generator=g) * 2 - 1
    for a in acts[:10]:  # leave the start state so that rounds see a mix of resets and contacts
        env.step(a)
    start = env.get_state()
    # one untimed pass records the engine's input (state rows incl. controls) before every step
    inputs = []
    for a in acts:
        env.apply_actions(torch.as_tensor(a).clamp(-1, 1))
        inputs.append(env.backend.get_state())
        env.step(a)
    raw = mujoco.batch.Batch(env.model, num_envs, nthread=env.backend.nthread, persistent=True)
    raw.reset()
    views = {f: raw.bind(f) for f in inputs[0]}
    t_env, t_raw = [], []
    with torch.inference_mode():
        for _ in range(rounds):
            env.set_state(start)
            te_round = tr_round = 0.0
            for a, state in zip(acts, inputs, strict=True):  # interleaved step by step: both see the same load
                t0 = time.perf_counter()
                env.step(a)
                te_round += time.perf_counter() - t0
                for f, v in views.items():
                    v[...] = state[f]
                t0 = time.perf_counter()
                raw.step(None, env.substeps, int(mujoco.mjtStage.mjSTAGE_VEL))
                tr_round += time.perf_counter() - t0
            t_env.append(te_round)
            t_raw.append(tr_round)
    te, tr = np.asarray(t_env), np.asarray(t_raw)
    n = steps * num_envs
    return SimBenchResult(task, num_envs, steps, rounds, float(n / np.median(te)), float(n / np.median(tr)),
                          float(np.median(tr / te)), env.backend.nthread)
