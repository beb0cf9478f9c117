"""The training loop shared by ppo, warm-start and ibc-rl.

It does the rollout, PPO update, plug-ins, logging, checkpoints and the teacher's commands.

Per iteration: apply pending commands (pause blocks here), roll out ``num_steps`` steps under
``torch.inference_mode`` with episode statistics accumulated on the env's device (one host transfer per
iteration), PPO update, plug-ins (`dexteach.rl.schedule`), one metrics line, a checkpoint every
``save_interval`` iterations. Metrics: ``mean_episode_return`` is r_bar of eq 18 (mean of the last N episode
returns, R_e); ``r_bar`` is the same value but only once R_e holds N returns (None before), which is what the
schedule uses; ``normalised_return`` is `dexteach.rl.run.normalised_return` of the episodes in R_e (as
``eval`` reports it); ``success_rate`` is the share of those episodes whose last step had
``info["success"]`` and ``success_any_rate`` the share in which it held at any step (Bi-DexHands' latched
count, what ``eval`` also reports); ``subtask_done_rate`` the share in which ``info["subtask_done"]`` (the first
subtask's predicate) held at some step, what the curriculum's ``switch_on="completion"`` compares. A checkpoint holds
everything needed to continue bit-exactly: networks, optimisers, lr, plug-in state, R_e, RNG states, the last
observation, the device episode accumulators and ``env.get_state()``.
The env is anything with the `dexteach.vec_env.VecEnv` protocol; demo files a teacher adds are read by the
``load_demos`` the caller gives (rl reads no recorded demo file itself).

`train` holds the run dir's lock (`dexteach.rundir.hold_lock`) for its whole life. `request_stop` (what
`stop_on_signals` calls on SIGTERM or SIGINT) ends it at the next iteration boundary with a final checkpoint;
when it comes while the trainer waits for demos inside an iteration, the last checkpoint is kept instead (a
checkpoint mid-iteration could not continue exactly). Either way the trainer state file says ``stopped``, why,
and `stopped` tells the caller.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.rl import runio, states
from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.bc import BehaviourCloning
from dexteach.rl.config import TrainConfig, to_dict, validate
from dexteach.rl.control import CommandInbox, load_teacher_demos
from dexteach.rl.demos import ConcatDemos, DemoData, DemoLoader, validate_demos
from dexteach.rl.ppo import PPO
from dexteach.rl.progress import Progress
from dexteach.rl.run import normalised_return, thread_counts
from dexteach.rl.schedule import default_plugins
from dexteach.threads import num_threads
from dexteach.vec_env import VecEnv

# events printed on stderr even without the progress bar: what a teacher watching the log must see
LOUD_EVENTS = frozenset({"missing_demos", "paused", "command", "add_demos", "command_rejected", "command_dropped",
                         "stopped"})


class _Stopped(Exception):
    """Raised inside the loop once a stop was requested; `boundary`: the state is between two iterations."""

    def __init__(self, boundary: bool):
        super().__init__("stop requested")
        self.boundary = boundary


@contextlib.contextmanager
def stop_on_signals(trainer: Trainer, signals: tuple[int, ...] = (signal.SIGTERM, signal.SIGINT)):
    """While inside, SIGTERM / SIGINT ask `trainer` to stop cleanly (`Trainer.request_stop`).

    A second one acts as it would without this (SIGINT raises KeyboardInterrupt, SIGTERM ends the process).
    Signal handlers can only be set in the main thread; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old: dict[int, Any] = {}

    def handler(signum: int, frame: Any) -> None:
        for sig, previous in old.items():  # the next signal gets the old behaviour: stop now
            signal.signal(sig, previous)
        name = signal.Signals(signum).name
        os.write(2, f"[it {trainer.iteration}] {name}: stopping after this iteration with a checkpoint; "
                    f"{name} again stops now\n".encode())
        trainer.request_stop(name, signum)

    old.update({sig: signal.signal(sig, handler) for sig in signals})
    try:
        yield
    finally:
        for sig, previous in old.items():
            signal.signal(sig, previous)


