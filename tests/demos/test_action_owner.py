"""The 52-d action has one owner: the recorder's base PD follows the task's force/torque scales (measured in the
sim), and the demos read one env's state through the task's public state API."""

import numpy as np
import pytest
import torch

from dexteach.demos.record import Recorder, StateCodec
from dexteach.sim import constants as C
from dexteach.tasks import TASKS, make_vec

torch.set_num_threads(1)
UNIT = 0.1  # a small base command: the hands stay clear of the scene for the few steps measured


def _qvel_after(task, action: torch.Tensor, steps: int = 6) -> np.ndarray:
    task.reset()
    for _ in range(steps):
        task.step(action)
    return task.backend.field("qvel")[0].double().numpy().copy()


@pytest.mark.parametrize("factor", [0.5, 2.0])
@pytest.mark.parametrize("name", sorted(TASKS))
def test_recorder_pd_follows_a_changed_scale(name, factor, monkeypatch):
    """Scale a task's transition/orientation factors: the recorder's PD keeps the derivative loop gain 0.5.

    The gain ``Kd G / scale`` uses G measured in the sim (base speed per unit action at terminal velocity, with
    a zero-action run subtracted), so a scale changed in the task but not in the PD (or the reverse) fails here.
    """
    cls = TASKS[name]
    monkeypatch.setattr(cls, "transition_scale", cls.transition_scale * factor)
    monkeypatch.setattr(cls, "orientation_scale", cls.orientation_scale * factor)
    task = make_vec(name, 1, nthread=1)
    pd = Recorder(task, "thesis").pd_config
    m = task.model
    slide_z = m.jnt_dofadr[m.joint(C.PREFIX["right"] + "base_slide_z").id]
    ball = m.jnt_dofadr[m.joint(C.PREFIX["left"] + "base_ball").id]
    a = torch.zeros(1, C.ACTION_DIM)
    a[0, 2] = UNIT  # right hand: base force +z
    a[0, C.HAND_ACTION_DIMS + 5] = UNIT  # left hand: base torque +z
    dv = _qvel_after(task, a) - _qvel_after(task, torch.zeros(1, C.ACTION_DIM))
    g_pos = dv[slide_z] / UNIT  # m/s per unit action
    g_rot = np.linalg.norm(dv[ball:ball + 3]) / UNIT  # rad/s per unit action
    assert pd.kd_pos * g_pos / pd.pos_scale == pytest.approx(0.5, rel=0.05)
    assert pd.kd_rot * g_rot / pd.rot_scale == pytest.approx(0.5, rel=0.05)
    # the numbers behind it: 1/60 x transition_scale x 1e5 N and 1/60 x orientation_scale x 1e3 N m per unit
    # times PhysX's share of the force on a damped link (1 - 100 / 120: the default physics, `physics=reference`)
    assert task.force_scale == pytest.approx(cls.transition_scale * 1e5 / 60 / 6)
    assert task.torque_scale == pytest.approx(cls.orientation_scale * 1e3 / 60 / 6)


@pytest.mark.parametrize("name", sorted(TASKS))
def test_one_env_state_api(name):
    """held_noise / rng_state / noise_seed agree with get_state, are copies, and a codec restore keeps the RNG."""
    task = make_vec(name, 1, seed=5, nthread=1, obs_noise=(0.01, 0.02), action_noise=(0.01, 0.05))  # held noise
    assert task.noise_seed == 5
    task.seed(7)
    assert task.noise_seed == 7
    task.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        task.step(torch.rand(1, C.ACTION_DIM, generator=g) * 2 - 1)
    obs_noise, act_noise = task.held_noise()
    state = task.get_state()
    assert obs_noise.abs().sum() > 0 and act_noise.abs().sum() > 0
    assert torch.equal(obs_noise, state["obs_noise"]) and torch.equal(act_noise, state["act_noise"])
    assert torch.equal(task.rng_state(), state["rng"])
    obs_noise += 1.0  # a copy: the task's held noise is untouched
    assert torch.equal(task.held_noise()[0], state["obs_noise"])

    codec = StateCodec(task)
    vec = codec.flatten(task)
    a = torch.rand(1, C.ACTION_DIM, generator=g) * 2 - 1
    obs1 = task.step(a)[0]
    task.set_state(state)
    codec.restore(task, vec, state["obs"][0].numpy())  # noise from the flat state, the generator kept
    assert torch.equal(task.rng_state(), state["rng"])
    assert torch.equal(task.step(a)[0], obs1)
