"""The tasks are as hard as the thesis's: reach is a real subtask, hand angles are continuous around every start
pose, Table I noise is Isaac Gym's domain randomisation, and the thesis preset is the thesis's state."""

import math

import mujoco
import numpy as np
import pytest
import torch

import dexteach

VARIANTS = [(name, {}) for name in dexteach.TASKS] + [("close_door", {"variant": "outward"})]
IDS = [t + ("-" + "-".join(kw.values()) if kw else "") for t, kw in VARIANTS]


# ---- reach is a real subtask ------------------------------------------------------------------------------------
@pytest.mark.parametrize("task,kw", VARIANTS, ids=IDS)
def test_reach_is_not_done_at_reset(task, kw):
    env = dexteach.make_vec(task, 2, **kw)
    env.reset()
    dist = env.quantities().dist  # (2 envs, right/left) eq. 20 sums at reset
    margin = 1.4 * env.reach_threshold  # both hands at least 40 % beyond the threshold (>= 0.7 m for 0.5)
    assert (dist >= margin).all(), dist
    for _ in range(3):  # hands hovering (zero action: fingers to mid-range) stay out of reach
        *_, info = env.step(torch.zeros(2, 52))
        assert not info["subtask_done"].any()
        assert (info["dist"] > env.reach_threshold + 0.2).all(), info["dist"]


# ---- hand_euler continuous around the start pose ------------------------------------------------------------------
def _rotated_state(env, start: dict, hand: str, axis: int, angle: float) -> dict:
    """``start`` with one hand's base ball joint turned by ``angle`` about its ``axis`` (mount frame)."""
    import copy

    state = copy.deepcopy(start)
    adr = env.model.jnt_qposadr[env.model.joint(f"{'rh' if hand == 'right' else 'lh'}/base_ball").id]
    q = state["physics"]["qpos"][0, adr : adr + 4].astype(np.float64)
    turn = np.zeros(4)
    mujoco.mju_axisAngle2Quat(turn, np.eye(3)[axis], angle)
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, q, turn)
    state["physics"]["qpos"][0, adr : adr + 4] = out
    del state["obs"]  # recompute the observation from the rotated state
    return state


@pytest.mark.parametrize("task", list(dexteach.TASKS))
def test_default_hand_euler_is_continuous_at_every_start_pose(task):
    env = dexteach.make_vec(task, 1)
    ref = dexteach.make_vec(task, 1, obs_layout="reference")
    o0, r0 = env.reset(), ref.reset()
    s0, t0 = env.get_state(), ref.get_state()
    for hand in ("right", "left"):
        sl = env.obs_slice(f"{hand}/hand_euler")
        assert torch.allclose(o0[0, sl], torch.zeros(3), atol=1e-6)  # the start orientation reads 0
        jumps = []
        for axis in range(3):
            for angle in (0.02, -0.02):
                env.set_state(_rotated_state(env, s0, hand, axis, angle))
                d = (env.observation()[0, sl] - o0[0, sl]).abs()
                assert d.max() <= abs(angle) * 1.05 + 1e-6 and d.max() >= abs(angle) * 0.95, (axis, angle, d)
                ref.set_state(_rotated_state(ref, t0, hand, axis, angle))
                jumps.append(float((ref.observation()[0, sl] - r0[0, sl]).abs().max()))
        assert max(jumps) > 3.0  # the reference layout keeps its seam (a turn of 0.02 rad reads as ~2 pi or pi)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_base_torque_steps_move_default_hand_euler_a_little(sign):
    # on the reference angles three such steps moved an entry by 4.3-5.0 in every task (a seam crossing)
    for task in dexteach.TASKS:
        env = dexteach.make_vec(task, 1)
        o0 = env.reset()
        a = torch.zeros(1, 52)
        a[0, 3:6] = a[0, 29:32] = sign * 0.05  # a small base torque on both hands
        for _ in range(3):
            obs, *_ = env.step(a)
        for hand in ("right", "left"):
            sl = env.obs_slice(f"{hand}/hand_euler")
            d = (obs[0, sl] - o0[0, sl]).abs().max()
            assert 1e-4 < d < 0.2, (task, hand, d)


