import numpy as np
import pytest

from dexteach.errors import DexteachError
from dexteach.rl import ToyVecEnv, Trainer, load_demo_source, save_npz, toy_demos
from dexteach.rl.demos import ArrayDemos, ConcatDemos


def test_npz_round_trip(tmp_path):
    d = toy_demos(3, max_episode_steps=20)
    save_npz(tmp_path / "d.npz", d)
    e = load_demo_source(tmp_path / "d.npz")
    assert (e.task, e.subtasks, e.num_episodes) == ("toy", ("reach", "push"), 3)
    np.testing.assert_array_equal(e.arrays()[1], d.arrays()[1])
    np.testing.assert_allclose(e.subtask_returns(1), d.subtask_returns(1))
    assert e.subtask_lengths(0).sum() + e.subtask_lengths(1).sum() == 60
    o, a = e.arrays(0)
    assert len(o) == len(a) == e.subtask_lengths(0).sum()


def test_concat_demos():
    d = toy_demos(2, max_episode_steps=10)
    c = ConcatDemos([d, d])
    assert c.num_episodes == 4 and len(c.arrays()[0]) == 40
    assert len(c.subtask_returns(0)) == 4


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"task": "door"}, "demos are for task 'door'"),
        ({"obs_dim": 3}, "obs_dim 3 != env obs_dim 10"),
        ({"action_dim": 5}, "action_dim 5 != env action_dim 2"),
    ],
)
def test_validation_errors_are_one_clear_line(cfg_factory, kwargs, msg):
    obs_dim, action_dim = kwargs.get("obs_dim", 10), kwargs.get("action_dim", 2)
    d = ArrayDemos(
        np.zeros((4, obs_dim)),
        np.zeros((4, action_dim)),
        np.zeros(4),
        np.zeros(4),
        task=kwargs.get("task", "toy"),
    )
    with pytest.raises(DexteachError, match=msg) as err:
        Trainer(cfg_factory("ibc-rl", 4), ToyVecEnv(4), demos=d)
    assert "\n" not in str(err.value)


def test_missing_npz_arrays(tmp_path):
    np.savez(tmp_path / "bad.npz", obs=np.zeros((2, 10)))
    with pytest.raises(DexteachError, match="lacks array"):
        load_demo_source(tmp_path / "bad.npz")
    with pytest.raises(DexteachError, match="not found"):
        load_demo_source(tmp_path / "nope.npz")


def test_toy_env_contract():
    env = ToyVecEnv(8, seed=3, max_episode_steps=5)
    obs = env.reset()
    assert obs.shape == (8, 10)
    for _ in range(5):
        obs, r, term, trunc, info = env.step(torch_zeros(8, 2))
    assert bool(trunc.all()) and not bool(term.any())
    assert set(info) >= {"final_obs", "success", "subtask_done", "reward_terms", "nan_resets"}
    assert float(r.min()) >= 0.0 and float(r.max()) <= 1.0


def torch_zeros(*shape):
    import torch

    return torch.zeros(*shape)
