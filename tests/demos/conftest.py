import sys
from pathlib import Path

import numpy as np
import pytest

try:  # the package may not be installed in the venv yet: fall back to the src layout
    import dexteach.errors  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

from dexteach.demos.episode import Episode  # noqa: E402


def make_episode(t=20, obs_dim=7, act_dim=52, state_dim=5, seed=0, split=8, teacher="alice") -> Episode:
    rng = np.random.default_rng(seed)
    joints = rng.normal(size=(t, 2, 26, 3))
    joints[3, 1] = np.nan  # left hand missing at step 3
    valid = rng.random((t, 2, 26)) > 0.1
    valid[3, 1] = False
    return Episode(
        obs=rng.normal(size=(t + 1, obs_dim)),
        actions=rng.uniform(-1, 1, (t, act_dim)),
        actions_raw=rng.uniform(-1, 1, (t, act_dim)),
        states=rng.normal(size=(t + 1, state_dim)),
        rewards=rng.normal(size=t),
        terminations=np.arange(t) == t - 1,
        truncations=np.zeros(t, bool),
        success=np.arange(t) > t - 3,
        subtask=(np.arange(t) >= split).astype(np.int8),
        hand_joints=joints,
        hand_valid=valid,
        palm=rng.normal(size=(t, 2, 7)),
        timestamps=np.arange(t) / 60.0,
        teacher=teacher,
        source="scripted",
        seed=seed,
        succeeded=True,
        notes="test demo",
    )


@pytest.fixture
def episode_factory():
    return make_episode
