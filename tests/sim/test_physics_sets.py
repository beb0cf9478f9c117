"""The ``physics`` sets: ``reference`` gives Bi-DexHands' parameters in one flag and runs stably; the default
(``dexteach``) is what it was before the sets existed, bit for bit (docs/simulator.md, "Difficulty parameters")."""

import subprocess
import sys

import numpy as np
import pytest
import torch

import dexteach
from dexteach.errors import DexteachError

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
import default_rollout  # noqa: E402 - the fixture's own module, beside this file

TASKS = list(dexteach.TASKS)
STEPS = 4  # 8 substeps: 99 % of the terminal speed at the default's 100 1/s; the hands stay clear of everything


def _base_speeds(task: str, physics: str) -> tuple[float, float]:
    """(m/s, rad/s) of the right hand's base after a short full-force (-x, the way the fingers point) and a
    full-torque (+z) rollout."""
    out = []
    for dim in (0, 5):  # right hand: force x, torque z
        env = dexteach.make_vec(task, 1, physics=physics, nthread=1)
        env.reset()
        m = env.model
        slide = [m.jnt_dofadr[m.joint(f"rh/base_slide_{a}").id] for a in "xyz"]
        ball = m.jnt_dofadr[m.joint("rh/base_ball").id]
        cols = slide if dim == 0 else [ball, ball + 1, ball + 2]
        a = torch.zeros(1, 52)
        a[0, dim] = -1.0 if dim == 0 else 1.0
        for _ in range(STEPS):
            env.step(a)
        out.append(float(torch.linalg.vector_norm(env.backend.field("qvel")[0, cols])))
    return out[0], out[1]


@pytest.mark.parametrize("task", TASKS)
def test_base_speed_at_full_action_matches_physx_under_reference_and_is_unchanged_by_default(task):
    cls = dexteach.TASKS[task]
    lin, ang = cls.transition_scale / 0.5, cls.orientation_scale / 0.1  # the figures are for scales 0.5 / 0.1
    v, w = _base_speeds(task, "reference")
    assert v == pytest.approx(0.277 * lin, rel=0.2) and w == pytest.approx(0.13 * ang, rel=0.2), (v, w)
    v, w = _base_speeds(task, "dexteach")
    assert v == pytest.approx(1.663 * lin, rel=0.1) and w == pytest.approx(0.78 * ang, rel=0.1), (v, w)


@pytest.mark.parametrize("physics,share", [("dexteach", 1.0), ("reference", 1 / 6)])
def test_a_hand_held_by_a_contact_pushes_with_the_physx_share_of_its_force(physics, share):
    """Full -z force drives the right hand onto the table: once it stands still the z slide's constraint force
    balances the force acting on it, 833 N by default and a sixth under PhysX's damping (PhysX 5 scales a damped
    link's external force by 1 - c h; the model before it, 600 1/s with the full force, had the same free speed
    but pushed with 684 N at step 60 and then let the hand slide on at 0.24 m/s)."""
    env = dexteach.make_vec("open_scissors", 1, physics=physics, nthread=1)
    env.reset()
    z = env.model.jnt_dofadr[env.model.joint("rh/base_slide_z").id]
    a = torch.zeros(1, 52)
    a[0, 2] = -1.0
    for _ in range(85):  # on the table and the scissors by 60 (later the fingers give and the hand slides off)
        env.step(a)
    assert abs(float(env.backend.field("qvel")[0, z])) < 0.02
    assert float(env.backend.field("qfrc_constraint")[0, z]) == pytest.approx(833.33 * share, rel=0.06)


def _stored() -> dict[str, np.ndarray]:
    import mujoco

    stored = np.load(default_rollout.FIXTURE)
    if str(stored["mujoco_version"]) != mujoco.__version__:
        pytest.skip(f"fixture written with MuJoCo {stored['mujoco_version']}, running {mujoco.__version__}")
    return stored


@pytest.mark.parametrize("key", list(default_rollout.VARIANTS))
def test_dexteach_physics_is_bit_identical_to_before_the_sets(key):
    """``physics=dexteach`` with our scissors gives the observations of the builds before the sets (12f4b46)."""
    stored = _stored()
    for name, obs in default_rollout.rollout(key, "dexteach").items():
        assert np.array_equal(obs, stored[name]), name


