"""IBC-RL schedule plug-ins: warm start, subtask curriculum (eq 14), stuck detection + replay (eq 18-19).

A plug-in is a small object the `Trainer` calls at fixed points: ``on_start`` (once per run, not again after a
resume), ``on_subtask`` (whenever the trainer's subtask changes), ``after_iteration`` (with the iteration's
metrics) and ``state_dict``/``load_state_dict`` (saved in checkpoints). Plug-ins act only through the
trainer's methods ``run_bc``, ``replay``, ``set_subtask`` and ``log_event``, so PPO's update has no schedule
branches.

Threshold of subtask i (eq 14 as printed): ``r_thre^i = w_p^i * r_h^i`` whenever ``r_h^i > 0``. Only where
``r_h^i <= 0`` does it fall back to ``L + w_p^i * (r_h^i - L)`` with ``L = reward_range[0] * max_episode_steps``
(the lowest possible return): a negative r_h times w_p < 1 would lie *above* r_h, a target the teacher never
reached. ``CurriculumConfig.threshold_form="offset"`` uses the offset form for every r_h (the old behaviour).
The ``thresholds`` event logs the printed value and the one used. ``r_h^i`` comes from
`dexteach.rl.demos.human_return` (the demonstrators' return rate through subtask i, times the episode length)
unless ``CurriculumConfig.human_returns`` overrides it; ``CurriculumConfig.thresholds`` overrides r_thre itself.
The last subtask has no threshold: it runs to the iteration budget.

What the first threshold compares (``CurriculumConfig.switch_on``): ``completion`` (the default) puts the share
of the last N episodes that completed the first subtask (the trainer's ``subtask_done_rate``) against w_p times
the demos' share (`dexteach.rl.demos.human_completion`), checked once R_e is full as r_bar is; ``return`` is eq
14 as printed above. A threshold part says which it uses (``measure``: ``subtask_done_rate`` or ``r_bar``).

Stuck (eq 19): R_u holds the last M values of r_bar, one per iteration once R_e is full. When R_u is full and
its oldest entry is its maximum (r_bar_max = r_bar_1: no increase within M iterations), the learner is stuck:
BC on D_m^i for n'_e epochs, then R_u is cleared so the next check needs M fresh iterations. R_u is also
cleared at every subtask change. With ``StuckConfig.ceiling="demos"`` a detection replays only while r_bar is
below the replay demos' r_h^i (`human_return`): one at or above it is logged and skipped.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

from dexteach.errors import DexteachError
from dexteach.rl.config import CurriculumConfig, StuckConfig
from dexteach.rl.demos import human_completion, human_return

#: The metrics key each switch measure reads (``thresholds`` events name it per subtask).
MEASURES = {"completion": "subtask_done_rate", "return": "r_bar"}

if TYPE_CHECKING:
    from dexteach.rl.trainer import Trainer


class Plugin(Protocol):
    """What the trainer calls; every method may be a no-op."""

    name: str

    def on_start(self, trainer: Trainer) -> None: ...

    def on_subtask(self, trainer: Trainer, subtask: int) -> None: ...

    def after_iteration(self, trainer: Trainer, metrics: dict[str, Any]) -> None: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class _Base:
    name = "base"

    def on_start(self, trainer: Trainer) -> None:
        """No-op."""

    def on_subtask(self, trainer: Trainer, subtask: int) -> None:
        """No-op."""

    def after_iteration(self, trainer: Trainer, metrics: dict[str, Any]) -> None:
        """No-op."""

    def logged(self) -> dict[str, Any]:
        """What the plug-in adds to the iteration's metrics line once every plug-in ran (nothing here)."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """No state."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """No state."""


class WarmStart(_Base):
    """Warm-start baseline: BC on all demos (every subtask) for n_e epochs before the first PPO iteration."""

    name = "warm_start"

    def on_start(self, trainer: Trainer) -> None:
        """Run the one BC phase."""
        trainer.run_bc(None, trainer.cfg.bc.epochs, reason="warm start: BC on all demos", wait_if_missing=True)


def is_stuck(history: Sequence[float], window: int) -> bool:
    """Eq 19: R_u full (len == M) and its oldest entry is its maximum."""
    return len(history) >= window and history[0] >= max(history)


