"""``dexteach train``, ``dexteach eval`` and ``dexteach teach-cmd``: the learning engine on the command line.

Envs come from `make_env`: ``--task toy`` is `dexteach.rl.toy.ToyVecEnv` (no simulator needed), every other
task goes through ``dexteach.make_vec`` (imported lazily). A run dir's files (config, run.json, metrics,
checkpoint, commands/, the trainer's lock and state, env.json) are named and read by `dexteach.rundir`.
``train`` holds the run dir's lock while it runs: a second ``train`` into it (``--resume`` and ``--force``
too) is refused naming the live pid. SIGTERM or SIGINT stops it with a final checkpoint and exit status
128 + the signal's number (143, 130), so a caller can tell a stopped run from a finished one.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from dexteach.envs.vec import make_env, run_env_kwargs
from dexteach.errors import DexteachError
from dexteach.rl.config import PRESETS, TrainConfig, apply_overrides, thesis

RUNS_DIR = Path("runs")


def config_flags(cls: type = TrainConfig, prefix: str = "") -> dict[str, str]:
    """Every ``dexteach train`` flag of a config field (names, aliases, ``--no-`` forms) -> its dotted key."""
    import dataclasses
    import typing

    out: dict[str, str] = {}
    hints = typing.get_type_hints(cls, include_extras=True)
    for f in dataclasses.fields(cls):
        hint, key = hints[f.name], prefix + f.name
        base = typing.get_args(hint)[0] if typing.get_origin(hint) is Annotated else hint
        if tyro.conf.Suppress in getattr(hint, "__metadata__", ()):  # env_kwargs: --env and --backend fill it
            continue
        if dataclasses.is_dataclass(base):
            out |= config_flags(base, key + ".")
            continue
        names = ["--" + key.replace("_", "-")]
        names += [a for m in getattr(hint, "__metadata__", ()) for a in getattr(m, "aliases", None) or ()]
        if base is bool:
            names += [_negated(n) for n in names]
        out |= dict.fromkeys(names, key)
    return out


def _negated(flag: str) -> str:
    """The off switch tyro gives a bool flag: --progress -> --no-progress, --log.progress -> --log.no-progress."""
    head, dot, name = flag[2:].rpartition(".")
    return f"--{head}{dot}no-{name}"


def given_flags(args: list[str]) -> list[str]:
    """The flags in `args` as typed (``--a.b-c=1`` -> ``--a.b-c``; underscores read as dashes), in order."""
    return list(dict.fromkeys(a.split("=", 1)[0].replace("_", "-") for a in args if a.startswith("--") and a != "--"))


def load_run_demos(spec: str, cfg: Any, where: str) -> tuple[Any, dict[str, Any]]:
    """Load ``spec`` (``PATH`` or ``PATH:0,2,5``) and `prepare_run_demos` them."""
    from dexteach.demos.source import load_demo_source

    return prepare_run_demos(load_demo_source(spec), spec, cfg, where)


def prepare_run_demos(demos: Any, spec: str, cfg: Any, where: str) -> tuple[Any, dict[str, Any]]:
    """Demos as the run uses them (Algorithm 1 lines 3-5), plus what the ``demos`` event reports.

    For a simulator task, rescore them under the run's task config when its reward, layout or other scoring
    fields differ from the recording's (`dexteach.demos.rescore`); then filter them with ``cfg.filter`` (eq 15-16;
    ``method='none'`` keeps the raw actions, recorded as such). The trainer uses the same for added demos.
    """
    info: dict[str, Any] = {"source": str(spec), "episodes": demos.num_episodes}
    if cfg.task != "toy":
        import dataclasses

        from dexteach.demos import DemoDataset
        from dexteach.demos import rescore as rs
        from dexteach.demos.selector import parse_demo_spec

        run_cfg = rs.run_task_config(cfg.task, cfg.env_kwargs)
        if isinstance(demos, DemoDataset):
            recorded, note = rs.recorded_task_config(demos, parse_demo_spec(spec)[0])
            if note:
                print(f"dexteach train: note: {where}: {note}", file=sys.stderr)
            rs.check_same_physics(recorded, run_cfg, where)
            changed = rs.scoring_differs(recorded, run_cfg)
            if changed:
                demos = rs.rescore(demos, run_cfg, where)
            info |= {"rescored": changed, "task_config_note": note}
        else:  # npz: no states; fine only where the run scores as the task's defaults do
            changed = rs.scoring_differs(dataclasses.asdict(type(run_cfg)()), run_cfg)
            if changed:
                raise DexteachError(f"{where} holds no simulator states (npz), so it cannot be rescored for this "
                                    f"run's {', '.join(changed)}; use a recorded demo file")
    demos = demos.filtered(cfg.filter)
    info |= {"pairs": int(len(demos.arrays()[0])), "filter": cfg.filter.to_dict(),
             "changed_share": round(demos.changed_share(), 6)}
    return demos, info


@dataclass
class TrainCmd:
    """Train a policy with ppo, warm-start (BC then PPO) or ibc-rl (subtasks + BC + active replay).

    Every training config field is a flag (--seed, --ppo.learning-rate, --bc.epochs, --stuck.window, ...) whose
    default comes from --preset: `dexteach train --preset small --help` shows the small preset's.
    """

    preset: Literal["thesis", "small"] = "thesis"
    """Config preset, the defaults the flags below override: 'thesis' (Table II, 512 envs) or 'small'
    ([256,256,128], 64 envs, fixed lr 1e-4). A simulator task also gets Table I's state and noise with 'thesis'."""
    demos: Path | None = None
    """Demonstrations: a .npz (obs, actions, subtask, episode, reward) or a file dexteach.demos reads."""
    replay_demos: Path | None = None
    """Optional separate demos D_m for active replay (default: the --demos set)."""
    config: Annotated[TrainConfig, tyro.conf.arg(name="")] = field(default_factory=thesis)
    out: Path | None = None
    """Run dir (default runs/{task}__{method}__{seed}__{time})."""
    resume: Path | None = None
    """Continue the run in this dir from its checkpoint. It keeps every setting of the run (giving any other flag
    is an error); only --iterations (the new total), --progress/--no-progress, --no-tensorboard, --console and an
    unchanged --device may go with it."""
    force: bool = False
    """Start over in an --out dir that already holds a run (its run files are removed)."""
    backend: Literal["c", "warp"] | None = None
    """Physics backend of a simulator task: the MuJoCo C engine (CPU; default) or MuJoCo Warp (--device
    cuda|cpu)."""
    env: list[str] = field(default_factory=list)
    """Task config overrides as KEY=VALUE, e.g. reward=bidexhands obs_layout=thesis variant=outward."""
    cfg: list[str] = field(default_factory=list)
    """Shorthand for the config flags: dotted field names with JSON values, e.g. bc.epochs=5 stuck.window=50
    curriculum.weight=[0.6] ppo.mode=reference. The same fields and checks; a field goes here or as its flag,
    not both."""
    console: bool = False
    """Also serve the teacher's console for this run on 127.0.0.1 (its own process; stops with the run)."""
    console_port: int = 8765
    """Port of --console (0: any free port; the URL is printed)."""
    given: tyro.conf.Suppress[tuple[str, ...]] = ()
    """The flags given on the command line (`from_args` sets them): what --resume refuses, what --cfg must not
    repeat, whether --task was given."""

    RESUME_FLAGS = ("--resume", "--iterations", "--progress", "--no-progress", "--log.progress", "--log.no-progress",
                    "--tensorboard", "--no-tensorboard", "--log.tensorboard", "--log.no-tensorboard", "--device",
                    "--console", "--no-console", "--console-port")  # all other settings come from the run dir

    @classmethod
    def from_args(cls, args: list[str], prog: str) -> TrainCmd:
        """Parse `args` with tyro, the config defaults taken from the --preset in them; note the flags given."""
        preset = None
        for i, arg in enumerate(args):  # the last --preset wins, as in tyro
            if arg == "--preset" and i + 1 < len(args):
                preset = args[i + 1]
            elif arg.startswith("--preset="):
                preset = arg.split("=", 1)[1]
        default = cls(preset=preset, config=PRESETS[preset]()) if preset in PRESETS else cls()
        cmd = tyro.cli(cls, args=args, prog=prog, description=cls.__doc__, default=default)
        cmd.given = tuple(given_flags(args))
        return cmd

    def _resume_config(self) -> tuple[Any, dict[str, Any], Path]:
        assert self.resume is not None
        kept = [flag for flag in self.given if flag not in self.RESUME_FLAGS]
        if kept:
            raise DexteachError(f"--resume keeps the run's settings; drop {', '.join(kept)} (only --iterations, "
                                "--progress, --no-tensorboard and an unchanged --device may go with it)")
        from dexteach import rundir
        from dexteach.rl.run import load_run  # imported on use: the CLI starts without torch

        rundir.refuse_if_live(self.resume)
        cfg, run = load_run(self.resume)
        if "--device" in self.given and self.config.device != cfg.device:
            raise DexteachError(f"--device {self.config.device} differs from the run's {cfg.device!r}: a resume "
                                "keeps it")
        if "--iterations" in self.given:
            cfg.iterations = self.config.iterations
        cfg.log.progress = self.config.log.progress
        cfg.log.tensorboard = cfg.log.tensorboard and self.config.log.tensorboard
        return cfg, run, self.resume

    def _config(self) -> tuple[Any, dict[str, Any], Path]:
        import copy

        from dexteach.commands.common import parse_overrides

        if self.resume is not None:
            return self._resume_config()
        if "--task" not in self.given:
            raise DexteachError("--task is required (or --resume RUN_DIR)")
        by_key = {key: flag for flag, key in config_flags().items() if flag in self.given}
        twice = [p for p in self.cfg if p.split("=", 1)[0] in by_key]
        if twice:  # one route per field: its flag or --cfg
            raise DexteachError("a field given twice: " + ", ".join(f"{by_key[p.split('=', 1)[0]]} and --cfg {p}"
                                                                   for p in twice) + "; give each field once")
        cfg = copy.deepcopy(self.config)
        if cfg.task != "toy":  # simulator tasks: the thesis preset = Table I's state + noise; backend, overrides
            cfg.env_kwargs = {"preset": "thesis" if self.preset == "thesis" else "default",
                              "backend": self.backend or "c", **parse_overrides(self.env)}
        apply_overrides(cfg, parse_overrides(self.cfg))  # before the env is built: a bad value fails in one line
        from dexteach.demos.selector import parse_demo_spec

        for flag, spec in (("--demos", self.demos), ("--replay-demos", self.replay_demos)):
            if spec is not None and not parse_demo_spec(spec)[0].is_file():  # also for ppo, which ignores them
                raise DexteachError(f"{flag} {spec}: no such demo file")
        run = {
            "task": cfg.task,
            "demos": None if self.demos is None else str(self.demos.resolve()),
            "replay_demos": None if self.replay_demos is None else str(self.replay_demos.resolve()),
        }
        out = self.out or RUNS_DIR / f"{cfg.task}__{cfg.method}__{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
        from dexteach import rundir

        rundir.refuse_if_live(out)  # before anything is built; `run` takes the lock itself
        if rundir.is_run_dir(out) and not self.force:
            raise DexteachError(f"{out} already holds a run: --resume {out} continues it, --force starts over")
        return cfg, run, out

    def run(self) -> int:
        """Build env, demos and trainer; train; return 0 (128 + the signal's number when a signal stopped it)."""
        from dexteach import rundir
        from dexteach.demos.source import load_teacher_file
        from dexteach.rl.runio import CHECKPOINT, load_checkpoint
        from dexteach.rl.states import task_config_json
        from dexteach.rl.trainer import Trainer, stop_on_signals

        cfg, run, out = self._config()
        from dexteach.rl.config import check_device

        check_device(cfg.device, "--device", available=True)
        state = None
        if self.resume is not None:  # read and check the checkpoint before anything is built or written
            ckpt = out / CHECKPOINT
            if not ckpt.is_file():
                raise DexteachError(f"no checkpoint in {out}")
            state = load_checkpoint(ckpt)
            if cfg.iterations < state["iteration"]:
                raise DexteachError(f"--iterations {cfg.iterations} is below the checkpoint's iteration "
                                    f"{state['iteration']} ({ckpt})")
        loaded = {}
        if cfg.method != "ppo":
            for key in ("demos", "replay_demos"):
                if run.get(key):
                    loaded[key] = load_run_demos(run[key], cfg, f"--{key.replace('_', '-')} {run[key]}")
        demos, replay = (loaded[k][0] if k in loaded else None for k in ("demos", "replay_demos"))
        env_kwargs = cfg.env_kwargs if self.resume is None else run_env_kwargs(cfg.task, cfg.env_kwargs,
                                                                                run.get("task_config"))
        env = make_env(cfg.task, cfg.num_envs, seed=cfg.seed, device=cfg.device, **env_kwargs)
        started = json.loads(task_config_json(env))  # the physics it starts in ({} for the toy env)
        if started and not run.get("task_config"):
            run["task_config"] = started
        trainer = Trainer(cfg, env, demos=demos, replay_demos=replay, run_dir=out, load_demos=load_teacher_file,
                          prepare_demos=lambda d, spec: prepare_run_demos(d, spec, cfg, f"add-demos {spec}")[0])
        lock = rundir.hold_lock(out)  # held until this process ends: RunDirBusy when another trainer has it
        if state is not None:
            trainer.restore(state, out / CHECKPOINT)
        elif self.force:
            rundir.clear_run_dir(out)  # only now: bad input above leaves the old run as it was
        for key, (_, info) in loaded.items():  # after a restore, which starts the event list afresh
            flag = "--" + key.replace("_", "-")
            trainer.log_event("demos", f"{flag}: {info['episodes']} demo(s), {info['pairs']} pairs, filter "
                              f"{cfg.filter.method} ({info['changed_share']:.1%} of action components changed)"
                              + (f", rescored for {', '.join(info['rescored'])}" if info.get("rescored") else ""),
                              which=key, **info)
        rundir.write_json(out / rundir.RUN, run)
        page = None
        if self.console:  # its own process: rendering and a crashed page never touch the trainer
            from dexteach.console.server import spawn

            page = spawn(out, "127.0.0.1", self.console_port)
        try:
            with stop_on_signals(trainer):
                last = trainer.train()
        finally:
            if page is not None:
                page.terminate()
            lock.release()
        print(
            json.dumps(
                {
                    "run_dir": str(out),
                    "iteration": trainer.iteration,
                    "mean_episode_return": last.get("mean_episode_return"),
                    "success_rate": last.get("success_rate"),
                }
            )
        )
        if trainer.stopped is not None:
            print(f"dexteach train: stopped by {trainer.stopped['text']}; `dexteach train --resume {out}` goes on",
                  file=sys.stderr)
            return 128 + trainer.stopped["signal"] if trainer.stopped["signal"] else 1
        return 0