def test_reference_layout_is_the_absolute_isaac_euler():
    env = dexteach.make_vec("grasp_and_place", 1, obs_layout="reference")
    dflt = dexteach.make_vec("grasp_and_place", 1)
    o, d = env.reset(), dflt.reset()
    # palms down, fingers towards -x: roll pi/2, pitch 0, yaw 3 pi/2 in [0, 2 pi) (Isaac Gym's get_euler_xyz)
    for hand in ("right", "left"):
        sl = env.obs_slice(f"{hand}/hand_euler")
        got = o[0, sl].numpy()
        assert got[0] == pytest.approx(math.pi / 2, abs=1e-5) and got[2] == pytest.approx(1.5 * math.pi, abs=1e-5)
        assert min(got[1], 2 * math.pi - got[1]) < 1e-5
    keep = torch.ones(env.obs_dim, dtype=torch.bool)
    for hand in ("right", "left"):
        keep[env.obs_slice(f"{hand}/hand_euler")] = False
    assert torch.equal(o[0, keep], d[0, keep])  # the layouts differ only in the hand angles
    forced = dexteach.make_vec("grasp_and_place", 1, hand_euler="world")
    assert torch.equal(forced.reset(), o)


# ---- Table I noise as Isaac Gym ran it ------------------------------------------------------------------------------
def _noise_diffs(steps: int, n: int = 8, seed: int = 0, **noise) -> list[torch.Tensor]:
    """Observation noise per step (noisy minus clean observation) on swing_cup under zero actions."""
    env = dexteach.make_vec("swing_cup", n, seed=seed, noise_kind="gaussian", **noise)
    clean = dexteach.make_vec("swing_cup", n, seed=seed)
    env.reset(), clean.reset()
    z = torch.zeros(n, 52)
    out = []
    for _ in range(steps):
        o, *_ = env.step(z)
        c, *_ = clean.step(z)
        out.append((o - c).double())
    return out


def test_gaussian_white_noise_statistics():
    d = _noise_diffs(10, obs_noise=(0.01, 0.1))
    x = torch.stack(d)  # (10 steps, 8 envs, 417)
    assert x.mean().item() == pytest.approx(0.01, abs=0.003)
    assert x.std().item() == pytest.approx(0.1, rel=0.03)
    a, b = (x[:-1] - 0.01).flatten(), (x[1:] - 0.01).flatten()
    assert abs(float((a * b).mean() / (a.std() * b.std()))) < 0.05  # fresh every step: uncorrelated in time


def test_gaussian_correlated_noise_is_held_for_the_period_then_redrawn():
    d = _noise_diffs(9, obs_noise_correlated=(0.0, 0.1), noise_period=4)
    for k in (1, 2, 3):
        assert torch.allclose(d[k], d[0], atol=1e-6)  # steps 0-3 share one draw
    assert not torch.allclose(d[4], d[3], atol=1e-3)  # redrawn at step 4, then held again
    assert torch.allclose(d[7], d[4], atol=1e-6) and not torch.allclose(d[8], d[7], atol=1e-3)
    for k in (0, 4, 8):
        assert d[k].std().item() == pytest.approx(0.1, rel=0.1) and abs(d[k].mean().item()) < 0.01


def test_linear_schedule_ramps_at_the_redraws():
    d = _noise_diffs(12, obs_noise=(0.0, 0.1), obs_noise_correlated=(0.0, 0.1), noise_period=4,
                     noise_schedule="linear", noise_schedule_steps=8)
    both = math.sqrt(0.1**2 + 0.1**2)
    for k in range(4):
        assert d[k].abs().max().item() < 1e-6  # scale 0 until the first redraw after step 0
    for k, scale in ((4, 0.5), (8, 1.0)):
        got = torch.stack(d[k:k + 4]).std().item()
        assert got == pytest.approx(scale * both, rel=0.05), (k, got)


def test_schedule_factor_by_hand():
    env = dexteach.make_vec("open_scissors", 1, preset="thesis")
    # Isaac takes the factor at each redraw (every 600 steps): full noise from the first redraw at >= 40 000 steps
    cases = {0: 0.0, 599: 0.0, 600: 600 / 40000, 20000: 19800 / 40000, 40000: 39600 / 40000, 40199: 0.99,
             40200: 1.0, 90000: 1.0}
    for step, expect in cases.items():
        env.global_step = step
        assert env.noise_scale() == pytest.approx(expect)
    const = dexteach.make_vec("open_scissors", 1, noise_kind="gaussian", noise_schedule="constant",
                              noise_schedule_steps=1000, noise_period=100)
    for step, expect in {0: 0.0, 999: 0.0, 1000: 1.0}.items():
        const.global_step = step
        assert const.noise_scale() == expect
    held = dexteach.make_vec("open_scissors", 1, noise_kind="held", obs_noise=(0.0, 0.002),
                             noise_schedule="linear")
    assert held.noise_scale() == 1.0  # the schedule is the gaussian kind's only


