"""``dexteach train``, ``dexteach eval`` and ``dexteach teach-cmd``: the learning engine on the command line.

Envs come from `make_env`: ``--task toy`` is `dexteach.rl.toy.ToyVecEnv` (no simulator needed), every other
task goes through ``dexteach.make_vec`` (imported lazily). A run dir holds config.json (the resolved
`TrainConfig`), run.json (task, demo paths), git.txt, metrics.jsonl, tb/, checkpoint.pt and commands/.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import tyro

from dexteach.errors import DexteachError

RUNS_DIR = Path("runs")


def make_env(task: str, num_envs: int, seed: int = 0, device: str = "cpu", **kwargs: Any) -> Any:
    """A VecEnv for `task`: the rl toy env for 'toy', else ``dexteach.make_vec``."""
    if task == "toy":
        from dexteach.rl.toy import ToyVecEnv

        return ToyVecEnv(num_envs, seed=seed, device=device, **kwargs)
    try:
        from dexteach import make_vec
    except ImportError as exc:
        raise DexteachError(f"task {task!r} needs dexteach.make_vec, which is not available ({exc})") from exc
    return make_vec(task, num_envs, seed=seed, device=device, **kwargs)


def apply_overrides(cfg: Any, pairs: list[str]) -> None:
    """Set dotted config fields from ``KEY=VALUE`` strings (values parsed as JSON, else kept as strings)."""
    import dataclasses

    from dexteach.commands.sim import _parse_config

    for key, value in _parse_config(pairs).items():
        obj, *path = [cfg, *key.split(".")]
        for name in path[:-1]:
            if not dataclasses.is_dataclass(getattr(obj, name, None)):
                raise DexteachError(f"unknown config section {name!r} in {key!r}")
            obj = getattr(obj, name)
        names = {f.name for f in dataclasses.fields(obj)}
        if path[-1] not in names:
            raise DexteachError(f"unknown config key {key!r}; valid keys here: {', '.join(sorted(names))}")
        setattr(obj, path[-1], tuple(value) if isinstance(value, list) else value)
    from dexteach.rl.config import validate

    validate(cfg)  # before the env is built: a bad num_envs or section fails here, in one line


def _load_run(run_dir: Path) -> tuple[Any, dict[str, Any]]:
    from dexteach.rl.config import TrainConfig, from_dict

    cfg_path, run_path = run_dir / "config.json", run_dir / "run.json"
    if not cfg_path.is_file() or not run_path.is_file():
        raise DexteachError(f"{run_dir} is not a run dir (config.json / run.json missing)")
    cfg = from_dict(TrainConfig, json.loads(cfg_path.read_text()))
    return cfg, json.loads(run_path.read_text())


@dataclass
class TrainCmd:
    """Train a policy with ppo, warm-start (BC then PPO) or ibc-rl (subtasks + BC + active replay)."""

    task: str | None = None
    """Task name ('toy' for the built-in toy env); taken from the run dir with --resume."""
    method: Literal["ppo", "warm-start", "ibc-rl"] = "ibc-rl"
    """Learning method."""
    demos: Path | None = None
    """Demonstrations: a .npz (obs, actions, subtask, episode, reward) or a file dexteach.demos reads."""
    replay_demos: Path | None = None
    """Optional separate demos D_m for active replay (default: the --demos set)."""
    preset: Literal["thesis", "small"] = "thesis"
    """Config preset: 'thesis' (Table II, 512 envs) or 'small' ([256,256,128], 64 envs)."""
    seed: int | None = None
    """Random seed (preset default 0)."""
    iterations: int | None = None
    """Total iterations (preset default 4000); with --resume, the new total."""
    num_envs: int | None = None
    """Parallel envs (preset default)."""
    device: str | None = None
    """Torch device (default cpu)."""
    on_missing_demos: Literal["wait", "continue"] | None = None
    """When a subtask has no demos: wait for teach-cmd, or continue without BC (default wait)."""
    out: Path | None = None
    """Run dir (default runs/{task}__{method}__{seed}__{time})."""
    resume: Path | None = None
    """Continue the run in this dir from its checkpoint."""
    progress: bool = True
    """Show the progress bar."""
    tensorboard: bool = True
    """Write TensorBoard scalars."""
    backend: Literal["c", "warp"] = "c"
    """Physics backend of a simulator task: the MuJoCo C engine (CPU) or MuJoCo Warp (--device cuda|cpu)."""
    env: list[str] = field(default_factory=list)
    """Task config overrides as KEY=VALUE, e.g. reward=bidexhands obs_layout=thesis variant=outward."""
    cfg: list[str] = field(default_factory=list)
    """Training config overrides as dotted KEY=VALUE (JSON values), e.g. bc.epochs=5 bc.replay_epochs=2
    stuck.window=50 curriculum.weight=[0.6] episode_window=64 ppo.mode=reference (see docs/learning.md)."""

    def _config(self) -> tuple[Any, dict[str, Any], Path]:
        from dexteach.rl.config import PRESETS

        if self.resume is not None:
            cfg, run = _load_run(self.resume)
            if self.iterations is not None:
                cfg.iterations = self.iterations
            return cfg, run, self.resume
        if not self.task:
            raise DexteachError("--task is required (or --resume RUN_DIR)")
        cfg = PRESETS[self.preset]()
        cfg.task, cfg.method = self.task, self.method
        for name in ("seed", "iterations", "num_envs", "device"):
            if getattr(self, name) is not None:
                setattr(cfg, name, getattr(self, name))
        if self.on_missing_demos is not None:
            cfg.curriculum.on_missing_demos = self.on_missing_demos
        if self.task != "toy":  # simulator tasks: Table I noise with the thesis preset, backend, overrides
            from dexteach.commands.sim import _parse_config

            cfg.env_kwargs = {"preset": "thesis" if self.preset == "thesis" else "default",
                              "backend": self.backend, **_parse_config(self.env)}
        cfg.log.progress, cfg.log.tensorboard = self.progress, self.tensorboard
        apply_overrides(cfg, self.cfg)
        run = {
            "task": self.task,
            "demos": None if self.demos is None else str(self.demos.resolve()),
            "replay_demos": None if self.replay_demos is None else str(self.replay_demos.resolve()),
        }
        out = self.out or RUNS_DIR / f"{self.task}__{self.method}__{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
        return cfg, run, out

    def run(self) -> int:
        """Build env, demos and trainer; train; return 0."""
        from dexteach.rl.demos import load_demo_source
        from dexteach.rl.runio import CHECKPOINT, atomic_write_text
        from dexteach.rl.trainer import Trainer

        cfg, run, out = self._config()
        demos = None if not run.get("demos") else load_demo_source(run["demos"])
        replay = None if not run.get("replay_demos") else load_demo_source(run["replay_demos"])
        if cfg.method == "ppo":
            demos = replay = None
        env = make_env(cfg.task, cfg.num_envs, seed=cfg.seed, device=cfg.device, **cfg.env_kwargs)
        trainer = Trainer(cfg, env, demos=demos, replay_demos=replay, run_dir=out)
        if self.resume is not None:
            ckpt = out / CHECKPOINT
            if not ckpt.is_file():
                raise DexteachError(f"no checkpoint in {out}")
            trainer.load(ckpt)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "run.json", json.dumps(run, indent=2))
        last = trainer.train()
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
        return 0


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
    deterministic: bool = True
    """Act with the policy's mean; --no-deterministic samples from it, as during training."""

    def run(self) -> int:
        """Roll out until `episodes` episodes finish; print mean return, success and normalised return."""
        import torch

        from dexteach.rl.actor_critic import ActorCritic
        from dexteach.rl.runio import CHECKPOINT, load_checkpoint

        cfg, _ = _load_run(self.run_dir)
        if not (self.run_dir / CHECKPOINT).is_file():
            raise DexteachError(f"no checkpoint in {self.run_dir}")
        if self.episodes < 1:
            raise DexteachError("--episodes must be >= 1")
        device = self.device or cfg.device
        env = make_env(
            cfg.task,
            min(self.episodes, cfg.num_envs),
            seed=cfg.seed + 10_000,
            device=device,
            **cfg.env_kwargs,
        )
        policy = ActorCritic(env.obs_dim, env.action_dim, cfg.policy, cfg.ppo.squared_std).to(device)
        policy.load_state_dict(load_checkpoint(self.run_dir / CHECKPOINT)["ppo"]["policy"])

        def act(o: torch.Tensor) -> torch.Tensor:
            return (policy.mean(o) if self.deterministic else policy.act(o)[0]).clamp(-1, 1)

        rets, lens, succ = [], [], []
        ep_ret = torch.zeros(env.num_envs, device=device)
        ep_len = torch.zeros(env.num_envs, device=device)
        obs = env.reset()
        with torch.inference_mode():
            for _ in range(100 * env.max_episode_steps):
                obs, rew, term, trunc, info = env.step(act(obs))
                ep_ret, ep_len, done = ep_ret + rew, ep_len + 1, term | trunc
                if bool(done.any()):
                    rets += ep_ret[done].tolist()
                    lens += ep_len[done].tolist()
                    succ += info["success"][done].float().tolist()
                    ep_ret, ep_len = ep_ret.masked_fill(done, 0.0), ep_len.masked_fill(done, 0.0)
                if len(rets) >= self.episodes:
                    break
        rets, lens, succ = rets[: self.episodes], lens[: self.episodes], succ[: self.episodes]
        lo, hi = env.reward_range
        per_step = sum(r / max(n, 1) for r, n in zip(rets, lens, strict=False)) / max(len(rets), 1)
        print(
            json.dumps(
                {
                    "episodes": len(rets),
                    "policy": "mean" if self.deterministic else "sampled",
                    "mean_return": sum(rets) / max(len(rets), 1),
                    "success_rate": sum(succ) / max(len(succ), 1),
                    "normalised_return": (per_step - lo) / (hi - lo) if hi > lo else None,
                }
            )
        )
        if self.video is not None:
            _record_video(env, act, self.video, env.max_episode_steps)
        return 0


@dataclass
class TeachCmd:
    """Send a teacher command to a running ``dexteach train`` (polled once per iteration)."""

    run_dir: tyro.conf.Positional[Path]
    """Run dir of the training run."""
    command: tyro.conf.Positional[Literal["replay", "next-subtask", "pause", "resume", "add-demos", "continue"]]
    """replay demos now, move to the next subtask, pause, resume, add demos, continue without demos."""
    path: tyro.conf.Positional[Path | None] = None
    """Demo file for add-demos."""

    def run(self) -> int:
        """Write the command file atomically; print where."""
        from dexteach.rl.control import send_command

        if self.command == "add-demos" and (self.path is None or not self.path.exists()):
            raise DexteachError(f"add-demos needs an existing demo file, got {self.path}")
        written = send_command(self.run_dir, self.command, None if self.path is None else str(self.path))
        print(f"sent {self.command} -> {written}")
        return 0
