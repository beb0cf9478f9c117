"""MuJoCo Warp backend against the C engine, on Warp's CPU device (see conftest.py for the shared fixtures).

Tolerances come from the measurements in the notes (gpu-warp.md §3a) and from runs of these exact checks
(open_scissors, forearm meshes out of collisions, mjDSBL_NATIVECCD in the warp model, 8 worlds):

- one physics step from the same C state: notes qpos error median 9e-8 / p90 5.3e-6 / p99 5.5e-4 (contact-rich
  states fan out through float32 and the solver); measured here median 2e-6, p90 3e-5, max 7e-4. Asserted as
  statistics over (world, state) samples: median < 2e-5 and p90 < 5e-4, never the worst world;
- contact-free stepping: notes 5.3e-7 after 10 steps, 1.3e-5 after 50; measured here max 5.4e-6 after 10 physics
  steps with random controls: asserted max < 2e-5 and median < 1e-5;
- the task layer on identical physics fields: only float32 rounding (the C path computes in float64 and rounds
  at the end): atol 1e-5 on observations (|obs| <= 5) and rewards;
- observations after each engine's own forward of the same state: kinematic blocks are float32-exact (measured
  <= 2.4e-6, asserted 2e-5); force blocks (joint forces, fingertip force/torque sensors, x10 scaled) depend on the
  constraint solve: measured median 2e-7, p90 4e-5, max 1.5 -> asserted median < 1e-5, p90 < 1e-3.
"""

import copy
import json

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco_warp")

from dexteach.sim import constants as C  # noqa: E402
from dexteach.sim.backend import OUTPUT_FIELDS, STATE_FIELDS  # noqa: E402

FORCE_BLOCKS = ("joint_force", "fingertip_force_torque")
TASK, CONFIG, NUM_ENVS = "open_scissors", {"forearm_collision": False}, 8  # as conftest.py's session scene


def _q(x: torch.Tensor, p: float) -> float:
    return float(torch.quantile(x.double().flatten(), p))


def _per_world(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a.double() - b.double()).abs().flatten(1).amax(1)


def test_fields_are_live_float32_views(warp_env, c_env):
    import warp as wp

    wb, cb = warp_env.backend, c_env.backend
    assert wb.dtype == torch.float32 and wb.device.type == "cpu"
    for f in STATE_FIELDS + OUTPUT_FIELDS:
        t = wb.field(f)
        assert t.dtype == torch.float32 and t.shape == cb.field(f).shape, f
    qpos = wb.field("qpos")
    assert qpos.data_ptr() == wb.warp_array("qpos").ptr  # zero-copy
    before = wb.get_state()
    qpos[0, 0] += 0.25
    assert float(wp.to_torch(wb.warp_array("qpos"))[0, 0]) == pytest.approx(before["qpos"][0, 0] + 0.25)
    wb.set_state(before)
    assert np.array_equal(wb.get_state()["qpos"], before["qpos"])  # get_state is a copy, set_state restores


def test_backend_satisfies_the_protocol(warp_env):
    from dexteach.sim.backend import Backend

    assert isinstance(warp_env.backend, Backend)  # every declared member, instance attributes included
    assert warp_env.backend.nthread == 1 and warp_env.backend.masked_resets


def test_one_step_agrees_with_c_engine(warp_env, c_env, c_states):
    wb, cb = warp_env.backend, c_env.backend
    qerr, verr = [], []
    for st in c_states:
        cb.set_state(st)
        wb.set_state(st)
        cb.step(1)
        wb.step(1)
        qerr.append(_per_world(wb.field("qpos"), cb.field("qpos")))
        scale = cb.field("qvel").abs().amax(1).clamp_min(1e-3)
        verr.append(_per_world(wb.field("qvel"), cb.field("qvel")) / scale)
    qerr, verr = torch.cat(qerr), torch.cat(verr)
    assert qerr.numel() == len(c_states) * NUM_ENVS
    assert _q(qerr, 0.5) < 2e-5 and _q(qerr, 0.9) < 5e-4, (_q(qerr, 0.5), _q(qerr, 0.9))
    assert _q(verr, 0.5) < 1e-3 and _q(verr, 0.9) < 1e-2, (_q(verr, 0.5), _q(verr, 0.9))


