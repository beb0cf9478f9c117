"""Registry-driven smoke, determinism and state tests of every task."""

import numpy as np
import pytest
import torch

import dexteach
from dexteach.errors import DexteachError
from dexteach.sim import constants as C

TASKS = list(dexteach.TASKS)
N = 4


def _rand(n, gen):
    return torch.rand(n, 52, generator=gen) * 2 - 1


@pytest.fixture(scope="module", params=TASKS)
def env(request):
    return dexteach.make_vec(request.param, N, seed=3)


def test_registry_has_the_four_thesis_tasks():
    assert set(TASKS) == {"grasp_and_place", "open_scissors", "close_door", "swing_cup"}


def test_dims_match_the_reference(env):
    expected = 425 if env.name == "grasp_and_place" else 417
    assert env.obs_dim == expected
    assert env.action_dim == 52
    assert env.subtasks == ("reach", "manipulation")
    assert env.num_envs == N and env.substeps == 2 and env.model.opt.timestep == pytest.approx(1 / 120)


def test_smoke_zero_and_random_actions(env):
    obs = env.reset()
    assert obs.shape == (N, env.obs_dim) and obs.dtype == torch.float32
    gen = torch.Generator().manual_seed(0)
    for i in range(20):
        a = torch.zeros(N, 52) if i < 10 else _rand(N, gen)
        obs, rew, term, trunc, info = env.step(a)
        assert obs.shape == (N, env.obs_dim) and rew.shape == (N,)
        assert term.dtype == torch.bool and trunc.shape == (N,)
        assert torch.isfinite(obs).all() and torch.isfinite(rew).all()
        assert obs.abs().max() <= env.cfg.clip_obs
        assert info["final_obs"].shape == obs.shape
        assert set(info) >= {"success", "subtask_done", "reward_terms", "nan_resets"}
        total = sum(info["reward_terms"].values())
        assert torch.allclose(total, rew, atol=1e-5)


def test_truncation_at_episode_length(env):
    env.reset()
    z = torch.zeros(N, 52)
    for t in range(1, env.max_episode_steps + 1):
        _, _, term, trunc, _ = env.step(z)
        assert not term.any(), "hovering hands must not fail"
        assert bool(trunc.all()) == (t == env.max_episode_steps)
    assert (env.episode_step == 0).all()


def test_same_seed_same_rollout_with_noise():
    kw = {"preset": "thesis", "noise_schedule": "none"}  # full noise from step 0 (the preset ramps it up)
    a_env = dexteach.make_vec("open_scissors", N, seed=7, **kw)
    b_env = dexteach.make_vec("open_scissors", N, seed=7, **kw)
    c_env = dexteach.make_vec("open_scissors", N, seed=8, **kw)
    oa, ob, oc = a_env.reset(), b_env.reset(), c_env.reset()
    gen = torch.Generator().manual_seed(1)
    for _ in range(15):
        a = _rand(N, gen)
        oa, ra, *_ = a_env.step(a)
        ob, rb, *_ = b_env.step(a)
        oc, *_ = c_env.step(a)
        assert torch.equal(oa, ob) and torch.equal(ra, rb)
    assert not torch.equal(oa, oc)


@pytest.mark.parametrize("task", TASKS)
def test_state_round_trip_is_exact(task):
    env = dexteach.make_vec(task, N, seed=1, preset="thesis", noise_schedule="none")
    env.reset()
    gen = torch.Generator().manual_seed(2)
    for _ in range(5):
        env.step(_rand(N, gen))
    state = env.get_state()
    obs0 = env.observation()
    acts = [_rand(N, gen) for _ in range(8)]
    first = [env.step(a) for a in acts]
    env.set_state(state)
    assert torch.equal(env.observation(), obs0)
    second = [env.step(a) for a in acts]
    for (o1, r1, t1, u1, _), (o2, r2, t2, u2, _) in zip(first, second, strict=True):
        assert torch.equal(o1, o2) and torch.equal(r1, r2) and torch.equal(t1, t2) and torch.equal(u1, u2)


