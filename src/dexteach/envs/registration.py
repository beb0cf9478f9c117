"""Gymnasium ids of the four tasks, registered on ``import dexteach``.

Entry points are strings: nothing heavy is imported until ``gymnasium.make``.
"""

from __future__ import annotations

GYM_IDS: dict[str, str] = {
    "grasp_and_place": "dexteach/GraspAndPlace-v0",
    "open_scissors": "dexteach/OpenScissors-v0",
    "close_door": "dexteach/CloseDoor-v0",
    "swing_cup": "dexteach/SwingCup-v0",
}
EPISODE_STEPS = {"grasp_and_place": 500, "open_scissors": 150, "close_door": 250, "swing_cup": 300}


def register() -> None:
    """Register the four ids with Gymnasium (idempotent; a no-op without gymnasium)."""
    try:
        import gymnasium as gym
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    for task, env_id in GYM_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="dexteach.envs.gym_env:DexteachGymEnv", kwargs={"task": task},
                         max_episode_steps=EPISODE_STEPS[task])