class Trainer:
    """Owns the env, the actor-critic, PPO, BC, the plug-ins and the run directory."""

    def __init__(
        self,
        cfg: TrainConfig,
        env: VecEnv,
        demos: DemoData | None = None,
        replay_demos: DemoData | None = None,
        run_dir: str | Path | None = None,
        plugins: list | None = None,
        prepare_demos: Callable[[DemoData, str], DemoData] | None = None,
        load_demos: DemoLoader | None = None,
    ):
        validate(cfg)  # one clear line per bad value, before anything is built
        runio.seed_everything(cfg.seed)
        self.cfg, self.env, self.device = cfg, env, torch.device(env.device)
        for d in (demos, replay_demos):
            if d is not None:
                validate_demos(d, cfg.task, env.obs_dim, env.action_dim, tuple(env.subtasks))
        self.demos, self.replay_demos, self.demos_version = demos, replay_demos, 0
        # demos a teacher adds (and a resume reloads) are prepared as the run's own were: filtered by default
        self.prepare_demos = prepare_demos or (lambda d, spec: d.filtered(cfg.filter))
        self.load_demos = load_demos  # reads a teacher's demo file; rl reads none itself (see rl.demos.DemoLoader)
        with num_threads(1):  # the orthogonal init's QR rounds by thread count: one, so a seed's weights are the
            # same on any machine and in any process (else the first run in a process had the cores' default)
            self.policy = ActorCritic(env.obs_dim, env.action_dim, cfg.policy, cfg.ppo.squared_std).to(self.device)
        self.ppo = PPO(self.policy, cfg.ppo, env.num_envs, self.device)
        self.torch_threads, self._rollout_threads = thread_counts(cfg, self.policy)
        torch.set_num_threads(self.torch_threads)
        self.bc = BehaviourCloning(self.policy, cfg.bc, self.ppo.optimizer)
        n_sub = max(1, len(env.subtasks))
        self.plugins = default_plugins(cfg.method, cfg.curriculum, cfg.stuck, n_sub) if plugins is None else plugins
        self.subtask: int | None = 0 if cfg.method == "ibc-rl" else None
        self.iteration = self.env_steps = 0
        self.started, self.paused, self._continue = False, False, False
        self.events: list[dict[str, Any]] = []
        self.added_demo_paths: list[str] = []
        win = cfg.episode_window
        self.ep_returns: deque[float] = deque(maxlen=win)
        self.ep_lengths: deque[float] = deque(maxlen=win)
        self.ep_success: deque[float] = deque(maxlen=win)
        self.ep_subtask_done: deque[float] = deque(maxlen=win)  # 1.0: the episode completed the first subtask
        self.ep_success_any: deque[float] = deque(maxlen=win)  # 1.0: success held at some step of the episode
        self._obs: torch.Tensor | None = None
        self._ep_ret = torch.zeros(env.num_envs, device=self.device)
        self._ep_len = torch.zeros(env.num_envs, device=self.device)
        self._ep_done_sub = torch.zeros(env.num_envs, dtype=torch.bool, device=self.device)
        self._ep_succ_any = torch.zeros(env.num_envs, dtype=torch.bool, device=self.device)
        self.run_dir = None if run_dir is None else Path(run_dir)
        self.inbox = CommandInbox(self.run_dir)
        self.stop_request: tuple[str, int] | None = None  # (why, signal number) of `request_stop`
        self._wake = threading.Event()  # set by `request_stop`: a waiting trainer stops at once
        self.stopped: dict[str, Any] | None = None  # set when a requested stop ended `train`
        self._saved_at: int | None = None  # iteration of the last checkpoint written or loaded
        self._writer: runio.MetricsWriter | None = None
        self._resumed_at: tuple[int | None, int] | None = None  # (metrics offset, iteration) of a loaded checkpoint
        self.critic_warmup_left = 0  # PPO updates still to train the critic alone (bc.critic_warmup)
        # the demo term of PPO's loss (bc.aux_weight): the last BC phase's (subtask, from replay demos) and its age
        self.aux_scope: tuple[int | None, bool] | None = None
        self.aux_age = 0
        self._aux_data: tuple[torch.Tensor, torch.Tensor] | None = None

    # --- events and teacher commands ---------------------------------------------------------------------
    def log_event(self, kind: str, reason: str, **data: Any) -> None:
        """Record a schedule event (the metrics file, TensorBoard text); print it on stderr when it matters.

        With the progress bar every event is printed above it; without, only the `LOUD_EVENTS` (the ones a
        teacher must see: waiting, missing demos, accepted, rejected or dropped commands), one line each.
        """
        event = {"iteration": self.iteration, "event": kind, "reason": reason, **data}
        self.events.append(event)
        if self.cfg.log.progress:
            tqdm.write(f"[it {self.iteration}] {kind}: {reason}", file=sys.stderr)
        elif kind in LOUD_EVENTS:
            print(f"[it {self.iteration}] {kind}: {reason}", file=sys.stderr, flush=True)

    def send(self, cmd: str, arg: str | None = None) -> None:
        """In-process teacher command: replay, next-subtask, pause, resume, add-demos PATH, continue."""
        self.inbox.put(cmd, arg)

    def poll_commands(self, state: str = "training") -> None:
        """Apply every pending command (from `send` and RUN_DIR/commands); a failing one is logged, not raised.

        Also keeps the trainer state file fresh (`state`: training, paused, waiting for demos).
        """
        self._mark_live(state)
        commands = self.inbox.poll()
        for kind, reason, data in self.inbox.notices:
            self.log_event(kind, reason, **data)
        self.inbox.notices.clear()
        for cmd, arg in commands:
            try:
                self._apply(cmd, arg)
            except Exception as exc:  # a teacher's mistake must never end the run
                why = str(exc) if isinstance(exc, DexteachError) else f"{type(exc).__name__}: {exc}"
                self.log_event("command_rejected", f"teacher: {cmd}" + (f" {arg}" if arg else "") + f": {why}")

    def _mark_live(self, state: str) -> None:
        env = self.env
        self.inbox.beat(state, self.iteration, {"task": self.cfg.task, "obs_dim": env.obs_dim,
                                                "action_dim": env.action_dim, "subtasks": list(env.subtasks)})

    def _apply(self, cmd: str, arg: str | None) -> None:
        if cmd == "add-demos":  # checked before it is logged as accepted
            extra = load_teacher_demos(arg, self._loader(), task=self.cfg.task, obs_dim=self.env.obs_dim,
                                       action_dim=self.env.action_dim, subtasks=tuple(self.env.subtasks))
            extra = self.prepare_demos(extra, str(arg))
        self.log_event("command", f"teacher: {cmd}" + (f" {arg}" if arg else ""))
        if cmd == "pause":
            self.paused = True
        elif cmd == "resume":
            self.paused = False
        elif cmd == "continue":
            self._continue, self.paused = True, False
        elif cmd == "replay":
            self.replay(reason="teacher")
        elif cmd == "next-subtask":
            if self.subtask is not None and self.subtask < len(self.env.subtasks) - 1:
                self.set_subtask(self.subtask + 1, reason="teacher")
        elif cmd == "add-demos":
            self.add_demos(extra)
            self.added_demo_paths.append(str(arg))

    def _loader(self) -> DemoLoader:
        if self.load_demos is None:
            raise DexteachError("this trainer reads no demo files: build it with Trainer(load_demos=...), e.g. "
                                "dexteach.demos.source.load_teacher_file (dexteach train does)")
        return self.load_demos

    def add_demos(self, extra: DemoData) -> None:
        """Add demonstrations to D (and D_m when it is the same set); thresholds are recomputed."""
        env = self.env
        validate_demos(extra, self.cfg.task, env.obs_dim, env.action_dim, tuple(env.subtasks))
        self.demos = extra if self.demos is None else ConcatDemos([self.demos, extra])
        self.demos_version += 1
        self.log_event("add_demos", f"{extra.num_episodes} demo(s) added")

    def request_stop(self, why: str, signum: int = 0) -> None:
        """Ask `train` to stop at the next iteration boundary (or out of a wait) with a final checkpoint."""
        self.stop_request = (why, signum)
        self._wake.set()

    def _wait(self, until, state: str, boundary: bool = False) -> None:
        self._mark_live(state)
        while not until():
            if self.stop_request is not None:
                raise _Stopped(boundary)
            self._wake.wait(self.cfg.log.poll_seconds)
            self.poll_commands(state)
            self._flush_events()

    # --- schedule actions (used by plug-ins) ---------------------------------------------------------------
    def set_subtask(self, subtask: int, reason: str) -> None:
        """Switch the current subtask and tell every plug-in (the curriculum runs BC on D^i)."""
        old, self.subtask = self.subtask, subtask
        names = self.env.subtasks
        name = names[subtask] if subtask < len(names) else str(subtask)
        kind = "subtask_start" if old is None or old == subtask else "subtask_switch"
        self.log_event(kind, reason, subtask=subtask, name=name)
        for p in self.plugins:
            p.on_subtask(self, subtask)

    def _arrays(self, source: DemoData | None, subtask: int | None) -> tuple[torch.Tensor, torch.Tensor] | None:
        if source is None:
            return None
        obs, act = source.arrays(subtask)
        if len(obs) == 0:
            return None
        return (
            torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device),
            torch.as_tensor(np.asarray(act), dtype=torch.float32, device=self.device),
        )

    def run_bc(
        self,
        subtask: int | None,
        epochs: int,
        reason: str,
        wait_if_missing: bool = False,
        source: DemoData | None = None,
    ) -> dict[str, float] | None:
        """BC on the demos of `subtask` (None = all); when there are none, wait for demos or go on."""
        data = self._arrays(source if source is not None else self.demos, subtask)
        what = "all subtasks" if subtask is None else f"subtask {subtask}"
        if data is None and wait_if_missing:
            self._continue = False
            if self.cfg.curriculum.on_missing_demos == "wait":
                where = self.run_dir if self.run_dir is not None else "RUN_DIR"
                hint = f"run `dexteach teach-cmd {where} add-demos PATH` or `... continue`"
                self._mark_live("waiting for demos")  # the state file says so before the log does
                self.log_event("missing_demos", f"{self._no_demos(what)}: waiting; {hint}")
                states.show_teacher(self, subtask)  # a few current states + the command to record from them
                self._flush_events()
                self._wait(lambda: self._continue or self._arrays(self.demos, subtask) is not None, "waiting for demos")
                data = self._arrays(self.demos, subtask)
            if data is None:
                self.log_event("missing_demos", f"no demos for {what}: continuing without BC")
                return None
        if data is None:
            self.log_event("bc_skipped", f"no demos for {what} ({reason})")
            return None
        stats = self.bc.fit(data[0], data[1], epochs)
        if stats["steps"] > 0 and self.cfg.bc.aux_weight > 0:
            replay = source is not None and source is self.replay_demos and source is not self.demos
            self.aux_scope, self.aux_age, self._aux_data = (subtask, replay), 0, data
        warmup = self.cfg.bc.critic_warmup if stats["steps"] > 0 else 0
        self.critic_warmup_left = max(self.critic_warmup_left, warmup)
        extra = {"critic_warmup": warmup} if warmup else {}
        self.log_event("bc", reason, subtask=subtask, epochs=epochs, pairs=int(data[0].shape[0]), **stats, **extra)
        return stats

    def _no_demos(self, what: str) -> str:
        """Why BC has no data for `what`: no demo set, an empty one, or none of its pairs in this subtask."""
        if self.demos is None:
            return f"no demos for {what} (no demo set given)"
        if self.demos.num_episodes == 0:
            return f"no demos for {what} (the demo set holds 0 episodes)"
        return f"no demos for {what} (0 (obs, action) pairs in the {self.demos.num_episodes} demo episode(s))"

    def replay(self, reason: str) -> dict[str, float] | None:
        """Active demo replay: BC on D_m^i (replay demos, default D^i) for n'_e epochs."""
        source = self.replay_demos if self.replay_demos is not None else self.demos
        self.log_event("replay", reason, subtask=self.subtask)
        return self.run_bc(self.subtask, self.cfg.bc.replay_epochs, reason=f"replay ({reason})", source=source)

    # --- the loop ----------------------------------------------------------------------------------------
    def _rollout(self) -> dict[str, Any]:
        env, ppo, T = self.env, self.ppo, self.cfg.ppo.num_steps
        n = env.num_envs
        rets, lens = torch.zeros(T, n, device=self.device), torch.zeros(T, n, device=self.device)
        dones = torch.zeros(T, n, dtype=torch.bool, device=self.device)
        succ = torch.zeros(T, n, dtype=torch.bool, device=self.device)
        sub_done = torch.zeros(T, n, dtype=torch.bool, device=self.device)
        succ_any = torch.zeros(T, n, dtype=torch.bool, device=self.device)
        terms: dict[str, torch.Tensor] = {}
        obs = self._obs
        with torch.inference_mode():
            for t in range(T):
                with num_threads(self._rollout_threads):
                    actions = ppo.act(obs)
                obs, rew, term, trunc, info = env.step(actions.clamp(-1.0, 1.0))
                ppo.process_env_step(rew, term, trunc, info["final_obs"])
                done = term | trunc
                self._ep_ret += rew
                self._ep_len += 1
                rets[t], lens[t], dones[t] = self._ep_ret, self._ep_len, done
                succ[t] = info.get("success", torch.zeros_like(done))
                if "subtask_done" in info:  # the first subtask's predicate held at some step of the episode
                    self._ep_done_sub |= info["subtask_done"]
                sub_done[t] = self._ep_done_sub
                self._ep_succ_any |= succ[t]
                succ_any[t] = self._ep_succ_any
                self._ep_ret.masked_fill_(done, 0.0)
                self._ep_len.masked_fill_(done, 0.0)
                self._ep_done_sub.masked_fill_(done, False)
                self._ep_succ_any.masked_fill_(done, False)
                for k, v in info.get("reward_terms", {}).items():
                    terms[k] = terms.get(k, 0.0) + v.sum()
            ppo.compute_returns(obs)
        self._obs = obs
        mask = dones.cpu()
        return {
            "returns": rets.cpu()[mask].tolist(),
            "lengths": lens.cpu()[mask].tolist(),
            "success": succ.cpu()[mask].float().tolist(),
            "subtask_done": sub_done.cpu()[mask].float().tolist(),
            "success_any": succ_any.cpu()[mask].float().tolist(),
            "terms": {k: float(v) / (T * n) for k, v in terms.items()},
        }

    def _metrics(self, roll: dict[str, Any], losses: dict[str, float], dt: float) -> dict[str, Any]:
        self.ep_returns.extend(roll["returns"])
        self.ep_lengths.extend(roll["lengths"])
        self.ep_success.extend(roll["success"])
        self.ep_subtask_done.extend(roll["subtask_done"])
        self.ep_success_any.extend(roll["success_any"])
        have = len(self.ep_returns)
        mean_ret = float(np.mean(self.ep_returns)) if have else None
        steps = self.cfg.ppo.num_steps * self.env.num_envs
        return {
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "mean_episode_return": mean_ret,
            "r_bar": mean_ret if have >= self.cfg.episode_window else None,
            "normalised_return": normalised_return(self.ep_returns, self.ep_lengths, self.env.reward_range),
            "success_rate": float(np.mean(self.ep_success)) if have else None,
            "success_any_rate": float(np.mean(self.ep_success_any)) if self.ep_success_any else None,
            "subtask_done_rate": float(np.mean(self.ep_subtask_done)) if have else None,
            "episodes": len(roll["returns"]),
            "subtask": self.subtask,
            "steps_per_s": steps / max(dt, 1e-9),
            "losses": losses,
            "reward_terms": roll["terms"],
        }

    def iterate(self) -> dict[str, Any]:
        """One iteration (commands, rollout, update, plug-ins, logging, checkpoint); returns its metrics."""
        self._start()
        self._check_finite("the start's BC")
        self.poll_commands()
        if self.paused:
            self.log_event("paused", "waiting for teach-cmd resume")
            self._flush_events()
            self._wait(lambda: not self.paused, "paused", boundary=True)
        t0 = time.perf_counter()
        roll = self._rollout()
        critic_only = self.critic_warmup_left > 0
        demo = self._demo_term(critic_only)
        self.ppo.anneal(self.iteration / self.cfg.iterations)
        losses = self.ppo.update(critic_only=critic_only, demo=demo)
        if demo is not None:
            losses["bc_aux_weight"] = demo[2]
        if critic_only:
            self.critic_warmup_left -= 1
            losses["critic_only"] = 1.0
        elif self._aux_data is not None:
            self.aux_age += 1
        self.iteration += 1
        self.env_steps += self.cfg.ppo.num_steps * self.env.num_envs
        metrics = self._metrics(roll, losses, time.perf_counter() - t0)
        for p in self.plugins:
            p.after_iteration(self, metrics)
        for p in self.plugins:  # their state once all ran (R_u after a switch or a stuck replay)
            metrics.update(p.logged())
        self._check_finite(f"iteration {self.iteration}")  # before anything of it is logged or saved
        metrics["events"], self.events = self.events, []
        if self._writer is not None:
            self._writer.write(metrics)
        if self.run_dir is not None and self.iteration % self.cfg.log.save_interval == 0:
            self.save()
        keep = self.cfg.log.keep_every
        if self.run_dir is not None and keep and self.iteration % keep == 0:
            self.keep_policy()
        return metrics

    def keep_policy(self) -> Path:
        """Write this iteration's policy to RUN_DIR/policies/iteration_<N>.pt (weights and iteration), atomically.

        A checkpoint-shaped file (`runio.load_checkpoint` reads it), without the optimiser, envs or buffers: only
        ``eval`` (and ``demos synth --expert``) read it, never a resume.
        """
        if self.run_dir is None:
            raise DexteachError("no run dir to keep the policy in")
        path = runio.kept_policy(self.run_dir, self.iteration)
        path.parent.mkdir(exist_ok=True)
        try:
            runio.save_checkpoint({"iteration": self.iteration, "env_steps": self.env_steps,
                                   "ppo": {"policy": self.policy.state_dict()}}, path)
        except DexteachError as exc:
            raise DexteachError(f"stopped at iteration {self.iteration}: {exc}") from None
        return path

    def _demo_term(self, critic_only: bool) -> tuple[torch.Tensor, torch.Tensor, float, int] | None:
        """The BC term of this iteration's PPO loss: the last BC phase's pairs, weight aux_weight * aux_decay^age."""
        if self._aux_data is None or critic_only:
            return None
        bc = self.cfg.bc
        weight = bc.aux_weight * bc.aux_decay**self.aux_age
        return (*self._aux_data, weight, bc.minibatch_size) if weight > 0 else None

    def _check_finite(self, when: str) -> None:
        """Stop in one line when an update (PPO or BC) left NaN or inf in the policy; the last checkpoint stays."""
        if all(bool(torch.isfinite(p).all()) for p in self.policy.parameters()):
            return
        kept = "no checkpoint was written yet" if self._saved_at is None else \
            f"the last good checkpoint (iteration {self._saved_at}) is kept"
        raise DexteachError(f"training diverged in {when}: the policy weights became NaN or inf (ppo.learning_rate "
                            f"{self.cfg.ppo.learning_rate:g}, bc.learning_rate {self.cfg.bc.learning_rate:g}); "
                            f"{kept}. Lower the learning rate and start again")

    def _start(self) -> None:
        """First reset and the plug-ins' start (the first subtask's BC) of a run, once."""
        if not self.started:
            self._obs = self.env.reset()
            self.started = True
            for p in self.plugins:
                p.on_start(self)

    def _flush_events(self) -> None:
        if self._writer is not None and self.events:
            self._writer.write({"iteration": self.iteration, "events": self.events})
            self.events = []

    def train(self, iterations: int | None = None) -> dict[str, Any]:
        """Run until `iterations` (default cfg.iterations) are done in total; returns the last metrics."""
        total = self.cfg.iterations if iterations is None else iterations
        if total < self.iteration:
            raise DexteachError(f"--iterations {total} is below the checkpoint's iteration {self.iteration}")
        lock = None if self.run_dir is None else rundir.hold_lock(self.run_dir)  # RunDirBusy: another trainer
        try:
            return self._train(total)
        finally:
            if lock is not None:
                lock.release()

    def _train(self, total: int) -> dict[str, Any]:
        if self.run_dir is not None:
            runio.clean_stale_tmp(self.run_dir)
            rundir.write_json(self.run_dir / rundir.CONFIG, to_dict(self.cfg))
            rundir.write_text(self.run_dir / rundir.GIT, runio.git_commit() + "\n")
            if self._resumed_at is not None:  # drop what the killed run logged after its checkpoint
                offset, it = self._resumed_at
                rundir.truncate_metrics(self.run_dir, offset, it)
            purge = None if self._resumed_at is None else self._resumed_at[1] + 1
            self._writer = runio.MetricsWriter(self.run_dir, self.cfg.log.tensorboard, purge_step=purge)
        metrics: dict[str, Any] = {}
        bar: Progress | None = None
        reason = None
        try:
            self._mark_live("starting")
            try:
                if self.iteration < total:
                    self._start()  # BC before the clock starts: the first ETA measures PPO iterations only
                bar = Progress(total, self.iteration, self.cfg.log.progress)
                while self.iteration < total:
                    if self.stop_request is not None:
                        raise _Stopped(boundary=True)
                    metrics = self.iterate()
                    r = metrics["mean_episode_return"]
                    bar.update(
                        steps_s=f"{metrics['steps_per_s']:.0f}",
                        reward="-" if r is None else f"{r:.3g}",
                        subtask="-" if self.subtask is None else self.subtask,
                    )
                if self.run_dir is not None:
                    self.save()
                reason = "finished"
            except _Stopped as stop:
                reason = self._stop(stop.boundary)
        finally:
            if bar is not None:
                bar.close()
            # the state file says stopped, and why
            self.inbox.close(self.iteration, reason or "ended early: an exception or a second signal")
            if self._writer is not None:
                self._writer.close()
                self._writer = None
        return metrics

    def _stop(self, boundary: bool) -> str:
        """End a run on `request_stop`: a final checkpoint at a boundary; say what was kept; return why."""
        assert self.stop_request is not None
        why, signum = self.stop_request
        save = boundary and self.run_dir is not None
        if save:
            kept = f"checkpoint at iteration {self.iteration}"
        elif self._saved_at is not None:
            kept = f"stopped while waiting inside iteration {self.iteration}: the last checkpoint (iteration " \
                   f"{self._saved_at}) is kept"
        else:
            kept = "stopped before the first checkpoint: nothing to resume from"
        self.log_event("stopped", f"{why}: {kept}")
        self._flush_events()  # before the checkpoint: its metrics offset keeps this line on a resume
        if save:
            self.save()
        self.stopped = {"why": why, "signal": signum, "iteration": self.iteration, "checkpoint": self._saved_at,
                        "text": f"{why}: {kept}"}
        return f"{why}; {kept}"

    # --- checkpoints -------------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly (see module docstring)."""
        try:
            env_state = self.env.get_state()
        except (AttributeError, NotImplementedError):
            env_state = None
        return {
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "subtask": self.subtask,
            "started": self.started,
            "ppo": self.ppo.state_dict(),
            "bc": self.bc.state_dict(),
            "plugins": {p.name: p.state_dict() for p in self.plugins},
            "episodes": [list(self.ep_returns), list(self.ep_lengths), list(self.ep_success),
                         list(self.ep_subtask_done), list(self.ep_success_any)],
            "rng": runio.rng_state(),
            "env": env_state,
            "obs": self._obs,
            "ep_acc": [self._ep_ret.clone(), self._ep_len.clone(), self._ep_done_sub.clone(),
                       self._ep_succ_any.clone()],
            "added_demos": list(self.added_demo_paths),
            "critic_warmup_left": self.critic_warmup_left,
            "aux": None if self.aux_scope is None else [self.aux_scope[0], self.aux_scope[1], self.aux_age],
            "metrics_offset": None if self._writer is None else self._writer.offset(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of `state_dict`; without an env state the env is reset (logged, not exact)."""
        self.iteration, self.env_steps, self.subtask = (
            state["iteration"],
            state["env_steps"],
            state["subtask"],
        )
        self.ppo.load_state_dict(state["ppo"])
        self.bc.load_state_dict(state["bc"])
        for p in self.plugins:
            p.load_state_dict(state["plugins"].get(p.name, {}))
        bufs = (self.ep_returns, self.ep_lengths, self.ep_success, self.ep_subtask_done, self.ep_success_any)
        episodes = list(state["episodes"])
        # older checkpoints: before the first subtask's completion (3 lists), before success at any step (4)
        episodes += [[] for _ in range(len(bufs) - len(episodes))]
        for buf, values in zip(bufs, episodes, strict=True):
            buf.clear()
            buf.extend(values)
        self.started = state["started"]
        self.critic_warmup_left = int(state.get("critic_warmup_left", 0))
        for path in state.get("added_demos", []):  # demos a teacher added during the run
            self.add_demos(self.prepare_demos(self._loader()(path), path))
            self.added_demo_paths.append(path)
        if state.get("aux") is not None:  # the demo term's pairs, from the demos as they are now
            subtask, replay, self.aux_age = state["aux"]
            self.aux_scope = (subtask, bool(replay))
            self._aux_data = self._arrays(self.replay_demos if replay else self.demos, subtask)
        self.events.clear()
        if state.get("env") is not None and state.get("obs") is not None:
            self.env.set_state(state["env"])
            self._obs = state["obs"].to(self.device)
            self._ep_ret.copy_(state["ep_acc"][0])
            self._ep_len.copy_(state["ep_acc"][1])
            # an older checkpoint: its running episodes count as not (yet) past the first subtask / successful
            for i, acc in ((2, self._ep_done_sub), (3, self._ep_succ_any)):
                if len(state["ep_acc"]) > i:
                    acc.copy_(state["ep_acc"][i])
                else:
                    acc.fill_(False)
        elif self.started:
            self._obs = self.env.reset()
            self.log_event("resume", "env state not restorable: env reset (resume is not bit-exact)")
        runio.set_rng_state(state["rng"])
        self._resumed_at = (state.get("metrics_offset"), self.iteration)
        self._saved_at = self.iteration

    def save(self, path: str | Path | None = None) -> Path:
        """Write the checkpoint atomically (default RUN_DIR/checkpoint.pt)."""
        if path is None:
            if self.run_dir is None:
                raise DexteachError("no run dir to save the checkpoint in")
            path = self.run_dir / runio.CHECKPOINT
        try:
            runio.save_checkpoint(self.state_dict(), path)
        except DexteachError as exc:  # e.g. a full disk: the trainer stops, what was saved stays
            raise DexteachError(f"stopped at iteration {self.iteration}: {exc}") from None
        self._saved_at = self.iteration
        return Path(path)

    def load(self, path: str | Path) -> None:
        """Restore from a checkpoint file; one line naming the file when it does not fit this run."""
        self.restore(runio.load_checkpoint(path), path)

    def restore(self, state: dict[str, Any], path: str | Path) -> None:
        """`load_state_dict` of a checkpoint read from `path`, with one clear line when it does not fit."""
        runio.load_policy_weights(self.policy, state["ppo"]["policy"], path)
        obs, want = state.get("obs"), (self.env.num_envs, self.env.obs_dim)
        if obs is not None and (not isinstance(obs, torch.Tensor) or tuple(obs.shape) != want):
            got = tuple(obs.shape) if isinstance(obs, torch.Tensor) else type(obs).__name__
            raise DexteachError(f"{path}: the checkpoint's observations are {got}, this run's env gives {want}")
        try:
            self.load_state_dict(state)
        except DexteachError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError, AttributeError) as exc:
            why = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            raise DexteachError(f"{path}: the checkpoint does not fit this run ({type(exc).__name__}: {why})") from None
