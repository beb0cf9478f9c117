"""Rescoring stored demos under a run's task config equals a direct rollout under that config; refusals."""

import dataclasses
import json

import h5py
import numpy as np
import pytest
import torch

from dexteach import TASKS, make_vec
from dexteach.demos import load_demos, save_demos
from dexteach.demos.record import make_dataset, record_policy_episode
from dexteach.demos.rescore import (
    check_same_physics,
    recorded_task_config,
    rescore,
    run_task_config,
    scoring_differs,
)
from dexteach.demos.retarget import make_retargeter
from dexteach.errors import DexteachError

STEPS = 12


def _record(task_name, tmp_path, steps=STEPS, **config):
    """A short noisy demo recorded under ``config`` (zero policy + Gaussian action noise), saved and reloaded."""
    task = make_vec(task_name, 1, **config)
    ep = record_policy_episode(task, lambda o: torch.zeros(1, 52), action_noise=0.4, seed=1, max_steps=steps)
    path = save_demos(make_dataset(task, [ep], make_retargeter("thesis"), config), tmp_path / "d.hdf5")
    return load_demos(path), path


def _direct_rollout(task_name, actions, **config):
    env = make_vec(task_name, 1, **config)
    obs, rewards, success = [env.reset()[0].numpy()], [], []
    for a in actions:
        _, r, _, _, info = env.step(torch.as_tensor(a, dtype=torch.float32)[None])
        obs.append(info["final_obs"][0].numpy())
        rewards.append(float(r[0]))
        success.append(bool(info["success"][0]))
    return np.stack(obs), np.array(rewards, np.float32), np.array(success)


@pytest.mark.parametrize("task_name", sorted(TASKS))
def test_rescored_demo_equals_direct_rollout_under_new_config(task_name, tmp_path):
    ds, path = _record(task_name, tmp_path)
    new_cfg = {"reward": "bidexhands", "obs_layout": "thesis"}
    run = run_task_config(task_name, {"preset": "thesis", "backend": "c", **new_cfg})
    out = rescore(ds, run)
    obs, rew, succ = _direct_rollout(task_name, ds.episodes[0].actions_raw, **new_cfg)
    ep = out.episodes[0]
    assert out.obs_dim == obs.shape[1] != ds.obs_dim  # the thesis layout has more entries
    np.testing.assert_allclose(ep.obs, obs, atol=1e-6)
    np.testing.assert_allclose(ep.rewards, rew, atol=1e-6)
    assert np.array_equal(ep.success, succ)
    np.testing.assert_array_equal(ep.actions_raw, ds.episodes[0].actions_raw)  # actions are not touched
    # the rewards really were recomputed: the recording scored with the thesis reward
    if not np.allclose(rew, ds.episodes[0].rewards):
        assert not np.allclose(ep.rewards, ds.episodes[0].rewards)


@pytest.mark.parametrize("task_name", sorted(TASKS))
def test_a_dart_recording_rescores_with_its_executed_actions(task_name, tmp_path):
    """Demos recorded with execution noise store the clean action: rescoring must send the noisy one again."""
    task = make_vec(task_name, 1)
    sigma = 0.5
    ep = record_policy_episode(task, lambda o: torch.full((1, 52), 0.3), seed=3, max_steps=STEPS,
                               execution_noise=sigma)
    ds = load_demos(save_demos(make_dataset(task, [ep], make_retargeter("thesis"), {}, {"execution_noise": sigma}),
                               tmp_path / "d.hdf5"))
    assert np.all(ds.episodes[0].actions_raw == np.float32(0.3))  # the file keeps the clean action
    out = rescore(ds, run_task_config(task_name, {"nthread": 2, "reward": "bidexhands"}))  # no physics error
    from dexteach.demos.record import executed_action, execution_noise_rng

    rng = execution_noise_rng(3)
    obs, rew, succ = _direct_rollout(task_name, [executed_action(a, rng, sigma) for a in ds.episodes[0].actions_raw],
                                     reward="bidexhands")
    np.testing.assert_allclose(out.episodes[0].obs, obs, atol=1e-6)
    np.testing.assert_allclose(out.episodes[0].rewards, rew, atol=1e-6)
    assert np.array_equal(out.episodes[0].success, succ)
    clean = ds.select([0])
    clean.config = {**ds.config, "execution_noise": 0.0}  # what the code did before: replay the clean actions
    with pytest.raises(DexteachError, match="does not reach its stored states"):
        rescore(clean, run_task_config(task_name, {"reward": "bidexhands"}))


