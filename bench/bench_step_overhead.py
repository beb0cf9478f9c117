"""The env's own work per step: `env.step` with the physics call replaced by a no-op, per task.

    python bench/bench_step_overhead.py --num-envs 64
    python bench/bench_step_overhead.py --num-envs 64 --gap-ms 0 6   # the same work after a 6 ms idle spin

Random actions; 30 real steps first (so that the state is not the start state), then single steps timed with the
engine's ``step`` stubbed out. Prints the 10th percentile and the median in microseconds per task: the part of
`bench_sim.py`'s env time that is not physics, without the load's weight on the physics (see BENCHMARKS.md).
With ``--gap-ms G``, the stub busy-waits G ms in Python instead of returning at once (no physics, no memory
traffic) and the env work is the step's time minus the stub's: whether the same code costs more when it runs
after a pause, as it does after the real physics.
"""

import argparse
import time

import numpy as np
import torch

from dexteach.tasks import TASKS, make_vec


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="*", default=list(TASKS))
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=800)
    p.add_argument("--gap-ms", nargs="*", type=float, default=[0.0], help="busy-wait this long in the stub")
    args = p.parse_args()
    torch.set_num_threads(1)
    n = args.num_envs
    for task in args.tasks:
        env = make_vec(task, n, seed=0)
        env.reset()
        acts = torch.rand(100, n, env.action_dim, generator=torch.Generator().manual_seed(0)) * 2 - 1
        for a in acts[:30]:
            env.step(a)
        for gap in args.gap_ms:
            stub = []

            def spin(nstep: int, gap: float = gap / 1e3, stub: list = stub) -> None:
                t0 = time.perf_counter()
                while time.perf_counter() - t0 < gap:
                    pass
                stub.append(time.perf_counter() - t0)

            env.backend.step = spin  # the physics call only: everything else runs as in a real step
            times = []
            with torch.inference_mode():
                for i in range(args.steps):
                    t0 = time.perf_counter()
                    env.step(acts[i % len(acts)])
                    times.append(time.perf_counter() - t0)
            us = (np.asarray(times) - np.asarray(stub)) * 1e6
            label = f" after a {gap:g} ms gap" if gap else ""
            print(f"{task}{label}: p10 {np.percentile(us, 10):.0f} us, median {np.median(us):.0f} us")

if __name__ == "__main__":
    main()