def test_gaussian_action_noise_statistics():
    n = 8
    env = dexteach.make_vec("swing_cup", n, seed=4, noise_kind="gaussian", action_noise=(0.0, 0.05),
                            action_noise_correlated=(0.0, 0.015), noise_period=5)
    env.reset()
    z = torch.zeros(n, 52)
    acts = []
    for _ in range(20):
        env.step(z)
        acts.append(env.last_actions.double().clone())  # the applied action = 0 + noise (no clip at this size)
    x = torch.stack(acts)
    assert x.std().item() == pytest.approx(math.sqrt(0.05**2 + 0.015**2), rel=0.05)
    assert abs(x.mean().item()) < 0.003
    within = (x[1:5] - x[0:4]).std().item()  # inside one period only the white part changes
    assert within == pytest.approx(math.sqrt(2) * 0.05, rel=0.07)


def test_gaussian_noise_same_seed_same_rollout_and_state_round_trip():
    kw = {"preset": "thesis", "noise_period": 3, "noise_schedule_steps": 6}
    a_env, b_env = (dexteach.make_vec("open_scissors", 4, seed=5, **kw) for _ in range(2))
    c_env = dexteach.make_vec("open_scissors", 4, seed=6, **kw)
    for e in (a_env, b_env, c_env):
        e.reset()
    gen = torch.Generator().manual_seed(0)
    acts = [torch.rand(4, 52, generator=gen) * 2 - 1 for _ in range(16)]
    for i, a in enumerate(acts[:10]):
        oa, *_ = a_env.step(a)
        ob, *_ = b_env.step(a)
        oc, *_ = c_env.step(a)
        assert torch.equal(oa, ob)
        if i >= 3:  # the noise is on once the schedule has moved
            assert not torch.equal(oa, oc)
    state = a_env.get_state()  # mid-schedule: global_step 10, the schedule position
    first = [a_env.step(a)[0] for a in acts[10:]]
    b_env.set_state(state)
    second = [b_env.step(a)[0] for a in acts[10:]]
    for o1, o2 in zip(first, second, strict=True):
        assert torch.equal(o1, o2)


# ---- the thesis preset is the thesis's state --------------------------------------------------------------------
@pytest.mark.parametrize("task", list(dexteach.TASKS))
def test_thesis_preset_is_table1_state_and_noise(task):
    env = dexteach.make_vec(task, 1, preset="thesis")
    assert env.obs_dim == (436 if task == "grasp_and_place" else 428)
    c = env.cfg
    assert (c.obs_layout, c.noise_kind, c.noise_schedule, c.noise_period, c.noise_schedule_steps) == (
        "thesis", "gaussian", "linear", 600, 40000)
    assert (c.obs_noise, c.action_noise) == ((0.0, 0.002), (0.0, 0.05))
    assert (c.obs_noise_correlated, c.action_noise_correlated) == ((0.0, 0.001), (0.0, 0.015))
    assert c.euler_frame == "world"  # the reference's angles, as the thesis observed them


def test_train_preset_thesis_maps_to_the_thesis_state_and_old_noise_stays_reachable():
    from dexteach.commands.train import TrainCmd

    cfg, *_ = TrainCmd.from_args(["--task", "open_scissors", "--preset", "thesis"], "t")._config()
    env = dexteach.make_vec(cfg.task, 1, **cfg.env_kwargs)
    assert env.obs_dim == 428 and env.cfg.noise_kind == "gaussian"
    cfg, *_ = TrainCmd.from_args(["--task", "open_scissors", "--env", "obs_layout=reference", "noise_kind=held"],
                                  "t")._config()
    old = dexteach.make_vec(cfg.task, 1, **cfg.env_kwargs)  # the earlier thesis preset: 417 dims, held bias
    assert old.obs_dim == 417 and old.cfg.noise_kind == "held" and old.noise_scale() == 1.0
    assert old.cfg.obs_noise == (0.0, 0.002) and old.cfg.action_noise == (0.0, 0.05)
    cfg, *_ = TrainCmd.from_args(["--task", "open_scissors", "--preset", "small"], "t")._config()
    assert dexteach.make_vec(cfg.task, 1, **cfg.env_kwargs).cfg.obs_layout == "default"


# ---- hand_start: the reference's start positions as an option -----------------------------------------------------
REFERENCE_STARTS = {  # Bi-DexHands' hand actor positions (right, left), docs/simulator.md
    "grasp_and_place": ((0.55, 0.2, 0.8), (0.55, -0.2, 0.8)),
    "open_scissors": ((0.55, 0.2, 0.8), (0.55, -0.2, 0.8)),
    "close_door": ((0.9, 0.5, 0.6), (0.9, -0.5, 0.6)),
    "close_door-outward": ((0.55, 0.2, 0.6), (0.55, -0.2, 0.6)),
    "swing_cup": ((0.35, 0.2, 0.8), (0.35, -0.2, 0.8)),
}