@pytest.mark.parametrize("key", list(default_rollout.VARIANTS))
def test_default_physics_is_the_reference_set_and_bit_identical_to_its_fixture(key):
    stored = _stored()
    for name, obs in default_rollout.rollout(key).items():
        assert np.array_equal(obs, stored[name]), name
    explicit = {"physics": "reference"} | ({"scissors_geometry": "reference"} if key == "open_scissors" else {})
    for name, obs in default_rollout.rollout(key, **explicit).items():  # the explicit flags are the same
        assert np.array_equal(obs, stored[name]), name
    assert not np.array_equal(stored[f"default/{key}/30"], stored[f"{key}/30"])  # the two sets differ


@pytest.mark.parametrize("key", list(default_rollout.VARIANTS))
def test_reference_physics_builds_and_steps_stably(key):
    task, kw = key.split("-")[0], default_rollout.VARIANTS[key]
    env = dexteach.make_vec(task, 4, seed=1, physics="reference", nthread=1, **kw)
    obs = env.reset()
    gen = torch.Generator().manual_seed(0)
    nan_resets = 0
    for i in range(60):
        a = torch.zeros(4, 52) if i < 10 else torch.rand(4, 52, generator=gen) * 2 - 1
        obs, rew, *_, info = env.step(a)
        assert torch.isfinite(obs).all() and torch.isfinite(rew).all()
        nan_resets += int(info["nan_resets"].sum())
    assert nan_resets == 0
    ref = default_rollout.rollout(key, "dexteach", physics="reference")  # and it differs from the dexteach set
    assert any(not np.array_equal(v, np.load(default_rollout.FIXTURE)[k]) for k, v in ref.items())