@pytest.fixture(scope="module")
def contact_free(c_env, warp_env):
    """C and warp (captured and plain) backends of the task's model with contacts disabled."""
    import mujoco

    from dexteach.sim.backend import CBackend
    from dexteach.sim.warp_backend import WarpBackend

    m = copy.copy(c_env.model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    n = 4
    return (CBackend(m, n, nthread=1), WarpBackend(m, n, device="cpu"),
            WarpBackend(m, n, device="cpu", graph=False))


def test_contact_free_multistep_is_tight(contact_free, c_env):
    cb, wb, _ = contact_free
    start = {k: v[: cb.num_envs] for k, v in c_env.backend.get_state().items()}
    gen = torch.Generator().manual_seed(7)
    forearms = [c_env.model.body(C.name(h, "forearm")).id for h in C.HANDS]
    for b in (cb, wb):
        b.set_state(start)
    for _ in range(5):  # 5 control steps = 10 physics steps
        ctrl = (torch.rand(cb.num_envs, cb.model.nu, generator=gen) - 0.5).float()  # same float32 controls
        wrench = (torch.rand(cb.num_envs, 2, 6, generator=gen) - 0.5).float() * 2.0
        for b in (cb, wb):
            b.field("ctrl")[:] = ctrl.to(b.field("ctrl").dtype)
            b.field("xfrc_applied")[:, forearms] = wrench.to(b.field("ctrl").dtype)
            b.step(2)
    err = _per_world(wb.field("qpos"), cb.field("qpos"))
    assert float(err.max()) < 2e-5 and float(err.median()) < 1e-5, err


def test_cpu_graph_capture_is_bit_identical(contact_free, warp_env, c_states):
    from dexteach.sim.warp_backend import WarpBackend

    _, graph, plain = contact_free  # contact-free model
    st = {k: v[: graph.num_envs] for k, v in c_states[3].items()}
    pairs = [(graph, plain)]
    # and the contact model: the task env's backend (captured) against a plain one on its model
    wb = warp_env.backend
    pairs.append((wb, WarpBackend(wb.model, wb.num_envs, device="cpu", pool=warp_env.warp_pool, graph=False)))
    for a, b in pairs:
        s = st if a is graph else c_states[3]
        a.set_state(s)
        b.set_state(s)
        for _ in range(3):
            a.step(2)
            b.step(2)
        for f in STATE_FIELDS + OUTPUT_FIELDS:
            assert torch.equal(a.field(f), b.field(f)), f


def _obs_and_reward(env):
    q = env.quantities()
    obs = env.clean_observation()
    terms = env.reward_terms(q)
    return obs, {k: v.float() for k, v in terms.items()}, env.success(q), env.failure(q), env.reach_done(q)


def test_obs_and_reward_equal_on_identical_fields(warp_env, c_env, c_states):
    """The one task code path, fed the same physics fields, gives the same tensors on both backends."""
    cb, wb = c_env.backend, warp_env.backend
    cb.set_state(c_states[-1])
    for f in STATE_FIELDS + OUTPUT_FIELDS:
        wb.field(f).copy_(cb.field(f))
    warp_env.last_actions.copy_(torch.rand(NUM_ENVS, warp_env.action_dim) * 2 - 1)
    c_env.last_actions = warp_env.last_actions.clone()
    ow, rw, *flags_w = _obs_and_reward(warp_env)
    oc, rc, *flags_c = _obs_and_reward(c_env)
    assert ow.dtype == oc.dtype == torch.float32
    torch.testing.assert_close(ow, oc, atol=1e-5, rtol=1e-6)
    for k in rc:
        torch.testing.assert_close(rw[k], rc[k], atol=1e-5, rtol=1e-6)
    for a, b in zip(flags_w, flags_c, strict=True):
        assert torch.equal(a, b)


def test_obs_after_each_engines_forward(warp_env, c_env, c_states):
    cb, wb = c_env.backend, warp_env.backend
    c_env.last_actions.zero_()
    warp_env.last_actions.zero_()
    tight, loose = [], []
    for st in c_states[::3]:
        cb.set_state(st)
        wb.set_state(st)
        oc, rc, *_ = _obs_and_reward(c_env)
        ow, rw, *_ = _obs_and_reward(warp_env)
        for s in c_env.obs_plan.slices:
            d = (ow[:, s.start:s.stop] - oc[:, s.start:s.stop]).abs()
            (loose if s.name.endswith(FORCE_BLOCKS) else tight).append(d.flatten())
        for k in rc:  # the rewards read kinematic quantities only
            torch.testing.assert_close(rw[k], rc[k], atol=2e-5, rtol=1e-5)
    tight, loose = torch.cat(tight), torch.cat(loose)
    assert float(tight.max()) < 2e-5
    assert _q(loose, 0.5) < 1e-5 and _q(loose, 0.9) < 1e-3, (_q(loose, 0.5), _q(loose, 0.9))


def test_reset_matches_c_and_masked_resets(warp_env, c_env):
    ow, oc = warp_env.reset(), c_env.reset()
    torch.testing.assert_close(ow, oc, atol=1e-4, rtol=0)  # start state: kinematics + the settled forces
    home, home_obs = warp_env.start_state()
    assert home["qpos"].dtype == np.float32
    # finish episodes of envs 1 and 3 through the step path: the masked reset writes the start state on the device
    warp_env.max_episode_steps = 4
    try:
        a = torch.zeros(NUM_ENVS, warp_env.action_dim)
        warp_env.step(a)
        warp_env.episode_step[[1, 3]] = 5  # past the limit -> truncated and reset this step
        obs, rew, term, trunc, info = warp_env.step(a)
    finally:
        warp_env.max_episode_steps = type(warp_env).episode_length
    done = (term | trunc).tolist()
    assert [i for i, d in enumerate(done) if d] == [1, 3]
    qpos = warp_env.backend.field("qpos")
    for i in range(NUM_ENVS):
        assert np.array_equal(qpos[i].numpy(), home["qpos"]) is done[i]
    assert torch.equal(obs[[1, 3]], home_obs.expand(2, -1))
    assert warp_env.episode_step.tolist() == [2 if not d else 0 for d in done]
    assert not torch.equal(info["final_obs"][1], obs[1])
    assert info["overflow"].dtype == torch.bool and not bool(info["overflow"].any())
    warp_env.reset()


def test_scene_matches_conftest(scene):
    assert scene == {"task": TASK, "config": CONFIG, "num_envs": NUM_ENVS}


def test_task_pool_sizes_reach_the_backend(warp_env):
    """The task's declared pools size the worlds (8 envs: the pooled buffer is nconmax * 8, above ncon_world)."""
    from dexteach.sim.pools import DEFAULT_POOL

    p, b = warp_env.warp_pool, warp_env.backend
    assert p != DEFAULT_POOL and p.nconmax * NUM_ENVS > p.ncon_world
    assert (b.nconmax, b.njmax, b.naconmax) == (p.nconmax, p.njmax, p.nconmax * NUM_ENVS)


def test_overflow_is_detected_counted_and_reset(warp_cache, monkeypatch):
    from dexteach.tasks import make_vec

    monkeypatch.setenv("DEXTEACH_WARP_NJMAX", "16")  # the scene has ~80+ constraint rows per world
    env = make_vec(TASK, 2, backend="warp", device="cpu", **CONFIG)
    assert env.backend.njmax == 16
    env.reset()
    with pytest.warns(RuntimeWarning, match="pool overflow"):
        obs, rew, term, trunc, info = env.step(torch.zeros(2, env.action_dim))
    assert info["overflow"].tolist() == [True, True]
    assert trunc.all() and not term.any() and (rew == 0).all()
    assert env.episode_step.tolist() == [0, 0]  # the affected envs were reset
    assert np.array_equal(env.backend.field("qpos").numpy(), np.stack([env.start_state()[0]["qpos"]] * 2))
    assert int(env.backend.overflow_total) == 2


def test_train_cli_on_warp(warp_cache, tmp_path, capsys):
    import dataclasses

    from dexteach.cli import main
    from dexteach.commands.train import TrainCmd

    if "backend" not in {f.name for f in dataclasses.fields(TrainCmd)}:
        pytest.skip("dexteach train has no --backend flag")
    out = tmp_path / "run"
    args = ["train", "--task", TASK, "--backend", "warp", "--device", "cpu", "--method", "ppo", "--preset",
            "small", "--iterations", "1", "--num-envs", "4", "--out", str(out), "--no-progress",
            "--no-tensorboard"]
    args += ["--env", *(f"{k}={json.dumps(v)}" for k, v in CONFIG.items())]  # the session's compiled model
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["iteration"] == 1
    lines = (out / "metrics.jsonl").read_text().splitlines()
    assert json.loads(lines[-1])["iteration"] == 1


def test_default_hand_euler_is_continuous_on_both_backends(warp_env, c_env):
    """Small turns of each hand's base about the start pose move ``hand_euler`` a little, the same on C and warp."""
    import mujoco

    warp_env.reset(), c_env.reset()
    start = c_env.get_state()
    for hand, prefix in (("right", "rh"), ("left", "lh")):
        sl = c_env.obs_slice(f"{hand}/hand_euler")
        adr = c_env.model.jnt_qposadr[c_env.model.joint(f"{prefix}/base_ball").id]
        for axis in range(3):
            st = copy.deepcopy(start)
            del st["obs"]
            q = st["physics"]["qpos"][:, adr:adr + 4].astype(np.float64)
            turn = np.zeros(4)
            mujoco.mju_axisAngle2Quat(turn, np.eye(3)[axis], 0.03)
            for i in range(NUM_ENVS):
                out = np.zeros(4)
                mujoco.mju_mulQuat(out, q[i], turn)
                st["physics"]["qpos"][i, adr:adr + 4] = out
            c_env.set_state(st)
            warp_env.set_state(st)
            ec, ew = c_env.observation()[:, sl], warp_env.observation()[:, sl]
            assert float(ec.abs().max()) == pytest.approx(0.03, abs=1.5e-3)  # the turn, not a 2 pi seam
            torch.testing.assert_close(ew, ec, atol=2e-5, rtol=0)
    c_env.set_state(start)
    warp_env.reset()