def _check_writable(path: Path, flag: str) -> None:
    """One line, before any work, when a file cannot be created at `path` (no folder, read-only, /proc ...)."""
    import tempfile

    if path.is_dir():
        raise DexteachError(f"{flag} {path} is a directory; give a file path")
    try:
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}.", suffix=".probe"):
            pass
    except OSError as exc:
        raise DexteachError(f"{flag} {path}: cannot write there ({exc.strerror or exc})") from None


def _record_video(env: Any, policy: Any, path: Path, steps: int) -> None:
    """Hook for --video: roll `policy` for `steps` steps and write env 0's frames to `path` (dexteach.render).

    Needs a simulator env (``model`` and ``render_data``, what ``dexteach.render.FrameRenderer`` reads).
    """
    if not (hasattr(env, "model") and hasattr(env, "render_data")):
        raise DexteachError(f"video needs a renderable simulator env; {type(env).__name__} is not one")
    from dexteach import render

    render.write_video(path, render.rollout_frames(env, policy, steps))


@dataclass
class EvalCmd:
    """Evaluate a run's checkpoint with the deterministic (mean) policy; print a JSON line."""

    run_dir: tyro.conf.Positional[Path]
    """Run dir written by dexteach train."""
    episodes: int = 10
    """Episodes to evaluate."""
    video: Path | None = None
    """Also record a video of env 0 to this .mp4 (needs a renderable env)."""
    device: str | None = None
    """Torch device (default: the run's)."""
    iteration: int | None = None
    """Evaluate the policy kept at this iteration (a run trained with --cfg log.keep_every=N) instead of the
    checkpoint's latest one."""
    kept: bool = False
    """Evaluate every policy the run kept (--cfg log.keep_every=N), oldest first, one JSON line each: its frozen
    learning curve, e.g. to find the best one."""
    deterministic: bool = True
    """Act with the policy's mean; --no-deterministic samples from it, as during training (seeded, so a
    checkpoint evaluates to the same numbers every time)."""

    def run(self) -> int:
        """Roll out until `episodes` episodes finish; print mean return, success and normalised return."""
        from dexteach.rl.run import checkpoint_of, kept_iterations, kept_policy_of, load_run

        cfg, run = load_run(self.run_dir)
        if self.kept and (self.iteration is not None or self.video is not None):
            raise DexteachError("--kept evaluates every kept policy: it goes without --iteration and --video")
        if self.kept:
            iterations: list[int | None] = list(kept_iterations(self.run_dir))
            if not iterations:
                raise DexteachError(f"{self.run_dir} keeps no policies (train with --cfg log.keep_every=N)")
        else:
            iterations = [self.iteration]
            if self.iteration is None:  # one line before the env is built when the file is missing
                checkpoint_of(self.run_dir)
            else:
                kept_policy_of(self.run_dir, self.iteration)
        if self.episodes < 1:
            raise DexteachError("--episodes must be >= 1")
        from dexteach.rl.config import check_device

        device = check_device(self.device or cfg.device, "--device", available=True)
        if self.video is not None:
            _check_writable(self.video, "--video")
        for iteration in iterations:  # each as a call of its own would: a fresh env, the same seeds
            self._evaluate(cfg, run, device, iteration)
        return 0

    def _evaluate(self, cfg: Any, run: Any, device: str, iteration: int | None) -> None:
        import torch

        from dexteach.rl.run import EVAL_SEED_OFFSET, actor, evaluate, load_policy, thread_counts
        from dexteach.threads import num_threads

        env = make_env(
            cfg.task,
            min(self.episodes, cfg.num_envs),
            seed=cfg.seed + EVAL_SEED_OFFSET,
            device=device,
            **run_env_kwargs(cfg.task, cfg.env_kwargs, run.get("task_config")),
        )
        policy, state = load_policy(self.run_dir, cfg, env.obs_dim, env.action_dim, device, iteration)
        act = actor(policy, self.deterministic)
        torch.manual_seed(cfg.seed + EVAL_SEED_OFFSET)  # the sampled policy's draws: the same on every call
        with num_threads(thread_counts(cfg, policy)[1]):  # as the run's rollouts: the same numbers on any machine
            result = evaluate(env, act, self.episodes)
        print(
            json.dumps(
                {
                    "iteration": state["iteration"],
                    "episodes": result.episodes,
                    "policy": "mean" if self.deterministic else "sampled",
                    "mean_return": result.mean_return,
                    "success_rate": result.success_rate,
                    "success_any_rate": result.success_any_rate,
                    "normalised_return": result.normalised_return,
                }
            ),
            flush=True,
        )
        if self.video is not None:
            _record_video(env, act, self.video, env.max_episode_steps)


