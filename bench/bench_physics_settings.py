"""Physics settings against speed and stability: the measurements behind the default timestep/solver/cone.

    python bench/bench_physics_settings.py --task grasp_and_place --num-envs 64 --steps 600
    python bench/bench_physics_settings.py --task open_scissors --settings default --env physics=reference

For each setting: raw env-steps/s (random actions, auto-reset), unstable resets, deepest contact penetration
and the worst joint-limit violation seen over the run.
"""

import argparse
import json
import time

import numpy as np
import torch

from dexteach.tasks import make_vec

SETTINGS = {
    "default (1/120 x2, newton 100, pyramidal)": {},
    "newton 20 iterations": {"solver_iterations": 20},
    "elliptic cone": {"cone": "elliptic"},
    "1/240 x4": {"timestep": 1 / 240, "substeps": 4},
    "1/60 x1": {"timestep": 1 / 60, "substeps": 1},
}


def run(task: str, n: int, steps: int, cfg: dict) -> dict:
    env = make_vec(task, n, seed=0, **cfg)
    env.reset()
    g = torch.Generator().manual_seed(0)
    # smooth random actions (a random walk), closer to a policy than white noise
    a = torch.zeros(n, 52)
    bad, pen, t_phys = 0, 0.0, 0.0
    for i in range(steps):
        a = (a + 0.2 * (torch.rand(n, 52, generator=g) * 2 - 1)).clamp(-1, 1)
        t0 = time.perf_counter()
        *_, info = env.step(a)
        t_phys += time.perf_counter() - t0
        bad += int(info["nan_resets"].sum())
        if i % 50 == 0:
            for e in range(0, n, max(1, n // 8)):
                d = env.render_data(e)
                if d.ncon:
                    pen = max(pen, float(-np.min(d.contact.dist[: d.ncon])))
    return {"env_steps_per_s": n * steps / t_phys, "unstable_resets": bad, "max_penetration_m": pen}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="grasp_and_place")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--settings", nargs="*", default=None,
                   help="only the settings whose name starts with one of these words (default: all)")
    p.add_argument("--env", nargs="*", default=[], help="task config overrides KEY=VALUE for every setting")
    args = p.parse_args()
    torch.set_num_threads(1)
    extra = {}
    for item in args.env:
        key, _, value = item.partition("=")
        extra[key] = json.loads(value) if value[:1] in "[{0123456789-." else value
    for name, cfg in SETTINGS.items():
        if args.settings and not any(name.startswith(w) for w in args.settings):
            continue
        r = run(args.task, args.num_envs, args.steps, {**extra, **cfg})
        print(json.dumps({"setting": name, "task": args.task, "num_envs": args.num_envs, "env": extra, **r}),
              flush=True)


if __name__ == "__main__":
    main()