def test_nan_in_one_env_resets_only_that_env():
    env = dexteach.make_vec("swing_cup", N, seed=0)
    env.reset()
    z = torch.zeros(N, 52)
    for _ in range(3):
        env.step(z)
    env.backend.field("qvel")[1, 0] = float("nan")
    obs, rew, term, trunc, info = env.step(z)
    assert info["nan_resets"].tolist() == [False, True, False, False]
    assert trunc[1] and not trunc[[0, 2, 3]].any()
    assert torch.isfinite(obs).all() and torch.isfinite(rew).all()
    assert env.episode_step.tolist() == [4, 0, 4, 4]


def test_exploding_velocity_is_caught():
    env = dexteach.make_vec("open_scissors", 2, seed=0, explode_qvel=50.0)
    env.reset()
    env.backend.field("qvel")[0, 10] = 1e4  # a finger joint spinning absurdly fast
    *_, info = env.step(torch.zeros(2, 52))
    assert info["nan_resets"][0] and not info["nan_resets"][1]


def test_action_mapping_hits_joint_limits_and_wrench_scale():
    env = dexteach.make_vec("open_scissors", 2)
    env.reset()
    a = torch.zeros(2, 52)
    a[0, 6:26] = 1.0
    a[1, 6:26] = -1.0
    a[0, 0] = 1.0  # right hand base force +x
    a[1, 29] = -1.0  # left hand base torque -x
    env.apply_actions(a)
    ctrl = env.backend.field("ctrl")
    rng = env.model.actuator_ctrlrange
    ids = np.array([env.model.actuator(C.name("right", f"A_{j}")).id for j in C.ACTUATED])  # action dims 6:26
    assert np.allclose(ctrl[0, ids].numpy(), rng[ids, 1]) and np.allclose(ctrl[1, ids].numpy(), rng[ids, 0])
    xfrc = env.backend.field("xfrc_applied")
    fr, fl = (env.model.body(C.name(h, "forearm")).id for h in C.HANDS)
    # 833 N and 1.67 N m, as the reference commands, times PhysX's share on a damped link (1 - 100 / 120 = 1/6:
    # the default physics); physics=dexteach applies all of it
    assert xfrc[0, fr, 0].item() == pytest.approx(1 / 60 * 0.5 * 1e5 / 6)
    assert xfrc[1, fl, 3].item() == pytest.approx(-1 / 60 * 0.1 * 1e3 / 6)
    full = dexteach.make_vec("open_scissors", 2, physics="dexteach")
    full.apply_actions(a)
    assert full.backend.field("xfrc_applied")[0, fr, 0].item() == pytest.approx(1 / 60 * 0.5 * 1e5)


def test_observation_slices_are_named_and_scaled():
    env = dexteach.make_vec("close_door", 1)
    obs = env.reset()
    qpos = env.backend.field("qpos")[0]
    jq = [env.model.joint(f"rh/robot0:{j}") for j in ("WRJ1", "FFJ2")]
    sl = env.obs_slice("right/joint_pos")
    assert sl.stop - sl.start == 24
    for k, j in zip((0, 3), jq, strict=True):
        lo, hi = j.range
        expect = (2 * qpos[env.model.jnt_qposadr[j.id]] - hi - lo) / (hi - lo)
        assert obs[0, sl.start + k].item() == pytest.approx(expect.item(), abs=1e-6)
    tip = env.obs_slice("right/fingertip_state")
    assert tip.stop - tip.start == 65
    assert torch.allclose(obs[0, tip.start : tip.start + 3].double(), env.quantities().fingertips[0, 0, 0],
                          atol=1e-6)
    assert env.obs_slice("object/handle_left_pos").stop == 417


@pytest.mark.parametrize("task,dim", [("open_scissors", 428), ("grasp_and_place", 436)])
def test_thesis_layout_adds_goal_entries(task, dim):
    env = dexteach.make_vec(task, 1, obs_layout="thesis")
    obs = env.reset()
    assert env.obs_dim == dim
    goal = env.obs_slice("goal/pose")
    assert torch.allclose(obs[0, goal], torch.as_tensor(env.goal_pose(), dtype=torch.float32), atol=1e-6)