def _hinge_after_release(physics: str, start: float, seconds: float = 1.0) -> float:
    """The right door hinge's angle ``seconds`` after it was let go at ``start`` rad (the left one stays open).

    Steps the compiled model itself: the task would end the episode (a hand 1.5 m from its handle) and reset.
    """
    import mujoco

    m = dexteach.make_vec("close_door", 1, physics=physics, nthread=1).model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    adr = m.jnt_qposadr[m.joint("door_hinge_right").id]
    d.qpos[adr] = start
    for _ in range(round(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    return float(d.qpos[adr])


def test_reference_door_swings_back_open_when_released_and_the_default_stays():
    assert _hinge_after_release("reference", 0.5) > 1.2  # the spring (5 N m/rad towards pi/2) opens it
    assert _hinge_after_release("dexteach", 0.5) == pytest.approx(0.5, abs=0.02)


def test_reference_values_and_explicit_fields():
    door = dexteach.make_vec("close_door", 1, physics="reference", variant="outward", door_stiffness=0.0).cfg
    assert door.door_stiffness == 0.0 and door.door_density == 500.0 and door.door_handle_height == 0.683
    assert door.base_linear_damping == 100.0 and door.base_wrench_gain == pytest.approx(1 / 6)
    assert door.friction_combine == "average"
    m = dexteach.make_vec("swing_cup", 1, physics="reference").model
    assert m.body_subtreemass[m.body("cup").id] == pytest.approx(1.125)
    assert m.geom_friction[m.geom("cup_body").id, 0] == pytest.approx(0.75) and m.geom_priority[m.geom("cup_body").id]
    m = dexteach.make_vec("open_scissors", 1, physics="reference", timestep=1 / 240).model
    assert m.body_subtreemass[m.body("scissors").id] == pytest.approx(0.208)
    damp = m.dof_damping[m.jnt_dofadr[m.joint("rh/base_slide_x").id]] / 5.011
    assert damp == pytest.approx(100, rel=1e-3)
    scissors = dexteach.make_vec("open_scissors", 1, physics="reference", timestep=1 / 240)
    assert scissors.cfg.base_wrench_gain == pytest.approx(1 - 100 / 240)  # PhysX's share follows the timestep
    assert scissors.force_scale == pytest.approx(833.33 * (1 - 100 / 240), rel=1e-4)


@pytest.mark.parametrize("kwargs,match", [
    ({"physics": "isaac"}, "'dexteach', 'reference'"),
    ({"friction_combine": "min"}, "'max', 'average'"),
    ({"base_linear_damping": -1}, "base_linear_damping=-1: expected a finite float in \\[0, 1000000\\]"),
    ({"base_angular_damping": "abc"}, "base_angular_damping='abc': expected a finite float in \\[0, 1000000\\]"),
    ({"task": "close_door", "door_friction": [0.1]}, "2 numbers"),
    ({"physics": "reference", "timestep": 0.02}, "timestep < 0.01"),
])
def test_bad_physics_config_is_one_clear_error(kwargs, match):
    task = kwargs.pop("task", "open_scissors")
    with pytest.raises(DexteachError, match=match):
        dexteach.make_vec(task, 1, **kwargs)


def test_cli_env_physics_reference_reaches_the_task_and_a_bad_value_is_one_line():
    ok = subprocess.run([sys.executable, "-m", "dexteach.cli", "demos", "synth", "--task", "close_door", "--count",
                         "1", "--env", "physics=reference", "max_episode_steps=5", "--out", "d.hdf5"],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    import json

    import h5py

    with h5py.File("d.hdf5") as f:
        cfg = json.loads(f.attrs["dexteach"])["task_config"]
    assert cfg["physics"] == "reference" and cfg["door_stiffness"] == 5.0
    bad = subprocess.run([sys.executable, "-m", "dexteach.cli", "demos", "synth", "--task", "close_door", "--count",
                          "1", "--env", "physics=isaac", "--out", "e.hdf5"], capture_output=True, text=True)
    assert bad.returncode != 0 and "physics" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_a_demo_file_of_the_600_model_replays_with_that_model(tmp_path):
    """A file recorded under `physics=reference` before the force share existed stores 600 1/s and no
    ``base_wrench_gain``: it loads with the gain it was recorded with (1), so its states replay exactly."""
    import h5py

    from dexteach.demos import load_demos
    from dexteach.demos.replay import replay_episode, task_for

    path = tmp_path / "old.hdf5"
    r = subprocess.run([sys.executable, "-m", "dexteach.cli", "demos", "synth", "--task", "close_door", "--count", "1",
                        "--max-steps", "40", "--out", str(path), "--env", "physics=reference",
                        "base_linear_damping=600", "base_angular_damping=600", "base_wrench_gain=1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(path, "r+") as f:  # as a build before the field wrote it
        meta = __import__("json").loads(f.attrs["dexteach"])
        del meta["task_config"]["base_wrench_gain"]
        f.attrs["dexteach"] = __import__("json").dumps(meta)
    ds = load_demos(path)
    assert ds.task_config["base_wrench_gain"] == 1.0 and ds.task_config["base_linear_damping"] == 600.0
    assert task_for(ds).force_scale == pytest.approx(833.33, rel=1e-4)
    assert replay_episode(ds, 0, "states").max_obs_err == 0.0
    assert replay_episode(ds, 0, "actions").max_obs_err == 0.0  # open loop: the same physics, so the same path


def test_a_demo_file_from_before_the_default_change_replays_in_its_physics(tmp_path):
    """A scissors file recorded under the earlier default and stored by a build that had neither ``physics`` nor
    ``scissors_geometry`` loads with `physics=dexteach` and our earlier scissors, so it replays exactly (today's
    defaults would build the reference's scissors: a different scene)."""
    import json

    import h5py

    from dexteach.demos import load_demos
    from dexteach.demos.replay import replay_episode, task_for

    path = tmp_path / "old.hdf5"
    r = subprocess.run([sys.executable, "-m", "dexteach.cli", "demos", "synth", "--task", "open_scissors", "--count",
                        "1", "--max-steps", "30", "--out", str(path), "--env", "physics=dexteach",
                        "scissors_geometry=dexteach"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(path, "r+") as f:  # as a build before the fields wrote it
        meta = json.loads(f.attrs["dexteach"])
        for name in ("physics", "scissors_geometry"):
            del meta["task_config"][name]
        f.attrs["dexteach"] = json.dumps(meta)
    ds = load_demos(path)
    assert (ds.task_config["physics"], ds.task_config["scissors_geometry"]) == ("dexteach", "dexteach")
    env = task_for(ds)
    assert env.cfg.scissors_mass == pytest.approx(0.114, abs=1e-3) and env.cfg.base_wrench_gain == 1.0
    assert replay_episode(ds, 0, "states").max_obs_err == 0.0
    assert replay_episode(ds, 0, "actions").max_obs_err == 0.0
