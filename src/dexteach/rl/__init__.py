"""dexteach's learning engine: our own PPO (rsl_rl layering), behaviour cloning and the IBC-RL schedule.

Layers: `ActorCritic` (networks) -> `RolloutStorage` + `compute_gae` (data) -> `PPO` / `BehaviourCloning`
(algorithms) -> schedule plug-ins (`WarmStart`, `SubtaskCurriculum`, `StuckReplay`) -> `Trainer` (loop,
logging, checkpoints, teacher commands). Configs are the dataclasses of `dexteach.rl.config` (presets
``thesis`` and ``small``). `dexteach.rl.run` reads a run dir back (config, policy) and evaluates a policy.
`ToyVecEnv` is a two-subtask torch env for tests and demos of the CLI. rl sees an env only through
`dexteach.vec_env.VecEnv` and demos only through `DemoData`; demo files reach it through a `DemoLoader`.
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> the module that defines it. Imported on first use (PEP 562), so that ``dexteach.rl.config``
#: (the CLI's flags, `validate`) loads without torch: ``dexteach --help`` and the commands' ``--help`` start
#: in well under a second.
_EXPORTS = {
    "ActorCritic": "actor_critic",
    "BehaviourCloning": "bc", "bc_loss": "bc",
    **dict.fromkeys(("PRESETS", "BCConfig", "CurriculumConfig", "LogConfig", "PolicyConfig", "PPOConfig",
                     "StuckConfig", "TrainConfig", "small", "thesis"), "config"),
    "send_command": "control",
    **dict.fromkeys(("ArrayDemos", "DemoData", "DemoLoader", "human_completion", "human_return", "load_npz",
                     "save_npz"), "demos"),
    **dict.fromkeys(("PPO", "gaussian_kl", "ppo_loss"), "ppo"),
    **dict.fromkeys(("StuckReplay", "SubtaskCurriculum", "WarmStart", "is_stuck"), "schedule"),
    **dict.fromkeys(("RolloutStorage", "compute_gae"), "storage"),
    **dict.fromkeys(("ToyVecEnv", "toy_demos"), "toy"),
    "Trainer": "trainer",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'dexteach.rl' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"dexteach.rl.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "PRESETS",
    "PPO",
    "ActorCritic",
    "ArrayDemos",
    "BCConfig",
    "BehaviourCloning",
    "CurriculumConfig",
    "DemoData",
    "DemoLoader",
    "LogConfig",
    "PPOConfig",
    "PolicyConfig",
    "RolloutStorage",
    "StuckConfig",
    "StuckReplay",
    "SubtaskCurriculum",
    "ToyVecEnv",
    "TrainConfig",
    "Trainer",
    "WarmStart",
    "bc_loss",
    "compute_gae",
    "gaussian_kl",
    "human_completion",
    "human_return",
    "is_stuck",
    "load_npz",
    "ppo_loss",
    "save_npz",
    "send_command",
    "small",
    "thesis",
    "toy_demos",
]
