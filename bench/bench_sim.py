"""Simulator throughput for every task at several batch sizes: env-steps/s vs the raw mujoco.batch ceiling.

    python bench/bench_sim.py --num-envs 64 512 --out bench/results/sim.json

Prints one JSON line per (task, num_envs) and a Markdown table; see dexteach/bench_sim.py for the method.
"""

import argparse
import json
import platform
import time
from pathlib import Path

import torch

from dexteach.bench_sim import bench_sim
from dexteach.tasks import TASKS


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="*", default=list(TASKS))
    p.add_argument("--num-envs", nargs="*", type=int, default=[64, 512])
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    rows = []
    for task in args.tasks:
        for n in args.num_envs:
            r = bench_sim(task, n, steps=args.steps, rounds=args.rounds).as_dict()
            r.update(date=time.strftime("%Y-%m-%d"), machine=platform.processor() or platform.machine())
            print(json.dumps(r), flush=True)
            rows.append(r)
    print("\n| task | envs | env steps/s | raw ceiling steps/s | ratio |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['num_envs']} | {r['env_steps_per_s']:,.0f} | {r['raw_steps_per_s']:,.0f} | "
              f"{r['ratio']:.3f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
