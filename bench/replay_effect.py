"""What each stuck detection did to a run: the normalised return before and after it, from run dirs' metrics.

    python bench/replay_effect.py docs/results/fig6-small-ceiling/open_scissors/ibc-rl/seed*

Per run: peak and final (the experiment report's windows: 5 % of the iterations), the success rate over that
last window, how many stuck detections replayed and how many `stuck.ceiling` skipped; then one cell per
detection, ``ITERATION R|- : before -> after`` (R: replayed, -: skipped), where *before* is the mean
normalised return over the 20 iterations before it and *after* the mean over iterations 30-50 after it
(after a replay's own disturbance, before the next detection can come); and the mean per 100 iterations.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dexteach.errors import DexteachError
from dexteach.rundir import read_rows


def summary(run: Path) -> tuple[str, str, str]:
    rows = read_rows(run)
    its = {r["iteration"]: r for r in rows if "losses" in r}
    if not its:
        raise ValueError("no iterations logged")
    last = max(its)
    norm = np.full(last, np.nan)
    for it, r in its.items():
        if r.get("normalised_return") is not None:
            norm[it - 1] = r["normalised_return"]

    def mean(a: int, b: int) -> float:
        x = norm[max(a, 1) - 1:min(b, last)]
        x = x[~np.isnan(x)]
        return float(x.mean()) if len(x) else float("nan")

    have = norm[~np.isnan(norm)]
    w = min(max(1, round(0.05 * last)), len(have))
    peak = float(np.convolve(have, np.ones(w) / w, mode="valid").max()) if w else float("nan")
    final = float(have[-w:].mean()) if w else float("nan")
    succ = [its[i].get("success_rate") for i in sorted(its)[-w:]]
    succ = [s for s in succ if s is not None]
    stuck = [e for r in rows for e in r.get("events", []) if isinstance(e, dict) and e.get("event") == "stuck"]
    replayed = sum(1 for e in stuck if e.get("replay", True))
    head = (f"peak {peak:.3f}, final {final:.3f}, final success {np.mean(succ) if succ else float('nan'):.2f}, "
            f"{replayed} replayed, {len(stuck) - replayed} skipped")
    cells = " ".join(f"{e['iteration']}{'R' if e.get('replay', True) else '-'}:"
                     f"{mean(e['iteration'] - 19, e['iteration']):.2f}->"
                     f"{mean(e['iteration'] + 30, e['iteration'] + 50):.2f}" for e in stuck)
    blocks = " ".join(f"{mean(a, a + 99):.2f}" for a in range(1, last + 1, 100))
    return head, cells or "(no stuck detection)", blocks


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    args = p.parse_args(argv)
    for run in args.runs:
        try:
            head, cells, blocks = summary(run)
        except (OSError, ValueError, KeyError, DexteachError) as e:
            print(f"replay_effect: error: {run}: {e}", file=sys.stderr)
            return 1
        print(f"{run}: {head}\n  detections: {cells}\n  per 100 its: {blocks}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
