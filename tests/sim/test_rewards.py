"""Rewards against hand-computed numbers, both variants, and success predicates on constructed states."""

import math

import numpy as np
import pytest
import torch

import dexteach
from dexteach.sim.math import quat_angle_to
from dexteach.tasks import rewards as R

t = torch.tensor


def test_fingertip_distance_is_eq20():
    tips = torch.zeros(1, 5, 3)
    tips[0, :, 0] = t([3.0, 0.0, 0.0, 1.0, 0.0])
    tips[0, 1, 1] = 4.0
    handle = torch.zeros(1, 3)
    # distances 3, 4, 0, 1, 0 -> 8
    assert R.fingertip_distance(tips, handle).item() == pytest.approx(8.0)


def test_grasp_and_place_thesis_vs_reference_coefficient():
    r_d, l_d, d = t([0.1]), t([0.2]), t([0.05])
    th = R.grasp_and_place(r_d, l_d, d, "thesis")
    ref = R.grasp_and_place(r_d, l_d, d, "bidexhands")
    assert th["right_reach"].item() == pytest.approx(math.exp(-1.0))
    assert th["left_reach"].item() == pytest.approx(math.exp(-2.0))
    assert th["objects_together"].item() == pytest.approx(10 * math.exp(-0.5))
    assert ref["objects_together"].item() == pytest.approx(2 * math.exp(-0.5))
    assert R.total(th).item() == pytest.approx(math.exp(-1) + math.exp(-2) + 10 * math.exp(-0.5))


def test_open_scissors_gate_only_in_reference():
    near = R.open_scissors(t([0.5]), t([0.6]), t([-0.29]), "bidexhands")
    far = R.open_scissors(t([0.5]), t([0.8]), t([-0.29]), "bidexhands")
    thesis_far = R.open_scissors(t([0.5]), t([0.8]), t([-0.29]), "thesis")
    assert R.total(near).item() == pytest.approx(2 - 0.5 - 0.6 + 5 * 0.3)
    assert far["opening"].item() == 0.0
    assert R.total(thesis_far).item() == pytest.approx(2 - 0.5 - 0.8 + 1.5)


def test_close_door_thesis_has_no_left_term():
    th = R.close_door(t([0.4]), t([0.3]), t([-0.25]), "thesis")
    assert R.total(th).item() == pytest.approx(3 - 0.4 - 2 * 0.25)
    ref_in = R.close_door(t([0.4]), t([0.3]), t([-0.25]), "bidexhands")
    assert R.total(ref_in).item() == pytest.approx(2 - 0.4 - 0.3 + (1 - 0.5))
    ref_out = R.close_door(t([0.4]), t([0.6]), t([-0.25]), "bidexhands", outward=True)
    assert R.total(ref_out).item() == pytest.approx(6 - 0.4 - 0.6)  # gate closed: l_d >= 0.5


def test_swing_cup_orientation_bonus():
    th = R.swing_cup(t([0.2]), t([0.1]), t([0.4]), "thesis")
    assert R.total(th).item() == pytest.approx(-0.3 + 5 / 0.5 - 1)
    gated = R.swing_cup(t([0.2]), t([0.45]), t([0.4]), "bidexhands")
    assert gated["orientation"].item() == 0.0


def test_rot_angle_of_a_quarter_turn():
    goal = t([[math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]])
    assert quat_angle_to(t([[1.0, 0, 0, 0]]), goal).item() == pytest.approx(math.pi / 2, abs=1e-6)
    assert quat_angle_to(-goal, goal).item() == pytest.approx(0.0, abs=1e-3)  # q and -q are one rotation


def _set_qpos(env, joint, value):
    state = env.get_state()
    adr = env.model.jnt_qposadr[env.model.joint(joint).id]
    state["physics"]["qpos"][0, adr : adr + np.size(value)] = value
    del state["obs"]
    env.set_state(state)
    return env.quantities()


def test_scissors_success_when_opened():
    env = dexteach.make_vec("open_scissors", 1)
    env.reset()
    assert not env.success(env.quantities()).item()
    q = _set_qpos(env, "scissors_hinge", 0.0)
    assert q.extra["angle"].item() == pytest.approx(0.0)
    assert env.success(q).item()
    assert env.reward_terms(q)["opening"].item() == pytest.approx(5 * 0.59)


@pytest.mark.parametrize("variant", ["inward", "outward"])
def test_door_success_when_closed(variant):
    env = dexteach.make_vec("close_door", 1, variant=variant)
    env.reset()
    q0 = env.quantities()
    assert not env.success(q0).item()
    assert abs(q0.handles[0, 0, 1] - q0.handles[0, 1, 1]) > 0.5
    _set_qpos(env, "door_hinge_right", 0.0)
    q = _set_qpos(env, "door_hinge_left", 0.0)
    assert env.success(q).item()
    assert abs(q.handles[0, 0, 1] - q.handles[0, 1, 1]) < 0.15


@pytest.mark.parametrize("reward,turn,ok", [("thesis", 90, True), ("thesis", 180, False),
                                            ("bidexhands", 180, True)])
def test_cup_success_at_the_goal_turn(reward, turn, ok):
    env = dexteach.make_vec("swing_cup", 1, reward=reward)
    env.reset()
    assert not env.success(env.quantities()).item()
    adr = env.model.jnt_qposadr[env.model.joint("cup_free").id]
    quat = np.array([math.cos(math.radians(turn) / 2), 0, 0, math.sin(math.radians(turn) / 2)])
    state = env.get_state()
    state["physics"]["qpos"][0, adr + 3 : adr + 7] = quat
    del state["obs"]
    env.set_state(state)
    assert env.success(env.quantities()).item() == ok


def test_cup_falls_off_means_failure():
    env = dexteach.make_vec("swing_cup", 1)
    env.reset()
    state = env.get_state()
    adr = env.model.jnt_qposadr[env.model.joint("cup_free").id]
    state["physics"]["qpos"][0, adr + 2] = 0.1
    del state["obs"]
    env.set_state(state)
    assert env.failure(env.quantities()).item()


def test_grasp_and_place_success_when_cube_in_bucket():
    env = dexteach.make_vec("grasp_and_place", 1)
    env.reset()
    assert not env.success(env.quantities()).item()
    adr = env.model.jnt_qposadr[env.model.joint("cube_free").id]
    state = env.get_state()
    state["physics"]["qpos"][0, adr : adr + 3] = [0.0, 0.2, 0.63]
    del state["obs"]
    env.set_state(state)
    q = env.quantities()
    assert env.success(q).item()
    assert env.reward_terms(q)["objects_together"].item() > 10 * math.exp(-10 * 0.05)


def test_reach_predicate_on_constructed_distances():
    env = dexteach.make_vec("open_scissors", 1)
    env.reset()
    q = env.quantities()
    assert not env.reach_done(q).item()
    q.dist = torch.tensor([[0.1, 0.45]], dtype=q.dist.dtype)
    assert env.reach_done(q).item()
    q.dist = torch.tensor([[0.1, 0.55]], dtype=q.dist.dtype)
    assert not env.reach_done(q).item()
