import numpy as np
import pytest

from dexteach.demos.joints import compose_action, targets_to_unit, unit_to_targets
from dexteach.demos.pd import BasePD, PDConfig, rotation_error
from dexteach.demos.quat import IDENTITY, rotvec_to_quat
from dexteach.errors import DexteachError
from dexteach.filters import FilterConfig, filter_actions, knn_replace, time_neighbours, zero_small


def test_pd_on_constructed_error():
    pd = BasePD(PDConfig(), num_hands=2)
    cur_p, cur_q = np.zeros((2, 3)), np.tile(IDENTITY, (2, 1))
    tgt_p = np.array([[0.01, 0.0, -0.02], [0.0, 0.0, 0.0]])
    tgt_q = np.stack([rotvec_to_quat(np.array([0.0, 0.0, 0.1])), IDENTITY])
    a = pd(tgt_p, tgt_q, cur_p, cur_q)
    # first step: no derivative; force = 1000 e / 100, torque = 3000 e / 1500
    assert np.allclose(a[0], [0.1, 0.0, -0.2, 0.0, 0.0, 0.2])
    assert np.allclose(a[1], 0.0)
    # second step, the hand moved 5 mm: e_x = 0.005, de/dt = (0.005 - 0.01) * 60 = -0.3
    cur_p2 = np.array([[0.005, 0.0, -0.02], [0.0, 0.0, 0.0]])
    a2 = pd(tgt_p, tgt_q, cur_p2, cur_q)
    assert a2[0, 0] == pytest.approx((1000 * 0.005 + 200 * -0.3) / 100)
    assert a2[0, 2] == 1.0  # e_z 0.02 -> 0: de/dt = 1.2, u = 240 -> 2.4, clipped
    assert a2[0, 5] == pytest.approx(0.2)  # unchanged rotation error, zero derivative
    # residual (eq A.2) adds to the error; a huge error saturates at +-1
    pd.reset()
    res = np.zeros((2, 6))
    res[1, 1] = -0.05
    assert pd(tgt_p, tgt_q, cur_p, cur_q, residual=res)[1, 1] == pytest.approx(-0.5)
    pd.reset()
    assert pd(tgt_p * 100, tgt_q, cur_p, cur_q)[0, 0] == 1.0


def test_rotation_error_shortest_path_and_sign():
    q = rotvec_to_quat(np.array([0.0, 0.4, 0.0]))
    assert np.allclose(rotation_error(q, IDENTITY), [0, 0.4, 0])
    assert np.allclose(rotation_error(-q, IDENTITY), [0, 0.4, 0])  # q and -q are the same rotation
    assert np.allclose(rotation_error(IDENTITY, q), [0, -0.4, 0])
    with pytest.raises(DexteachError):
        BasePD(PDConfig(pos_scale=0))


def test_action_layout_helpers():
    lo_hi = unit_to_targets(np.array([-1.0, 1.0])[:, None] * np.ones(20))
    assert np.allclose(targets_to_unit(lo_hi), [[-1] * 20, [1] * 20])
    a = compose_action(np.full((2, 6), 2.0), np.zeros((2, 20)))
    assert a.shape == (52,) and a[0] == 1.0 and a[26] == 1.0  # base clipped, right hand first


def test_eq15_zeroes_small_components_without_touching_input():
    a = np.array([[0.01, -0.5], [-0.03, 0.02]])
    out = zero_small(a, 0.025)
    assert out.tolist() == [[0.0, -0.5], [-0.03, 0.0]]
    assert a[0, 0] == 0.01


def test_time_neighbours_window():
    nb = time_neighbours(6, 2)
    assert nb.tolist() == [[1, 2], [0, 2], [1, 3], [2, 4], [3, 5], [3, 4]]
    assert time_neighbours(3, 10).shape == (3, 2)  # k capped at T-1


def test_eq16_replaces_outliers_by_neighbour_mean():
    a = np.zeros((7, 2))
    a[:, 0] = 0.3
    a[3] = [0.9, 0.05]  # a spike in dim 0, a small wiggle in dim 1
    out = knn_replace(a, time_neighbours(7, 4), epsilon=0.2)
    assert out[3, 0] == pytest.approx(0.3)  # mean of steps 1, 2, 4, 5
    assert out[3, 1] == pytest.approx(0.05)  # within epsilon of its mean (0): kept
    # the spike lifts its neighbours' means to 0.45 (one pass over the input): 0.15 < eps, so they are kept
    assert np.allclose(out[[0, 1, 2, 4, 5, 6], 0], 0.3)
    tight = knn_replace(a, time_neighbours(7, 4), epsilon=0.1)
    assert tight[2, 0] == pytest.approx(0.45)


def test_filter_actions_pipeline_dims_and_state_neighbourhood():
    a = np.full((9, 3), 0.5)
    a[4] = [-0.5, 0.01, -0.5]
    out = filter_actions(a, FilterConfig(a_threshold=0.02, epsilon=0.2, k=4, dims=(0, 1)))
    assert out[4, 0] == pytest.approx(0.5) and out[4, 1] == pytest.approx(0.5) and out[4, 2] == -0.5
    assert a[4, 0] == -0.5  # input untouched
    # state neighbourhood: two clusters of observations; step 0's neighbours are its own cluster
    obs = np.concatenate([np.zeros((4, 2)), np.ones((4, 2)) * 10]) + np.arange(8)[:, None] * 1e-3
    acts = np.concatenate([np.full((4, 1), 0.2), np.full((4, 1), 0.8)])
    acts[0] = 0.9
    out = filter_actions(acts, FilterConfig(k=3, epsilon=0.1, neighbourhood="state"), obs=obs)
    assert out[0, 0] == pytest.approx(0.2)
    with pytest.raises(DexteachError):
        filter_actions(acts, FilterConfig(neighbourhood="state"))
    with pytest.raises(DexteachError):
        filter_actions(acts, FilterConfig(neighbourhood="space"))


def test_filter_method_none_returns_a_copy_of_the_raw_actions():
    acts = np.array([[0.01, 0.5], [0.9, -0.005], [0.2, 0.3]])
    out = filter_actions(acts, FilterConfig(method="none"))
    assert np.array_equal(out, acts) and out is not acts
    with pytest.raises(DexteachError, match="filter method"):
        filter_actions(acts, FilterConfig(method="median"))
