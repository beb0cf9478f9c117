"""What the BC term in PPO's loss (`bc.aux_weight`) costs per training iteration.

Two warm-start trainers on the same task, demos, preset and seed, one with the term (weight 10, decay 0.999) and
one without (Algorithm 1 as printed), are stepped in turn, so that a noisy neighbour slows both alike. Each
iteration is timed whole (rollout + PPO update + the term's extra BC minibatch per PPO minibatch); the figure
is the median of the per-pair ratios (with the term / without).

    dexteach demos synth --task close_door --count 6 --seed 0 --out /tmp/door.hdf5
    python bench/bench_aux.py --task close_door --demos /tmp/door.hdf5 --iterations 20
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from dexteach.commands.train import load_run_demos
from dexteach.envs.vec import make_env
from dexteach.rl import PRESETS, Trainer


def _trainer(task: str, demos: str, preset: str, seed: int, aux_weight: float) -> Trainer:
    cfg = PRESETS[preset]()
    cfg.task, cfg.method, cfg.seed = task, "warm-start", seed
    cfg.log.progress = cfg.log.tensorboard = False
    cfg.bc.aux_weight, cfg.bc.aux_decay = aux_weight, 0.999
    data, _ = load_run_demos(demos, cfg, "--demos")
    return Trainer(cfg, make_env(task, cfg.num_envs, seed=seed), demos=data)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="close_door")
    p.add_argument("--demos", required=True, help="a demo file of the task (dexteach demos synth)")
    p.add_argument("--preset", default="small", choices=sorted(PRESETS))
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    with_term, without = (_trainer(a.task, a.demos, a.preset, a.seed, w) for w in (10.0, 0.0))
    for tr in (with_term, without):
        tr.iterate()  # warm-up (the warm start's BC phase comes before it)
    t_with, t_without = [], []
    for _ in range(a.iterations):
        for tr, times in ((with_term, t_with), (without, t_without)):
            t0 = time.perf_counter()
            tr.iterate()
            times.append(time.perf_counter() - t0)
    ratios = [w / o for w, o in zip(t_with, t_without, strict=True)]
    print(json.dumps({"task": a.task, "preset": a.preset, "iterations": a.iterations,
                      "s_per_iter_with_term": float(np.median(t_with)),
                      "s_per_iter_without": float(np.median(t_without)),
                      "ratio_median": float(np.median(ratios)),
                      "ratio_min_max": [float(min(ratios)), float(max(ratios))]}))


if __name__ == "__main__":
    main()
