"""mujoco.batch modes on our scene: non-persistent vs persistent, with and without end-of-step mjSTAGE_VEL.

    python bench/bench_batch_modes.py --task grasp_and_place --num-envs 256

The backend uses persistent + mjSTAGE_VEL (positions/velocities current after each step); this measures what
that costs against the plain non-persistent step, alternating the modes round by round.
"""

import argparse
import json
import time

import mujoco
import mujoco.batch
import numpy as np
import torch

from dexteach.tasks import make_vec

MODES = {"plain": (False, 0), "persistent": (True, 0), "persistent+VEL": (True, int(mujoco.mjtStage.mjSTAGE_VEL)),
         "plain+VEL": (False, int(mujoco.mjtStage.mjSTAGE_VEL))}


def env_ab(task: str, num_envs: int, steps: int, rounds: int) -> None:
    """`make_vec` stepping with ``current_sensors`` True (persistent + VEL, the default) and False (plain)."""
    envs = {mode: make_vec(task, num_envs, seed=0, current_sensors=mode == "persistent+VEL")
            for mode in ("persistent+VEL", "plain")}
    g = torch.Generator().manual_seed(0)
    acts = [torch.rand(num_envs, 52, generator=g) * 2 - 1 for _ in range(steps)]
    total = dict.fromkeys(envs, 0.0)
    for _ in range(rounds):
        for mode, env in envs.items():
            env.reset()
            for a in acts:
                t0 = time.perf_counter()
                env.step(a)
                total[mode] += time.perf_counter() - t0
    for mode, t in total.items():
        print(json.dumps({"env_mode": mode, "task": task, "num_envs": num_envs,
                          "env_steps_per_s": rounds * steps * num_envs / t}))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="grasp_and_place")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--env-ab", action="store_true", help="compare the two modes inside make_vec instead")
    a = p.parse_args()
    torch.set_num_threads(1)
    if a.env_ab:
        env_ab(a.task, a.num_envs, a.steps, a.rounds)
        return
    env = make_vec(a.task, a.num_envs)
    env.reset()
    g = torch.Generator().manual_seed(0)
    inputs = []
    for _ in range(a.steps):  # record the engine inputs of a random-action rollout
        act = torch.rand(a.num_envs, 52, generator=g) * 2 - 1
        env.apply_actions(act)
        inputs.append(env.backend.get_state())
        env.step(act)
    batches = {k: mujoco.batch.Batch(env.model, a.num_envs, nthread=env.backend.nthread, persistent=pers)
               for k, (pers, _) in MODES.items()}
    times = {k: [] for k in MODES}
    for _ in range(a.rounds):
        for k, b in batches.items():
            views = {f: b.bind(f) for f in inputs[0]}
            total = 0.0
            for state in inputs:
                for f, v in views.items():
                    v[...] = state[f]
                t0 = time.perf_counter()
                b.step(None, env.substeps, MODES[k][1])
                total += time.perf_counter() - t0
            times[k].append(total)
    base = np.median(times["plain"])
    for k, t in times.items():
        print(json.dumps({"mode": k, "task": a.task, "num_envs": a.num_envs,
                          "env_steps_per_s": a.steps * a.num_envs / float(np.median(t)),
                          "relative_to_plain": float(base / np.median(t))}))


if __name__ == "__main__":
    main()
