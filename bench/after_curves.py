"""Issue 22's before/after table: thesis-reward PPO at the small preset under the old and today's default physics.

Before: the PPO arms of Figs. 5-8 (``docs/results/fig{5,6,7,8}-small``, `physics=dexteach` with our earlier
scissors). After: ``docs/results/physics-reference-small`` (today's default). Both are read at the same budget
(1500 iterations; Figs. 5 and 7 ran 2000, cut there): per seed the mean normalised return over the last 5 % of
those iterations, as `dexteach experiment report` computes a final value, and the mean of the logged success
rate (the share over the trainer's window of recent episodes) over the same iterations (the report's "final
success" is its last value alone). Only finished trials count.

    python bench/after_curves.py [--results docs/results] [--budget 1500]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

BEFORE = {"grasp_and_place": "fig5-small", "open_scissors": "fig6-small", "close_door": "fig7-small",
          "swing_cup": "fig8-small"}
AFTER = "physics-reference-small"


def final(metrics: Path, budget: int) -> tuple[float, float]:
    """(normalised return, success rate), each the mean over the last 5 % of the first ``budget`` iterations."""
    rows = [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r.get("normalised_return") is not None and r.get("iteration", 0) < budget]
    last = rows[-max(1, budget // 20):]
    succ = [r["success_rate"] for r in last if r.get("success_rate") is not None]
    return (sum(r["normalised_return"] for r in last) / len(last), sum(succ) / len(succ) if succ else math.nan)


def seeds(folder: Path, budget: int) -> list[tuple[float, float]]:
    """`final` of every finished PPO seed in an experiment folder's task dir."""
    out = []
    for run in sorted(folder.glob("ppo/seed*")):
        if (run / "done.json").exists():
            out.append(final(run / "metrics.jsonl", budget))
    return out


def cell(values: list[tuple[float, float]], k: int) -> str:
    if not values:
        return "-"
    xs = [v[k] for v in values]
    mean = sum(xs) / len(xs)
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / len(xs))
    return f"{mean:.3f} ± {sd:.3f} ({len(xs)})" if len(xs) > 1 else f"{mean:.3f} (1)"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("docs/results"))
    ap.add_argument("--budget", type=int, default=1500)
    args = ap.parse_args()
    print("| task | before: norm. return (seeds) | before: success | after: norm. return (seeds) | after: success |")
    print("|---|---|---|---|---|")
    for task, fig in BEFORE.items():
        b = seeds(args.results / fig / task, args.budget)
        a = seeds(args.results / AFTER / task, args.budget)
        print(f"| {task} | {cell(b, 0)} | {cell(b, 1)} | {cell(a, 0)} | {cell(a, 1)} |")
    print(f"\nmean ± population std over finished seeds; the last {max(1, args.budget // 20)} of {args.budget} "
          "iterations of each")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
