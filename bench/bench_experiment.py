"""Wall time of a 4-trial grid through `dexteach experiment run` with 1 and 2 trials in parallel, against the
same `dexteach train` commands started by hand (subprocesses, the same number at a time).

    python bench/bench_experiment.py                       # open_scissors ppo, 4 seeds, 200 its, 64 envs
    python bench/bench_experiment.py --iterations 300 --parallel 2 --rounds 2   # the grids' setting, A-B then B-A
    python bench/bench_experiment.py --task toy --iterations 5 --num-envs 8   # a quick check that it runs

Prints a markdown table: parallel, runner wall s, by-hand wall s, overhead (runner / by hand - 1), and (with 1
and 2) the speed-up of 2 parallel trials over 1. The runner's overhead includes starting Ray. With ``--rounds``
above 1 the order alternates (runner first, then by hand first) and the table holds each round's pair, so a
machine that speeds up or slows down during the bench shows as a spread instead of a bias.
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


def run_grid(spec: Path, out: Path, parallel: int) -> float:
    """`dexteach experiment run` of the spec into `out`; wall seconds."""
    t0 = time.perf_counter()
    rc = subprocess.run([sys.executable, "-m", "dexteach.cli", "experiment", "run", str(spec), "--out", str(out),
                         "--max-parallel", str(parallel)], stderr=subprocess.DEVNULL).returncode
    if rc != 0:
        raise SystemExit(f"experiment run failed (exit {rc})")
    return time.perf_counter() - t0


def hand_commands(runner_out: Path, task: str, hand_out: Path) -> list[list[str]]:
    """The `train` commands the runner ran (each trial.json), pointed at fresh run dirs under `hand_out`."""
    cmds = []
    for k in range(4):
        cmd = json.loads((runner_out / task / "ppo" / f"seed{k}" / "trial.json").read_text())["command"][1:]
        cmd[cmd.index("--out") + 1] = str(hand_out / f"seed{k}")
        cmds.append(cmd)
    return cmds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="open_scissors")
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--parallel", type=int, nargs="+", default=[1, 2], help="trials at a time (each a row)")
    ap.add_argument("--rounds", type=int, default=1, help="pairs per setting; odd rounds run by hand first")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        spec = root / "bench.toml"
        spec.write_text(SPEC.format(task=args.task, iterations=args.iterations, num_envs=args.num_envs))
        for parallel in args.parallel:
            first = root / f"runner{parallel}_0"
            for r in range(args.rounds):
                out, hand_out = root / f"runner{parallel}_{r}", root / f"hand{parallel}_{r}"
                if r % 2 == 0:
                    runner = run_grid(spec, out, parallel)
                    hand = by_hand(hand_commands(first, args.task, hand_out), parallel)
                else:  # the commands are round 0's, so by hand can go first
                    hand = by_hand(hand_commands(first, args.task, hand_out), parallel)
                    runner = run_grid(spec, out, parallel)
                rows.append((parallel, r, runner, hand))
    print(f"task {args.task}, 4 trials x {args.iterations} iterations, {args.num_envs} envs, 1 CPU per trial\n")
    print("| parallel trials | round (first) | runner wall s | by hand wall s | runner overhead |")
    print("|---|---|---|---|---|")
    for parallel, r, runner, hand in rows:
        order = "runner" if r % 2 == 0 else "by hand"
        print(f"| {parallel} | {r} ({order}) | {runner:.1f} | {hand:.1f} | {100 * (runner / hand - 1):+.1f} % |")
    totals = {p: [sum(x[i] for x in rows if x[0] == p) for i in (2, 3)] for p in args.parallel}
    for p, (runner, hand) in totals.items():
        print(f"\n{p} parallel, all rounds: runner {runner:.1f} s, by hand {hand:.1f} s, overhead "
              f"{100 * (runner / hand - 1):+.1f} %")
    if 1 in totals and 2 in totals:
        (r1, h1), (r2, h2) = totals[1], totals[2]
        print(f"speed-up of 2 parallel over 1: runner {r1 / r2:.2f}x, by hand {h1 / h2:.2f}x")


if __name__ == "__main__":
    main()
