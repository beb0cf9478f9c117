"""dexteach's learning engine: our own PPO (rsl_rl layering), behaviour cloning and the IBC-RL schedule.

Layers: `ActorCritic` (networks) -> `RolloutStorage` + `compute_gae` (data) -> `PPO` / `BehaviourCloning`
(algorithms) -> schedule plug-ins (`WarmStart`, `SubtaskCurriculum`, `StuckReplay`) -> `Trainer` (loop,
logging, checkpoints, teacher commands). Configs are the dataclasses of `dexteach.rl.config` (presets
``thesis`` and ``small``). `dexteach.rl.run` reads a run dir back (config, policy) and evaluates a policy.
`ToyVecEnv` is a two-subtask torch env for tests and demos of the CLI. rl sees an env only through
`dexteach.vec_env.VecEnv` and demos only through `DemoData`; demo files reach it through a `DemoLoader`.
"""

from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.bc import BehaviourCloning, bc_loss
from dexteach.rl.config import (
    PRESETS,
    BCConfig,
    CurriculumConfig,
    LogConfig,
    PolicyConfig,
    PPOConfig,
    StuckConfig,
    TrainConfig,
    small,
    thesis,
)
from dexteach.rl.control import send_command
from dexteach.rl.demos import ArrayDemos, DemoData, DemoLoader, human_completion, human_return, load_npz, save_npz
from dexteach.rl.ppo import PPO, gaussian_kl, ppo_loss
from dexteach.rl.schedule import StuckReplay, SubtaskCurriculum, WarmStart, is_stuck
from dexteach.rl.storage import RolloutStorage, compute_gae
from dexteach.rl.toy import ToyVecEnv, toy_demos
from dexteach.rl.trainer import Trainer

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
