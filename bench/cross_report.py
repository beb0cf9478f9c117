"""The experiment report's numbers for groups drawn from several experiment dirs (one task).

    python bench/cross_report.py --budget 2000 \
        PPO=docs/results/fig7-small-default/close_door/ppo \
        IBC-RL=docs/results/fig7-small-default/close_door/ibc-rl \
        "IBC-RL + BC term=docs/results/fig7-small-aux/close_door/ibc-rl"

`dexteach experiment report` compares the groups of one spec; a variant spec (``extends``) that runs only some
arms leaves its baselines in the parent's folder. This reads each LABEL=DIR's ``seed*/`` trials (only those
with ``done.json``) with the report's own measures (`dexteach.experiments.report`: final = mean of the last 5 %,
first 20, peak window, iterations to 50 % / 80 % of the best final over all the groups given) and prints one
row per group, plus each group's ratio of mean iterations to 80 % against the first group (the report's
"ratio to PPO", given when every seed of both reached it).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from dexteach.experiments.report import final_value, first_reach, head_start, nanmean, peak_value, read_curve


def _cell(its: list[int | None]) -> str:
    got = [i for i in its if i is not None]
    return f"{np.mean(got):.0f} ± {np.std(got):.0f} ({len(got)}/{len(its)})" if got else "not reached"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("groups", nargs="+", help="LABEL=DIR (DIR holds seed*/ trial dirs); the first is the baseline")
    parser.add_argument("--budget", type=int, required=True, help="the trials' iteration budget")
    args = parser.parse_args()
    groups = []
    for spec in args.groups:
        label, sep, folder = spec.partition("=")
        if not sep:
            parser.error(f"{spec!r}: expected LABEL=DIR")
        runs = sorted(p for p in Path(folder).glob("seed*") if (p / "done.json").exists())
        curves = [c for c in (read_curve(p, args.budget) for p in runs) if c is not None]
        if not curves:
            parser.error(f"{folder}: no done trials")
        groups.append((label, curves))
    best = max(nanmean([final_value(c.values) for c in cs]) for _, cs in groups)
    print(f"best final {best:.3f}; levels 50 % = {0.5 * best:.3f}, 80 % = {0.8 * best:.3f}\n")
    print("| group | seeds | final | first 20 | peak | its to 50 % | its to 80 % | ratio to first (80 %) "
          "| final success |")
    print("|---|---|---|---|---|---|---|---|---|")

    def reach(cs: list, level: float) -> list[int | None]:
        return [first_reach(c.values, level * best) for c in cs]

    def mean_if_all(its: list[int | None]) -> float | None:
        return float(np.mean(its)) if all(i is not None for i in its) else None

    base = mean_if_all(reach(groups[0][1], 0.8))
    for label, cs in groups:
        finals = [final_value(c.values) for c in cs]
        mean80 = mean_if_all(reach(cs, 0.8))
        ratio = f"{mean80 / base:.2f}" if mean80 is not None and base else "n/a"
        success = [c.success for c in cs if c.success is not None]
        print(f"| {label} | {len(cs)} | {np.mean(finals):.3f} ± {np.std(finals):.3f} "
              f"| {nanmean([head_start(c.values) for c in cs]):.3f} "
              f"| {nanmean([peak_value(c.values) for c in cs]):.3f} | {_cell(reach(cs, 0.5))} "
              f"| {_cell(reach(cs, 0.8))} | {ratio} | {np.mean(success) if success else math.nan:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