def _mounts(env) -> np.ndarray:
    """World positions of the two hand mounts at reset (right, left)."""
    from dexteach.sim import constants as C

    d = env.backend.data(0)
    return np.stack([d.xpos[env.model.body(C.name(hand, "hand mount")).id] for hand in C.HANDS])


@pytest.mark.parametrize("task,kw", VARIANTS, ids=IDS)
def test_hand_start_reference_puts_the_hands_where_bi_dexhands_does(task, kw):
    own = dexteach.make_vec(task, 1, **kw)
    ref = dexteach.make_vec(task, 1, hand_start="reference", **kw)
    own.reset(), ref.reset()
    key = task + ("-" + "-".join(kw.values()) if kw else "")
    np.testing.assert_allclose(_mounts(ref), REFERENCE_STARTS[key], atol=1e-9)
    np.testing.assert_allclose(_mounts(own), [p.pos for p in own.placements().values()], atol=1e-9)
    differs = not np.allclose(_mounts(own), _mounts(ref))
    assert differs == (key in ("close_door", "swing_cup"))  # the others start where Bi-DexHands does
    for hand in ("right", "left"):  # same orientation: only the position is the option's
        assert np.allclose(own.placements()[hand].quat(), ref.hand_placements()[hand].quat())
    if key == "open_scissors":  # our scissors keep our narrower start over their plates
        old = dexteach.make_vec(task, 1, scissors_geometry="dexteach")
        assert np.allclose(_mounts(old), [(0.55, 0.12, 0.8), (0.55, -0.12, 0.8)])
    if key == "close_door":  # the reference pose starts 0.64 / 0.76 m from the reference door's bars (the default
        # physics), 0.37 from our door's (handles 11.7 cm lower): both within 1.4 x the reach threshold (0.7)
        np.testing.assert_allclose(ref.quantities().dist[0].numpy(), [0.636, 0.756], atol=0.01)
        low = dexteach.make_vec(task, 1, hand_start="reference", physics="dexteach")
        low.reset()
        assert (low.quantities().dist < 1.4 * low.reach_threshold).all()


# ---- the reference scissors (scissors_geometry='reference') -------------------------------------------------------
def test_reference_scissors_put_the_reward_points_where_bi_dexhands_computes_them():
    """World points of the reference's handle offsets (link_0 + 0.2 x - 0.1 z, link_1 + 0.15 x + 0.1 z), computed
    from its URDF chain: (0.152, -0.032) and (0.150, -0.100) closed, the right one at (0.151, 0.033) at -0.3 rad."""
    env = dexteach.make_vec("open_scissors", 1, scissors_geometry="reference", hand_start="reference",
                            physics="reference")
    env.reset()
    m, d = env.model, env.backend.data(0)
    right, left = (d.site_xpos[m.site(f"scissors_handle_{h}").id] for h in ("right", "left"))
    np.testing.assert_allclose(right[:2], [0.1520, -0.0317], atol=5e-4)
    np.testing.assert_allclose(left[:2], [0.1499, -0.1001], atol=5e-4)
    assert m.body_subtreemass[m.body("scissors").id] == pytest.approx(0.208)
    # the reference's sums (1.51, 1.24 with its points at z 0.6; ours rest 8 mm higher, on the table)
    np.testing.assert_allclose(env.quantities().dist[0].numpy(), [1.51, 1.24], atol=0.015)
    hinge = m.jnt_qposadr[m.joint("scissors_hinge").id]
    z0 = d.xpos[m.body("scissors").id][2]
    for _ in range(30):  # at rest on the table, still closed
        env.step(torch.zeros(1, 52))
    assert abs(d.xpos[m.body("scissors").id][2] - z0) < 1e-3 and d.qpos[hinge] == pytest.approx(-0.59, abs=1e-3)
    d.qpos[hinge] = -0.3
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site_xpos[m.site("scissors_handle_right").id][:2] - d.xpos[m.body("scissors").id][:2],
                               [0.1508 + 0.069825, 0.0329 + 0.00342], atol=1e-3)
    own = dexteach.make_vec("open_scissors", 1, scissors_geometry="dexteach", physics="dexteach")
    assert own.model.body_subtreemass[own.model.body("scissors").id] == pytest.approx(0.114, abs=1e-3)
    default = dexteach.make_vec("open_scissors", 1)  # the reference scissors and physics are the default
    assert default.cfg.scissors_geometry == "reference" and default.cfg.physics == "reference"
    assert m.body_subtreemass[m.body("scissors").id] == default.model.body_subtreemass[m.body("scissors").id]
