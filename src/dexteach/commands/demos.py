"""``dexteach demos ...``: record, synthesise, inspect, replay, filter, plot and export demonstrations."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import tyro

from dexteach.errors import DexteachError, check_choice


def _load(path: Path, task: str | None = None):
    from dexteach.demos import load_demos

    return load_demos(path, expect_task=task)


def _nonempty(ds, path: Path, what: str):
    """`ds`, or one line when it holds no episode (an empty output file would look like a result)."""
    if ds.num_episodes == 0:
        raise DexteachError(f"{path} holds 0 episodes: nothing to {what}")
    return ds


def _recording_env(task_name: str, seed: int, preset: str, env: list[str]):
    """The 1-env task demos are recorded in, with ``--preset`` and ``--env KEY=VALUE`` (the parser of `train`)."""
    from dexteach.commands.common import parse_overrides
    from dexteach.tasks import make_vec, task_names

    check_choice("task", task_name, task_names())
    overrides = parse_overrides(env)
    return make_vec(task_name, 1, seed=seed, preset=preset, **overrides), overrides


def _subtask_index(task, name: str | None) -> int | None:
    if name is None:
        return None
    check_choice("subtask", name, task.subtasks)
    return list(task.subtasks).index(name)


def _start_states(task, source: str | None, subtask: int | None):
    """``--from-state`` resolved for ``task`` (None without it); warns when the stored task config differs."""
    if source is None:
        return None
    from dexteach.demos.record import StateCodec, task_config_dict
    from dexteach.demos.start_states import config_differences, load_start_states

    starts = load_start_states(source, StateCodec(task), task.name, subtask)
    diff = config_differences(starts.task_config, task_config_dict(task))
    if diff:
        print(f"note: the start states were saved under another task config ({', '.join(diff)} differ); "
              f"pass --env to match it")
    print(f"starting from {len(starts.states)} state(s) of {starts.source}")
    return starts


def check_new_out(out: Path, append: bool, force: bool) -> None:
    """Before any work: an existing demo file is only replaced with --force or added to with --append."""
    _check_out_file(out)
    if append and force:
        raise DexteachError("--append adds to the file, --force replaces it: give one")
    if out.exists() and not (append or force):
        raise DexteachError(f"--out {out} already exists: --append adds the new demos to it, --force replaces it")


#: what a recording setting was before the file format stored it
ABSENT = {"sensing_noise": "white", "strategy": None}


def _kept_episodes(out: Path, task, same: dict | None = None) -> list:
    """--append: the episodes already in `out`, checked to be of this task, dims and task config ([] if none).

    ``same``: recording settings the file's config must share (a setting the file lacks counts as its
    `ABSENT` value, else 0, off: it was recorded before the setting existed).
    """
    from dexteach.demos import load_demos
    from dexteach.demos.record import task_config_dict

    if not out.exists():
        return []
    old = load_demos(out, expect_task=task.name)
    if (old.obs_dim, old.action_dim) != (task.obs_dim, task.action_dim):
        raise DexteachError(f"--append: {out} has obs/action dims {old.obs_dim}/{old.action_dim}, this recording "
                            f"{task.obs_dim}/{task.action_dim}")
    now = json.loads(json.dumps(task_config_dict(task)))  # tuples as lists, as stored
    diff = sorted(k for k in now if old.task_config is not None and old.task_config.get(k) != now[k])
    if diff:
        raise DexteachError(f"--append: {out} was recorded under another task config ({', '.join(diff)} differ); "
                            "pass --env / --preset to match it, or write a new file")
    for key, value in (same or {}).items():
        was = old.config.get(key, ABSENT.get(key, 0.0))
        if was != value:
            raise DexteachError(f"--append: {out} was recorded with {key} {was}, this recording uses {value}; "
                                "write a new file")
    if old.filter_params is not None:  # one file, one filter state: the kept demos go back to their raw actions
        print(f"note: {out} was filtered; its demos are kept with their raw actions (filter the file again)")
    return [ep.with_actions(ep.actions_raw) for ep in old.episodes]


def _demo_writer(out: Path, task, rt, overrides: dict, extra: dict, append: bool = False, same: dict | None = None):
    """A `DemoWriter` saving the file after every episode (and telling about stale temp files it removed).

    ``same``: with ``append``, settings the existing file must share (`_kept_episodes`).
    """
    from dexteach.demos.dataset import DemoWriter
    from dexteach.demos.record import make_dataset

    keep = _kept_episodes(out, task, same) if append else []
    writer = DemoWriter(out, lambda eps: make_dataset(task, eps, rt, overrides, extra), keep=keep)
    if keep:
        print(f"appending to {out}: its {len(keep)} episode(s) are kept, new ones get ids from {len(keep)}")
    for tmp in writer.removed_tmp:
        print(f"removed a stale temp file of an interrupted write: {tmp}")
    return writer


def _check_out_file(out: Path | str | None) -> None:
    """One clear line when an output that must be a file is an existing directory (before any work is done)."""
    if out is not None and Path(out).is_dir():
        raise DexteachError(f"--out {out} is a directory; give a file path, e.g. {Path(out) / 'demos.hdf5'}")


def _default_out(task: str, kind: str) -> Path:
    import time

    return Path("demos") / f"{task}__{kind}__{time.strftime('%Y%m%d-%H%M%S')}.hdf5"


@dataclass
class RecordCmd:
    """Record demonstrations from a hand-tracking source.

    Keys on a terminal: s start, e stop, d discard, n next subtask, q quit; a y/n success prompt follows each
    episode. There is no --execution-noise here (see `demos synth`): a person corrects only what they see, so
    noise is a lesson only where the screen shows it to them in time (a viewer, no headless run); a later option
    could inject it there.
    """

    task: str
    """Task name (see `dexteach tasks`)."""
    source: str = "scripted"
    """Hand source: replay:FILE (npz or demo HDF5), scripted, leap or mediapipe[:CAMERA]."""
    out: Path | None = None
    """Output demo file (default demos/{task}__record__{time}.hdf5)."""
    episodes: int = 1
    """Episodes to record."""
    retargeter: Literal["thesis", "thesis-literal", "signed"] = "thesis"
    """Finger retargeter: Table A.1 (thesis; thesis-literal: exactly as printed) or signed angles."""
    max_steps: int | None = None
    """Steps per episode (default the task's episode length; a replay source stops at its end)."""
    seed: int = 0
    """Env seed."""
    viewer: bool = True
    """Open a live MuJoCo viewer when a display exists."""
    teacher: str = ""
    """Name of the demonstrator (stored per episode)."""
    env: list[str] = field(default_factory=list)
    """Task config overrides as KEY=VALUE, as for `train` (e.g. reward=bidexhands variant=outward)."""
    preset: Literal["default", "thesis"] = "default"
    """Task preset, as for `train` (thesis: Table I noise)."""
    subtask: str | None = None
    """Record only this subtask (e.g. manipulation): every step gets its label; an episode ends --hold-steps
    steps after the subtask's predicate holds (reach: the reach predicate; manipulation: success)."""
    from_state: str | None = None
    """Start each episode from a saved state: a waiting run's states file (.npz), a run dir, or FILE.hdf5:EP:STEP."""
    hold_steps: int = 15
    """With --subtask: steps kept after the subtask is done (0 = stop at once)."""
    append: bool = False
    """Add the new episodes to an existing --out file (same task, dims and task config; its episodes are kept)."""
    force: bool = False
    """Replace an existing --out file (without --append or --force an existing file is refused)."""

    def run(self) -> int:
        """Record; the file is saved after every episode (Ctrl-C keeps the finished ones)."""
        from dexteach.demos.retarget import make_retargeter
        from dexteach.demos.session import SessionConfig, record_session, session_metadata
        from dexteach.demos.sources import Sampler, make_source
        from dexteach.tasks import task_names

        check_choice("task", self.task, task_names())
        out = self.out or _default_out(self.task, "record")
        check_new_out(out, self.append, self.force)
        if self.episodes < 1:
            raise DexteachError("--episodes must be >= 1")
        if self.hold_steps < 0:
            raise DexteachError("--hold-steps must be >= 0")
        task, overrides = _recording_env(self.task, self.seed, self.preset, self.env)
        subtask = _subtask_index(task, self.subtask)
        starts = _start_states(task, self.from_state, subtask)
        src = make_source(self.source)
        max_steps = self.max_steps
        if max_steps is None and hasattr(src, "frames") and hasattr(src, "__len__"):
            max_steps = len(src)  # a replayed recording ends with its frames
        rt = make_retargeter(self.retargeter)
        session = SessionConfig(self.episodes, max_steps, self.viewer, hold_steps=self.hold_steps)
        extra = {"source": self.source, "session": session_metadata(session), "subtask": self.subtask,
                 "from_state": self.from_state}
        writer = _demo_writer(out, task, rt, overrides, extra, self.append)

        def saved(ep) -> None:
            writer.add(ep)
            print(f"saved episode {len(writer)} to {out}")

        try:
            with src:
                record_session(task, Sampler(src), rt, session, teacher=self.teacher, on_episode=saved,
                               start_states=starts.states if starts else None, subtask=subtask)
        except KeyboardInterrupt:
            print(f"interrupted: {len(writer)} finished episode(s) kept in {out}" if writer.added else
                  "interrupted before any episode was finished: nothing written")
            raise
        if not writer.added:
            print("no episodes recorded")
            return 1
        print(f"wrote {out} ({len(writer)} episodes" + (f", {writer.added} new)" if writer.kept else ")"))
        return 0


@dataclass
class SynthCmd:
    """Synthesise demos: scripted imperfect teachers (default) or a trained policy (--expert)."""

    task: str
    """Task name."""
    out: Path
    """Output demo file."""
    count: int = 6
    """Number of demonstrations (teacher k = 0..count-1: different strategies)."""
    strategy: int | None = None
    """Every demo by a teacher of this strategy (one person who keeps one way of doing the task): demo i is
    teacher k = STRATEGY + n i (n: the task's number of strategies), with its seed, speed and habits, so the file
    holds demos STRATEGY, STRATEGY + n, ... of a plain run of n x count demos. None: k = i, the strategies
    taken in turn."""
    seed: int = 0
    """Base seed (demo i uses seed * 1000 + k for its teacher k, which is i without --strategy; with --append, i
    goes on from the demos already in the file)."""
    retargeter: Literal["thesis", "thesis-literal", "signed"] = "thesis"
    """Finger retargeter used on the teachers' hand frames (thesis, thesis-literal: as printed, or signed)."""
    expert: Path | None = None
    """A `dexteach train` run dir: record demos from its policy (mean actions) instead of the teachers."""
    action_noise: float = 0.0
    """Gaussian noise scale added to expert actions (only with --expert)."""
    expert_actions: Literal["sampled", "mean"] = "sampled"
    """With --expert: act with samples of the policy, as its training rollouts did (demo i seeds them with its
    seed, so the demos differ and cover the states around the expert's path), or with its mean (deterministic:
    in a task with one start state every demo is then the same)."""
    env: list[str] = field(default_factory=list)
    """Task config overrides as KEY=VALUE, as for `train` (e.g. reward=bidexhands variant=outward)."""
    preset: Literal["default", "thesis"] = "default"
    """Task preset, as for `train` (thesis: Table I noise)."""
    subtask: str | None = None
    """Record only this subtask (e.g. manipulation, usually with --from-state): every step gets its label; the
    demo ends --hold-steps steps after the subtask's predicate holds (reach: the reach predicate; else success)."""
    from_state: str | None = None
    """Start demo i from saved state i mod n: a waiting run's states file (.npz), a run dir, or FILE.hdf5:EP:STEP."""
    hold_steps: int = 15
    """Steps a teacher keeps holding after success (or reach, with --subtask reach) before it stops, as a person
    stops once the task is done; 0 = stop at success."""
    run_to_end: bool = False
    """Ignore success: every teacher runs its plan to the end (the behaviour before --hold-steps)."""
    max_steps: int | None = None
    """Steps per demo at most (default the task's episode length; a teacher fits its plan into them)."""
    pacing: Literal["timed", "feedback"] = "timed"
    """How the scripted teachers pace their plans: ``timed`` (each phase's command moves along a minimum-jerk
    profile over its duration) or ``feedback`` (the command follows from the current state and a phase ends when
    its goal is met: the recorded action is a function of the observed state and the phase)."""
    sensing_noise: Literal["white", "tracker"] = "white"
    """The scripted teachers' sensing noise on the palm and every tracked joint (docs/demos.md, "Sensing noise"):
    ``white`` (a new draw every frame, std 1.5-3.5 mm per demonstrator) or ``tracker`` (std 0.4-2.2 mm, smoothed in
    time like a hand tracker's output: an AR(1) with a 0.16 s correlation time; its clones succeed more often,
    and IBC-RL on the scissors peaks earlier and then falls)."""
    execution_noise: float = 0.0
    """DART (Laskey et al. 2017): the sim executes clip(a + N(0, SIGMA^2), -1, 1), the file stores the teacher's
    (or with --expert the policy's) clean action a, so the demos show the corrections from the states the noise
    leads to. 0 = off; at most 2. The noise is seeded from each demo's seed. Observations, states, rewards and
    success are those of the noisy execution (what happened), so demos may succeed less often than without."""
    append: bool = False
    """Add the new demos to an existing --out file (same task, dims and task config; its demos are kept)."""
    force: bool = False
    """Replace an existing --out file (without --append or --force an existing file is refused)."""

    def run(self) -> int:
        """Record ``count`` demos; the file is saved after every demo (a kill keeps the finished ones)."""
        import torch

        from dexteach.demos.record import Recorder, check_execution_noise, record_policy_episode
        from dexteach.demos.retarget import make_retargeter
        from dexteach.demos.teachers import make_teacher, synth_episode
        from dexteach.tasks import task_names

        check_choice("task", self.task, task_names())
        check_new_out(self.out, self.append, self.force)
        if self.count < 1:
            raise DexteachError("--count must be >= 1")
        if self.action_noise < 0:
            raise DexteachError("--action-noise must be >= 0")
        if self.action_noise and self.expert is None:
            raise DexteachError("--action-noise needs --expert")
        if self.hold_steps < 0:
            raise DexteachError("--hold-steps must be >= 0")
        sigma = check_execution_noise(self.execution_noise, "--execution-noise")
        if self.max_steps is not None and self.max_steps < 1:
            raise DexteachError("--max-steps must be >= 1")
        if self.strategy is not None:
            from dexteach.demos.teachers import TEACHERS

            if self.expert is not None:
                raise DexteachError("--strategy picks a scripted teacher's strategy, not an --expert's")
            n = TEACHERS[self.task].num_strategies
            if not 0 <= self.strategy < n:
                raise DexteachError(f"--strategy must be 0..{n - 1}: {self.task}'s teachers have {n} strategies")
        if self.expert is not None and (self.subtask or self.from_state):
            raise DexteachError("--subtask and --from-state work with the scripted teachers, not with --expert")
        torch.set_num_threads(1)
        task, overrides = _recording_env(self.task, self.seed, self.preset, self.env)
        subtask = _subtask_index(task, self.subtask)
        starts = _start_states(task, self.from_state, subtask)
        rt = make_retargeter(self.retargeter)
        hold = None if self.run_to_end else self.hold_steps
        if self.expert is not None:
            policy = _load_policy(self.expert, self.task, task, deterministic=self.expert_actions == "mean")
            extra = {"expert": str(self.expert), "action_noise": self.action_noise,
                     "expert_actions": self.expert_actions}
        else:
            rec = Recorder(task, rt, max_steps=self.max_steps, execution_noise=sigma)
            extra = {"teachers": "scripted", "pd": rec.pd_config.to_dict(), "hold_steps": hold,
                     "subtask": self.subtask, "from_state": self.from_state}
            if self.pacing != "timed":  # absent when timed: files without the option stay as they were
                extra["pacing"] = self.pacing
            if self.sensing_noise != "white":  # absent when white: files stay as before the option
                extra["sensing_noise"] = self.sensing_noise
            if self.strategy is not None:  # absent when the strategies are taken in turn
                extra["strategy"] = self.strategy
        if sigma > 0:  # absent when off: files without the option stay as they were
            extra["execution_noise"] = sigma
        same = {"execution_noise": sigma, **({} if self.expert is not None else
                                             {"sensing_noise": self.sensing_noise, "strategy": self.strategy})}
        writer = _demo_writer(self.out, task, rt, overrides, extra, self.append, same=same)
        first = len(writer)  # --append: demo numbers (teacher k, seed) go on from the file's, as one longer run
        try:
            for i in range(first, first + self.count):
                k = i if self.strategy is None else self.strategy + n * i  # the teacher (demonstrator index)
                seed = self.seed * 1000 + k
                if self.expert is not None:
                    torch.manual_seed(seed)  # the policy's samples: each demo its own, reproducibly
                    ep = record_policy_episode(task, policy, self.action_noise, seed=seed,
                                               max_steps=self.max_steps, teacher=f"expert:{self.expert.name}",
                                               execution_noise=sigma)
                else:
                    start = starts.states[i % len(starts.states)] if starts else None
                    teacher = make_teacher(self.task, k, seed, pacing=self.pacing, sensing=self.sensing_noise)
                    ep = synth_episode(rec, teacher, seed=seed, hold_steps=hold,
                                       start_state=start, subtask=subtask)
                    if start is not None:
                        ep.extra["start_state"] = start.label
                writer.add(ep)
                per = ", ".join(f"{name} {int((ep.subtask == s).sum())}" for s, name in enumerate(task.subtasks))
                print(f"demo {i}: {ep.teacher} {ep.num_steps} steps ({per}), return {ep.rewards.sum():.1f}, "
                      f"success {ep.succeeded}", flush=True)
        except KeyboardInterrupt:
            print(f"interrupted: {len(writer)} finished demo(s) kept in {self.out}")
            raise
        new = f", {writer.added} new" if writer.kept else ""
        print(f"wrote {self.out} ({len(writer)} demos of {self.task}{new})")
        return 0


def _load_policy(run_dir: Path, task_name: str, task, deterministic: bool = True):
    from dexteach.rl.run import actor, load_policy, load_run

    cfg, _ = load_run(run_dir)
    if cfg.task != task_name:
        raise DexteachError(f"{run_dir} trained task {cfg.task!r}, not {task_name!r}")
    return actor(load_policy(run_dir, cfg, task.obs_dim, task.action_dim)[0], deterministic)


@dataclass
class InfoCmd:
    """Summarise a demo file: per episode and per subtask."""

    path: tyro.conf.Positional[Path]
    """Demo file."""
    task: str | None = None
    """Fail unless the file holds demos of this task."""
    json: bool = False
    """Print JSON instead of text."""

    def run(self) -> int:
        """Print the summary."""
        ds = _load(self.path, self.task)
        rows = []
        for i, ep in enumerate(ds.episodes):
            sub = {name: {"steps": int((ep.subtask == s).sum()),
                          "return": float(ep.rewards[ep.subtask == s].sum())} for s, name in enumerate(ds.subtasks)}
            # a policy's demo has no hand frames: nothing was tracked, so nothing was lost
            lost = None if ep.source == "policy" else (~ep.hand_valid.any(-1)).sum(0).tolist()
            rows.append({"episode": i, "teacher": ep.teacher, "steps": ep.num_steps,
                         "return": float(ep.rewards.sum()), "succeeded": ep.succeeded, "subtasks": sub,
                         "tracking_lost_steps": lost})
        execution_noise = float(ds.config.get("execution_noise", 0.0))  # absent: recorded without (or before it)
        # the scripted teachers' pacing (absent: timed, the only one before it); None for other sources
        scripted = ds.config.get("teachers") == "scripted"
        pacing = ds.config.get("pacing", "timed") if scripted else None
        sensing = ds.config.get("sensing_noise", "white") if scripted else None  # absent: white, as before it
        strategy = ds.config.get("strategy") if scripted else None  # absent: the strategies in turn
        meta = {"task": ds.task, "episodes": ds.num_episodes, "retargeter": ds.retargeter,
                "filter": ds.filter_params, "execution_noise": execution_noise, "pacing": pacing,
                "sensing_noise": sensing, "strategy": strategy,
                "git_commit": ds.git_commit, "task_config": ds.task_config}
        if self.json:
            print(json.dumps({**meta, "per_episode": rows}, indent=2))
            return 0
        tc = ds.task_config or {}
        print(f"{self.path}: {ds.task}, {ds.num_episodes} episodes, retargeter {ds.retargeter or '-'}, "
              f"filter {ds.filter_params or 'none'}, execution noise {execution_noise:g}"
              + (" (stored actions are the clean ones; obs, success and returns those of the noisy execution)"
                 if execution_noise else "")
              + (f", {pacing} teachers, {sensing} sensing noise" if pacing else "")
              + (f", every demo strategy {strategy}" if strategy is not None else "")
              + f", reward {tc.get('reward', '?')}, obs layout {tc.get('obs_layout', '?')}")
        for r in rows:
            subs = "  ".join(f"{n}: {v['steps']} steps / {v['return']:.1f}" for n, v in r["subtasks"].items())
            print(f"  [{r['episode']}] {r['teacher'] or '-'}: {r['steps']} steps, return {r['return']:.1f}, "
                  f"success {r['succeeded']}, "
                  + ("no hand tracking (a policy's demo)" if r["tracking_lost_steps"] is None
                     else f"lost R/L {r['tracking_lost_steps']}") + f"; {subs}")
        return 0


@dataclass
class ReplayCmd:
    """Replay a recorded episode by states (exact) or by actions (reports divergence)."""

    path: tyro.conf.Positional[Path]
    """Demo file."""
    task: str | None = None
    """Fail unless the file holds demos of this task."""
    mode: Literal["states", "actions"] = "states"
    """states: exact state replay; actions: open loop from the reset."""
    episode: int = 0
    """Episode index."""
    raw: bool = False
    """With --mode actions: replay actions_raw instead of the (possibly filtered) actions."""
    video: Path | None = None
    """Also write env 0 to this MP4."""

    def run(self) -> int:
        """Replay and print the max errors."""
        from dexteach.demos.replay import replay_episode

        r = replay_episode(_load(self.path, self.task), self.episode, self.mode, raw=self.raw, video=self.video)
        print(json.dumps({"episode": self.episode, "mode": self.mode, "steps": int(r.obs_err.size),
                          "max_obs_err": r.max_obs_err, "max_state_err": r.max_state_err,
                          "return": float(r.rewards.sum())}))
        return 0


@dataclass
class FilterCmd:
    """Apply the thesis filters (eq 15-16) to actions_raw; raw actions are kept, so it can be re-run."""

    path: tyro.conf.Positional[Path]
    """Demo file."""
    a_threshold: float = 0.02
    """Eq 15: components with |a| below this become 0."""
    epsilon: float = 0.1
    """Eq 16: components farther than this from their neighbours' mean are replaced by it."""
    k: int = 6
    """Eq 16: number of neighbours."""
    neighbourhood: Literal["time", "state"] = "time"
    """Neighbours in time or in observation space."""
    out: Path | None = None
    """Output file (default: overwrite the input, atomically)."""

    def run(self) -> int:
        """Filter and save."""
        from dexteach.demos import save_demos
        from dexteach.filters import FilterConfig

        _check_out_file(self.out)
        ds = _nonempty(_load(self.path), self.path, "filter")
        f = ds.filtered(FilterConfig(self.a_threshold, self.epsilon, self.k, self.neighbourhood))
        path = save_demos(f, self.out or self.path)
        changed = np.mean([np.mean(ep.actions != ep.actions_raw) for ep in f.episodes])
        print(f"wrote {path}: {f.num_episodes} episodes filtered ({changed:.1%} of action components changed)")
        return 0


@dataclass
class PlotCmd:
    """The thesis Fig. 4: first principal component of the actions over time, raw vs filtered."""

    path: tyro.conf.Positional[Path]
    """Demo file (filter it first to see a difference)."""
    out: Path = Path("demos_pca.png")
    """Output PNG."""

    def run(self) -> int:
        """Plot."""
        from dexteach.demos.plot import plot_action_pca

        print(f"wrote {plot_action_pca(_load(self.path), self.out)}")
        return 0


@dataclass
class ExportCmd:
    """Export demos to robomimic HDF5 or a Minari dataset."""

    path: tyro.conf.Positional[Path]
    """Demo file."""
    format: Literal["robomimic", "minari"]
    """Target format."""
    out: str
    """robomimic: output .hdf5; minari: dataset id (e.g. dexteach/task/teacher-v0)."""

    def run(self) -> int:
        """Export."""
        from dexteach.demos import export
        from dexteach.demos.dataset import export_minari

        if self.format == "robomimic":
            _check_out_file(self.out)
        ds = _nonempty(_load(self.path), self.path, "export")
        if self.format == "robomimic":
            print(f"wrote {export.export_robomimic(ds, self.out)}")
        else:
            out = export_minari(ds, self.out)
            print(f"created Minari dataset {self.out} at {out.storage.data_path}")
        return 0