def test_same_config_rescore_reproduces_the_recording(tmp_path):
    ds, _ = _record("open_scissors", tmp_path)
    out = rescore(ds, run_task_config("open_scissors", {}))
    a, b = ds.episodes[0], out.episodes[0]
    assert np.array_equal(a.obs, b.obs) and np.array_equal(a.rewards, b.rewards)
    assert np.array_equal(a.success, b.success)


def _set_file_task_config(path, task_config):
    with h5py.File(path, "a") as f:
        meta = json.loads(f.attrs["dexteach"])
        meta.pop("task_config", None)
        if task_config is not None:
            meta["task_config"] = task_config
        f.attrs["dexteach"] = json.dumps(meta)


def test_old_file_assumes_defaults_and_says_so(tmp_path):
    _, path = _record("open_scissors", tmp_path)
    _set_file_task_config(path, None)  # a file from before demos stored their task config
    cfg, note = recorded_task_config(load_demos(path), path)
    assert "stores no task configuration" in note and "assuming open_scissors's defaults before 2026-12-23" in note
    earlier = TASKS["open_scissors"].config_type(physics="dexteach", scissors_geometry="dexteach")
    assert cfg == dataclasses.asdict(earlier) and cfg["scissors_mass"] == pytest.approx(0.114, abs=1e-3)


def test_stored_task_config_is_used(tmp_path):
    _, path = _record("open_scissors", tmp_path)
    stored = dataclasses.asdict(TASKS["open_scissors"].config_type(reward="bidexhands"))
    _set_file_task_config(path, stored)
    cfg, note = recorded_task_config(load_demos(path), path)
    assert note == "" and cfg["reward"] == "bidexhands"
    assert scoring_differs(cfg, run_task_config("open_scissors", {})) == ["reward"]
    # noise is not scoring; the thesis preset's Table I layout is (its observations have other entries)
    assert scoring_differs(cfg, run_task_config("open_scissors", {"reward": "bidexhands", "noise_kind": "white"})) == []
    assert scoring_differs(cfg, run_task_config("open_scissors", {"reward": "bidexhands", "preset": "thesis"})) == [
        "obs_layout"]


def test_other_physics_is_refused(tmp_path):
    ds, path = _record("open_scissors", tmp_path)
    recorded, _ = recorded_task_config(ds, path)
    with pytest.raises(DexteachError, match="other physics.*substeps=2 there, 3 here"):
        check_same_physics(recorded, run_task_config("open_scissors", {"substeps": 3}))
    check_same_physics(recorded, run_task_config("open_scissors", {"reward": "bidexhands", "preset": "thesis"}))


def test_states_that_do_not_follow_from_the_actions_are_refused(tmp_path):
    ds, _ = _record("open_scissors", tmp_path)
    ep = ds.episodes[0]
    states = ep.states.copy()
    states[5, :3] += 0.01  # the right hand's base moved by 1 cm that the actions do not explain
    bad = ds.select([0])
    bad.episodes = [dataclasses.replace(ep, states=states)]
    with pytest.raises(DexteachError, match="does not reach its stored states"):
        rescore(bad, run_task_config("open_scissors", {"reward": "bidexhands"}))


def test_missing_or_foreign_states_are_refused(tmp_path):
    ds, _ = _record("open_scissors", tmp_path)
    ep = ds.episodes[0]
    for states, msg in ((np.zeros((ep.num_steps + 1, 0)), "stores no simulator states"),
                        (np.zeros((ep.num_steps + 1, 7)), "rig or scene differs")):
        bad = ds.select([0])
        bad.episodes = [dataclasses.replace(ep, states=states)]
        with pytest.raises(DexteachError, match=msg):
            rescore(bad, run_task_config("open_scissors", {"reward": "bidexhands"}))
