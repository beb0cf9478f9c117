"""Training throughput when the cores are shared: alone, beside a busy process, and two trainings at once.

Each measurement is a real ``dexteach train`` process (ppo, small preset); its figure is the mean of the per-iteration
``steps_per_s`` in metrics.jsonl over iterations ``--skip``+1 .. ``--iterations``. A "busy" neighbour is a Python
busy loop (one core's worth of load); "pair" runs two identical trainings at once and reports their mean. Conditions
and thread policies are interleaved round by round, so drift on a shared machine hits them alike; ratios are against
the same policy's "alone" figure of the same round, and the table shows their median over rounds.

Policies (environment variables and ``--cfg`` overrides given to each training):

- ``current``: dexteach's defaults as shipped (whatever this checkout does);
- ``before``: the defaults before the shared-cores work: 2 torch threads, libgomp's own spinning waits
  (``DEXTEACH_THREADS=off`` leaves the OpenMP environment as the user has it);
- ``passive-2`` / ``spin-1``: the two changes one at a time.

    python bench/bench_shared_cores.py --rounds 3 --iterations 30
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

POLICIES: dict[str, tuple[dict[str, str], list[str]]] = {
    "current": ({}, []),
    "before": ({"DEXTEACH_THREADS": "off"}, ["torch_threads=2"]),
    "passive-2": ({}, ["torch_threads=2"]),
    "spin-1": ({"DEXTEACH_THREADS": "off"}, ["torch_threads=1"]),
}
CONDITIONS = ("alone", "busy", "pair")


def _dexteach() -> list[str]:
    exe = Path(sys.executable).with_name("dexteach")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dexteach.cli"]


def _train_cmd(out: Path, args: argparse.Namespace, cfg: list[str]) -> list[str]:
    return [*_dexteach(), "train", "--task", args.task, "--method", "ppo", "--preset", "small",
            "--num-envs", str(args.num_envs), "--iterations", str(args.iterations), "--seed", "0",
            "--no-progress", "--no-tensorboard", "--out", str(out), "--cfg", "log.save_interval=100000", *cfg]


def _rate(run: Path, skip: int) -> float:
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    rates = [r["steps_per_s"] for r in rows if "steps_per_s" in r and r["iteration"] > skip]
    return statistics.fmean(rates)


def measure(policy: str, condition: str, args: argparse.Namespace, tmp: Path) -> float:
    """One measurement: env-steps/s of one training (mean of the pair's two for 'pair')."""
    extra_env, cfg = POLICIES[policy]
    env = {**os.environ, **extra_env}
    runs = [tmp / f"{policy}-{condition}-{i}-{time.time_ns()}" for i in range(2 if condition == "pair" else 1)]
    busy = None
    if condition == "busy":
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        procs = [subprocess.Popen(_train_cmd(r, args, cfg), env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True) for r in runs]
        for p in procs:
            _, err = p.communicate()
            if p.returncode:
                raise SystemExit(f"training failed ({policy}, {condition}): {err.strip().splitlines()[-1:]}")
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
    rate = statistics.fmean(_rate(r, args.skip) for r in runs)
    for r in runs:
        shutil.rmtree(r, ignore_errors=True)
    return rate


def main() -> None:
    """Interleave policies x conditions for ``--rounds`` rounds; print a markdown table and a JSON line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="open_scissors")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--skip", type=int, default=5, help="iterations left out of the mean (warm-up)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    args = ap.parse_args()
    results: dict[str, dict[str, list[float]]] = {p: {c: [] for c in CONDITIONS} for p in args.policies}
    with tempfile.TemporaryDirectory() as d:
        for _ in range(args.rounds):
            for cond in CONDITIONS:
                for pol in args.policies:
                    results[pol][cond].append(measure(pol, cond, args, Path(d)))
    print("| policy | alone (steps/s) | busy neighbour | ratio | two trainings (each) | ratio |")
    print("|---|---|---|---|---|---|")
    summary = {}
    for pol, r in results.items():
        busy = statistics.median(b / a for a, b in zip(r["alone"], r["busy"], strict=True))
        pair = statistics.median(b / a for a, b in zip(r["alone"], r["pair"], strict=True))
        alone = statistics.median(r["alone"])
        print(f"| {pol} | {alone:.0f} | {statistics.median(r['busy']):.0f} | {busy:.2f} "
              f"| {statistics.median(r['pair']):.0f} | {pair:.2f} |")
        summary[pol] = {"alone": alone, "busy_ratio": busy, "pair_ratio": pair, "raw": r}
    print(json.dumps({"task": args.task, "num_envs": args.num_envs, "rounds": args.rounds, "results": summary}))


if __name__ == "__main__":
    main()
