"""Read Bi-DexHands' PPO curve and its shaded band off one of their README figures, at given env steps.

    python bench/read_reference_figure.py FIGURE.png --y-grid 0 200 400 600 --steps 1e6 2e6
    python bench/read_reference_figure.py door_close_inward.png --y-grid 100 200 300 400 500 --steps 1e6 2e6 \
        --csv dataset/shadow_hand_door_close_inward/ppo/test_rew_10seeds.csv

The figures are `assets/image_folder/figures/*.png` of PKU-MARL/DexterousHands (fetch the repository; nothing
here downloads). Their x axis has gridlines every 20 M steps from 0, their y gridlines are the values given with
``--y-grid`` (bottom to top). PPO is the pink line, its band the light pink fill. Where the per-seed data exist
(the doors' CSVs, ``--csv``), the script prints their mean, population std and range beside the read-off, which
is how the band was found to be the mean +- one std: the door's lower band edge reads within a few units of
mean - std (the upper edge is mostly hidden under the other methods' bands). For the scissors, whose per-seed
data are not published, the lower edge then gives the std: std = line - lower edge.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

LINE = (255, 105, 180)  # PPO's line colour in the figures
FILL = (255, 225, 240)  # its band where nothing else overlaps


def gridlines(img: np.ndarray) -> tuple[list[float], list[float]]:
    """Centres of the grey vertical and horizontal gridlines (pixels)."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    gray = (abs(r - g) < 8) & (abs(g - b) < 8) & (r > 150) & (r < 215)
    h, w = gray.shape

    def centres(sums: np.ndarray, need: int) -> list[float]:
        idx = np.where(sums > need)[0]
        groups = np.split(idx, np.where(np.diff(idx) > 1)[0] + 1) if len(idx) else []
        return [float(gr.mean()) for gr in groups if len(gr)]

    return centres(gray[h // 10: h * 9 // 10].sum(0), h // 4), centres(gray[:, w // 8: w * 19 // 20].sum(1), w // 4)


def _curve_rows(img: np.ndarray, x: int, rows: np.ndarray) -> np.ndarray:
    """The rows of the curve among ``rows`` (pixels of the line colour in column x), without the legend's sample.

    The legend draws the colour as a horizontal stroke about 80 px long; a group of rows whose centre row holds
    the colour over more than 35 px of the 90 around x is that stroke (a curve crosses a row in a few pixels).
    """
    if not len(rows):
        return rows
    keep = []
    for group in np.split(rows, np.where(np.diff(rows) > 1)[0] + 1):
        y = int(group[len(group) // 2])
        lo, hi = max(x - 45, 0), min(x + 45, img.shape[1])
        if int((abs(img[y, lo:hi, :3].astype(int) - LINE) <= 3).all(1).sum()) <= 35:
            keep.append(group)
    return np.concatenate(keep) if keep else rows[:0]


def read(img: np.ndarray, y_grid: list[float], steps: list[float]) -> list[dict]:
    """Per step: the line's value and the band's lower edge, in the figure's units."""
    xs, ys = gridlines(img)
    if len(xs) < 2 or len(ys) != len(y_grid):
        raise SystemExit(f"read_reference_figure: found {len(xs)} vertical and {len(ys)} horizontal gridlines; "
                         f"--y-grid gives {len(y_grid)} values")
    px_per_step = (xs[1] - xs[0]) / 20e6
    ys = sorted(ys, reverse=True)  # bottom first
    slope = (y_grid[-1] - y_grid[0]) / (ys[-1] - ys[0])

    def value(y: float) -> float:
        return y_grid[0] + (y - ys[0]) * slope

    out = []
    for s in steps:
        x = int(round(xs[0] + s * px_per_step))
        col = img[:, x, :3].astype(int)
        line = _curve_rows(img, x, np.where((abs(col - LINE) <= 3).all(1))[0])
        fill = np.where((abs(col - FILL) <= 3).all(1))[0]
        below = fill[fill > line.max()] if len(line) and len(fill) else np.array([])
        out.append({"steps": s, "line": value(float(np.median(line))) if len(line) else None,
                    "band_low": value(float(below.max())) if len(below) else None})
    return out


def seed_stats(path: Path, steps: list[float]) -> list[dict]:
    """Mean, population std, min and max over the seeds of a Bi-DexHands CSV at the first row past each step."""
    rows = list(csv.reader(path.open()))
    head, data = rows[0], np.array([[float(v) if v else np.nan for v in r] for r in rows[1:]])
    cols = [i for i, name in enumerate(head) if "seed" in name]
    out = []
    for s in steps:
        v = data[min(np.searchsorted(data[:, 0], s), len(data) - 1), cols]
        out.append({"mean": float(np.nanmean(v)), "std": float(np.nanstd(v)), "min": float(np.nanmin(v)),
                    "max": float(np.nanmax(v))})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("figure", type=Path)
    p.add_argument("--y-grid", type=float, nargs="+", required=True, help="the y gridlines' values, bottom first")
    p.add_argument("--steps", type=float, nargs="+", default=[1e6, 2e6])
    p.add_argument("--csv", type=Path, help="the task's per-seed CSV, to set the read-off beside the data")
    a = p.parse_args(argv)
    import imageio.v3 as iio

    try:
        img = iio.imread(a.figure)
    except (OSError, ValueError) as exc:
        print(f"read_reference_figure: cannot read {a.figure}: {exc}", file=sys.stderr)
        return 2
    stats = seed_stats(a.csv, a.steps) if a.csv else [None] * len(a.steps)
    print("| env steps | PPO line (read) | band's lower edge (read) | line - edge | seeds: mean, std, min..max |")
    print("|---|---|---|---|---|")
    def fmt(v: float | None) -> str:
        return "-" if v is None else f"{v:.0f}"

    for r, st in zip(read(img, a.y_grid, a.steps), stats, strict=True):
        gap = r["line"] - r["band_low"] if r["line"] is not None and r["band_low"] is not None else None
        seeds = "-" if st is None else f"{st['mean']:.0f}, {st['std']:.0f}, {st['min']:.0f}..{st['max']:.0f}"
        print(f"| {r['steps'] / 1e6:g} M | {fmt(r['line'])} | {fmt(r['band_low'])} | {fmt(gap)} | {seeds} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