class StuckReplay(_Base):
    """Stuck detector over R_u (length M) that replays D_m^i for n'_e epochs when it fires."""

    name = "stuck_replay"

    def __init__(self, cfg: StuckConfig):
        self.cfg = cfg
        self.history: deque[float] = deque(maxlen=cfg.window)

    def on_subtask(self, trainer: Trainer, subtask: int) -> None:
        """A new subtask starts a new baseline."""
        self.history.clear()

    def after_iteration(self, trainer: Trainer, metrics: dict[str, Any]) -> None:
        """Append r_bar (when R_e is full) and replay when stuck."""
        if self._stuck(trainer, metrics.get("r_bar")):
            trainer.replay(reason="stuck")

    def _stuck(self, trainer: Trainer, r_bar: float | None) -> bool:
        """Append r_bar to R_u; when eq 19 says stuck, log it, clear R_u and return True."""
        if r_bar is None:
            return False
        self.history.append(float(r_bar))
        if not is_stuck(self.history, self.cfg.window):
            return False
        oldest = self.history[0]
        self.history.clear()
        reason = f"r_bar has not exceeded {oldest:.4g} in {self.cfg.window} iterations"
        ceiling = self.ceiling(trainer)
        if ceiling is not None and r_bar >= ceiling:
            trainer.log_event("stuck", f"{reason}; r_bar {r_bar:.4g} is at or above the demos' {ceiling:.4g}: "
                              "no replay (stuck.ceiling=demos)", replay=False)
            return False
        trainer.log_event("stuck", reason)
        return True

    def ceiling(self, trainer: Trainer) -> float | None:
        """r_h^i of the replay demos for the current subtask when ``ceiling='demos'``; None: replay whenever stuck.

        None too where the demos have no steps up to the subtask (the replay then reports the missing demos).
        """
        if self.cfg.ceiling != "demos":
            return None
        source = trainer.replay_demos if trainer.replay_demos is not None else trainer.demos
        last = len(trainer.env.subtasks) - 1
        subtask = last if trainer.subtask is None else trainer.subtask
        if source is None or source.num_episodes == 0:
            return None
        try:
            return human_return(source, subtask, trainer.env.max_episode_steps)
        except DexteachError:
            return None

    def logged(self) -> dict[str, Any]:
        """R_u's state for the metrics line (``r_u``), so readers (the console) need not replay eq 19.

        ``filled`` of ``window`` values, the ``oldest`` and the ``best`` (r_max of R_u), and ``since_best``:
        iterations since the best entered (its first occurrence). Eq 19 fires when filled == window and
        since_best == window - 1 (the oldest is the best).
        """
        h = list(self.history)
        best = max(range(len(h)), key=lambda i: (h[i], -i)) if h else None
        return {"r_u": {"window": self.cfg.window, "filled": len(h), "oldest": h[0] if h else None,
                        "best": None if best is None else h[best],
                        "since_best": 0 if best is None else len(h) - 1 - best}}

    def state_dict(self) -> dict[str, Any]:
        """R_u."""
        return {"history": list(self.history)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore R_u."""
        self.history = deque(state.get("history", []), maxlen=self.cfg.window)


class SubtaskCurriculum(_Base):
    """Learns subtasks in order: BC on D^i at each subtask start, switch when the measure crosses r_thre^i (eq 14)."""

    name = "curriculum"

    def __init__(self, cfg: CurriculumConfig, num_subtasks: int):
        self.cfg, self.num_subtasks = cfg, num_subtasks
        self._cache: tuple[int, list[dict[str, Any]]] | None = None
        self._logged_version: int | None = None  # demos_version of the last `thresholds` event

    def on_start(self, trainer: Trainer) -> None:
        """Start subtask 0 (which runs BC on D^0) and log the thresholds."""
        self._log_thresholds(trainer, "r_thre per subtask (last runs to the budget)")
        trainer.set_subtask(0, reason="start of learning")

    def _log_thresholds(self, trainer: Trainer, reason: str) -> None:
        parts = self.threshold_parts(trainer)
        self._logged_version = trainer.demos_version
        trainer.log_event("thresholds", reason, thresholds=[p["used"] for p in parts],
                          printed=[p["printed"] for p in parts], human_returns=[p["r_h"] for p in parts],
                          formula=[p["formula"] for p in parts], measures=[p["measure"] for p in parts])

    def on_subtask(self, trainer: Trainer, subtask: int) -> None:
        """BC on D^i for n_e epochs (waits for demos when configured)."""
        trainer.run_bc(subtask, trainer.cfg.bc.epochs, reason=f"start of subtask {subtask}", wait_if_missing=True)

    def after_iteration(self, trainer: Trainer, metrics: dict[str, Any]) -> None:
        """Switch to the next subtask when this subtask's measure crosses its threshold.

        The measure is r_bar or the completion share; either is read only once R_e is full (r_bar not None).
        """
        if self._logged_version is not None and self._logged_version != trainer.demos_version:
            self._log_thresholds(trainer, "r_thre recomputed: a teacher added demos")
        i, r_bar = trainer.subtask, metrics.get("r_bar")
        if i is None or r_bar is None or i >= self.num_subtasks - 1:
            return
        part = self.threshold_parts(trainer)[i]
        key, thr = part["measure"], part["used"]
        value = metrics.get(key)
        if value is not None and value >= thr:
            trainer.set_subtask(i + 1, reason=f"{key} {value:.4g} >= r_thre^{i} {thr:.4g}")

    def thresholds(self, trainer: Trainer) -> list[float]:
        """r_thre^i for i < n-1 (inf where neither demos nor an override define it)."""
        return [p["used"] for p in self.threshold_parts(trainer)]

    def threshold_parts(self, trainer: Trainer) -> list[dict[str, Any]]:
        """Per subtask i < n-1: r_h, the printed eq 14 value w_p r_h, the value used, its formula and ``measure``.

        r_h is the demos' return (or, for the completion switch, their completion share); ``measure`` is the
        metrics key the threshold is compared with.
        """
        if self._cache is not None and self._cache[0] == trainer.demos_version:
            return self._cache[1]
        n, cfg = self.num_subtasks - 1, self.cfg
        env = trainer.env
        low = float(env.reward_range[0]) * env.max_episode_steps
        out = []
        for i in range(n):
            if cfg.thresholds is not None:
                thr = float(cfg.thresholds[min(i, len(cfg.thresholds) - 1)])
                out.append({"r_h": None, "printed": thr, "used": thr, "formula": "override", "measure": "r_bar"})
                continue
            w = float(cfg.weight[min(i, len(cfg.weight) - 1)])
            has_demos = trainer.demos is not None and trainer.demos.num_episodes > 0
            if i == 0 and cfg.switch_on == "completion" and cfg.human_returns is None and has_demos:
                h = human_completion(trainer.demos, 0, self.num_subtasks)
                out.append({"r_h": h, "printed": w * h, "used": w * h, "formula": "w_p*completion",
                            "measure": MEASURES["completion"]})
                continue
            if cfg.human_returns is not None:
                r_h = float(cfg.human_returns[min(i, len(cfg.human_returns) - 1)])
            elif trainer.demos is not None and trainer.demos.num_episodes:
                r_h = human_return(trainer.demos, i, env.max_episode_steps)
            else:  # no demos: no threshold, the subtask runs until a teacher moves on
                out.append({"r_h": None, "printed": math.inf, "used": math.inf, "formula": "no demos",
                            "measure": MEASURES[cfg.switch_on] if i == 0 else "r_bar"})
                continue
            used, formula = threshold(w, r_h, low, always_offset=cfg.threshold_form == "offset")
            out.append({"r_h": r_h, "printed": w * r_h, "used": used, "formula": formula, "measure": "r_bar"})
        self._cache = (trainer.demos_version, out)
        return out


def threshold(weight: float, r_h: float, lowest_return: float, always_offset: bool = False) -> tuple[float, str]:
    """Eq 14: (r_thre, formula). ``w_p r_h`` when r_h > 0 (as printed), else ``L + w_p (r_h - L)``."""
    if r_h > 0 and not always_offset:
        return weight * r_h, "w_p*r_h"
    return lowest_return + weight * (r_h - lowest_return), "L+w_p*(r_h-L)"


def default_plugins(method: str, curriculum: CurriculumConfig, stuck: StuckConfig, num_subtasks: int) -> list:
    """The plug-ins of each method: ppo none, warm-start BC once, ibc-rl curriculum + stuck replay."""
    if method == "ppo":
        return []
    if method == "warm-start":
        return [WarmStart(), ScopedReplay(stuck, detect=False)] if stuck.replay_at else [WarmStart()]
    thesis_switch = curriculum.switch_after is None and curriculum.bc_scope == "subtask"
    plugins: list = [(SubtaskCurriculum if thesis_switch else AblationCurriculum)(curriculum, num_subtasks)]
    if stuck.replay_at or stuck.replay_scope != "subtask":
        plugins.append(ScopedReplay(stuck, detect=stuck.enabled))
    elif stuck.enabled:
        plugins.append(StuckReplay(stuck))
    return plugins


# --- ablation plug-ins (Figs. 9 and 12); the defaults above keep the thesis's schedule -----------------------


class AblationCurriculum(SubtaskCurriculum):
    """The curriculum with the ablation knobs ``curriculum.bc_scope`` and ``curriculum.switch_after``.

    ``bc_scope='whole'`` clones all demos (not only D^i) at each subtask start; ``switch_after=K`` moves to the
    next subtask K iterations after the current one started, whatever r_bar is (the thesis's Fig. 9 switches
    after 300). The iteration the current subtask started at is saved in checkpoints.
    """

    def __init__(self, cfg: CurriculumConfig, num_subtasks: int):
        super().__init__(cfg, num_subtasks)
        self.started_at = 0

    def on_subtask(self, trainer: Trainer, subtask: int) -> None:
        """BC for n_e epochs on D^i, or on every demo with bc_scope='whole'."""
        self.started_at = trainer.iteration
        scope = subtask if self.cfg.bc_scope == "subtask" else None
        what = f"subtask {subtask}" if scope is not None else f"subtask {subtask} (all demos)"
        trainer.run_bc(scope, trainer.cfg.bc.epochs, reason=f"start of {what}", wait_if_missing=True)

    def after_iteration(self, trainer: Trainer, metrics: dict[str, Any]) -> None:
        """Switch after `switch_after` iterations in this subtask, else as eq 14."""
        after, i = self.cfg.switch_after, trainer.subtask
        if after is None:
            super().after_iteration(trainer, metrics)
        elif i is not None and i < self.num_subtasks - 1 and trainer.iteration - self.started_at >= after:
            trainer.set_subtask(i + 1, reason=f"{after} iterations in subtask {i} (switch_after)")

    def state_dict(self) -> dict[str, Any]:
        """The iteration the current subtask started at."""
        return {"started_at": self.started_at}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore it."""
        self.started_at = int(state.get("started_at", 0))


class ScopedReplay(StuckReplay):
    """Replays with the knobs ``stuck.replay_at`` (fixed iterations) and ``stuck.replay_scope``.

    With ``detect`` the stuck detector of `StuckReplay` (eq 19) also fires replays. ``replay_scope='whole'``
    clones all of D_m instead of D_m^i. Same checkpoint key as `StuckReplay` (R_u).
    """

    def __init__(self, cfg: StuckConfig, detect: bool = True):
        super().__init__(cfg)
        self.detect, self.at = detect, {int(i) for i in cfg.replay_at}

    def _replay(self, trainer: Trainer, reason: str) -> None:
        if self.cfg.replay_scope == "subtask":
            trainer.replay(reason=reason)
            return
        source = trainer.replay_demos if trainer.replay_demos is not None else trainer.demos
        trainer.log_event("replay", reason, subtask=None, scope="whole")
        trainer.run_bc(None, trainer.cfg.bc.replay_epochs, reason=f"replay of all demos ({reason})", source=source)

    def after_iteration(self, trainer: Trainer, metrics: dict[str, Any]) -> None:
        """Replay at the fixed iterations, and when stuck if `detect`."""
        if trainer.iteration in self.at:
            self.history.clear()
            self._replay(trainer, f"fixed replay after iteration {trainer.iteration}")
            return
        if self.detect and self._stuck(trainer, metrics.get("r_bar")):
            self._replay(trainer, "stuck")