@dataclass
class TeachCmd:
    """Send a teacher command to a running ``dexteach train`` (polled once per iteration).

    Checks before sending: RUN_DIR is a run dir, the command takes the argument given, and for add-demos that
    PATH is a demo file for the run's task and dims, and a trainer is live in RUN_DIR (its lock); when none is,
    nothing is sent and the line says why. A command the same as the latest one still pending is not sent
    again.
    """

    run_dir: tyro.conf.Positional[Path]
    """Run dir of the training run."""
    command: tyro.conf.Positional[Literal["replay", "next-subtask", "pause", "resume", "add-demos", "continue"]]
    """replay demos now, move to the next subtask, pause, resume, add demos, continue without demos."""
    path: tyro.conf.Positional[Path | None] = None
    """Demo file for add-demos."""

    def run(self) -> int:
        """Check, write the command file atomically; print where and whether a trainer listens."""
        from dexteach import rundir
        from dexteach.demos.source import load_teacher_file
        from dexteach.rl.control import load_teacher_demos, send_command

        if not self.run_dir.is_dir():
            raise DexteachError(f"run dir not found: {self.run_dir}")
        if not rundir.is_run_dir(self.run_dir):
            raise DexteachError(f"{self.run_dir} is not a run dir (no {', '.join(rundir.MARKERS)}): nothing sent")
        if self.command == "add-demos":
            if self.path is None:
                raise DexteachError("add-demos needs a PATH to a demo file")
            demos = load_teacher_demos(self.path, load_teacher_file, self.run_dir)
            what = f"add-demos {self.path} ({demos.num_episodes} episode(s))"
        elif self.path is not None:
            raise DexteachError(f"{self.command} takes no PATH, got {self.path}")
        else:
            what = self.command
        sent = send_command(self.run_dir, self.command, None if self.path is None else str(self.path))
        _, why = rundir.trainer_status(self.run_dir)
        if sent.merged:
            print(f"not sent again: {what} is already pending -> {sent.path} ({why}; it applies it once)")
        else:
            print(f"sent {what} -> {sent.path} ({why}; it polls once per iteration)")
        return 0
