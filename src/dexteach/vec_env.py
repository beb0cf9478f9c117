"""The batched-environment contract every learner and recorder in dexteach relies on.

`dexteach.rl` sees an env only through it (`Trainer`, the schedule, the waiting states); the four tasks
(``dexteach.make_vec``) and `dexteach.rl.toy.ToyVecEnv` implement it. It lives outside ``rl/`` and ``tasks/``
so that neither imports the other.

All tensors live on ``env.device`` and have a leading ``num_envs`` dimension. Finished envs are reset
automatically inside ``step``; the observation they had *before* the reset is in ``info["final_obs"]`` so a
learner can bootstrap timeouts with V(s_{t+1}).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch


@runtime_checkable
class VecEnv(Protocol):
    """A batched env.

    Shapes: obs (N, obs_dim) float32; actions (N, action_dim) in [-1, 1]; reward (N,) float32;
    terminated / truncated (N,) bool.

    ``info`` always holds:

    - ``final_obs`` (N, obs_dim): the observation before auto-reset (equals ``obs`` where not done);
    - ``success`` (N,) bool: the task's success predicate at this step (before reset);
    - ``subtask_done`` (N,) bool: per env, whether the first subtask ("reach") is complete;
    - ``reward_terms`` dict name -> (N,) float32, the named terms whose weighted sum is ``reward``;
    - ``nan_resets`` (N,) bool: envs reset because their physics state became non-finite.

    The learner reads ``final_obs``, ``success`` and ``reward_terms``. ``get_state`` / ``set_state`` make a
    resume exact (an env whose ``get_state`` raises ``NotImplementedError`` is reset on resume instead).
    Optional: a dataclass ``cfg`` (the task config), saved with the states a waiting run shows its teacher.
    """

    num_envs: int
    obs_dim: int
    action_dim: int
    max_episode_steps: int
    device: torch.device
    subtasks: tuple[str, ...]
    reward_range: tuple[float, float]  # per-step (min, max) reward, used to normalise returns

    def reset(self) -> torch.Tensor: ...

    def step(
        self, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]: ...

    def get_state(self) -> Any: ...

    def set_state(self, state: Any) -> None: ...
