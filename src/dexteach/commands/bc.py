"""``dexteach bc``: clone a demo file with the trainer's own BC and say whether the clone does what its demos do.

For each filter setting and each epoch count n_e the demos are prepared exactly as ``dexteach train`` prepares them
(rescored under the run's task config, then filtered: `prepare_run_demos`), cloned by the trainer's BC phase
(`dexteach.rl.clone.clone`: same preset, actor, optimiser, std option, seed and subtask selection), and the clone's
mean policy and sampled policy (what rollouts use) are rolled over ``--episodes`` episodes of the task's reset
distribution. The table puts the demos' own success and normalised return beside the clone's, as robomimic's
tables put a dataset beside its policies. Success is given twice, "end / any": at the episode's last step (what
the training metrics count) and at any step (the reference's latched success, and how a recorded demo is judged:
the scripted teachers stop a little after their success, so a demo has no "end" the clone could be held to).
``--out DIR`` also writes the table (``bc.md``) and the rows (``bc.json``).

``--seeds S1 S2 ...`` clones once per seed and setting (each exactly as ``--seed S`` would, evaluation env
included) and the table gives each setting's means over the seeds. Why: every task starts from one state, so a
mean policy's success over its episodes is one outcome, 0 or 1, which the clone's seed flips; the share of seeds
whose mean policy succeeds is the rate a user can expect from cloning these demos (robomimic, too, reports
policies as means over seeds).
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import tyro

from dexteach.errors import DexteachError


@dataclass
class BCCmd:
    """Clone demos with the trainer's BC and evaluate the clone's mean and sampled policy beside the demos."""

    demos: tyro.conf.Positional[str]
    """Demo file (PATH or PATH:0,2,5), any format `train --demos` reads."""
    task: str | None = None
    """Task (default: the demo file's)."""
    preset: Literal["thesis", "small"] = "small"
    """Config preset, as for `train` (the network sizes, BC defaults)."""
    epochs: tuple[int, ...] = (10, 100, 1000)
    """The n_e values to clone with (each from a fresh actor)."""
    filter: tuple[Literal["thesis", "none"], ...] = ("thesis", "none")
    """Filter settings to compare (eq 15-16 'thesis', or 'none')."""
    subtask: str = "all"
    """Which pairs: 'all' (warm-start's BC) or a subtask name (IBC-RL's D^i of that subtask)."""
    episodes: int = 32
    """Evaluation episodes per policy."""
    seed: int = 0
    """Seed of the clone (actor init, minibatch order) and of the evaluation env."""
    seeds: tuple[int, ...] = ()
    """Clone seeds, one clone each per setting (overrides --seed); the table then gives means over them."""
    env: list[str] = field(default_factory=list)
    """Task config overrides as KEY=VALUE, as for `train`."""
    cfg: list[str] = field(default_factory=list)
    """Training config overrides as dotted KEY=JSON, as `train --cfg` (e.g. bc.std=residual bc.learning_rate=3e-4)."""
    out: Path | None = None
    """Also write DIR/bc.md (the table) and DIR/bc.json (the rows)."""
    json: bool = False
    """Print the rows as JSON instead of the table."""

    def run(self) -> int:
        """Clone, evaluate, print the table."""
        from dexteach.commands.common import parse_overrides
        from dexteach.commands.train import prepare_run_demos
        from dexteach.demos.source import load_teacher_file
        from dexteach.envs.vec import make_env
        from dexteach.rl.clone import clone, measure
        from dexteach.rl.config import PRESETS, apply_overrides
        from dexteach.rl.run import EVAL_SEED_OFFSET

        if self.episodes < 1:
            raise DexteachError("--episodes must be >= 1")
        if not self.epochs or min(self.epochs) < 0:
            raise DexteachError("--epochs must list epoch counts >= 0")
        raw = load_teacher_file(self.demos)
        task = self.task or raw.task
        if not task:
            raise DexteachError(f"{self.demos} names no task: give --task")
        base = PRESETS[self.preset]()
        base.task, base.method, base.seed = task, "warm-start", self.seed
        if task != "toy":
            base.env_kwargs = {"preset": "thesis" if self.preset == "thesis" else "default", "backend": "c",
                               **parse_overrides(self.env)}
        apply_overrides(base, parse_overrides(self.cfg))
        seeds = tuple(self.seeds) or (self.seed,)
        if len(set(seeds)) != len(seeds):
            raise DexteachError(f"--seeds lists a seed twice: {' '.join(map(str, seeds))}")

        def make(seed: int) -> Any:
            return make_env(task, min(self.episodes, base.num_envs), seed=seed + EVAL_SEED_OFFSET,
                            device=base.device, **base.env_kwargs)

        env = make(seeds[0])
        subtask = None
        if self.subtask != "all":
            if self.subtask not in env.subtasks:
                raise DexteachError(f"--subtask {self.subtask!r}: the task's subtasks are "
                                    f"{', '.join(env.subtasks)} (or 'all')")
            subtask = list(env.subtasks).index(self.subtask)
        rows: list[dict[str, Any]] = []
        demo_row: dict[str, Any] | None = None
        prepared = []
        for method in self.filter:
            cfg = copy.deepcopy(base)
            cfg.filter.method = method
            demos, info = prepare_run_demos(raw, self.demos, cfg, f"demos {self.demos}")
            prepared.append((method, cfg, demos, info))
        for i, seed in enumerate(seeds):
            env = env if i == 0 else make(seed)
            if demo_row is None:
                demo_row = _demo_scores(prepared[0][2], env.reward_range, subtask)
            for method, cfg, demos, info in prepared:
                cfg = copy.deepcopy(cfg)
                cfg.seed = seed
                for n_e in self.epochs:
                    policy, stats = clone(cfg, env, demos, subtask, n_e)
                    for sc in measure(env, policy, self.episodes):
                        rows.append({"seed": seed, "filter": method, "changed_share": info["changed_share"],
                                     "epochs": n_e, "pairs": stats["pairs"], "loss_after": stats.get("loss_after"),
                                     "std": float(policy.std().detach().mean()), "policy": sc.policy,
                                     "episodes": sc.episodes, "success_rate": sc.success_rate,
                                     "success_any_rate": sc.success_any_rate, "mean_return": sc.mean_return,
                                     "normalised_return": sc.normalised_return})
        assert demo_row is not None
        result = {"task": task, "demos": self.demos, "preset": self.preset, "subtask": self.subtask,
                  "seed": seeds[0], "seeds": list(seeds), "cfg": list(self.cfg), "env": list(self.env),
                  "demo": demo_row, "rows": rows}
        table = render_table(result)
        if self.out is not None:
            from dexteach.rundir import write_text

            self.out.mkdir(parents=True, exist_ok=True)
            write_text(self.out / "bc.json", json.dumps(result, indent=2) + "\n")
            write_text(self.out / "bc.md", table + "\n")
        print(json.dumps(result) if self.json else table)
        return 0


def _demo_scores(demos: Any, reward_range: tuple[float, float], subtask: int | None) -> dict[str, Any]:
    """The demos' own scores: episodes, success (where the file records it) and normalised return."""
    import numpy as np

    from dexteach.rl.run import normalised_return

    episodes = getattr(demos, "episodes", None)  # a recorded file: per episode, everything
    if episodes is not None:
        masks = [np.ones(ep.num_steps, bool) if subtask is None else ep.subtask == subtask for ep in episodes]
        returns = np.array([float(ep.rewards[m].sum()) for ep, m in zip(episodes, masks, strict=True)])
        lengths = np.array([float(m.sum()) for m in masks])
        success = float(np.mean([bool(ep.succeeded) for ep in episodes]))
        steps = [np.asarray(ep.success, bool) for ep in episodes]
        success_end = float(np.mean([bool(x[-1]) if len(x) else False for x in steps]))
        success_any = float(np.mean([bool(x.any()) for x in steps]))
    else:  # an npz: per-episode sums over every demo, rewards only where it has them
        parts = range(max(1, len(demos.subtasks))) if subtask is None else [subtask]
        lengths = sum(np.asarray(demos.subtask_lengths(j), dtype=float) for j in parts)
        try:
            returns = sum(np.asarray(demos.subtask_returns(j), dtype=float) for j in parts)
        except DexteachError:
            returns = None
        success = success_end = success_any = None
    return {"episodes": int(demos.num_episodes), "success_rate": success, "success_end_rate": success_end,
            "success_any_rate": success_any,
            "mean_return": None if returns is None else float(np.mean(returns)),
            "normalised_return": None if returns is None else normalised_return(returns, lengths, reward_range)}


def _fmt(v: float | None, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


def _pair(end: float | None, any_step: float | None) -> str:
    return f"{_fmt(end)} / {_fmt(any_step)}"


def _mean(values: list[Any]) -> float | None:
    have = [float(v) for v in values if v is not None]
    return sum(have) / len(have) if have else None


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One entry per (filter, n_e): the means over the clone seeds of the mean and the sampled policy's scores.

    ``mean_succeeded`` counts the seeds whose mean policy succeeded at least once (at any step).
    """
    groups: dict[tuple[str, int], dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        groups.setdefault((r["filter"], r["epochs"]), {}).setdefault(r["policy"], []).append(r)
    out = []
    for (method, n_e), pol in groups.items():
        entry: dict[str, Any] = {"filter": method, "epochs": n_e, "seeds": len(pol["mean"]),
                                 "changed_share": pol["mean"][0]["changed_share"],
                                 "loss_after": _mean([r["loss_after"] for r in pol["mean"]]),
                                 "std": _mean([r["std"] for r in pol["mean"]]),
                                 "mean_succeeded": sum(bool(r.get("success_any_rate", r["success_rate"]))
                                                       for r in pol["mean"])}
        for name, rs in pol.items():
            for key in ("success_rate", "success_any_rate", "normalised_return"):
                entry[f"{name}_{key}"] = _mean([r.get(key) for r in rs])
        out.append(entry)
    return out


def render_table(result: dict[str, Any]) -> str:
    """The markdown table: the demos' row, then one row per filter and n_e with the mean and sampled policy.

    With several clone seeds each row holds the means over them and a column counts the seeds whose mean policy
    succeeds (bc.json keeps every seed's rows).
    """
    d = result["demo"]
    seeds = result.get("seeds", [result["seed"]])
    many = len(seeds) > 1

    def row(cells: list[str], succeeded: str) -> str:
        return "| " + " | ".join(cells[:6] + ([succeeded] if many else []) + cells[6:]) + " |"

    head = ["source", "filter", "n_e", "BC loss", "std", "mean policy: success end / any", "normalised return",
            "sampled policy: success end / any", "normalised return"]
    lines = [f"BC on {result['demos']} ({result['task']}, {result['subtask']} pairs, preset {result['preset']}, "
             + (f"seeds {' '.join(map(str, seeds))}" if many else f"seed {result['seed']}")
             + (f", {' '.join(result['cfg'])}" if result["cfg"] else "") + ")", "",
             row(head, "seeds whose mean policy succeeds"), row(["---"] * len(head), "---").replace(" ", ""),
             row([f"demos ({d['episodes']})", "-", "-", "-", "-",
                  _pair(d.get("success_end_rate"), d.get("success_any_rate")), _fmt(d["normalised_return"], ".3f"),
                  "-", "-"], "-")]
    for e in summarise(result["rows"]):
        lines.append(row(["clone", f"{e['filter']} ({e['changed_share']:.0%} changed)", str(e["epochs"]),
                          _fmt(e["loss_after"], ".4f"), _fmt(e["std"], ".3f"),
                          _pair(e["mean_success_rate"], e["mean_success_any_rate"]),
                          _fmt(e["mean_normalised_return"], ".3f"),
                          _pair(e["sampled_success_rate"], e["sampled_success_any_rate"]),
                          _fmt(e["sampled_normalised_return"], ".3f")], f"{e['mean_succeeded']}/{e['seeds']}"))
    episodes = result["rows"][0]["episodes"] if result["rows"] else 0
    lines += ["", (f"Means over {len(seeds)} clone seeds, {episodes} episodes per policy and seed (bc.json has each "
                   "seed's rows)" if many else f"{episodes} episodes per policy") + "; success at the episode's "
              "last step / at any step (the reference's latched success); normalised return = (mean per-step "
              "reward - lo) / (hi - lo) over the task's reward range."]
    return "\n".join(lines)
