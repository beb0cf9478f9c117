"""Wall time of a 4-trial grid through `dexteach experiment run` with 1 and 2 trials in parallel, against the
same `dexteach train` commands started by hand (subprocesses, the same number at a time).

    python bench/bench_experiment.py                       # open_scissors ppo, 4 seeds, 200 its, 64 envs
    python bench/bench_experiment.py --task toy --iterations 5 --num-envs 8   # a quick check that it runs

Prints a markdown table: parallel, runner wall s, by-hand wall s, overhead (runner / by hand - 1), and the
speed-up of 2 parallel trials over 1. The runner's overhead includes starting Ray.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPEC = """
tasks = ["{task}"]
methods = ["ppo"]
seeds = 4
preset = "small"
iterations = {iterations}
num_envs = {num_envs}
[resources]
num_cpus = 1
max_retries = 0
"""


def by_hand(commands: list[list[str]], parallel: int) -> float:
    """Run the commands `parallel` at a time; wall seconds."""
    t0, queue, running = time.perf_counter(), list(commands), []
    while queue or running:
        while queue and len(running) < parallel:
            running.append(subprocess.Popen([sys.executable, "-m", "dexteach.cli", *queue.pop(0)],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for p in list(running):
            if p.poll() is not None:
                if p.returncode != 0:
                    raise SystemExit(f"by-hand run failed (exit {p.returncode})")
                running.remove(p)
        time.sleep(0.05)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="open_scissors")
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--num-envs", type=int, default=64)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        spec = root / "bench.toml"
        spec.write_text(SPEC.format(task=args.task, iterations=args.iterations, num_envs=args.num_envs))
        for parallel in (1, 2):
            out = root / f"runner{parallel}"
            t0 = time.perf_counter()
            rc = subprocess.run([sys.executable, "-m", "dexteach.cli", "experiment", "run", str(spec), "--out",
                                 str(out), "--max-parallel", str(parallel)], stderr=subprocess.DEVNULL).returncode
            runner = time.perf_counter() - t0
            if rc != 0:
                raise SystemExit(f"experiment run failed (exit {rc})")
            # the same commands the runner ran (trial.json), into fresh dirs
            cmds = []
            for k in range(4):
                cmd = json.loads((out / args.task / "ppo" / f"seed{k}" / "trial.json").read_text())["command"][1:]
                cmd[cmd.index("--out") + 1] = str(root / f"hand{parallel}" / f"seed{k}")
                cmds.append(cmd)
            hand = by_hand(cmds, parallel)
            rows.append((parallel, runner, hand))
    print(f"task {args.task}, 4 trials x {args.iterations} iterations, {args.num_envs} envs, 1 CPU per trial\n")
    print("| parallel trials | runner wall s | by hand wall s | runner overhead |")
    print("|---|---|---|---|")
    for parallel, runner, hand in rows:
        print(f"| {parallel} | {runner:.1f} | {hand:.1f} | {100 * (runner / hand - 1):+.1f} % |")
    (_, r1, h1), (_, r2, h2) = rows
    print(f"\nspeed-up of 2 parallel over 1: runner {r1 / r2:.2f}x, by hand {h1 / h2:.2f}x")


if __name__ == "__main__":
    main()
