"""Experiment specs: a small TOML file read with `tomllib`, checked whole before any trial starts.

A spec names tasks x groups x seeds; a group is a method (``ppo``, ``warm-start``, ``ibc-rl``) or an ablation
arm (``[arms.NAME]``: a method plus overrides and a label). Every trial is one ``dexteach train`` run in
``OUT/<task>/<group>/seed<k>/``. Relative paths (demos, prepare outputs) are relative to the working
directory; ``{task}`` in a path becomes the task name and ``{seed}`` the seed (``demos.hdf5:{seed}``: seed k
learns from demo k alone, as Fig. 11's single-demo curve). ``env`` holds task overrides for every task and, in
``env.<task>`` tables, for one task. ``extends = "base.toml"`` (relative to the spec's own folder) takes
the base spec whole and lays this file's keys over it, tables key by key, so a budget step of a figure
(``experiments/fig5-7000.toml``) states only what differs; ``name`` is never inherited. `load_spec` raises
one-line `DexteachError`s for unknown keys, tasks, methods, bad types and missing demo files, so a bad spec
never starts a trial.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dexteach.errors import DexteachError, check_choice

try:
    import tomllib
except ImportError:  # Python 3.10: the same parser as a package (in the [cluster] extra)
    import tomli as tomllib

METHODS = ("ppo", "warm-start", "ibc-rl")
PRESET_NAMES = ("small", "thesis")
TOP_KEYS = {
    "name", "title", "figure", "tasks", "methods", "seeds", "preset", "iterations", "num_envs", "demos",
    "replay_demos", "env", "cfg", "resources", "arms", "by_preset", "prepare", "tensorboard", "extends",
    "eval_episodes",
}
ARM_KEYS = {"label", "method", "demos", "replay_demos", "env", "cfg", "iterations", "num_envs"}
BUDGET_KEYS = {"iterations", "num_envs", "env", "cfg", "resources", "arms"}
RESOURCE_KEYS = {"num_cpus", "num_gpus", "max_retries"}
PREPARE_KEYS = {"creates", "run", "needs"}
EVAL_EPISODES = 64


@dataclass
class Resources:
    """What one trial asks Ray for; its torch and MuJoCo threads equal ``num_cpus``."""

    num_cpus: int = 1
    num_gpus: float = 0.0
    max_retries: int = 2
    """Ray re-runs a failed or lost trial this many times (each attempt resumes from the checkpoint)."""


@dataclass
class Trial:
    """One training run of the grid: everything `dexteach train` needs, resolved."""

    task: str
    group: str
    label: str
    method: str
    seed: int
    preset: str
    iterations: int
    num_envs: int
    demos: str | None = None
    replay_demos: str | None = None
    env: dict[str, Any] = field(default_factory=dict)
    cfg: dict[str, Any] = field(default_factory=dict)
    tensorboard: bool = False

    @property
    def key(self) -> str:
        """``task/group/seed<k>``: the trial's folder under the experiment dir."""
        return f"{self.task}/{self.group}/seed{self.seed}"

    def identity(self) -> dict[str, Any]:
        """What must match for a trial dir to be continued (the budget may grow)."""
        d = dataclasses.asdict(self)
        d.pop("iterations")
        return d


@dataclass
class PrepareStep:
    """A dexteach command run once, before the trials, when its output file is missing."""

    creates: str
    run: str
    needs: str | None = None


@dataclass
class Spec:
    """A validated spec: the trials in order, their resources and the figure's metadata."""

    name: str
    title: str
    preset: str
    tasks: list[str]
    groups: dict[str, str]
    """group name -> label (methods label themselves)."""
    trials: list[Trial]
    resources: Resources
    prepare: list[PrepareStep]
    figure: str = ""
    eval_episodes: int = EVAL_EPISODES
    """Episodes of each finished trial's final evaluation (``eval.json``: its checkpoint's mean and sampled
    policy, `dexteach eval`); 0: none."""


def _fail(where: str, msg: str) -> typing.NoReturn:
    raise DexteachError(f"{where}: {msg}")


