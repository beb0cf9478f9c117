"""Issue 22's reference-PPO check: dexteach's PPO with Bi-DexHands' settings beside the published curves.

    dexteach experiment run experiments/reference-ppo.toml --out docs/results/reference-ppo/main
    dexteach experiment run experiments/reference-ppo-door-outward.toml --out docs/results/reference-ppo/door-outward
    python bench/reference_ppo.py docs/results/reference-ppo [--markdown]

Reads every run dir below the folder (metrics.jsonl, env settings from config.json) and prints, per task,
variant and hand-base model, the mean training episode return (the runner's window of the last 100 episodes, as
Bi-DexHands' logger keeps it) at the first iteration that reaches 1 M and 2 M env steps, beside the reference's
10-seed mean and range at the same steps. A cell is "in" when it lies inside the reference's range (for the
scissors, where only a mean read off a figure exists, within +-35 % of it).

The reference numbers: the two door variants from Bi-DexHands' published per-seed curves
(PKU-MARL/DexterousHands ``dataset/shadow_hand_door_close_{inward,outward}/ppo/test_rew_10seeds.csv``, the first
row at or past the step count: inward 1 007 616 and 2 007 040 steps); the scissors read off the README's figure
(no per-seed data published); swing_cup and grasp_and_place have no reference figure here.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from dexteach.rundir import read_json_or_none, read_rows

#: (task, variant) -> steps -> (mean, min, max); min/max None where only a read-off mean exists.
REFERENCE: dict[tuple[str, str], dict[int, tuple[float, float | None, float | None]]] = {
    ("close_door", "inward"): {1_000_000: (147.2, 103.2, 186.0), 2_000_000: (153.4, 117.1, 196.2)},
    ("close_door", "outward"): {1_000_000: (554.0, 455.0, 749.0), 2_000_000: (690.0, 337.0, 914.0)},
    ("open_scissors", ""): {1_000_000: (103.0, None, None), 2_000_000: (128.0, None, None)},
}
READ_OFF_BAND = 0.35
STEPS = (1_000_000, 2_000_000)


def _variant(cfg: dict) -> str:
    env = cfg.get("env_kwargs", {})
    return str(env.get("variant", "inward")) if cfg.get("task") == "close_door" else ""


#: The first commit whose ``physics=reference`` damps the hand base at 100 1/s with a sixth of the force; runs of
#: earlier commits had 600 1/s with the full force (the same free speed, six times the push).
WRENCH_GAIN_COMMIT = "1cff4fd"


def base_model(run: Path, env: dict) -> str:
    """Which hand-base model a ``physics=reference`` run ran: ``1/6 force`` or ``600 1/s`` ('-' for others).

    The gain in the task config its run.json stores, or an explicit ``base_wrench_gain`` in its settings,
    decides; otherwise the commit in its ``git.txt``, before or from `WRENCH_GAIN_COMMIT` (asked of git; '?'
    where git cannot tell).
    """
    if env.get("physics") != "reference":
        return "-"
    stored = (read_json_or_none(run / "run.json") or {}).get("task_config") or {}
    gain = stored.get("base_wrench_gain", env.get("base_wrench_gain"))
    if gain is not None:
        return "1/6 force" if float(gain) < 1 else "600 1/s"
    try:
        commit = (run / "git.txt").read_text().split()[0].removesuffix("-dirty")
        newer = subprocess.run(["git", "merge-base", "--is-ancestor", WRENCH_GAIN_COMMIT, commit],
                               capture_output=True, cwd=run, timeout=30).returncode
    except (OSError, IndexError, subprocess.SubprocessError):
        return "?"
    return {0: "1/6 force", 1: "600 1/s"}.get(newer, "?")


def runs(root: Path) -> list[dict]:
    """One entry per run dir below `root`: task, variant, seed, settings and the rows at each step count."""
    out = []
    for cfg_path in sorted(root.rglob("config.json")):
        run = cfg_path.parent
        cfg = read_json_or_none(cfg_path)
        if cfg is None or not (run / "metrics.jsonl").exists():
            continue
        rows = [r for r in read_rows(run) if r.get("env_steps") is not None]
        at = {}
        for steps in STEPS:
            hit = next((r for r in rows if r["env_steps"] >= steps), None)
            at[steps] = hit
        env = cfg.get("env_kwargs", {})
        out.append({"dir": str(run), "task": cfg["task"], "variant": _variant(cfg), "seed": cfg.get("seed"),
                    "num_envs": cfg.get("num_envs"), "reward": env.get("reward"), "physics": env.get("physics"),
                    "ppo_mode": cfg.get("ppo", {}).get("mode"), "last_steps": rows[-1]["env_steps"] if rows else 0,
                    "base": base_model(run, env),
                    "extra": " ".join(f"{k}={v}" for k, v in sorted(env.items())
                                      if k not in ("reward", "physics", "variant", "backend", "nthread", "preset")),
                    "at": at})
    return out


def verdict(key: tuple[str, str], steps: int, value: float | None) -> str:
    """'in' / 'below' / 'above' the reference band, or '' where there is none or no value."""
    ref = REFERENCE.get(key, {}).get(steps)
    if ref is None or value is None:
        return ""
    mean, lo, hi = ref
    if lo is None:
        lo, hi = mean * (1 - READ_OFF_BAND), mean * (1 + READ_OFF_BAND)
    return "in" if lo <= value <= hi else ("below" if value < lo else "above")


def _ref_cell(key: tuple[str, str], steps: int) -> str:
    ref = REFERENCE.get(key, {}).get(steps)
    if ref is None:
        return "-"
    mean, lo, hi = ref
    return f"{mean:.0f} ({lo:.0f}..{hi:.0f})" if lo is not None else f"about {mean:.0f} (+-35 %)"


def table(entries: list[dict]) -> str:
    """The markdown table: one row per run and step count."""
    lines = ["| task | variant | other env settings | base model | seed | env steps | Bi-DexHands PPO (10 seeds: mean, "
             "min..max) | dexteach return | success | verdict | run |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in entries:
        key = (e["task"], e["variant"])
        for steps in STEPS:
            row = e["at"][steps]
            if row is None:
                ours, succ = f"not yet (at {e['last_steps']:,} steps)", "-"
                ret = None
            else:
                ret = row.get("mean_episode_return")
                ours = "-" if ret is None else f"{ret:.1f}"
                succ = "-" if row.get("success_rate") is None else f"{row['success_rate']:.2f}"
            lines.append(f"| {e['task']} | {e['variant'] or '-'} | {e['extra'] or '-'} | {e['base']} | {e['seed']} | "
                         f"{steps / 1e6:.0f} M | "
                         f"{_ref_cell(key, steps)} | {ours} | {succ} | {verdict(key, steps, ret)} | {e['dir']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("root", type=Path, help="a folder holding reference-PPO run dirs (searched recursively)")
    p.add_argument("--json", action="store_true", help="print the entries as JSON instead of a table")
    args = p.parse_args(argv)
    if not args.root.is_dir():
        print(f"reference_ppo: error: {args.root} is not a folder", file=sys.stderr)
        return 2
    entries = runs(args.root)
    odd = [e["dir"] for e in entries if (e["reward"], e["physics"], e["ppo_mode"], e["num_envs"]) !=
           ("bidexhands", "reference", "reference", 2048)]
    if odd:
        print(f"note: not the reference settings (reward, physics, ppo.mode, 2048 envs): {', '.join(odd)}")
    print(json.dumps(entries, indent=1, default=str) if args.json else table(entries))
    return 0


if __name__ == "__main__":
    sys.exit(main())