def test_table1_noise_is_held_then_redrawn():
    env = dexteach.make_vec("swing_cup", 2, seed=0, obs_noise=(0.001, 0.002), noise_period=3)
    clean = dexteach.make_vec("swing_cup", 2, seed=0)
    z = torch.zeros(2, 52)
    env.reset(), clean.reset()
    diffs = []
    for _ in range(6):
        o, *_ = env.step(z)
        c, *_ = clean.step(z)
        diffs.append(o - c)
    d = diffs[0][clean.observation().abs() < 4.9]
    assert d.abs().min() >= 0.001 - 1e-6 and d.abs().max() <= 0.002 + 1e-6
    assert torch.allclose(diffs[0], diffs[2], atol=1e-6)  # held within a period
    assert not torch.allclose(diffs[2], diffs[3], atol=1e-6)  # redrawn after noise_period steps


@pytest.mark.parametrize("kwargs,match", [
    ({"task": "juggle"}, "valid choices"),
    ({"reward": "dense"}, "'thesis', 'bidexhands'"),
    ({"colour": 3}, "valid keys"),
    ({"obs_noise": (0.1, 0.0)}, "0 <= lo <= hi"),
    ({"noise_kind": "gaussian", "action_noise": (0.0, -0.05)}, "sigma >= 0"),
    ({"noise_schedule_steps": 0}, r"noise_schedule_steps=0: expected an int in \[1, "),
    ({"hand_euler": "body"}, "'layout', 'start', 'world'"),
])
def test_bad_config_is_one_clear_error(kwargs, match):
    task = kwargs.pop("task", "open_scissors")
    with pytest.raises(DexteachError, match=match):
        dexteach.make_vec(task, 1, **kwargs)


def test_close_door_outward_variant_builds():
    env = dexteach.make_vec("close_door", 1, variant="outward", reward="bidexhands")
    env.reset()
    *_, info = env.step(torch.zeros(1, 52))
    assert info["reward_terms"]["bias"].item() == 6.0


def test_episode_lengths_of_gym_registration_match_tasks():
    from dexteach.envs.registration import EPISODE_STEPS

    assert EPISODE_STEPS == {name: cls.episode_length for name, cls in dexteach.TASKS.items()}


def test_hands_collide_with_each_other_and_base_slides_are_world_axes():
    env = dexteach.make_vec("grasp_and_place", 1)
    env.reset()
    m = env.model
    state = env.get_state()
    state["physics"]["qpos"][0, m.jnt_qposadr[m.joint("rh/base_slide_y").id]] = -0.38  # onto the left hand
    del state["obs"]
    env.set_state(state)
    d = env.render_data(0)
    forearm = d.xpos[m.body("rh/robot0:forearm").id]
    assert forearm[1] == pytest.approx(0.2 - 0.38, abs=1e-3)  # moved along world y only
    sides = {(m.geom(c.geom1).name[:3], m.geom(c.geom2).name[:3]) for c in d.contact[: d.ncon]}
    assert ("rh/", "lh/") in sides or ("lh/", "rh/") in sides


def test_stepping_under_inference_mode_then_resetting_outside():
    env = dexteach.make_vec("open_scissors", 2, preset="thesis")
    env.reset()
    with torch.inference_mode():
        for _ in range(3):
            env.step(torch.zeros(2, 52))
    obs = env.reset()  # must not raise on inference tensors
    assert obs.shape == (2, 428)  # the thesis preset's Table I layout


def test_quantities_are_current_after_a_repeat_reset():
    env = dexteach.make_vec("open_scissors", 1)
    env.reset()
    start = env.quantities().fingertips.clone()
    gen = torch.Generator().manual_seed(0)
    for _ in range(20):
        env.step(_rand(1, gen))
    assert not torch.allclose(env.quantities().fingertips, start)
    env.reset()
    assert torch.allclose(env.quantities().fingertips, start)


@pytest.mark.parametrize("current", [True, False])
def test_current_sensors_describe_the_state_the_step_ended_in(current):
    env = dexteach.make_vec("open_scissors", 1, current_sensors=current)
    env.reset()
    a = torch.zeros(1, 52)
    a[0, 2] = -1.0  # push the right hand down: it moves several mm per substep
    for _ in range(3):
        env.step(a)
    tip = env.quantities().fingertips[0, 0, 0].numpy()
    d = env.render_data(0)  # mj_forward at the current state
    now = d.site_xpos[env.model.site("rh/robot0:fingertip_ff").id]
    err = float(np.abs(tip - now).max())
    assert (err < 1e-9) if current else (err > 1e-4)