def _check_keys(where: str, table: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(table, dict):
        _fail(where, f"must be a table, got {type(table).__name__}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        _fail(where, f"unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(allowed))}")
    return table


def _typed(where: str, value: Any, kind: type | tuple[type, ...], what: str) -> Any:
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        _fail(where, f"must be {what}, got {value!r}")
    if not isinstance(value, kind):
        _fail(where, f"must be {what}, got {value!r}")
    return value


def _flatten(where: str, table: Any, prefix: str = "") -> dict[str, Any]:
    """``{bc = {epochs = 5}}`` and ``{"bc.epochs" = 5}`` both become ``{"bc.epochs": 5}``."""
    if not isinstance(table, dict):
        _fail(where, f"must be a table of KEY = VALUE, got {table!r}")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if isinstance(value, dict):
            out.update(_flatten(where, value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


OWN_KEYS = ("task", "method", "seed", "iterations", "num_envs")
"""Training fields a spec sets with its own keys, never in ``cfg``."""
MAX_SEEDS = 1000
"""Most seeds a spec may list or count (``seeds = 100000000`` hung the loader at 4.2 GB)."""
MAX_TRIALS = 10_000
"""Most trials one grid may hold (tasks x groups x seeds)."""


def check_cfg(where: str, preset: str, cfg: dict[str, Any], own: dict[str, Any] | None = None) -> None:
    """The trial's `TrainConfig` (preset + `own` spec keys + ``cfg``) through `train`'s own checker.

    `dexteach.rl.config.apply_overrides` then `validate`: the same keys, types and bounds as ``train --cfg``.
    """
    from dexteach.rl.config import PRESETS, apply_overrides

    for key in cfg:
        if key in OWN_KEYS:
            _fail(where, f"set {key!r} with the spec's own key, not in cfg")
    try:
        apply_overrides(PRESETS[preset](), {**(own or {}), **cfg})
    except DexteachError as exc:
        _fail(where, str(exc))


def check_env(where: str, task: str, env: dict[str, Any]) -> None:
    """Task overrides must be fields of the task's config dataclass with valid values."""
    if not env:
        return
    if task == "toy":
        _fail(where, "the toy task takes no env overrides")
    from dexteach.tasks import TASKS
    from dexteach.tasks.config import build_config

    try:
        build_config(TASKS[task].config_type, env)
    except DexteachError as exc:
        _fail(where, f"task {task}: {exc}")
    except TypeError as exc:
        _fail(where, f"task {task}: bad env value ({exc})")


def demo_file(path: str) -> Path:
    """The file part of a demo path: ``demos.hdf5:0,2,5`` selects demos 0, 2 and 5 of ``demos.hdf5``."""
    head, sep, tail = path.rpartition(":")
    if sep and head and tail.replace(",", "").strip().isdigit():
        return Path(head)
    return Path(path)


def _demo_for(where: str, value: Any, task: str) -> str | None:
    if value is None:
        return None
    if isinstance(value, dict):
        value = value.get(task)
        if value is None:
            return None
    _typed(where, value, str, "a path or a table task = path")
    return value.replace("{task}", task)


def _env_for(where: str, tables: list[Any], task: str, tasks: list[str]) -> dict[str, Any]:
    """Task overrides for `task`: keys for every task, then an ``env.<task>`` table's keys."""
    out: dict[str, Any] = {}
    for table in tables:
        _typed(f"{where} env", table, dict, "a table of KEY = VALUE")
        common = {k: v for k, v in table.items() if not (k in tasks and isinstance(v, dict))}
        out.update(common)
        out.update(table.get(task, {}) if isinstance(table.get(task), dict) else {})
    return out


def _budget(where: str, data: dict[str, Any], preset: str) -> dict[str, Any]:
    """Top-level budget keys, with ``[by_preset.<preset>]`` merged over them."""
    by = _check_keys(f"{where} [by_preset]", data.get("by_preset", {}), set(PRESET_NAMES))
    over = _check_keys(f"{where} [by_preset.{preset}]", by.get(preset, {}), BUDGET_KEYS)
    out = {k: data.get(k) for k in BUDGET_KEYS}
    out["cfg"] = {**_flatten(f"{where} cfg", data.get("cfg", {})), **_flatten(f"{where} cfg", over.get("cfg", {}))}
    out["env"] = [data.get("env", {}), over.get("env", {})]
    out["resources"] = {**(data.get("resources") or {}), **(over.get("resources") or {})}
    out["arms"] = over.get("arms", {})
    for key in ("iterations", "num_envs"):
        if key in over:
            out[key] = over[key]
    return out


def _overlay(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """`over` laid on `base`: tables merge key by key, anything else (arrays included) replaces."""
    out = dict(base)
    for key, value in over.items():
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _overlay(out[key], value) if both else value
    return out


def _read(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The spec file's keys with its ``extends`` chain resolved (each file's keys checked in that file)."""
    where = str(path)
    if not path.is_file():
        if chain:
            _fail(str(chain[-1]), f"extends {path}, which is not there")
        raise DexteachError(f"spec not found: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        _fail(where, "not a TOML file (not UTF-8 text)")
    except tomllib.TOMLDecodeError as exc:
        _fail(where, f"not valid TOML ({exc})")
    _check_keys(where, data, TOP_KEYS)
    base = data.pop("extends", None)
    if base is None:
        return data
    base_path = path.parent / _typed(f"{where} extends", base, str, "the path of a spec file")
    if base_path.resolve() in {p.resolve() for p in (*chain, path)}:
        loop = " -> ".join(str(p) for p in (*chain, path, base_path))
        _fail(where, f"extends {base!r}, a loop ({loop})")
    inherited = _read(base_path, (*chain, path))
    inherited.pop("name", None)
    return _overlay(inherited, data)


def load_spec(path: str | Path, preset: str | None = None, check_files: bool = True) -> Spec:
    """Parse and validate a spec file; `preset` (``--preset``) overrides the spec's own."""
    path = Path(path)
    where = str(path)
    data = _read(path)
    for key in ("tasks", "seeds", "iterations", "num_envs"):
        if key not in data:
            _fail(where, f"missing key {key!r}")
    preset = preset or data.get("preset", "small")
    check_choice("preset", preset, PRESET_NAMES)
    budget = _budget(where, data, preset)

    tasks = _typed(f"{where} tasks", data["tasks"], list, "a list of task names")
    from dexteach.tasks import task_names

    valid_tasks = ["toy", *task_names()]
    for t in tasks:
        if t not in valid_tasks:
            _fail(where, f"unknown task {t!r}; valid tasks: {', '.join(valid_tasks)}")
    seeds = data["seeds"]
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if not 1 <= seeds <= MAX_SEEDS:
            _fail(f"{where} seeds", f"a count of seeds must be in [1, {MAX_SEEDS}], got {seeds}")
        seeds = list(range(seeds))
    _typed(f"{where} seeds", seeds, list, "a list of ints or a count")
    for s in seeds:
        _typed(f"{where} seeds", s, int, "a list of ints or a count")
    if not tasks or not seeds:
        _fail(where, "tasks and seeds must not be empty")
    if len(seeds) > MAX_SEEDS:
        _fail(f"{where} seeds", f"at most {MAX_SEEDS} seeds, got {len(seeds)}")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        _fail(f"{where} seeds", f"seed {twice[0]} is listed twice: each seed names one trial dir")
    for key in ("iterations", "num_envs"):
        if _typed(f"{where} {key}", budget[key], int, "a positive int") < 1:
            _fail(where, f"{key} must be >= 1")

    res = _check_keys(f"{where} [resources]", budget["resources"], RESOURCE_KEYS)
    resources = Resources(**res)
    if _typed(f"{where} resources.num_cpus", resources.num_cpus, int, "an int >= 1") < 1:
        _fail(where, "resources.num_cpus must be >= 1")
    _typed(f"{where} resources.num_gpus", resources.num_gpus, (int, float), "a number >= 0")
    if _typed(f"{where} resources.max_retries", resources.max_retries, int, "an int >= 0") < 0:
        _fail(where, "resources.max_retries must be >= 0")
    tensorboard = _typed(f"{where} tensorboard", data.get("tensorboard", False), bool, "true or false")
    eval_episodes = _typed(f"{where} eval_episodes", data.get("eval_episodes", EVAL_EPISODES), int,
                           "an int >= 0 (0: no final evaluation)")
    if eval_episodes < 0:
        _fail(where, f"eval_episodes must be >= 0 (0: no final evaluation), got {eval_episodes}")

    methods = _typed(f"{where} methods", data.get("methods", []), list, "a list of methods")
    for m in methods:
        check_choice("method", m, METHODS)
    groups: dict[str, dict[str, Any]] = {
        m: {"label": m, "method": m, "demos": data.get("demos"), "replay_demos": data.get("replay_demos")}
        for m in methods
    }
    arms = _typed(f"{where} arms", data.get("arms", {}), dict, "a table of [arms.NAME] tables")
    arm_over = _typed(f"{where} [by_preset.{preset}.arms]", budget["arms"] or {}, dict, "a table of arm tables")
    for name in arm_over:
        if name not in arms:
            _fail(where, f"[by_preset.{preset}.arms.{name}] names no arm; arms: {', '.join(arms) or 'none'}")
    for name, arm in arms.items():
        aw = f"{where} [arms.{name}]"
        _check_keys(aw, arm, ARM_KEYS)
        over = _check_keys(f"{where} [by_preset.{preset}.arms.{name}]", arm_over.get(name, {}), ARM_KEYS - {"label"})
        arm = {**arm, **{k: v for k, v in over.items() if k != "cfg"},
               "cfg": {**_flatten(f"{aw} cfg", arm.get("cfg", {})), **_flatten(f"{aw} cfg", over.get("cfg", {}))}}
        if name in groups or "/" in name or not name:
            _fail(aw, "an arm's name must be new (not a method) and a plain folder name")
        method = arm.get("method", "ibc-rl")
        check_choice("method", method, METHODS)
        groups[name] = {
            "label": _typed(f"{aw} label", arm.get("label", name), str, "a string"),
            "method": method,
            "demos": arm.get("demos", data.get("demos")),
            "replay_demos": arm.get("replay_demos", data.get("replay_demos")),
            "env": arm.get("env", {}),
            "cfg": _flatten(f"{aw} cfg", arm.get("cfg", {})),
            "iterations": arm.get("iterations"),
            "num_envs": arm.get("num_envs"),
        }
    if not groups:
        _fail(where, "no methods and no [arms.*]: nothing to run")
    if len(tasks) * len(groups) * len(seeds) > MAX_TRIALS:
        _fail(where, f"{len(tasks)} tasks x {len(groups)} groups x {len(seeds)} seeds = "
                     f"{len(tasks) * len(groups) * len(seeds)} trials; a grid holds at most {MAX_TRIALS}")

    prepare = []
    for i, step in enumerate(_typed(f"{where} prepare", data.get("prepare", []), list, "an array of tables")):
        pw = f"{where} [[prepare]] #{i + 1}"
        _check_keys(pw, step, PREPARE_KEYS)
        if not isinstance(step.get("creates"), str) or not isinstance(step.get("run"), str):
            _fail(pw, "needs string keys 'creates' and 'run'")
        prepare.append(PrepareStep(step["creates"], step["run"], step.get("needs")))

    trials: list[Trial] = []
    for task in tasks:
        for name, g in groups.items():
            tw = f"{where} {task}/{name}"
            env = _env_for(tw, [*budget["env"], g.get("env", {})], task, tasks)
            cfg = {**budget["cfg"], **g.get("cfg", {})}
            check_env(tw, task, env)
            iters = g.get("iterations") or budget["iterations"]
            n_envs = g.get("num_envs") or budget["num_envs"]
            for key, value in (("iterations", iters), ("num_envs", n_envs)):
                if _typed(f"{tw} {key}", value, int, "a positive int") < 1:
                    _fail(tw, f"{key} must be >= 1")
            own = {"task": task, "method": g["method"], "iterations": iters, "num_envs": n_envs,
                   "torch_threads": resources.num_cpus}  # what train_argv passes besides cfg
            for seed in (min(seeds), max(seeds)):  # the seed is the only field that differs within the group
                check_cfg(tw, preset, cfg, {**own, "seed": seed})
            demos = None if g["method"] == "ppo" else _demo_for(f"{tw} demos", g["demos"], task)
            replay = None if g["method"] == "ppo" else _demo_for(f"{tw} replay_demos", g["replay_demos"], task)
            waits = cfg.get("curriculum.on_missing_demos", "wait") == "wait"
            if g["method"] != "ppo" and demos is None and waits:
                _fail(tw, f"method {g['method']} needs demos (set 'demos' or cfg curriculum.on_missing_demos)")
            for seed in seeds:
                d, r = (None if p is None else p.replace("{seed}", str(seed)) for p in (demos, replay))
                for p in (d, r):
                    if check_files and p is not None and not demo_file(p).exists():
                        made = [s for s in prepare if s.creates.replace("{task}", task) == str(demo_file(p))]
                        if not made:
                            _fail(tw, f"demo file not found: {demo_file(p)}")
                trials.append(Trial(task, name, g["label"], g["method"], seed, preset, iters, n_envs, d, r, env,
                                    cfg, tensorboard))
    name = _typed(f"{where} name", data.get("name", path.stem), str, "a string")
    title = _typed(f"{where} title", data.get("title", name), str, "a string")
    figure = _typed(f"{where} figure", data.get("figure", ""), str, "a string")
    spec = Spec(name, title, preset, list(tasks), {k: g["label"] for k, g in groups.items()}, trials, resources,
                prepare, figure, eval_episodes)
    if check_files:
        check_demo_files(spec, where, existing_only=True)  # a prepare step makes the others: checked after it
    return spec


def check_demo_files(spec: Spec, where: str, existing_only: bool = False) -> None:
    """Every demo file the trials name, read once before any trial starts: readable, the trial's task and dims.

    The loader is the one ``train --demos`` uses (declared shapes, NaN, selections checked). Dims: the action
    width for every file (52 on the simulator, 2 on the toy); the observation width for npz files of the toy and
    for files whose physics differ from the run's (a recorded file is rescored to the run's layout by train).
    """
    from dexteach.demos.source import load_teacher_file

    seen: set[tuple[str, str]] = set()
    for t in spec.trials:
        for flag, p in (("demos", t.demos), ("replay_demos", t.replay_demos)):
            if p is None or (p, t.task) in seen or (existing_only and not demo_file(p).exists()):
                continue
            seen.add((p, t.task))
            tw = f"{where} {t.task}/{t.group} {flag} {p}"
            try:
                demos = load_teacher_file(p)
            except DexteachError as exc:
                _fail(tw, str(exc))
            _check_fits(tw, demos, t, p)


def _check_fits(where: str, demos: Any, trial: Trial, path: str) -> None:
    """The demos' task and dims against the trial's env, without building it."""
    if demos.task and demos.task != trial.task:
        _fail(where, f"holds demos of task {demos.task!r}, not {trial.task!r}")
    if trial.task == "toy":
        from dexteach.rl.toy import ToyVecEnv

        want = (ToyVecEnv.obs_dim, ToyVecEnv.action_dim)
        if (demos.obs_dim, demos.action_dim) != want:
            _fail(where, f"obs/action dims {demos.obs_dim}/{demos.action_dim}, the toy env has {want[0]}/{want[1]}")
        return
    from dexteach.sim.constants import ACTION_DIM

    if demos.action_dim != ACTION_DIM:
        _fail(where, f"action dim {demos.action_dim}, the task's is {ACTION_DIM}")
    from dexteach.demos import DemoDataset
    from dexteach.demos import rescore as rs

    if isinstance(demos, DemoDataset):  # train rescores a recording for the run's layout; the physics must match
        env_kwargs = {"preset": "thesis" if trial.preset == "thesis" else "default", **trial.env}
        try:
            rs.check_same_physics(rs.recorded_task_config(demos, demo_file(path))[0],
                                  rs.run_task_config(trial.task, env_kwargs), "the demos")
        except DexteachError as exc:
            _fail(where, str(exc))
