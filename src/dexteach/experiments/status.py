"""``dexteach experiment status``: the table of trials from the experiment dir's files alone.

Columns: trial (task/group/seed), state (see `dexteach.experiments.trial.trial_state`), iteration / budget,
the last logged normalised return and success rate (the trainer's means over its last N episodes), and the
final policy's evaluated success with the mean action and sampled (eval.json; "-" before it is written).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.experiments.trial import eval_number, read_eval, trial_state


def _plain(value: Any) -> bool:
    """A string that names one folder or file (trial paths and the report's file name are built from it)."""
    return isinstance(value, str) and value not in ("", ".", "..") and "/" not in value and "\\" not in value


def load_experiment(out: Path) -> dict[str, Any]:
    """DIR/experiment.json, checked, or one clear line when DIR is not an experiment dir."""
    path = Path(out) / "experiment.json"
    if not path.is_file():
        raise DexteachError(f"{out} is not an experiment dir (experiment.json missing); "
                            "run `dexteach experiment run SPEC --out DIR` first")
    data = rundir.read_json_or_none(path)
    trials = (data or {}).get("trials")
    ok = (data is not None and _plain(data.get("name")) and isinstance(data.get("preset"), str)
          and isinstance(data.get("tasks"), list) and all(_plain(t) for t in data["tasks"])
          and isinstance(data.get("groups"), dict)
          and all(_plain(g) and isinstance(label, str) for g, label in data["groups"].items())
          and isinstance(trials, list) and all(
              isinstance(t, dict) and _plain(t.get("task")) and _plain(t.get("group"))
              and rundir.is_int(t.get("seed")) and rundir.is_int(t.get("iterations")) for t in trials))
    if not ok:
        raise DexteachError(f"{path} is not an experiment record (corrupt, or not written by `dexteach experiment "
                            "run`); re-run the experiment's command to rewrite it")
    return data


def status_rows(out: Path) -> list[dict[str, Any]]:
    """One dict per trial: key, state, iteration, budget, normalised_return, success_rate, eval_mean, eval_sampled.

    The last two: the final policy's success rate with the mean action and sampled (eval.json), else None.
    """
    rows = []
    for t in load_experiment(out)["trials"]:
        key = f"{t['task']}/{t['group']}/seed{t['seed']}"
        last = rundir.last_row(Path(out) / key) or {}
        ev = read_eval(Path(out) / key)
        rows.append({"trial": key, "state": trial_state(Path(out) / key, t["iterations"]),
                     "iteration": last.get("iteration", 0), "budget": t["iterations"],
                     "normalised_return": last.get("normalised_return"), "success_rate": last.get("success_rate"),
                     **{f"eval_{p}": eval_number(ev, p, "success_rate") for p in ("mean", "sampled")}})
    return rows


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def format_status(rows: list[dict[str, Any]]) -> str:
    """A fixed-width text table plus a count per state."""
    width = max([len("trial"), *(len(r["trial"]) for r in rows)])
    lines = [f"{'trial':<{width}}  {'state':<11}  {'iteration':>11}  {'norm. return':>12}  {'success':>7}  "
             f"{'eval success (mean / sampled)':>29}"]
    for r in rows:
        it = f"{r['iteration']}/{r['budget']}"
        ev = "-" if r.get("eval_mean") is None else f"{_fmt(r['eval_mean'])} / {_fmt(r['eval_sampled'])}"
        lines.append(f"{r['trial']:<{width}}  {r['state']:<11}  {it:>11}  {_fmt(r['normalised_return']):>12}  "
                     f"{_fmt(r['success_rate']):>7}  {ev:>29}")
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["state"]] = counts.get(r["state"], 0) + 1
    lines.append(", ".join(f"{n} {s}" for s, n in sorted(counts.items())) + f" (of {len(rows)})")
    return "\n".join(lines)
