"""The robot shows the teacher where it is stuck: a real IBC-RL run waiting for manipulation demos saves a few of
its current states and says how to record from them; demos recorded from the run dir start in those states."""

import json
import signal
import subprocess
import sys

import numpy as np
import torch

from dexteach.cli import main
from dexteach.demos import load_demos

torch.set_num_threads(1)
TASK = "open_scissors"


def test_waiting_run_saves_states_and_demos_start_there(tmp_path, events_of, poll_run):
    reach = tmp_path / "reach.hdf5"  # demos of the reach subtask only: the run must wait at manipulation
    assert main(["demos", "synth", "--task", TASK, "--count", "2", "--subtask", "reach", "--out", str(reach)]) == 0
    assert load_demos(reach).subtask_lengths(1).size == 0
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dexteach.cli", "train", "--task", TASK, "--method", "ibc-rl", "--demos", str(reach),
         "--on-missing-demos", "wait", "--preset", "small", "--num-envs", "8", "--iterations", "20", "--out",
         str(run), "--no-progress", "--no-tensorboard", "--cfg", "torch_threads=1", "bc.epochs=2"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        poll_run(lambda: any(e.get("event") == "bc" for e in events_of(run)), proc)  # BC on reach: the run is live
        assert main(["teach-cmd", str(run), "next-subtask"]) == 0  # -> manipulation, which has no demos
        states = run / "states" / "waiting_subtask1.npz"
        poll_run(states.exists, proc)
        with np.load(states, allow_pickle=False) as z:  # plain arrays only
            data = {k: z[k] for k in z.files}
        assert str(data["task"]) == TASK and str(data["subtask_name"]) == "manipulation"
        assert json.loads(str(data["task_config"]))["reward"] == "thesis"
        assert data["physics.qpos"].shape[0] == 4 and data["episode_step"].shape == (4,)
        msg = poll_run(lambda: [e["reason"] for e in events_of(run) if e.get("event") == "waiting_states"], proc)[0]
        assert f"dexteach demos record --task {TASK} --subtask manipulation --from-state {states}" in msg
        assert f"dexteach teach-cmd {run} add-demos" in msg
        # the teacher records from the run dir while the run waits: demo i starts in saved state i
        out = tmp_path / "manip.hdf5"
        assert main(["demos", "synth", "--task", TASK, "--subtask", "manipulation", "--from-state", str(run),
                     "--count", "2", "--hold-steps", "0", "--out", str(out)]) == 0
        from dexteach.demos.record import StateCodec
        from dexteach.tasks import make_vec

        codec = StateCodec(make_vec(TASK, 1))
        keep = np.ones(codec.size, bool)
        keep[codec.episode_step_index] = False
        for i, ep in enumerate(load_demos(out).episodes):
            assert np.array_equal(ep.states[0][keep], codec.from_env_state(data, i)[keep])
            assert np.array_equal(ep.obs[0], data["obs"][i]) and (ep.subtask == 1).all()
        assert main(["teach-cmd", str(run), "continue"]) == 0
        poll_run(lambda: any("continuing without BC" in e.get("reason", "") for e in events_of(run)), proc)
        text, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0, text
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()


def test_states_file_round_trip_with_noise(tmp_path):
    """`rl.states.save_states` of a batched env with Table I noise -> `--from-state` states, value for value."""
    import pytest

    from dexteach.demos.record import StateCodec
    from dexteach.demos.start_states import load_start_states
    from dexteach.errors import DexteachError
    from dexteach.rl.states import save_states
    from dexteach.tasks import make_vec

    env = make_vec("swing_cup", 3, preset="thesis", nthread=1)
    env.reset()
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        env.step(torch.rand(3, env.action_dim, generator=g) * 2 - 1)
    path = save_states(env, tmp_path / "s.npz", "swing_cup", 1, count=2)
    codec = StateCodec(make_vec("swing_cup", 1, preset="thesis", nthread=1))
    assert codec.noise  # the held noise is part of the state
    starts = load_start_states(path, codec, "swing_cup")
    assert len(starts.states) == 2 and starts.task_config["obs_noise"] == [0.0, 0.002]
    for i, s in enumerate(starts.states):
        assert np.array_equal(s.state, StateCodec(env).flatten(env, i))
        assert np.array_equal(s.obs, env.observation()[i].numpy())
    with pytest.raises(DexteachError, match="task 'swing_cup', not 'close_door'"):
        load_start_states(path, codec, "close_door")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DexteachError, match="cannot read states file"):
        load_start_states(tmp_path / "junk.npz", codec, "swing_cup")
    # recording without noise: the physics part is used, and the CLI is told which config keys differ
    from dexteach.demos.record import task_config_dict
    from dexteach.demos.start_states import config_differences

    plain = make_vec("swing_cup", 1, nthread=1)
    quiet = load_start_states(path, StateCodec(plain), "swing_cup").states[0].state
    assert np.array_equal(quiet, starts.states[0].state[:quiet.size])
    expected = sorted(k for k, v in task_config_dict(env).items() if task_config_dict(plain)[k] != v)
    assert {"action_noise", "obs_noise"} <= set(expected)  # the thesis preset's noise (and Table I layout)
    assert config_differences(starts.task_config, task_config_dict(plain)) == expected
